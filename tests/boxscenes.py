"""Labelled meshes made of axis-aligned boxes, with known truth, for the capture and build-som tests."""
from __future__ import annotations

import numpy as np
import trimesh

from somgen import load_preset
from somgen.scene.mesh import LabelledMesh


def boxes_mesh(boxes: list[tuple[str, tuple, tuple]], preset: str = "mp3d") -> LabelledMesh:
    """One instance per ``(class_name, (xmin, ymin, zmin), (xmax, ymax, zmax))`` box, faces facing out."""
    p = load_preset(preset)
    verts, faces, fcls, finst = [], [], [], []
    offset = 0
    for k, (name, lo, hi) in enumerate(boxes):
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        b = trimesh.creation.box(extents=hi - lo)
        b.apply_translation((lo + hi) / 2)
        verts.append(b.vertices)
        faces.append(b.faces + offset)
        offset += len(b.vertices)
        fcls.append(np.full(len(b.faces), p.index(name)))
        finst.append(np.full(len(b.faces), k))
    return LabelledMesh(np.concatenate(verts), np.concatenate(faces), np.concatenate(fcls), np.concatenate(finst), p)


def room_boxes(x0=0.0, z0=0.0, x1=6.0, z1=5.0, floor_y=0.0, ceiling=2.6, wall=0.1) -> list[tuple[str, tuple, tuple]]:
    """A closed room: floor slab with its top at ``floor_y``, four walls, a ceiling slab."""
    y, c = floor_y, floor_y + ceiling
    return [
        ("floor", (x0 - wall, y - 0.1, z0 - wall), (x1 + wall, y, z1 + wall)),
        ("ceiling", (x0 - wall, c, z0 - wall), (x1 + wall, c + 0.1, z1 + wall)),
        ("wall", (x0 - wall, y, z0 - wall), (x1 + wall, c, z0)),
        ("wall", (x0 - wall, y, z1), (x1 + wall, c, z1 + wall)),
        ("wall", (x0 - wall, y, z0), (x0, c, z1)),
        ("wall", (x1, y, z0), (x1 + wall, c, z1)),
    ]


def free_mask(grid, boxes, clearance: float = 0.0) -> np.ndarray:
    """Cells whose centre lies inside the room interior and outside every non-floor/ceiling box (+ clearance)."""
    x, z = grid.cell_centres()
    room = [b for b in boxes if b[0] == "floor"][0]
    (_, lo, hi) = room
    wall = 0.1
    free = (x > lo[0] + wall + clearance) & (x < hi[0] - wall - clearance) & \
           (z > lo[2] + wall + clearance) & (z < hi[2] - wall - clearance)
    for name, blo, bhi in boxes:
        if name in ("floor", "ceiling", "wall"):
            continue
        inside = (x > blo[0] - clearance) & (x < bhi[0] + clearance) & (z > blo[2] - clearance) & (z < bhi[2] + clearance)
        free &= ~inside
    return free


def footprint(grid, lo, hi) -> np.ndarray:
    """Cells whose centre lies strictly inside the box's (x, z) footprint."""
    x, z = grid.cell_centres()
    return (x > lo[0]) & (x < hi[0]) & (z > lo[2]) & (z < hi[2])


def write_glb(path, boxes: list[tuple[str, tuple, tuple]], names: list[str] | None = None) -> None:
    """The boxes as a Y-up GLB with one node per box named ``<class>_<k>`` (or ``names[k]``)."""
    scene = trimesh.Scene()
    for k, (name, lo, hi) in enumerate(boxes):
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        b = trimesh.creation.box(extents=hi - lo)
        b.apply_translation((lo + hi) / 2)
        node = names[k] if names else f"{name}_{k}"
        scene.add_geometry(b, node_name=node, geom_name=node)
    scene.export(path)
