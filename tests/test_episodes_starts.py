"""``--starts-from`` (starts and headings from a habitat episode file), ``--pointnav-goal`` and the paper's
map sizes for the paper's splits."""
from __future__ import annotations

import gzip
import json
import logging

import numpy as np
import pytest
from cli_helpers import run_cli
from test_episodes import floor_navigable, write_floor

from somgen import make_episodes
from somgen.episodes.io import read_episodes
from somgen.episodes.sample import heading_quaternions
from somgen.episodes.splits import load_split
from somgen.errors import SomgenError
from somgen.grid import MapGrid

GRID = MapGrid(-1.0, 2.0, 0.05, (40, 50))


@pytest.fixture(scope="module")
def soms(tmp_path_factory):
    root = tmp_path_factory.mktemp("soms")
    write_floor(root, "alpha", 0, floor_navigable(seed=1))   # floor_height 0.1
    write_floor(root, "alpha", 1, floor_navigable(seed=2))   # floor_height 3.1
    write_floor(root, "beta", 0, floor_navigable(seed=3))
    return root


def cell_point(row: int, col: int, y: float) -> list[float]:
    x, z = GRID.cell_to_world(row, col)
    return [round(float(x), 4), y, round(float(z), 4)]


def source_file(path, records) -> None:
    """A habitat exploration-style file: scene_id, start_position, start_rotation per episode."""
    eps = [{"episode_id": str(k), "scene_id": scene, "start_position": pos,
            "start_rotation": [0.0, float(np.sin(t / 2)), 0.0, float(np.cos(t / 2))], "goals": []}
           for k, (scene, pos, t) in enumerate(records)]
    with gzip.open(path, "wt") as f:
        json.dump({"episodes": eps}, f)


RECORDS = [("mp3d/alpha/alpha.glb", cell_point(10, 10, 0.12), 0.5),
           ("mp3d/alpha/alpha.glb", cell_point(20, 25, 3.08), 1.0),     # floor 1
           ("mp3d/alpha/alpha.glb", cell_point(11, 30, 0.1), 2.0),
           ("mp3d/alpha/alpha.glb", cell_point(5, 5, 1.6), 3.0),        # between floors: no floor takes it
           ("mp3d/alpha/alpha.glb", [100.0, 0.1, 100.0], 4.0),          # off the map: dropped
           ("data/scene_datasets/mp3d/alpha/alpha.glb", cell_point(25, 12, 0.1), 5.5),
           ("mp3d/other/other.glb", cell_point(10, 10, 0.1), 0.0)]     # a scan not written


def test_starts_and_headings_are_kept(soms, tmp_path):
    src = tmp_path / "exploration.json.gz"
    source_file(src, RECORDS)
    out = make_episodes("custom", soms, tmp_path / "v.json.gz", starts_from=src, progress=False)
    eps = read_episodes(out)
    by_floor = {}
    for e in eps:
        by_floor.setdefault((e["info"]["scene"], e["info"]["floor"]), []).append(e)
    # custom without --episodes-per-floor: a floor gets exactly the file's starts on it, in file order
    got = [(e["start_position"], e["info"]["heading"]) for e in by_floor[("alpha", 0)]]
    assert got == [(RECORDS[0][1], 0.5), (RECORDS[2][1], 2.0), (RECORDS[5][1], 5.5)]
    assert [(e["start_position"], e["info"]["heading"]) for e in by_floor[("alpha", 1)]] == [(RECORDS[1][1], 1.0)]
    np.testing.assert_allclose([e["start_rotation"] for e in by_floor[("alpha", 0)]],
                               heading_quaternions(np.array([0.5, 2.0, 5.5])), atol=1e-7)
    # a scan the file does not cover is sampled as without --starts-from
    plain = read_episodes(make_episodes("custom", soms, tmp_path / "p.json.gz", progress=False))
    assert by_floor[("beta", 0)] == [e for e in plain if e["info"]["scene"] == "beta"]


def test_fixed_counts_take_the_file_first_then_sample(soms, tmp_path):
    src = tmp_path / "exploration.json.gz"
    source_file(src, RECORDS)
    eps = read_episodes(make_episodes("custom", soms, tmp_path / "v.json.gz", starts_from=src, episodes_per_floor=10,
                                      progress=False))
    alpha0 = [e for e in eps if e["info"]["scene"] == "alpha" and e["info"]["floor"] == 0]
    assert len(alpha0) == 10
    assert [e["start_position"] for e in alpha0[:3]] == [RECORDS[0][1], RECORDS[2][1], RECORDS[5][1]]
    assert len({tuple(e["start_position"]) for e in alpha0}) == 10


def test_cli_and_errors(soms, tmp_path, capsys):
    src = tmp_path / "exploration.json.gz"
    source_file(src, RECORDS)
    code, out, _ = run_cli(capsys, "-q", "episodes", "--split", "custom", "--soms", soms, "--starts-from", src,
                           "--out", tmp_path / "c.json.gz")
    assert code == 0
    assert read_episodes(tmp_path / "c.json.gz")[0]["start_position"] == RECORDS[0][1]
    source_file(tmp_path / "none.json.gz", [("mp3d/other/other.glb", cell_point(10, 10, 0.1), 0.0)])
    code, _, err = run_cli(capsys, "episodes", "--split", "custom", "--soms", soms, "--starts-from",
                           tmp_path / "none.json.gz", "--out", tmp_path / "d.json.gz")
    assert code == 1 and "none of its starts lies on a floor" in err
    with gzip.open(tmp_path / "bad.json.gz", "wt") as f:
        json.dump({"episodes": [{"scene_id": "a/a.glb", "start_position": [0, 0]}]}, f)
    with pytest.raises(SomgenError, match="episode 0 has no valid"):
        make_episodes("custom", soms, tmp_path / "e.json.gz", starts_from=tmp_path / "bad.json.gz", progress=False)
    code, out, _ = run_cli(capsys, "episodes", "--help")
    assert "--starts-from" in out and "--pointnav-goal" in out


def test_pointnav_goal_is_the_start(soms, tmp_path):
    eps = read_episodes(make_episodes("custom", soms, tmp_path / "g.json.gz", pointnav_goal=True, progress=False))
    plain = read_episodes(make_episodes("custom", soms, tmp_path / "p.json.gz", progress=False))
    assert [e["goals"] for e in eps] == [[{"position": e["start_position"], "radius": None}] for e in eps]
    assert [{**e, "goals": []} for e in eps] == plain


def test_paper_splits_warn_about_other_map_sizes(tmp_path, caplog):
    spec = load_split("gibson-val").scans[0]
    for f in spec.floors:
        write_floor(tmp_path / "small", spec.scan, f)
        write_floor(tmp_path / "paper", spec.scan, f, floor_navigable(shape=(961, 961)))
    with caplog.at_level(logging.WARNING, logger="somgen"):
        make_episodes("gibson-val", tmp_path / "small", tmp_path / "s.json.gz", allow_missing=True, progress=False)
    assert "not the paper's 961 x 961 maps" in caplog.text and "--map-size gibson" in caplog.text
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="somgen"):
        make_episodes("gibson-val", tmp_path / "paper", tmp_path / "p.json.gz", allow_missing=True, progress=False)
    assert "paper's 961" not in caplog.text
