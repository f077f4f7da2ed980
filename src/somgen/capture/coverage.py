"""Beyond the paper's captures: extra views where navigable floor was never observed, and tall furniture filled.

*Coverage captures.* The paper's lattice views look 0-180 degrees only, and a camera 1.25 m up with a
90 degree field of view sees no floor nearer than 1.25 m, so a WC between two walls, or the strip of a
room behind every lattice point, can stay unobserved. After the lattice captures, every navigable cell
that no view observed is looked at again: extra camera points are placed on the 0.5 m lattice shifted
by 0.25 m (halfway between the paper's points) on the navigable cells 1.25-2.5 m from an unobserved
navigable cell (where the floor there is in view) and on the unobserved cells themselves (the far
side of a small room), plus one point in every unobserved patch that has none; at most
:data:`MAX_EXTRA_POINTS` points and half as many as the lattice has (evenly thinned, deterministic),
each with all twelve headings 0, 30, ..., 330.

*Tall furniture.* A wardrobe taller than the band is seen only from the side: its cells form a ring
around cells no view observed. A hole of class c's occupied cells (``p_c > 0.5``) is filled with c
(``p_c = 1``, explorable) when c is a movable class (Removal or Displacement: furniture, never walls,
stairs or railings, whose holes are stairwells and shafts), every cell of the hole is unobserved, none
is navigable and the hole is at most :data:`MAX_FILL_M2`; holes anything saw into, or that an agent
can stand in, are left alone.
"""
from __future__ import annotations

import numpy as np

from ..grid import MapGrid
from ..holes import fill_holes

#: The headings of a coverage capture: a full turn.
ALL_HEADINGS: tuple[float, ...] = tuple(float(h) for h in range(0, 360, 30))
COVERAGE_STEP = 0.5
MAX_EXTRA_POINTS = 300
#: Nearest and farthest floor distance (m) a coverage point looks at an unobserved cell from.
NEAR, FAR = 1.25, 2.5
#: Largest hole (m2) filled as tall furniture.
MAX_FILL_M2 = 4.0


def coverage_points(window: MapGrid, navigable: np.ndarray, observed: np.ndarray, lattice_points_n: int | None = None,
                    step: float = COVERAGE_STEP, max_points: int = MAX_EXTRA_POINTS) -> np.ndarray:
    """``(N, 2)`` world ``(x, z)`` camera points for the navigable cells of ``window`` not ``observed``
    (``lattice_points_n``: the paper's lattice size, which caps N at half of it)."""
    import cv2

    from .lattice import lattice_points

    missing = navigable & ~observed
    if not missing.any():
        return np.zeros((0, 2))
    dist = cv2.distanceTransform((~missing).astype(np.uint8), cv2.DIST_L2, 5) * window.resolution
    candidates = navigable & (((dist >= NEAR) & (dist <= FAR)) | missing)
    fine = lattice_points(window, candidates, step / 2)
    odd = (np.rint(fine / (step / 2)).astype(np.int64) % 2 == 1).all(axis=1)
    pts = fine[odd]
    n, labels = cv2.connectedComponents(missing.astype(np.uint8), connectivity=8)
    if n > 1 and len(pts):
        r, c = window.world_to_cell(pts[:, 0], pts[:, 1])
        has = np.bincount(labels[r, c], minlength=n) > 0
    else:
        has = np.zeros(n, dtype=bool)
    lone = [k for k in range(1, n) if not has[k]]
    if lone:
        rows, cols = np.nonzero(labels)
        ids = labels[rows, cols]
        order = np.argsort(ids, kind="stable")
        first = np.searchsorted(ids[order], lone)
        cx, cz = window.cell_to_world(rows[order][first], cols[order][first])
        pts = np.concatenate([pts, np.stack([cx, cz], axis=1)])
    limit = max_points if lattice_points_n is None else min(max_points, max(8, lattice_points_n // 2))
    if len(pts) > limit:
        pts = pts[np.linspace(0, len(pts) - 1, limit).round().astype(np.int64)]
    return pts


def fill_tall(data: np.ndarray, navigable: np.ndarray, classes: list[int], resolution: float,
              max_fill_m2: float = MAX_FILL_M2) -> int:
    """Fill the unobserved holes of the occupied cells of each of ``classes`` (channel indices, the movable
    classes) in uint8 SOM ``data`` (explorable last) in place; returns the cells filled."""
    import cv2

    num_classes = data.shape[-1] - 1
    explorable = data[..., num_classes] > 127
    max_cells = max_fill_m2 / resolution ** 2
    filled = 0
    for c in classes:
        mask = data[..., c] > 127
        if not mask.any():
            continue
        holes = fill_holes(mask) & ~mask
        if not holes.any():
            continue
        n, labels, stats, _ = cv2.connectedComponentsWithStats(holes.astype(np.uint8), connectivity=4)
        seen = np.bincount(labels[explorable | navigable], minlength=n) > 0
        ok = ~seen & (stats[:, cv2.CC_STAT_AREA] <= max_cells)
        ok[0] = False
        cells = ok[labels]
        if cells.any():
            data[cells, :num_classes] = 0
            data[cells, c] = 255
            data[cells, num_classes] = 255
            filled += int(cells.sum())
    return filled
