"""``evaluate`` reads OccAnt-style start-centred global maps, given the episode's start pose."""
from __future__ import annotations

import csv
import gzip
import json
from pathlib import Path

import numpy as np
import pytest
from somfactory import box_som, variant_of

from somgen import MapGrid, evaluate, make_episodes, write_som
from somgen.episodes.io import read_episodes
from somgen.evaluation import predictions
from somgen.evaluation.predictions import start_centred_to_grid

GRID = MapGrid(-2.0, -1.5, 0.05, (60, 80))


def to_start_frame(occ: np.ndarray, seen: np.ndarray, start_cell: tuple[int, int], heading: float, g: int) -> np.ndarray:
    """The OccAnt map (2, G, G) of SOM-grid maps: centre = start cell, start heading up (multiples of 90 deg)."""
    out = np.zeros((2, g, g), np.float32)
    gr, gc = np.mgrid[0:g, 0:g]
    fwd, right = (g // 2 - gr), (gc - g // 2)           # in cells
    t = heading
    dcol = np.rint(-np.sin(t) * fwd + np.cos(t) * right).astype(int)    # x offset
    drow = np.rint(-np.cos(t) * fwd - np.sin(t) * right).astype(int)    # z offset
    r, c = start_cell[0] + drow, start_cell[1] + dcol
    ok = (r >= 0) & (r < occ.shape[0]) & (c >= 0) & (c < occ.shape[1])
    out[0][ok], out[1][ok] = occ[r[ok], c[ok]], seen[r[ok], c[ok]]
    return out


@pytest.mark.parametrize("heading", [0.0, np.pi / 2, np.pi, 3 * np.pi / 2])
def test_round_trip_through_the_start_frame(heading):
    rng = np.random.default_rng(1)
    occ, seen = rng.random(GRID.shape) < 0.3, rng.random(GRID.shape) < 0.6
    start = (30, 41)
    x, z = GRID.cell_to_world(*start)
    back = start_centred_to_grid(to_start_frame(occ, seen, start, heading, 201), GRID, (x, z), heading)
    np.testing.assert_array_equal(back[0], occ)
    np.testing.assert_array_equal(back[1], seen)


def test_heading_zero_looks_along_minus_z():
    m = np.zeros((2, 11, 11), bool)
    m[0, 5 - 3, 5] = True     # three cells ahead of the start
    m[0, 5, 5 + 2] = True     # two cells to its right
    x, z = GRID.cell_to_world(30, 40)
    occ, _ = start_centred_to_grid(m, GRID, (x, z), 0.0)
    assert sorted(zip(*np.nonzero(occ))) == [(27, 40), (30, 42)]   # -Z is row - 3, right is +X (col + 2)


def _episodes_and_maps(tmp_path):
    """A box SOM's floor, its episodes with 90-degree start headings, and the same random predictions written
    on the SOM grid (``grid/``) and as OccAnt start-centred maps (``occant/``)."""
    root = tmp_path / "soms"
    floor = root / "box" / "floor_0"
    floor.mkdir(parents=True)
    som = box_som()
    write_som(floor / "som.h5", som)
    for k in range(10):
        write_som(floor / f"variant_{k:02d}.h5", variant_of(som, k))
    src = make_episodes("custom", root, tmp_path / "src.json.gz", seed=0, progress=False)
    eps = read_episodes(src)
    rng = np.random.default_rng(2)
    starts = [(int(r), int(c)) for r, c in zip(rng.integers(10, 50, 10), rng.integers(10, 70, 10))]
    headings = [0.0, np.pi / 2, np.pi, 3 * np.pi / 2] * 3
    for ep, cell, t in zip(eps, starts, headings):
        x, z = som.grid.cell_to_world(*cell)
        ep["start_position"] = [float(x), 0.0, float(z)]
        ep["start_rotation"] = [0.0, float(np.sin(t / 2)), 0.0, float(np.cos(t / 2))]
    episodes = tmp_path / "ep.json.gz"
    with gzip.open(episodes, "wt") as f:
        json.dump({"episodes": eps}, f)
    grid_run, occant_run = tmp_path / "grid", tmp_path / "occant"
    grid_run.mkdir()
    occant_run.mkdir()
    for ep, cell, t in zip(eps, starts, headings):
        occ, seen = rng.random(som.shape) < 0.2, rng.random(som.shape) < 0.8
        np.savez(grid_run / f"{ep['episode_id']}.npz", occupancy=occ, seen=seen)
        np.savez(occant_run / f"{ep['episode_id']}.npz", map=np.moveaxis(to_start_frame(occ, seen, cell, t, 241), 0, -1),
                 map_resolution=0.05)
    return root, episodes, grid_run, occant_run


def test_evaluate_scores_start_centred_maps_like_grid_maps(tmp_path):
    root, episodes, grid_run, occant_run = _episodes_and_maps(tmp_path)
    evaluate(grid_run, episodes, tmp_path / "eval", data_root=root, runs={"occant": occant_run}, progress=False)
    with open(tmp_path / "eval" / "per_episode.csv") as f:
        rows = list(csv.DictReader(f))
    by_run = {run: {r["episode_id"]: r for r in rows if r["run"] == run} for run in ("grid", "occant")}
    assert len(by_run["occant"]) == 10
    for eid, row in by_run["grid"].items():
        other = by_run["occant"][eid]
        assert {k: v for k, v in row.items() if k != "run"} == {k: v for k, v in other.items() if k != "run"}


def test_evaluate_opens_a_start_centred_prediction_once(tmp_path, monkeypatch):
    """One opening per file (before: the on-grid read failed, then the shape check and the start-centred read
    opened it again, three in all)."""
    root, episodes, _, occant_run = _episodes_and_maps(tmp_path)
    opened: list[str] = []

    class Counting(predictions.NpzReader):
        def __init__(self, path, *args, **kwargs):
            opened.append(Path(path).name)
            super().__init__(path, *args, **kwargs)

    import somgen.som.io

    attrs_read: list[str] = []
    real_read_attrs = somgen.som.io.read_attrs

    def counting_attrs(path, *args, **kwargs):
        attrs_read.append(str(path))
        return real_read_attrs(path, *args, **kwargs)

    monkeypatch.setattr(predictions, "NpzReader", Counting)
    monkeypatch.setattr(somgen.som.io, "read_attrs", counting_attrs)
    import somgen.evaluation.run as run_module
    monkeypatch.setattr(run_module, "read_attrs", counting_attrs, raising=False)   # any module-level binding
    evaluate(occant_run, episodes, tmp_path / "eval", data_root=root, progress=False)
    assert len(opened) == 10 and sorted(opened) == sorted(p.name for p in occant_run.glob("*.npz"))
    assert not any(p.endswith("som.h5") for p in attrs_read)   # the SOM's grid comes from the cached floor truth


def test_the_som_grid_is_read_only_for_a_start_centred_map(tmp_path):
    """read_prediction with a StartFrame leaves the SOM grid unread for every on-grid form, and reads a
    start-centred map through it; bad start-centred files are one-line errors."""
    from somgen.errors import SomgenError
    from somgen.evaluation.predictions import StartFrame, pack_prediction, read_prediction

    def unread():
        raise AssertionError("the SOM grid was read")

    frame = StartFrame(unread, [0.0, 0.0, 0.0], 0.0)
    occ = np.zeros((6, 7), bool)
    occ[2, 3] = True
    forms = {"bool": {"occupancy": occ, "seen": occ}, "float": {"occupancy": occ.astype(np.float32), "seen": occ},
             "packed": pack_prediction({"occupancy": occ, "seen": occ})}
    for name, members in forms.items():
        np.savez(tmp_path / f"{name}.npz", **members)
        assert read_prediction(tmp_path / f"{name}.npz", (6, 7), "e", frame).occupancy.sum() == 1, name
    grid = MapGrid(-1.0, -1.0, 0.05, (6, 7))
    calls: list[int] = []

    def counted() -> MapGrid:
        calls.append(1)
        return grid

    np.savez(tmp_path / "centred.npz", map=np.zeros((9, 9, 2), np.float32))
    read_prediction(tmp_path / "centred.npz", (6, 7), "e", StartFrame(counted, [0.0, 0.0, 0.0], 0.0))
    assert calls == [1]
    for bad in ({"map": np.zeros((9, 8, 2), np.float32)}, {"map": np.zeros((9, 9, 2)), "map_resolution": [0.1, 0.2]},
                {"map": np.zeros((9, 9, 2)), "map_resolution": -1.0}):
        np.savez(tmp_path / "bad.npz", **bad)
        with pytest.raises(SomgenError):
            read_prediction(tmp_path / "bad.npz", (6, 7), "e", StartFrame(counted, [0.0, 0.0, 0.0], 0.0))
