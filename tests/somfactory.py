"""Small SOMs with known content, shared by the foundation tests."""
from __future__ import annotations

import numpy as np

from somgen import SOM, MapGrid, VariantInfo, load_preset


def box_som(shape=(60, 80), preset="mp3d") -> SOM:
    """A walled room with a sofa, a cushion on it and a chair; explorable inside the walls."""
    p = load_preset(preset)
    h, w = shape
    probs = np.zeros((h, w, len(p)), np.float32)
    wall = np.zeros(shape, bool)
    wall[5, 5:75] = wall[54, 5:75] = True
    wall[5:55, 5] = wall[5:55, 74] = True
    probs[wall, p.index("wall")] = 1.0
    probs[20:30, 20:40, p.index("sofa")] = 0.9
    probs[22:26, 24:28, p.index("cushion")] = 0.6
    probs[40:44, 50:54, p.index("chair")] = 1.0
    explorable = np.zeros(shape, bool)
    explorable[5:55, 5:75] = True
    navigable = explorable & ~wall
    navigable[18:32, 18:42] = False
    navigable[38:46, 48:56] = False
    grid = MapGrid(-2.0, -1.5, 0.05, shape)
    return SOM.from_probabilities(probs, explorable, navigable, grid, p,
                                  {"floor_index": 0, "floor_height": 0.0, "scene_id": "box/box.glb",
                                   "h_max": 1.5, "h_obstacle": 0.2, "source_sha256": "0" * 64,
                                   "capture": {"headings": [0, 30, 60, 90, 120, 150, 180], "step": 0.5}})


def variant_of(som: SOM, index: int = 0) -> SOM:
    """The room without its chair, as a variant file would carry it."""
    v = som.copy()
    chair = v.preset.index("chair")
    cells = v.data[..., chair] > 0
    v.data[cells, chair] = 0
    diff = som.obstacles().astype(np.int8) - v.obstacles().astype(np.int8)
    v.variant = VariantInfo(index, 7, "som.h5", [{"class": "chair", "instance_id": 1, "action": "removed"}], diff)
    return v
