"""Where habitat expects a scene: the ``scene_id`` (and HM3D's ``scene_dataset_config``) an episode carries.

habitat-lab joins an episode's ``scene_id`` to ``dataset.scenes_dir`` (default ``data/scene_datasets``) and
hands ``scene_dataset_config`` to habitat-sim as is (``habitat/core/env.py``). Each published dataset has
its own convention, which is what its own episode files use:

- Matterport3D: ``mp3d/<scan>/<scan>.glb``;
- HM3D: ``hm3d/<split>/<NNNNN-scan>/<scan>.basis.glb`` (the textured mesh habitat renders, never the
  flat-coloured ``.semantic.glb``), with ``scene_dataset_config``
  ``data/scene_datasets/hm3d/hm3d_annotated_basis.scene_dataset_config.json`` (the config that attaches
  the semantic files);
- Gibson: ``gibson/<scan>.glb``.

The convention is chosen from the loaded form (``mp3d``, ``hm3d``, ``gibson``); the folder names come from
the input's layout where it has them (an ``hm3d*`` ancestor, a ``train``/``val``/``minival`` folder).
``scene_root`` overrides it all: ``scene_id`` is then the scene file's path relative to that folder.
Other forms keep ``<folder>/<file>`` (``<scene>/habitat/<file>`` for Replica).
"""
from __future__ import annotations

import os
from pathlib import Path, PurePath, PurePosixPath

from ..errors import SomgenError
from .replica import replica_scene_dir

#: habitat-lab's default ``scenes_dir`` (``DEFAULT_SCENE_PATH_PREFIX``).
SCENES_DIR = "data/scene_datasets"
#: The scene-dataset config that HM3D-Semantics ships at the root of ``hm3d/``.
HM3D_CONFIG = "hm3d_annotated_basis.scene_dataset_config.json"
HM3D_SPLITS = ("train", "val", "minival", "test", "example")
_SUFFIXES = (".semantic.glb", ".semantic.txt", ".basis.glb", "_semantic.ply", ".glb", ".house", ".scn", ".ply")


def scan_name(path: PurePath) -> str:
    """The scan a scene file belongs to (``X`` for ``X.basis.glb``, ``X_semantic.ply``, ``X.house``...)."""
    name = path.name
    for suffix in _SUFFIXES:
        if name.lower().endswith(suffix):
            return name[: -len(suffix)]
    return path.stem


def _hm3d_root(p: Path) -> Path | None:
    return next((a for a in p.parents if a.name.lower().startswith("hm3d")), None)


def _hm3d(p: Path) -> tuple[str, str]:
    scan, folder = scan_name(p), p.parent
    basis = folder / f"{scan}.basis.glb"
    root = _hm3d_root(p)
    if root is not None:
        rel = PurePosixPath(root.name, basis.relative_to(root).as_posix())
        configs = sorted(c for a in [folder, *folder.parents] if a == root or root in a.parents
                         for c in a.glob("*annotated*.scene_dataset_config.json"))
        config = configs[0].relative_to(root.parent).as_posix() if configs else f"{root.name}/{HM3D_CONFIG}"
    else:
        split = folder.parent.name if folder.parent.name in HM3D_SPLITS else None
        rel = PurePosixPath("hm3d", *([split] if split else []), folder.name, basis.name)
        config = f"hm3d/{HM3D_CONFIG}"
    return rel.as_posix(), f"{SCENES_DIR}/{config}"


def habitat_scene(path: str | os.PathLike, form: str | None = None,
                  scene_root: str | os.PathLike | None = None) -> tuple[str, str | None]:
    """``(scene_id, scene_dataset_config or None)`` of a scene file loaded as ``form`` (module docstring)."""
    p = Path(path).resolve()
    if scene_root is not None:
        root = Path(scene_root).resolve()
        target = p.with_name(f"{scan_name(p)}.basis.glb") if form == "hm3d" else p
        try:
            rel = target.relative_to(root).as_posix()
        except ValueError:
            raise SomgenError(path, f"is not inside the scene root {scene_root}", "give a scene under `scene_root`", ("scene_root",)) from None
        config = None
        if form == "hm3d":
            found = [c for a in [p.parent, *p.parents] if a == root or root in a.parents
                     for c in sorted(a.glob("*annotated*.scene_dataset_config.json"))]
            config = os.path.join(os.fspath(scene_root), found[0].relative_to(root).as_posix()) if found else None
        return rel, config
    scan = scan_name(p)
    if form == "mp3d":
        return f"mp3d/{scan}/{scan}.glb", None
    if form == "gibson":
        return f"gibson/{scan}.glb", None
    if form == "hm3d":
        return _hm3d(p)
    replica = replica_scene_dir(p)
    if replica is not None:
        return p.relative_to(replica.parent).as_posix(), None
    return f"{p.parent.name}/{p.name}", None
