"""``somgen demo``: the whole pipeline on a synthetic house, the first thing a new user runs.

synth house -> build-som -> manipulate (10 variants) -> episodes (custom split) -> baseline agents
(frontier, prior) -> evaluate (table, curves) -> renders, all under one output folder.
"""
from __future__ import annotations

import json
import logging
import os
import time
from pathlib import Path

log = logging.getLogger("somgen")


def demo(out_dir: str | os.PathLike = "demo-out", seed: int = 0, episodes_per_floor: int = 10, steps: int | None = None,
         policies: tuple[str, ...] = ("frontier", "prior"), jobs: int = 1, progress: bool = True) -> dict:
    """Run the pipeline end to end into ``out_dir``; returns a dict of what was written and the results.

    ``steps=None`` gives each agent the episodes' time budget (1000 steps, as in the paper).
    """
    from .agent.policies import POLICIES
    from .agent.run import run_agent
    from .atomic import write_text_atomic
    from .episodes.make import make_episodes
    from .episodes.splits import check_episodes_per_floor
    from .errors import SomgenError
    from .evaluation.run import evaluate
    from .manipulation.variants import manipulate
    from .render.som import render_som
    from .render.trajectory import render_trajectory
    from .scene.synth import synth_house
    from .som.build import build_som

    # bad settings fail now, not after minutes of building and manipulating
    from .validate import integer

    check_episodes_per_floor(integer(episodes_per_floor, "episodes_per_floor", 1, 10**6))
    if steps is not None and integer(steps, "steps", 0, 10**7) < 1:
        raise SomgenError(None, f"steps must be positive, got {steps}", "pass steps=1 or more", ("steps",))
    integer(seed, "seed", 0, 2**63 - 1)
    unknown = [p for p in policies if p not in POLICIES]
    if unknown or not policies:
        raise SomgenError(None, f"unknown policy {unknown[0]!r}" if unknown else "no policy given",
                          f"use some of {', '.join(POLICIES)}")
    out = Path(out_dir)
    times: dict[str, float] = {}
    t0 = time.perf_counter()

    def lap(name: str) -> None:
        nonlocal t0
        now = time.perf_counter()
        times[name] = round(now - t0, 2)
        t0 = now
        log.info("demo: %s done in %.1f s", name, times[name])

    scene = out / "scene" / "demo_house.glb"
    if not scene.is_file():
        synth_house(seed=seed, storeys=1, out=scene)
    lap("synth")
    soms_dir = out / "soms"
    build_som(scene, soms_dir, progress=progress, jobs=jobs)
    som_paths = sorted(soms_dir.glob("*/floor_*/som.h5"))
    lap("build-som")
    for path in som_paths:
        manipulate(path, variants=10, seed=seed, progress=progress, jobs=jobs)
    lap("manipulate")
    episodes = out / "episodes" / "custom.json.gz"
    make_episodes("custom", soms_dir, episodes, episodes_per_floor=episodes_per_floor, seed=seed, progress=progress)
    lap("episodes")
    runs = {}
    for policy in policies:
        pred = out / "predictions" / policy.replace("+", "_")
        run_agent(episodes, policy, pred, steps=steps, seed=seed, data_root=soms_dir, jobs=jobs, progress=progress)
        runs[policy] = pred
    lap("agents")
    results = evaluate(None, episodes, out / "evaluation", data_root=soms_dir, runs=runs, progress=progress)
    lap("evaluate")
    renders = out / "renders"
    written = []
    for path in som_paths:
        floor = path.parent.name
        written.append(render_som(path, renders / f"{floor}_som.png"))
        for k in range(3):
            written.append(render_som(path.parent / f"variant_{k:02d}.h5", renders / f"{floor}_variant_{k:02d}.png"))
    first = next(iter(runs.values()))
    for traj in sorted((first / "trajectories").glob("*.npz"))[:2]:
        written.append(render_trajectory(None, traj, renders / f"trajectory_{traj.stem}.png", episodes=episodes,
                                         data_root=soms_dir))
    lap("render")
    summary = {"out": str(out), "scene": str(scene), "soms": [str(p) for p in som_paths], "episodes": str(episodes),
               "predictions": {k: str(v) for k, v in runs.items()}, "evaluation": str(out / "evaluation"),
               "renders": [str(p) for p in written], "seconds": times, "results": results}
    write_text_atomic(out / "demo_summary.json", json.dumps(summary, indent=1, default=str))
    return summary
