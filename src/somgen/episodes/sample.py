"""Start positions and headings of a floor's episodes, drawn all at once per floor.

A start lies on a cell of the floor's largest 8-connected navigable component that keeps ``clearance``
metres of navigable floor around it (the component eroded by a disc); positions are cell centres moved
by a uniform sub-cell jitter, converted by :class:`MapGrid`, at ``y = floor_height``. Headings are uniform
in [0, 2 pi) and stored as Habitat's Y-axis quaternion ``[0, sin(t/2), 0, cos(t/2)]``. The random stream of
a floor comes from (seed, scene, floor) alone, so the output does not depend on processing order.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass

import cv2
import numpy as np

from ..kernels import disk
from ..grid import MapGrid
from ..windows import nonzero_window

#: Sub-cell jitter half-width in cells: strictly inside the cell, so ``world_to_cell`` gives the cell back.
JITTER = 0.45


def floor_rng(seed: int, scene: str, floor: int) -> np.random.Generator:
    """The random generator of one floor, from (seed, scene, floor) through SHA-256 and SeedSequence."""
    digest = hashlib.sha256(f"somgen-episodes/{scene}/{floor}".encode("utf-8")).digest()
    words = np.frombuffer(digest, dtype=np.uint32).tolist()
    return np.random.default_rng(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, *words]))


#: A ``(2r+1, 2r+1)`` uint8 disc kernel: offsets (i, j) with i^2 + j^2 <= r^2 (:func:`somgen.kernels.disk`).
disc = disk


def largest_component(mask: np.ndarray) -> np.ndarray:
    """The largest 8-connected component of ``mask`` (the lowest label wins a tie); empty if none."""
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    if count <= 1:
        return np.zeros(mask.shape, dtype=bool)
    biggest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    return labels == biggest


def start_mask(navigable: np.ndarray, grid: MapGrid, clearance: float) -> np.ndarray:
    """Cells a start may use: the largest navigable component, eroded by a disc of ``clearance`` metres.

    Cells outside the map count as not navigable, so no start lies within ``clearance`` of the map edge.
    The work is done on the bounding box of the navigable cells (a floor fills a fraction of a 2001 x 2001
    MP3D map), which gives the same result since everything outside it is not navigable.
    """
    mask = np.zeros(navigable.shape, dtype=bool)
    box = nonzero_window(navigable)
    if box is None:
        return mask
    crop = navigable[box]
    component = largest_component(crop)
    radius = grid.cells_for_length(clearance)
    if radius > 0:
        eroded = cv2.erode(crop.astype(np.uint8), disc(radius), borderType=cv2.BORDER_CONSTANT, borderValue=0)
        component &= eroded.astype(bool)
    mask[box] = component
    return mask


@dataclass(frozen=True)
class Starts:
    """A floor's starts: ``positions`` (n, 3) world [x, y, z], ``headings`` (n,) radians, ``cells`` (n, 2)."""

    positions: np.ndarray
    headings: np.ndarray
    cells: np.ndarray

    @property
    def rotations(self) -> np.ndarray:
        """``(n, 4)`` quaternions ``[x, y, z, w]`` of yaws about +Y."""
        return heading_quaternions(self.headings)


def heading_quaternions(headings: np.ndarray) -> np.ndarray:
    """Habitat's ``[0, sin(t/2), 0, cos(t/2)]`` for yaws ``t`` about +Y."""
    half = np.asarray(headings, dtype=np.float64) / 2.0
    q = np.zeros(half.shape + (4,))
    q[..., 1] = np.sin(half)
    q[..., 3] = np.cos(half)
    return q


def sample_starts(mask: np.ndarray, grid: MapGrid, floor_height: float, n: int, rng: np.random.Generator,
                  jitter: bool = True) -> Starts:
    """``n`` starts on distinct cells of ``mask`` (with replacement only if it has fewer than ``n`` cells)."""
    cells = np.flatnonzero(mask)
    if cells.size == 0:
        raise ValueError("no cell to sample from")
    pick = cells[rng.choice(cells.size, size=n, replace=n > cells.size)]
    rows, cols = np.divmod(pick, mask.shape[1])
    offset = rng.uniform(-JITTER, JITTER, size=(2, n)) if jitter else np.zeros((2, n))
    x, z = grid.cell_to_world(rows + offset[0], cols + offset[1])
    headings = rng.uniform(0.0, 2.0 * np.pi, size=n)
    positions = np.stack([x, np.full(n, float(floor_height)), z], axis=1)
    return Starts(positions, headings, np.stack([rows, cols], axis=1))
