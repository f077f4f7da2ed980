"""Learned agents (PPO on CR, DR and CR+DR) beside the four baselines on held-apart houses.

Houses go through the real pipeline (``synth_house`` / ``import_sweethome3d`` -> ``build_som`` ->
``manipulate`` (10 variants) -> ``make_episodes("custom")``):

- training: synthetic houses of seeds 10, 11, 12 and the Sweet Home 3D ``2BedroomApartment``;
- test (never seen in training): synthetic houses of seeds 0 and 1 and ``3BedroomApartment``.

Each reward trains one PPO agent (``somgen.learn.train``, the paper's hyperparameters, global action mode:
a goal every 25 steps on a G x G grid, G = ``--obs-size``) for ``--steps`` global steps on
``--n-envs`` environments with ``--train-seed``; the budget is what one CPU core does in a few minutes, far
from the paper's 6.5 M frames. Every agent (learned and baseline, seed 0, oracle pose, 1000-step
episodes) then runs the test episodes and ``somgen.evaluate`` scores them in one table. Prints JSON;
``--write-docs`` replaces the block between the ``learned`` markers of docs/baselines.md with the table.

Usage: ``python benchmarks/learned.py [--steps 2000] [--obs-size 32] [--work DIR] [--write-docs]``
(a ``--work`` folder is reused by a re-run: houses, models and predictions are kept).
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import somgen
from somgen.episodes.make import make_episodes
from somgen.learn.train import train

BASELINES = ("random", "frontier", "prior", "frontier+prior")
REWARDS = ("cr", "dr", "cr+dr")
SPLITS = {"train": {"synthetic": (10, 11, 12), "sweethome3d": ("2BedroomApartment",)},
          "test": {"synthetic": (0, 1), "sweethome3d": ("3BedroomApartment",)}}
METRICS = (("seen", "Seen [%]"), ("acc", "Acc"), ("iou_plus", "IoU+"), ("iou_minus", "IoU-"), ("iou", "IoU"),
           ("macc", "mAcc"), ("miou", "mIoU"))
DOCS = Path(__file__).resolve().parents[1] / "docs" / "baselines.md"
START, END = "<!-- learned:start -->", "<!-- learned:end -->"


def split_episodes(work: Path, split: str, per_floor: int) -> tuple[Path, Path]:
    """Build the split's houses, SOMs and variants under ``work/split``; returns (episode file, SOM folder)."""
    soms = work / split / "soms"
    episodes = work / split / "episodes.json.gz"
    if episodes.is_file():
        return episodes, soms
    if not list(soms.glob("*/floor_*/variant_09.h5")):
        data = Path(__file__).resolve().parents[2] / "shared" / "data" / "sweethome3d" / "examples"
        scenes = [somgen.synth_house(seed=s, out=work / split / "scenes" / f"synth_{s}" / f"synth_{s}.glb").path
                  for s in SPLITS[split]["synthetic"]]
        scenes += [somgen.import_sweethome3d(data / f"{h}.xml", work / split / "scenes" / f"{h}.glb", progress=False)
                   for h in SPLITS[split]["sweethome3d"]]
        for scene in scenes:
            somgen.build_som(scene, soms, progress=False)
        for path in sorted(soms.glob("*/floor_*/som.h5")):
            somgen.manipulate(path, variants=10, seed=0, progress=False, overwrite=True)
    make_episodes("custom", soms, episodes, episodes_per_floor=per_floor, seed=0, progress=False)
    return episodes, soms


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=2000, help="PPO steps (global goals) per agent")
    ap.add_argument("--obs-size", type=int, default=32, help="G: observation side and goal grid")
    ap.add_argument("--n-envs", type=int, default=2)
    ap.add_argument("--train-seed", type=int, default=0)
    ap.add_argument("--episodes-per-floor", type=int, default=10)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--work", type=Path, default=Path(tempfile.gettempdir()) / "somgen_learned")
    ap.add_argument("--write-docs", action="store_true", help="write the table into docs/baselines.md")
    args = ap.parse_args()
    t0 = time.perf_counter()
    train_eps, train_soms = split_episodes(args.work, "train", args.episodes_per_floor)
    test_eps, test_soms = split_episodes(args.work, "test", args.episodes_per_floor)
    build_s = time.perf_counter() - t0
    train_s, runs = {}, {}
    for reward in REWARDS:
        run = args.work / "runs" / reward.replace("+", "_")
        t = time.process_time()
        if not (run / "model.zip").is_file():
            train(train_eps, run, reward=reward, steps=args.steps, seed=args.train_seed, data_root=train_soms,
                  n_envs=args.n_envs, obs_size=args.obs_size, local_scale=8, checkpoint_every=10 ** 9)
        train_s[reward] = round(time.process_time() - t, 1)
        runs[reward.upper()] = f"learned:{run / 'model.zip'}"
    runs.update({p: p for p in BASELINES})
    folders = {}
    for name, policy in runs.items():
        pred = args.work / "predictions" / name.replace("+", "_")
        somgen.run_agent(test_eps, policy, pred, seed=0, data_root=test_soms, jobs=args.jobs, progress=False)
        folders[name] = pred
    summary = somgen.evaluate(None, test_eps, args.work / "evaluation", data_root=test_soms, runs=folders,
                              jobs=args.jobs, progress=False, overwrite=True)
    means = {name: summary["runs"][name]["mean"] for name in folders}
    results = {"train": {k: list(v) for k, v in SPLITS["train"].items()},
               "test": {k: list(v) for k, v in SPLITS["test"].items()},
               "test_episodes": summary["runs"]["random"]["episodes"], "steps": args.steps,
               "frames_per_agent": args.steps * 25, "obs_size": args.obs_size, "n_envs": args.n_envs,
               "train_seed": args.train_seed, "train_cpu_s": train_s, "build_s": round(build_s, 1),
               "total_s": round(time.perf_counter() - t0, 1), "mean": means}
    print(json.dumps(results, indent=1))
    if args.write_docs:
        write_docs(results)


def table(results: dict) -> str:
    """The Markdown table (x100, one decimal, the best of each column in bold)."""
    means = results["mean"]
    best = {k: max(m.get(k, 0.0) for m in means.values()) for k, _ in METRICS}
    lines = ["| agent | " + " | ".join(h for _, h in METRICS) + " |", "|:---|" + "---:|" * len(METRICS)]
    for name, m in means.items():
        cells = [f"**{100 * m.get(k, 0.0):.1f}**" if m.get(k, 0.0) == best[k] else f"{100 * m.get(k, 0.0):.1f}"
                 for k, _ in METRICS]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_docs(results: dict) -> None:
    text = DOCS.read_text()
    if START not in text or END not in text:
        sys.exit(f"learned: {DOCS} has no {START} ... {END} block")
    cpu = ", ".join(f"{k.upper()} {v / 60:.1f} min" for k, v in results["train_cpu_s"].items())
    block = "\n".join([
        START,
        (f"Test: {results['test_episodes']} episodes on held-apart houses (synthetic seeds "
         f"{results['test']['synthetic']}, {', '.join(results['test']['sweethome3d'])}); agent seed 0, oracle pose, "
         f"1000 steps. Learned agents: PPO, {results['steps']} global steps x 25 = {results['frames_per_agent']} "
         f"frames each, G = {results['obs_size']}, {results['n_envs']} environments, training seed "
         f"{results['train_seed']}; training CPU time {cpu}. Produced by `python benchmarks/learned.py --write-docs`."),
        "", table(results), END])
    head, rest = text.split(START, 1)
    DOCS.write_text(head + block + rest.split(END, 1)[1])


if __name__ == "__main__":
    main()
