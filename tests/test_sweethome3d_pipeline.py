"""Imported Sweet Home 3D homes through build-som, manipulate, episodes, agent and evaluate.

Kept to the smallest real home (Studio) and a synthetic two-level home; the other six homes are in
``benchmarks/bench_sweethome3d.py``.
"""
from __future__ import annotations

import gzip
import json

import pytest

from conftest import SWEETHOME
import numpy as np

from sh3d_helpers import STAIR_HOLE, STAIRS, TWO_LEVELS, sidecars, write_home
from somgen import build_som, import_sweethome3d, make_episodes, manipulate, run_agent
from somgen.evaluation.run import evaluate
from somgen.scene.sweethome3d.check import check_pieces, footprint


@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    root = tmp_path_factory.mktemp("studio")
    glb = import_sweethome3d(SWEETHOME / "examples" / "Studio.xml", root / "scenes" / "Studio.glb", progress=False)
    soms = build_som(glb, root / "soms", progress=False)
    return root, glb, soms, sidecars(glb)[1]


def test_one_som_per_level_and_every_movable_piece_found(studio):
    _, _, soms, report = studio
    assert len(soms) == 1 and int(soms[0].meta["floor_index"]) == 0
    check = check_pieces(report, soms)
    print("Studio: movable pieces found", check["found"], "/", check["checked"])
    assert check["checked"] >= 25 and check["fraction"] >= 0.95, check["missed"]
    # upper kitchen cabinets hang above the 1.5 m band and are not counted either way
    assert all("Upper" in n for n in check["out_of_band"])


def test_doorways_are_navigable(studio):
    _, _, soms, report = studio
    som = soms[0]
    opened = [p for p in report["pieces"] if p["open"]]
    assert len(opened) == 3  # two doors and the sliding window to the balcony
    for p in opened:
        r, c = som.grid.world_to_cell(*p["center_xz"])
        assert som.navigable[int(r), int(c)], p["node"]
    # the balcony behind the sliding window is reached: its armchair is seen
    chair = next(p for p in report["pieces"] if p["node"].startswith("Armchair"))
    mask = footprint(som, chair["center_xz"], *chair["size_wdh"][:2], chair["angle"])
    assert som.channel("chair")[mask].max() >= 0.5


def test_two_levels_give_two_soms_with_their_own_pieces(tmp_path):
    glb = import_sweethome3d(write_home(tmp_path, TWO_LEVELS), tmp_path / "two.glb", progress=False)
    soms = build_som(glb, tmp_path / "soms", progress=False, lattice_step=1.0, width=64, height=64)
    report = sidecars(glb)[1]
    assert [int(s.meta["floor_index"]) for s in soms] == [0, 1]
    assert [float(s.meta["floor_height"]) for s in soms] == pytest.approx([0.0, 2.62], abs=0.02)
    bed = next(p for p in report["pieces"] if p["node"].startswith("Bed"))
    chair = next(p for p in report["pieces"] if p["node"].startswith("Chair"))
    seen = {name: [float(s.channel(name)[footprint(s, p["center_xz"], *p["size_wdh"][:2], 0.0)].max()) for s in soms]
            for name, p in (("bed", bed), ("chair", chair))}
    assert seen["bed"][1] >= 0.5 and seen["bed"][0] == 0.0
    assert seen["chair"][0] >= 0.5 and seen["chair"][1] == 0.0
    assert check_pieces(report, soms)["fraction"] == 1.0


def test_a_stairwell_is_neither_floor_nor_navigable_upstairs(tmp_path):
    glb = import_sweethome3d(write_home(tmp_path, STAIRS), tmp_path / "stairs.glb", progress=False)
    som = build_som(glb, tmp_path / "soms", floor=1, progress=False, lattice_step=0.5, width=64, height=64)[0]
    g = som.grid
    rows, cols = np.indices(g.shape)
    x, z = g.cell_to_world(rows, cols)
    (x0, x1), (z0, z1) = STAIR_HOLE
    hole = (x > x0 + 0.1) & (x < x1 - 0.1) & (z > z0 + 0.1) & (z < z1 - 0.1)
    room = (x > 0.4) & (x < x0 - 0.4) & (z > 0.4) & (z < 2.6) & ~((x > 1.4) & (x < 2.6))  # clear of the bed
    assert hole.sum() > 300 and room.sum() > 300
    # never navigable; what the views see of it (more with the coverage views) are the stairs, never free floor
    assert not som.navigable[hole].any() and not (som.explorable[hole] & ~som.obstacles()[hole]).any()
    assert som.navigable[room].mean() > 0.95
    # the agents' simulator does not walk over it
    from somgen.agent.sim import Simulator

    sim = Simulator(som.obstacles(), som.explorable, g, navigable=som.navigable)
    assert not sim.is_free(x[hole], z[hole]).any()
    assert sim.is_free(x[room], z[room]).mean() > 0.9


def test_end_to_end_manipulate_episodes_agent_evaluate(studio, tmp_path):
    root, _, soms, _ = studio
    som_file = root / "soms" / "Studio" / "floor_0" / "som.h5"
    variants = manipulate(som_file, variants=10, seed=0, progress=False)
    assert len(variants) == 10
    assert all(v.variant is not None and len(v.variant.ops) >= 1 for v in variants)
    episodes = make_episodes("custom", root / "soms", out=tmp_path / "custom.json.gz", episodes_per_floor=10,
                             progress=False)
    eps = json.loads(gzip.open(episodes).read())["episodes"]
    assert len(eps) == 10 and {e["info"]["manipulated_map_path"] for e in eps} == {
        f"Studio/floor_0/variant_{k:02d}.h5" for k in range(10)}
    for e in eps:  # starts lie on the navigable floor of the imported home
        r, c = soms[0].grid.world_to_cell(e["start_position"][0], e["start_position"][2])
        assert soms[0].navigable[int(r), int(c)]
    preds = run_agent(episodes, "frontier", tmp_path / "pred", steps=40, progress=False, data_root=root / "soms")
    assert len(list(preds.glob("*.npz"))) == 10
    result = evaluate(preds, episodes, tmp_path / "eval", data_root=root / "soms", progress=False)
    assert json.loads((tmp_path / "eval" / "summary.json").read_text()) == json.loads(json.dumps(result))
    (run,) = result["runs"].values()
    assert result["num_episodes"] == 10 and run["episodes"] == 10 and run["missing"] == 0
