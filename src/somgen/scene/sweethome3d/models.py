"""Find, load (once per import) and place the OBJ models of Sweet Home 3D pieces.

Placement follows Sweet Home 3D's own 3D view (``HomePieceOfFurniture3D``): the model is turned by
``modelRotation``, its bounding box is centred and scaled into ``width x height x depth`` (x negated
when ``modelMirrored``), turned by ``roll``, ``pitch`` and ``angle`` (about the vertical), and its box
centre is put at plan ``(x, y)`` and ``level elevation + elevation + height_in_plan / 2``.
Sweet Home 3D's 3D frame already is ``(plan x, up, plan y)``, so no axis swap is needed; only
centimetres become metres.
"""
from __future__ import annotations

import functools
import io
import logging
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import trimesh

from ...errors import SomgenError
from ...untrusted import confined, read_zip_member
from ...validate import max_memory
from .obj import GREY, ModelPart, read_obj, sibling_reader
from .parse import Sh3dHome, Sh3dPiece

log = logging.getLogger("somgen")

#: Group-name prefixes of the moving parts of doors and windows (leaves, sashes, panes, handles).
OPENING_PREFIXES = ("sweethome3d_opening_on", "sweethome3d_window_pane_on")


def unit_box_parts() -> list[ModelPart]:
    """A unit cube as a one-part model: the stand-in for a missing model (it fills the piece's box)."""
    box = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    return [ModelPart("box", np.asarray(box.vertices, float), np.asarray(box.faces, np.int64),
                      np.array(GREY, np.uint8))]


def _parts_from_trimesh(loaded) -> list[ModelPart]:
    """Parts of a non-OBJ model read by trimesh (one per geometry)."""
    geoms = loaded.geometry.items() if isinstance(loaded, trimesh.Scene) else [("mesh", loaded)]
    return [ModelPart(str(name), np.asarray(g.vertices, np.float64), np.asarray(g.faces, np.int64), np.array(GREY, np.uint8))
            for name, g in geoms if isinstance(g, trimesh.Trimesh) and len(g.faces)]


#: Models read from files, shared by the imports of one process: (path, mtime, size) -> parts.
_FILE_CACHE: dict[tuple[str, int, int], list[ModelPart] | None] = {}
_FILE_CACHE_MAX = 1024


def clear_model_cache() -> None:
    """Forget the models read by earlier imports (e.g. to time a cold import)."""
    _FILE_CACHE.clear()


class ModelLibrary:
    """Resolves a piece's ``model`` attribute and caches each parsed model by its path.

    Models inside a ``.sh3d`` are cached for this import; model files also for later imports in the
    same process (keyed by path, modification time and size, so an edited file is read again).
    """

    def __init__(self, home: Sh3dHome, resources: Path | None = None) -> None:
        self.home = home
        self.folders = [Path(resources)] if resources is not None else []
        base = home.source.parent
        self.folders += [base, base.parent / "resources"]
        self._archive = zipfile.ZipFile(home.archive) if home.archive is not None else None
        self._names = set(self._archive.namelist()) if self._archive is not None else set()
        self._cache: dict[str, list[ModelPart] | None] = {}

    def close(self) -> None:
        if self._archive is not None:
            self._archive.close()

    def _reader(self, model: str) -> Callable[[str], bytes | None] | None:
        """A function reading paths relative to where ``model`` was found, or None if it is nowhere.

        Paths stay inside the archive or the folder the model was found in (symlinks resolved first):
        a ``model``, texture or ``mtllib`` that points elsewhere reads as missing.
        """
        if model in self._names:
            archive = self._archive
            assert archive is not None  # (the names are the archive's)
            return lambda name: read_zip_member(archive, name, self.home.archive) if name in self._names else None
        for folder in self.folders:
            if confined([folder], model) is not None:
                return functools.partial(_read_confined, folder)
        return None

    def _file_key(self, model: str) -> tuple[str, int, int] | None:
        if model in self._names:
            return None
        for folder in self.folders:
            path = confined([folder], model)
            if path is not None:
                st = path.stat()
                return (str(path), st.st_mtime_ns, st.st_size)
        return None

    def _load(self, model: str) -> list[ModelPart] | None:
        key = self._file_key(model)
        if key is not None and key in _FILE_CACHE:
            return _FILE_CACHE[key]
        parts = self._read(model)
        if key is not None and len(_FILE_CACHE) < _FILE_CACHE_MAX:
            _FILE_CACHE[key] = parts
        return parts

    def _read(self, model: str) -> list[ModelPart] | None:
        read = self._reader(model)
        if read is None:
            return None
        data = read(model)
        assert data is not None  # (the reader is for where the model was found)
        if model.lower().endswith(".obj") or not Path(model).suffix:  # .sh3d entries may have no extension
            return read_obj(data.decode("utf-8", errors="replace"), sibling_reader(model, read))
        loaded = trimesh.load(io.BytesIO(data), file_type=Path(model).suffix.lstrip(".").lower(), process=False)
        return _parts_from_trimesh(loaded)

    def parts(self, model: str | None) -> list[ModelPart] | None:
        """The model's parts, or None when it cannot be found or read (the caller warns)."""
        if not model:
            return None
        if model not in self._cache:
            try:
                parts = self._load(model)
            except Exception as exc:  # noqa: BLE001 - any unreadable model becomes a warning
                log.warning("cannot read model %s (%s)", model, exc)
                parts = None
            self._cache[model] = parts or None
        return self._cache[model]


def _read_confined(folder: Path, name: str) -> bytes | None:
    """The bytes of ``folder/name`` if it is a regular file inside ``folder`` (under the size limit), else None."""
    path = confined([folder], name)
    if path is None:
        return None
    if path.stat().st_size > max_memory() // 4:
        raise SomgenError(path, "model file is larger than the memory limit allows", "raise `max_memory` if it is genuine", ("max_memory",))
    return path.read_bytes()


def _rot_x(t: float) -> np.ndarray:
    c, s = np.cos(t), np.sin(t)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _rot_y(t: float) -> np.ndarray:
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rot_z(t: float) -> np.ndarray:
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def piece_orientation(piece: Sh3dPiece) -> np.ndarray:
    """World rotation of a piece: ``RotY(-angle) RotX(-pitch) RotZ(-roll)`` as in Sweet Home 3D."""
    return _rot_y(-piece.angle) @ _rot_x(-piece.pitch) @ _rot_z(-piece.roll)


def place_parts(parts: list[ModelPart], piece: Sh3dPiece, level_elevation: float,
                drop_openings: bool = False) -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]:
    """World-frame (metres) ``(part name, vertices, faces, colour)`` of a piece's model.

    ``drop_openings`` leaves out the moving parts of a door or window (leaf, sashes, panes, handles)
    after the model was fitted to its box, so the opening stays open.
    """
    rotated = [p.vertices @ piece.model_rotation.T for p in parts]
    allv = np.concatenate(rotated)
    lo, hi = allv.min(axis=0), allv.max(axis=0)
    size = np.where(hi - lo > 1e-9, hi - lo, 1.0)
    scale = np.array([-piece.width if piece.mirrored else piece.width, piece.height, piece.depth])
    orient = piece_orientation(piece)
    placed = [((v - (lo + hi) / 2) / size * scale) @ orient.T for v in rotated]
    ys = np.concatenate([v[:, 1] for v in placed])
    centre_y = level_elevation + piece.elevation + (ys.max() - ys.min()) / 2
    offset = np.array([piece.x, centre_y, piece.y])
    out = []
    for part, v in zip(parts, placed):
        if drop_openings and part.name.lower().startswith(OPENING_PREFIXES):
            continue
        faces = part.faces[:, ::-1] if piece.mirrored else part.faces
        out.append((part.name, (v + offset) / 100.0, faces, part.color))
    return out
