"""Benchmark of the baseline agents: steps per second and seconds per 1000-step episode on a 2001 x 2001 SOM.

A synthetic 4 x 4-room floor (16 m x 16 m, 48 objects) is drawn straight into a 2001 x 2001 grid (the
MP3D preset's 100 m map) and, as the baseline of the same run, into a grid that just fits it: per-step
work is cropped to the agent's surroundings and the floor's box, so the two should cost about the same.
Times are CPU seconds of one process (one core), which a busy machine does not inflate.

``depth``: a 1000-step ``frontier`` episode with ``--sensor depth`` (128 x 128 depth at every step, ray
cast in the mesh of ``synth_house(0)``, projected with build-som's vote) against, in the same run,
ray casting alone: the same 1001 views cast one by one from the episode's true poses. ``agent_overhead``
is (episode - ray casting) / ray casting: the agent's own work (projection, policy, planning, the
simulator) relative to the rendering; the target is at most 0.5. Wall and CPU seconds are both given
(open3d may use several threads). ``--no-depth`` skips it.
Prints one JSON object. Usage: ``python benchmarks/bench_agent.py [--steps 1000] [--repeat 1] [--no-depth]``.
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


def depth_episode(steps: int) -> dict:
    """The depth sensor's episode and ray casting alone on the same poses (see the module docstring)."""
    import numpy as np

    import somgen
    from somgen.agent.depth import depth_sensor
    from somgen.agent.run import _load_world

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        house = somgen.synth_house(seed=0, out=root / "scenes" / "synth_0" / "synth_0.glb")
        somgen.build_som(house.path, root / "soms", progress=False)
        som_path = next((root / "soms").glob("*/floor_*/som.h5"))
        somgen.manipulate(som_path, variants=1, seed=0, progress=False)
        world = _load_world(str(som_path), str(som_path.parent / "variant_00.h5"))
        sensor = depth_sensor(house.path, som_path)
        nav = np.argwhere(world.navigable & world.explorable)
        x, z = world.grid.cell_to_world(*nav[len(nav) // 2])
        t, wall = time.process_time(), time.perf_counter()
        _, traj = run_episode(world, Pose(float(x), float(z), 0.3), "frontier", "oracle", steps, seed=0, depth=sensor)
        ep_cpu, ep_wall = time.process_time() - t, time.perf_counter() - wall
        poses = [Pose(*p) for p in traj["true_pose"]]
        t, wall = time.process_time(), time.perf_counter()
        for p in poses:
            sensor.caster.cast(sensor.rays(p))
        rc_cpu, rc_wall = time.process_time() - t, time.perf_counter() - wall
    return {"steps": steps, "image": "128 x 128", "scene": "synth_house(0)",
            "episode_wall_s": round(ep_wall, 3), "episode_cpu_s": round(ep_cpu, 3),
            "raycast_alone_wall_s": round(rc_wall, 3), "raycast_alone_cpu_s": round(rc_cpu, 3),
            "agent_overhead_wall": round((ep_wall - rc_wall) / rc_wall, 3),
            "agent_overhead_cpu": round((ep_cpu - rc_cpu) / rc_cpu, 3),
            "target_overhead": 0.5, "meets_target": bool((ep_wall - rc_wall) / rc_wall <= 0.5)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--no-depth", action="store_true")
    ap.add_argument("--depth-only", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.depth_only:
        print(json.dumps({"depth": depth_episode(args.steps)}, indent=1))
        return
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
    if not args.no_depth:
        result["depth"] = depth_episode(args.steps)
    result["target_episode_seconds"] = 2.0
    result["meets_target"] = all(v < 2.0 for k, v in result["episode_seconds"].items())
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
