"""The registry of scene formats that :func:`somgen.scene.load.load_scene` detects from a file alone.

Each format is a ``detect(path) -> bool`` (cheap: names, partner files beside it, a PLY header) and a
``load(path, preset, labels, up, **options) -> LabelledMesh`` (``options``: ``exclude`` and
``keep_non_physical``, which only named-node scenes use). :data:`FORMATS` is tried in order and the first
format whose ``detect`` is true loads the scene (the style of trimesh's ``mesh_loaders``); ``named``
(labels from node names, any ``.glb/.gltf/.obj/.ply``) is the fallback. ``semantics=`` (a semantic file
given by the user) bypasses detection and decides the form alone (see ``load._dispatch``).

Adding a format: one module with ``detect`` and ``load`` and one line in :data:`FORMATS` (docs/scenes.md).
"""
from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .mesh import LabelledMesh

if TYPE_CHECKING:
    from ..labels import LabelRules, PresetArg


@dataclass(frozen=True)
class SceneFormat:
    """A scene format: its name, how to recognise a file of it and how to load one."""

    name: str
    detect: Callable[[Path], bool]
    load: Callable[..., LabelledMesh]


def _base(p: Path) -> str:
    from .load import scene_base

    return scene_base(p)


def _name(p: Path) -> str:
    return p.name.lower()


@functools.lru_cache(maxsize=8)
def _ply_face(path: str, mtime_ns: int):
    from .mp3d import read_ply

    return read_ply(Path(path))[2]


def ply_face(p: Path):
    """The face element of a PLY (read once per file version, shared by the detectors)."""
    return _ply_face(str(p), p.stat().st_mtime_ns)


# ---------------------------------------------------------------------------------------------- HM3D
def hm3d_detect(p: Path) -> bool:
    """``<scan>.semantic.glb`` / ``.semantic.txt``, or ``<scan>.glb`` with both beside it (and no MP3D PLY)."""
    name, base = _name(p), _base(p)
    if name.endswith((".semantic.glb", ".semantic.txt", ".basis.glb")):  # .basis.glb: what habitat configs name
        return True
    return (name.endswith(".glb") and not p.with_name(base + "_semantic.ply").is_file()
            and p.with_name(base + ".semantic.glb").is_file() and p.with_name(base + ".semantic.txt").is_file())


def hm3d_load(p: Path, preset: PresetArg, labels: LabelRules, up: str | None, **options: Any) -> LabelledMesh:
    from .load import _hm3d

    base = _base(p)
    if _name(p).endswith(".semantic.txt"):
        return _hm3d(p.with_name(base + ".semantic.glb"), p, preset, labels, up)
    glb = p if _name(p).endswith(".semantic.glb") else p.with_name(base + ".semantic.glb")
    return _hm3d(glb, p.with_name(base + ".semantic.txt"), preset, labels, up)


# ---------------------------------------------------------------------------------------------- Gibson
def gibson_detect(p: Path) -> bool:
    """``<scan>.scn``, or ``<scan>_semantic.ply`` / ``<scan>.glb`` with ``<scan>.scn`` beside it."""
    name = _name(p)
    return name.endswith(".scn") or (name.endswith(("_semantic.ply", ".glb"))
                                     and p.with_name(_base(p) + ".scn").is_file())


def gibson_load(p: Path, preset: PresetArg, labels: LabelRules, up: str | None, **options: Any) -> LabelledMesh:
    from .load import _gibson

    base = _base(p)
    return _gibson(p.with_name(base + "_semantic.ply"), p.with_name(base + ".scn"), preset, labels, up)


# ---------------------------------------------------------------------------------------------- Replica
def replica_detect(p: Path) -> bool:
    """``mesh*_semantic.ply`` with ``info*_semantic.json`` beside it."""
    from .replica import info_beside

    return _name(p).endswith("_semantic.ply") and info_beside(p) is not None


def replica_load(p: Path, preset: PresetArg, labels: LabelRules, up: str | None, **options: Any) -> LabelledMesh:
    from .load import _replica
    from .replica import info_beside

    info = info_beside(p)
    assert info is not None
    return _replica(p, info, preset, labels, up)


# ---------------------------------------------------------------------------------------------- PLY labels
def ply_labels_detect(p: Path) -> bool:
    """A ``.ply`` (not ``_semantic.ply``) whose faces carry a label property."""
    from .plylabels import has_label_property

    name = _name(p)
    return name.endswith(".ply") and not name.endswith("_semantic.ply") and has_label_property(ply_face(p))


def ply_labels_load(p: Path, preset: PresetArg, labels: LabelRules, up: str | None, **options: Any) -> LabelledMesh:
    from .plylabels import load_ply_labels

    return load_ply_labels(p, preset, labels, up)


# ---------------------------------------------------------------------------------------------- Matterport3D
def mp3d_detect(p: Path) -> bool:
    """``.house``, ``_semantic.ply``, ``<scan>.glb`` with ``<scan>_semantic.ply`` beside it, or a ``.ply`` with
    object ids and ``<scan>.house`` beside it."""
    from .mp3d import CATEGORY_PROP, OBJECT_PROPS, SEGMENT_PROPS, face_property

    name, base = _name(p), _base(p)
    if name.endswith((".house", "_semantic.ply")):
        return True
    if name.endswith(".glb"):
        return p.with_name(base + "_semantic.ply").is_file()
    if name.endswith(".ply") and p.with_name(base + ".house").is_file():
        return face_property(ply_face(p), OBJECT_PROPS + SEGMENT_PROPS + (CATEGORY_PROP,))[0] is not None
    return False


def mp3d_load(p: Path, preset: PresetArg, labels: LabelRules, up: str | None, **options: Any) -> LabelledMesh:
    from .load import _mp3d

    name, base = _name(p), _base(p)
    if name.endswith(".house"):
        ply = p.with_name(base + "_semantic.ply")
        glb = p.with_name(base + ".glb")
        return _mp3d(ply if ply.is_file() else p.with_name(base + ".ply"), p, preset, labels, up,
                     glb=glb if glb.is_file() else None)
    if name.endswith(".glb"):
        return _mp3d(p.with_name(base + "_semantic.ply"), p.with_name(base + ".house"), preset, labels, up, glb=p)
    return _mp3d(p, p.with_name(base + ".house"), preset, labels, up)


# ---------------------------------------------------------------------------------------------- named nodes
def named_detect(p: Path) -> bool:
    """Any other file: labels from node/object names (the fallback)."""
    return True


def named_load(p: Path, preset: PresetArg, labels: LabelRules, up: str | None, **options: Any) -> LabelledMesh:
    from .gltf import load_named

    return load_named(p, preset, labels, up, **options)


#: The formats in detection order (the first whose ``detect`` is true loads the file).
FORMATS: dict[str, SceneFormat] = {
    "hm3d": SceneFormat("hm3d", hm3d_detect, hm3d_load),
    "gibson": SceneFormat("gibson", gibson_detect, gibson_load),
    "replica": SceneFormat("replica", replica_detect, replica_load),
    "ply-labels": SceneFormat("ply-labels", ply_labels_detect, ply_labels_load),
    "mp3d": SceneFormat("mp3d", mp3d_detect, mp3d_load),
    "named": SceneFormat("named", named_detect, named_load),
}


def detect_format(p: Path) -> SceneFormat:
    """The first registered format that recognises ``p``."""
    return next(fmt for fmt in FORMATS.values() if fmt.detect(p))
