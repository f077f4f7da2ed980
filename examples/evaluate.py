"""Score predictions with somgen's evaluation API, and use the metrics and rewards directly.

Builds a tiny floor (SOM + one outdated variant written with write_som), a one-episode Habitat file and
two prediction folders, then runs ``somgen.evaluate`` and prints the paper-style table.

Usage: ``python examples/evaluate.py [OUT_DIR]`` (default: a temporary folder).
"""
from __future__ import annotations

import gzip
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

import somgen
from somgen import SOM, MapGrid, VariantInfo, load_preset, write_som
from somgen.evaluation.metrics import change_metrics
from somgen.evaluation.predictions import read_prediction
from somgen.evaluation.rewards import DifferenceReward, coverage_reward


def build(root: Path) -> Path:
    """A 20 x 20 floor whose outdated map lacks a 3 x 3 chair and still shows a removed 2 x 4 table."""
    preset = load_preset("gibson")
    grid = MapGrid(0.0, 0.0, 0.05, (20, 20))
    explorable = np.zeros((20, 20), bool)
    explorable[2:18, 2:18] = True
    probs = np.zeros((20, 20, len(preset)), np.float32)
    probs[5:8, 5:8, preset.index("chair")] = 0.9
    som = SOM.from_probabilities(probs, explorable, explorable, grid, preset, {"floor_index": 0})
    old = probs.copy()
    old[5:8, 5:8] = 0.0
    old[12:14, 10:14, preset.index("chair")] = 0.9
    variant = SOM.from_probabilities(old, explorable, explorable, grid, preset, {"floor_index": 0})
    variant.variant = VariantInfo(0, 0, "som.h5", [], som.obstacles().astype(np.int8) - variant.obstacles().astype(np.int8))
    floor = root / "soms" / "house" / "floor_0"
    floor.mkdir(parents=True, exist_ok=True)
    write_som(floor / "som.h5", som)
    write_som(floor / "variant_00.h5", variant)
    episode = {"episode_id": "0", "scene_id": "house/house.glb", "start_position": [0.5, 0.0, 0.5],
               "start_rotation": [0, 0, 0, 1], "goals": [],
               "info": {"floor": 0, "variant": 0, "time_budget": 1000, "som_path": "soms/house/floor_0/som.h5",
                        "manipulated_map_path": "soms/house/floor_0/variant_00.h5"}}
    ep_file = root / "episodes" / "test.json.gz"
    ep_file.parent.mkdir(exist_ok=True)
    with gzip.open(ep_file, "wt") as f:
        json.dump({"episodes": [episode]}, f)

    gt, m0 = som.occupancy(), variant.occupancy()
    seen = np.zeros((20, 20), bool)
    seen[:, :10] = True  # the agent saw the chair's half of the floor
    found = np.where(seen, gt, m0)
    for name, occ, s in (("half", found, seen), ("oracle", gt, explorable)):
        (root / "preds" / name).mkdir(parents=True, exist_ok=True)
        steps = np.array([250, 500])
        np.savez_compressed(root / "preds" / name / "0.npz", occupancy=occ, seen=s, steps=steps,
                            occupancy_steps=np.stack([m0, occ]), seen_steps=np.stack([s & False, s]))
    return ep_file


def main(out: Path) -> None:
    ep_file = build(out)
    summary = somgen.evaluate(None, ep_file, out / "report", runs={"half": out / "preds/half", "oracle": out / "preds/oracle"},
                              progress=False)
    print((out / "report" / "table.md").read_text())
    print("changed cells:", summary["runs"]["half"]["changed_cells"])

    # the same metrics on arrays, and the training rewards
    gt = somgen.read_som(out / "soms/house/floor_0/som.h5")
    m0 = somgen.read_som(out / "soms/house/floor_0/variant_00.h5")
    pred = read_prediction(out / "preds/half/0.npz", gt.shape, "0")  # any stored form, as bool maps
    m = change_metrics(gt.occupancy(), m0.occupancy(), pred.occupancy, gt.explorable, pred.seen)
    print(f"Acc {100 * m['acc']:.1f}  IoU+ {100 * m['iou_plus']:.1f}  IoU- {100 * m['iou_minus']:.1f}  mAcc {100 * m['macc']:.1f}")
    reward = DifferenceReward(gt.occupancy(), gt.explorable)
    reward.reset(m0.occupancy())
    print("difference reward for the final map:", reward(pred.occupancy))
    print("coverage reward (m^2):", coverage_reward(np.zeros_like(pred.seen), pred.seen, gt.explorable, 0.05 ** 2))


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp()))
