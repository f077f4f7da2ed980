"""Run the bundled baseline agents on a small synthetic floor and compare what they saw.

Writes a ground-truth SOM, an outdated variant and a one-episode file, runs ``frontier`` and ``prior``
with :func:`somgen.run_agent`, prints the seen area and the changed cells each one got right, and draws
the frontier agent's trajectory. Usage: ``python examples/run_agent.py [OUT_DIR]`` (default: a temporary folder).
"""
from __future__ import annotations

import gzip
import json
import sys
import tempfile
from pathlib import Path

import somgen
from somgen.agent.gridworld import outdated_variant, rooms_som
from somgen.evaluation.predictions import read_prediction
from somgen.render.trajectory import render_trajectory


def main(out: Path) -> None:
    gt = rooms_som((180, 180), rooms=(2, 3), room_size=2.8, seed=0)
    m0 = outdated_variant(gt, seed=0, changes=4)
    somgen.write_som(out / "home/floor_0/som.h5", gt)
    somgen.write_som(out / "home/floor_0/variant_00.h5", m0)
    episode = {"episode_id": "0", "scene_id": "gridworld/rooms.glb", "start_position": [-2.5, 0.0, -1.5],
               "start_rotation": [0.0, 0.0, 0.0, 1.0], "goals": [],
               "info": {"floor": 0, "variant": 0, "som_path": "home/floor_0/som.h5",
                        "manipulated_map_path": "home/floor_0/variant_00.h5", "time_budget": 1000}}
    with gzip.open(out / "episodes.json.gz", "wt") as f:
        json.dump({"episodes": [episode]}, f)

    changed = (gt.obstacles() != m0.obstacles()) & gt.explorable
    for policy in ("frontier", "prior"):
        pred_dir = somgen.run_agent(out / "episodes.json.gz", policy, out / "predictions" / policy, steps=400,
                                    seed=0, progress=False)
        p = read_prediction(pred_dir / "0.npz", gt.shape, "0")  # the agents write bit-packed maps: read them as bool
        seen, occ = p.seen, p.occupancy
        found = (changed & (occ == gt.obstacles())).sum() / changed.sum()
        print(f"{policy:9s} seen {100 * (seen & gt.explorable).sum() / gt.explorable.sum():5.1f}% of the floor, "
              f"{100 * found:5.1f}% of the changed cells right")
    png = render_trajectory(out / "home/floor_0/som.h5", out / "predictions/frontier/trajectories/0.npz",
                            out / "frontier_trajectory.png")
    print(f"trajectory drawn in {png}")


if __name__ == "__main__":
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp())
    out.mkdir(parents=True, exist_ok=True)
    main(out)
