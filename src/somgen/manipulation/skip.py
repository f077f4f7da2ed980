"""Floors ``manipulate`` leaves out: those without (enough) movable objects, recorded so later stages know.

The paper discards floors "with few semantic objects". A floor whose SOM has fewer than
``min_objects`` movable objects (Removal or Displacement components of at least ``min_area_cells``
cells with ``p >= tau``) gets no variants: ``manipulate`` warns, writes ``manipulate_skipped.json``
in the folder its variants would go to, and goes on with the other floors. ``episodes`` reads that
record to tell a skipped floor from one not manipulated yet.
"""
from __future__ import annotations

import json
import logging
from pathlib import Path

from ..atomic import write_text_atomic
from ..errors import SomgenError
from ..som.io import read_som

log = logging.getLogger("somgen")

SKIPPED_NAME = "manipulate_skipped.json"
#: Fewest movable objects a floor needs to get variants.
MIN_OBJECTS = 1


class NoMovableObjects(SomgenError):
    """A floor has no (or too few) movable objects: nothing to manipulate."""


def movable_count(path, tau: float, min_area_cells: int) -> int:
    """Movable objects of the SOM at ``path`` (as ``manipulate`` would find them)."""
    from .objects import content_bbox, find_objects
    from .rules import MOVABLE_ACTIONS

    som = read_som(path)
    crop = content_bbox(som.data)
    objects = [] if crop is None else find_objects(som, tau, min_area_cells, bbox=crop)
    return sum(o.action in MOVABLE_ACTIONS for o in objects)


def skip_record(out_dir: str | Path, original: str, count: int, min_objects: int, tau: float,
                min_area_cells: int) -> dict:
    """Write (and return) the skipped-floor record in ``out_dir``; stale variants there are left as they are."""
    record = {"som": original, "skipped": True, "movable_objects": int(count), "min_objects": int(min_objects),
              "tau": float(tau), "min_area_cells": int(min_area_cells),
              "reason": f"{count} movable object(s), fewer than {min_objects} (Removal or Displacement components "
                        f"of at least {min_area_cells} cells with p >= {tau})"}
    write_text_atomic(Path(out_dir) / SKIPPED_NAME, json.dumps(record, indent=1, sort_keys=True) + "\n")
    return record


def read_skipped(floor_dir: str | Path) -> dict | None:
    """The skipped-floor record of a floor folder, or None (none, or unreadable)."""
    path = Path(floor_dir) / SKIPPED_NAME
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) and data.get("skipped") else None


def clear_skipped(floor_dir: str | Path) -> None:
    """Remove a floor's skipped record (it now has variants)."""
    (Path(floor_dir) / SKIPPED_NAME).unlink(missing_ok=True)
