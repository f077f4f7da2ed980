"""Is a floor a real storey? Stated rules, each with a figure, applied to every floor build-som finds.

A floor is kept when all of these hold (:class:`FloorRules` has the numbers):

- *horizontal*: at least ``min_level_share`` (50 %) of its walkable surface is within ``level_deg``
  (5 deg) of level: a sloped roof or a ramp is not a storey;
- *a floor, not furniture*: under ``max_furniture_share`` (50 %) of its walkable surface belongs to
  classes that can be moved or removed (shelving, beds, tables): shelf tops are not a storey;
- *not empty*: at least ``min_standing_m2`` (1 m2) of walls, doors, windows or objects (anything but
  floor, ceiling/roof and void) overlaps its body band over its extent: an attic under a roof and
  a hidden level with nothing on it are not storeys (an empty room with walls is kept);
- *indoor* (unless ``--outdoor``): it has at least ``min_area_m2`` (4 m2) of navigable indoor area
  (:mod:`somgen.scene.indoor`): open ground, a ground box outside the building, a flat roof and an
  empty level with nothing above fail (``ceiling_share``, the covered share of its walkable cells, is
  reported with the reason);
- *headroom*: on at most ``max_low_share`` (50 %) of its navigable area is there a surface closer than
  ``min_headroom`` (1.8 m) above the floor: crawl spaces and attics under a sloped roof fail;
- *enclosed* (unless ``--outdoor``): at most ``max_dropoff`` (50 %) of the cells just outside its
  navigable area are drop-offs (neither walkable at floor height nor obstructed); over
  ``doubt_dropoff`` (25 %) the floor is kept but doubtful.

A dropped or doubtful floor gets one line on stderr and its reasons in the build report. Floors keep
the index :func:`somgen.scene.floors.find_floors` gave them (dropping one never renumbers the others).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .floors import Floor
    from .mesh import LabelledMesh


@dataclass(frozen=True)
class FloorRules:
    """The thresholds of the module docstring."""

    min_level_share: float = 0.5
    level_deg: float = 5.0
    max_furniture_share: float = 0.5
    min_standing_m2: float = 1.0
    min_headroom: float = 1.8
    max_low_share: float = 0.5
    min_area_m2: float = 4.0
    max_dropoff: float = 0.5
    doubt_dropoff: float = 0.25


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


def surface_shares(mesh: LabelledMesh, floor: Floor, max_climb: float = 0.2, max_slope_deg: float = 45.0,
                   level_deg: float = 5.0) -> tuple[float, float]:
    """Of the walkable area within ``max_climb`` of the floor: the share within ``level_deg`` of level,
    and the share whose class can be moved or removed (furniture)."""
    from .floors import face_geometry, walkable_faces

    idx, cen, areas = walkable_faces(mesh, max_slope_deg)
    near = np.abs(cen[:, 1] - floor.floor_y) <= max_climb
    total = float(areas[near].sum())
    if total <= 0:
        return 0.0, 0.0
    faces = idx[near]
    level = face_geometry(mesh).ny[faces] >= np.cos(np.radians(level_deg))
    movable = np.array([c.movable for c in mesh.preset.classes], dtype=bool)[mesh.face_class[faces]]
    return float(areas[near][level].sum()) / total, float(areas[near][movable].sum()) / total


#: Classes that do not make a floor "not empty": its own slab, the roof over it, and void (MP3D "remove").
NOT_STANDING = frozenset({"floor", "ceiling", "void"})


def standing_area(mesh: LabelledMesh, floor: Floor, extent: tuple[float, float, float, float], max_climb: float = 0.2,
                  agent_height: float = 1.5) -> float:
    """Area of triangles other than :data:`NOT_STANDING` overlapping the floor's body band over ``extent``."""
    from .floors import face_geometry

    geo = face_geometry(mesh)
    xmin, zmin, xmax, zmax = extent
    lo, hi = floor.floor_y + max_climb, floor.floor_y + agent_height
    cen = geo.centroids
    other = ~np.isin(np.array(mesh.preset.names), list(NOT_STANDING))[mesh.face_class]
    sel = (other & (geo.ymax > lo) & (geo.ymin < hi) & (cen[:, 0] >= xmin) & (cen[:, 0] <= xmax)
           & (cen[:, 2] >= zmin) & (cen[:, 2] <= zmax))
    return float(geo.areas[sel].sum())


def dropoff_share(navigable: np.ndarray, walkable: np.ndarray, blocked: np.ndarray) -> float:
    """Share of the 8-neighbour ring just outside ``navigable`` that is neither walkable nor blocked."""
    import cv2

    ring = cv2.dilate(navigable.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool) & ~navigable
    return float((~walkable[ring] & ~blocked[ring]).mean()) if ring.any() else 1.0


def check_floor(index: int, shares: tuple[float, float], navigable: np.ndarray | None, layers: dict,
                heights: np.ndarray | None, resolution: float, indoor: bool = True,
                rules: FloorRules = FloorRules(), standing_m2: float | None = None) -> FloorCheck:
    """Apply the rules to one floor's figures.

    ``shares`` are :func:`surface_shares`, ``navigable`` the floor's navigable area (None: no navigable
    cell at all), ``layers`` the ``walkable``/``blocked`` masks of
    :func:`somgen.scene.navigable.navigable_mask` and ``heights`` the
    :func:`somgen.scene.indoor.ceiling_heights` on the same grid, ``standing_m2`` the
    :func:`standing_area` (None: not checked).
    """
    from .indoor import MAX_CEILING

    c = FloorCheck(index)
    fig = c.figures
    level, furniture = shares
    fig["level_share"], fig["furniture_share"] = round(level, 4), round(furniture, 4)
    if level < rules.min_level_share:
        c.reasons.append(f"not horizontal: only {100 * level:.0f}% of its surface is level (a sloped roof or ramp)")
    if furniture >= rules.max_furniture_share:
        c.reasons.append(f"a furniture top: {100 * furniture:.0f}% of its surface is movable objects")
    if standing_m2 is not None:
        fig["standing_m2"] = round(standing_m2, 3)
        if standing_m2 < rules.min_standing_m2:
            c.reasons.append(f"empty: only {standing_m2:.2f} m2 of walls or objects stand on it (an attic or a "
                             "hidden level)")
    walk = layers.get("walkable")
    covered = None
    if heights is not None and walk is not None and walk.any():
        covered = float((heights[walk] <= MAX_CEILING).mean())
        fig["ceiling_share"] = round(covered, 4)
    area = 0.0 if navigable is None else float(navigable.sum()) * resolution ** 2
    fig["navigable_m2"] = round(area, 3)
    where = "indoor " if indoor else ""
    if area < rules.min_area_m2:
        sky = f"; a ceiling or roof covers {100 * covered:.0f}% of its walkable surface" if indoor and covered is not None else ""
        c.reasons.append(f"only {area:.1f} m2 of navigable {where}area (a floor needs {rules.min_area_m2:g}{sky})")
    if navigable is not None and navigable.any():
        if heights is not None:
            low = float((heights[navigable] < rules.min_headroom).mean())
            fig["low_headroom_share"] = round(low, 4)
            if low > rules.max_low_share:
                c.reasons.append(f"no headroom: a surface lies within {rules.min_headroom:g} m above {100 * low:.0f}% "
                                 "of it (a crawl space or an attic)")
        if indoor:
            assert walk is not None, "layers has a 'walkable' mask wherever a floor is navigable"
            drop = dropoff_share(navigable, walk, layers["blocked"])
            fig["dropoff_share"] = round(drop, 4)
            if drop > rules.max_dropoff:
                c.reasons.append(f"not enclosed: {100 * drop:.0f}% of its border drops off (no walls or furniture)")
            elif drop > rules.doubt_dropoff:
                c.doubts.append(f"weakly enclosed: {100 * drop:.0f}% of its border drops off")
    c.kept = not c.reasons
    return c
