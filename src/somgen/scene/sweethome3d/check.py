"""Check an imported Sweet Home 3D home against the SOMs built from it.

For every piece of a movable class (action ``removal``, ``displacement`` or ``overlap_removal``)
whose box crosses a floor's obstacle band (``h_obstacle`` .. ``h_max`` above the floor), the piece is
*found* when some cell of its plan footprint holds its class with ``p >= tau`` in the SOM of its level.
The import report (``<stem>.import.json``) says each piece's class, level, centre, size and angle.
"""
from __future__ import annotations

import numpy as np

from ...som.container import SOM

MOVABLE_ACTIONS = ("removal", "displacement", "overlap_removal")


def footprint(som: SOM, centre_xz, width: float, depth: float, angle: float) -> np.ndarray:
    """``(H, W)`` bool: cells whose centre lies in the piece's rotated ``width x depth`` rectangle
    (at least the cell under its centre)."""
    grid = som.grid
    c, s = np.cos(angle), np.sin(angle)
    half = 0.5 * (abs(width * c) + abs(depth * s)), 0.5 * (abs(width * s) + abs(depth * c))
    lo = grid.world_to_cell(centre_xz[0] - half[0], centre_xz[1] - half[1])
    hi = grid.world_to_cell(centre_xz[0] + half[0], centre_xz[1] + half[1])
    r0, c0 = max(int(lo[0]), 0), max(int(lo[1]), 0)
    r1, c1 = min(int(hi[0]), grid.shape[0] - 1), min(int(hi[1]), grid.shape[1] - 1)
    mask = np.zeros(grid.shape, bool)
    if r1 >= r0 and c1 >= c0:
        rows, cols = np.mgrid[r0:r1 + 1, c0:c1 + 1]
        x, z = grid.cell_to_world(rows, cols)
        dx, dz = x - centre_xz[0], z - centre_xz[1]
        u, v = dx * c + dz * s, -dx * s + dz * c
        mask[r0:r1 + 1, c0:c1 + 1] = (np.abs(u) <= width / 2) & (np.abs(v) <= depth / 2)
    rc, cc = grid.world_to_cell(centre_xz[0], centre_xz[1])
    if grid.contains(rc, cc):
        mask[int(rc), int(cc)] = True
    return mask


def check_pieces(report: dict, soms: list[SOM], tau: float = 0.5) -> dict:
    """Which movable pieces of an import report are found in the SOMs of their levels.

    ``soms`` are the SOMs of the report's levels with rooms, by ``floor_index``. Returns counts, the
    fraction found, and the node names missed or outside every band.
    """
    by_floor = {int(som.meta["floor_index"]): som for som in soms}
    checked, found, missed, out_of_band = 0, 0, [], []
    for piece in report["pieces"]:
        som = by_floor.get(report["levels"][piece["level"]]["floor_index"])
        if som is None:
            continue
        cls = som.preset.get(piece["class"])
        if cls is None or som.preset.classes[cls].action not in MOVABLE_ACTIONS:
            continue
        bottom = piece["bottom_y"] - float(som.meta["floor_height"])
        top = bottom + piece["size_wdh"][2]
        if bottom > float(som.meta["h_max"]) or top < float(som.meta["h_obstacle"]):
            out_of_band.append(piece["node"])
            continue
        checked += 1
        mask = footprint(som, piece["center_xz"], piece["size_wdh"][0], piece["size_wdh"][1], piece["angle"])
        if np.any(som.channel(cls)[mask] >= tau):
            found += 1
        else:
            missed.append(piece["node"])
    return {"checked": checked, "found": found, "fraction": found / checked if checked else 1.0,
            "missed": missed, "out_of_band": out_of_band}
