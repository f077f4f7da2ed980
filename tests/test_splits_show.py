"""``somgen splits show``: what a paper split needs and what is missing; ``--floor-map`` for the paper's floors."""
from __future__ import annotations

import json

import numpy as np
import pytest
from cli_helpers import run_cli
from test_episodes import write_floor

from somgen import make_episodes
from somgen.episodes.floormap import load_floor_map, som_floor
from somgen.episodes.io import read_episodes
from somgen.episodes.needs import split_needs
from somgen.episodes.splits import load_split
from somgen.errors import SomgenError


def test_lists_files_and_soms_missing(tmp_path, capsys):
    scenes, soms = tmp_path / "scene_datasets", tmp_path / "soms"
    for name in ("Darden.glb", "Darden_semantic.ply", "Darden.scn"):   # everything but the navmesh
        (scenes / "gibson").mkdir(parents=True, exist_ok=True)
        (scenes / "gibson" / name).write_bytes(b"")
    write_floor(soms, "Darden", 1, variants=0)
    needs = split_needs("gibson-val", scenes, soms)
    darden = next(r for r in needs["scans"] if r["scan"] == "Darden")
    assert darden["floors"] == [0, 1, 2] and darden["episodes"] == 100
    assert [(f["path"], f["present"]) for f in darden["files"]] == [
        ("gibson/Darden.glb", True), ("gibson/Darden_semantic.ply", True), ("gibson/Darden.scn", True),
        ("gibson/Darden.navmesh", False)]
    assert [(x["floor"], x["present"]) for x in darden["soms"]] == [(0, False), (1, True), (2, False)]
    assert needs["totals"] == {"scans": 5, "floors": 13, "episodes": 450}
    assert needs["missing_files"] == 4 * 5 - 3 and needs["missing_soms"] == 13 - 1
    code, out, _ = run_cli(capsys, "splits", "show", "gibson-val", "--scenes", scenes, "--soms", soms)
    assert code == 0
    assert "missing file: gibson/Darden.navmesh (for habitat)" in out
    assert "missing SOM: Darden/floor_2/som.h5 (paper floor 2)" in out
    assert "missing file: gibson/Darden.glb" not in out and "17 file(s) missing" in out
    code, out, _ = run_cli(capsys, "splits", "show", "test", "--json")
    shown = json.loads(out)
    assert [(r["scan"], r["floors"], r["episodes"]) for r in shown["scans"]] == \
        [(s.scan, list(s.floors), s.episodes) for s in load_split("test").scans]
    assert shown["scans"][0]["files"][0] == {"path": f"mp3d/{shown['scans'][0]['scan']}/{shown['scans'][0]['scan']}.glb",
                                             "for": "habitat", "present": None}


def test_floor_map_points_paper_floors_at_somgen_floors(tmp_path, capsys):
    spec = next(s for s in load_split("gibson-val").scans if s.scan == "Corozal")   # floors 0, 2, 4
    soms = tmp_path / "soms"
    for k in range(3):          # somgen found three floors, numbered 0, 1, 2
        write_floor(soms, "Corozal", k)
    fmap = tmp_path / "floors.json"
    fmap.write_text(json.dumps({"Corozal": {"2": 1, "4": 2}}))
    assert load_floor_map(fmap) == {"Corozal": {2: 1, 4: 2}} and som_floor(load_floor_map(fmap), "Corozal", 0) == 0
    needs = split_needs("gibson-val", soms=soms, floor_map=load_floor_map(fmap))
    row = next(r for r in needs["scans"] if r["scan"] == "Corozal")
    assert [(x["floor"], x["som_floor"], x["present"]) for x in row["soms"]] == [(0, 0, True), (2, 1, True), (4, 2, True)]
    with pytest.raises(SomgenError, match="`floor_map`"):
        make_episodes("gibson-val", soms, tmp_path / "a.json.gz", progress=False)
    code, _, _ = run_cli(capsys, "episodes", "--split", "gibson-val", "--soms", soms, "--floor-map", fmap,
                           "--allow-missing", "--out", tmp_path / "b.json.gz")
    assert code == 0
    eps = read_episodes(tmp_path / "b.json.gz")
    assert sorted({(e["info"]["floor"], e["info"]["som_path"]) for e in eps}) == [
        (0, "Corozal/floor_0/som.h5"), (2, "Corozal/floor_1/som.h5"), (4, "Corozal/floor_2/som.h5")]
    assert len(eps) == spec.episodes
    fmap.write_text("[1, 2]")
    with pytest.raises(SomgenError, match="not a floor map"):
        load_floor_map(fmap)


def test_height_clusters_number_levels_from_the_lowest():
    from somgen.episodes.floormap import height_clusters

    labels, means = height_clusters(np.array([3.1, 0.1, 0.12, 1.6, 3.05, 0.08, 6.0]))
    assert labels.tolist() == [2, 0, 0, 1, 2, 0, 3]
    np.testing.assert_allclose(means, [0.1, 1.6, 3.075, 6.0])


def test_floor_map_from_exploration_starts(tmp_path, capsys):
    """Starts at four heights (a landing at 1.6 m among them); somgen built floors at 0.1 and 3.1: the
    clusters 0 and 2 map to somgen floors 0 and 1, the landing and the roof map to nothing."""
    from test_episodes_starts import source_file

    soms = tmp_path / "soms"
    write_floor(soms, "Corozal", 0, height=0.1)
    write_floor(soms, "Corozal", 1, height=3.1)
    src = tmp_path / "pointgoal.json.gz"
    source_file(src, [("gibson/Corozal.glb", [0.0, y, 0.0], 0.0) for y in (0.1, 1.6, 3.1, 0.11, 6.2)])
    code, out, _ = run_cli(capsys, "splits", "floor-map", "gibson-val", "--starts-from", src, "--soms", soms,
                           "--out", tmp_path / "map.json")
    assert code == 0
    assert json.loads((tmp_path / "map.json").read_text()) == {"Corozal": {"0": 0, "2": 1}}
    assert "table floor(s) without a cluster" in out and "Corozal/4" in out
    assert load_floor_map(tmp_path / "map.json") == {"Corozal": {0: 0, 2: 1}}
