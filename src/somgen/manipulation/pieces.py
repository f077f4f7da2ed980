"""Pieces of a variant's free floor kept up to date per edit, so a move is checked in time local to it.

The connectivity rule of placement.py: the free explorable space eroded by the agent radius must not be
split by a moved object. Re-labelling the whole floor per candidate place costs O(map) each, O(objects x
map) per variant. Here the labels are computed once per variant and then edited in a window around each
change:

- *Blocking* cells (an object placed): the eroded free space changes only within the agent radius of
  the footprint, so inside the window ``W`` = footprint grown by radius + 1 the ring of ``W`` is unchanged.
  If the cells of every old piece that remain in ``W`` form one 8-connected piece inside ``W``, no piece
  is split (a path leaving ``W`` re-enters through the unchanged ring, which that one local piece joins).
  Otherwise (rare: a move near a narrow passage or a loop), that piece is labelled on its own box (kept
  per label) to decide.
- *Freeing* cells (an object lifted): pieces may merge; the local pieces of ``W`` join the old pieces they
  touch through a union-find table over the labels, so the labels outside ``W`` are never rewritten.
"""
from __future__ import annotations

from collections.abc import Callable
from typing import Any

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

    labels: np.ndarray  # (H, W) int32 labels (OpenCV's stubs type them as int or float)

    def __init__(self, free: Callable[[int, int, int, int], np.ndarray], shape: tuple[int, int],
                 agent: np.ndarray) -> None:
        self._free, self.shape, self._agent = free, shape, agent
        self._pad = agent.shape[0] // 2
        self.piece_checks = 0
        self.relabel()

    def copy(self, free: Callable[[int, int, int, int], np.ndarray]) -> FreePieces:
        """An independent copy of these pieces reading the free cells through ``free`` (another workspace's
        state, equal to this one's now): each variant starts from the floor's labelling without labelling it."""
        twin = object.__new__(FreePieces)
        twin._free, twin.shape, twin._agent, twin._pad = free, self.shape, self._agent, self._pad
        twin.piece_checks = 0
        twin.labels, twin.boxes, twin.root = self.labels.copy(), self.boxes.copy(), self.root.copy()
        return twin

    def relabel(self) -> None:
        """Label the whole floor (once per variant), with each label's box ``(r0, c0, r1, c1)``."""
        free = self._eroded((0, 0, *self.shape)).view(np.uint8)
        n, labels, stats, _ = cv2.connectedComponentsWithStatsWithAlgorithm(free, 8, cv2.CV_32S, cv2.CCL_SPAGHETTI)
        self.labels: np.ndarray[Any, np.dtype[np.int32]] = np.asarray(labels, dtype=np.int32)
        x, y, w, h = (stats[:, i].astype(np.int64) for i in range(4))
        self.boxes = np.stack([y, x, y + h, x + w], axis=1)
        self.root = np.arange(n, dtype=np.int32)

    def _grow_boxes(self, labels: np.ndarray, win: Window) -> None:
        """Labels written on ``win`` now own cells there: grow their boxes to hold it."""
        labs = labels[labels > 0]
        if labs.size:
            b = self.boxes[labs]
            b[:, :2] = np.minimum(b[:, :2], win[:2])
            b[:, 2:] = np.maximum(b[:, 2:], win[2:])
            self.boxes[labs] = b

    def _piece_box(self, root: int) -> Window:
        """A box holding every cell of the piece ``root`` (the union of its labels' boxes)."""
        b = self.boxes[np.flatnonzero(self.root == root)]
        return int(b[:, 0].min()), int(b[:, 1].min()), int(b[:, 2].max()), int(b[:, 3].max())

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
        if not both.any():
            return n, local, np.zeros((0, 2), np.int32)
        # distinct pairs through one 1-D unique of local * R + root (sorted by local, then root, as before)
        span = np.int64(self.root.size)
        key = np.unique(local[both].astype(np.int64) * span + old[both])
        pairs = np.stack([key // span, key % span], axis=1).astype(np.int32)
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
            self.piece_checks += 1
            if any(self._piece_splits(int(r), (row, col, solid)) for r in roots[count > 1]):
                return True
        lookup = np.zeros(int(local.max()) + 1 if local.size else 1, np.int32)
        lookup[pairs[:, 0]] = pairs[:, 1]
        self.labels[win[0]:win[2], win[1]:win[3]] = lookup[local]
        self._grow_boxes(pairs[:, 1], win)
        return False

    def _piece_splits(self, root: int, solid: tuple[int, int, np.ndarray]) -> bool:
        """Whether the piece ``root`` falls apart with ``solid`` blocked, decided on the piece's box.

        Exact: every cell of the piece lies in its box, and a path between two of its cells runs through
        cells of the piece only (other pieces are not connected to it).
        """
        box = self._piece_box(root)
        after = self._eroded(box, solid)
        _, local = _label(after)
        mine = (self.root[self.labels[box[0]:box[2], box[1]:box[3]]] == root) & after
        return np.unique(local[mine]).size > 1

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
                self.boxes = np.append(self.boxes, [win], axis=0)
                continue
            keep = int(group.min())
            if group.size > 1:
                self.root[np.isin(self.root, group)] = keep
            target[lab] = keep
        self.labels[win[0]:win[2], win[1]:win[3]] = target[local]
        self._grow_boxes(target, win)
