"""A 2-D simulator of the real environment: the ground-truth SOM, a disc-shaped agent and the paper's actions.

The agent has a continuous pose ``(x, z, heading)`` in the world frame of DESIGN.md (heading 0 looks
along -Z, a positive heading is a yaw to the left about +Y, so the forward vector is
``(-sin h, -cos h)`` in (x, z)). Actions follow the paper (section III-C): ``forward`` 0.25 m,
``left`` and ``right`` 10 degrees. A forward step is checked along its whole swept segment against the
ground-truth obstacles ``B(M*)``, dilated by the agent radius; the outside of the scene (the cells that no
capture saw and that connect to the map's border: beyond the outer walls, and unseen cells inside walls)
blocks too. Unseen holes inside the floor (a spot no capture saw) do not block: the floor
goes on under them. A blocked step does not move the agent.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from ..kernels import disk
from ..grid import MapGrid

FORWARD, LEFT, RIGHT = 0, 1, 2
ACTION_NAMES = ("forward", "left", "right")


@dataclass
class Pose:
    """A planar pose in the world frame: metres and radians."""

    x: float
    z: float
    heading: float

    def forward_vector(self) -> tuple[float, float]:
        """Unit (dx, dz) the agent looks along."""
        return -math.sin(self.heading), -math.cos(self.heading)

    def as_tuple(self) -> tuple[float, float, float]:
        """``(x, z, heading)``, the row layout of the trajectory files."""
        return self.x, self.z, self.heading


def wrap_angle(a: float) -> float:
    """An angle in (-pi, pi]."""
    return math.atan2(math.sin(a), math.cos(a))


def heading_from_quaternion(q) -> float:
    """Yaw of a Habitat ``[x, y, z, w]`` quaternion ``[0, sin(t/2), 0, cos(t/2)]`` -> t."""
    return wrap_angle(2.0 * math.atan2(float(q[1]), float(q[3])))


#: A filled disc structuring element of the given radius in cells (:func:`somgen.kernels.disk`).
disk_kernel = disk


def outside(explorable: np.ndarray) -> np.ndarray:
    """Cells outside the explorable space that connect to the grid's border through such cells (8-connected)."""
    from scipy import ndimage

    unseen = ~np.asarray(explorable, dtype=bool)
    rows, cols = np.flatnonzero((~unseen).any(axis=1)), np.flatnonzero((~unseen).any(axis=0))
    if rows.size == 0:
        return unseen
    r0, r1 = max(rows[0] - 1, 0), min(rows[-1] + 2, unseen.shape[0])
    c0, c1 = max(cols[0] - 1, 0), min(cols[-1] + 2, unseen.shape[1])
    labels, _ = ndimage.label(unseen[r0:r1, c0:c1], structure=np.ones((3, 3)))
    border = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    out = unseen.copy()
    out[r0:r1, c0:c1] = np.isin(labels, border[border > 0])
    return out


@lru_cache(maxsize=16)
def _inflation_disk(radius_cells: float) -> np.ndarray:
    """:func:`disk_kernel` of ``radius_cells``, made once per radius (read-only): the planner inflates its
    map by the same two radii at every plan."""
    kernel = disk_kernel(radius_cells)
    kernel.flags.writeable = False
    return kernel


def inflate(mask: np.ndarray, radius_cells: float) -> np.ndarray:
    """``mask`` dilated by a disc of ``radius_cells`` (cv2)."""
    if radius_cells <= 0:
        return mask.astype(bool, copy=True)
    return cv2.dilate(mask.astype(np.uint8), _inflation_disk(float(radius_cells))).astype(bool)


class Simulator:
    """Moves a disc agent on a ground-truth obstacle map.

    Args:
        obstacles: ``(H, W)`` bool, ``B(M*)`` of the real environment.
        explorable: ``(H, W)`` bool explorable space; its :func:`outside` blocks like obstacles.
        grid: the map's :class:`MapGrid`.
        navigable: ``(H, W)`` bool, the SOM's navigable floor, if known: an unobserved cell inside the floor
            blocks too unless it is navigable (a stairwell, the inside of a closed cabinet), while an
            unobserved patch of navigable floor stays passable. Without it every such hole is passable.
        radius: agent radius in metres (Habitat's default 0.1 m).
        forward_step: metres per ``forward``.
        turn_angle: degrees per ``left``/``right``.
    """

    def __init__(self, obstacles: np.ndarray, explorable: np.ndarray, grid: MapGrid, radius: float = 0.1,
                 forward_step: float = 0.25, turn_angle: float = 10.0, navigable: np.ndarray | None = None) -> None:
        self.grid = grid
        self.radius = float(radius)
        self.forward_step = float(forward_step)
        self.turn = math.radians(turn_angle)
        self.obstacles = np.asarray(obstacles, dtype=bool)
        #: cells whose centre an agent centre may not enter
        explorable = np.asarray(explorable, dtype=bool)
        blocking = self.obstacles | outside(explorable)
        if navigable is not None:
            blocking |= ~explorable & ~np.asarray(navigable, dtype=bool)
        self.blocked = inflate(blocking, radius / grid.resolution)
        self._n_samples = max(int(math.ceil(self.forward_step / (grid.resolution / 4.0))), 1) + 1

    def is_free(self, x, z) -> np.ndarray:
        """Whether agent centres at world (x, z) are collision-free (off-grid points are not)."""
        row, col = self.grid.world_to_cell(x, z)
        inside = self.grid.contains(row, col)
        free = np.zeros(np.shape(row), dtype=bool)
        free[inside] = ~self.blocked[row[inside], col[inside]]
        return free

    def segment_free(self, x0: float, z0: float, x1: float, z1: float) -> bool:
        """Whether the straight move (x0, z0) -> (x1, z1) stays collision-free, sampled every quarter cell."""
        n = max(self._n_samples, int(math.ceil(math.hypot(x1 - x0, z1 - z0) / (self.grid.resolution / 4.0))) + 1)
        t = np.linspace(0.0, 1.0, n)
        return bool(self.is_free(x0 + t * (x1 - x0), z0 + t * (z1 - z0)).all())

    def move(self, pose: Pose, action: int, forward: float | None = None, lateral: float = 0.0,
             dheading: float = 0.0) -> tuple[Pose, bool]:
        """Apply ``action`` to ``pose``; returns the new pose and whether the step collided.

        ``forward``/``lateral``/``dheading`` override the nominal motion (actuation noise): a forward step
        moves ``forward`` metres along the heading and ``lateral`` to the right, then turns by
        ``dheading``; a turn rotates by the nominal angle plus ``dheading``.
        """
        if action == FORWARD:
            step = self.forward_step if forward is None else forward
            fx, fz = pose.forward_vector()
            rx, rz = math.cos(pose.heading), -math.sin(pose.heading)  # the agent's right: heading - 90 deg
            x1 = pose.x + step * fx + lateral * rx
            z1 = pose.z + step * fz + lateral * rz
            if not self.segment_free(pose.x, pose.z, x1, z1):
                return Pose(pose.x, pose.z, pose.heading), True
            return Pose(x1, z1, wrap_angle(pose.heading + dheading)), False
        if action in (LEFT, RIGHT):
            sign = 1.0 if action == LEFT else -1.0
            return Pose(pose.x, pose.z, wrap_angle(pose.heading + sign * self.turn + dheading)), False
        raise ValueError(f"unknown action {action}")
