"""Make outdated layouts of a small synthetic floor with ``somgen.manipulate`` and print what changed.

Usage: ``python examples/manipulate.py [OUT_DIR]`` (a temporary folder by default). Writes
``OUT_DIR/home/floor_0/som.h5``, ten ``variant_XX.h5`` beside it and ``manipulate_summary.json``.
"""
from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

import somgen
from somgen import SOM, MapGrid, load_preset, write_som


def small_floor() -> SOM:
    """A 6 m x 8 m room with walls, a door, a sofa carrying a cushion, a table and two chairs."""
    preset = load_preset("mp3d")
    c = len(preset)
    data = np.zeros((120, 160, c + 1), np.uint8)
    data[4:116, 4:156, c] = 255                                     # explorable
    wall = data[..., preset.index("wall")]
    wall[4:8, 4:156] = wall[112:116, 4:156] = wall[4:116, 4:8] = wall[4:116, 152:156] = 230
    wall[50:70, 152:156] = 0
    data[50:70, 152:156, preset.index("door")] = 220
    data[12:28, 14:54, preset.index("sofa")] = 230
    data[16:24, 24:34, preset.index("sofa")] = 70                  # hidden under the cushion
    data[16:24, 24:34, preset.index("cushion")] = 180
    data[60:76, 60:80, preset.index("table")] = 220
    for col in (50, 84):
        data[64:72, col:col + 8, preset.index("chair")] = 210
    grid = MapGrid(-4.0, -3.0, 0.05, (120, 160))
    navigable = data[..., c] > 127
    return SOM(data, navigable, grid, preset, {"scene_id": "example/home.glb", "floor_index": 0})


def main(out: Path) -> None:
    som_path = out / "home" / "floor_0" / "som.h5"
    write_som(som_path, small_floor())
    variants = somgen.manipulate(som_path, variants=10, seed=0, progress=False)
    for v in variants:
        changes = ", ".join(f"{op['class']} #{op['instance_id']} {op['action']}" for op in v.variant.ops)
        added, removed = int((v.variant.diff == 1).sum()), int((v.variant.diff == -1).sum())
        print(f"variant {v.variant.variant_index:02d}: {changes}  (+{added} / -{removed} cells)")
    print(f"wrote {len(variants)} variants and manipulate_summary.json to {som_path.parent}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp()))
