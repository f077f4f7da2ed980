"""Write Spot the Difference episodes for two small synthetic floors with somgen's Python API.

Usage: python examples/make_episodes.py [OUT_DIR]   (default: a temporary folder)

It lays out SOMs the way ``somgen build-som`` and ``somgen manipulate`` do
(``<scene>/floor_<k>/som.h5`` + ``variant_00.h5 .. variant_09.h5``), then calls
``somgen.make_episodes("custom", ...)`` and prints a few episodes.
"""
from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

import somgen
from somgen import SOM, MapGrid, VariantInfo, write_som
from somgen.presets import ClassSpec, Preset

PRESET = Preset("example", (ClassSpec("wall", "no_op", (0, 0, 0)), ClassSpec("chair", "removal", (220, 40, 40))))


def write_floor(root: Path, scene: str, floor: int, height: float) -> None:
    """A 4 m x 5 m room with a table in the middle, and ten (here identical) variants."""
    shape = (100, 120)
    navigable = np.zeros(shape, bool)
    navigable[10:90, 10:110] = True
    navigable[40:60, 50:70] = False
    probs = np.zeros(shape + (2,), np.float32)
    probs[~navigable, 0] = 1.0
    grid = MapGrid(-3.0, -2.5, 0.05, shape)
    som = SOM.from_probabilities(probs, np.ones(shape, bool), navigable, grid, PRESET,
                                 {"floor_index": floor, "floor_height": height, "scene_id": f"example/{scene}.glb"})
    folder = root / scene / f"floor_{floor}"
    write_som(folder / "som.h5", som)
    for k in range(10):
        variant = som.copy()
        variant.variant = VariantInfo(k, 0, "som.h5", [], np.zeros(shape, np.int8))
        write_som(folder / f"variant_{k:02d}.h5", variant)


def main(out: Path) -> None:
    soms = out / "soms"
    write_floor(soms, "house", 0, 0.0)
    write_floor(soms, "house", 1, 2.8)
    path = somgen.make_episodes("custom", soms, out / "episodes" / "custom.json.gz", episodes_per_floor=20,
                                seed=0, progress=False)
    episodes = somgen.read_episodes(path)
    print(f"{len(episodes)} episodes written to {path}")
    for e in episodes[:3]:
        print(e["episode_id"], e["start_position"], e["start_rotation"], e["info"]["manipulated_map_path"])


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp()))
