"""Benchmark of the baseline agents: steps per second and seconds per 1000-step episode on a 2001 x 2001 SOM.

A synthetic 4 x 4-room floor (16 m x 16 m, 48 objects) is drawn straight into a 2001 x 2001 grid (the
MP3D preset's 100 m map) and, as the baseline of the same run, into a grid that just fits it: per-step
work is cropped to the agent's surroundings and the floor's box, so the two should cost about the same.
Times are CPU seconds of one process (one core), which a busy machine does not inflate.

``depth``: a 1000-step ``frontier`` episode with ``--sensor depth`` (128 x 128 depth at every step, ray
cast in the mesh of ``synth_house(0)``, projected with build-som's vote) against, in the same run,
ray casting alone: the same 1001 views cast one by one from the episode's true poses. ``agent_overhead``
is (episode - ray casting) / ray casting: the agent's own work (projection, policy, planning, the
simulator, recording) relative to the rendering; the target is at most 0.5. ``agent_overhead_in_episode_cpu``
is the same ratio inside each episode (the sensor's rendering timed where the episode calls it), which a
busy machine, slowing rendering and the rest alike, disturbs less. The projection's cost per
step, the rest's and ICP's (the same episode under noisy pose) are separated; best CPU seconds of
``--repeat-depth`` interleaved runs, with the load average. ``--no-depth`` skips it.
Prints one JSON object. Usage: ``python benchmarks/bench_agent.py [--steps 1000] [--repeat 1] [--repeat-depth 3] [--no-depth | --depth-only]``.
"""
from __future__ import annotations

import argparse
import contextlib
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


def depth_episode(steps: int, repeat: int = 3) -> dict:
    """The depth sensor's episode against ray casting alone on the same poses (see the module docstring).

    Interleaved ``repeat`` times, best CPU seconds of each: the full ``frontier`` episode (oracle pose),
    ray casting alone on its 1001 true poses, ray casting plus the mapper's projection of each image into
    the map (so the projection's share and the rest, policy, planning, simulator and recording, are
    separated), and the same episode under noisy pose with ICP correction.
    """
    import os

    import numpy as np

    import somgen
    from somgen.agent.depth import depth_sensor
    from somgen.agent.mapper import Mapper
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
        start = Pose(float(x), float(z), 0.3)
        rendering = _time_rendering(sensor)
        run_episode(world, start, "frontier", "oracle", 20, seed=0, depth=sensor)  # warm: BVH, caches
        best = {"episode": float("inf"), "raycast": float("inf"), "raycast_projection": float("inf"),
                "episode_noisy_icp": float("inf"), "icp": float("inf")}
        wall = {"episode": float("inf"), "raycast": float("inf")}   # best of the repeats, like the CPU seconds
        in_episode = float("inf")  # the agent's own work / rendering inside one episode (same conditions)
        for _ in range(max(int(repeat), 1)):
            rendering[0] = 0.0
            t, w = time.process_time(), time.perf_counter()
            _, traj = run_episode(world, start, "frontier", "oracle", steps, seed=0, depth=sensor)
            best["episode"], wall["episode"] = (min(best["episode"], time.process_time() - t),
                                                 min(wall["episode"], time.perf_counter() - w))
            in_episode = min(in_episode, (time.process_time() - t - rendering[0]) / rendering[0])
            poses = [Pose(*p) for p in traj["true_pose"]]
            t, w = time.process_time(), time.perf_counter()
            for p in poses:
                sensor.cast(p)
            best["raycast"], wall["raycast"] = (min(best["raycast"], time.process_time() - t),
                                                 min(wall["raycast"], time.perf_counter() - w))
            mapper = Mapper(world.initial)
            t = time.process_time()
            for p in poses:
                sensor.map_into(mapper, sensor.observe(p), world.grid, p)
            best["raycast_projection"] = min(best["raycast_projection"], time.process_time() - t)
            t = time.process_time()
            with _timed_icp() as icp:
                run_episode(world, start, "frontier", "noisy", steps, seed=0, depth=sensor)
            best["episode_noisy_icp"] = min(best["episode_noisy_icp"], time.process_time() - t)
            best["icp"] = min(best["icp"], icp[0])
    rc = best["raycast"]
    overhead = (best["episode"] - rc) / rc
    return {"steps": steps, "image": "128 x 128", "scene": "synth_house(0)", "repeat": repeat,
            **{f"{k}_cpu_s": round(v, 3) for k, v in best.items()},
            "episode_wall_s": round(wall["episode"], 3), "raycast_alone_wall_s": round(wall["raycast"], 3),
            "projection_per_step_ms": round((best["raycast_projection"] - rc) / len(poses) * 1e3, 3),
            "rest_per_step_ms": round((best["episode"] - best["raycast_projection"]) / len(poses) * 1e3, 3),
            "icp_per_step_ms": round(best["icp"] / len(poses) * 1e3, 3),   # ScanMatcher.correct alone
            # the noisy episode's whole extra cost (ICP, and the other trajectory it drives)
            "noisy_minus_oracle_per_step_ms": round((best["episode_noisy_icp"] - best["episode"]) / len(poses) * 1e3, 3),
            "agent_overhead_cpu": round(overhead, 3),
            "agent_overhead_wall": round((wall["episode"] - wall["raycast"]) / wall["raycast"], 3),
            "agent_overhead_in_episode_cpu": round(in_episode, 3),
            "target_overhead": 0.5, "meets_target": bool(overhead <= 0.5),
            "load_average": [round(v, 1) for v in os.getloadavg()]}


def _time_rendering(sensor) -> list[float]:
    """Make ``sensor.render`` add its CPU seconds to the returned one-element list: the rendering inside an
    episode, so that the agent's own work is also measured against it in the same run of the same episode
    (a busy machine slows both alike)."""
    total = [0.0]
    render = sensor.render

    def timed(*args, **kwargs):
        t = time.process_time()
        try:
            return render(*args, **kwargs)
        finally:
            total[0] += time.process_time() - t

    sensor.render = timed
    return total


@contextlib.contextmanager
def _timed_icp():
    """Within the block, every ``ScanMatcher.correct`` (the ICP correction) adds its CPU seconds to the
    yielded one-element list."""
    from somgen.agent.correction import ScanMatcher

    total = [0.0]
    correct = ScanMatcher.correct

    def timed(self, *args, **kwargs):
        t = time.process_time()
        try:
            return correct(self, *args, **kwargs)
        finally:
            total[0] += time.process_time() - t

    ScanMatcher.correct = timed  # type: ignore[method-assign]
    try:
        yield total
    finally:
        ScanMatcher.correct = correct  # type: ignore[method-assign]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--no-depth", action="store_true")
    ap.add_argument("--repeat-depth", type=int, default=3, help="interleaved repeats of the depth measurements")
    ap.add_argument("--depth-only", action="store_true",
                    help="only the depth-camera episode (agent's own work against its rendering)")
    args = ap.parse_args()
    cv2.setNumThreads(1)  # one core
    if args.depth_only:
        print(json.dumps({"depth": depth_episode(args.steps, args.repeat_depth)}, indent=1))
        return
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
        result["depth"] = depth_episode(args.steps, args.repeat_depth)
    result["target_episode_seconds"] = 2.0
    result["meets_target"] = all(v < 2.0 for k, v in result["episode_seconds"].items())
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
