"""``load_scene``: read any supported scene into a :class:`LabelledMesh`, detecting its form from the files.

Detection (first rule that applies; ``semantics=`` names the semantic file and decides alone; the rules
for a file alone are the registry :data:`somgen.scene.formats.FORMATS`, tried in order):

- ``semantics`` ``*.scn`` -> Gibson (semantic PLY: ``path`` if a ``.ply``, else ``<scan>_semantic.ply`` beside it);
  ``*.txt`` -> HM3D (geometry: ``path``'s ``<scene>.semantic.glb`` if present, else ``path``);
  ``*.house`` -> Matterport3D (semantic PLY: ``path`` if a ``.ply``, else ``<scan>_semantic.ply`` beside it);
  ``*.ply`` -> Matterport3D when a ``<scan>.house`` lies beside it or ``path``, else a per-face label PLY;
  ``*.json`` -> Replica (semantic PLY: ``path`` if a ``.ply``, else ``mesh_semantic.ply`` beside it).
- ``path`` is a folder: a Replica scene (``habitat/mesh_semantic.ply`` + ``info_semantic.json``), else its one scene, looked for as ``*.semantic.glb``, ``*_semantic.ply``, ``*.house``,
  then a single ``.glb/.gltf/.obj/.ply``.
- ``*.semantic.glb`` or ``*.semantic.txt`` -> HM3D with its partner file; ``<scene>.basis.glb`` (what habitat
  loads) -> HM3D with the ``.semantic.glb`` and ``.semantic.txt`` beside it.
- ``*.scn``, or ``<scan>_semantic.ply`` / ``<scan>.glb`` with ``<scan>.scn`` beside it -> Gibson (habitat's layout).
- ``mesh*_semantic.ply`` with ``info*_semantic.json`` beside it -> Replica.
- ``*.house`` or ``*_semantic.ply`` -> Matterport3D with its partner file.
- ``<scan>.glb`` with ``<scan>_semantic.ply`` beside it -> Matterport3D (needs ``<scan>.house``);
  with ``<scan>.semantic.glb`` + ``<scan>.semantic.txt`` beside it -> HM3D.
- a ``.ply`` with a per-face label property -> per-face label PLY; with an object id property and
  a ``<scan>.house`` beside it -> Matterport3D.
- anything else (``.glb/.gltf/.obj/.ply``) -> named nodes.

A ``<scene>.levels.json`` beside the scene (``{"levels": [{"index", "floor_y", "top_y", "name"}]}``, world
metres; written by the Sweet Home 3D importer) replaces the levels of any form.
"""
from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import SomgenError, SomgenFileNotFoundError
from .assemble import require_file
from .mesh import LabelledMesh, Level
from .replica import INFO_NAME, PLY_NAME as REPLICA_PLY, replica_scene_dir

if TYPE_CHECKING:
    from ..labels import LabelRules, PresetArg

UP_AXES = ("y", "z")
MAX_COORD = 1e5  # metres: a scene beyond 100 km of its origin is damaged or not in metres


def _lower(p: Path) -> str:
    return p.name.lower()


def scene_base(p: Path) -> str:
    """Scene name of a file: without ``.semantic.glb``, ``.semantic.txt``, ``_semantic.ply`` or the extension;
    for Replica's ``<scene>/habitat/mesh*_semantic.ply``, the scene folder's name."""
    name = p.name
    replica = replica_scene_dir(p)
    if replica is not None:
        return replica.name or "replica"
    for suffix in (".semantic.glb", ".semantic.txt", "_semantic.ply", ".basis.glb"):
        if name.lower().endswith(suffix):
            return name[: -len(suffix)]
    return p.stem


def _from_folder(folder: Path) -> Path:
    if (folder / "habitat" / REPLICA_PLY).is_file():  # a Replica scene folder
        folder = folder / "habitat"
    if (folder / REPLICA_PLY).is_file() and (folder / INFO_NAME).is_file():
        return folder / REPLICA_PLY
    for pattern in ("*.semantic.glb", "*.scn", "*_semantic.ply", "*.house", "*.glb", "*.gltf", "*.obj", "*.ply"):
        found = sorted(folder.glob(pattern))
        if len(found) == 1:
            return found[0]
        if len(found) > 1:
            raise SomgenError(folder, f"holds several scenes ({', '.join(f.name for f in found[:4])})",
                              "give the scene file itself")
    raise SomgenError(folder, "no scene file in this folder (.glb, .gltf, .obj, .ply, .house)", "give the scene file")


def _mp3d(ply: Path, house: Path | None, preset, labels, up, glb: Path | None = None) -> LabelledMesh:
    from .mp3d import load_mp3d

    if house is None or not house.is_file():
        name = house if house is not None else ply.with_name(scene_base(ply) + ".house")
        raise SomgenError(ply, f"a Matterport3D semantic PLY needs its .house file ({Path(name).name} not found)",
                          "put <scan>.house beside it or pass semantics=<scan>.house", ("semantics",))
    require_file(ply, "semantic PLY")
    return load_mp3d(ply, house, preset, labels, up, glb=glb)


def _hm3d(glb: Path, txt: Path, preset, labels, up) -> LabelledMesh:
    from .hm3d import load_hm3d

    require_file(glb, "HM3D semantic.glb")
    require_file(txt, "HM3D semantic.txt")
    return load_hm3d(glb, txt, preset, labels, up)


def _gibson(ply: Path, scn: Path, preset, labels, up) -> LabelledMesh:
    from .gibson import load_gibson

    require_file(ply, "Gibson semantic PLY")
    require_file(scn, "Gibson .scn file")
    return load_gibson(ply, scn, preset, labels, up)


def _replica(ply: Path, info: Path, preset, labels, up) -> LabelledMesh:
    from .replica import load_replica

    require_file(ply, "Replica semantic PLY")
    return load_replica(ply, info, preset, labels, up)


def _dispatch(p: Path, semantics: Path | None, preset, labels, up, named: dict | None = None) -> LabelledMesh:
    from .plylabels import load_ply_labels

    base = scene_base(p)
    if semantics is not None:
        s = require_file(semantics, "semantic file")
        sl = _lower(s)
        if sl.endswith(".scn"):
            ply = p if _lower(p).endswith(".ply") else p.with_name(scene_base(s) + "_semantic.ply")
            return _gibson(ply, s, preset, labels, up)
        if sl.endswith(".txt"):
            glb = p.with_name(base + ".semantic.glb")
            return _hm3d(glb if glb.is_file() else p, s, preset, labels, up)
        if sl.endswith(".house"):
            ply = p if _lower(p).endswith(".ply") else p.with_name(base + "_semantic.ply")
            return _mp3d(ply, s, preset, labels, up, glb=p if _lower(p).endswith(".glb") else None)
        if sl.endswith(".json"):
            ply = p if _lower(p).endswith(".ply") else s.with_name(REPLICA_PLY)
            return _replica(ply, s, preset, labels, up)
        if sl.endswith(".ply"):
            for house in (s.with_name(scene_base(s) + ".house"), p.with_name(base + ".house")):
                if house.is_file():
                    return _mp3d(s, house, preset, labels, up, glb=p if p != s else None)
            return load_ply_labels(s, preset, labels, up)
        raise SomgenError(s, "unknown kind of semantic file",
                          "give a .house, a _semantic.ply, a .semantic.txt or Replica's info_semantic.json")
    from .formats import detect_format

    return detect_format(p).load(p, preset, labels, up, **(named or {}))


def read_levels_json(path: str | os.PathLike) -> list[Level]:
    """Levels of a ``.levels.json`` sidecar (world frame, metres)."""
    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
        levels = [Level(index=int(item.get("index", k)), floor_y=float(item["floor_y"]),
                        top_y=None if item.get("top_y") is None else float(item["top_y"]),
                        label=str(item.get("name", item.get("label", ""))))
                  for k, item in enumerate(data["levels"])]
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        raise SomgenError(p, f"cannot read levels ({exc.__class__.__name__}: {exc})".replace("\n", " "),
                          'write {"levels": [{"index": 0, "floor_y": 0.0, "top_y": 2.5, "name": "..."}]}') from None
    if any(not math.isfinite(lv.floor_y) for lv in levels):
        raise SomgenError(p, "a level has a non-finite floor_y", "give floor heights in metres")
    return levels


def levels_sidecar(path: Path) -> Path | None:
    """``<scene>.levels.json`` beside a scene file, if it exists."""
    candidate = path.with_name(scene_base(path) + ".levels.json")
    return candidate if candidate.is_file() else None


def load_scene(path: str | os.PathLike, semantics: str | os.PathLike | None = None, preset: PresetArg = "mp3d",
               labels: LabelRules = None, up: str | None = None, exclude: str | Iterable[str] | None = None,
               keep_non_physical: bool = False) -> LabelledMesh:
    """Load a scene in any supported form (see the module docstring and docs/scenes.md).

    Args:
        path: the scene file (or a folder holding one scene).
        semantics: the semantic file, when it cannot be found from ``path`` (a ``.house``, a
            ``_semantic.ply`` / label PLY, an HM3D ``.semantic.txt`` or Replica's ``info_semantic.json``).
        preset: class preset (name, file or :class:`~somgen.presets.Preset`) the face classes refer to.
        labels: user ``pattern -> class`` rules (a file path or a list of pairs) that win over everything.
        up: ``"y"`` or ``"z"``: the file's up axis, overriding the form's default.
        exclude, keep_non_physical: named-node scenes only: node name patterns to drop, and whether
            IFC spaces/openings/annotations are kept (see :mod:`somgen.scene.gltf`).

    Returns a :class:`LabelledMesh` in the world frame (+Y up) whose ``report`` holds ``form``,
    ``files``, ``faces``, ``unknown_labels`` (raw label -> faces) and ``face_counts``.
    """
    if up is not None and up not in UP_AXES:
        raise SomgenError(None, f"unknown up axis {up!r}", "use up='y' or up='z'", ("up",))
    p = Path(path)
    if not p.exists():
        raise SomgenFileNotFoundError(p, "no such scene file", "check the path")
    if p.is_dir():
        p = _from_folder(p)
    named = {"exclude": exclude, "keep_non_physical": keep_non_physical}
    mesh = _dispatch(p, Path(semantics) if semantics is not None else None, preset, labels, up, named)
    if len(mesh.vertices) and not (np.abs(mesh.vertices) <= MAX_COORD).all():  # NaN and inf fail too
        raise SomgenError(p, f"vertex coordinates are not finite numbers within {MAX_COORD:g} m",
                          "fix the scene file (damaged, or not in metres?)")
    sidecar = levels_sidecar(p)
    if sidecar is not None:
        mesh.levels = read_levels_json(sidecar)
        mesh.report["files"].append(os.fspath(sidecar))
        mesh.report["levels_source"] = "levels.json"
    mesh.report.setdefault("levels_source", None)
    mesh.report["levels"] = len(mesh.levels)
    return mesh
