"""The change-detection metrics of *Spot the Difference* (DESIGN.md "Predictions and metrics").

This is the one implementation used by ``somgen evaluate``, the Python API and the agents' rewards.

With ``B(p) = p > 0.5``, M* the ground truth, M0 the outdated map, M_T the prediction and E the
ground truth's explorable area, every cell of E falls into one of four *categories* fixed by the
ground truth side alone: ``FF`` (free in M0 and M*), ``ADD`` (free in M0, occupied in M*: an addition,
``D_gt = +1``), ``REM`` (occupied in M0, free in M*: a removal, ``D_gt = -1``) and ``OO`` (occupied in
both). A prediction adds one bit per cell, ``B(M_T)``, and the seen mask another. One histogram
``h[category, B(M_T), seen]`` over E then gives every count:

- ``A_pred = (B(M_T) & ~B(M0)) & E``  -> cells of FF or ADD with ``B(M_T)``;
- ``R_pred = (~B(M_T) & B(M0)) & E``  -> cells of REM or OO without ``B(M_T)``;
- ``I+ = |A_gt & A_pred| = h[ADD, 1]``, ``U+ = |A_gt| + |A_pred| - I+``, likewise ``I-`` and ``U-``;
- the masked (``m``) counts are the same on the ``seen = 1`` slice.

Metrics (``eps = 1e-8``): ``IoU+ = I+/(U+ + eps)``, ``IoU- = I-/(U- + eps)``,
``IoU = (I+ + I-)/(U+ + U- + eps)``, ``Acc = (I+ + I-)/(|A_gt| + |R_gt| + eps)``,
``Seen = |seen & N|/|N|`` over the navigable area N (the paper's "percentage of navigable area"; N is
E where no navigable mask is known) and ``Seen_E = |seen & E|/|E|`` over the explorable space (both 0
when empty); an episode without changes scores 0, not NaN.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..windows import nonzero_window

EPS = 1e-8

#: Metric names in the order of the paper's tables (fractions in [0, 1]; tables show x100).
METRICS: tuple[str, ...] = ("seen", "seen_explorable", "acc", "iou_plus", "iou_minus", "iou", "macc", "miou_plus", "miou_minus", "miou")

#: Labels of :data:`METRICS` as printed in the paper's tables.
METRIC_LABELS: dict[str, str] = {
    "seen": "Seen [%] (navigable)", "seen_explorable": "Seen [%] (explorable)", "acc": "Acc.", "iou_plus": "IoU+", "iou_minus": "IoU-", "iou": "IoU",
    "macc": "mAcc.", "miou_plus": "mIoU+", "miou_minus": "mIoU-", "miou": "mIoU",
}

#: Raw counts (cells) from which the metrics follow; ``m_*`` are restricted to seen cells.
#: ``correct`` counts the cells of E where ``B(M_T) = B(M*)`` (the difference reward's sum).
COUNTS: tuple[str, ...] = (
    "explorable", "seen_cells", "navigable", "seen_navigable", "correct",
    "added_gt", "removed_gt", "added_pred", "removed_pred", "i_plus", "u_plus", "i_minus", "u_minus",
    "m_added_gt", "m_removed_gt", "m_added_pred", "m_removed_pred", "m_i_plus", "m_u_plus", "m_i_minus", "m_u_minus",
)

# Category codes of a cell (see the module docstring); OUT marks cells outside E.
FF, ADD, REM, OO, OUT = 0, 1, 2, 3, 4
_BINS = 4 * (OUT + 1)  # code * 4 + B(M_T) * 2 + seen
_CHUNK_CELLS = 1 << 22  # cells per bincount call in the batched form (caps temporary memory)
#: ``cv2.calcHist`` counts in float32, exact below 2 ** 24 cells per window.
_EXACT_F32 = 1 << 24


def binary(p: np.ndarray) -> np.ndarray:
    """``B(p) = p > 0.5`` for float or integer probabilities; boolean arrays are returned unchanged.

    Integer arrays are read as probabilities (0 or 1), not as the SOM's ``round(255 * p)`` bytes:
    convert SOM data with :meth:`somgen.SOM.occupancy` first.
    """
    p = np.asarray(p)
    return p if p.dtype == np.bool_ else p > 0.5


def explorable_window(mask: np.ndarray) -> tuple[slice, slice]:
    """The smallest (rows, cols) window holding every True cell of ``mask`` (an empty window if none)."""
    return nonzero_window(mask) or (slice(0, 0), slice(0, 0))


@dataclass(frozen=True)
class ChangeTruth:
    """The ground-truth side of one episode, computed once and reused for every prediction and snapshot.

    Attributes:
        shape: the full map shape ``(H, W)``.
        window: the (rows, cols) slices of E's bounding box; cells outside it never count.
        code4: ``4 * category`` per cell of the window, uint8 (``OUT`` outside E).
        navigable: bool cells of the navigable area inside E in the window (None: E itself).
    """

    shape: tuple[int, int]
    window: tuple[slice, slice]
    code4: np.ndarray
    navigable: np.ndarray | None = None

    @classmethod
    def from_maps(cls, gt_occ: np.ndarray, m0_occ: np.ndarray, explorable: np.ndarray,
                  navigable: np.ndarray | None = None) -> "ChangeTruth":
        """From M* and M0 (probabilities or bool, binarised with ``B``), the explorable mask E and
        optionally the navigable area (bool or > 0.5; None: Seen counts over E)."""
        gt, m0, e = binary(gt_occ), binary(m0_occ), binary(explorable)
        if not gt.shape == m0.shape == e.shape or gt.ndim != 2:
            raise ValueError(f"M*, M0 and E must be (H, W) maps of one shape, got {gt.shape}, {m0.shape}, {e.shape}")
        window = explorable_window(e)
        nav = None if navigable is None else binary(navigable)[window]
        return cls.from_window(gt.shape, window, gt[window], m0[window], e[window], nav)

    @classmethod
    def from_window(cls, shape: tuple[int, int], window: tuple[slice, slice], gt_obstacles: np.ndarray,
                    m0_obstacles: np.ndarray, explorable: np.ndarray,
                    navigable: np.ndarray | None = None) -> "ChangeTruth":
        """From ``B(M*)``, ``B(M0)``, E (and the navigable area) cut to ``window`` (which must hold every cell of E)."""
        gt, m0, e = (np.asarray(a, dtype=bool) for a in (gt_obstacles, m0_obstacles, explorable))
        code = (m0.view(np.uint8) << 1) | gt.view(np.uint8)  # FF 0, ADD 1, REM 2, OO 3
        code[~e] = OUT
        nav = None if navigable is None else np.asarray(navigable, dtype=bool) & e
        return cls((int(shape[0]), int(shape[1])), window, (code << 2).astype(np.uint8), nav)

    # ------------------------------------------------------------------ counting
    def _crop(self, a: np.ndarray, name: str) -> np.ndarray:
        a = binary(a)
        if a.shape[-2:] != self.shape:
            raise ValueError(f"{name} has shape {a.shape}, expected (..., {self.shape[0]}, {self.shape[1]})")
        return a[(...,) + self.window]  # (not *: mypy reads that as 3.11 syntax)

    def histogram(self, pred_occ: np.ndarray, seen: np.ndarray | None = None) -> np.ndarray:
        """``h[..., category, B(M_T), seen]`` (int64, shape ``(..., 4, 2, 2)``) over the cells of E.

        ``pred_occ`` is ``(H, W)`` or a stack ``(K, H, W)``; ``seen`` likewise (None: every cell seen).
        """
        pred = self._crop(pred_occ, "prediction")
        seen_c = self._crop(seen, "seen") if seen is not None else np.ones(pred.shape[-2:], dtype=bool)
        batched = pred.ndim == 3
        pred3 = pred if batched else pred[None]
        seen3 = seen_c if seen_c.ndim == 3 else np.broadcast_to(seen_c, pred3.shape)
        if seen3.shape != pred3.shape:
            raise ValueError(f"seen has shape {seen3.shape}, expected {pred3.shape}")
        k = pred3.shape[0]
        cells = max(1, self.code4.size)
        out = np.zeros((k, _BINS), dtype=np.int64)
        step = max(1, _CHUNK_CELLS // cells)
        for start in range(0, k, step):
            stop = min(k, start + step)
            idx = self.code4[None] | (pred3[start:stop].view(np.uint8) << 1) | seen3[start:stop].view(np.uint8)
            if stop - start == 1 and cells < _EXACT_F32:     # one map: a uint8 histogram, no int64 copy
                hist = cv2.calcHist([np.ascontiguousarray(idx[0])], [0], None, [_BINS], [0, _BINS])
                out[start] = np.rint(np.asarray(hist).reshape(-1)).astype(np.int64)
                continue
            flat = idx.astype(np.int64) + (_BINS * np.arange(stop - start, dtype=np.int64))[:, None, None]
            out[start:stop] = np.bincount(flat.ravel(), minlength=_BINS * (stop - start)).reshape(stop - start, _BINS)
        hist = out[:, : 4 * OUT].reshape(k, 4, 2, 2)
        return hist if batched else hist[0]

    def counts(self, pred_occ: np.ndarray, seen: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """The raw counts of :data:`COUNTS` (int64 scalars, or ``(K,)`` arrays for a stack)."""
        out = counts_from_histogram(self.histogram(pred_occ, seen))
        if self.navigable is not None:
            nav = self.navigable
            out["navigable"] = np.broadcast_to(np.int64(np.count_nonzero(nav)), np.shape(out["explorable"])).copy()
            if seen is None:
                out["seen_navigable"] = out["navigable"].copy()
            else:
                s = self._crop(seen, "seen")
                out["seen_navigable"] = np.count_nonzero(s & nav, axis=(-2, -1)).astype(np.int64)
        return {k: out[k] for k in COUNTS}

    def correct_cells(self, occ: np.ndarray) -> np.ndarray:
        """Cells of E where ``B(occ) = B(M*)``: ``sum 1[M = M*]`` of the paper's difference reward."""
        return counts_from_histogram(self.histogram(occ))["correct"]


def counts_from_histogram(h: np.ndarray) -> dict[str, np.ndarray]:
    """Turn ``h[..., category, B(M_T), seen]`` into the named counts of :data:`COUNTS`."""
    def block(hs: np.ndarray, prefix: str) -> dict[str, np.ndarray]:
        added_gt, removed_gt = hs[..., ADD, :].sum(-1), hs[..., REM, :].sum(-1)
        i_plus, i_minus = hs[..., ADD, 1], hs[..., REM, 0]
        added_pred = hs[..., FF, 1] + i_plus
        removed_pred = i_minus + hs[..., OO, 0]
        return {f"{prefix}added_gt": added_gt, f"{prefix}removed_gt": removed_gt,
                f"{prefix}added_pred": added_pred, f"{prefix}removed_pred": removed_pred,
                f"{prefix}i_plus": i_plus, f"{prefix}u_plus": added_gt + added_pred - i_plus,
                f"{prefix}i_minus": i_minus, f"{prefix}u_minus": removed_gt + removed_pred - i_minus}

    h = np.asarray(h, dtype=np.int64)
    out = {"explorable": h.sum(axis=(-3, -2, -1)), "seen_cells": h[..., 1].sum(axis=(-2, -1)),
           "correct": h[..., FF, 0, :].sum(-1) + h[..., ADD, 1, :].sum(-1) + h[..., REM, 0, :].sum(-1)
           + h[..., OO, 1, :].sum(-1)}
    out.update(block(h.sum(axis=-1), ""))
    out.update(block(h[..., 1], "m_"))
    out["navigable"], out["seen_navigable"] = out["explorable"], out["seen_cells"]  # N = E unless known
    return {k: out[k] for k in COUNTS}


def metrics_from_counts(counts: dict) -> dict[str, np.ndarray]:
    """The metrics of :data:`METRICS` (fractions) from counts; works on scalars and arrays alike.

    Summed counts give *pooled* metrics; the paper's tables average per-episode metrics instead.
    """
    c = {k: np.asarray(counts[k], dtype=np.float64) for k in COUNTS if k != "correct" and k in counts}
    nav = c.get("navigable", c["explorable"])
    out = {"seen": c.get("seen_navigable", c["seen_cells"]) / np.maximum(nav, 1.0),
           "seen_explorable": c["seen_cells"] / np.maximum(c["explorable"], 1.0)}
    for prefix, name in (("", ""), ("m_", "m")):
        ip, im, up, um = (c[f"{prefix}{k}"] for k in ("i_plus", "i_minus", "u_plus", "u_minus"))
        changed = c[f"{prefix}added_gt"] + c[f"{prefix}removed_gt"]
        out[f"{name}acc"] = (ip + im) / (changed + EPS)
        out[f"{name}iou_plus"] = ip / (up + EPS)
        out[f"{name}iou_minus"] = im / (um + EPS)
        out[f"{name}iou"] = (ip + im) / (up + um + EPS)
    return {k: out[k] for k in METRICS}


def _scalars(d: dict) -> dict:
    return {k: (float(v) if k in METRICS else int(v)) for k, v in d.items()}


def change_metrics(gt_occ: np.ndarray, m0_occ: np.ndarray, pred_occ: np.ndarray, explorable: np.ndarray,
                   seen: np.ndarray | None = None) -> dict:
    """Metrics and counts of one final map: ``{metric: float, count: int}`` (:data:`METRICS` + :data:`COUNTS`).

    Maps are ``(H, W)``: occupancies as probabilities or bool (binarised with ``p > 0.5``), ``explorable``
    the ground truth's E, ``seen`` the agent's seen mask (None: everything seen).
    """
    counts = ChangeTruth.from_maps(gt_occ, m0_occ, explorable).counts(pred_occ, seen)
    return _scalars({**metrics_from_counts(counts), **counts})


def change_metrics_batch(gt_occ: np.ndarray, m0_occ: np.ndarray, pred_steps: np.ndarray, explorable: np.ndarray,
                         seen_steps: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """:func:`change_metrics` for a stack of snapshots ``(K, H, W)``: each entry is a ``(K,)`` array."""
    pred_steps = np.asarray(pred_steps)
    if pred_steps.ndim != 3:
        raise ValueError(f"snapshots must be (K, H, W), got {pred_steps.shape}")
    counts = ChangeTruth.from_maps(gt_occ, m0_occ, explorable).counts(pred_steps, seen_steps)
    return {**metrics_from_counts(counts), **counts}
