"""Plumbing shared by the scene loaders: frames, label tables and the final :class:`LabelledMesh`.

Every loader reduces its source to the same three things: triangles in the world frame, a per-face
index into a *label table* (one row per raw source label: node name, MP3D category, HM3D object name,
PLY label value) and a per-face instance id. :func:`assemble` turns the table into preset classes,
counts the faces whose label nothing could map, and refuses a scene where no label maps at all.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import SomgenError
from ..labels import LabelMapper
from ..untrusted import regular_file
from .mesh import LabelledMesh, Level, z_up_to_y_up

#: What :func:`assemble` says was looked for when a scene has no usable label.
LOOKED_FOR = ("no semantic labels found (looked for: named nodes/meshes/materials, <scan>_semantic.ply + .house, "
              ".semantic.glb + .semantic.txt, mesh_semantic.ply + info_semantic.json, per-face label property)")
NO_LABELS_TODO = "pass `semantics` or `labels`"
#: The parameters :data:`NO_LABELS_TODO` names.
NO_LABELS_PARAMS = ("semantics", "labels")
#: Raw label recorded for faces that carry no label at all (no object, unknown colour...).
NO_LABEL = "(no label)"


def to_world(vertices: np.ndarray, up: str) -> np.ndarray:
    """File coordinates -> world frame (+Y up): identity for ``up="y"``, ``(x, y, z) -> (x, z, -y)`` for ``"z"``."""
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    if up == "y":
        return v
    if up == "z":
        return z_up_to_y_up(v)
    raise SomgenError(None, f"unknown up axis {up!r}", "use up='y' or up='z'", ("up",))


def require_file(path: str | os.PathLike, what: str = "scene file") -> Path:
    """``path`` as a Path, or a SomgenError naming it when it is not a regular file (FIFOs and devices too)."""
    return regular_file(path, what, "check the path")


@dataclass
class LabelTable:
    """Raw labels of a source and the preset class each maps to (``known`` False: nothing matched)."""

    mapper: LabelMapper
    raw: list[str] = field(default_factory=list)
    cls: list[int] = field(default_factory=list)
    known: list[bool] = field(default_factory=list)

    def add(self, raw: str, idx: int | None) -> int:
        """Append a row for ``raw`` mapped to class ``idx`` (None: unknown); returns the row."""
        self.raw.append(raw)
        self.known.append(idx is not None)
        self.cls.append(self.mapper.preset.unknown_index if idx is None else int(idx))
        return len(self.raw) - 1

    def add_name(self, raw: str) -> int:
        """Append a row for a free-text name, mapped through the LabelMapper."""
        return self.add(raw, self.mapper.resolve(raw) if raw else None)

    def add_mpcat40(self, raw: str, mpcat40: str) -> int:
        """Append a row for a source category that already names its mpcat40 class.

        The user's rules see the raw name first; then the mpcat40 name if the preset has that class
        (``mp3d`` has all of them); then the raw name and the mpcat40 name through the mapper.
        """
        return self.add(raw or mpcat40, resolve_mpcat40(self.mapper, raw, mpcat40))


def resolve_mpcat40(mapper: LabelMapper, raw: str, mpcat40: str) -> int | None:
    """Class of a label given with its mpcat40 class (see :meth:`LabelTable.add_mpcat40`)."""
    idx: int | None
    for pattern, idx in mapper.rules:
        if raw and pattern.search(raw):
            return idx
    idx = mapper.preset.get(mpcat40)
    if idx is not None:
        return idx
    for text in (raw, mpcat40.replace("_", " ")):
        if text:
            idx = mapper.resolve(text)
            if idx is not None:
                return idx
    return None


def object_labels(table: LabelTable, ids: np.ndarray, names: dict[int, str],
                  unknown: str | None) -> tuple[np.ndarray, np.ndarray]:
    """Per-face label rows and instances of faces that carry object ids (Replica, Gibson semantic PLYs).

    An id in ``names`` gets a row for its name; another id a row for the unknown label ``unknown.format(id)``,
    or, when ``unknown`` is None, no label and no instance (``-1``). Rows are added in increasing id order.
    """
    uniq, inverse = np.unique(ids, return_inverse=True)
    rows = np.full(len(uniq), -1, dtype=np.int64)
    for k, oid in enumerate(uniq.tolist()):
        if oid in names:
            rows[k] = table.add_name(names[oid])
        elif unknown is not None:
            rows[k] = table.add(unknown.format(oid), None)
    face_label = rows[inverse.reshape(-1)]
    return face_label, (ids if unknown is not None else np.where(face_label >= 0, ids, -1))


def _distinct(ids: np.ndarray) -> int:
    """The number of distinct non-negative ids: marked in a table when they are small (as instance ids are;
    ``np.bincount`` would copy them to 64 bits first), else ``np.unique``."""
    ids = ids[ids >= 0] if len(ids) and int(ids.min()) < 0 else ids
    if not len(ids):
        return 0
    top = int(ids.max())
    if top >= 4 * len(ids) + 1024:
        return int(len(np.unique(ids)))
    seen = np.zeros(top + 1, dtype=bool)
    seen[ids] = True
    return int(np.count_nonzero(seen))


def assemble(path: str | os.PathLike, form: str, files: list, vertices: np.ndarray, faces: np.ndarray,
             face_label: np.ndarray, face_instance: np.ndarray, table: LabelTable, up: str,
             instance_names: dict[int, str] | None = None, levels: list[Level] | None = None,
             extra: dict | None = None) -> LabelledMesh:
    """Build the :class:`LabelledMesh` of a loaded scene and its report.

    ``face_label`` indexes ``table`` (-1: no label). The report lists the form, files, face count,
    ``unknown_labels`` (raw label -> number of faces whose label mapped to no class) and
    ``face_counts`` (class name -> faces). Raises SomgenError when the scene has no triangles or
    when no face carries a label that maps to a class.
    """
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if len(faces) == 0:
        raise SomgenError(path, "the scene has no triangles", "check that the file holds a triangle mesh")
    face_label = np.asarray(face_label, dtype=np.int64)
    n_rows = len(table.raw)
    cls = np.append(np.asarray(table.cls, dtype=np.int32), table.mapper.preset.unknown_index).astype(np.int32)
    known = np.append(np.asarray(table.known, dtype=bool), False)
    row = np.where((face_label >= 0) & (face_label < n_rows), face_label, n_rows)
    face_known = known[row]
    if not face_known.any():
        raise SomgenError(path, LOOKED_FOR, NO_LABELS_TODO, NO_LABELS_PARAMS)
    per_row = np.bincount(row[~face_known], minlength=n_rows + 1)
    raw = [*table.raw, NO_LABEL]
    unknown: dict[str, int] = {}
    for r in np.flatnonzero(per_row):
        unknown[raw[r]] = unknown.get(raw[r], 0) + int(per_row[r])
    mesh = LabelledMesh(vertices=vertices, faces=faces, face_class=cls[row], face_instance=face_instance,
                        preset=table.mapper.preset, levels=list(levels or []), instance_names=dict(instance_names or {}))
    mesh.report = {
        "path": os.fspath(path), "form": form, "files": [os.fspath(f) for f in files], "up": up,
        "faces": int(len(faces)), "vertices": int(len(mesh.vertices)),
        "instances": _distinct(mesh.face_instance),
        "unknown_labels": dict(sorted(unknown.items(), key=lambda kv: (-kv[1], kv[0]))),
        "face_counts": mesh.face_counts(), **(extra or {}),
    }
    return mesh
