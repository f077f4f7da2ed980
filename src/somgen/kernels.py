"""The one disk kernel of somgen: the cells whose centre lies within a radius of the middle cell's centre."""
from __future__ import annotations

import math

import numpy as np


def disk(radius_cells: float) -> np.ndarray:
    """A ``(2n+1, 2n+1)`` uint8 disk, ``n = ceil(radius_cells)``: offsets ``(i, j)`` with ``i^2 + j^2 <= r^2``.

    Radius 0 is the single middle cell. A 0.1 m radius on a 0.05 m grid (r = 2) has 13 cells.
    """
    r = max(float(radius_cells), 0.0)
    n = int(math.ceil(r - 1e-9))
    i, j = np.mgrid[-n:n + 1, -n:n + 1]
    return (i * i + j * j <= r * r + 1e-9).astype(np.uint8)
