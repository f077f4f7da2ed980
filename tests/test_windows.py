"""nonzero_window: the bounding window of non-zero cells that cropping relies on everywhere."""
import numpy as np

from somgen.windows import nonzero_window


def test_window_of_2d_and_3d_arrays():
    mask = np.zeros((10, 12), bool)
    mask[2, 3] = mask[6, 8] = True
    assert nonzero_window(mask) == (slice(2, 7), slice(3, 9))
    data = np.zeros((10, 12, 4), np.uint8)
    data[4, 1, 3] = 7
    data[5, 10, 0] = 1
    assert nonzero_window(data) == (slice(4, 6), slice(1, 11))


def test_margin_is_clipped_and_empty_is_none():
    mask = np.zeros((10, 12), bool)
    mask[1, 10] = True
    assert nonzero_window(mask, margin=3) == (slice(0, 5), slice(7, 12))
    assert nonzero_window(np.zeros((5, 5, 2), np.uint8)) is None


def test_everything_outside_the_window_is_zero():
    rng = np.random.default_rng(0)
    data = np.zeros((40, 50, 3), np.uint8)
    data[10:20, 5:30] = rng.integers(0, 2, (10, 25, 3))
    rows, cols = nonzero_window(data)
    outside = data.copy()
    outside[rows, cols] = 0
    assert not outside.any() and data[rows, cols].any()
