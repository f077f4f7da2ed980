"""The quality record of one floor's SOM (build report and ``somgen info``): how much of it is real data.

Figures: navigable and explorable area, whether space was limited to indoors, the share of navigable
cells observed by the lattice captures and after the coverage captures, the unknown-label share of the
occupied cells, objects per class (8-connected components of ``p_c > 0.5`` of at least
:data:`MIN_OBJECT_CELLS`), and warnings (doubtful floor checks, too much never-observed floor).
"""
from __future__ import annotations

import numpy as np

#: Share of navigable cells never observed above which a floor gets a warning.
UNOBSERVED_WARN = 0.05
MIN_OBJECT_CELLS = 4


def objects_per_class(som, min_cells: int = MIN_OBJECT_CELLS) -> dict[str, int]:
    """Class name -> connected components of ``p_c > 0.5`` with at least ``min_cells`` cells."""
    import cv2

    out = {}
    for c, spec in enumerate(som.preset.classes):
        mask = som.data[..., c] > 127
        if not mask.any():
            continue
        _, _, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
        k = int((stats[1:, cv2.CC_STAT_AREA] >= min_cells).sum())
        if k:
            out[spec.name] = k
    return out


def floor_quality(som, coverage: dict, check, filled: int, indoor_only: bool = True) -> dict:
    """The quality record of a freshly built floor (see the module docstring)."""
    cell = som.grid.resolution ** 2
    c = som.num_classes
    occupied = som.data[..., :c].sum(axis=-1, dtype=np.uint32) > 127
    unknown = som.preset.unknown_index
    unknown_cells = int((occupied & (som.data[..., unknown] > 127)).sum())
    nav = int(som.navigable.sum())
    observed = int((som.navigable & som.explorable).sum())
    q = {
        "navigable_m2": round(nav * cell, 3),
        "explorable_m2": round(float(som.explorable.sum()) * cell, 3),
        "indoor_only": bool(indoor_only),
        "observed_share": round(observed / max(nav, 1), 4),
        "observed_share_lattice": (round(1 - coverage["unobserved_lattice"] / max(coverage["navigable_cells"], 1), 4)
                                   if coverage else None),
        "unknown_label_share": round(unknown_cells / max(int(occupied.sum()), 1), 4),
        "filled_cells": int(filled),
        "objects_per_class": objects_per_class(som),
        "check": check.figures if check is not None else {},
        "warnings": list(check.doubts) if check is not None else [],
    }
    if 1 - q["observed_share"] > UNOBSERVED_WARN:
        q["warnings"].append(f"{100 * (1 - q['observed_share']):.1f}% of the navigable area was never observed")
    return q


def format_quality(q: dict) -> list[str]:
    """Text lines of a quality record for ``somgen info``."""
    lines = [f"  quality: navigable {q['navigable_m2']:.2f} m2, {'indoor only' if q['indoor_only'] else 'indoor and outdoor'}, "
             f"observed {100 * q['observed_share']:.1f}% of navigable"
             + (f" (lattice alone {100 * q['observed_share_lattice']:.1f}%)" if q.get("observed_share_lattice") is not None else "")
             + f", unknown label {100 * q['unknown_label_share']:.1f}% of occupied"]
    objs = ", ".join(f"{k} {v}" for k, v in sorted(q.get("objects_per_class", {}).items()))
    lines.append(f"  objects: {objs or 'none'}")
    lines += [f"  warning: {w}" for w in q.get("warnings", [])]
    return lines
