"""HM3D semantics: ``<scene>.semantic.glb`` (each object painted in one colour) + ``<scene>.semantic.txt``.

The text file's first line contains ``HM3D Semantic Annotations``; every other line is
``id,RRGGBB,"name",region_id`` (hex colour without ``#``; the name is split out on its quotes, since
names may contain commas). A face's colour is the colour its vertices agree on (the majority of its
three; textured meshes are sampled at the vertices' UVs), its object is the line with that colour and
its class the object's name through the :class:`~somgen.labels.LabelMapper`. Faces whose colour is
in no line are counted under ``unknown_labels`` as ``#rrggbb``. HM3D meshes come from Matterport
captures and are Z-up like MP3D's (Habitat's HM3D scene-dataset configs declare ``up = +Z``): they
are read Z-up unless ``up`` says otherwise.
"""
from __future__ import annotations

import os
import re
from typing import Any

import numpy as np

from ..errors import SomgenError
from ..labels import LabelMapper, LabelRules, PresetArg
from .assemble import LabelTable, assemble, require_file
from .gltf import concatenate, iter_nodes
from .mesh import LabelledMesh

HEADER = "HM3D Semantic Annotations"
_LINE = re.compile(r'^\s*(\d+)\s*,\s*#?([0-9A-Fa-f]{6})\s*,\s*"(.*)"\s*,\s*(-?\d+)\s*$')


def parse_semantic_txt(path: str | os.PathLike) -> list[tuple[int, int, str, int]]:
    """``(object id, 0xRRGGBB, name, region id)`` per object line of an HM3D ``.semantic.txt``."""
    p = require_file(path, "HM3D semantic.txt")
    lines = p.read_text(encoding="utf-8", errors="replace").splitlines()
    if not lines or HEADER not in lines[0]:
        raise SomgenError(p, f"first line does not contain {HEADER!r}", "give the scene's HM3D .semantic.txt")
    out = []
    for n, line in enumerate(lines[1:], 2):
        if not line.strip():
            continue
        m = _LINE.match(line)
        if not m:
            raise SomgenError(p, f"line {n} is not id,RRGGBB,\"name\",region_id", "see docs/scenes.md")
        out.append((int(m.group(1)), int(m.group(2), 16), m.group(3), int(m.group(4))))
    return out


def vertex_rgb(geom: Any) -> np.ndarray:  # geom: a trimesh geometry
    """``(N,)`` int 0xRRGGBB colour of each vertex of a trimesh geometry (texture sampled if needed)."""
    visual = geom.visual
    if getattr(visual, "kind", None) == "texture" or not hasattr(visual, "vertex_colors"):
        visual = visual.to_color()
    rgba = np.asarray(visual.vertex_colors, dtype=np.int64).reshape(-1, 4)
    if len(rgba) != len(geom.vertices):
        rgba = np.broadcast_to(rgba[:1], (len(geom.vertices), 4))
    return (rgba[:, 0] << 16) | (rgba[:, 1] << 8) | rgba[:, 2]


def face_rgb(vertex_colours: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Colour of each face: the one at least two of its corners share, else its first corner's."""
    c = vertex_colours[faces]
    return np.where(c[:, 1] == c[:, 2], c[:, 1], c[:, 0])


def load_hm3d(glb: str | os.PathLike, txt: str | os.PathLike, preset: PresetArg = "mp3d", labels: LabelRules = None,
              up: str | None = None) -> LabelledMesh:
    """Load an HM3D semantic scene (see the module docstring); instance id = the object id of the text file."""
    up = up or "z"
    objects = parse_semantic_txt(txt)
    table = LabelTable(LabelMapper(preset, labels))
    colour_row: dict[int, int] = {}
    colour_id: dict[int, int] = {}
    names: dict[int, str] = {}
    for oid, code, name, _ in objects:
        if code in colour_row:
            continue
        colour_row[code] = table.add_name(name)
        colour_id[code] = oid
        names[oid] = name
    parts, colours = [], []
    for nm in iter_nodes(glb, up, textures=True):  # semantic colours may be baked in a texture
        parts.append((nm.vertices, nm.faces))
        colours.append(face_rgb(vertex_rgb(nm.geom), nm.faces))
    vertices, faces, _ = concatenate(parts)
    rgb = np.concatenate(colours) if colours else np.zeros(0, dtype=np.int64)
    keys = np.array(sorted(colour_row), dtype=np.int64)
    rows = np.array([colour_row[k] for k in keys], dtype=np.int64)
    ids = np.array([colour_id[k] for k in keys], dtype=np.int64)
    face_label = np.full(len(rgb), -1, dtype=np.int64)
    face_instance = np.full(len(rgb), -1, dtype=np.int64)
    found = np.zeros(len(rgb), dtype=bool)
    if len(keys):
        pos = np.clip(np.searchsorted(keys, rgb), 0, len(keys) - 1)
        found = keys[pos] == rgb
        face_label[found], face_instance[found] = rows[pos[found]], ids[pos[found]]
    missing = np.unique(rgb[~found])
    first = len(table.raw)
    for colour in missing:
        table.add(f"#{int(colour):06x}", None)
    face_label[~found] = first + np.searchsorted(missing, rgb[~found])
    return assemble(glb, "hm3d", [glb, txt], vertices, faces, face_label, face_instance, table, up,
                    instance_names=names, extra={"objects": len(objects), "unknown_colours": int(len(missing))})

