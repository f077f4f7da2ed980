"""Reading an agent's prediction ``<episode_id>.npz`` (DESIGN.md "Predictions and metrics").

Accepted keys, all on the episode's SOM grid ``(H, W)``:

- ``occupancy`` ``(H, W)``: probabilities in [0, 1] (any float dtype) or bool (integers must be 0/1);
  ``seen`` ``(H, W)``: bool (or 0/1, or probabilities binarised at 0.5).
- or an OccAnt-style ``map`` ``(H, W, 2)`` or ``(2, H, W)``: channel 0 occupied, channel 1 explored
  (both probabilities; ``seen = explored > 0.5``). ``occupancy``/``seen`` win when both are present.
- or an OccAnt-style *start-centred* global ``map`` ``(G, G, 2)`` / ``(2, G, G)`` of another size (optional
  ``map_resolution``), resampled onto the SOM grid from the episode's start pose (:func:`start_centred_to_grid`)
  when the reader is given that pose (:class:`StartFrame`).
- optional snapshots for curves: ``steps`` ``(K,)`` strictly increasing non-negative integers with
  ``occupancy_steps`` ``(K, H, W)`` and ``seen_steps`` ``(K, H, W)`` (all three or none), or with the
  OccAnt-style ``map_steps`` ``(K, H, W, 2)`` or ``(K, 2, H, W)``.

Any of ``occupancy``, ``seen``, ``occupancy_steps`` and ``seen_steps`` may instead come bit-packed as
``<key>_bits``: :func:`pack_bits`, i.e. ``np.packbits(B(a), axis=-1)``, uint8 of shape
``(..., H, ceil(W / 8))`` (big bit order, padding bits ignored), 1/8 of a bool map and 1/32 of a float32
one to decompress; an optional ``grid_shape`` ``(2,)`` integers ``(H, W)`` records the grid (checked against
the episode's; it gives ``W``, which the packed rows round up, to readers that do not know the episode).
Bool and uint8 (0/1) maps are read without a range scan. The bundled agents write every map bit-packed,
with ``grid_shape`` (:func:`pack_prediction`); files of older somgen (bool ``occupancy``/``seen``) read the same.

Everything is binarised on reading (:func:`somgen.evaluation.metrics.binary`, ``B(p) = p > 0.5``); a bad
file raises :class:`SomgenError` naming the episode and the file. Compressed (``np.savez_compressed``) and
plain ``.npz`` both work.
"""
from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .. import layout
from ..errors import SomgenError
from ..untrusted import NpzReader
from .metrics import binary

if TYPE_CHECKING:
    from ..grid import MapGrid

_KEYS = ("occupancy", "seen", "map", "steps", "occupancy_steps", "seen_steps", "map_steps")
_TODO = "write it as np.savez(path, occupancy=(H, W) in [0, 1], seen=(H, W) bool) on the episode's SOM grid"
#: Keys that may be stored bit-packed as ``<key>_bits``.
PACKABLE = ("occupancy", "seen", "occupancy_steps", "seen_steps")
BITS = "_bits"
#: The optional key recording the grid ``(H, W)`` of a prediction (the agents write it with their packed maps).
GRID_SHAPE = "grid_shape"
#: The optional metres per cell of an OccAnt start-centred ``map`` (default: the SOM's).
MAP_RESOLUTION = "map_resolution"


def pack_bits(mask: np.ndarray) -> np.ndarray:
    """``B(mask)`` (bool, 0/1 or probabilities) bit-packed along rows: uint8 ``(..., H, ceil(W / 8))``.

    The one packing rule of prediction files (:func:`unpack_bits` is its inverse given ``W``)."""
    return np.packbits(binary(mask), axis=-1)


def unpack_bits(packed: np.ndarray, width: int) -> np.ndarray:
    """The bool ``(..., H, width)`` maps of :func:`pack_bits` (the padding bits of each row dropped)."""
    return np.unpackbits(packed, axis=-1, count=width).view(np.bool_)


def pack_prediction(arrays: dict) -> dict:
    """The arrays of a prediction as the agents write them: every map and snapshot stack bit-packed as
    ``<key>_bits`` (:func:`pack_bits`) with the grid's ``(H, W)`` as ``grid_shape``; other arrays unchanged."""
    out: dict[str, np.ndarray] = {}
    for key, a in arrays.items():
        if key in PACKABLE:
            a = np.asarray(a)
            out[key + BITS] = pack_bits(a)
            out.setdefault(GRID_SHAPE, np.array(a.shape[-2:], dtype=np.int64))
        else:
            out[key] = a
    return out


@dataclass
class Prediction:
    """One episode's binarised prediction.

    Attributes:
        occupancy: ``(H, W)`` bool, ``B(M_T)``.
        seen: ``(H, W)`` bool.
        steps, occupancy_steps, seen_steps: snapshots (``(K,)`` int64, ``(K, H, W)`` bool) or None.
        missing: True for the empty map that stands in for a missing file (``--allow-missing``).
    """

    occupancy: np.ndarray
    seen: np.ndarray
    steps: np.ndarray | None = None
    occupancy_steps: np.ndarray | None = None
    seen_steps: np.ndarray | None = None
    missing: bool = False

    @property
    def has_snapshots(self) -> bool:
        """True if the file held ``steps``/``occupancy_steps``/``seen_steps`` (for the curves)."""
        return self.steps is not None


#: Where the prediction of an episode lives: ``PRED_DIR/<episode_id>.npz``.
prediction_path = layout.prediction_path


def empty_prediction(shape: tuple[int, int]) -> Prediction:
    """The stand-in for a missing prediction: occupancy 0 everywhere, nothing seen, no snapshots."""
    return Prediction(np.zeros(shape, dtype=bool), np.zeros(shape, dtype=bool), missing=True)


class _Checker:
    """Validation of one file's arrays, with errors naming the episode and the file."""

    def __init__(self, path: Path, episode_id: str, shape: tuple[int, int]) -> None:
        self.path, self.episode_id, self.shape = path, episode_id, tuple(shape)

    def fail(self, what: str, todo: str | None = _TODO, params: tuple[str, ...] = ()) -> SomgenError:
        return SomgenError(self.path, f"episode {self.episode_id}: {what}", todo, params)

    def binary(self, a: np.ndarray, key: str, shape: tuple[int, ...]) -> np.ndarray:
        """Check dtype, shape, NaN and range, then binarise with ``p > 0.5``."""
        if a.shape != shape:
            raise self.fail(f"'{key}' has shape {a.shape}, expected {shape} (the episode's SOM grid is {self.shape})")
        if a.dtype == np.bool_:
            return a
        if a.dtype == np.uint8:  # 0/1 bytes: a bool view after one bound check, no float comparison
            if a.size and a.max() > 1:
                raise self.fail(f"'{key}' has values in [{a.min()}, {a.max()}], outside [0, 1]")
            return a.view(np.bool_)
        if a.dtype.kind not in "iuf":
            raise self.fail(f"'{key}' has dtype {a.dtype}, expected bool or numbers in [0, 1]")
        if a.size:
            lo, hi = a.min(), a.max()  # NaN propagates into both
            if a.dtype.kind == "f" and np.isnan(lo):
                raise self.fail(f"'{key}' contains NaN")
            if lo < 0 or hi > 1:
                raise self.fail(f"'{key}' has values in [{lo:g}, {hi:g}], outside [0, 1]")
        return binary(a)

    def unpack(self, a: np.ndarray, key: str) -> np.ndarray:
        """A bit-packed ``(..., H, ceil(W / 8))`` uint8 array (:func:`pack_bits`) as bool ``(..., H, W)``."""
        h, w = self.shape
        if a.dtype != np.uint8 or a.ndim < 2 or a.shape[-2:] != (h, -(-w // 8)):
            raise self.fail(f"'{key}' is {a.dtype} {a.shape}, expected uint8 (..., {h}, {-(-w // 8)}) "
                            "from np.packbits(mask, axis=-1)")
        return unpack_bits(a, w)

    def two_channel(self, m: np.ndarray, key: str, lead: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
        """An OccAnt map ``lead + (H, W, 2)`` or ``lead + (2, H, W)`` as binarised (occupied, explored)."""
        h, w = self.shape
        if m.shape == (*lead, h, w, 2):
            m = np.moveaxis(m, -1, len(lead))
        elif m.shape != (*lead, 2, h, w):
            raise self.fail(f"'{key}' has shape {m.shape}, expected {(*lead, h, w, 2)} or {(*lead, 2, h, w)} "
                            "(occupied, explored)")
        both = self.binary(m, key, (*lead, 2, h, w))
        return both[..., 0, :, :], both[..., 1, :, :]


def _grid_shape(chk: _Checker, recorded: np.ndarray) -> tuple[int, int]:
    """The ``(H, W)`` a file's ``grid_shape`` records, refused when malformed."""
    if recorded.shape != (2,) or recorded.dtype.kind not in "iu" or recorded.min() < 1:
        raise chk.fail(f"'{GRID_SHAPE}' is {recorded.dtype} {recorded.shape}, expected 2 positive integers (H, W)")
    return int(recorded[0]), int(recorded[1])


@dataclass(frozen=True)
class StartFrame:
    """An episode's start frame, for reading an OccAnt start-centred ``map`` (:func:`start_centred_to_grid`).

    Attributes:
        grid: the SOM grid, called only when a file holds such a map (reading it costs an HDF5 opening).
        position: the episode's ``start_position`` ``[x, y, z]``.
        heading: its start heading in radians (:func:`episode_start`).
    """

    grid: Callable[[], MapGrid]
    position: Sequence[float]
    heading: float


def read_prediction(path: str | os.PathLike, shape: tuple[int, int] | None, episode_id: str,
                    start: StartFrame | None = None) -> Prediction:
    """Read and validate ``path`` for an episode whose SOM grid is ``shape`` (every form the module docstring
    lists; None: the grid the file records as ``grid_shape``, for readers that do not know the episode).

    With ``start``, a ``map`` that is the file's only final map and is not on the grid is read as an OccAnt
    start-centred global map (:func:`start_centred_to_grid`); the file is opened once whatever its form."""
    path = Path(path)
    chk = _Checker(path, episode_id, shape or (0, 0))
    if not path.exists():
        raise chk.fail("no prediction file", "run the agent on this episode, or pass allow_missing=True to score it as an empty map",
                       ("allow_missing",))
    try:
        with NpzReader(path, ".npz file", _TODO) as z:  # only the known keys, each size-checked before reading
            arrays = {k: z[k] for k in (*_KEYS, *(p + BITS for p in PACKABLE), GRID_SHAPE, MAP_RESOLUTION) if k in z}
    except SomgenError as exc:
        raise chk.fail(exc.what, exc.todo) from None
    if start is not None and shape is not None and _start_centred(arrays, shape):
        return _read_start_centred(chk, arrays["map"], arrays.get(MAP_RESOLUTION), start)
    if GRID_SHAPE in arrays:
        recorded = _grid_shape(chk, arrays.pop(GRID_SHAPE))
        if shape is None:
            chk.shape = recorded
        elif recorded != chk.shape:
            raise chk.fail(f"'{GRID_SHAPE}' records a {recorded[0]} x {recorded[1]} grid, the episode's SOM grid is "
                           f"{chk.shape[0]} x {chk.shape[1]}", "give the prediction made for this episode's SOM")
    elif shape is None:
        raise chk.fail(f"records no '{GRID_SHAPE}'", "give the episode's SOM grid shape")
    h, w = chk.shape
    names = {}  # the key each array was stored under, for the errors
    for key in PACKABLE:
        packed = arrays.pop(key + BITS, None)
        if packed is not None and key not in arrays:
            arrays[key], names[key] = chk.unpack(packed, key + BITS), key + BITS
    if "occupancy" in arrays:
        occ = chk.binary(arrays["occupancy"], names.get("occupancy", "occupancy"), (h, w))
        if "seen" not in arrays:
            raise chk.fail("has 'occupancy' but no 'seen'")
        seen = chk.binary(arrays["seen"], names.get("seen", "seen"), (h, w))
    elif "map" in arrays:
        occ, seen = chk.two_channel(arrays["map"], "map", ())
    else:
        raise chk.fail(f"has neither 'occupancy' + 'seen' nor 'map' (keys: {', '.join(sorted(arrays)) or 'none'})")
    pair = "occupancy_steps" in arrays or "seen_steps" in arrays or "map_steps" not in arrays
    snap_keys = [k for k in ("steps", *(("occupancy_steps", "seen_steps") if pair else ("map_steps",))) if k in arrays]
    if not snap_keys:
        return Prediction(occ, seen)
    if len(snap_keys) != (3 if pair else 2):
        raise chk.fail(f"has {', '.join(snap_keys)} but snapshots need all of steps, occupancy_steps, seen_steps "
                       "(or steps and map_steps)", "write the snapshot arrays together, or none")
    steps = arrays["steps"]
    if steps.ndim != 1 or steps.dtype.kind not in "iu" or (steps.size and steps.min() < 0):
        raise chk.fail(f"'steps' must be a 1-D array of non-negative integers, got {steps.dtype} {steps.shape}",
                       "give the time-step of each snapshot")
    if steps.size and np.any(np.diff(steps) <= 0):
        raise chk.fail("'steps' is not strictly increasing", "store snapshots in time order, one per step")
    k = steps.shape[0]
    if pair:
        occ_steps = chk.binary(arrays["occupancy_steps"], names.get("occupancy_steps", "occupancy_steps"), (k, h, w))
        seen_steps = chk.binary(arrays["seen_steps"], names.get("seen_steps", "seen_steps"), (k, h, w))
    else:
        occ_steps, seen_steps = chk.two_channel(arrays["map_steps"], "map_steps", (k,))
    return Prediction(occ, seen, steps.astype(np.int64), occ_steps, seen_steps)


# ------------------------------------------------------------------ OccAnt-style start-centred global maps
def start_centred_to_grid(two_channel: np.ndarray, grid, start_xz: tuple[float, float], heading: float,
                          resolution: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """An OccAnt-style global map in the episode's start frame, resampled onto the SOM ``grid``.

    OccAnt (and the agents built on it) keep a ``G x G`` global map whose centre cell ``(G // 2, G // 2)``
    is the agent's start, with the start heading pointing up (towards row 0) and the agent's right along
    +col, ``resolution`` metres per cell (default: the SOM's). Each SOM cell takes the value of the global
    cell under its centre (nearest neighbour); cells outside the global map are free and unseen.
    ``two_channel`` is ``(G, G, 2)`` or ``(2, G, G)`` (occupied, explored) probabilities or bool.
    """
    m = np.asarray(two_channel)
    if m.ndim == 3 and m.shape[-1] == 2 and m.shape[0] != 2:
        m = np.moveaxis(m, -1, 0)
    size = m.shape[1:]
    res = float(resolution or grid.resolution)
    rows, cols = np.mgrid[0:grid.shape[0], 0:grid.shape[1]]
    x, z = grid.cell_to_world(rows, cols)
    dx, dz = x - start_xz[0], z - start_xz[1]
    forward = -np.sin(heading) * dx - np.cos(heading) * dz     # heading 0 looks along -Z
    right = np.cos(heading) * dx - np.sin(heading) * dz
    gr = np.rint(size[0] // 2 - forward / res).astype(np.int64)
    gc = np.rint(size[1] // 2 + right / res).astype(np.int64)
    inside = (gr >= 0) & (gr < size[0]) & (gc >= 0) & (gc < size[1])
    occ, seen = np.zeros(grid.shape, bool), np.zeros(grid.shape, bool)
    both = binary(m)
    occ[inside] = both[0][gr[inside], gc[inside]]
    seen[inside] = both[1][gr[inside], gc[inside]]
    return occ, seen


def _start_centred(arrays: dict[str, np.ndarray], shape: tuple[int, int]) -> bool:
    """True when a file's only final map is an OccAnt ``map`` of 3 dimensions, 2 channels first or last,
    that is not on the SOM grid ``shape``."""
    if "occupancy" in arrays or "occupancy" + BITS in arrays or "map" not in arrays:
        return False
    h, w = shape
    mshape = arrays["map"].shape
    return mshape not in ((h, w, 2), (2, h, w)) and len(mshape) == 3 and 2 in (mshape[0], mshape[-1])


def _read_start_centred(chk: _Checker, m: np.ndarray, resolution: np.ndarray | None, start: StartFrame) -> Prediction:
    """A start-centred ``map`` (optional scalar ``map_resolution`` in metres) on the SOM grid of ``start``."""
    g = m.shape[1] if m.shape[0] == 2 else m.shape[0]
    chk.binary(m, "map", m.shape)   # dtype, NaN and range checks
    if (m.shape[0] == 2 and m.shape[1:] != (g, g)) or (m.shape[0] != 2 and m.shape[:2] != (g, g)):
        raise chk.fail(f"start-centred 'map' has shape {m.shape}, expected (G, G, 2) or (2, G, G)")
    res = None
    if resolution is not None:
        if resolution.size != 1 or resolution.dtype.kind not in "iuf":
            raise chk.fail(f"'{MAP_RESOLUTION}' is {resolution.dtype} {resolution.shape}, expected one number of metres")
        res = float(resolution.reshape(()))
        if not (np.isfinite(res) and res > 0):
            raise chk.fail(f"'{MAP_RESOLUTION}' {res} is not a positive number of metres")
    pos = start.position
    occ, seen = start_centred_to_grid(m, start.grid(), (float(pos[0]), float(pos[2])), float(start.heading), res)
    return Prediction(occ, seen)


def episode_start(episode: dict) -> tuple[list[float], float] | None:
    """``(start_position, heading)`` of an episode record (heading ``2 atan2(q_y, q_w)`` of its
    ``start_rotation`` ``[x, y, z, w]``), or None when it has no valid start."""
    try:
        pos = [float(v) for v in episode["start_position"]]
        q = [float(v) for v in episode["start_rotation"]]
    except (KeyError, TypeError, ValueError):
        return None
    if len(pos) != 3 or len(q) != 4:
        return None
    return pos, float(2.0 * np.arctan2(q[1], q[3]))
