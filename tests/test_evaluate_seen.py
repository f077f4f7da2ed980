"""Seen is replayed from the agent's true path (not its own mask) and reported over the navigable area."""
from __future__ import annotations

import csv
import gzip
import json

import numpy as np
import pytest

from somgen import SOM, MapGrid, VariantInfo, load_preset, write_som
from somgen.agent.gridworld import outdated_variant, rooms_som
from somgen.agent.run import run_agent
from somgen.evaluation.predictions import read_prediction
from somgen.evaluation.run import evaluate

PRESET = load_preset("mp3d")
WALL = PRESET.index("wall")
RES = 0.05


def two_rooms() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Obstacles, explorable space and navigable floor of two closed rooms side by side (no door)."""
    e = np.zeros((30, 50), bool)
    e[1:29, 1:49] = True
    walls = np.zeros_like(e)
    walls[[1, 28], 1:49] = True
    walls[1:29, [1, 48, 24]] = True
    return walls, e, e & ~walls  # left interior 26 x 22 = 572 cells, right 26 x 23 = 598


def write_floor(folder, obstacles, e, nav) -> None:
    probs = np.zeros((*e.shape, len(PRESET)), np.float32)
    probs[..., WALL] = np.where(obstacles, 1.0, 0.0)
    som = SOM.from_probabilities(probs, e, nav, MapGrid(0.0, 0.0, RES, e.shape), PRESET, {"floor_index": 0})
    folder.mkdir(parents=True)
    write_som(folder / "som.h5", som)
    variant = SOM(som.data.copy(), som.navigable, som.grid, PRESET, {"floor_index": 0},
                  VariantInfo(0, 0, "som.h5", [], np.zeros(e.shape, np.int8)))
    write_som(folder / "variant_00.h5", variant)


def write_episode(path, eid="ep", start=(0.6, 0.0, 0.72)) -> None:
    ep = {"episode_id": eid, "scene_id": "rooms/rooms.glb", "start_position": list(start),
          "start_rotation": [0.0, 0.0, 0.0, 1.0], "goals": [],
          "info": {"floor": 0, "variant": 0, "som_path": "h/floor_0/som.h5",
                   "manipulated_map_path": "h/floor_0/variant_00.h5", "time_budget": 10}}
    with gzip.open(path, "wt") as f:
        json.dump({"episodes": [ep]}, f)


@pytest.fixture()
def rooms(tmp_path):
    obstacles, e, nav = two_rooms()
    write_floor(tmp_path / "h/floor_0", obstacles, e, nav)
    write_episode(tmp_path / "episodes.json.gz")
    return tmp_path, obstacles, e, nav


def write_run(pred, obstacles, seen, poses=None, model=None) -> None:
    (pred / "trajectories").mkdir(parents=True)
    np.savez(pred / "ep.npz", occupancy=obstacles, seen=seen)
    if poses is not None:
        np.savez(pred / "trajectories" / "ep.npz", true_pose=poses)
    if model is not None:
        (pred / "run.json").write_text(json.dumps(model))


def straight_path() -> np.ndarray:
    """A straight walk along the left room's middle row (row 14), cols 4 -> 20, looking along +x."""
    cols = np.arange(4, 21)
    x, z = (cols + 0.5) * RES, np.full(len(cols), 14.5 * RES)
    return np.stack([x, z, np.full(len(cols), -np.pi / 2)], axis=1)


def row(out):
    with open(out / "per_episode.csv", newline="") as f:
        return next(csv.DictReader(f))


def test_seen_from_a_straight_path_equals_the_hand_count_and_ignores_the_agents_mask(rooms, tmp_path):
    root, obstacles, e, nav = rooms
    model = {"sensor": "range", "sensor_range": 3.0, "hfov": 360.0}
    results = {}
    for name, mask in (("claims_all", np.ones(e.shape, bool)), ("claims_none", np.zeros(e.shape, bool))):
        write_run(tmp_path / name, obstacles, mask, straight_path(), model)
        out = tmp_path / f"eval_{name}"
        evaluate(tmp_path / name, root / "episodes.json.gz", out, progress=False)
        results[name] = row(out)
    for r in results.values():
        assert r["seen_source"] == "true path"
        # the closed left room: its whole floor (572 cells) of the 572 + 598 navigable cells
        assert float(r["seen"]) == pytest.approx(572 / 1170, abs=1e-6)
        assert int(r["seen_navigable"]) == 572 and int(r["navigable"]) == 1170
        # explorable: that floor and the room's 100 wall cells (24 + 24 + 26 + 26), nothing of the right room
        assert int(r["seen_cells"]) == 572 + 100 and int(r["explorable"]) == 28 * 48
    table = (tmp_path / "eval_claims_all" / "table.md").read_text()
    assert "| claims_all | 48.9 |" in table and "(Seen self-reported)" not in table


def test_without_a_trajectory_the_agents_mask_is_used_and_marked(rooms, tmp_path):
    root, obstacles, e, nav = rooms
    write_run(tmp_path / "agent", obstacles, np.ones(e.shape, bool))
    out = tmp_path / "eval"
    evaluate(tmp_path / "agent", root / "episodes.json.gz", out, progress=False)
    r = row(out)
    assert r["seen_source"] == "self-reported" and float(r["seen"]) == 1.0
    assert float(r["seen_explorable"]) == 1.0
    assert "| agent (Seen self-reported) | 100.0 | 100.0 |" in (out / "table.md").read_text()


def test_replay_reproduces_an_oracle_range_agents_own_mask(tmp_path):
    gt = rooms_som((140, 140), rooms=(2, 2), room_size=3.0, seed=4)
    write_som(tmp_path / "h/floor_0/som.h5", gt)
    write_som(tmp_path / "h/floor_0/variant_00.h5", outdated_variant(gt, seed=1))
    write_episode(tmp_path / "episodes.json.gz", "0", (-1.5, 0.0, -1.5))
    pred = run_agent(tmp_path / "episodes.json.gz", "frontier", tmp_path / "pred", steps=150, progress=False)
    own = read_prediction(pred / "0.npz", gt.shape, "0").seen & gt.explorable
    nav = gt.navigable & gt.explorable
    summary = evaluate(pred, tmp_path / "episodes.json.gz", tmp_path / "eval", progress=False)
    r = row(tmp_path / "eval")
    assert r["seen_source"] == "true path"
    assert int(r["seen_cells"]) == int(own.sum()) and int(r["seen_navigable"]) == int((own & nav).sum())
    assert summary["runs"]["pred"]["seen_self_reported"] == 0
