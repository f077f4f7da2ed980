"""A depth-like range sensor: rays cast in the ground-truth occupancy grid, obstacles occlude.

The sensor has a horizontal field of view (90 degrees, Habitat's default) and a range (2.5 m: the paper's
local map of V = 101 cells at 5 cm around the agent). Rays are spaced so that neighbouring rays are at
most 0.75 cell apart at full range, and each ray is sampled every half cell. A ray observes free
cells up to its first obstacle, then:

- a *structural* obstacle (walls, doors, windows, columns...: the classes a manipulation never changes)
  is observed as occupied and stops the ray;
- a *low* obstacle (an object of a changeable class: furniture) is seen from above, like Habitat's depth
  camera at 1.25 m sees the top of a sofa: the ray observes the object's whole run of cells as occupied
  and stops where the object ends, so the floor behind it stays unseen.

Cells outside the explorable space (the ground truth knows nothing there: the outside of the house,
holes no capture saw) are not observed and do not stop rays; the grid's edge does. All rays x samples are marched at once; the first stop per ray is an
``argmax``.

The measurement is egocentric (stop sample per ray, hit or not), so the mapper can project it with any
pose: the true one (oracle) or the agent's dead-reckoned estimate (noisy).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import defaults as D
from ..grid import MapGrid
from .sim import Pose

FREE, OBSTACLE, VOID, LOW = 0, 1, 2, 3
EDGE = 4  # off the grid (ray casting only)


def sensing_codes(obstacles: np.ndarray, explorable: np.ndarray, low: np.ndarray | None = None) -> np.ndarray:
    """``(H, W)`` uint8 map for ray casting: 0 free, 1 structural obstacle, 2 outside the explorable
    space, 3 low obstacle (``low & obstacles``: seen from above, see the module docstring)."""
    obstacles = np.asarray(obstacles, bool)
    codes = np.where(obstacles, OBSTACLE, FREE).astype(np.uint8)
    if low is not None:
        codes[obstacles & np.asarray(low, bool)] = LOW
    codes[~np.asarray(explorable, bool) & (codes == FREE)] = VOID
    return codes


def low_obstacles(som) -> np.ndarray:
    """Cells of a SOM whose obstacle is mostly of changeable classes (furniture) rather than structure."""
    changeable = som.preset.channels_with_action("removal", "displacement", "overlap_removal")
    fixed = [c for c in range(som.num_classes) if c not in changeable]
    p = som.data[..., : som.num_classes]
    return p[..., changeable].sum(axis=-1, dtype=np.uint32) > p[..., fixed].sum(axis=-1, dtype=np.uint32)


@dataclass
class Scan:
    """One measurement: per ray, samples ``0..stop-1`` are free (except ``blind`` ones, which returned
    nothing) and ``stop..end-1`` occupied.

    ``stop == n_samples`` when the ray ran out of range; ``end == stop`` when it saw no obstacle.
    """

    stop: np.ndarray  # (R,) int
    end: np.ndarray  # (R,) int
    blind: np.ndarray  # (R, N) bool: samples outside the explorable space


class RangeSensor:
    """Casts a fan of rays from the agent's pose.

    Args:
        resolution: grid cell size in metres (rays are sampled every half cell and spaced at most 0.75
            cell apart at full range).
        max_range: metres.
        hfov_deg: horizontal field of view in degrees.
    """

    def __init__(self, resolution: float, max_range: float = D.SENSOR_RANGE, hfov_deg: float = 90.0) -> None:
        if max_range <= 0 or not 0 < hfov_deg <= 360:
            raise ValueError(f"bad sensor range {max_range} or field of view {hfov_deg}")
        self.max_range = float(max_range)
        self.hfov = math.radians(hfov_deg)
        step = resolution / 2.0
        n_rays = max(int(math.ceil(self.hfov * self.max_range / (0.75 * resolution))) + 1, 2)
        #: ray angles relative to the heading, left (positive) to right
        self.angles = np.linspace(self.hfov / 2.0, -self.hfov / 2.0, n_rays)
        #: sample distances along a ray; sample 0 is the agent's own cell
        self.distances = np.arange(0.0, self.max_range + 1e-9, step)
        self._cache: tuple | None = None

    @property
    def n_rays(self) -> int:
        """Rays per scan."""
        return len(self.angles)

    @property
    def n_samples(self) -> int:
        """Samples per ray, the agent's own cell included."""
        return len(self.distances)

    def sample_cells(self, grid: MapGrid, pose: Pose) -> tuple[np.ndarray, np.ndarray]:
        """``(R, N)`` integer (row, col) of every ray sample from ``pose``."""
        key = (pose.x, pose.z, pose.heading, grid)
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        a = pose.heading + self.angles
        xs = pose.x - np.sin(a)[:, None] * self.distances[None, :]
        zs = pose.z - np.cos(a)[:, None] * self.distances[None, :]
        cells = grid.world_to_cell(xs, zs)
        self._cache = (key, cells)
        return cells

    def footprint(self, grid: MapGrid, pose: Pose) -> tuple[int, int, int, int]:
        """Half-open cell box ``(r0, r1, c0, c1)`` that holds every sample from ``pose`` (may leave the grid)."""
        r, c = grid.world_to_cell(pose.x, pose.z)
        k = int(math.ceil(self.max_range / grid.resolution)) + 1
        return int(r) - k, int(r) + k + 1, int(c) - k, int(c) + k + 1

    def _inside(self, grid: MapGrid, pose: Pose) -> bool:
        r0, r1, c0, c1 = self.footprint(grid, pose)
        return r0 >= 0 and c0 >= 0 and r1 <= grid.shape[0] and c1 <= grid.shape[1]

    def cast(self, codes: np.ndarray, grid: MapGrid, pose: Pose) -> Scan:
        """Measure the ground truth ``codes`` (see :func:`sensing_codes`) from the true ``pose``."""
        row, col = self.sample_cells(grid, pose)
        if self._inside(grid, pose):
            code = codes[row, col]
        else:
            inside = grid.contains(row, col)
            code = np.full(row.shape, EDGE, dtype=np.uint8)
            code[inside] = codes[row[inside], col[inside]]
        n, rays = self.n_samples, np.arange(self.n_rays)
        edge = code == EDGE
        if edge.any():  # samples from the first one off the grid on are dropped
            code = np.where(np.maximum.accumulate(edge, axis=1), EDGE, code)
        stops = (code == OBSTACLE) | (code == LOW) | (code == EDGE)
        stop = stops.argmax(axis=1)
        first = code[rays, stop]
        stop[~stops[rays, stop]] = n  # argmax of an all-False row is 0: no stop on this ray
        idx = np.arange(n)[None, :]
        beyond = (code != LOW) & (idx >= stop[:, None])
        low_end = beyond.argmax(axis=1)
        low_end[~beyond[rays, low_end]] = n
        end = np.where(first == OBSTACLE, stop + 1, np.where(first == LOW, low_end, stop))
        return Scan(stop, end, code == VOID)

    def project(self, scan: Scan, grid: MapGrid, pose: Pose) -> tuple[tuple[np.ndarray, np.ndarray],
                                                                       tuple[np.ndarray, np.ndarray]]:
        """Cells a scan observed, placed with ``pose``: ``((free_rows, free_cols), (occ_rows, occ_cols))``.

        Cells off the grid are dropped (possible only with a drifting pose estimate).
        """
        row, col = self.sample_cells(grid, pose)
        idx = np.arange(self.n_samples)[None, :]
        before = idx < scan.stop[:, None]
        free = before & ~scan.blind
        occ = ~before & (idx < scan.end[:, None])
        occ_r, occ_c = row[occ], col[occ]
        free_r, free_c = row[free], col[free]
        if self._inside(grid, pose):
            return (free_r, free_c), (occ_r, occ_c)
        keep_f, keep_o = grid.contains(free_r, free_c), grid.contains(occ_r, occ_c)
        return (free_r[keep_f], free_c[keep_f]), (occ_r[keep_o], occ_c[keep_o])
