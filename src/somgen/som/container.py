"""The in-memory SOM: quantised class probabilities, explorable space, navigable floor and metadata.

A cell's channels ``0..C-1`` hold ``p_c = votes_c / n_obs`` (DESIGN.md "what a cell means"), stored as
``round(255 * p)``; channel ``C`` is the explorable space. ``occupancy = sum_c p_c`` is the probability
that the cell holds an obstacle.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..grid import MapGrid
from ..presets import Preset


def quantise(p: np.ndarray) -> np.ndarray:
    """Probabilities in [0, 1] -> uint8 ``round(255 * p)``."""
    return np.rint(np.clip(np.asarray(p, dtype=np.float32), 0.0, 1.0) * 255.0).astype(np.uint8)


def tau_threshold(tau: float) -> int:
    """Smallest uint8 value ``v`` with ``v / 255 >= tau``: ``p_c >= tau`` on quantised data is ``data >= v``."""
    return int(np.clip(np.ceil(tau * 255.0 - 1e-6), 1, 255))


def binarise(p: np.ndarray) -> np.ndarray:
    """``B(p) = p > 0.5`` of DESIGN.md, for float probabilities or uint8 (where it is ``> 127``)."""
    p = np.asarray(p)
    return p > 127 if p.dtype == np.uint8 else p > 0.5


def obstacle_mask(data: np.ndarray, num_classes: int) -> np.ndarray:
    """``B(occupancy)`` of uint8 SOM data (any window of it): ``sum_c round(255 p_c) > 127``.

    The same as ``occupancy > 0.5`` without a float copy of the map; the sum is uint32 so presets of any
    size cannot wrap.
    """
    return data[..., :num_classes].sum(axis=-1, dtype=np.uint32) > 127


@dataclass
class VariantInfo:
    """What makes a SOM a manipulated variant: its index, seed, original, changes and diff."""

    variant_index: int
    seed: int
    original: str
    ops: list[dict]
    diff: np.ndarray  # (H, W) int8: B(occ_original) - B(occ_variant)


@dataclass
class SOM:
    """One floor's Semantic Occupancy Map.

    Attributes:
        data: ``(H, W, C + 1)`` uint8, ``round(255 * p)``; the last channel is explorable space.
        navigable: ``(H, W)`` bool, agent-reachable floor.
        grid: the :class:`MapGrid` of the map.
        preset: the class list (channel order, actions, colours).
        meta: the remaining file attributes (``floor_index``, ``floor_height``, ``h_max``, ``h_obstacle``,
            ``scene_id``, ``source_sha256``, ``capture``...).
        variant: set for manipulated variants.
        instances: optional ``(H, W)`` uint32 instance id + 1 of each cell's object (0: none), where the
            scene names its objects (som/instances.py); manipulate splits and joins objects by it.
    """

    data: np.ndarray
    navigable: np.ndarray
    grid: MapGrid
    preset: Preset
    meta: dict = field(default_factory=dict)
    variant: VariantInfo | None = None
    instances: np.ndarray | None = None

    def __post_init__(self) -> None:
        h, w = self.grid.shape
        if self.data.shape != (h, w, len(self.preset) + 1) or self.data.dtype != np.uint8:
            raise ValueError(f"data must be uint8 {(h, w, len(self.preset) + 1)}, got {self.data.dtype} {self.data.shape}")
        if self.navigable.shape != (h, w):
            raise ValueError(f"navigable must be {(h, w)}, got {self.navigable.shape}")
        self.navigable = self.navigable.astype(bool, copy=False)
        if self.instances is not None:
            if self.instances.shape != (h, w):
                raise ValueError(f"instances must be {(h, w)}, got {self.instances.shape}")
            self.instances = self.instances.astype(np.uint32, copy=False)

    # ---------------------------------------------------------------- construction
    @classmethod
    def from_probabilities(cls, probs: np.ndarray, explorable: np.ndarray, navigable: np.ndarray,
                           grid: MapGrid, preset: Preset, meta: dict | None = None) -> "SOM":
        """Build from float class probabilities ``(H, W, C)`` and a boolean/float explorable mask."""
        h, w, c = probs.shape
        data = np.empty((h, w, c + 1), dtype=np.uint8)
        data[..., :c] = quantise(probs)
        data[..., c] = quantise(np.asarray(explorable, dtype=np.float32))
        return cls(data, navigable, grid, preset, dict(meta or {}))

    def copy(self) -> "SOM":
        return replace(self, data=self.data.copy(), navigable=self.navigable.copy(), meta=dict(self.meta),
                       variant=None if self.variant is None else replace(self.variant, diff=self.variant.diff.copy(),
                                                                         ops=list(self.variant.ops)),
                       instances=None if self.instances is None else self.instances.copy())

    # ---------------------------------------------------------------- views
    @property
    def num_classes(self) -> int:
        return len(self.preset)

    @property
    def shape(self) -> tuple[int, int]:
        return self.grid.shape

    def channel(self, c: int | str) -> np.ndarray:
        """Float32 probability map of class ``c`` (index or name)."""
        idx = self.preset.index(c) if isinstance(c, str) else c
        return self.data[..., idx].astype(np.float32) / 255.0

    def class_probabilities(self) -> np.ndarray:
        """``(H, W, C)`` float32 class probabilities."""
        return self.data[..., : self.num_classes].astype(np.float32) / 255.0

    def probabilities(self) -> np.ndarray:
        """``(H, W, C + 1)`` float32 in [0, 1], explorable last."""
        return self.data.astype(np.float32) / 255.0

    @property
    def explorable(self) -> np.ndarray:
        """``(H, W)`` bool: cells observed by some capture (explorable channel > 0.5)."""
        return binarise(self.data[..., self.num_classes])

    def occupancy(self) -> np.ndarray:
        """``(H, W)`` float32 probability of an obstacle: ``sum_c p_c`` clipped to 1."""
        total = self.data[..., : self.num_classes].sum(axis=-1, dtype=np.uint32)
        return np.minimum(total, 255).astype(np.float32) / 255.0

    def obstacles(self) -> np.ndarray:
        """``(H, W)`` bool ``B(occupancy)``."""
        return obstacle_mask(self.data, self.num_classes)
