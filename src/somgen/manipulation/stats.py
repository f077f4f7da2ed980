"""Change statistics of variants: per variant (``somgen info VARIANT --json``) and over a folder of them.

A variant's ``ops`` say what changed (docs/manipulate.md); these figures summarise them so that a
dataset can be checked against the ranges a person would believe (:data:`RANGES`, docs/manipulate.md):
changes per variant, per op and per class, move distances, the share of planned moves that fell back
to removal, and the area changed.
"""
from __future__ import annotations

import os
from collections import Counter
from pathlib import Path

import numpy as np

from ..errors import SomgenError
from ..som.container import SOM
from ..som.io import read_som

#: Plausible ranges of the dataset figures (inclusive); :func:`out_of_range` names those outside.
RANGES = {
    "changes_per_variant_median": (1.0, 30.0),
    "move_m_median": (0.75, 2.5),
    "move_m_max": (0.75, 6.0),
    "fell_back_share": (0.0, 0.2),
    "dependents_per_change": (0.0, 0.5),
}

FELL_BACK_HINT = "no valid place"


def move_distance(op: dict) -> float:
    """Metres between a moved object's footprint centroids before and after."""
    return float(np.hypot(*np.subtract(op["centre_after_xz"], op["centre_before_xz"])))


def change_stats(variant: SOM) -> dict:
    """Figures of one variant: changes, per op and class, move distances, fallen-back moves, area changed."""
    if variant.variant is None:
        raise SomgenError(None, "change statistics need a variant, not a floor's SOM", "give a variant_XX.h5")
    ops = variant.variant.ops
    per_op = Counter(op["action"] for op in ops)
    per_class = Counter(op["class"] for op in ops if op["action"] != "left")
    moves = [move_distance(op) for op in ops if op["action"] == "moved"]
    fell_back = sum(1 for op in ops if op["action"] == "removed" and FELL_BACK_HINT in op.get("reason", ""))
    planned = len(moves) + fell_back + per_op.get("left", 0)
    cell = variant.grid.resolution ** 2
    diff = variant.variant.diff
    return {"variant_index": variant.variant.variant_index,
            "changes": sum(v for k, v in per_op.items() if k != "left"),
            "per_op": dict(sorted(per_op.items())), "per_class": dict(sorted(per_class.items())),
            "move_m": [round(d, 3) for d in moves], "moves_planned": planned, "moves_fell_back": fell_back,
            "area_added_m2": round(float((diff == 1).sum()) * cell, 3),
            "area_removed_m2": round(float((diff == -1).sum()) * cell, 3)}


def summarise(stats: list[dict]) -> dict:
    """Dataset figures over the change statistics of many variants."""
    changes = np.array([s["changes"] for s in stats], dtype=float)
    moves = np.array([d for s in stats for d in s["move_m"]], dtype=float)
    per_op: Counter = Counter()
    per_class: Counter = Counter()
    for s in stats:
        per_op.update(s["per_op"])
        per_class.update(s["per_class"])
    planned = sum(s["moves_planned"] for s in stats)
    fell = sum(s["moves_fell_back"] for s in stats)
    total = int(changes.sum()) if changes.size else 0

    def q(a: np.ndarray, p: float) -> float | None:
        return round(float(np.percentile(a, p)), 3) if a.size else None

    return {"variants": len(stats), "changes": total,
            "changes_per_variant_min": q(changes, 0), "changes_per_variant_median": q(changes, 50),
            "changes_per_variant_max": q(changes, 100),
            "per_op": dict(sorted(per_op.items())), "per_class": dict(sorted(per_class.items())),
            "moves": int(moves.size), "move_m_median": q(moves, 50), "move_m_p90": q(moves, 90),
            "move_m_max": q(moves, 100), "moves_planned": planned, "moves_fell_back": fell,
            "fell_back_share": round(fell / planned, 3) if planned else 0.0,
            "dependents_per_change": round(per_op.get("removed_with", 0) / total, 3) if total else 0.0,
            "area_changed_m2_per_variant": round(float(np.mean([s["area_added_m2"] + s["area_removed_m2"]
                                                                for s in stats])), 3) if stats else None}


def out_of_range(summary: dict, ranges: dict = RANGES) -> list[str]:
    """The figures of ``summary`` outside ``ranges``, as ``name=value not in [lo, hi]``."""
    bad = []
    for name, (lo, hi) in ranges.items():
        v = summary.get(name)
        if v is not None and not lo <= v <= hi:
            bad.append(f"{name}={v} not in [{lo}, {hi}]")
    return bad


def folder_stats(folder: str | os.PathLike) -> dict:
    """Per floor folder and over all: the summaries of every ``variant_*.h5`` under ``folder``."""
    root = Path(folder)
    files = sorted(root.rglob("variant_*.h5"))
    if not files:
        raise SomgenError(root, "holds no variant_*.h5 files", "run 'somgen manipulate' first or give another folder")
    by_floor: dict[str, list[dict]] = {}
    for f in files:
        by_floor.setdefault(f.parent.relative_to(root).as_posix(), []).append(change_stats(read_som(f)))
    floors = {k: summarise(v) for k, v in by_floor.items()}
    total = summarise([s for v in by_floor.values() for s in v])
    return {"folder": os.fspath(folder), "floors": floors, "all": total, "ranges": {k: list(v) for k, v in RANGES.items()},
            "out_of_range": out_of_range(total)}


def format_ops(variant: SOM) -> list[str]:
    """One line per op: object, class, op, from (x, z) and to (x, z)."""
    lines = []
    assert variant.variant is not None, "not a manipulated variant"
    for op in variant.variant.ops:
        src = "({:.2f}, {:.2f})".format(*op["centre_before_xz"]) if op.get("centre_before_xz") else "-"
        dst = "({:.2f}, {:.2f})".format(*op["centre_after_xz"]) if op.get("centre_after_xz") else "-"
        extra = f", {move_distance(op):.2f} m" if op["action"] == "moved" else ""
        lines.append(f"  {op.get('class')} #{op.get('instance_id')} {op.get('action'):<13} from {src} to {dst}{extra}")
    return lines
