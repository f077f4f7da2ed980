"""Benchmark of the baseline agents: steps per second and seconds per 1000-step episode on a 2001 x 2001 SOM.

A synthetic 4 x 4-room floor (16 m x 16 m, 48 objects) is drawn straight into a 2001 x 2001 grid (the
MP3D preset's 100 m map) and, as the baseline of the same run, into a grid that just fits it: per-step
work is cropped to the agent's surroundings and the floor's box, so the two should cost about the same.
Times are CPU seconds of one process (one core), which a busy machine does not inflate.
Prints one JSON object. Usage: ``python benchmarks/bench_agent.py [--steps 1000] [--repeat 1]``.
"""
from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import cv2

from somgen import write_som
from somgen.agent.gridworld import outdated_variant, rooms_som
from somgen.agent.run import run_agent, run_episode, world_from_soms
from somgen.agent.sim import Pose

POLICIES = ("random", "frontier", "prior", "frontier+prior")


def episode_seconds(world, policy: str, steps: int, repeat: int, pose: str = "oracle") -> float:
    """Best CPU seconds of this process over ``repeat`` episodes (CPU time: robust on a shared machine)."""
    best = float("inf")
    for k in range(repeat):
        t = time.process_time()
        run_episode(world, Pose(-6.0, -6.0, 0.3), policy, pose, steps, seed=k)
        best = min(best, time.process_time() - t)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args()
    cv2.setNumThreads(1)  # one core

    worlds = {}
    for name, shape in (("2001", (2001, 2001)), ("tight", (340, 340))):
        gt = rooms_som(shape, rooms=(4, 4), room_size=4.0, furniture=3, seed=0)
        worlds[name] = (gt, outdated_variant(gt, seed=0, changes=6))
    result = {"steps": args.steps, "map": "2001 x 2001 (5 cm), 4 x 4 rooms of 4 m", "episode_seconds": {},
              "steps_per_second": {}, "tight_grid_episode_seconds": {}, "ratio_2001_vs_tight": {}}
    world = world_from_soms(*worlds["2001"])
    tight = world_from_soms(*worlds["tight"])
    for policy in POLICIES:
        s = episode_seconds(world, policy, args.steps, args.repeat)
        s_tight = episode_seconds(tight, policy, args.steps, args.repeat)
        result["episode_seconds"][policy] = round(s, 3)
        result["steps_per_second"][policy] = round(args.steps / s, 1)
        result["tight_grid_episode_seconds"][policy] = round(s_tight, 3)
        result["ratio_2001_vs_tight"][policy] = round(s / s_tight, 2)
    result["episode_seconds"]["frontier+prior (noisy pose)"] = round(
        episode_seconds(world, "frontier+prior", args.steps, args.repeat, "noisy"), 3)
    # end to end through run_agent: reading both SOM files, the episode, writing the compressed npz files
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        gt, m0 = worlds["2001"]
        write_som(root / "h/floor_0/som.h5", gt)
        write_som(root / "h/floor_0/variant_00.h5", m0)
        import gzip

        ep = {"episode_id": "0", "scene_id": "gridworld/rooms.glb", "start_position": [-6.0, 0.0, -6.0],
              "start_rotation": [0.0, 0.0, 0.0, 1.0], "goals": [],
              "info": {"floor": 0, "variant": 0, "som_path": "h/floor_0/som.h5",
                       "manipulated_map_path": "h/floor_0/variant_00.h5", "time_budget": args.steps}}
        with gzip.open(root / "episodes.json.gz", "wt") as f:
            json.dump({"episodes": [ep]}, f)
        t, wall = time.process_time(), time.perf_counter()
        run_agent(root / "episodes.json.gz", "frontier", root / "pred", progress=False)
        result["run_agent_one_episode_seconds_with_io"] = round(time.process_time() - t, 3)
        result["run_agent_one_episode_wall_seconds_with_io"] = round(time.perf_counter() - wall, 3)
        result["prediction_file_mb"] = round((root / "pred" / "0.npz").stat().st_size / 1e6, 2)
    result["target_episode_seconds"] = 2.0
    result["meets_target"] = all(v < 2.0 for k, v in result["episode_seconds"].items())
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
