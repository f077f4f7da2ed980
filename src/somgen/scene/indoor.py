"""Indoor space of a floor: cells under a ceiling or roof, or enclosed by them and by walls and railings
(DESIGN.md's explorable and navigable layers are limited to it unless ``--outdoor``).

Rule: a ray is cast straight up from ``floor_y + agent_height`` at every cell centre; a cell is
*covered* when it hits a surface within ``max_ceiling`` (8 m) of the floor (every engine hits faces from
either side, so a ray starting inside a wall or a wardrobe hits its top). The *obstacles* are the
cells touched by geometry in the body band (:func:`somgen.scene.navigable.obstacle_cells`). The indoor
mask is the covered cells and the obstacles, with every region they enclose filled in (stairwells, scan
gaps in a ceiling, a balcony closed by its railing, a courtyard), keeping only the parts that hold
covered cells (garden furniture and fences standing alone are not indoor), grown by
:data:`INDOOR_MARGIN` (exterior walls whose top a cell-centre ray misses).

A floor with no ceiling at all (under :data:`MIN_COVERED_M2` covered: simulator buildings drawn
without ceilings) falls back to the *walls* rule: the obstacles closed over gaps up to
:data:`DOOR_GAP` wide (doorways), with every region they enclose filled in, keeping only the parts
that enclose something.

Failure cases (docs/choices.md): a covered terrace, a carport, a tree canopy and a garden closed all
round by a fence or hedge count as indoor; an open balcony without a railing counts as outdoor; under
the walls rule, a building whose outer openings are wider than :data:`DOOR_GAP` leaks into the garden
and a room with an opening that wide is outdoor (``--outdoor`` keeps everything).
"""
from __future__ import annotations

import numpy as np

from ..grid import MapGrid
from ..holes import fill_holes
from ..kernels import disk
from .floors import Floor
from .mesh import LabelledMesh

#: Farthest ceiling (metres above the floor) that still makes a cell indoor: higher roofs are sky.
MAX_CEILING = 8.0
#: Metres the ceiling mask is grown by, so that exterior walls are inside.
INDOOR_MARGIN = 0.1
#: Less covered area than this (m2) on a floor: no ceilings, use the walls rule.
MIN_COVERED_M2 = 4.0
#: Widest opening (m) the walls rule closes (doorways, French windows).
DOOR_GAP = 1.6


def ceiling_heights(mesh: LabelledMesh, floor: Floor, grid: MapGrid, start: float = 1.5) -> np.ndarray:
    """(H, W) float: height above ``floor_y`` of the first surface above ``floor_y + start`` (inf: none).

    Cast with the mesh's shared ray engine (:func:`somgen.scene.navigable.mesh_caster`): the BVH the
    floors, the navigable area and the captures use, built once per scene."""
    from .navigable import mesh_caster

    x, z = grid.cell_centres()
    rays = np.zeros(grid.shape + (6,), dtype=np.float32)
    rays[..., 0], rays[..., 1], rays[..., 2], rays[..., 4] = x, floor.floor_y + start, z, 1.0
    t, _ = mesh_caster(mesh).cast(rays.reshape(-1, 6))
    return start + t.reshape(grid.shape).astype(np.float64)


def indoor_rule(heights: np.ndarray, resolution: float, max_ceiling: float = MAX_CEILING) -> str:
    """``"ceiling"``, or ``"walls"`` when the floor has under :data:`MIN_COVERED_M2` of covered cells."""
    covered = np.isfinite(heights) & (heights <= max_ceiling)
    return "ceiling" if covered.sum() * resolution ** 2 >= MIN_COVERED_M2 else "walls"


def indoor_from(heights: np.ndarray, obstacles: np.ndarray, resolution: float,
                max_ceiling: float = MAX_CEILING) -> np.ndarray:
    """The indoor mask of the module docstring from :func:`ceiling_heights` and the band obstacles."""
    import cv2

    covered = np.isfinite(heights) & (heights <= max_ceiling)
    if indoor_rule(heights, resolution, max_ceiling) == "walls":
        r = int(np.ceil(DOOR_GAP / 2 / resolution))
        kernel = disk(r)
        pad = r + 1
        closed = cv2.morphologyEx(np.pad(obstacles, pad).astype(np.uint8), cv2.MORPH_CLOSE,
                                  kernel)[pad:-pad, pad:-pad].astype(bool)
        filled = fill_holes(closed)
        n, cc = cv2.connectedComponents(filled.astype(np.uint8), connectivity=8)
        labels = np.asarray(cc, dtype=np.int32)   # (int32 already: the type for numpy's indexing)
        keep = np.bincount(labels[filled & ~closed], minlength=n) > 0  # only what encloses something
        keep[0] = False
        return keep[labels]
    filled = fill_holes(covered | obstacles)
    n, cc = cv2.connectedComponents(filled.astype(np.uint8), connectivity=8)
    labels = np.asarray(cc, dtype=np.int32)
    keep = np.bincount(labels[covered], minlength=n) > 0
    keep[0] = False
    indoor = keep[labels]
    r = int(np.ceil(INDOOR_MARGIN / resolution))
    if r > 0:
        kernel = disk(r)
        indoor = cv2.dilate(indoor.astype(np.uint8), kernel).astype(bool)
    return indoor


def resample(mask: np.ndarray, source: MapGrid, target: MapGrid) -> np.ndarray:
    """``mask`` on ``source`` read at the cell centres of ``target`` (same resolution; False outside)."""
    x, z = target.cell_centres()
    r, c = source.world_to_cell(x, z)
    inside = source.contains(r, c)
    out = np.zeros(target.shape, dtype=bool)
    out[inside] = mask[r[inside], c[inside]]
    return out
