"""Change statistics of variants (info, folder summaries, ranges) and the pictures of changes."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import run_cli
from PIL import Image

from somgen import SOM, MapGrid, load_preset, read_som, write_som
from somgen.manipulation.stats import (
    RANGES,
    change_stats,
    folder_stats,
    move_distance,
    out_of_range,
    summarise,
)
from somgen.manipulation.variants import make_variant, manipulate_files, prepare_floor
from somgen.render.changes import FALSE, FOUND, MISSED, contact_sheet, prediction_image
from somgen.render.som import ADDED_GREEN, CHANGED_RED, diff_image, scale_bar_metres
from somgen.render.trajectory import map_name

PRESET = load_preset("mp3d")
C = len(PRESET)
RES = 0.05


def ch(name: str) -> int:
    return PRESET.index(name)


def two_chairs_and_a_bed() -> SOM:
    d = np.zeros((120, 160, C + 1), np.uint8)
    d[2:118, 2:158, C] = 255
    wall = d[..., ch("wall")]
    wall[2:6, 2:158] = wall[114:118, 2:158] = wall[2:118, 2:6] = wall[2:118, 154:158] = 230
    d[40:50, 40:50, ch("chair")] = 220
    d[40:50, 100:110, ch("chair")] = 220
    d[70:100, 60:90, ch("bed")] = 230
    return SOM(d, d[..., C] > 127, MapGrid(0.0, 0.0, RES, d.shape[:2]), PRESET, {"scene_id": "chairs.glb"})


def test_change_stats_of_a_variant_follow_its_ops():
    som = two_chairs_and_a_bed()
    model = prepare_floor(som)
    rates = {"per_class": {"chair": 1.0, "bed": 1.0}, "removal": 0.0, "displacement": 0.0, "move_fraction": 1.0}
    v = make_variant(model, 0, 0, rates=rates).som
    s = change_stats(v)
    moved = [op for op in v.variant.ops if op["action"] == "moved"]
    assert s["changes"] == len(v.variant.ops) == 3
    assert s["per_op"] == {"moved": len(moved), **({"removed": 3 - len(moved)} if len(moved) < 3 else {})}
    assert s["per_class"] == {"bed": 1, "chair": 2}
    assert s["move_m"] == [round(move_distance(op), 3) for op in moved]
    assert s["moves_planned"] == 3 and s["moves_fell_back"] == 3 - len(moved)
    assert s["area_added_m2"] == round(float((v.variant.diff == 1).sum()) * RES ** 2, 3)
    assert s["area_removed_m2"] == round(float((v.variant.diff == -1).sum()) * RES ** 2, 3)


def test_summary_and_ranges():
    stats = [{"changes": c, "per_op": {"moved": c}, "per_class": {"chair": c}, "move_m": [1.0] * c,
              "moves_planned": c + 1, "moves_fell_back": 1, "area_added_m2": 1.0, "area_removed_m2": 0.5}
             for c in (1, 2, 3)]
    s = summarise(stats)
    assert (s["changes"], s["changes_per_variant_median"], s["move_m_median"]) == (6, 2.0, 1.0)
    assert s["fell_back_share"] == round(3 / 9, 3) and s["area_changed_m2_per_variant"] == 1.5
    lo, hi = RANGES["fell_back_share"]
    assert out_of_range(s) == [f"fell_back_share=0.333 not in [{lo}, {hi}]"]


def test_info_lists_ops_and_summarises_a_folder(tmp_path, capsys):
    floor = tmp_path / "soms" / "chairs" / "floor_0"
    floor.mkdir(parents=True)
    write_som(floor / "som.h5", two_chairs_and_a_bed())
    manipulate_files([floor / "som.h5"], variants=4, progress=False)
    variants = [read_som(floor / f"variant_{k:02d}.h5") for k in range(4)]
    code, out, _ = run_cli(capsys, "info", floor / "variant_00.h5")
    assert code == 0
    assert all(f"{op['class']} #{op['instance_id']} {op['action']}" in out for op in variants[0].variant.ops)
    code, out, _ = run_cli(capsys, "info", "--json", floor / "variant_00.h5")
    assert json.loads(out)["change_stats"] == change_stats(variants[0])
    code, out, _ = run_cli(capsys, "info", "--json", tmp_path / "soms")
    s = json.loads(out)
    assert code == 0 and s["all"]["variants"] == 4 and list(s["floors"]) == ["chairs/floor_0"]
    assert s["all"] == summarise([change_stats(v) for v in variants]) == folder_stats(tmp_path / "soms")["all"]
    assert sum(s["all"]["per_op"].values()) == sum(len(v.variant.ops) for v in variants)


def test_variant_render_colours_removed_red_and_moved_here_green():
    som = two_chairs_and_a_bed()
    model = prepare_floor(som)
    rates = {"per_class": {"bed": 1.0}, "removal": 0.0, "displacement": 0.0, "move_fraction": 1.0}
    v = make_variant(model, 0, 0, rates=rates).som
    (op,) = v.variant.ops
    assert op["action"] == "moved"
    img = diff_image(v, som)
    assert np.array_equal(img[v.variant.diff == 1], np.broadcast_to(CHANGED_RED, ((v.variant.diff == 1).sum(), 3)))
    assert np.array_equal(img[v.variant.diff == -1], np.broadcast_to(ADDED_GREEN, ((v.variant.diff == -1).sum(), 3)))
    assert "outdated map: variant 0" in map_name(v) and "real floor" in map_name(som)
    assert scale_bar_metres(20.0) == 5.0 and scale_bar_metres(100.0) == 1.0 and scale_bar_metres(7.0) == 10.0


def test_prediction_picture_counts_found_missed_and_false():
    gt = np.zeros((10, 10), bool)
    m0 = np.zeros((10, 10), bool)
    gt[2:4, 2:4] = True                   # 4 cells: an object the outdated map lacks
    m0[6:8, 6:8] = True                   # 4 cells: an object gone from the real floor
    pred = gt.copy()
    pred[2, 2] = False                    # 1 of the 4 missed; the 4 gone cells all found (pred free)
    pred[0, 9] = True                     # a false change
    e = np.ones((10, 10), bool)
    img, counts = prediction_image(gt, m0, e, pred)
    assert counts == {"found": 7, "missed": 1, "false": 1}
    assert tuple(img[2, 3]) == FOUND and tuple(img[2, 2]) == MISSED and tuple(img[0, 9]) == FALSE


def test_contact_sheet_has_a_thumbnail_per_variant(tmp_path):
    floor = tmp_path / "chairs" / "floor_0"
    floor.mkdir(parents=True)
    write_som(floor / "som.h5", two_chairs_and_a_bed())
    manipulate_files([floor / "som.h5"], variants=10, progress=False)
    png = contact_sheet(floor, tmp_path / "sheet.png", columns=5, thumb=120)
    img = np.asarray(Image.open(png).convert("RGB"))
    red = (img == np.array(CHANGED_RED, np.uint8)).all(axis=-1)
    assert red.any()
    h, w = img.shape[:2]
    assert w > 5 * 120 and h > 2 * 120


@pytest.mark.slow
def test_synthetic_houses_and_shared_homes_stay_in_the_documented_ranges(tmp_path):
    from somgen.scene.sweethome3d import import_sweethome3d
    from somgen.scene.synth import synth_house
    from somgen.som.build import build_som

    homes = Path(__file__).resolve().parents[2] / "shared" / "data" / "sweethome3d" / "examples"
    if not homes.is_dir():
        pytest.skip("the shared Sweet Home 3D homes are not here")
    synth_house(seed=0, out=tmp_path / "synth" / "house0.glb")
    scenes = [tmp_path / "synth" / "house0.glb"]
    for name in ("Studio", "2BedroomApartment"):
        scenes.append(import_sweethome3d(homes / f"{name}.xml", tmp_path / "sh3d" / f"{name}.glb", progress=False))
    soms = []
    for scene in scenes:
        build_som(scene, tmp_path / "soms", progress=False)
        soms += sorted((tmp_path / "soms" / Path(scene).stem).glob("floor_*/som.h5"))
    manipulate_files(soms, variants=10, progress=False)
    stats = folder_stats(tmp_path / "soms")
    assert stats["out_of_range"] == [], stats["all"]


def test_the_floor_summary_reports_the_share_of_moves_fallen_back(tmp_path):
    floor = tmp_path / "chairs" / "floor_0"
    floor.mkdir(parents=True)
    write_som(floor / "som.h5", two_chairs_and_a_bed())
    rates = {"removal": 0.0, "displacement": 1.0, "move_fraction": 1.0, "keep_one_per_class": False}
    run = manipulate_files([floor / "som.h5"], variants=2, progress=False, rates=rates,
                           placement={"min_move_m": 7.5, "max_move_m": 8.0})     # nowhere that far in a 8 x 6 m room
    (summary,) = run["floors"]
    assert summary["moves_fell_back_share"] == 1.0
    assert all(r["moves_planned"] == r["moves_fell_back"] == 3 for r in summary["per_variant"])
