"""`MapGrid`: the one object that owns world (x, z) <-> map cell (row, col) arithmetic.

Cell ``(row, col)`` has its centre at ``x = origin_x + (col + 0.5) * resolution`` and
``z = origin_z + (row + 0.5) * resolution``: rows follow +Z and columns +X, like
``habitat.utils.visualizations.maps.to_grid(z, x)``. Nothing else in somgen does this arithmetic.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .errors import SomgenError

#: Map sizes of the paper's presets, in cells (5 cm): MP3D 100 m, Gibson 48 m.
PRESET_SIZES: dict[str, int] = {"mp3d": 2001, "gibson": 961}


@dataclass(frozen=True)
class MapGrid:
    """A square-cell grid on the floor plane (world X, Z).

    Attributes:
        origin_x, origin_z: world coordinates of the grid's outer corner (cell (0, 0)'s low corner).
        resolution: cell side in metres.
        shape: ``(rows, cols)``.
    """

    origin_x: float
    origin_z: float
    resolution: float
    shape: tuple[int, int]

    def __post_init__(self) -> None:
        if not self.resolution > 0:
            raise ValueError(f"resolution must be positive, got {self.resolution}")
        rows, cols = (int(v) for v in self.shape)
        if rows <= 0 or cols <= 0:
            raise ValueError(f"shape must be positive, got {self.shape}")
        object.__setattr__(self, "shape", (rows, cols))
        object.__setattr__(self, "origin_x", float(self.origin_x))
        object.__setattr__(self, "origin_z", float(self.origin_z))
        object.__setattr__(self, "resolution", float(self.resolution))

    # ------------------------------------------------------------------ construction
    @classmethod
    def centred(cls, centre_x: float, centre_z: float, shape: tuple[int, int], resolution: float = 0.05) -> "MapGrid":
        """A grid of ``shape`` whose middle lies at world (centre_x, centre_z)."""
        rows, cols = shape
        return cls(centre_x - cols * resolution / 2.0, centre_z - rows * resolution / 2.0, resolution, (rows, cols))

    @classmethod
    def fit(cls, xmin: float, zmin: float, xmax: float, zmax: float, resolution: float = 0.05,
            margin: float = 1.0, size: int | str | None = "auto") -> "MapGrid":
        """A grid covering the box [xmin, xmax] x [zmin, zmax].

        ``size="auto"`` fits the box plus ``margin`` metres on every side; an int or a preset name
        (``"mp3d"``, ``"gibson"``) fixes a square size in cells centred on the box. A box that does
        not fit a fixed size raises :class:`SomgenError` naming the size it needs.
        """
        cx, cz = (xmin + xmax) / 2.0, (zmin + zmax) / 2.0
        need_cols = int(np.ceil((xmax - xmin + 2 * margin) / resolution))
        need_rows = int(np.ceil((zmax - zmin + 2 * margin) / resolution))
        if size is None or size == "auto":
            return cls.centred(cx, cz, (max(need_rows, 1), max(need_cols, 1)), resolution)
        n = PRESET_SIZES[size] if isinstance(size, str) else int(size)
        extent_rows = int(np.ceil((zmax - zmin) / resolution))
        extent_cols = int(np.ceil((xmax - xmin) / resolution))
        if extent_rows > n or extent_cols > n:
            need = max(extent_rows, extent_cols)
            raise SomgenError(None, f"the floor spans {extent_cols} x {extent_rows} cells and does not fit a "
                              f"{n} x {n} map", f"use a map size of at least {need} (e.g. map_size='auto')", ("map_size",))
        return cls.centred(cx, cz, (n, n), resolution)

    # ------------------------------------------------------------------ conversions
    def world_to_cell(self, x: npt.ArrayLike, z: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Integer (row, col) of the cells containing world points (x, z); may be out of bounds."""
        col = np.floor((np.asarray(x, dtype=np.float64) - self.origin_x) / self.resolution).astype(np.int64)
        row = np.floor((np.asarray(z, dtype=np.float64) - self.origin_z) / self.resolution).astype(np.int64)
        return row, col

    def point_to_cell(self, x: float, z: float) -> tuple[int, int]:
        """:meth:`world_to_cell` of one point, as Python ints: the same floor in scalar arithmetic,
        without numpy's per-call cost (the agents call it at every step)."""
        return (math.floor((float(z) - self.origin_z) / self.resolution),
                math.floor((float(x) - self.origin_x) / self.resolution))

    def cell_to_world(self, row: npt.ArrayLike, col: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """World (x, z) of the centres of cells (row, col)."""
        x = self.origin_x + (np.asarray(col, dtype=np.float64) + 0.5) * self.resolution
        z = self.origin_z + (np.asarray(row, dtype=np.float64) + 0.5) * self.resolution
        return x, z

    def world_to_continuous(self, x: npt.ArrayLike, z: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Fractional (row, col) of world points: cell centres are at integer + 0.5."""
        col = (np.asarray(x, dtype=np.float64) - self.origin_x) / self.resolution
        row = (np.asarray(z, dtype=np.float64) - self.origin_z) / self.resolution
        return row, col

    def contains(self, row: npt.ArrayLike, col: npt.ArrayLike) -> np.ndarray:
        """Boolean mask of the (row, col) pairs that lie on the grid."""
        row, col = np.asarray(row), np.asarray(col)
        return (row >= 0) & (row < self.shape[0]) & (col >= 0) & (col < self.shape[1])

    def flat_index(self, row: npt.ArrayLike, col: npt.ArrayLike) -> np.ndarray:
        """Row-major linear index of in-bounds cells (for ``np.bincount``)."""
        return np.asarray(row, dtype=np.int64) * self.shape[1] + np.asarray(col, dtype=np.int64)

    def cell_centres(self) -> tuple[np.ndarray, np.ndarray]:
        """World (x, z) of every cell centre, each of ``shape``."""
        rows, cols = np.indices(self.shape)
        return self.cell_to_world(rows, cols)

    def cells_for_length(self, metres: float) -> int:
        """Number of whole cells in ``metres`` (rounded), e.g. for a clearance radius."""
        return int(round(metres / self.resolution))

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """World box ``(xmin, zmin, xmax, zmax)`` covered by the grid."""
        return (self.origin_x, self.origin_z,
                self.origin_x + self.shape[1] * self.resolution,
                self.origin_z + self.shape[0] * self.resolution)

    def crop(self, row0: int, col0: int, rows: int, cols: int) -> "MapGrid":
        """The sub-grid starting at cell (row0, col0) with the given size."""
        return MapGrid(self.origin_x + col0 * self.resolution, self.origin_z + row0 * self.resolution,
                       self.resolution, (rows, cols))

    def to_attrs(self) -> dict:
        """Attributes for a SOM file (``resolution``, ``origin_xz``)."""
        return {"resolution": self.resolution, "origin_xz": np.array([self.origin_x, self.origin_z])}
