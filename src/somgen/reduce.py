"""Reductions over a short axis (a triangle's 3 corners, a clipped polygon's 9 points) done as element-wise
ufunc calls over its slices.

numpy reduces a short, strided axis one tiny inner loop per row; folding the slices with the same ufunc
gives the same values (``minimum``, ``maximum``, ``logical_and``/``or`` are exact; ``add`` adds in the same
order as ``add.reduce`` over the 2- and 3-long axes somgen folds, while numpy sums a 9-long float32 axis
pairwise and may differ in the last bit: ``tests/test_reduce.py``), about 5 x faster on millions of rows
(measured on the benchmark floor's 1.1 M triangles: docs/build-som.md).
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
