"""The ground-truth side of an episode, read once per content and cached: M*, E and the outdated map's B(M0).

Many episodes share a floor (about 26 floors x 10 variants for MP3D test's 610 episodes), so the
floor's ``B(M*)`` and E are cached per SOM *content hash*, and the variant's ``B(M0)`` with the result of
its diff check and the episode's :class:`ChangeTruth` per (SOM, variant) content pair: a map is decoded
and verified once per process whatever path (or hard link) names it. Callers process episodes grouped by
that pair so that each worker reads each map once.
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
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from ..agent.sensor import low_obstacles, sensing_codes
from ..errors import SomgenError
from ..grid import MapGrid
from ..hashing import cached_digest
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
    sha256: str = ""  # content hash of the SOM file it was read from
    som_grid: MapGrid | None = None  # the whole SOM's grid (start-centred predictions are resampled onto it)


T = TypeVar("T")


class ContentCache:
    """A small least-recently-used cache by content key (hashes), for decoded maps shared by episodes."""

    def __init__(self, size: int) -> None:
        self.size, self._items = size, OrderedDict[Any, Any]()

    def get(self, key: Any, make: Callable[[], T]) -> T:
        """The value of ``key``, made by ``make()`` the first time (and after it fell out)."""
        if key in self._items:
            self._items.move_to_end(key)
            return self._items[key]
        value = make()
        self._items[key] = value
        while len(self._items) > self.size:
            self._items.popitem(last=False)
        return value

    def clear(self) -> None:
        self._items.clear()


_FLOORS = ContentCache(2)
_VARIANTS = ContentCache(16)
_TRUTHS = ContentCache(16)


def clear_caches() -> None:
    """Forget every decoded map (benchmarks, and tests that rewrite maps in place)."""
    for cache in (_FLOORS, _VARIANTS, _TRUTHS):
        cache.clear()


def window_obstacles(som: SOM, window: tuple[slice, slice]) -> np.ndarray:
    """``B(occupancy)`` of ``som`` inside ``window``: ``sum_c round(255 p_c) >= 128``, i.e. occupancy > 0.5.

    Equal to ``som.obstacles()[window]`` without the float copy of the whole ``(H, W, C)`` map.
    """
    return obstacle_mask(som.data[window[0], window[1]], som.num_classes)


def floor_truth(som_path: str, sha256: str | None = None) -> FloorTruth:
    """The :class:`FloorTruth` of the SOM at ``som_path`` (cached by content: episodes share floors).

    ``sha256``: the file's content hash if the caller has it (else it is computed, once per file).
    """
    key = sha256 or cached_digest(som_path)
    return _FLOORS.get(key, lambda: _read_floor(som_path, key))


def _read_floor(som_path: str, sha256: str) -> FloorTruth:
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
    return FloorTruth(som.shape, window, obstacles, explorable, som.navigable[window], codes, grid, sha256, som.grid)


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


@dataclass(frozen=True)
class VariantCheck:
    """A variant read against a floor: its ``original`` attribute, ``B(M0)`` in the floor's window and the
    number of window cells where its stored diff disagrees with ``B(M*) - B(M0)`` (0: the diff is current)."""

    original: str
    m0: np.ndarray
    wrong: int


def _check_variant(variant_path: str, som_path: str, floor: FloorTruth) -> VariantCheck:
    attrs, diff = read_variant_diff(variant_path)
    if tuple(attrs["shape"][:2]) != floor.shape:
        raise SomgenError(variant_path, f"grid {tuple(attrs['shape'][:2])} differs from its SOM's {floor.shape} ({som_path})",
                          "regenerate the variants of this SOM with 'somgen manipulate'")
    m0 = read_window_obstacles(variant_path, floor.window)
    expected = floor.obstacles.view(np.int8) - m0.view(np.int8)
    wrong = int(np.count_nonzero(diff[floor.window] != expected))  # outside the window no cell ever counts
    return VariantCheck(str(attrs.get("original", "")), m0, wrong)


def outdated_obstacles(variant_path: str, som_path: str, floor: FloorTruth, data_root: str | None = None,
                       sha256: str | None = None) -> np.ndarray:
    """``B(M0)`` inside the floor's window for the variant at ``variant_path`` of the SOM at ``som_path``.

    Raises :class:`SomgenError` naming the variant if its stored diff disagrees with its data (checked when
    its ``original`` is that SOM). The reading and the check are cached per (SOM, variant) content, so a
    variant shared by many episodes (or hard-linked) is verified once; the refusal holds for every episode.
    ``sha256``: the variant file's content hash if known.
    """
    key = (floor.sha256 or som_path, sha256 or cached_digest(variant_path))
    check = _VARIANTS.get(key, lambda: _check_variant(variant_path, som_path, floor))
    bases = [Path(variant_path).parent] + ([Path(data_root)] if data_root else [])
    if check.wrong and check.original and any(_same_file(base / check.original, Path(som_path)) for base in bases):
        raise SomgenError(variant_path, f"its stored diff disagrees with B(original) - B(variant) in {check.wrong} cells "
                          "(stale diff)", "regenerate this variant with 'somgen manipulate'")
    return check.m0


def episode_truth(som_path: str, variant_path: str, data_root: str | None = None, som_sha256: str | None = None,
                  variant_sha256: str | None = None) -> ChangeTruth:
    """The :class:`ChangeTruth` of an episode on ``som_path`` with the outdated map ``variant_path``
    (cached per content pair; the hashes are computed if not given)."""
    floor = floor_truth(som_path, som_sha256)
    vsha = variant_sha256 or cached_digest(variant_path)
    m0 = outdated_obstacles(variant_path, som_path, floor, data_root, vsha)
    return _TRUTHS.get((floor.sha256, vsha), lambda: ChangeTruth.from_window(
        floor.shape, floor.window, floor.obstacles, m0, floor.explorable, floor.navigable))
