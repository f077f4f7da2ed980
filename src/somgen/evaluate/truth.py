"""The ground-truth side of an episode, read once per file and cached: M*, E and the outdated map's B(M0).

Many episodes share a floor (about 26 floors x 10 variants for MP3D test's 610 episodes), so the
floor's ``B(M*)`` and E are cached per SOM path and the episode's :class:`ChangeTruth` per
(SOM, variant) pair; callers process episodes grouped by floor so that each file is read once.
Only the bounding box of E (the *window*) is kept: no cell outside E ever counts.

``B(M0)`` comes from the variant's ``diff = B(M*) - B(M0)`` (DESIGN.md) when the variant's
``original`` is the episode's SOM and the diff agrees with it in the window (``+1`` only on obstacles
of M*, ``-1`` only on its free cells); otherwise the variant's full data is read. Both give the same
map; the first avoids decompressing the ``(H, W, C + 1)`` class channels a second time.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..errors import SomgenError
from ..som.container import SOM, obstacle_mask
from ..som.io import read_som, read_variant_diff
from .metrics import ChangeTruth, explorable_window


@dataclass(frozen=True)
class FloorTruth:
    """``B(M*)`` and E of a ground-truth SOM inside the window of E."""

    shape: tuple[int, int]
    window: tuple[slice, slice]
    obstacles: np.ndarray
    explorable: np.ndarray


def window_obstacles(som: SOM, window: tuple[slice, slice]) -> np.ndarray:
    """``B(occupancy)`` of ``som`` inside ``window``: ``sum_c round(255 p_c) >= 128``, i.e. occupancy > 0.5.

    Equal to ``som.obstacles()[window]`` without the float copy of the whole ``(H, W, C)`` map.
    """
    return obstacle_mask(som.data[window[0], window[1]], som.num_classes)


@lru_cache(maxsize=2)
def floor_truth(som_path: str) -> FloorTruth:
    """The :class:`FloorTruth` of the SOM at ``som_path`` (cached: episodes share floors)."""
    som = read_som(som_path)
    if som.variant is not None:
        raise SomgenError(som_path, "info.som_path names a manipulated variant, not an original SOM",
                          "point som_path at the floor's som.h5")
    e = som.explorable
    window = explorable_window(e)
    return FloorTruth(som.shape, window, window_obstacles(som, window), e[window])


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.is_file() and os.path.samefile(a, b)
    except OSError:
        return False


def outdated_obstacles(variant_path: str, som_path: str, floor: FloorTruth, data_root: str | None = None) -> np.ndarray:
    """``B(M0)`` inside the floor's window for the variant at ``variant_path`` of the SOM at ``som_path``."""
    attrs, diff = read_variant_diff(variant_path)
    if tuple(attrs["shape"][:2]) != floor.shape:
        raise SomgenError(variant_path, f"grid {tuple(attrs['shape'][:2])} differs from its SOM's {floor.shape} ({som_path})",
                          "regenerate the variants of this SOM with 'somgen manipulate'")
    original = str(attrs.get("original", ""))
    bases = [Path(variant_path).parent] + ([Path(data_root)] if data_root else [])
    if original and any(_same_file(base / original, Path(som_path)) for base in bases):
        d = diff[floor.window]
        plus, minus = d == 1, d == -1
        gt = floor.obstacles
        consistent = (np.count_nonzero(plus) + np.count_nonzero(minus) == np.count_nonzero(d)
                      and not np.any(plus & ~gt) and not np.any(minus & gt))
        if consistent:
            return (gt & ~plus) | minus
    return window_obstacles(read_som(variant_path), floor.window)


@lru_cache(maxsize=4)
def episode_truth(som_path: str, variant_path: str, data_root: str | None = None) -> ChangeTruth:
    """The :class:`ChangeTruth` of an episode on ``som_path`` with the outdated map ``variant_path``."""
    floor = floor_truth(som_path)
    m0 = outdated_obstacles(variant_path, som_path, floor, data_root)
    return ChangeTruth.from_window(floor.shape, floor.window, floor.obstacles, m0, floor.explorable)
