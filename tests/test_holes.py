"""``somgen.holes.fill_holes`` fills what SciPy's ``binary_fill_holes`` fills (default structure), on any mask."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.ndimage import binary_fill_holes

from somgen.holes import fill_holes


@settings(max_examples=300, deadline=None)
@given(arrays(bool, st.tuples(st.integers(1, 24), st.integers(1, 24))))
def test_equals_scipys_fill_holes(mask):
    assert np.array_equal(fill_holes(mask), binary_fill_holes(mask))


def test_known_cases():
    ring = np.zeros((5, 5), bool)
    ring[1:4, 1:4] = True
    ring[2, 2] = False
    assert fill_holes(ring)[2, 2] and fill_holes(ring).sum() == 9
    diagonal_leak = ring.copy()
    diagonal_leak[1, 1] = False                    # the hole touches the outside only at a corner: still a hole
    assert fill_holes(diagonal_leak)[2, 2] and not fill_holes(diagonal_leak)[1, 1]
    open_side = ring.copy()
    open_side[2, 1] = False                        # a 4-connected way out: not a hole
    assert not fill_holes(open_side)[2, 2]
    border = np.ones((3, 3), bool)
    border[0, 1] = False                           # background on the border is outside
    assert not fill_holes(border)[0, 1]
    assert fill_holes(np.zeros((0, 4), bool)).shape == (0, 4)
    assert fill_holes(np.array([[0, 2], [3, 0]], np.uint8)).tolist() == [[False, True], [True, False]]


def test_refuses_other_dimensions():
    with pytest.raises(ValueError, match="2-D"):
        fill_holes(np.zeros((2, 2, 2), bool))
