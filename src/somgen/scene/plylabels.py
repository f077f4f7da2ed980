"""PLY meshes with a per-face integer label property.

The label is the first scalar face property among :data:`LABEL_PROPS`. Its values mean:

- the names of a *label table* in the header when there is one: lines
  ``comment label <value> <name...>`` or ``obj_info label <value> <name...>`` (``category`` or
  ``class`` may stand for ``label``); the name goes through the :class:`~somgen.labels.LabelMapper`,
  and a value missing from the table is an unknown label ``label <value>``;
- otherwise mpcat40 indices (0 void ... 41 unlabeled), mapped to the preset's class of that name
  (or through the mapper for presets without mpcat40 names); values outside 0..41 are unknown.

Instances come from the first face property among :data:`INSTANCE_PROPS` when present, else one
instance per label value. PLY files are read Z-up unless ``up`` says otherwise.
"""
from __future__ import annotations

import os
import re
from functools import lru_cache
from importlib import resources

import numpy as np

from ..labels import LabelMapper, LabelRules, PresetArg
from .assemble import LabelTable, assemble, to_world
from .mesh import LabelledMesh
from .mp3d import face_property, read_ply

LABEL_PROPS = ("label", "category", "class", "label_id", "category_id", "class_id")
INSTANCE_PROPS = ("instance", "instance_id", "object_id", "objectId")
_TABLE_LINE = re.compile(r"^(?:label|category|class)\s+(-?\d+)\s+(.+)$", re.IGNORECASE)


@lru_cache(maxsize=1)
def mpcat40_names() -> tuple[str, ...]:
    """mpcat40 class names by index, from the bundled ``mpcat40.tsv``."""
    text = resources.files("somgen").joinpath("data/labels/mpcat40.tsv").read_text(encoding="utf-8")
    rows = [line.split("\t") for line in text.splitlines()[1:] if line.strip()]
    return tuple(r[1] for r in sorted(rows, key=lambda r: int(r[0])))


def label_table(comments: list[str]) -> dict[int, str]:
    """Value -> name from ``label <value> <name>`` header lines (empty if there are none)."""
    out = {}
    for text in comments:
        m = _TABLE_LINE.match(text.strip())
        if m:
            out[int(m.group(1))] = m.group(2).strip()
    return out


def has_label_property(face: dict[str, np.ndarray]) -> bool:
    """True when the PLY's face element carries one of :data:`LABEL_PROPS`."""
    return face_property(face, LABEL_PROPS)[0] is not None


def load_ply_labels(path: str | os.PathLike, preset: PresetArg = "mp3d", labels: LabelRules = None,
                    up: str | None = None) -> LabelledMesh:
    """Load a PLY with a per-face label property (see the module docstring)."""
    up = up or "z"
    vertices, faces, face, comments = read_ply(path)
    prop, values = face_property(face, LABEL_PROPS)
    if values is None:
        values = np.zeros(len(faces), dtype=np.int64)
    _, inst = face_property(face, INSTANCE_PROPS)
    names = label_table(comments)
    table = LabelTable(LabelMapper(preset, labels))
    uniq, face_label = np.unique(values, return_inverse=True)
    cat = mpcat40_names()
    for v in uniq:
        v = int(v)
        if names:
            if v in names:
                table.add_name(names[v])
            else:
                table.add(f"label {v}", None)
        elif 0 <= v < len(cat):
            table.add_mpcat40(cat[v], cat[v])
        else:
            table.add(f"label {v}", None)
    instance = inst if inst is not None else face_label
    inst_names = {} if inst is not None else {k: table.raw[k] for k in range(len(uniq))}
    return assemble(path, "ply-labels", [path], to_world(vertices, up), faces, face_label.reshape(-1), instance,
                    table, up, instance_names=inst_names,
                    extra={"label_property": prop, "label_table": bool(names)})
