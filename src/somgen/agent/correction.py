"""Pose correction for ``--pose noisy``: scan-to-map alignment of each observation with open3d ICP.

Dead reckoning drifts without bound (:mod:`somgen.agent.pose`). After every observation the agent aligns
the obstacle points it just measured (placed with its estimated pose) with the occupied cells of its own
map around it, which starts as the outdated map M0 (in the true frame: most of M0 is still right) and
holds what it observed since. The alignment is open3d's point-to-point ICP on the points lifted to 3-D
(two copies, at heights 0 and 1, so that ICP cannot flip the plane), started at the identity, with a
correspondence distance of 0.15 m. The rigid motion it returns, a yaw about +Y and a shift in (x, z), is
applied to the estimate when it is *plausible*: at least 20 points, at least 60 % of them matched, a
shift of at most 0.3 m and a turn of at most 10 degrees per step; otherwise the estimate is kept. The
error then stays bounded by the map's own accuracy instead of growing like a random walk.
``--pose-correction none`` keeps the uncorrected dead reckoning.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import open3d as o3d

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

    def correct(self, estimate: Pose, points: np.ndarray, occupancy: np.ndarray, grid: MapGrid,
                box: tuple[int, int, int, int]) -> Pose:
        """The estimate moved by the rigid motion that aligns ``points`` ``(N, 2)`` (world x, z, placed with
        ``estimate``) with the occupied cells (``> 0.5``) of the agent's map ``occupancy`` inside ``box``
        (half-open rows and columns within the grid), or the estimate itself when the gate refuses."""
        if len(points) < self.min_points:
            return estimate
        r0, r1, c0, c1 = box
        occ = occupancy[r0:r1, c0:c1] > 0.5
        surface = occ & cv2.dilate((~occ).view(np.uint8), _CROSS).view(bool)  # what a sensor can hit
        rows, cols = np.nonzero(surface)
        if len(rows) < self.min_points:
            return estimate
        tx, tz = grid.cell_to_world(rows + r0, cols + c0)
        src, dst = _lift(points[:, 0], points[:, 1]), _lift(np.asarray(tx), np.asarray(tz))
        result = o3d.pipelines.registration.registration_icp(
            src, dst, self.max_correspondence, np.eye(4),
            o3d.pipelines.registration.TransformationEstimationPointToPoint(),
            o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=self.iterations))
        before = o3d.pipelines.registration.evaluate_registration(src, dst, self.max_correspondence, np.eye(4))
        if result.fitness < before.fitness or (result.fitness == before.fitness and result.inlier_rmse >= before.inlier_rmse):
            return estimate
        t = np.asarray(result.transformation)
        yaw = math.atan2(t[0, 2], t[0, 0])
        x = t[0, 0] * estimate.x + t[0, 2] * estimate.z + t[0, 3]
        z = t[2, 0] * estimate.x + t[2, 2] * estimate.z + t[2, 3]
        if (result.fitness < self.min_fitness or math.hypot(x - estimate.x, z - estimate.z) > self.max_shift
                or abs(yaw) > math.radians(self.max_turn_deg)):
            return estimate
        return Pose(float(x), float(z), wrap_angle(estimate.heading + yaw))


def _lift(x: np.ndarray, z: np.ndarray) -> o3d.geometry.PointCloud:
    """Planar points as a 3-D cloud of two layers (y = 0 and y = 1): a flip of the plane matches nothing."""
    n = len(x)
    pts = np.zeros((2 * n, 3))
    pts[:n, 0], pts[:n, 2] = x, z
    pts[n:, 0], pts[n:, 2], pts[n:, 1] = x, z, 1.0
    return o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))


def range_points(sensor, scan, pose: Pose) -> np.ndarray:
    """``(N, 2)`` world (x, z) of the surface hits of a range scan (each ray's first occupied sample), placed
    with ``pose``."""
    ray = np.flatnonzero(scan.end > scan.stop)  # rays that hit an obstacle: their first occupied sample
    a = pose.heading + sensor.angles[ray]
    d = sensor.distances[scan.stop[ray]]
    return np.stack([pose.x - np.sin(a) * d, pose.z - np.cos(a) * d], axis=1)
