"""Pieces of a variant's free floor kept up to date per edit, so a move is checked in time local to it.

The connectivity rule of placement.py: the free explorable space eroded by the agent radius must not be
split by a moved object. Re-labelling the whole floor per candidate place costs O(map) each, O(objects x
map) per variant. Here the labels are computed once per variant and then edited in a window around each
change:

- *Blocking* cells (an object placed): the eroded free space changes only within the agent radius of
  the footprint, so inside the window ``W`` = footprint grown by radius + 1 the ring of ``W`` is unchanged.
  If the cells of every old piece that remain in ``W`` form one 8-connected piece inside ``W``, no piece
  is split (a path leaving ``W`` re-enters through the unchanged ring, which that one local piece joins).
  Otherwise (rare: a move near a narrow passage or a loop), the whole floor is labelled once to decide.
- *Freeing* cells (an object lifted): pieces may merge; the local pieces of ``W`` join the old pieces they
  touch through a union-find table over the labels, so the labels outside ``W`` are never rewritten.
"""
from __future__ import annotations

from collections.abc import Callable

import cv2
import numpy as np

Window = tuple[int, int, int, int]


def _label(mask: np.ndarray) -> tuple[int, np.ndarray]:
    return cv2.connectedComponentsWithAlgorithm(mask.view(np.uint8), 8, cv2.CV_32S, cv2.CCL_SPAGHETTI)


class FreePieces:
    """Labels of the eroded free space with a root table: ``root[labels]`` names each cell's piece.

    Args:
        free: ``free(r0, c0, r1, c1)`` -> bool free explorable cells of that crop window (current state).
        shape: the crop's shape.
        agent: the agent-radius disk (uint8) the free space is eroded by.
    """

    def __init__(self, free: Callable[[int, int, int, int], np.ndarray], shape: tuple[int, int],
                 agent: np.ndarray) -> None:
        self._free, self.shape, self._agent = free, shape, agent
        self._pad = agent.shape[0] // 2
        self.global_checks = 0
        self.relabel()

    def relabel(self, solid: tuple[int, int, np.ndarray] | None = None) -> None:
        """Label the whole floor again (once per variant, and for the rare undecided local check)."""
        n, self.labels = _label(self._eroded((0, 0, *self.shape), solid))
        self.root = np.arange(n, dtype=np.int32)

    def _eroded(self, win: Window, solid: tuple[int, int, np.ndarray] | None = None) -> np.ndarray:
        """Eroded free space on ``win``, exact: computed on the window grown by the radius, 0 beyond the crop."""
        p = self._pad
        r0, c0, r1, c1 = win
        g0, h0 = max(0, r0 - p), max(0, c0 - p)
        g1, h1 = min(self.shape[0], r1 + p), min(self.shape[1], c1 + p)
        free = self._free(g0, h0, g1, h1).copy()
        if solid is not None:
            r, c, m = solid
            a0, b0 = max(r, g0), max(c, h0)
            a1, b1 = min(r + m.shape[0], g1), min(c + m.shape[1], h1)
            if a1 > a0 and b1 > b0:
                free[a0 - g0:a1 - g0, b0 - h0:b1 - h0] &= ~m[a0 - r:a1 - r, b0 - c:b1 - c]
        eroded = cv2.erode(free.view(np.uint8), self._agent, borderType=cv2.BORDER_CONSTANT, borderValue=0)
        return eroded[r0 - g0:r1 - g0, c0 - h0:c1 - h0].astype(bool)

    def window(self, row: int, col: int, h: int, w: int) -> Window:
        """The window of a change at (row, col) of size (h, w): grown by the radius + 1, clipped to the crop."""
        m = self._pad + 1
        return (max(0, row - m), max(0, col - m), min(self.shape[0], row + h + m), min(self.shape[1], col + w + m))

    def _pairs(self, win: Window, after: np.ndarray) -> tuple[int, np.ndarray, np.ndarray]:
        """Local labels of ``after`` on ``win`` and the distinct (local label, old root) pairs of its cells."""
        n, local = _label(after)
        old = self.root[self.labels[win[0]:win[2], win[1]:win[3]]]
        both = (local > 0) & (old > 0)
        pairs = np.unique(np.stack([local[both], old[both]], axis=1), axis=0) if both.any() else np.zeros((0, 2), np.int32)
        return n, local, pairs

    def blocks_split(self, row: int, col: int, solid: np.ndarray) -> bool:
        """True if blocking ``solid`` at (row, col) (already an obstacle there, or passed here) splits a piece.

        When it does not, the labels are updated to the new state; when it does, they are left as they were.
        """
        win = self.window(row, col, *solid.shape)
        after = self._eroded(win, (row, col, solid))
        _, local, pairs = self._pairs(win, after)
        roots, count = np.unique(pairs[:, 1], return_counts=True)
        if np.any(count > 1):
            self.global_checks += 1
            return self._global_split(row, col, solid, roots[count > 1])
        lookup = np.zeros(int(local.max()) + 1 if local.size else 1, np.int32)
        lookup[pairs[:, 0]] = pairs[:, 1]
        self.labels[win[0]:win[2], win[1]:win[3]] = lookup[local]
        return False

    def _global_split(self, row: int, col: int, solid: np.ndarray, suspects: np.ndarray) -> bool:
        """Decide on the whole floor whether a piece among ``suspects`` (roots) falls apart; relabel if not."""
        old_root = self.root[self.labels]
        _, new = _label(self._eroded((0, 0, *self.shape), (row, col, solid)))
        for r in suspects:
            if np.unique(new[(old_root == r) & (new > 0)]).size > 1:
                return True
        self.labels = new
        self.root = np.arange(int(new.max()) + 1, dtype=np.int32)
        return False

    def freed(self, row: int, col: int, h: int, w: int) -> None:
        """Cells of (row, col, h, w) may have become free: grow and merge the pieces around them."""
        win = self.window(row, col, h, w)
        after = self._eroded(win)
        n, local, pairs = self._pairs(win, after)
        target = np.zeros(n, np.int32)
        for lab in range(1, n):
            group = pairs[pairs[:, 0] == lab, 1]
            if group.size == 0:
                target[lab] = self.root.size
                self.root = np.append(self.root, np.int32(self.root.size))
                continue
            keep = int(group.min())
            if group.size > 1:
                self.root[np.isin(self.root, group)] = keep
            target[lab] = keep
        self.labels[win[0]:win[2], win[1]:win[3]] = target[local]
