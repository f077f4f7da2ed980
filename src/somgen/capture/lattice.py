"""Capture poses: the paper's axis-aligned lattice of navigable points, times a fan of headings.

The lattice is made of world points whose x and z are exact multiples of ``step`` (0.5 m), so it does not
depend on the map grid; a point is kept when the grid cell containing it is navigable. At each point the
camera stands ``camera_height`` above the floor and takes one view per heading (0, 30, ..., 180 degrees by
default, paper section III-B). Views are ordered point by point in raster order (z, then x), headings in
the given order within a point.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..grid import MapGrid

#: The paper's headings: 0 to 180 degrees in steps of 30.
DEFAULT_HEADINGS: tuple[float, ...] = (0.0, 30.0, 60.0, 90.0, 120.0, 150.0, 180.0)
#: The paper's lattice step in metres.
LATTICE_STEP = 0.5


@dataclass(frozen=True)
class Captures:
    """The views of one floor: ``positions`` ``(V, 3)`` camera centres and ``headings`` ``(V,)`` degrees."""

    positions: np.ndarray
    headings: np.ndarray
    points: np.ndarray  # (N, 2) lattice points (x, z)

    def __len__(self) -> int:
        return len(self.headings)


def lattice_points(grid: MapGrid, navigable: np.ndarray, step: float = LATTICE_STEP) -> np.ndarray:
    """``(N, 2)`` world ``(x, z)`` of the lattice points ``(i * step, k * step)`` on navigable cells.

    Ordered by z then x. Points lie exactly on multiples of ``step`` (integer times step in float64).
    """
    if not step > 0:
        raise ValueError(f"lattice step must be positive, got {step}")
    xmin, zmin, xmax, zmax = grid.extent
    ii = np.arange(np.ceil(xmin / step), np.floor(xmax / step) + 1, dtype=np.int64)
    kk = np.arange(np.ceil(zmin / step), np.floor(zmax / step) + 1, dtype=np.int64)
    k, i = np.meshgrid(kk, ii, indexing="ij")
    x, z = i.ravel() * step, k.ravel() * step
    row, col = grid.world_to_cell(x, z)
    inside = grid.contains(row, col)
    keep = np.zeros(len(x), dtype=bool)
    keep[inside] = np.asarray(navigable, dtype=bool)[row[inside], col[inside]]
    return np.stack([x[keep], z[keep]], axis=1)


def capture_poses(grid: MapGrid, navigable: np.ndarray, floor_y: float, camera_height: float = 1.25,
                  headings: npt.ArrayLike = DEFAULT_HEADINGS, step: float = LATTICE_STEP) -> Captures:
    """All views of a floor: every lattice point on a navigable cell, at every heading."""
    points = lattice_points(grid, navigable, step)
    hd = np.asarray(headings, dtype=np.float64).reshape(-1)
    n, m = len(points), len(hd)
    positions = np.empty((n, 3))
    positions[:, 0], positions[:, 1], positions[:, 2] = points[:, 0], floor_y + camera_height, points[:, 1]
    return Captures(np.repeat(positions, m, axis=0), np.tile(hd, n), points)


def parse_headings(text: str) -> tuple[float, ...]:
    """``"0,30,60"`` -> ``(0.0, 30.0, 60.0)``; raises ValueError on anything else."""
    values = tuple(float(v) for v in text.split(",") if v.strip())
    if not values:
        raise ValueError("no headings given")
    return values
