"""Rewards for training agents on *Spot the Difference* (paper section III-C).

- The **difference reward** ``r_diff = sum 1[M_t = M*] - sum 1[M_{t-1} = M*]``: the change, from one
  step to the next, in the number of cells whose binarised occupancy ``B(p) = p > 0.5`` agrees with the
  ground truth. The sum runs over the ground truth's explorable cells E (cells outside E are unknown to
  the ground truth and never count in the metrics either). Over an episode the rewards telescope to
  ``correct(M_T) - correct(M_0)``.
- The **coverage reward**: the increase of the seen explorable area, ``|seen_t & E| - |seen_{t-1} & E|``,
  in cells or, with ``cell_area = resolution ** 2``, in square metres. When the seen mask only grows it
  equals the newly seen explorable area.
- The **anticipation reward** (Ramakrishnan et al., *Occupancy Anticipation*, ECCV 2020): the increase of
  the correctly mapped explorable area, ``|K_t & E & [B(M_t) = B(M*)]| - |K_{t-1} & E & [B(M_{t-1}) = B(M*)]|``,
  where ``K_t`` are the cells the agent holds a belief about (observed or anticipated by a model). A cell
  counts only once the agent knows it and only while its belief is right, so wrong beliefs cost reward.

The counting is :class:`somgen.evaluation.metrics.ChangeTruth`'s, the same code as the metrics.
"""
from __future__ import annotations

import numpy as np

from .metrics import ChangeTruth, binary


def _truth(gt_occ: np.ndarray, explorable: np.ndarray | None) -> ChangeTruth:
    gt = binary(gt_occ)
    e = np.ones(gt.shape[-2:], dtype=bool) if explorable is None else explorable
    return ChangeTruth.from_maps(gt, gt, e)


def correct_cells(occ: np.ndarray, gt_occ: np.ndarray, explorable: np.ndarray | None = None) -> np.ndarray:
    """``sum 1[B(occ) = B(M*)]`` over E (None: every cell); ``occ`` may be ``(H, W)`` or ``(K, H, W)``."""
    return _truth(gt_occ, explorable).correct_cells(occ)


def difference_reward(prev_occ: np.ndarray, curr_occ: np.ndarray, gt_occ: np.ndarray,
                      explorable: np.ndarray | None = None) -> int:
    """``r_diff`` between two consecutive maps ``M_{t-1}``, ``M_t`` and the ground truth ``M*`` (cells)."""
    truth = _truth(gt_occ, explorable)
    return int(truth.correct_cells(curr_occ)) - int(truth.correct_cells(prev_occ))


def coverage_reward(prev_seen: np.ndarray, curr_seen: np.ndarray, explorable: np.ndarray | None = None,
                    cell_area: float = 1.0) -> float:
    """Increase of the seen explorable area from ``seen_{t-1}`` to ``seen_t`` (cells x ``cell_area``)."""
    prev, curr = binary(prev_seen), binary(curr_seen)
    e = np.ones(curr.shape, dtype=bool) if explorable is None else binary(explorable)
    return float(np.count_nonzero(curr & e) - np.count_nonzero(prev & e)) * cell_area


def anticipated_correct(occ: np.ndarray, known: np.ndarray, gt_occ: np.ndarray,
                        explorable: np.ndarray | None = None) -> int:
    """``|K & E & [B(occ) = B(M*)]|``: known explorable cells whose belief is right (the anticipation reward's sum)."""
    ok = (binary(occ) == binary(gt_occ)) & binary(known)
    return int(np.count_nonzero(ok if explorable is None else ok & binary(explorable)))


def anticipation_reward(prev_occ: np.ndarray, curr_occ: np.ndarray, prev_known: np.ndarray, curr_known: np.ndarray,
                        gt_occ: np.ndarray, explorable: np.ndarray | None = None, cell_area: float = 1.0) -> float:
    """Increase of the correctly anticipated explorable area from step ``t-1`` to ``t`` (cells x ``cell_area``)."""
    return float(anticipated_correct(curr_occ, curr_known, gt_occ, explorable)
                 - anticipated_correct(prev_occ, prev_known, gt_occ, explorable)) * cell_area


class DifferenceReward:
    """Step-wise ``r_diff`` for one episode: the ground truth is prepared once, each call costs one count.

    Example: ``r = DifferenceReward(gt, e); r.reset(m0); r(m1) + r(m2)`` equals
    ``correct_cells(m2, gt, e) - correct_cells(m0, gt, e)``.
    """

    def __init__(self, gt_occ: np.ndarray, explorable: np.ndarray | None = None) -> None:
        self._truth = _truth(gt_occ, explorable)
        self._last: int | None = None

    def reset(self, initial_occ: np.ndarray) -> None:
        """Start an episode from ``M_0`` (the outdated map)."""
        self._last = int(self._truth.correct_cells(initial_occ))

    def __call__(self, occ: np.ndarray) -> int:
        """The reward for reaching ``M_t = occ`` from the previous map."""
        if self._last is None:
            raise RuntimeError("call reset(initial_occ) before the first step")
        now = int(self._truth.correct_cells(occ))
        reward, self._last = now - self._last, now
        return reward


class CoverageReward:
    """Step-wise coverage reward for one episode (see :func:`coverage_reward`)."""

    def __init__(self, explorable: np.ndarray | None = None, cell_area: float = 1.0) -> None:
        self._e = None if explorable is None else binary(explorable)
        self._cell_area = float(cell_area)
        self._last: int | None = None

    def _area(self, seen: np.ndarray) -> int:
        s = binary(seen)
        return int(np.count_nonzero(s if self._e is None else s & self._e))

    def reset(self, initial_seen: np.ndarray | None = None) -> None:
        """Start an episode (``initial_seen`` None: nothing seen yet)."""
        self._last = 0 if initial_seen is None else self._area(initial_seen)

    def __call__(self, seen: np.ndarray) -> float:
        """The reward for the seen mask ``seen_t``."""
        if self._last is None:
            raise RuntimeError("call reset() before the first step")
        now = self._area(seen)
        reward, self._last = now - self._last, now
        return reward * self._cell_area


class AnticipationReward:
    """Step-wise anticipation reward for one episode (see :func:`anticipation_reward`)."""

    def __init__(self, gt_occ: np.ndarray, explorable: np.ndarray | None = None, cell_area: float = 1.0) -> None:
        self._gt = binary(gt_occ)
        self._e = None if explorable is None else binary(explorable)
        self._cell_area = float(cell_area)
        self._last: int | None = None

    def reset(self, initial_occ: np.ndarray | None = None, initial_known: np.ndarray | None = None) -> None:
        """Start an episode (``initial_known`` None: the agent knows no cell yet)."""
        if initial_known is not None and initial_occ is not None:
            self._last = anticipated_correct(initial_occ, initial_known, self._gt, self._e)
        else:
            self._last = 0

    def __call__(self, occ: np.ndarray, known: np.ndarray) -> float:
        """The reward for the map ``M_t = occ`` known on ``known`` (observed or anticipated cells)."""
        if self._last is None:
            raise RuntimeError("call reset() before the first step")
        now = anticipated_correct(occ, known, self._gt, self._e)
        reward, self._last = now - self._last, now
        return reward * self._cell_area
