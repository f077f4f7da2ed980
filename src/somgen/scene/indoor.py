"""Indoor space of a floor: the cells with a ceiling or roof above them (DESIGN.md's explorable and
navigable layers are limited to it unless ``--outdoor``).

Rule: a ray is cast straight up from ``floor_y + agent_height`` at every cell centre; a cell has a
*ceiling* when it hits a surface within ``max_ceiling`` (8 m) of the floor (open3d hits faces from
either side, so a ray starting inside a wall or a wardrobe hits its top). The indoor mask is the
ceiling mask with its enclosed holes filled (stairwells, light wells, scan gaps in a ceiling) and
grown by :data:`INDOOR_MARGIN` (exterior walls whose top a cell-centre ray misses).

Failure cases (docs/choices.md): a covered terrace, a carport or a tree canopy counts as indoor; an
atrium or courtyard open to the sky that reaches the building's edge, or a scene exported without
ceilings, counts as outdoor (the floor is then dropped as "no ceiling above it": use ``--outdoor``).
"""
from __future__ import annotations

import numpy as np

from ..grid import MapGrid
from .floors import Floor
from .mesh import LabelledMesh

#: Farthest ceiling (metres above the floor) that still makes a cell indoor: higher roofs are sky.
MAX_CEILING = 8.0
#: Metres the ceiling mask is grown by, so that exterior walls are inside.
INDOOR_MARGIN = 0.1


def ceiling_heights(mesh: LabelledMesh, floor: Floor, grid: MapGrid, start: float = 1.5) -> np.ndarray:
    """(H, W) float: height above ``floor_y`` of the first surface above ``floor_y + start`` (inf: none)."""
    import open3d as o3d

    from .navigable import raycasting_scene

    x, z = grid.cell_centres()
    rays = np.zeros(grid.shape + (6,), dtype=np.float32)
    rays[..., 0], rays[..., 1], rays[..., 2], rays[..., 4] = x, floor.floor_y + start, z, 1.0
    t = raycasting_scene(mesh).cast_rays(o3d.core.Tensor(rays.reshape(-1, 6)))["t_hit"].numpy()
    return start + t.reshape(grid.shape).astype(np.float64)


def indoor_from_heights(heights: np.ndarray, resolution: float, max_ceiling: float = MAX_CEILING) -> np.ndarray:
    """The indoor mask of the module docstring from :func:`ceiling_heights`."""
    import cv2
    from scipy.ndimage import binary_fill_holes

    covered = np.isfinite(heights) & (heights <= max_ceiling)
    indoor = binary_fill_holes(covered)
    r = int(np.ceil(INDOOR_MARGIN / resolution))
    if r > 0 and indoor.any():
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
        indoor = cv2.dilate(indoor.astype(np.uint8), kernel).astype(bool)
    return indoor


def indoor_mask(mesh: LabelledMesh, floor: Floor, grid: MapGrid, start: float = 1.5,
                max_ceiling: float = MAX_CEILING) -> np.ndarray:
    """(H, W) bool indoor cells of ``floor`` on ``grid`` (see the module docstring)."""
    return indoor_from_heights(ceiling_heights(mesh, floor, grid, start), grid.resolution, max_ceiling)
