"""Synthetic floor plans drawn straight into SOMs: rooms, doors, furniture and a hand-made outdated variant.

For the agent's tests, benchmark and example: a grid of ``rooms`` rooms of ``room_size`` metres with
0.1 m walls and a 0.9 m door in every internal wall, a few changeable objects per room, centred on a
grid of ``shape`` cells. :func:`outdated_variant` removes some objects and moves others (the real
manipulation rules live in :mod:`somgen.manipulate`); the result carries ``VariantInfo`` like a variant file.
"""
from __future__ import annotations

import numpy as np

from ..grid import MapGrid
from ..presets import load_preset
from ..som.container import SOM, VariantInfo, binarise

FURNITURE = ("chair", "table", "sofa", "cabinet", "plant")


def rooms_som(shape: tuple[int, int] = (200, 200), rooms: tuple[int, int] = (2, 2), room_size: float = 4.0,
              resolution: float = 0.05, furniture: int = 3, seed: int = 0) -> SOM:
    """A multi-room floor as a ground-truth SOM (mp3d preset) with ``furniture`` objects per room."""
    preset = load_preset("mp3d")
    rng = np.random.default_rng(seed)
    h, w = shape
    cell = int(round(room_size / resolution))
    wall_t, door = 2, int(round(0.9 / resolution))
    ph, pw = rooms[0] * cell + wall_t, rooms[1] * cell + wall_t
    if ph > h or pw > w:
        raise ValueError(f"{rooms} rooms of {room_size} m need {ph} x {pw} cells, grid is {h} x {w}")
    r0, c0 = (h - ph) // 2, (w - pw) // 2
    probs = np.zeros((h, w, len(preset)), np.float32)
    wall = np.zeros(shape, bool)
    for i in range(rooms[0] + 1):
        wall[r0 + i * cell:r0 + i * cell + wall_t, c0:c0 + pw] = True
    for j in range(rooms[1] + 1):
        wall[r0:r0 + ph, c0 + j * cell:c0 + j * cell + wall_t] = True
    mid = cell // 2
    for i in range(rooms[0]):
        for j in range(rooms[1]):
            top, left = r0 + i * cell, c0 + j * cell
            if j > 0:  # door in the wall to the left
                wall[top + mid - door // 2:top + mid + door // 2, left:left + wall_t] = False
            if i > 0:  # door in the wall above
                wall[top:top + wall_t, left + mid - door // 2:left + mid + door // 2] = False
            for k in range(furniture):
                name = FURNITURE[(i * rooms[1] + j + k) % len(FURNITURE)]
                size = rng.integers(8, 18, 2)
                # along the room's walls, clear of the doors (which are mid-wall)
                side = (k + i + j) % 4
                inner = cell - wall_t
                if side in (0, 1):
                    rr = top + wall_t + (0 if side == 0 else inner - size[0])
                    cc = left + wall_t + int(rng.integers(0, max(inner // 2 - door // 2 - size[1], 1)))
                else:
                    cc = left + wall_t + (0 if side == 2 else inner - size[1])
                    rr = top + wall_t + inner // 2 + door // 2 + int(rng.integers(0, max(inner // 2 - door // 2 - size[0], 1)))
                    rr = min(rr, top + cell - size[0])
                probs[rr:rr + size[0], cc:cc + size[1], preset.index(name)] = 1.0
    probs[wall, preset.index("wall")] = 1.0
    explorable = np.zeros(shape, bool)
    explorable[r0:r0 + ph, c0:c0 + pw] = True
    occupied = probs.sum(axis=-1) > 0.5
    grid = MapGrid.centred(0.0, 0.0, shape, resolution)
    meta = {"floor_index": 0, "floor_height": 0.0, "scene_id": "gridworld/rooms.glb", "h_max": 1.5,
            "h_obstacle": 0.2, "source_sha256": "0" * 64}
    return SOM.from_probabilities(probs, explorable, explorable & ~occupied, grid, preset, meta)


def outdated_variant(som: SOM, seed: int = 0, index: int = 0, changes: int = 3) -> SOM:
    """A variant of ``som``: ``changes`` changeable objects, alternately removed and moved within the floor."""
    from scipy import ndimage

    rng = np.random.default_rng([seed, index])
    v = som.copy()
    ops = []
    movable = som.preset.channels_with_action("removal", "displacement")
    objects = []
    for c in movable:
        labels, n = ndimage.label(binarise(som.data[..., c]), structure=np.ones((3, 3)))
        objects += [(c, labels == k) for k in range(1, n + 1)]
    order = rng.permutation(len(objects))[:changes]
    free = som.explorable & ~ndimage.binary_dilation(som.obstacles(), iterations=8)
    for n, k in enumerate(order):
        c, mask = objects[k]
        v.data[mask, c] = 0
        record = {"class": som.preset.names[c], "instance_id": int(k), "action": "removed"}
        if n % 2 == 1:
            rows, cols = np.nonzero(mask)
            hh, ww = rows.max() - rows.min() + 1, cols.max() - cols.min() + 1
            fits = ndimage.minimum_filter(free.astype(np.uint8), size=(hh, ww), mode="constant") > 0
            fits &= ~ndimage.binary_dilation(mask, iterations=int(max(hh, ww)))
            spots = np.argwhere(fits)
            if len(spots):
                cr, cc = spots[rng.integers(len(spots))]
                nr, nc = cr - hh // 2, cc - ww // 2
                v.data[nr:nr + hh, nc:nc + ww, c] = 255
                free[max(nr - 8, 0):nr + hh + 8, max(nc - 8, 0):nc + ww + 8] = False
                record["action"] = "moved"
        ops.append(record)
    v.navigable = v.explorable & ~v.obstacles()
    diff = som.obstacles().astype(np.int8) - v.obstacles().astype(np.int8)
    v.variant = VariantInfo(index, seed, "som.h5", ops, diff)
    return v
