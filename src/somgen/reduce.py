"""Reductions over a short axis (a triangle's 3 corners, a clipped polygon's 9 points) done as element-wise
ufunc calls over its slices.

numpy reduces a short, strided axis one tiny inner loop per row; folding the slices with the same ufunc
gives the same values (``minimum``, ``maximum``, ``logical_and``/``or`` are exact, and ``add`` adds in the
same order as ``add.reduce`` over an axis this short) several times faster on millions of rows.
"""
from __future__ import annotations

import numpy as np


def fold(op: np.ufunc, a: np.ndarray, axis: int) -> np.ndarray:
    """``op.reduce(a, axis=axis)`` as ``op(op(a[0], a[1]), a[2]) ...`` over the slices of ``axis``."""
    parts = np.moveaxis(np.asarray(a), axis, 0)
    out = np.array(parts[0], copy=True)
    for part in parts[1:]:
        op(out, part, out=out)
    return out
