"""Benchmark of ``somgen/SpotTheDifference-v0``: reset and step time on a 2001 x 2001 map with the range sensor.

A synthetic 4 x 4-room floor (16 m x 16 m) is drawn straight into a 2001 x 2001 grid (the MP3D preset's
100 m map). The baseline of the same run is the same environment's step followed by what a naive wrapper
does instead of the windowed counts: copy the agent's full maps before the step and score the rewards with
:mod:`somgen.evaluation.rewards` on the full maps. Times are CPU seconds of one process (one core), which a
busy machine does not inflate. Prints one JSON object.
Usage: ``python benchmarks/bench_env.py [--steps 1000]``.
"""
from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from somgen import write_som
from somgen.agent.gridworld import outdated_variant, rooms_som
from somgen.env import SpotTheDifferenceEnv
from somgen.evaluation.rewards import coverage_reward, difference_reward


def big_floor(root: Path, shape: int = 2001) -> Path:
    """Write the 4 x 4-room floor on a ``shape`` x ``shape`` grid, its variant and one episode; returns the episode file."""
    import gzip

    gt = rooms_som((shape, shape), rooms=(4, 4), room_size=4.0, seed=0)
    write_som(root / "h/floor_0/som.h5", gt)
    write_som(root / "h/floor_0/variant_00.h5", outdated_variant(gt, seed=1))
    ep = {"episode_id": "0", "scene_id": "gridworld/rooms.glb", "start_position": [-6.0, 0.0, -6.0],
          "start_rotation": [0.0, 0.0, 0.0, 1.0], "goals": [],
          "info": {"floor": 0, "variant": 0, "som_path": "h/floor_0/som.h5",
                   "manipulated_map_path": "h/floor_0/variant_00.h5", "time_budget": 1000}}
    path = root / "episodes.json.gz"
    with gzip.open(path, "wt", encoding="utf-8") as f:
        json.dump({"episodes": [ep]}, f)
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=1000)
    args = ap.parse_args()
    cv2.setNumThreads(1)
    rng = np.random.default_rng(0)
    actions = rng.choice(3, size=args.steps, p=[0.6, 0.2, 0.2])
    with tempfile.TemporaryDirectory() as tmp:
        episodes = big_floor(Path(tmp))
        env = SpotTheDifferenceEnv(episodes, action_mode="low", max_steps=args.steps)
        t = time.process_time()
        env.reset(seed=0)
        first_reset = time.process_time() - t
        t = time.process_time()
        for a in actions:
            env.step(int(a))
        step = (time.process_time() - t) / args.steps
        t = time.process_time()
        env.reset(seed=0)
        reset = time.process_time() - t

        env.reset(seed=0)
        world, mapper = env.floor.world, env.floor.mapper
        t = time.process_time()
        for a in actions:
            occ0, seen0 = mapper.occupancy.copy(), mapper.seen.copy()
            env.step(int(a))
            difference_reward(occ0, mapper.occupancy, world.obstacles, world.explorable)
            coverage_reward(seen0, mapper.seen, world.explorable, 0.0025)
        naive = (time.process_time() - t) / args.steps

        genv = SpotTheDifferenceEnv(episodes, action_mode="global", max_steps=args.steps)
        genv.reset(seed=0)
        goals = rng.integers(0, 64, size=(args.steps // 25, 2))
        t = time.process_time()
        for g in goals:
            genv.step(g)
        global_step = (time.process_time() - t) / len(goals)
    print(json.dumps({
        "map": [2001, 2001], "sensor": "range 2.5 m, 90 deg", "obs": [8, 64, 64], "steps": args.steps,
        "step_ms": round(step * 1e3, 3), "naive_full_map_step_ms": round(naive * 1e3, 3),
        "naive_over_env": round(naive / step, 1), "reset_ms": round(reset * 1e3, 3),
        "first_reset_s (loads the floor)": round(first_reset, 2),
        "global_step_ms (25 low-level steps + planning)": round(global_step * 1e3, 2)}, indent=1))


if __name__ == "__main__":
    main()
