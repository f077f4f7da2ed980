"""Shortest paths on a coarse planning grid over the agent's own map (scikit-image MCP).

The planning grid covers a region of interest (the floor's explorable box plus the sensor range) at
``factor`` times the map resolution (4 x 5 cm = 20 cm by default). A coarse cell is blocked when more than
a quarter of its fine cells are obstacles of the agent's map inflated by the agent radius plus a
margin, or lie outside the space the agent may enter. Inflated walls are at least one coarse cell thick,
so no path crosses a wall. Cells near obstacles cost more, so paths keep to the middle of passages.
Cells whose centre is clear of the obstacles inflated by the radius alone stay passable at a high cost:
an agent in a cluttered spot can still plan its way out through gaps the safety margin closes.
"""
from __future__ import annotations

import math

import cv2
import numpy as np
from skimage.graph import MCP_Geometric

from ..grid import MapGrid
from .sim import inflate

#: cost per cell of a *tight* coarse cell: blocked with the safety margin, passable without it
TIGHT_COST = 10.0


def aligned_roi(mask: np.ndarray, pad: int, factor: int, extra: tuple[int, int] | None = None) -> tuple[int, int, int, int]:
    """Half-open box ``(r0, r1, c0, c1)`` around ``mask`` (and the cell ``extra``), padded, with sides a
    multiple of ``factor`` and inside the grid where possible."""
    h, w = mask.shape
    rows, cols = np.nonzero(mask.any(axis=1))[0], np.nonzero(mask.any(axis=0))[0]
    if rows.size == 0:
        rows, cols = np.array([0, h - 1]), np.array([0, w - 1])
    r0, r1, c0, c1 = int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1
    if extra is not None:
        r0, r1 = min(r0, extra[0]), max(r1, extra[0] + 1)
        c0, c1 = min(c0, extra[1]), max(c1, extra[1] + 1)
    r0, c0, r1, c1 = max(r0 - pad, 0), max(c0 - pad, 0), min(r1 + pad, h), min(c1 + pad, w)

    def fit(a: int, b: int, n: int) -> tuple[int, int]:
        size = int(math.ceil((b - a) / factor)) * factor
        if size > n:
            size = (n // factor) * factor
        b = min(a + size, n)
        return b - size, b

    r0, r1 = fit(r0, r1, h)
    c0, c1 = fit(c0, c1, w)
    return r0, r1, c0, c1


class Planner:
    """Coarse-grid shortest paths inside a region of interest of the map.

    Args:
        grid: the full map grid.
        roi: ``(r0, r1, c0, c1)`` with sides a multiple of ``factor`` (see :func:`aligned_roi`).
        factor: coarse cell side in fine cells.
        radius: agent radius (m); obstacles are inflated by ``radius + margin``.
    """

    def __init__(self, grid: MapGrid, roi: tuple[int, int, int, int], factor: int = 4, radius: float = 0.1,
                 margin: float = 0.05) -> None:
        r0, r1, c0, c1 = roi
        if (r1 - r0) % factor or (c1 - c0) % factor:
            raise ValueError(f"roi {roi} is not a multiple of {factor}")
        self.roi = roi
        self.factor = factor
        self.fine = grid.crop(r0, c0, r1 - r0, c1 - c0)
        self.coarse = MapGrid(self.fine.origin_x, self.fine.origin_z, grid.resolution * factor,
                              ((r1 - r0) // factor, (c1 - c0) // factor))
        self.inflation = (radius + margin) / grid.resolution
        self.radius_cells = radius / grid.resolution
        self.traversable = np.zeros(self.coarse.shape, dtype=bool)
        self.cum = np.full(self.coarse.shape, np.inf)
        self._mcp: MCP_Geometric | None = None

    def pool(self, fine: np.ndarray, how: str = "mean") -> np.ndarray:
        """A fine ROI array reduced to the coarse grid: ``mean`` or ``sum`` over each block (OpenCV area
        resampling, which at an integer factor is the exact block mean)."""
        f = self.factor
        h, w = self.coarse.shape
        mean = cv2.resize(np.asarray(fine, dtype=np.float32), (w, h), interpolation=cv2.INTER_AREA)
        return mean if how == "mean" else mean * float(f * f)

    def centre_blocked(self, fine: np.ndarray) -> np.ndarray:
        """Coarse cells whose central 2 x 2 fine cells are not all clear of ``fine``. Any band of
        ``factor + 1`` fine rows or columns covers the centre of some coarse row or column, so an inflated
        wall still cuts the coarse grid."""
        f = self.factor
        lo = max(f // 2 - 1, 0)
        a = np.asarray(fine, dtype=bool)
        return a[lo::f, lo::f] | a[lo + 1::f, lo::f] | a[lo::f, lo + 1::f] | a[lo + 1::f, lo + 1::f]

    def coarse_cell(self, x: float, z: float) -> tuple[int, int]:
        """Coarse (row, col) of a world point, clamped to the planning grid (:meth:`MapGrid.point_to_cell`:
        called at every step)."""
        g = self.coarse
        r, c = g.point_to_cell(x, z)
        return min(max(r, 0), g.shape[0] - 1), min(max(c, 0), g.shape[1] - 1)

    def plan_from(self, x: float, z: float, obstacles_roi: np.ndarray, allowed_roi: np.ndarray) -> np.ndarray:
        """Path costs from world (x, z) to every coarse cell, in metres times the cell costs (1 in open
        space, more near obstacles and in tight cells); ``inf`` where unreachable.

        ``obstacles_roi``: fine ROI bool obstacles of the agent's map; ``allowed_roi``: fine cells it may enter.
        """
        no_go = obstacles_roi | ~allowed_roi
        self.traversable = self.pool(inflate(no_go, self.inflation)) <= 0.25
        tight = ~self.centre_blocked(inflate(no_go, self.radius_cells))
        start = self.coarse_cell(x, z)
        trav = self.traversable.copy()
        trav[start] = True
        dist = cv2.distanceTransform(trav.astype(np.uint8), cv2.DIST_L2, 3)
        costs = np.where(trav, 1.0 + 2.0 * np.exp(-dist), np.where(tight, TIGHT_COST, np.inf))
        self._mcp = MCP_Geometric(costs, fully_connected=True)
        cum, _ = self._mcp.find_costs([start])
        self.cum = cum * self.coarse.resolution
        return self.cum

    def path_to(self, goal: tuple[int, int]) -> np.ndarray:
        """World ``(N, 2)`` (x, z) waypoints from the last start to a reachable coarse ``goal``."""
        if self._mcp is None or not np.isfinite(self.cum[goal]):
            return np.zeros((0, 2))
        cells = np.asarray(self._mcp.traceback(goal))
        x, z = self.coarse.cell_to_world(cells[:, 0], cells[:, 1])
        return np.stack([x, z], axis=1)
