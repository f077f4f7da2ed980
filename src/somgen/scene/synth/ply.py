"""A small binary PLY writer and reader (numpy structured arrays, no extra dependency).

The writer makes Matterport/Habitat-style semantic meshes: vertices ``x y z`` (float) and
``red green blue`` (uchar), triangle faces ``vertex_indices`` (uchar count, int indices) and a per-face
``int object_id``. The reader handles binary little/big-endian and ASCII files whose faces are all
triangles, which covers the files somgen writes and Habitat's ``*_semantic.ply``.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import SomgenError

_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
          "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
          "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}


def ply_bytes(vertices: np.ndarray, colors: np.ndarray, faces: np.ndarray, object_id: np.ndarray,
              id_type: str = "int") -> bytes:
    """Binary little-endian PLY of a triangle mesh with vertex colours and a per-face ``object_id``
    (PLY type ``id_type``: ``int``, or ``ushort`` as in habitat's Gibson semantic meshes)."""
    id_dtype = {"int": "<i4", "ushort": "<u2"}[id_type]
    vertices = np.asarray(vertices, dtype="<f4").reshape(-1, 3)
    colors = np.asarray(colors, dtype=np.uint8).reshape(-1, 3)
    faces = np.asarray(faces, dtype="<i4").reshape(-1, 3)
    object_id = np.asarray(object_id, dtype=id_dtype).reshape(-1)
    if len(colors) != len(vertices) or len(object_id) != len(faces):
        raise ValueError("one colour per vertex and one object_id per face are needed")
    vdt = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("red", "u1"), ("green", "u1"), ("blue", "u1")])
    fdt = np.dtype([("n", "u1"), ("vertex_indices", "<i4", (3,)), ("object_id", id_dtype)])
    v = np.empty(len(vertices), vdt)
    v["x"], v["y"], v["z"] = vertices.T
    v["red"], v["green"], v["blue"] = colors.T
    f = np.empty(len(faces), fdt)
    f["n"] = 3
    f["vertex_indices"] = faces
    f["object_id"] = object_id
    header = ("ply\nformat binary_little_endian 1.0\ncomment somgen synthetic house\n"
              f"element vertex {len(v)}\nproperty float x\nproperty float y\nproperty float z\n"
              "property uchar red\nproperty uchar green\nproperty uchar blue\n"
              f"element face {len(f)}\nproperty list uchar int vertex_indices\n"
              f"property {id_type} object_id\nend_header\n")
    return header.encode("ascii") + v.tobytes() + f.tobytes()


def read_ply(path: str | os.PathLike) -> dict[str, dict[str, np.ndarray]]:
    """Elements of a PLY file: ``{"vertex": {"x": ..., ...}, "face": {"vertex_indices": (M, 3), ...}}``."""
    p = Path(path)
    data = p.read_bytes()
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise SomgenError(p, "not a PLY file (no 'ply' ... 'end_header' header)", "give a .ply mesh")
    body_start = data.index(b"\n", end) + 1
    lines = data[:end].decode("ascii", "replace").splitlines()
    fmt = ""
    elements: list[tuple[str, int, list[list[str]]]] = []
    for line in lines:
        tok = line.split()
        if not tok:
            continue
        if tok[0] == "format":
            fmt = tok[1]
        elif tok[0] == "element":
            elements.append((tok[1], int(tok[2]), []))
        elif tok[0] == "property" and elements:
            elements[-1][2].append(tok[1:])
    if fmt not in ("binary_little_endian", "binary_big_endian", "ascii"):
        raise SomgenError(p, f"unsupported PLY format {fmt!r}", "write binary or ASCII PLY")
    order = "<" if fmt == "binary_little_endian" else ">"
    out: dict[str, dict[str, np.ndarray]] = {}
    if fmt == "ascii":
        rows = data[body_start:].decode("ascii").split("\n")
        cursor = 0
        for name, count, props in elements:
            table = [r.split() for r in rows[cursor:cursor + count]]
            cursor += count
            out[name] = _ascii_element(table, props)
        return out
    offset = body_start
    for name, count, props in elements:
        fields: list[tuple[Any, ...]] = []  # (name, dtype) or (name, dtype, shape)
        for prop in props:
            if prop[0] == "list":
                fields.append(("_n_" + prop[3], order + _TYPES[prop[1]]))
                fields.append((prop[3], order + _TYPES[prop[2]], (3,)))
            else:
                fields.append((prop[1], order + _TYPES[prop[0]]))
        dt = np.dtype(fields)
        arr = np.frombuffer(data, dtype=dt, count=count, offset=offset)
        offset += dt.itemsize * count
        for prop in props:
            if prop[0] == "list" and count and not np.all(arr["_n_" + prop[3]] == 3):
                raise SomgenError(p, f"element {name}: only triangle lists are supported", "triangulate the mesh")
        out[name] = {f[0]: np.array(arr[f[0]]) for f in fields if not f[0].startswith("_n_")}
    return out


def _ascii_element(table: list[list[str]], props: list[list[str]]) -> dict[str, np.ndarray]:
    cols: dict[str, list] = {}
    for row in table:
        k = 0
        for prop in props:
            if prop[0] == "list":
                n = int(row[k])
                cols.setdefault(prop[3], []).append([float(v) for v in row[k + 1:k + 1 + n]])
                k += 1 + n
            else:
                cols.setdefault(prop[1], []).append(float(row[k]))
                k += 1
    out = {}
    for prop in props:
        key, typ = (prop[3], prop[2]) if prop[0] == "list" else (prop[1], prop[0])
        out[key] = np.asarray(cols.get(key, []), dtype=_TYPES[typ])
    return out
