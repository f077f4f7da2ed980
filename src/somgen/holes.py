"""Filling the holes of a 2-D mask: the one implementation somgen uses (indoor mask, unobserved tall objects,
placement footprints).

A hole is a background cell that no 4-connected path of background cells joins to the map's border, which is
what :func:`scipy.ndimage.binary_fill_holes` fills with its default structure (tested equal). Done with one
OpenCV labelling of the padded background instead of SciPy's iterated erosion: several times faster on a
whole floor, and build-som no longer imports SciPy for it.
"""
from __future__ import annotations

import cv2
import numpy as np


def fill_holes(mask: np.ndarray) -> np.ndarray:
    """``mask`` (2-D, any dtype: nonzero is foreground) with its holes filled, as a new bool array."""
    m = np.asarray(mask).astype(bool, copy=False)
    if m.ndim != 2:
        raise ValueError(f"fill_holes takes a 2-D mask, got {m.ndim} dimensions")
    if m.size == 0:
        return m.copy()
    background = np.pad(~m, 1, constant_values=True).view(np.uint8)   # the pad joins every border cell
    _, labels = cv2.connectedComponents(background, connectivity=4)
    return labels[1:-1, 1:-1] != labels[0, 0]
