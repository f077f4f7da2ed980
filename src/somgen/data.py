"""``MapPairs``: a torch-free dataset of (outdated map, current map, diff, episode info) for learning.

Each item is one episode: a window of its outdated variant M0 and of its ground-truth SOM M* (the
current map), read straight from the HDF5 files: only the chunks the window touches are decompressed,
only the wanted channels are kept, and values stay uint8 (``round(255 p)``) as stored, never the
``(H, W, C)`` float32 of :meth:`somgen.SOM.class_probabilities` (672 MB on a 2001 x 2001 x 43 map).
``somgen.learn.torch_data.TorchMapPairs`` wraps it as a ``torch.utils.data.Dataset``.

Files stay closed between items, so a dataset can be handed to worker processes.
"""
from __future__ import annotations

import os
from pathlib import Path

import h5py
import numpy as np

from .episodes.record import SOM_PATH, VARIANT_PATH
from .errors import SomgenError

OCCUPANCY = "occupancy"


def _read_window(ds: h5py.Dataset, r0: int, r1: int, c0: int, c1: int, channels=None) -> np.ndarray:
    """``ds[r0:r1, c0:c1(, channels)]`` with cells off the grid read as 0 (HDF5 reads only these chunks)."""
    h, w = ds.shape[:2]
    shape = (r1 - r0, c1 - c0) + (() if ds.ndim == 2 else (len(channels) if channels is not None else ds.shape[2],))
    out = np.zeros(shape, ds.dtype)
    ir0, ir1, ic0, ic1 = max(r0, 0), min(r1, h), max(c0, 0), min(c1, w)
    if ir0 < ir1 and ic0 < ic1:
        if ds.ndim == 2:
            out[ir0 - r0:ir1 - r0, ic0 - c0:ic1 - c0] = ds[ir0:ir1, ic0:ic1]
        else:
            block = ds[ir0:ir1, ic0:ic1, :]  # whole chunks are decompressed anyway; select in memory
            out[ir0 - r0:ir1 - r0, ic0 - c0:ic1 - c0] = block if channels is None else block[..., channels]
    return out


def _occupancy_u8(data: np.ndarray, num_classes: int) -> np.ndarray:
    """uint8 ``round(255 * occupancy)``: the class bytes summed and clipped, as :meth:`SOM.occupancy`."""
    return np.minimum(data[..., :num_classes].sum(axis=-1, dtype=np.uint32), 255).astype(np.uint8)


class MapPairs:
    """Episodes as ``(outdated, current, diff, info)`` windows.

    Args:
        episodes: an episode file (``.json.gz``) or a list of episode dicts (then ``data_root`` is needed).
        data_root: the folder ``info.som_path`` is relative to (found from the episode file if None).
        window: side in cells of the square window centred on the episode's start (cells off the grid
            are 0); None: the whole map.
        channels: ``"occupancy"`` (two channels: occupancy and explorable), None (every stored channel:
            the preset's classes and the explorable space) or a list of class names / channel indices.

    An item is a dict: ``outdated`` and ``current`` ``(K, h, w)`` uint8, ``diff`` ``(h, w)`` int8
    (``B(M*) - B(M0)``, the variant's dataset), ``origin`` ``(row, col)`` of the window's first cell on the
    map, ``channels`` (their names) and ``episode`` (the episode dict).
    """

    def __init__(self, episodes, data_root=None, window: int | None = 256, channels=OCCUPANCY) -> None:
        from .episodes.io import read_episodes, resolve_data_root
        from .som.io import read_attrs

        if isinstance(episodes, (str, os.PathLike)):
            self.episodes = read_episodes(episodes)
            self.root = resolve_data_root(episodes, self.episodes, data_root)
        else:
            self.episodes = list(episodes)
            if data_root is None:
                raise SomgenError(None, "episodes given as a list need a data_root", "pass data_root")
            self.root = Path(data_root)
        if window is not None and window < 1:
            raise SomgenError(None, f"window must be positive, got {window}", "pass a window side in cells or None")
        self.window = window
        first = self.episodes[0]["info"]
        attrs = read_attrs(self.root / first[SOM_PATH])
        names = [str(n) for n in attrs["class_names"]]
        self.num_classes = len(names)
        if channels == OCCUPANCY:
            self.channels, self.names = None, ["occupancy", "explorable"]
        elif channels is None:
            self.channels, self.names = None, names + ["explorable"]
        else:
            idx = [names.index(c) if isinstance(c, str) and c in names else c for c in channels]
            bad = [c for c in idx if not isinstance(c, (int, np.integer)) or not 0 <= c <= self.num_classes]
            if bad:
                raise SomgenError(self.root / first[SOM_PATH], f"has no channels {bad}",
                                  f"use class names of the preset or indices 0..{self.num_classes}")
            self.channels = [int(c) for c in idx]
            self.names = [(names + ["explorable"])[c] for c in self.channels]
        self.occupancy = channels == OCCUPANCY

    def __len__(self) -> int:
        return len(self.episodes)

    def _box(self, f: h5py.File, ep: dict) -> tuple[int, int, int, int]:
        h, w = f["som"].shape[:2]
        if self.window is None:
            return 0, h, 0, w
        from .som.io import grid_from_attrs, read_attrs

        grid = grid_from_attrs(read_attrs(f.filename))
        x, _, z = (float(v) for v in ep["start_position"])
        r, c = (int(v) for v in grid.world_to_cell(x, z))
        r0, c0 = r - self.window // 2, c - self.window // 2
        return r0, r0 + self.window, c0, c0 + self.window

    def _maps(self, path: Path, box: tuple[int, int, int, int]) -> np.ndarray:
        with h5py.File(path, "r") as f:
            if self.occupancy:
                data = _read_window(f["som"], *box)
                return np.stack([_occupancy_u8(data, self.num_classes), data[..., self.num_classes]])
            return np.moveaxis(_read_window(f["som"], *box, self.channels), -1, 0)

    def __getitem__(self, i: int) -> dict:
        ep = self.episodes[i]
        info = ep["info"]
        som, variant = self.root / info[SOM_PATH], self.root / info[VARIANT_PATH]
        with h5py.File(som, "r") as f:
            box = self._box(f, ep)
        with h5py.File(variant, "r") as f:
            if "diff" not in f:
                raise SomgenError(variant, "has no diff dataset", "make variants with 'somgen manipulate'")
            diff = _read_window(f["diff"], *box)
        return {"outdated": self._maps(variant, box), "current": self._maps(som, box), "diff": diff,
                "origin": (box[0], box[2]), "channels": list(self.names), "episode": ep}
