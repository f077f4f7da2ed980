"""A small Wavefront OBJ (+ MTL colour) reader for Sweet Home 3D models.

Why not ``trimesh.load``: it fans every polygon with more than three corners, and Sweet Home 3D
door and window frames are concave polygons (a frame's face goes round its opening), so a fan
covers the doorway with triangles. Here quads take the diagonal that stays inside them and larger
polygons are ear-clipped in their own plane. Groups (``g``/``o``) are kept apart because a door's
leaf is the group ``sweethome3d_opening_on_hinge_*``.
"""
from __future__ import annotations

import posixpath
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import cast

import numpy as np

from ..polygons import triangulate_polygons

GREY = (160, 160, 160, 255)
_AFTER_SLASH = re.compile(r"/\S*")  # the texture and normal indices of a face corner


@dataclass
class ModelPart:
    """One (group, material) of a model: vertices used by its triangles, and an RGBA colour."""

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    color: np.ndarray


def parse_mtl(text: str) -> dict[str, tuple[int, int, int, int]]:
    """Material name -> RGBA from ``Kd`` (and ``d`` for opacity)."""
    colors: dict[str, list[float]] = {}
    current = None
    for line in text.splitlines():
        tok = line.split()
        if not tok:
            continue
        if tok[0] == "newmtl" and len(tok) > 1:
            current = " ".join(tok[1:])
            colors[current] = [0.63, 0.63, 0.63, 1.0]
        elif current is not None and tok[0] == "Kd" and len(tok) >= 4:
            colors[current][:3] = [float(t) for t in tok[1:4]]
        elif current is not None and tok[0] == "d" and len(tok) >= 2:
            colors[current][3] = float(tok[1])
    return {k: cast("tuple[int, int, int, int]", tuple(int(round(255 * min(max(c, 0.0), 1.0))) for c in v))
            for k, v in colors.items()}


def _face_indices(lines: list[str], counts: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """Vertex indices (0-based) of face lines, flattened, and each face's corner count.

    ``counts[i]`` is the number of vertices defined before line ``i`` (for negative, relative indices).
    """
    arity = np.fromiter((len(t.split()) for t in lines), dtype=np.int64, count=len(lines))
    idx = np.array(_AFTER_SLASH.sub("", " ".join(lines)).split(), dtype=np.int64)
    nv = np.repeat(np.asarray(counts, dtype=np.int64), arity)
    return np.where(idx > 0, idx - 1, nv + idx), arity


def _triangles(lines: list[str], counts: list[int], v: np.ndarray) -> np.ndarray:
    """Triangles of the faces of one part: triangles as they are, quads split inside, polygons ear-clipped."""
    idx, arity = _face_indices(lines, counts)
    return triangulate_polygons(idx, arity, v)[0]


def read_obj(text: str, read_sibling: Callable[[str], bytes | None]) -> list[ModelPart]:
    """Parts of an OBJ model; ``read_sibling(name)`` returns the bytes of an MTL beside it (or None)."""
    vlines: list[str] = []
    faces: dict[tuple[str, str], tuple[list[str], list[int]]] = {}
    group, material = "default", ""
    colors: dict[str, tuple[int, int, int, int]] = {}
    for line in text.splitlines():
        head = line[:2]
        if head == "v ":
            vlines.append(line[2:])
        elif head == "f ":
            lines, counts = faces.setdefault((group, material), ([], []))
            lines.append(line[2:])
            counts.append(len(vlines))
        elif head in ("g ", "o "):
            group = line[2:].strip() or "default"
        elif line.startswith("usemtl"):
            material = line[6:].strip()
        elif line.startswith("mtllib"):
            for name in line[6:].split():
                data = read_sibling(name)
                if data is not None:
                    colors.update(parse_mtl(data.decode("utf-8", errors="replace")))
    v = np.array(" ".join(vlines).split(), dtype=np.float64)
    v = v.reshape(-1, 3) if v.size == 3 * len(vlines) else np.array([ln.split()[:3] for ln in vlines], np.float64).reshape(-1, 3)
    parts = []
    for (gname, mname), (lines, counts) in faces.items():
        lines_ok = [(ln, c) for ln, c in zip(lines, counts) if len(ln.split()) >= 3]
        if not lines_ok:
            continue
        f = _triangles([ln for ln, _ in lines_ok], [c for _, c in lines_ok], v)
        if not len(f) or f.min() < 0 or f.max() >= len(v):
            continue
        used, inverse = np.unique(f, return_inverse=True)
        parts.append(ModelPart(gname, v[used], inverse.reshape(-1, 3).astype(np.int64),
                               np.array(colors.get(mname, GREY), np.uint8)))
    return parts


def sibling_reader(base: str, read: Callable[[str], bytes | None]) -> Callable[[str], bytes | None]:
    """``read_sibling`` for a model at ``base`` (a posix path) given a reader of paths."""
    folder = posixpath.dirname(base)
    return lambda name: read(posixpath.normpath(posixpath.join(folder, name)))
