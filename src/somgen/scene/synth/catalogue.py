"""The furniture catalogue of synthetic houses: each kind's class, raw name, size range and box parts.

Parts are ``(lo, hi)`` corners in the object's own frame (bottom at y = 0, back at -Z, front at +Z,
centred in X and Z on the object's footprint). Every raw name is a ``raw_category`` of Matterport's
``category_mapping.tsv`` whose mpcat40 class is ``cls``, and somgen's LabelMapper maps it to ``cls``.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

Parts = list[tuple[tuple[float, float, float], tuple[float, float, float]]]


def _block(w: float, d: float, h: float) -> Parts:
    return [((-w / 2, 0.0, -d / 2), (w / 2, h, d / 2))]


def _table(w: float, d: float, h: float) -> Parts:
    leg, top = 0.05, 0.04
    parts: Parts = [((-w / 2, h - top, -d / 2), (w / 2, h, d / 2))]
    for sx in (-1, 1):
        for sz in (-1, 1):
            x0 = w / 2 - leg if sx > 0 else -w / 2
            z0 = d / 2 - leg if sz > 0 else -d / 2
            parts.append(((x0, 0.0, z0), (x0 + leg, h - top, z0 + leg)))
    return parts


def _chair(w: float, d: float, h: float) -> Parts:
    seat = 0.45
    parts = _table(w, d, seat)
    parts.append(((-w / 2, seat, -d / 2), (w / 2, h, -d / 2 + 0.05)))
    return parts


def _sofa(w: float, d: float, h: float) -> Parts:
    seat, arm, back = SOFA_SEAT, SOFA_ARM, SOFA_BACK
    return [((-w / 2, 0.0, -d / 2), (w / 2, seat, d / 2)),
            ((-w / 2, seat, -d / 2), (w / 2, h, -d / 2 + back)),
            ((-w / 2, seat, -d / 2 + back), (-w / 2 + arm, seat + 0.2, d / 2)),
            ((w / 2 - arm, seat, -d / 2 + back), (w / 2, seat + 0.2, d / 2))]


def _bed(w: float, d: float, h: float) -> Parts:
    return [((-w / 2, 0.0, -d / 2), (w / 2, BED_TOP, d / 2)),
            ((-w / 2, BED_TOP, -d / 2), (w / 2, h, -d / 2 + 0.08))]


def _shelving(w: float, d: float, h: float) -> Parts:
    side = 0.03
    parts: Parts = [((-w / 2, 0.0, -d / 2), (-w / 2 + side, h, d / 2)),
                    ((w / 2 - side, 0.0, -d / 2), (w / 2, h, d / 2)),
                    ((-w / 2 + side, 0.0, -d / 2), (w / 2 - side, h, -d / 2 + 0.02))]
    for y in np.linspace(0.05, h - 0.03, 5):
        parts.append(((-w / 2 + side, float(y), -d / 2 + 0.02), (w / 2 - side, float(y) + 0.03, d / 2)))
    return parts


def _toilet(w: float, d: float, h: float) -> Parts:
    return [((-w / 2, 0.0, -d / 2), (w / 2, h, -d / 2 + 0.18)),
            ((-w / 2 + 0.03, 0.0, -d / 2 + 0.18), (w / 2 - 0.03, 0.42, d / 2))]


def _pedestal_sink(w: float, d: float, h: float) -> Parts:
    return [((-0.1, 0.0, -d / 2), (0.1, h - 0.15, -d / 2 + 0.2)),
            ((-w / 2, h - 0.15, -d / 2), (w / 2, h, d / 2))]


def _bathtub(w: float, d: float, h: float) -> Parts:
    rim = 0.06
    return [((-w / 2, 0.0, -d / 2), (w / 2, 0.12, d / 2)),
            ((-w / 2, 0.12, -d / 2), (-w / 2 + rim, h, d / 2)),
            ((w / 2 - rim, 0.12, -d / 2), (w / 2, h, d / 2)),
            ((-w / 2 + rim, 0.12, -d / 2), (w / 2 - rim, h, -d / 2 + rim)),
            ((-w / 2 + rim, 0.12, d / 2 - rim), (w / 2 - rim, h, d / 2))]


def _plant(w: float, d: float, h: float) -> Parts:
    pot = min(w, d) * 0.35
    return [((-pot, 0.0, -pot), (pot, 0.3 * h, pot)), ((-w / 2, 0.3 * h, -d / 2), (w / 2, h, d / 2))]


def _tv(w: float, d: float, h: float) -> Parts:
    return [((-0.2, 0.0, -d / 2), (0.2, 0.04, d / 2)), ((-0.04, 0.04, -0.03), (0.04, 0.1, 0.03)),
            ((-w / 2, 0.1, -0.03), (w / 2, h, 0.03))]


def _stool(w: float, d: float, h: float) -> Parts:
    return _table(w, d, h)


def _railing(w: float, d: float, h: float) -> Parts:
    return [((-w / 2, h - 0.05, -d / 2), (w / 2, h, d / 2)),
            ((-w / 2, 0.0, -d / 2), (-w / 2 + 0.05, h - 0.05, d / 2)),
            ((w / 2 - 0.05, 0.0, -d / 2), (w / 2, h - 0.05, d / 2))]


#: Heights used by supported objects (cushions sit on the seat, pillows on the mattress).
SOFA_SEAT, SOFA_ARM, SOFA_BACK = 0.42, 0.15, 0.2
BED_TOP = 0.55


@dataclass(frozen=True)
class Kind:
    """One kind of object: class, raw name, size ranges (w along local X, d along Z, h) and its parts."""

    cls: str
    raw: str
    w: tuple[float, float]
    d: tuple[float, float]
    h: tuple[float, float]
    parts: Callable[[float, float, float], Parts] = _block

    def draw_size(self, rng: np.random.Generator) -> tuple[float, float, float]:
        """A size drawn from the ranges, rounded to 5 cm (1 cm for thin sizes)."""
        out = []
        for lo, hi in (self.w, self.d, self.h):
            step = 0.05 if lo >= 0.3 else 0.01
            out.append(round(float(rng.uniform(lo, hi)) / step) * step)
        return tuple(round(v, 3) for v in out)  # type: ignore[return-value]

    def boxes(self, size: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
        parts = self.parts(*size)
        return np.array([p[0] for p in parts], float), np.array([p[1] for p in parts], float)


KINDS: dict[str, Kind] = {
    "sofa": Kind("sofa", "sofa", (1.8, 2.3), (0.85, 0.95), (0.8, 0.9), _sofa),
    "armchair": Kind("chair", "armchair", (0.8, 0.9), (0.8, 0.9), (0.8, 0.9), _sofa),
    "cushion": Kind("cushion", "cushion", (0.4, 0.55), (0.4, 0.5), (0.12, 0.16)),
    "pillow": Kind("cushion", "pillow", (0.5, 0.65), (0.3, 0.4), (0.12, 0.16)),
    "coffee_table": Kind("table", "coffee table", (0.9, 1.2), (0.5, 0.6), (0.4, 0.45), _table),
    "dining_table": Kind("table", "dining table", (1.4, 1.8), (0.8, 0.95), (0.74, 0.76), _table),
    "desk": Kind("table", "desk", (1.1, 1.4), (0.6, 0.7), (0.74, 0.76), _table),
    "dining_chair": Kind("chair", "dining chair", (0.42, 0.48), (0.42, 0.48), (0.85, 0.95), _chair),
    "office_chair": Kind("chair", "office chair", (0.5, 0.55), (0.5, 0.55), (0.9, 1.0), _chair),
    "tv_stand": Kind("furniture", "tv stand", (1.2, 1.6), (0.4, 0.45), (0.45, 0.55)),
    "tv": Kind("tv_monitor", "tv", (0.9, 1.2), (0.3, 0.3), (0.6, 0.75), _tv),
    "plant": Kind("plant", "potted plant", (0.35, 0.5), (0.35, 0.5), (0.8, 1.4), _plant),
    "small_plant": Kind("plant", "plant", (0.3, 0.3), (0.3, 0.3), (0.3, 0.4), _plant),
    "bookshelf": Kind("shelving", "bookshelf", (0.8, 1.2), (0.3, 0.4), (1.6, 2.0), _shelving),
    "bed": Kind("bed", "bed", (1.4, 1.6), (2.0, 2.1), (0.95, 1.1), _bed),
    "single_bed": Kind("bed", "bed", (0.9, 1.0), (1.95, 2.0), (0.85, 1.0), _bed),
    "nightstand": Kind("chest_of_drawers", "nightstand", (0.4, 0.5), (0.38, 0.42), (0.5, 0.6)),
    "dresser": Kind("chest_of_drawers", "chest of drawers", (0.8, 1.2), (0.45, 0.5), (0.8, 1.0)),
    "wardrobe": Kind("cabinet", "cabinet", (1.0, 1.6), (0.55, 0.6), (1.9, 2.1)),
    "kitchen_counter": Kind("counter", "kitchen counter", (1.8, 3.0), (0.6, 0.6), (0.9, 0.9)),
    "kitchen_island": Kind("counter", "kitchen island", (1.2, 1.6), (0.7, 0.8), (0.9, 0.9)),
    "counter_sink": Kind("sink", "sink", (0.5, 0.6), (0.4, 0.45), (0.1, 0.15)),
    "kitchen_cabinet": Kind("cabinet", "kitchen cabinet", (0.6, 0.9), (0.6, 0.6), (0.9, 0.9)),
    "wall_cabinet": Kind("cabinet", "wall cabinet", (0.8, 1.2), (0.35, 0.35), (0.6, 0.7)),
    "refrigerator": Kind("appliances", "refrigerator", (0.6, 0.75), (0.65, 0.7), (1.7, 1.9)),
    "stool": Kind("stool", "stool", (0.35, 0.4), (0.35, 0.4), (0.6, 0.7), _stool),
    "toilet": Kind("toilet", "toilet", (0.38, 0.42), (0.6, 0.7), (0.75, 0.8), _toilet),
    "pedestal_sink": Kind("sink", "sink", (0.5, 0.6), (0.4, 0.45), (0.85, 0.9), _pedestal_sink),
    "bathtub": Kind("bathtub", "bathtub", (1.6, 1.75), (0.72, 0.8), (0.55, 0.6), _bathtub),
    "bathroom_cabinet": Kind("cabinet", "bathroom cabinet", (0.6, 0.8), (0.35, 0.4), (0.8, 0.9)),
    "mirror": Kind("mirror", "mirror", (0.5, 0.7), (0.02, 0.02), (0.7, 0.9)),
    "towel": Kind("towel", "towel", (0.4, 0.6), (0.06, 0.08), (0.6, 0.8)),
    "picture": Kind("picture", "picture", (0.5, 1.0), (0.03, 0.03), (0.4, 0.7)),
    "bench": Kind("seating", "bench", (0.9, 1.2), (0.35, 0.4), (0.45, 0.5), _table),
    "ceiling_lamp": Kind("lighting", "ceiling lamp", (0.35, 0.5), (0.35, 0.5), (0.1, 0.15)),
    "railing": Kind("railing", "railing", (1.0, 1.0), (0.05, 0.05), (1.0, 1.0), _railing),
}
