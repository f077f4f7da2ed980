"""Writers for the three forms of a synthetic house: a labelled Y-up GLB, the Matterport3D/Habitat form
(Z-up ``.glb``, ``_semantic.ply`` with a per-face ``object_id``, ``.house`` text) and the HM3D form
(Z-up ``.semantic.glb`` with one vertex colour per object, ``.semantic.txt``, and the ``.basis.glb`` habitat
renders) and habitat's Gibson form (Z-up ``.glb``, ``_semantic.ply`` with a per-face ``ushort object_id``,
3DSceneGraph ``.scn`` JSON; see :mod:`somgen.scene.gibson`).

Everything is produced in memory as bytes, so the caller can write all files atomically. The layout
is documented in docs/synthetic.md; loaders rely on it.
"""
from __future__ import annotations

import csv
import io
import json
from functools import lru_cache
from importlib import resources
from typing import cast

import numpy as np
import trimesh

from ...presets import Preset
from .model import SynthObject, SynthStorey
from .ply import ply_bytes

#: Odd multiplier: ``id -> (id * K) mod 2**24`` is a bijection, so HM3D colours are unique and never 000000.
_COLOUR_K = 0x9E3779


def hm3d_id(obj: SynthObject) -> int:
    """The object's id in ``.semantic.txt`` (HM3D ids start at 1; 0 is unknown)."""
    return obj.instance_id + 1


def hm3d_color(obj_or_id: SynthObject | int) -> tuple[int, int, int]:
    """Unique RGB of an object in ``.semantic.glb``: ``(hm3d_id * 0x9E3779) mod 2**24`` as 0xRRGGBB."""
    k = hm3d_id(obj_or_id) if isinstance(obj_or_id, SynthObject) else int(obj_or_id)
    v = (k * _COLOUR_K) & 0xFFFFFF
    return (v >> 16) & 0xFF, (v >> 8) & 0xFF, v & 0xFF


def y_up_to_z_up(v: np.ndarray) -> np.ndarray:
    """World (x, y, z) to the Z-up file frame: ``(x, -z, y)``; Habitat maps it back with (x, y, z) -> (x, z, -y)."""
    v = np.asarray(v, dtype=np.float64)
    return np.stack([v[..., 0], -v[..., 2], v[..., 1]], axis=-1)


@lru_cache(maxsize=1)
def category_table() -> dict[str, tuple[int, int, str]]:
    """raw_category -> (category_mapping index, mpcat40 index, mpcat40 name), first row wins."""
    text = resources.files("somgen").joinpath("data/labels/category_mapping.tsv").read_text(encoding="utf-8")
    out: dict[str, tuple[int, int, str]] = {}
    for row in csv.DictReader(text.splitlines(), delimiter="\t"):
        raw = (row.get("raw_category") or "").strip()
        if raw and raw not in out and (row.get("mpcat40index") or "").strip():
            out[raw] = (int(row["index"]), int(row["mpcat40index"]), row["mpcat40"].strip())
    return out


def _merged(objects: list[SynthObject]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """All objects in one mesh: vertices, faces, per-face and per-vertex position in ``objects``."""
    verts, faces, fobj, vobj, base = [], [], [], [], 0
    for k, obj in enumerate(objects):
        v, f = obj.mesh()
        verts.append(v)
        faces.append(f + base)
        fobj.append(np.full(len(f), k, np.int64))
        vobj.append(np.full(len(v), k, np.int64))
        base += len(v)
    return np.concatenate(verts), np.concatenate(faces), np.concatenate(fobj), np.concatenate(vobj)


def _rgba(rgb: np.ndarray) -> np.ndarray:
    rgb = np.asarray(rgb, np.uint8).reshape(-1, 3)
    return np.concatenate([rgb, np.full((len(rgb), 1), 255, np.uint8)], axis=1)


def _mesh(vertices: np.ndarray, faces: np.ndarray, vertex_rgb: np.ndarray) -> trimesh.Trimesh:
    mesh = trimesh.Trimesh(vertices=vertices.astype(np.float32), faces=faces, process=False)
    mesh.visual = trimesh.visual.ColorVisuals(mesh, vertex_colors=_rgba(vertex_rgb))
    return mesh


def labelled_glb(objects: list[SynthObject], preset: Preset) -> bytes:
    """Y-up GLB with one node (and mesh) per object, named ``<class>_<instance_id>``, in class colours."""
    scene = trimesh.Scene()
    for obj in objects:
        v, f = obj.mesh()
        colour = preset.colors[preset.index(obj.cls)]
        scene.add_geometry(_mesh(v, f, np.tile(colour, (len(v), 1))), geom_name=obj.name, node_name=obj.name)
    return scene.export(file_type="glb")


def single_mesh_glb(vertices: np.ndarray, faces: np.ndarray, vertex_rgb: np.ndarray, name: str) -> bytes:
    """GLB of one mesh node ``name`` with per-vertex RGB (alpha 255)."""
    scene = trimesh.Scene()
    scene.add_geometry(_mesh(vertices, faces, vertex_rgb), geom_name=name, node_name=name)
    return scene.export(file_type="glb")


def _f(v: float) -> str:
    return f"{round(float(v), 6) + 0.0:.6f}"


def _fs(values) -> str:
    return " ".join(_f(v) for v in values)


def _zup_box(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World AABB to the Z-up AABB: x stays, y' = -z, z' = y."""
    return np.array([lo[0], -hi[2], lo[1]]), np.array([hi[0], -lo[2], hi[1]])


def house_text(name: str, objects: list[SynthObject], storeys: list[SynthStorey]) -> str:
    """The ``.house`` file (ASCII 1.1): H, L (per storey), R (per room), C, O and E (one segment per object)."""
    table = category_table()
    cats: list[str] = []
    for obj in objects:
        if obj.raw not in cats:
            cats.append(obj.raw)
    boxes = [obj.bbox() for obj in objects]
    all_lo = np.min([b[0] for b in boxes], axis=0)
    all_hi = np.max([b[1] for b in boxes], axis=0)
    rooms = [room for s in storeys for room in s.rooms]
    lines = ["ASCII 1.1",
             f"H {name} synthetic 0 0 0 0 {len(objects)} {len(objects)} {len(cats)} {len(rooms)} 0 {len(storeys)} "
             f"0 0 0 0 0 {_fs(np.concatenate(_zup_box(all_lo, all_hi)))} 0 0 0 0 0"]
    for s in storeys:
        rects = np.array([r.rect for r in s.rooms])
        lo = np.array([rects[:, 0].min(), s.floor_y, rects[:, 1].min()])
        hi = np.array([rects[:, 2].max(), s.ceiling_y, rects[:, 3].max()])
        zlo, zhi = _zup_box(lo, hi)
        centre = (zlo + zhi) / 2
        lines.append(f"L {s.index} {len(s.rooms)} level {_fs(centre)} {_fs(zlo)} {_fs(zhi)} 0 0 0 0 0")
    for s in storeys:
        for r in s.rooms:
            x0, z0, x1, z1 = r.rect
            zlo, zhi = _zup_box(np.array([x0, s.floor_y, z0]), np.array([x1, s.ceiling_y, z1]))
            pos = np.array([(zlo[0] + zhi[0]) / 2, (zlo[1] + zhi[1]) / 2, zlo[2]])
            lines.append(f"R {r.region} {s.index} 0 0 {r.code} {_fs(pos)} {_fs(zlo)} {_fs(zhi)} "
                         f"{_f(s.ceiling_y - s.floor_y)} 0 0 0 0")
    for k, raw in enumerate(cats):
        idx, mp_idx, mp_name = table[raw]
        lines.append(f"C {k} {idx} {raw.replace(' ', '#')} {mp_idx} {mp_name} 0 0 0 0 0")
    for obj in objects:
        centre, axes, radii = obj.obb()
        a0 = y_up_to_z_up(axes[0])
        a1 = -y_up_to_z_up(axes[2])
        radii_z = np.array([radii[0], radii[2], radii[1]])
        lines.append(f"O {obj.instance_id} {obj.region} {cats.index(obj.raw)} {_fs(y_up_to_z_up(centre))} "
                     f"{_fs(a0)} {_fs(a1)} {_fs(radii_z)} 0 0 0 0 0 0 0 0")
    for obj, (lo, hi) in zip(objects, boxes):
        zlo, zhi = _zup_box(lo, hi)
        lines.append(f"E {obj.instance_id} {obj.instance_id} {obj.instance_id} {_f(obj.area())} "
                     f"{_fs((zlo + zhi) / 2)} {_fs(zlo)} {_fs(zhi)} 0 0 0 0 0")
    return "\n".join(lines) + "\n"


def semantic_txt(objects: list[SynthObject]) -> str:
    """HM3D ``.semantic.txt``: a header line, then ``id,RRGGBB,"name",region_id`` per object."""
    lines = ["HM3D Semantic Annotations"]
    for obj in objects:
        r, g, b = hm3d_color(obj)
        lines.append(f'{hm3d_id(obj)},{r:02X}{g:02X}{b:02X},"{obj.raw}",{obj.region}')
    return "\n".join(lines) + "\n"


#: Classes 3DSceneGraph does not annotate: their faces carry object id 0 in the Gibson form.
GIBSON_UNANNOTATED = frozenset({"wall", "floor", "ceiling"})


def gibson_id(obj: SynthObject) -> int:
    """The object's id in the Gibson ``.scn`` and semantic PLY (0 for walls, floors and ceilings)."""
    return 0 if obj.cls in GIBSON_UNANNOTATED else obj.instance_id + 1


def scn_text(objects: list[SynthObject]) -> str:
    """The 3DSceneGraph ``.scn`` JSON (``tools/npz2scn.py``'s layout): one record per annotated object,
    ``id``, ``class_`` (the raw category), ``location`` and ``size`` in the Z-up file frame; ``rooms`` empty."""
    records = []
    for obj in objects:
        if gibson_id(obj) == 0:
            continue
        lo, hi = _zup_box(*obj.bbox())
        records.append({"id": gibson_id(obj), "class_": obj.raw, "location": [round(float(v), 6) for v in (lo + hi) / 2],
                        "size": [round(float(v), 6) for v in hi - lo]})
    return json.dumps({"objects": records, "rooms": []}, indent=1) + "\n"


def export_forms(name: str, objects: list[SynthObject], storeys: list[SynthStorey], preset: Preset) -> dict[str, bytes]:
    """Every file of the three forms, keyed by path relative to the output folder."""
    verts, faces, fobj, vobj = _merged(objects)
    zverts = y_up_to_z_up(verts)
    class_rgb = preset.colors[[preset.index(o.cls) for o in objects]]
    obj_rgb = np.array([hm3d_color(o) for o in objects], np.uint8)
    ids = np.array([o.instance_id for o in objects], np.int64)
    gibson_ids = np.array([gibson_id(o) for o in objects], np.int64)
    gray = np.full((len(zverts), 3), 0x80, np.uint8)
    return {
        f"{name}.glb": labelled_glb(objects, preset),
        f"{name}_mp3d/{name}.glb": single_mesh_glb(zverts, faces, class_rgb[vobj], name),
        f"{name}_mp3d/{name}_semantic.ply": ply_bytes(zverts, obj_rgb[vobj], faces, ids[fobj]),
        f"{name}_mp3d/{name}.house": house_text(name, objects, storeys).encode("ascii"),
        f"{name}_hm3d/{name}.semantic.glb": single_mesh_glb(zverts, faces, obj_rgb[vobj], name),
        f"{name}_hm3d/{name}.semantic.txt": semantic_txt(objects).encode("utf-8"),
        f"{name}_hm3d/{name}.basis.glb": single_mesh_glb(zverts, faces, class_rgb[vobj], name),
        f"{name}_gibson/{name}.glb": single_mesh_glb(zverts, faces, class_rgb[vobj], name),
        f"{name}_gibson/{name}_semantic.ply": ply_bytes(zverts, gray, faces, gibson_ids[fobj], id_type="ushort"),
        f"{name}_gibson/{name}.scn": scn_text(objects).encode("utf-8"),
    }


def load_glb(data: bytes) -> trimesh.Scene:
    """Read GLB bytes back without merging vertices (so per-object colours stay exact)."""
    return cast(trimesh.Scene, trimesh.load(io.BytesIO(data), file_type="glb", force="scene", process=False))
