"""The one disk kernel of somgen, and the one rule of what a radius in cells means.

A radius of ``r`` cells is the set of cells whose **centre** lies within ``r`` (Euclidean, in cell
units, ``r = metres / resolution`` without rounding) of the middle cell's centre: offsets ``(i, j)``
with ``i^2 + j^2 <= r^2``. Every disk, footprint and clearance in somgen is :func:`disk`: the episodes'
start clearance, the agents' body, manipulation's placement clearance and agent radius, the navigable
area's agent radius, the synthetic furnisher's passage check and the indoor mask's closing and margin.

Where the geometry is known only to lie *somewhere* in a cell (navigable's touched cells), a caller
that must keep a guarantee about distances to it grows the radius by :data:`HALF_DIAGONAL` (the
farthest a point of a cell is from its centre) instead of using another kernel shape.
"""
from __future__ import annotations

import math

import numpy as np

#: The farthest a point of a cell lies from the cell's centre, in cells.
HALF_DIAGONAL = math.sqrt(2.0) / 2


def disk(radius_cells: float) -> np.ndarray:
    """A ``(2n+1, 2n+1)`` uint8 disk, ``n = ceil(radius_cells)``: offsets ``(i, j)`` with ``i^2 + j^2 <= r^2``.

    Radius 0 is the single middle cell. A 0.1 m radius on a 0.05 m grid (r = 2) has 13 cells; a radius
    that is a float a rounding error below a whole number (0.15 / 0.05) counts as that number.
    """
    r = max(float(radius_cells), 0.0)
    n = int(math.ceil(r - 1e-9))
    i, j = np.mgrid[-n:n + 1, -n:n + 1]
    return (i * i + j * j <= r * r + 1e-9).astype(np.uint8)
