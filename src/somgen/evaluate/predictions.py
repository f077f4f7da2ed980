"""Reading an agent's prediction ``<episode_id>.npz`` (DESIGN.md "Predictions and metrics").

Accepted keys, all on the episode's SOM grid ``(H, W)``:

- ``occupancy`` ``(H, W)``: probabilities in [0, 1] (any float dtype) or bool (integers must be 0/1);
  ``seen`` ``(H, W)``: bool (or 0/1, or probabilities binarised at 0.5).
- or an OccAnt-style ``map`` ``(H, W, 2)`` or ``(2, H, W)``: channel 0 occupied, channel 1 explored
  (both probabilities; ``seen = explored > 0.5``). ``occupancy``/``seen`` win when both are present.
- optional snapshots for curves: ``steps`` ``(K,)`` strictly increasing non-negative integers with
  ``occupancy_steps`` ``(K, H, W)`` and ``seen_steps`` ``(K, H, W)`` (all three or none), or with the
  OccAnt-style ``map_steps`` ``(K, H, W, 2)`` or ``(K, 2, H, W)``.

Everything is binarised on reading (``B(p) = p > 0.5``); a bad file raises :class:`SomgenError` naming
the episode and the file. Compressed (``np.savez_compressed``) and plain ``.npz`` both work.
"""
from __future__ import annotations

import os
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import layout
from ..errors import SomgenError

_TODO = "write it as np.savez(path, occupancy=(H, W) in [0, 1], seen=(H, W) bool) on the episode's SOM grid"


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

    def fail(self, what: str, todo: str = _TODO) -> SomgenError:
        return SomgenError(self.path, f"episode {self.episode_id}: {what}", todo)

    def binary(self, a: np.ndarray, key: str, shape: tuple[int, ...]) -> np.ndarray:
        """Check dtype, shape, NaN and range, then binarise with ``p > 0.5``."""
        if a.shape != shape:
            raise self.fail(f"'{key}' has shape {a.shape}, expected {shape} (the episode's SOM grid is {self.shape})")
        if a.dtype == np.bool_:
            return a
        if a.dtype.kind not in "iuf":
            raise self.fail(f"'{key}' has dtype {a.dtype}, expected bool or numbers in [0, 1]")
        if a.size:
            lo, hi = a.min(), a.max()  # NaN propagates into both
            if a.dtype.kind == "f" and np.isnan(lo):
                raise self.fail(f"'{key}' contains NaN")
            if lo < 0 or hi > 1:
                raise self.fail(f"'{key}' has values in [{lo:g}, {hi:g}], outside [0, 1]")
        return a > 0.5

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


def read_prediction(path: str | os.PathLike, shape: tuple[int, int], episode_id: str) -> Prediction:
    """Read and validate ``path`` for an episode whose SOM grid is ``shape``."""
    path = Path(path)
    chk = _Checker(path, episode_id, shape)
    if not path.is_file():
        raise chk.fail("no prediction file", "run the agent on this episode, or pass --allow-missing to score it as an empty map")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise chk.fail(f"not a readable .npz file ({exc.__class__.__name__})") from None
    h, w = chk.shape
    if "occupancy" in arrays:
        occ = chk.binary(arrays["occupancy"], "occupancy", (h, w))
        if "seen" not in arrays:
            raise chk.fail("has 'occupancy' but no 'seen'")
        seen = chk.binary(arrays["seen"], "seen", (h, w))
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
        occ_steps = chk.binary(arrays["occupancy_steps"], "occupancy_steps", (k, h, w))
        seen_steps = chk.binary(arrays["seen_steps"], "seen_steps", (k, h, w))
    else:
        occ_steps, seen_steps = chk.two_channel(arrays["map_steps"], "map_steps", (k,))
    return Prediction(occ, seen, steps.astype(np.int64), occ_steps, seen_steps)
