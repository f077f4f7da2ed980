"""The ground-truth side of an episode, read once per file and cached: M*, E and the outdated map's B(M0).

Many episodes share a floor (about 26 floors x 10 variants for MP3D test's 610 episodes), so the
floor's ``B(M*)`` and E are cached per SOM path and the episode's :class:`ChangeTruth` per
(SOM, variant) pair; callers process episodes grouped by floor so that each file is read once.
Only the bounding box of E (the *window*) is kept: no cell outside E ever counts.

``B(M0)`` is read from the variant's own data inside the window (HDF5 reads only the chunks there).
When the variant's ``original`` is the episode's SOM, its stored ``diff = B(M*) - B(M0)`` (DESIGN.md)
must equal what the two maps give in the window (the only cells that count); a variant whose diff
disagrees (a stale or hand-edited file) is refused with one line naming it, rather than scored.

The floor also keeps what the evaluator needs to replay visibility from an agent's true path
(:mod:`somgen.evaluation.visibility`): the ray-casting codes of M* and the window's grid.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..agent.sensor import low_obstacles, sensing_codes
from ..errors import SomgenError
from ..grid import MapGrid
from ..som.container import SOM, obstacle_mask
from ..som.io import _bad, _check, _open, read_som, read_variant_diff
from .metrics import ChangeTruth, explorable_window


@dataclass(frozen=True)
class FloorTruth:
    """``B(M*)`` and E of a ground-truth SOM inside the window of E."""

    shape: tuple[int, int]
    window: tuple[slice, slice]
    obstacles: np.ndarray
    explorable: np.ndarray
    navigable: np.ndarray | None = None
    codes: np.ndarray | None = None  # agent.sensor.sensing_codes of M* in the window
    grid: MapGrid | None = None  # the window's grid (cell (0, 0) is the window's first)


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
    r, c = window
    grid = som.grid.crop(r.start, c.start, r.stop - r.start, c.stop - c.start)
    sub = SOM(som.data[window], som.navigable[window], grid, som.preset)
    obstacles, explorable = window_obstacles(som, window), e[window]
    codes = sensing_codes(obstacles, explorable, low_obstacles(sub))
    return FloorTruth(som.shape, window, obstacles, explorable, som.navigable[window], codes, grid)


def read_window_obstacles(path: str | os.PathLike, window: tuple[slice, slice]) -> np.ndarray:
    """``B(occupancy)`` of the SOM file at ``path`` inside ``window``, reading only that part of its data."""
    with _open(path) as f:
        attrs = _check(f, path)
        try:
            data = f["som"][window[0], window[1]]
        except (OSError, ValueError) as exc:
            raise _bad(path, f"cannot read its data ({exc.__class__.__name__}; truncated?)") from None
    return obstacle_mask(data, len(attrs["class_names"]))


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.is_file() and os.path.samefile(a, b)
    except OSError:
        return False


def outdated_obstacles(variant_path: str, som_path: str, floor: FloorTruth, data_root: str | None = None) -> np.ndarray:
    """``B(M0)`` inside the floor's window for the variant at ``variant_path`` of the SOM at ``som_path``.

    Raises :class:`SomgenError` naming the variant if its stored diff disagrees with its data.
    """
    attrs, diff = read_variant_diff(variant_path)
    if tuple(attrs["shape"][:2]) != floor.shape:
        raise SomgenError(variant_path, f"grid {tuple(attrs['shape'][:2])} differs from its SOM's {floor.shape} ({som_path})",
                          "regenerate the variants of this SOM with 'somgen manipulate'")
    m0 = read_window_obstacles(variant_path, floor.window)
    original = str(attrs.get("original", ""))
    bases = [Path(variant_path).parent] + ([Path(data_root)] if data_root else [])
    if original and any(_same_file(base / original, Path(som_path)) for base in bases):
        inside = diff[floor.window]
        expected = floor.obstacles.view(np.int8) - m0.view(np.int8)
        wrong = int(np.count_nonzero(inside != expected))  # outside the window no cell ever counts
        if wrong:
            raise SomgenError(variant_path, f"its stored diff disagrees with B(original) - B(variant) in {wrong} cells "
                              "(stale diff)", "regenerate this variant with 'somgen manipulate'")
    return m0


@lru_cache(maxsize=4)
def episode_truth(som_path: str, variant_path: str, data_root: str | None = None) -> ChangeTruth:
    """The :class:`ChangeTruth` of an episode on ``som_path`` with the outdated map ``variant_path``."""
    floor = floor_truth(som_path)
    m0 = outdated_obstacles(variant_path, som_path, floor, data_root)
    return ChangeTruth.from_window(floor.shape, floor.window, floor.obstacles, m0, floor.explorable, floor.navigable)
