"""The instance layer of a SOM: which scene object (instance id) each cell's obstacle belongs to.

Scenes that name their objects (glTF nodes, MP3D ``.house`` objects, HM3D semantic ids, Sweet Home 3D
pieces) give every face an instance id (``LabelledMesh.face_instance``) and a class. The layer is the top-down
raster of the faces of changeable classes within the obstacle band ``[h_obstacle, h_max]`` above the
floor: each instance's footprint is the convex hull of its faces there (one ``cv2.fillConvexPoly`` per
instance); where footprints overlap the smaller one wins (a cushion on its sofa, a chair under a table). Stored as ``instance id + 1`` (0: no instance) on the cells where some class
has a vote, so manipulate can split touching pieces and join fragments of one piece (docs/format.md).
"""
from __future__ import annotations

import cv2
import numpy as np

from ..grid import MapGrid
from ..manipulation.objects import CHANGEABLE_ACTIONS
from ..scene import mesh_native
from ..scene.floors import face_geometry
from ..scene.mesh import LabelledMesh

SHIFT = 4   # fillPoly's fractional bits: vertices at 1/16 cell


def instance_layer(mesh: LabelledMesh, floor_y: float, grid: MapGrid, h_obstacle: float, h_max: float) -> np.ndarray | None:
    """``(H, W)`` uint32 instance codes of the changeable faces in the band over ``grid``; None if the scene has none."""
    changeable = np.zeros(len(mesh.preset), dtype=bool)   # per class, then per face (a lookup, not np.isin)
    changeable[mesh.preset.channels_with_action(*CHANGEABLE_ACTIONS)] = True
    changeable = changeable[mesh.face_class]
    geo = face_geometry(mesh)   # the per-triangle heights the floors already computed
    band = (geo.ymax > floor_y + h_obstacle) & (geo.ymin < floor_y + h_max)
    sel = np.flatnonzero(changeable & band & (mesh.face_instance >= 0))
    if sel.size == 0:
        return None
    inst, cls = mesh.face_instance[sel], mesh.face_class[sel]
    if not bool(np.all(inst[1:] >= inst[:-1])):   # loaders list an instance's faces together: mostly sorted
        order = np.argsort(inst, kind="stable")
        sel, inst, cls = sel[order], inst[order], cls[order]
    starts = np.flatnonzero(np.r_[True, inst[1:] != inst[:-1]])   # each instance's first face
    ids = inst[starts]
    ends = np.append(starts[1:], inst.size)
    pts, bounds = _points(mesh, sel, starts, grid)
    modulus = len(mesh.preset) + 1
    lo = np.minimum.reduceat(pts, bounds[:-1])
    hi = np.maximum.reduceat(pts, bounds[:-1])
    area = np.prod(np.maximum(hi - lo, 1).astype(np.float64), axis=1)
    if (int(ids.max()) + 1) * modulus >= 2**31:
        raise ValueError("instance ids too large for the instance layer")
    layer = np.zeros(grid.shape, np.int32)
    for i in np.argsort(-area, kind="stable"):                # the largest first: smaller pieces on top win
        hull = cv2.convexHull(pts[bounds[i]:bounds[i + 1]])
        major = int(np.bincount(cls[starts[i]:ends[i]]).argmax())
        cv2.fillConvexPoly(layer, hull, int(ids[i]) * modulus + major + 1, lineType=cv2.LINE_8, shift=SHIFT)
    return layer.astype(np.uint32)


def _points(mesh: LabelledMesh, sel: np.ndarray, starts: np.ndarray, grid: MapGrid) -> tuple[np.ndarray, np.ndarray]:
    """Fixed-point (column, row) hull points of each instance's faces (``sel`` sorted by instance, instance
    g from ``starts[g]``) and their bounds per instance: each distinct corner vertex once where the mesh
    kernel compiles (the same hull from a sixth of the points), else every face corner."""
    lib = face_geometry(mesh).kernel()
    if lib is not None:
        return mesh_native.instance_points(lib, mesh.vertices, mesh.faces, sel, starts,
                                           (grid.origin_x, grid.origin_z), grid.resolution, float(1 << SHIFT))
    tri = mesh.vertices[mesh.faces[sel]]
    row, col = grid.world_to_continuous(tri[..., 0], tri[..., 2])
    pts = np.rint(np.stack([col - 0.5, row - 0.5], axis=-1) * (1 << SHIFT)).astype(np.int32).reshape(-1, 2)
    return pts, np.append(3 * starts, len(pts))


def code_class(codes: np.ndarray, num_classes: int) -> np.ndarray:
    """Class index of instance codes (-1 for 0, no instance)."""
    return codes.astype(np.int64) % (num_classes + 1) - 1
