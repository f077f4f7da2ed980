"""Real scenes as they come (issue 12): phantom floors, outdoor space, empty floors, unseen rooms, silent labels.

Every scene is generated in code (``realscenes.py``); each test fails on the code before this change
(see docs/build-som.md "Real scenes" for the figures before and after).
"""
from __future__ import annotations

import gzip
import json
import logging

import numpy as np
import pytest
import realscenes as rs
from cli_helpers import run_cli

from somgen import build_som, load_scene, read_som
from somgen.errors import SomgenError
from somgen.som.build import REPORT_NAME

FAST = {"width": 64, "height": 64, "progress": False}


def built(tmp_path, factory, **kw):
    """Build ``factory``'s scene; returns (SOMs, build report)."""
    path = factory(tmp_path)
    soms = build_som(path, tmp_path / "soms", **{**FAST, **kw})
    report = json.loads((tmp_path / "soms" / path.stem / REPORT_NAME).read_text())
    return soms, report


def outside(som, box=rs.HOUSE, margin=0.15) -> np.ndarray:
    """Cells whose centre lies more than ``margin`` outside the (xmin, zmin, xmax, zmax) box."""
    x, z = som.grid.cell_centres()
    x0, z0, x1, z1 = box
    return (x < x0 - margin) | (x > x1 + margin) | (z < z0 - margin) | (z > z1 + margin)


def dropped(report) -> dict[int, list[str]]:
    return {d["index"]: d["reasons"] for d in report["floors_dropped"]}


# ------------------------------------------------------------------------------------------ indoor
def test_a_house_on_a_ground_plane_has_no_explorable_or_navigable_cell_outside(tmp_path):
    (som,), report = built(tmp_path, rs.house_on_ground)
    out = outside(som)
    assert som.explorable.sum() > 10000 and not som.explorable[out].any() and not som.navigable[out].any()
    assert not som.obstacles()[out].any()  # the garden table and chair are not in the map
    assert report["floors"][0]["quality"]["indoor_only"] is True
    (open_som,), _ = built(tmp_path / "outdoor", rs.house_on_ground, outdoor=True)
    assert open_som.explorable[outside(open_som)].sum() > 10000 and open_som.navigable[outside(open_som)].any()


def test_episode_starts_and_placements_stay_inside_the_house(tmp_path):
    from somgen import make_episodes, manipulate

    (som,), _ = built(tmp_path, rs.house_on_ground)
    path = tmp_path / "soms" / "house_ground" / "floor_0" / "som.h5"
    variants = manipulate(str(path), variants=4, progress=False)
    for v in variants:
        assert not v.obstacles()[outside(v)].any()
    episodes = make_episodes("custom", tmp_path / "soms", tmp_path / "ep.json.gz", progress=False)
    starts = np.array([e["start_position"] for e in json.loads(gzip.open(episodes).read())["episodes"]])
    assert len(starts) == 10
    x0, z0, x1, z1 = rs.HOUSE
    assert ((starts[:, 0] > x0) & (starts[:, 0] < x1) & (starts[:, 2] > z0) & (starts[:, 2] < z1)).all()


# ------------------------------------------------------------------------------------------ floors
def test_the_top_of_a_ground_box_under_the_building_is_dropped(tmp_path, caplog):
    caplog.set_level(logging.WARNING, "somgen")
    soms, report = built(tmp_path, rs.building_on_ground_box)
    assert [int(s.meta["floor_index"]) for s in soms] == [1]  # indices stay those of the floors found
    assert [f["index"] for f in report["floors_found"]] == [0, 1]
    assert any("no headroom" in r for r in dropped(report)[0])
    assert "ground_box: floor 0 (y = -1.60 m) dropped" in caplog.text and "--floor 0" in caplog.text
    assert not (tmp_path / "soms" / "ground_box" / "floor_0").exists()


def test_shelf_tops_at_1_5_m_are_not_a_floor(tmp_path):
    soms, report = built(tmp_path, rs.shelving_office)
    assert [int(s.meta["floor_index"]) for s in soms] == [0]
    assert dropped(report)[1] == ["a furniture top: 100% of its surface is movable objects"]


def test_a_sloped_roof_and_an_empty_attic_are_dropped(tmp_path):
    soms, report = built(tmp_path, rs.roof_house)
    assert [int(s.meta["floor_index"]) for s in soms] == [0]
    reasons = dropped(report)
    assert sorted(reasons) == [1, 2]
    assert any(r.startswith("empty") for r in reasons[1])
    assert any(r.startswith("not horizontal") for r in reasons[2])


def test_an_empty_hidden_level_is_dropped_and_can_be_forced(tmp_path):
    soms, report = built(tmp_path, rs.roof_levels)
    assert [int(s.meta["floor_index"]) for s in soms] == [0] and sorted(dropped(report)) == [1]
    (forced,) = build_som(tmp_path / "roof_levels.glb", tmp_path / "forced", floor=1, **FAST)
    assert int(forced.meta["floor_index"]) == 1
    assert forced.meta["quality"]["warnings"][0].startswith("forced (--floor 1): empty")


def test_no_floor_left_is_one_error_that_names_the_way_out(tmp_path, capsys):
    glb = rs.house_on_ground(tmp_path)
    code, _, err = run_cli(capsys, "--quiet", "build-som", glb, "--agent-radius", "3", "--image-size", "16x16",
                           "--out", tmp_path / "o")
    assert code == 1 and "no floor passed the floor checks" in err and "--floor K" in err


# ------------------------------------------------------------------------------------------ pipeline
@pytest.mark.slow
def test_an_empty_floor_does_not_stop_the_pipeline(tmp_path, capsys, caplog):
    caplog.set_level(logging.WARNING, "somgen")
    glb = rs.two_storeys_one_empty(tmp_path)
    soms = tmp_path / "soms"
    assert run_cli(capsys, "--quiet", "build-som", glb, "--image-size", "64x64", "--out", soms)[0] == 0
    floors = sorted(soms.glob("two_storeys/floor_*/som.h5"))
    assert [f.parent.name for f in floors] == ["floor_0", "floor_1"]
    code, out, err = run_cli(capsys, "--quiet", "manipulate", *floors, "--variants", "2")
    assert code == 0, err
    assert (floors[0].parent / "variant_01.h5").is_file() and not list(floors[1].parent.glob("variant_*"))
    assert json.loads((floors[1].parent / "manipulate_skipped.json").read_text())["movable_objects"] == 0
    eps = tmp_path / "ep.json.gz"
    code, _, err = run_cli(capsys, "--quiet", "episodes", "--split", "custom", "--soms", soms, "--out", eps)
    assert code == 0, err
    assert "leaving out 1 floor(s) that manipulate skipped" in caplog.text and "two_storeys/floor_1" in caplog.text
    data = json.loads(gzip.open(eps).read())
    assert all("floor_0" in e["info"]["som_path"] for e in data["episodes"])
    preds = tmp_path / "preds"
    assert run_cli(capsys, "--quiet", "agent", "-e", eps, "--policy", "random", "--steps", "20", "--data-root", soms,
                   "-o", preds)[0] == 0
    code, _, err = run_cli(capsys, "--quiet", "evaluate", preds, "-e", eps, "--data-root", soms, "-o", tmp_path / "ev")
    assert code == 0, err and (tmp_path / "ev" / "summary.json").is_file()


def test_a_paper_split_names_the_skipped_floors_and_allow_missing_leaves_them_out(tmp_path):
    from somgen.episodes.make import FloorJob, Plan, _check_variants

    glb = rs.two_storeys_one_empty(tmp_path)
    build_som(glb, tmp_path / "soms", **FAST)
    floors = sorted((tmp_path / "soms").glob("two_storeys/floor_*/som.h5"))
    from somgen.manipulation.variants import manipulate_files

    manipulate_files([str(f) for f in floors], variants=1, progress=False)
    plan = Plan("mp3d", "val", [("two_storeys", [FloorJob("two_storeys", k, f, 10) for k, f in enumerate(floors)])])
    with pytest.raises(SomgenError, match=r"1 floor\(s\) of the val split were skipped .*two_storeys/floor_1") as err:
        _check_variants(plan)
    assert "allow_missing=True" in err.value.todo
    kept = _check_variants(plan, allow_missing=True)
    assert [j.floor for _, jobs in kept.scenes for j in jobs] == [0]


# ------------------------------------------------------------------------------------------ coverage
def test_the_toilet_of_a_small_wc_is_an_object_and_its_floor_is_seen(tmp_path):
    (som,), report = built(tmp_path, rs.wc_flat)
    x, z = som.grid.cell_centres()
    toilet = (x > 6.0) & (x < 6.4) & (z > 0.25) & (z < 0.75)
    assert som.channel("toilet")[toilet].mean() > 0.75
    q = report["floors"][0]["quality"]
    assert q["objects_per_class"]["toilet"] == 1 and q["observed_share"] > 0.99
    cov = report["floors"][0]["coverage"]
    assert cov["unobserved_lattice"] > 3 * cov["unobserved"] and cov["extra_views"] == 12 * cov["extra_points"] > 0
    assert q["observed_share_lattice"] < q["observed_share"]  # the paper's lattice alone leaves the WC unseen
    (paper,), preport = built(tmp_path / "paper", rs.wc_flat, paper_captures=True)
    assert paper.channel("toilet")[toilet].mean() < 0.5
    assert "toilet" not in preport["floors"][0]["quality"]["objects_per_class"]
    assert preport["floors"][0]["coverage"] == {}


def test_a_tall_wardrobe_is_filled_not_a_ring(tmp_path):
    (som,), _ = built(tmp_path, rs.wardrobe_room)
    x, z = som.grid.cell_centres()
    inside = (x > 2.6) & (x < 3.4) & (z > 2.35) & (z < 2.65)
    assert som.channel("cabinet")[inside].min() == 1.0 and som.explorable[inside].all()
    (paper,), _ = built(tmp_path / "paper", rs.wardrobe_room, paper_captures=True)
    assert paper.channel("cabinet")[inside].max() < 0.5 and not paper.explorable[inside].any()


# ------------------------------------------------------------------------------------------ labels
def test_material_names_never_make_furniture_a_floor_and_the_unknown_share_is_loud(tmp_path, caplog):
    caplog.set_level(logging.WARNING, "somgen")
    (som,), report = built(tmp_path, rs.material_named)
    x, z = som.grid.cell_centres()
    console = (x > 0.6) & (x < 2.2) & (z > 0.3) & (z < 0.5)
    lamp = (x > 4.45) & (x < 4.95) & (z > 4.25) & (z < 4.75)
    assert som.channel("floor")[console].max() == 0 and som.channel("misc")[console].mean() > 0.9
    assert som.channel("lighting")[lamp].max() > 0.9 and som.channel("floor")[lamp].max() == 0
    labels = report["labels"]
    assert labels["material_labels"] == {"DarkBrownWoodMat -> misc": 12, "WhiteRiceLampMat -> lighting": 12,
                                         "OakTableMat -> table": 12}
    assert set(labels["material_refused"]) == {"WoodFloorMat", "WallPaintMat"}
    assert labels["unknown_faces"] == 72 and labels["unknown_area_share"] > 0.9
    line = next(r.getMessage() for r in caplog.records if "labels:" in r.getMessage())
    assert line.startswith("materials: labels: 72 of 108 triangles unknown (66.7% of triangles")
    assert "'Mesh.001' (12)" in line
    with pytest.raises(SomgenError, match="72 triangles have unknown labels") as err:
        build_som(tmp_path / "materials.glb", tmp_path / "strict", strict_labels=True, **FAST)
    assert "`labels`" in err.value.todo


def test_ifc_names_map_to_classes_and_spaces_and_openings_are_not_ray_cast(tmp_path):
    glb = rs.ifc_house(tmp_path)
    mesh = load_scene(glb)
    names = mesh.preset.names
    by_node = {}
    for inst, node in mesh.instance_names.items():
        by_node[node.split("|")[0] + "|" + node.split("|")[1]] = names[int(mesh.face_class[mesh.face_instance == inst][0])]
    assert by_node["IfcWallStandardCase|Wand"] == "wall" and by_node["IfcSlab|Decke"] == "floor"
    assert by_node["IfcFurniture|Doppelbett"] == "bed" and by_node["IfcSanitaryTerminal|WC"] == "toilet"
    assert by_node["IfcFurnishingElement|Sofa"] == "sofa" and by_node["IfcFurniture|Esstisch"] == "table"
    assert mesh.report["excluded_nodes"] == {"IfcSpace|Raum|7": {"reason": "non-physical", "faces": 12},
                                             "IfcOpeningElement|Tuer|8": {"reason": "non-physical", "faces": 12}}
    (som,), report = built(tmp_path, rs.ifc_house)
    r, c = som.grid.world_to_cell(3.0, -0.05)
    assert som.navigable[r, c] or som.navigable[r + 2, c]  # the doorway is open
    assert som.navigable.sum() * 0.05 ** 2 > 15
    assert report["floors"][0]["quality"]["objects_per_class"]["toilet"] == 1
    kept = load_scene(glb, keep_non_physical=True)
    assert "excluded_nodes" in kept.report and not kept.report["excluded_nodes"]


def test_exclude_drops_matching_nodes(tmp_path):
    glb = rs.house_on_ground(tmp_path)
    mesh = load_scene(glb, exclude=["^garden_", "SOFA"])
    assert sorted(mesh.report["excluded_nodes"])[:2] == ["garden_chair", "garden_table"]
    assert [n.split("_")[0] for n in sorted(mesh.report["excluded_nodes"])[2:]] == ["sofa"]
    assert "sofa" not in mesh.face_counts()
    with pytest.raises(SomgenError, match="exclude"):
        load_scene(glb, exclude=["("])


# ------------------------------------------------------------------------------------------ info
def test_info_shows_the_quality_record(tmp_path, capsys):
    built(tmp_path, rs.wc_flat)
    path = tmp_path / "soms" / "wc_flat" / "floor_0" / "som.h5"
    code, out, _ = run_cli(capsys, "info", path)
    assert code == 0
    assert "quality: navigable" in out and "indoor only" in out and "lattice alone" in out
    assert "toilet 1" in out
    code, out, _ = run_cli(capsys, "info", path, "--json")
    q = json.loads(out)["quality"]
    assert q["objects_per_class"]["toilet"] == 1 and q == json.loads(read_som(path).meta["quality"])


def test_ifc_entity_table_and_furniture_names_in_six_languages():
    from somgen.labels import LabelMapper, ifc_entity_class, is_non_physical

    m = LabelMapper("mp3d")
    name = lambda raw: m.preset.names[m(raw)]
    assert ifc_entity_class("IfcWallStandardCase|Wand|12") == ("IfcWallStandardCase", "wall")
    assert ifc_entity_class("IfcSlab:ROOF|Dach|2") == ("IfcSlab", "ceiling")
    assert ifc_entity_class("IfcSlab|Decke|3") == ("IfcSlab", "floor")
    assert ifc_entity_class("IfcFurniture|x") == ("IfcFurniture", "name:furniture")
    assert ifc_entity_class("Ifcchair") is None and ifc_entity_class("sofa") is None
    assert is_non_physical("IfcSpace|Raum|7") and is_non_physical("IfcOpeningElement|Tuer|8")
    assert not is_non_physical("IfcDoor|Tuer|9")
    assert [name(n) for n in ("IfcDoor|Tür|1", "IfcWindow|Fenster|2", "IfcStairFlight|x|3", "IfcRailing|x|4",
                              "IfcColumn|x|5", "IfcBeam|x|6", "IfcCovering:CEILING|x|7", "IfcFurniture|x|8",
                              "IfcSanitaryTerminal|Badewanne|9", "IfcBuildingElementProxy|Sessel|10")] == \
        ["door", "window", "stairs", "railing", "column", "beam", "ceiling", "furniture", "bathtub", "chair"]
    words = {"Doppelbett": "bed", "Sessel": "chair", "Buerostuhl": "chair", "Bürostuhl": "chair",
             "Badewanne": "bathtub", "Kühlschrank": "appliances", "lit": "bed", "canapé": "sofa",
             "letto": "bed", "divano": "sofa", "cama": "bed", "Sillón": "chair", "Estantería": "shelving",
             "bank": "sofa", "boekenkast": "shelving", "vasca da bagno": "bathtub"}
    assert {w: name(w) for w in words} == words
    assert not m.unknown


def test_a_house_drawn_without_ceilings_is_indoor_by_its_walls(tmp_path):
    (som,), report = built(tmp_path, rs.house_without_ceiling)
    out = outside(som)
    assert som.navigable.sum() * 0.05 ** 2 > 15 and not som.explorable[out].any() and not som.obstacles()[out].any()
    q = report["floors"][0]["quality"]
    assert q["indoor_rule"] == "walls" and q["warnings"][0].startswith("no ceiling found")
