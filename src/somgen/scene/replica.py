"""Replica scenes as exported for Habitat: ``habitat/mesh_semantic.ply`` + ``habitat/info_semantic.json``.

The PLY is a quad mesh with a per-face ``object_id`` (triangulated with its labels by
:func:`~somgen.scene.mp3d.read_ply`). ``info_semantic.json`` holds ``classes: [{id, name}]`` and
``objects: [{id, class_id, class_name?, ...}]`` (habitat-sim's ReplicaSemanticScene), or only
``id_to_label`` (object id -> class id). A face's class follows object id -> class id -> class name ->
the label mapper; an object the JSON does not list, or whose class it does not name, is the unknown
label ``object <id>``. Replica is Z-up (its Habitat stage config sets ``up = [0, 0, 1]``).
"""
from __future__ import annotations

import json
import os
from pathlib import Path
from typing import TYPE_CHECKING


from ..errors import SomgenError
from .assemble import require_file
from .mesh import LabelledMesh
from .mp3d import object_id_mesh

if TYPE_CHECKING:
    from ..labels import LabelRules, PresetArg

INFO_NAME = "info_semantic.json"
PLY_NAME = "mesh_semantic.ply"
_TODO = 'give Replica\'s habitat/info_semantic.json ({"classes": [{"id", "name"}], "objects": [{"id", "class_id"}]})'


def is_replica_mesh(path: Path) -> bool:
    """Whether ``path`` is named like a Replica semantic mesh, ``mesh*_semantic.ply``."""
    name = path.name.lower()
    return name.startswith("mesh") and name.endswith("_semantic.ply")


def replica_scene_dir(path: Path) -> Path | None:
    """The scene folder of ``<scene>/habitat/mesh*_semantic.ply`` (every Replica scene's files have the
    same names, so the folder names the scene), else None."""
    return path.parent.parent if is_replica_mesh(path) and path.parent.name == "habitat" else None


def info_beside(ply: Path) -> Path | None:
    """The ``info_*semantic.json`` that goes with a Replica semantic PLY, if it lies beside it:
    ``mesh_semantic.ply`` -> ``info_semantic.json``, ``mesh_preseg_semantic.ply`` -> ``info_preseg_semantic.json``."""
    if not is_replica_mesh(ply):
        return None
    info = ply.with_name("info" + ply.name[len("mesh"):-len(".ply")] + ".json")
    return info if info.is_file() else None


def parse_info_semantic(path: str | os.PathLike) -> dict[int, str]:
    """Object id -> class name from a Replica ``info_semantic.json`` (objects without a class are left out)."""
    p = require_file(path, "Replica info_semantic.json")
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise SomgenError(p, f"not readable JSON ({exc.__class__.__name__})", _TODO) from None
    if not isinstance(data, dict) or not isinstance(data.get("objects", data.get("id_to_label")), list):
        raise SomgenError(p, "has no 'objects' (or 'id_to_label') list", _TODO)
    try:
        classes = {int(c["id"]): str(c["name"]) for c in data.get("classes", [])}
        out: dict[int, str] = {}
        if "objects" in data:
            for obj in data["objects"]:
                name = obj.get("class_name") or classes.get(int(obj.get("class_id", -1)))
                if name:
                    out[int(obj["id"])] = str(name)
        else:
            for oid, cid in enumerate(data["id_to_label"]):
                if int(cid) in classes:
                    out[oid] = classes[int(cid)]
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise SomgenError(p, f"malformed classes or objects ({exc.__class__.__name__}: {exc})", _TODO) from None
    return out


def load_replica(ply: str | os.PathLike, info: str | os.PathLike, preset: PresetArg = "mp3d", labels: LabelRules = None,
                 up: str | None = None) -> LabelledMesh:
    """Load a Replica semantic scene (see the module docstring); instance id = the PLY's object id."""
    up = up or "z"
    return object_id_mesh(ply, info, "replica", parse_info_semantic(info), "object {}", preset, labels, up,
                          "give Replica's habitat/mesh_semantic.ply, not the textured mesh.ply")
