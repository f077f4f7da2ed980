"""The baseline agents' results of ``docs/baselines.md``, reproduced from scratch.

Two groups of homes, each run through the real pipeline: synthetic one-storey houses (``synth_house``
seeds 0, 1, 2) and three Sweet Home 3D example homes of ``../shared/data`` (``import_sweethome3d``)
-> ``build_som`` -> ``manipulate`` (10 variants) -> ``make_episodes("custom")`` (10 episodes per
floor) -> ``run_agent`` for each policy and agent seed (oracle pose unless ``--pose noisy``) ->
``somgen.evaluate`` over the group. Metrics are means over episodes (fractions; x100 in the tables),
``seen@k``/``acc@k`` are read from the evaluation's curves at step ``k`` (the same agents with a
smaller budget). Per group and policy the JSON gives the mean over agent seeds and each seed's value,
and the per-home Seen/Acc; ``--markdown`` also prints the tables of the docs.

Usage: ``python benchmarks/baselines.py [--seeds 0 1 2] [--jobs 2] [--work DIR] [--markdown]
[--sensor range|depth] [--pose oracle|noisy] [--per-floor N]`` (a ``--work`` folder is reused by a re-run).
Measured on a shared 2-core machine under a load average of 8-20, ``--jobs 2``: the range sensor, both
groups, one seed, 24 min wall (8 CPU min, workers included); the depth camera, synthetic houses, all 30
episodes, 38 min wall (11 CPU min: rendering in the agent and in the evaluator's replay of Seen); noisy
depth with ICP about twice that per episode. The JSON records ``seconds``, ``cpu_seconds`` and the load
average at start and end. ``--sensor depth`` renders
each step in the home's mesh (:mod:`somgen.agent.depth`); ``--per-floor N`` keeps the first N of each
floor's 10 episodes, to fit a time budget.
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import somgen
from somgen.episodes.make import make_episodes

POLICIES = ("random", "frontier", "prior", "frontier+prior")
SYNTH_SEEDS = (0, 1, 2)
SH3D_HOMES = ("3BedroomApartment", "2BedroomApartment", "4BedroomHouse")
METRICS = ("seen", "seen_explorable", "acc", "iou_plus", "iou_minus", "iou", "macc", "miou")
AT_STEPS = (250, 500)


def shared_data() -> Path:
    """``shared/data`` beside the clone, as ``bench_sweethome3d.py`` finds it."""
    data = Path(__file__).resolve().parents[2] / "shared" / "data"
    if not (data / "sweethome3d" / "examples").is_dir():
        sys.exit(f"baselines: {data / 'sweethome3d' / 'examples'} not found; run from a clone beside shared/")
    return data


def group_scenes(work: Path, group: str) -> Path:
    """Build the group's scenes, SOMs and variants under ``work/group`` and return its SOM folder."""
    soms = work / group / "soms"
    if group == "synthetic":
        scenes = [somgen.synth_house(seed=s, out=work / group / "scenes" / f"synth_{s}" / f"synth_{s}.glb").path
                  for s in SYNTH_SEEDS]
    else:
        examples = shared_data() / "sweethome3d" / "examples"
        scenes = [somgen.import_sweethome3d(examples / f"{h}.xml", work / group / "scenes" / f"{h}.glb", progress=False)
                  for h in SH3D_HOMES]
    for scene in scenes:
        somgen.build_som(scene, soms, progress=False)
    for path in sorted(soms.glob("*/floor_*/som.h5")):
        somgen.manipulate(path, variants=10, seed=0, progress=False)
    return soms


def curve_at(curves_csv: Path, steps: tuple[int, ...]) -> dict[str, dict[str, float]]:
    """``{run: {"seen@k": .., "acc@k": ..}}`` from curves.csv (the last snapshot at or before k)."""
    rows: dict[str, list[tuple[int, float, float]]] = {}
    with open(curves_csv, newline="") as fh:
        for r in csv.DictReader(fh):
            rows.setdefault(r["run"], []).append((int(r["step"]), float(r["seen"]), float(r["acc"])))
    out = {}
    for run, series in rows.items():
        series.sort()
        at = {}
        for k in steps:
            before = [s for s in series if s[0] <= k]
            at[f"seen@{k}"], at[f"acc@{k}"] = (before[-1][1], before[-1][2]) if before else (0.0, 0.0)
        out[run] = at
    return out


def per_home(per_episode_csv: Path) -> dict[str, dict[str, dict[str, float]]]:
    """``{run: {scene_id: {"seen": .., "acc": ..}}}``: means over each home's episodes."""
    acc: dict = {}
    with open(per_episode_csv, newline="") as fh:
        for r in csv.DictReader(fh):
            acc.setdefault(r["run"], {}).setdefault(r["scene_id"], []).append((float(r["seen"]), float(r["acc"])))
    return {run: {scene: dict(zip(("seen", "acc"), np.mean(v, axis=0).tolist())) for scene, v in homes.items()}
            for run, homes in acc.items()}


def first_per_floor(episodes: Path, k: int) -> Path:
    """An episode file with the first ``k`` episodes of every floor of ``episodes`` (beside it)."""
    import gzip

    from somgen.episodes.io import read_episodes

    kept, count = [], {}
    for ep in read_episodes(episodes):
        key = ep["info"]["som_path"]
        count[key] = count.get(key, 0) + 1
        if count[key] <= k:
            kept.append(ep)
    out = episodes.parent / f"first{k}_per_floor.json.gz"
    with gzip.open(out, "wt") as fh:
        json.dump({"episodes": kept}, fh)
    return out


def run_group(work: Path, group: str, seeds: list[int], pose: str, jobs: int, steps: int | None = None,
              sensor: str = "range", per_floor: int | None = None) -> dict:
    """Every policy and agent seed on one group; per-seed metrics and their means."""
    soms = group_scenes(work, group)
    episodes = make_episodes("custom", soms, work / group / "episodes" / "custom.json.gz", episodes_per_floor=10,
                             seed=0, progress=False)
    if per_floor is not None and per_floor < 10:
        episodes = first_per_floor(episodes, per_floor)
    per_seed: dict[str, list[dict]] = {p: [] for p in POLICIES}
    homes: dict[str, list[dict]] = {p: [] for p in POLICIES}
    for seed in seeds:
        runs = {}
        for policy in POLICIES:
            tag = f"{sensor}_{pose}_seed{seed}_steps{steps or 'T'}_n{per_floor or 10}"
            pred = work / group / "predictions" / tag / policy.replace("+", "_")
            somgen.run_agent(episodes, policy, pred, pose=pose, steps=steps, seed=seed, data_root=soms, jobs=jobs,
                             progress=False, sensor=sensor)
            runs[policy] = pred
        ev = work / group / "evaluation" / tag
        summary = somgen.evaluate(None, episodes, ev, data_root=soms, runs=runs, jobs=jobs, progress=False)
        at = curve_at(ev / "curves.csv", AT_STEPS)
        home = per_home(ev / "per_episode.csv")
        for policy in POLICIES:
            mean = summary["runs"][policy]["mean"]
            per_seed[policy].append({**{m: mean[m] for m in METRICS}, **at.get(policy, {})})
            homes[policy].append(home[policy])
    out = {"episodes": summary["runs"][POLICIES[0]]["episodes"], "policies": {}}
    for policy in POLICIES:
        keys = per_seed[policy][0].keys()
        scenes = homes[policy][0].keys()
        out["policies"][policy] = {
            "mean": {k: float(np.mean([s[k] for s in per_seed[policy]])) for k in keys},
            "seed_std": {k: float(np.std([s[k] for s in per_seed[policy]])) for k in keys},
            "per_seed": per_seed[policy],
            "per_home": {sc: {m: float(np.mean([h[sc][m] for h in homes[policy]])) for m in ("seen", "acc")}
                         for sc in scenes},
        }
    return out


def markdown(results: dict) -> str:
    """The tables of docs/baselines.md (x100, one decimal; the best of each column in bold)."""
    cols = [*METRICS, *(f"{m}@{k}" for k in AT_STEPS for m in ("seen", "acc"))]
    heads = ["Seen [%] (navigable)", "Seen [%] (explorable)", "Acc", "IoU+", "IoU-", "IoU", "mAcc", "mIoU",
             *(f"{m}@{k}" for k in AT_STEPS for m in ("Seen", "Acc"))]
    lines = []
    for group, res in results["groups"].items():
        pol = res["policies"]
        best = {c: max(pol[p]["mean"].get(c, 0.0) for p in POLICIES) for c in cols}
        lines += [f"**{group}** ({res['episodes']} episodes, agent seeds {results['seeds']}):", "",
                  "| policy | " + " | ".join(heads) + " |", "|:---|" + "---:|" * len(cols)]
        for p in POLICIES:
            cells = []
            for c in cols:
                v = pol[p]["mean"].get(c, 0.0)
                s = f"{100 * v:.1f}"
                cells.append(f"**{s}**" if np.isclose(v, best[c]) else s)
            lines.append(f"| {p} | " + " | ".join(cells) + " |")
        lines += ["", "| home | " + " | ".join(POLICIES) + " |", "|:---|" + "---:|" * len(POLICIES)]
        for scene in pol[POLICIES[0]]["per_home"]:
            lines.append(f"| {Path(scene).stem} | " + " | ".join(
                f"{100 * pol[p]['per_home'][scene]['seen']:.1f} / {100 * pol[p]['per_home'][scene]['acc']:.1f}"
                for p in POLICIES) + " |")
        lines.append("")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="agent seeds")
    ap.add_argument("--groups", nargs="+", default=["synthetic", "sweethome3d"], choices=["synthetic", "sweethome3d"])
    ap.add_argument("--pose", default="oracle", choices=["oracle", "noisy"])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--sensor", default="range", choices=["range", "depth"], help="the agents' sensor")
    ap.add_argument("--per-floor", type=int, default=None, help="use only the first N of each floor's 10 episodes")
    ap.add_argument("--steps", type=int, default=None, help="agent steps (default: the episodes' budget, 1000)")
    ap.add_argument("--work", type=Path, default=None, help="working folder (kept; default: a temporary one)")
    ap.add_argument("--markdown", action="store_true", help="also print the tables as Markdown on stderr")
    args = ap.parse_args()
    work = args.work or Path(tempfile.mkdtemp(prefix="somgen_baselines_"))
    t0 = time.perf_counter()
    load_start = [round(v, 1) for v in os.getloadavg()]
    results = {"load_average_start": load_start, "seeds": args.seeds, "pose": args.pose, "sensor": args.sensor, "steps": args.steps or "time_budget",
               "episodes_per_floor": args.per_floor or 10, "groups": {}}
    for group in args.groups:
        results["groups"][group] = run_group(work, group, args.seeds, args.pose, args.jobs, args.steps, args.sensor,
                                             args.per_floor)
    results["seconds"] = round(time.perf_counter() - t0, 1)
    usage = [resource.getrusage(who) for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)]
    results["cpu_seconds"] = round(sum(u.ru_utime + u.ru_stime for u in usage), 1)  # this process and its workers
    results["load_average_end"] = [round(v, 1) for v in os.getloadavg()]
    results["work"] = str(work)
    print(json.dumps(results, indent=1))
    if args.markdown:
        print(markdown(results), file=sys.stderr)


if __name__ == "__main__":
    main()
