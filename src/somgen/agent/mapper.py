"""The agent's map: it starts as the outdated map M0 and every observed cell is overwritten with what was seen.

``occupancy`` is float32 in [0, 1] on the episode's SOM grid: M0's occupancy where the agent has not
looked, 0 on cells observed free, 1 on cells observed occupied. ``seen`` accumulates every observed
cell. Free cells of a scan are written before its occupied ones, so a cell that two rays place
differently (possible only with a drifting pose) ends occupied. Snapshots keep only the bounding box of
the cells written so far (outside it the map is still M0 and unseen), so they stay small on 2001 x 2001
grids; :func:`expand_snapshots` rebuilds the full ``(K, H, W)`` stacks for the prediction file.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Snapshot:
    """The map at one step, cropped to ``box = (r0, r1, c0, c1)`` (half-open)."""

    step: int
    box: tuple[int, int, int, int] | None
    occupied: np.ndarray  # bool crop of B(occupancy)
    seen: np.ndarray  # bool crop of seen


class Mapper:
    """Accumulates observations over the outdated map ``initial`` (``(H, W)`` occupancy in [0, 1])."""

    def __init__(self, initial: np.ndarray) -> None:
        self.initial = np.asarray(initial, dtype=np.float32)
        self.occupancy = self.initial.copy()
        self.seen: np.ndarray = np.zeros(self.initial.shape, dtype=bool)
        self.box: tuple[int, int, int, int] | None = None

    def reset(self) -> None:
        """Back to M0 and nothing seen, restoring only the written box (no full-map copy: an environment
        reuses one mapper for every episode on a floor)."""
        if self.box is not None:
            r0, r1, c0, c1 = self.box
            self.occupancy[r0:r1, c0:c1] = self.initial[r0:r1, c0:c1]
            self.seen[r0:r1, c0:c1] = False
        self.box = None

    def update(self, free: tuple[np.ndarray, np.ndarray], occupied: tuple[np.ndarray, np.ndarray],
               box: tuple[int, int, int, int] | None = None) -> None:
        """Write observed free and occupied cells (row, col index arrays).

        ``box`` (half-open ``r0, r1, c0, c1``), if given, is a known superset of the cells' extent (the
        sensor's footprint), which spares computing it.
        """
        w = self.seen.shape[1]
        f = free[0] * w + free[1]
        o = occupied[0] * w + occupied[1]
        occ, seen = self.occupancy.reshape(-1), self.seen.reshape(-1)
        occ[f] = 0.0
        occ[o] = 1.0
        seen[f] = True
        seen[o] = True
        if box is not None:
            h, w = self.seen.shape
            box = (max(box[0], 0), min(box[1], h), max(box[2], 0), min(box[3], w))
        else:
            rows = np.concatenate([free[0], occupied[0]])
            if rows.size:
                cols = np.concatenate([free[1], occupied[1]])
                box = (int(rows.min()), int(rows.max()) + 1, int(cols.min()), int(cols.max()) + 1)
        if box is not None:
            self._grow(box)

    def update_window(self, box: tuple[int, int, int, int], observed: np.ndarray, occupied: np.ndarray) -> None:
        """Write one observation given as masks over ``box`` (half-open ``r0, r1, c0, c1`` within the grid):
        ``observed`` cells become free, then ``occupied`` ones occupied (what :meth:`update` does with
        index arrays, without making them: a depth image's vote already is a window)."""
        r0, r1, c0, c1 = box
        occ, seen = self.occupancy[r0:r1, c0:c1], self.seen[r0:r1, c0:c1]
        np.copyto(occ, np.float32(0.0), where=observed)  # = occ[observed] = 0, without the index arrays
        np.copyto(occ, np.float32(1.0), where=occupied)
        seen |= observed
        seen |= occupied
        self._grow(box)

    def _grow(self, box: tuple[int, int, int, int]) -> None:
        """Extend the written box by ``box``."""
        self.box = box if self.box is None else (min(self.box[0], box[0]), max(self.box[1], box[1]),
                                                 min(self.box[2], box[2]), max(self.box[3], box[3]))

    def snapshot(self, step: int) -> Snapshot:
        """The current ``B(occupancy)`` and ``seen``, cropped to the written box."""
        if self.box is None:
            return Snapshot(step, None, np.zeros((0, 0), bool), np.zeros((0, 0), bool))
        r0, r1, c0, c1 = self.box
        return Snapshot(step, self.box, self.occupancy[r0:r1, c0:c1] > 0.5, self.seen[r0:r1, c0:c1].copy())


def expand_snapshots(snapshots: list[Snapshot], initial: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``steps (K,)``, ``occupancy_steps (K, H, W)`` bool and ``seen_steps (K, H, W)`` bool on the full grid."""
    base = np.asarray(initial) > 0.5
    k = len(snapshots)
    occ = np.broadcast_to(base, (k, *base.shape)).copy()
    seen = np.zeros((k, *base.shape), dtype=bool)
    for i, s in enumerate(snapshots):
        if s.box is not None:
            r0, r1, c0, c1 = s.box
            occ[i, r0:r1, c0:c1] = s.occupied
            seen[i, r0:r1, c0:c1] = s.seen
    return np.array([s.step for s in snapshots], dtype=np.int64), occ, seen
