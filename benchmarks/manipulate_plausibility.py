"""Plausibility figures of ``manipulate`` on floors whose true pieces are known.

For every ``<soms>/<scene>/floor_<k>/som.h5`` with a truth file (a synthetic house's ``NAME.truth.json``
or a Sweet Home 3D import report ``NAME.import.json``, found under ``--truth``), prints one JSON object:
per floor the true movable pieces (Removal/Displacement classes, reaching into the obstacle band and
covering at least 0.04 m2: the ones a SOM can show), the movable objects found, their ratio
(objects per true piece), and over ten variants (seed 0, defaults) the planned moves, the moves that fell
back to removal, the median move distance and the dependents removed with another object.

    python benchmarks/manipulate_plausibility.py SOMS_DIR TRUTH_DIR

It uses only ``prepare_floor`` and ``make_variant``, so the same script measures an older checkout.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from somgen.errors import SomgenError
from somgen.manipulation.variants import make_variant, prepare_floor
from somgen.som.io import read_som

MOVABLE = ("removal", "displacement")


def _visible(bottom: float, top: float, area_m2: float, floor_y: float) -> bool:
    """A piece the SOM can show: it reaches into the obstacle band [0.2, 1.5] m and covers >= 0.04 m2."""
    return bottom < floor_y + 1.5 and top > floor_y + 0.2 and area_m2 >= 0.04


def true_pieces(truth_dir: Path, scene: str, floor: int, movable: set[str]) -> int | None:
    """Movable pieces of the scene's floor the SOM can show, from its truth file; None if there is none."""
    for path in truth_dir.rglob(f"{scene}.truth.json"):
        truth = json.loads(path.read_text())
        return sum(1 for o in truth["objects"] if o["class"] in movable and int(o.get("storey", 0)) == floor
                   and _visible(o["bbox_min"][1], o["bbox_max"][1],
                                (o["bbox_max"][0] - o["bbox_min"][0]) * (o["bbox_max"][2] - o["bbox_min"][2]), 0.0))
    for path in truth_dir.rglob(f"{scene}.import.json"):
        rep = json.loads(path.read_text())
        levels = {lv["index"]: lv for lv in rep["levels"]}
        count = 0
        for p in rep["pieces"]:
            lv = levels.get(p["level"])
            if p["class"] not in movable or lv is None or lv.get("floor_index") != floor:
                continue
            w, d, h = p["size_wdh"]
            count += _visible(p["bottom_y"], p["bottom_y"] + h, w * d, float(lv["floor_y"]))
        return count
    return None


def floor_figures(path: Path, truth_dir: Path, variants: int = 10) -> dict:
    som = read_som(path)
    movable = {som.preset.classes[c].name for c in som.preset.channels_with_action(*MOVABLE)}
    model = prepare_floor(som)
    found = sum(1 for o in model.objects if o.action in MOVABLE)
    truth = true_pieces(truth_dir, path.parent.parent.name, int(som.meta.get("floor_index", 0)), movable)
    planned = fell_back = deps = 0
    dist = []
    for k in range(variants):
        for op in make_variant(model, k, 0).som.variant.ops:
            deps += op["action"] == "removed_with"
            if op["action"] == "moved":
                planned += 1
                dist.append(float(np.hypot(*np.subtract(op["centre_after_xz"], op["centre_before_xz"]))))
            elif "move" in op["reason"] and op["action"] in ("removed", "left"):
                planned += 1
                fell_back += op["action"] == "removed"
    return {"true_pieces": truth, "objects": found,
            "objects_per_piece": round(found / truth, 3) if truth else None,
            "moves_planned": planned, "moves_fell_back": fell_back,
            "fell_back_share": round(fell_back / planned, 3) if planned else None,
            "median_move_m": round(float(np.median(dist)), 2) if dist else None,
            "max_move_m": round(max(dist), 2) if dist else None, "dependents_removed": deps}


def main(soms: Path, truth_dir: Path) -> dict:
    floors, skipped = {}, []
    for p in sorted(soms.glob("*/floor_*/som.h5")):
        try:
            floors[f"{p.parent.parent.name}/{p.parent.name}"] = floor_figures(p, truth_dir)
        except SomgenError:                     # a floor with nothing to manipulate (an empty attic)
            skipped.append(f"{p.parent.parent.name}/{p.parent.name}")
    ratio = [f["objects"] / f["true_pieces"] for f in floors.values() if f["true_pieces"]]
    return {"floors": floors, "skipped": skipped, "total_objects": sum(f["objects"] for f in floors.values()),
            "total_true_pieces": sum(f["true_pieces"] or 0 for f in floors.values()),
            "mean_objects_per_piece": round(float(np.mean(ratio)), 3) if ratio else None,
            "moves_planned": sum(f["moves_planned"] for f in floors.values()),
            "moves_fell_back": sum(f["moves_fell_back"] for f in floors.values()),
            "dependents_removed": sum(f["dependents_removed"] for f in floors.values())}


if __name__ == "__main__":
    print(json.dumps(main(Path(sys.argv[1]), Path(sys.argv[2])), indent=1))
