"""Habitat Matterport3D scans: ``<scan>_semantic.ply`` (per-face object id) + ``<scan>.house``.

The triangles come from the semantic PLY (it carries the ids; the textured ``<scan>.glb`` is not
needed). Per-face ids are read from the first face property present among
:data:`OBJECT_PROPS` (``.house`` O index), :data:`SEGMENT_PROPS` (segment id, turned into an object
through the E records, or taken as an O index when the file has none) and ``face_category`` (a C
index, as in the house-segmentation PLY; used where no object gives a category). A face's class
follows O -> C -> (raw category, mpcat40) -> preset class. Levels come from the L records.
Both files are Z-up; they are brought to the world frame by ``(x, y, z) -> (x, z, -y)``.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import cast

import numpy as np

from ..errors import SomgenError
from ..labels import LabelMapper, LabelRules, PresetArg
from .assemble import LabelTable, assemble, require_file, to_world
from .floors import level_floor_height
from .mesh import LabelledMesh, Level
from .polygons import triangulate_polygons

OBJECT_PROPS = ("object_id", "objectId", "object")
SEGMENT_PROPS = ("segment_id", "face_segment")
CATEGORY_PROP = "face_category"


@dataclass
class House:
    """The parts of a ``.house`` file somgen uses (all coordinates Z-up, as in the file)."""

    categories: dict[int, tuple[str, int, str]] = field(default_factory=dict)  # C: index -> (raw, mpcat40 idx, mpcat40)
    objects: dict[int, tuple[int, int]] = field(default_factory=dict)  # O: index -> (region, category)
    segments: dict[int, int] = field(default_factory=dict)  # E: segment id -> object index
    levels: list[tuple[int, str, np.ndarray]] = field(default_factory=list)  # L: (index, label, [lo xyz, hi xyz])


def _name(token: str) -> str:
    return token.replace("#", " ").strip()


def parse_house(path: str | os.PathLike) -> House:
    """Read the H/L/C/O/E records of a ``.house`` file (R, P, S, V, I are not needed)."""
    p = require_file(path, "house file")
    house = House()
    try:
        lines = p.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError as exc:
        raise SomgenError(p, f"cannot read the house file ({exc})", "check the file") from None
    if not lines or not lines[0].startswith("ASCII"):
        raise SomgenError(p, "not a Matterport .house file (first line is not 'ASCII 1.1')", "give the scan's .house file")
    for n, line in enumerate(lines[1:], 2):
        tok = line.split()
        if not tok:
            continue
        try:
            if tok[0] == "C":
                house.categories[int(tok[1])] = (_name(tok[3]), int(tok[4]), _name(tok[5]))
            elif tok[0] == "O":
                house.objects[int(tok[1])] = (int(tok[2]), int(tok[3]))
            elif tok[0] == "E":
                house.segments[int(tok[3])] = int(tok[2])
            elif tok[0] == "L":
                box = np.array([float(t) for t in tok[7:13]])
                house.levels.append((int(tok[1]), _name(tok[3]), box))
        except (IndexError, ValueError):
            raise SomgenError(p, f"line {n}: malformed {tok[0]} record", "see Matterport's data_organization.md") from None
    return house


def read_ply(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray], list[str]]:
    """Vertices, triangles, the scalar per-face properties (name -> ``(M,)`` array) and the header comments.

    Quads and other polygons (Replica's semantic PLYs are quads) are triangulated here by
    :func:`~somgen.scene.polygons.triangulate_polygons`, each triangle keeping the properties of its
    polygon: trimesh triangulates them too but reorders the faces, which would detach them from their labels.
    """
    import trimesh

    p = require_file(path, "PLY file")
    try:
        mesh = cast(trimesh.Trimesh, trimesh.load(os.fspath(p), file_type="ply", process=False, force="mesh"))
    except Exception as exc:  # noqa: BLE001 - any parser failure is a bad input file
        raise SomgenError(p, f"cannot read the PLY ({exc.__class__.__name__}: {exc})".replace("\n", " ")[:300],
                          "check that it is a valid PLY mesh") from None
    raw = getattr(mesh, "metadata", {}).get("_ply_raw", {})
    data = raw.get("face", {}).get("data") if isinstance(raw, dict) else None
    faces = np.asarray(getattr(mesh, "faces", np.zeros((0, 3))), dtype=np.int64).reshape(-1, 3)
    if data is not None and getattr(data, "dtype", None) is not None and data.dtype.names:
        face = {name: data[name] for name in data.dtype.names}
    elif isinstance(data, dict):
        face = dict(data)
    else:
        face = {}
    polygons = face.get("vertex_indices", face.get("vertex_index"))
    source = None
    if polygons is not None and len(polygons):
        flat, sizes = _polygons(polygons, p)
        if np.any(sizes != 3):
            faces, source = triangulate_polygons(flat, sizes, np.asarray(mesh.vertices, dtype=np.float64))
    face = {k: np.asarray(v).reshape(len(v), -1) for k, v in face.items() if k not in ("vertex_indices", "vertex_index")}
    face = {k: v[:, 0] for k, v in face.items() if v.shape[1] == 1 and v.dtype.kind in "iuf"}
    n = len(faces) if source is None or polygons is None else len(polygons)
    for k, v in face.items():
        if len(v) != n:
            raise SomgenError(p, f"the PLY has {len(v)} values of face property {k} for {n} faces", "write one value per face")
    if source is not None:
        face = {k: v[source] for k, v in face.items()}
    return np.asarray(mesh.vertices, dtype=np.float64), faces, face, header_comments(p)


def _polygons(polygons, path: Path) -> tuple[np.ndarray, np.ndarray]:
    """PLY ``vertex_indices`` (a 2-D array, or a ragged object array) as concatenated indices and sizes.

    trimesh reads binary face lists as fixed-size records sized by the first face; mixed sizes in a
    binary file are refused rather than misread."""
    if getattr(polygons, "dtype", None) is not None and polygons.dtype.names:  # binary: (count, indices) records
        counts, polygons = polygons[polygons.dtype.names[0]], polygons[polygons.dtype.names[-1]]
        if np.any(counts != counts[0]):
            raise SomgenError(path, "binary PLY faces have different corner counts, which cannot be read reliably",
                              "triangulate the mesh, or write it as ASCII PLY")
    if getattr(polygons, "dtype", None) is not None and polygons.dtype != object:
        rows = np.asarray(polygons, dtype=np.int64).reshape(len(polygons), -1)
        return rows.reshape(-1), np.full(len(rows), rows.shape[1], dtype=np.int64)
    sizes = np.fromiter(map(len, polygons), dtype=np.int64, count=len(polygons))
    return np.concatenate(polygons).astype(np.int64), sizes


def header_comments(path: Path) -> list[str]:
    """The ``comment`` and ``obj_info`` lines of a PLY header, without the keyword."""
    out = []
    with open(path, "rb") as fh:
        for _ in range(10000):
            line = fh.readline()
            if not line or line.strip() == b"end_header":
                break
            text = line.decode("latin-1").strip()
            for key in ("comment ", "obj_info "):
                if text.startswith(key):
                    out.append(text[len(key):].strip())
    return out


def face_property(face: dict[str, np.ndarray], names: tuple[str, ...]) -> tuple[str | None, np.ndarray | None]:
    """The first of ``names`` present as a scalar face property, and its values as int64."""
    for name in names:
        if name in face:
            return name, face[name].astype(np.int64)
    return None, None


def object_id_mesh(ply: str | os.PathLike, other: str | os.PathLike, form: str, names: dict[int, str],
                   unknown: str | None, preset: PresetArg, labels: LabelRules, up: str, todo: str) -> LabelledMesh:
    """A semantic PLY whose faces carry an object id (:data:`OBJECT_PROPS`), labelled through ``names``
    (object id -> class name; other ids as in :func:`~somgen.scene.assemble.object_labels`): Replica, Gibson."""
    from .assemble import object_labels

    vertices, faces, face, _ = read_ply(ply)
    prop, ids = face_property(face, OBJECT_PROPS)
    if ids is None:
        raise SomgenError(ply, f"the PLY has no per-face object id ({', '.join(OBJECT_PROPS)})", todo)
    table = LabelTable(LabelMapper(preset, labels))
    face_label, instance = object_labels(table, ids, names, unknown)
    instance_names = {oid: names[oid] for oid in np.unique(ids).tolist() if oid in names}
    return assemble(ply, form, [ply, other], to_world(vertices, up), faces, face_label, instance, table, up,
                    instance_names=instance_names, extra={"object_property": prop, "objects": len(names)})


def _lookup(keys: dict[int, int], values: np.ndarray, missing: int = -1) -> np.ndarray:
    """Vectorised ``keys.get(v, missing)`` over an int array."""
    if not keys:
        return np.full(values.shape, missing, dtype=np.int64)
    k = np.fromiter(keys.keys(), dtype=np.int64, count=len(keys))
    v = np.fromiter(keys.values(), dtype=np.int64, count=len(keys))
    order = np.argsort(k)
    k, v = k[order], v[order]
    pos = np.clip(np.searchsorted(k, values), 0, len(k) - 1)
    return np.where(k[pos] == values, v[pos], missing)


def house_levels(house: House, mesh: LabelledMesh, up: str) -> list[Level]:
    """World-frame levels of the L records, bottom to top.

    A level's floor height is the walkable height with the most clear area (``agent_height`` free
    above) in the lowest metre of its box, which a scan's level box usually starts a little below;
    the box's lower bound when it holds no such surface. Its top is the box's upper bound.
    """
    out = []
    for index, label, box in sorted(house.levels, key=lambda rec: rec[2][2]):
        lo, hi = to_world(box[:3][None], up)[0], to_world(box[3:][None], up)[0]
        lo, hi = np.minimum(lo, hi), np.maximum(lo, hi)
        floor_y = level_floor_height(mesh, lo[1] - 0.5, lo[1] + 1.0, (lo[0], lo[2], hi[0], hi[2]))
        out.append(Level(index=index, floor_y=float(lo[1] if floor_y is None else floor_y),
                         top_y=float(hi[1]), label=label))
    return out


def load_mp3d(ply: str | os.PathLike, house_path: str | os.PathLike, preset: PresetArg = "mp3d", labels: LabelRules = None,
              up: str | None = None, glb: str | os.PathLike | None = None) -> LabelledMesh:
    """Load a Matterport3D scan from its semantic PLY and ``.house`` (see the module docstring)."""
    up = up or "z"
    house = parse_house(house_path)
    vertices, faces, face, _ = read_ply(ply)
    obj_name, obj = face_property(face, OBJECT_PROPS)
    seg_name, seg = face_property(face, SEGMENT_PROPS)
    cat_name, cat_prop = face_property(face, (CATEGORY_PROP,))
    if obj is None and seg is not None:
        obj_name, obj = seg_name, (_lookup(house.segments, seg) if house.segments else seg)
    if obj is None and cat_prop is None:
        raise SomgenError(ply, "no per-face object id (looked for face properties "
                          f"{', '.join(OBJECT_PROPS + SEGMENT_PROPS + (CATEGORY_PROP,))})",
                          "give the Habitat <scan>_semantic.ply or the house-segmentation .ply")
    n = len(faces)
    instance = obj.astype(np.int64) if obj is not None else np.full(n, -1, dtype=np.int64)
    instance = np.where(np.isin(instance, np.fromiter(house.objects, np.int64, len(house.objects))), instance, -1)
    category = _lookup({k: c for k, (_, c) in house.objects.items()}, instance)
    if cat_prop is not None:
        category = np.where(category >= 0, category, cat_prop)
    table = LabelTable(LabelMapper(preset, labels))
    cat_row: dict[int, int] = {}
    for c, (raw, _, mpcat40) in sorted(house.categories.items()):
        cat_row[c] = table.add_mpcat40(raw, mpcat40)
    face_label = _lookup(cat_row, category)
    world = to_world(vertices, up)
    names = {o: house.categories.get(c, ("",))[0] for o, (_, c) in house.objects.items()}
    files = [ply, house_path] + ([glb] if glb else [])
    mesh = assemble(ply, "mp3d", files, world, faces, face_label, instance, table, up, instance_names=names,
                    extra={"id_property": obj_name or cat_name, "levels_source": "house" if house.levels else None})
    mesh.levels = house_levels(house, mesh, up)
    return mesh
