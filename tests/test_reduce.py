"""``somgen.reduce.fold`` gives the values of ``ufunc.reduce`` (the corner reductions of floors, navigable and
the instance layer rely on it)."""
from __future__ import annotations

import numpy as np
import pytest

from somgen.reduce import fold


@pytest.mark.parametrize("op", [np.minimum, np.maximum, np.add, np.logical_and, np.logical_or])
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_fold_equals_reduce(op, axis):
    rng = np.random.default_rng(0)
    # add: the short axes somgen folds (a triangle's 3 corners, 2 axes); a 9-long float32 axis is summed
    # pairwise by numpy and differs in the last bit (measured), so it is not claimed
    a = rng.normal(size=(50, 3, 3 if op is np.add else 9)).astype(np.float32)
    if op in (np.logical_and, np.logical_or):
        a = a > 0
    got = fold(op, a, axis)
    want = op.reduce(a, axis=axis)
    assert got.dtype == want.dtype
    np.testing.assert_array_equal(got, want)  # bit-equal, float32 sums included


def test_fold_leaves_its_input_alone():
    a = np.arange(12.0).reshape(4, 3)
    before = a.copy()
    fold(np.add, a, 1)
    np.testing.assert_array_equal(a, before)
