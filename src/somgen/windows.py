"""The bounding window of the non-zero cells of a map: most maps fill a small part of their grid, so work
(labelling, erosion, metrics, compression, rendering) runs on this window instead of the whole grid."""
from __future__ import annotations

import numpy as np


def nonzero_window(array: np.ndarray, margin: int = 0) -> tuple[slice, slice] | None:
    """Smallest ``(rows, cols)`` window holding every non-zero cell of an ``(H, W, ...)`` array, grown by
    ``margin`` cells and clipped to the array; None when every cell is zero."""
    h, w = array.shape[:2]
    # Reductions over whole contiguous rows, never over the short trailing axis (several times slower).
    rows = np.flatnonzero(array.reshape(h, -1).any(axis=1))
    if rows.size == 0:
        return None
    r0, r1 = int(rows[0]), int(rows[-1]) + 1
    cols = np.flatnonzero(array[r0:r1].reshape(r1 - r0, -1).any(axis=0).reshape(w, -1).any(axis=1))
    return (slice(max(r0 - margin, 0), min(r1 + margin, h)),
            slice(max(int(cols[0]) - margin, 0), min(int(cols[-1]) + 1 + margin, w)))
