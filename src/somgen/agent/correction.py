"""Pose correction for ``--pose noisy``: scan-to-map alignment of each observation by point-to-point ICP.

Dead reckoning drifts without bound (:mod:`somgen.agent.pose`). After every observation the agent aligns
the obstacle points it just measured (placed with its estimated pose) with the occupied *surface* cells
(occupied cells next to a free one: what a sensor can hit) of the outdated map M0 around it (in the true
frame: most of M0 is still right). The alignment is planar point-to-point ICP, the algorithm of open3d's
``registration_icp`` (which it replaces: same pairs, same fit, same fitness and inlier RMSE, tested):
each point's pair is its nearest surface cell centre within ``max_correspondence`` (a SciPy k-d tree),
the closed-form 2-D rigid fit of the pairs (a yaw about +Y and a shift in (x, z)) is iterated from the
identity until the pairs stop changing or ``iterations`` fits were made. A depth image's points (~7000 at
128 x 128) are first subsampled evenly in pixel order to ``max_points`` (500): they keep their spatial
density, so the fit weights surfaces as the full set does (averaging them per cell instead moved the
result by a degree and let a long episode drift away), at a tenth of the cost.

The motion is applied to the estimate when it is *plausible*: at least ``min_points`` points, at least
``min_fitness`` of them matched, a better fit than no motion, at most ``max_shift`` metres and
``max_turn_deg`` degrees; otherwise the estimate is kept. When that fine alignment is refused, coarser
pairs (``recover``: within 0.25, then 0.5 m) are tried, each refined at the fine distance and gated the same
way with a larger shift and turn allowed: an estimate that drifted beyond the fine distance (after steps
that saw no surface, or whose points fell on changed objects) is pulled back instead of being lost for
good. The error then stays bounded by the map's own accuracy instead of growing like a random walk. ``--pose-correction none`` keeps the uncorrected dead
reckoning.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial import cKDTree

from ..grid import MapGrid
from .sim import Pose, wrap_angle

CORRECTIONS = ("icp", "none")
_CROSS = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], np.uint8)


@dataclass(frozen=True)
class ScanMatcher:
    """The ICP settings and the plausibility gate (see the module docstring)."""

    max_correspondence: float = 0.1
    min_points: int = 20
    min_fitness: float = 0.8
    max_shift: float = 0.1
    max_turn_deg: float = 5.0
    iterations: int = 20
    max_points: int = 500

    #: Coarser correspondence distances tried, in order, when the fine alignment is refused (the estimate
    #: may have drifted beyond ``max_correspondence``, e.g. after steps that saw no surface): each aligns at
    #: that distance, refines at ``max_correspondence`` and is accepted by the same gate with ``max_shift``
    #: raised to the distance and ``max_turn_deg`` to ``recover_turn_deg``. Empty: no recovery.
    recover: tuple[float, ...] = (0.25, 0.5)
    recover_turn_deg: float = 10.0
    #: A recovery is taken only when the estimate's own fit is below ``min_fitness`` and the recovered
    #: one matches at least this share of the points at the fine distance, ``recover_gain`` more than before.
    recover_fitness: float = 0.9
    recover_gain: float = 0.2

    def correct(self, estimate: Pose, points: np.ndarray, occupancy: np.ndarray, grid: MapGrid,
                box: tuple[int, int, int, int]) -> Pose:
        """The estimate moved by the rigid motion that aligns ``points`` ``(N, 2)`` (world x, z, placed with
        ``estimate``) with the surface cells (occupied, ``> 0.5``, next to a free cell) of the map
        ``occupancy`` inside ``box`` (half-open rows and columns within the grid), or the estimate itself
        when the gate refuses."""
        if len(points) < self.min_points:
            return estimate
        target = SurfaceCells(occupancy, grid, box, self.max_correspondence)
        if target.size < self.min_points:
            return estimate
        src = subsample(np.asarray(points, dtype=np.float64), self.max_points)
        rot, shift, before, fit = self.align(src, target)
        moved = self._gated(estimate, rot, shift, before, fit, self.max_shift, self.max_turn_deg)
        lost = before[0] < self.min_fitness  # the points do not lie on the map where the estimate puts them
        for scale in self.recover if moved is None and lost else ():
            coarse = self.align(src, target, scale)
            rot, shift, _, fit = self.align(src, target, start=coarse[:2])
            if fit[0] >= self.recover_fitness and fit[0] >= before[0] + self.recover_gain:
                moved = self._gated(estimate, rot, shift, before, fit, scale, self.recover_turn_deg)
            if moved is not None:
                break
        return estimate if moved is None else moved

    def _gated(self, estimate: Pose, rot: np.ndarray, shift: np.ndarray, before: tuple[float, float],
               fit: tuple[float, float], max_shift: float, max_turn_deg: float) -> Pose | None:
        """The estimate moved by ``p -> R p + t`` when the gate accepts the fit, else None."""
        fitness, rmse = fit
        if fitness < before[0] or (fitness == before[0] and rmse >= before[1]):
            return None
        yaw = math.atan2(rot[0, 1], rot[0, 0])
        x, z = rot @ (estimate.x, estimate.z) + shift
        if (fitness < self.min_fitness or math.hypot(x - estimate.x, z - estimate.z) > max_shift
                or abs(yaw) > math.radians(max_turn_deg)):
            return None
        return Pose(float(x), float(z), wrap_angle(estimate.heading + yaw))

    def align(self, src: np.ndarray, target: "SurfaceCells", distance: float | None = None,
              start: tuple[np.ndarray, np.ndarray] | None = None
              ) -> tuple[np.ndarray, np.ndarray, tuple[float, float], tuple[float, float]]:
        """ICP of world points ``src`` ``(N, 2)`` onto ``target`` with pairs within ``distance`` (default: the
        target's) from ``start`` (default: the identity): ``(R, t, (fitness, rmse) at the start, (fitness,
        rmse) at the result)``, the motion being ``p -> R p + t``."""
        rot, shift = (np.eye(2), np.zeros(2)) if start is None else start
        matched, dst, sq = target.match(src @ rot.T + shift, distance)
        before = fit = _fit(matched, sq)
        for _ in range(self.iterations):
            if matched.sum() < 3:
                break
            r, t = rigid_fit(src[matched] @ rot.T + shift, dst)
            rot, shift = r @ rot, r @ shift + t
            pairs = target.match(src @ rot.T + shift, distance)
            fit = _fit(pairs[0], pairs[2])
            if _same(pairs[0], matched) and _same(pairs[1], dst):
                break  # the same pairs again: the next fit would not move
            matched, dst, sq = pairs
        return rot, shift, before, fit


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    """``np.array_equal`` of two arrays (same shape, equal elements) without its conversions' per-call cost."""
    return a.shape == b.shape and bool((a == b).all())


def _fit(matched: np.ndarray, sq: np.ndarray) -> tuple[float, float]:
    """``(fitness, inlier RMSE)``: the share of points with a pair and their RMS distance (open3d's measures).

    Means are written as sums over counts, which is what ``ndarray.mean`` computes (the same values),
    without its per-call cost: ICP evaluates this about 20 times a step."""
    return np.count_nonzero(matched) / len(matched), math.sqrt(float(sq.sum()) / len(sq)) if len(sq) else 0.0


class SurfaceCells:
    """The surface cells of ``occupancy`` in ``box`` (cell centres in a k-d tree), where the pairs are found."""

    def __init__(self, occupancy: np.ndarray, grid: MapGrid, box: tuple[int, int, int, int],
                 max_correspondence: float) -> None:
        r0, r1, c0, c1 = box
        occ = occupancy[r0:r1, c0:c1] > 0.5
        surface = occ & cv2.dilate((~occ).view(np.uint8), _CROSS).view(bool)  # what a sensor can hit
        rows, cols = np.nonzero(surface)
        self.size = len(rows)
        self.max_correspondence = max_correspondence
        x, z = grid.cell_to_world(rows + r0, cols + c0)
        self.points = np.stack([x, z], axis=1)
        self.tree = cKDTree(self.points)

    def match(self, points: np.ndarray, distance: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(matched (N,) bool, their pairs (M, 2), squared distances (M,))`` for world points ``(N, 2)``:
        each point's nearest surface cell centre within ``distance`` (default: the correspondence distance)."""
        limit = self.max_correspondence if distance is None else distance
        dist, idx = self.tree.query(points, distance_upper_bound=limit)
        matched = np.isfinite(dist)
        return matched, self.points[idx[matched]], dist[matched] ** 2


def subsample(points: np.ndarray, k: int) -> np.ndarray:
    """At most ``k`` of ``points``, evenly spaced in their order (a depth image's pixel order: the points
    keep their spatial density, which weights the fit as the full set does)."""
    if len(points) <= k:
        return points
    return points[np.linspace(0, len(points) - 1, k).astype(np.int64)]


def rigid_fit(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The yaw ``R`` and shift ``t`` minimising ``sum |R src + t - dst|^2`` over planar (x, z) pairs
    (closed form; ``R = [[c, s], [-s, c]]``, a yaw about +Y as the camera rotations)."""
    ps, qs = src.sum(axis=0) / len(src), dst.sum(axis=0) / len(dst)  # = mean(axis=0), cheaper to call
    p, q = src - ps, dst - qs
    yaw = math.atan2(float((q[:, 0] * p[:, 1] - q[:, 1] * p[:, 0]).sum()), float((q * p).sum()))
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, s], [-s, c]])
    return rot, qs - rot @ ps


def range_points(sensor, scan, pose: Pose) -> np.ndarray:
    """``(N, 2)`` world (x, z) of the surface hits of a range scan (each ray's first occupied sample), placed
    with ``pose``."""
    ray = np.flatnonzero(scan.end > scan.stop)  # rays that hit an obstacle: their first occupied sample
    a = pose.heading + sensor.angles[ray]
    d = sensor.distances[scan.stop[ray]]
    return np.stack([pose.x - np.sin(a) * d, pose.z - np.cos(a) * d], axis=1)
