"""Is a floor a real storey? Stated rules, each with a figure, applied to every floor build-som finds.

A floor is kept when all of these hold (:class:`FloorRules` has the numbers):

- *horizontal*: at least ``min_level_share`` (50 %) of its walkable surface is within ``level_deg``
  (5 deg) of level: a sloped roof or a ramp is not a storey;
- *headroom*: on at most ``max_low_share`` (50 %) of its navigable area is there a surface closer than
  ``min_headroom`` (1.8 m) above the floor: furniture tops and crawl spaces under a building fail;
- *indoor* (unless ``--outdoor``): a ceiling or roof covers at least ``min_ceiling_share`` (5 %) of its
  walkable cells, and its navigable indoor area is at least ``min_area_m2`` (4 m2): open ground,
  roofs and empty hidden levels fail;
- *enclosed* (unless ``--outdoor``): at least ``min_enclosure`` (25 %) of the cells just outside its
  navigable area are obstructed (walls, furniture), not drop-offs; under ``doubt_enclosure`` (50 %)
  the floor is kept but doubtful.

A dropped or doubtful floor gets one line on stderr and its reasons in the build report. Floors keep
the index :func:`somgen.scene.floors.find_floors` gave them (dropping one never renumbers the others).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np


@dataclass(frozen=True)
class FloorRules:
    """The thresholds of the module docstring."""

    min_level_share: float = 0.5
    level_deg: float = 5.0
    min_headroom: float = 1.8
    max_low_share: float = 0.5
    min_ceiling_share: float = 0.05
    min_area_m2: float = 4.0
    min_enclosure: float = 0.25
    doubt_enclosure: float = 0.5


@dataclass
class FloorCheck:
    """The verdict on one floor: kept or not, why, and the figures the rules looked at."""

    index: int
    kept: bool = True
    reasons: list[str] = field(default_factory=list)
    doubts: list[str] = field(default_factory=list)
    figures: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return asdict(self)


def level_share(mesh, floor, max_climb: float = 0.2, max_slope_deg: float = 45.0, level_deg: float = 5.0) -> float:
    """Share of the walkable area within ``max_climb`` of the floor that is within ``level_deg`` of level."""
    from .floors import face_geometry, walkable_faces

    idx, cen, areas = walkable_faces(mesh, max_slope_deg)
    near = np.abs(cen[:, 1] - floor.floor_y) <= max_climb
    total = float(areas[near].sum())
    if total <= 0:
        return 0.0
    level = face_geometry(mesh).normals[idx[near], 1] >= np.cos(np.radians(level_deg))
    return float(areas[near][level].sum()) / total


def enclosure_share(navigable: np.ndarray, blocked: np.ndarray) -> float:
    """Share of the 8-neighbour ring just outside ``navigable`` that is ``blocked`` (0 when there is no ring)."""
    import cv2

    ring = cv2.dilate(navigable.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool) & ~navigable
    return float(blocked[ring].mean()) if ring.any() else 0.0


def check_floor(index: int, level: float, navigable: np.ndarray | None, layers: dict, heights: np.ndarray | None,
                resolution: float, indoor: bool = True, rules: FloorRules = FloorRules()) -> FloorCheck:
    """Apply the rules to one floor's figures.

    ``navigable`` is the floor's navigable area (None: no navigable cell at all), ``layers`` the
    ``walkable``/``blocked`` masks of :func:`somgen.scene.navigable.navigable_mask`, ``heights`` the
    :func:`somgen.scene.indoor.ceiling_heights` of the same grid (None with ``indoor=False``),
    ``level`` the :func:`level_share`.
    """
    c = FloorCheck(index)
    fig = c.figures
    fig["level_share"] = round(level, 4)
    if level < rules.min_level_share:
        c.reasons.append(f"not horizontal: only {100 * level:.0f}% of its surface is level (a sloped roof or ramp)")
    walk = layers.get("walkable")
    if indoor and heights is not None and walk is not None and walk.any():
        covered = float((np.isfinite(heights[walk]) & (heights[walk] <= 8.0)).mean())
        fig["ceiling_share"] = round(covered, 4)
        if covered < rules.min_ceiling_share:
            c.reasons.append(f"no ceiling or roof above it ({100 * covered:.0f}% covered: open ground, a roof or "
                             "an empty level)")
    if navigable is None or not navigable.any():
        fig["navigable_m2"] = 0.0
        c.reasons.append("no navigable indoor area" if indoor else "no navigable area")
        c.kept = False
        return c
    area = float(navigable.sum()) * resolution ** 2
    fig["navigable_m2"] = round(area, 3)
    if heights is not None:
        low = float((heights[navigable] < rules.min_headroom).mean())
        fig["low_headroom_share"] = round(low, 4)
        if low > rules.max_low_share:
            c.reasons.append(f"no headroom: a surface lies within {rules.min_headroom:g} m above {100 * low:.0f}% "
                             "of it (a furniture top or a crawl space)")
    if indoor:
        if area < rules.min_area_m2:
            c.reasons.append(f"only {area:.1f} m2 of navigable indoor area (a floor needs {rules.min_area_m2:g})")
        enclosed = enclosure_share(navigable, layers["blocked"])
        fig["enclosure_share"] = round(enclosed, 4)
        if enclosed < rules.min_enclosure:
            c.reasons.append(f"not enclosed: only {100 * enclosed:.0f}% of its border is walls or furniture "
                             "(the rest drops off)")
        elif enclosed < rules.doubt_enclosure:
            c.doubts.append(f"weakly enclosed: {100 * enclosed:.0f}% of its border is walls or furniture")
    c.kept = not c.reasons
    return c
