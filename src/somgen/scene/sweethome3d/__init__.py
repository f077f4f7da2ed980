"""Import a Sweet Home 3D home as a labelled scene: a Y-up GLB with one named node per element.

``import_sweethome3d(home, out)`` reads a ``Home.xml`` or ``.sh3d`` and writes

- ``out`` (``.glb``): one node per wall (``wall_<k>``), floor (``floor_<k>``), ceiling
  (``ceiling_<k>``) and piece of furniture, door, window or light (``<label> | <k>``, a name that
  :class:`somgen.labels.LabelMapper` resolves to the piece's class);
- ``<stem>.levels.json``: ``{"levels": [{"index", "name", "id", "floor_y", "top_y"}]}`` for the levels
  that have rooms, in world metres, so ``build-som`` makes one floor per level;
- ``<stem>.import.json``: the import report (pieces per class, every piece with its class, level
  and box, warnings such as missing models, levels).

Frames: plan ``(x, y)`` centimetres become world ``(x, z)`` metres and world ``y`` (up) is the level
elevation plus the piece elevation; this is also Sweet Home 3D's own 3D frame. Doors, and windows
that reach the floor, are imported open (their leaves are left out); every door and window cuts its
span out of its wall, so doorways are passable.
See ``docs/sweethome3d.md``.
"""
from __future__ import annotations

import json
import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
from tqdm import tqdm

from ...atomic import atomic_path, write_text_atomic
from ...errors import SomgenError
from ...locks import output_lock
from ...untrusted import regular_file
from ...fingerprint import KEY as FINGERPRINT, Fingerprint, file_sha256, resume
from ...labels import LabelMapper, normalise
from .geometry import ceiling_surface, cut_hole, floor_slab, opening_of, staircase_hole, wall_mesh
from .models import ModelLibrary, place_parts, unit_box_parts
from .parse import Sh3dHome, Sh3dLevel, Sh3dPiece, read_home

log = logging.getLogger("somgen")

#: Names that only say which primitive a generic piece is; such a piece takes its group's name.
SHAPE_WORDS = {"box", "cylinder", "triangle", "cube", "sphere", "shape", "border"}
WALL_RGBA = np.array([225, 220, 210, 255], np.uint8)
FLOOR_RGBA = np.array([190, 160, 120, 255], np.uint8)
CEILING_RGBA = np.array([250, 250, 250, 255], np.uint8)


#: A door or window whose bottom is at most this far above its floor (cm) and which is at least
#: ``WALK_THROUGH_HEIGHT`` tall is walked through (French windows, sliding doors to a balcony).
WALK_THROUGH_SILL = 20.0
WALK_THROUGH_HEIGHT = 150.0


def is_walk_through(piece: Sh3dPiece, cls: str) -> bool:
    """Whether a door or window is imported open: every door, and windows that reach the floor."""
    if not piece.is_door_or_window:
        return False
    return cls == "door" or (piece.elevation <= WALK_THROUGH_SILL and piece.height >= WALK_THROUGH_HEIGHT)


@dataclass
class _Node:
    name: str
    vertices: np.ndarray
    faces: np.ndarray
    colors: np.ndarray


def sidecar_paths(out: str | os.PathLike) -> tuple[Path, Path]:
    """``(<stem>.levels.json, <stem>.import.json)`` beside the GLB ``out``."""
    out = Path(out)
    stem = out.with_suffix("")
    return stem.with_name(stem.name + ".levels.json"), stem.with_name(stem.name + ".import.json")


def piece_label(piece: Sh3dPiece) -> str:
    """The raw label of a piece, ordered so that the most telling part is rightmost.

    :class:`LabelMapper` tries word groups from the right, so for a catalogue piece the catalogue id
    (stable across languages: ``eTeks#bed140x190``) follows the user-editable name. A generic shape
    (``eTeks#texturableBox``, or no catalogue id) is known only by its name, which goes last; if that
    name is itself a shape word (``Box``) the names of its furniture groups follow (``Railing``).
    """
    name = piece.name or ""
    cid = piece.catalog_id or ""
    generic = not cid or "texturable" in cid.lower()
    if not generic:
        return " | ".join(p for p in (name, cid) if p)
    parts = [cid, name]
    if set(normalise(name)) <= SHAPE_WORDS and piece.groups:
        parts += list(piece.groups)
    return " | ".join(p for p in parts if p)


def _sorted_levels(home: Sh3dHome) -> list[Sh3dLevel]:
    if not home.levels:
        return [Sh3dLevel(id=None, name="", elevation=0.0, height=home.wall_height, floor_thickness=12.0)]
    return sorted(home.levels, key=lambda lv: (lv.elevation, lv.elevation_index))


def stair_holes(pieces: list[Sh3dPiece], level_of) -> list[tuple[np.ndarray, float, float]]:
    """``(plan polygon, bottom, top)`` in cm of every visible staircase with a ``staircaseCutOutShape``:
    the floors and ceilings its height crosses get a hole there, as in Sweet Home 3D."""
    out = []
    for piece in pieces:
        poly = staircase_hole(piece) if piece.visible else None
        if poly is not None and len(poly) >= 3:
            bottom = level_of(piece.level).elevation + piece.elevation
            out.append((poly, bottom, bottom + piece.height))
    return out


def _rgba(color: int | None, default: np.ndarray) -> np.ndarray:
    if color is None:
        return default
    return np.array([(color >> 16) & 255, (color >> 8) & 255, color & 255, 255], np.uint8)


def _build_piece_node(piece: Sh3dPiece, node_name: str, lib: ModelLibrary, elevation: float,
                      open_door: bool, warnings: list[str]) -> _Node:
    parts = lib.parts(piece.model)
    if parts is None:
        # an open door or French window without its model is left out (its box would close the doorway)
        fix = "left out (open)" if open_door else "replaced by its box"
        warnings.append(f"{node_name}: model {piece.model or '(none)'} not found or unreadable; {fix}")
        if open_door:
            return _Node(node_name, np.zeros((0, 3)), np.zeros((0, 3), np.int64), np.zeros((0, 4), np.uint8))
        parts = unit_box_parts()
    placed = place_parts(parts, piece, elevation, drop_openings=open_door)
    verts, faces, colors, nv = [], [], [], 0
    for _, v, f, rgba in placed:
        verts.append(v)
        faces.append(f + nv)
        colors.append(np.broadcast_to(_rgba(piece.color, rgba), (len(v), 4)))
        nv += len(v)
    if not verts:
        return _Node(node_name, np.zeros((0, 3)), np.zeros((0, 3), np.int64), np.zeros((0, 4), np.uint8))
    return _Node(node_name, np.concatenate(verts), np.concatenate(faces), np.concatenate(colors))


def _write_glb(nodes: list[_Node], out: Path) -> None:
    scene = trimesh.Scene()
    for node in nodes:
        if len(node.faces) == 0:
            continue
        mesh = trimesh.Trimesh(node.vertices, node.faces, vertex_colors=node.colors, process=False)
        scene.add_geometry(mesh, node_name=node.name, geom_name=node.name)
    with atomic_path(out, suffix=".glb") as tmp:
        scene.export(file_obj=str(tmp), file_type="glb")


def import_fingerprint(home: str | os.PathLike, resources: str | os.PathLike | None) -> Fingerprint:
    """What an import is made of: the home file's content hash and the resources folder it reads models from."""
    home = regular_file(home, "file", "give a Home.xml or .sh3d file")  # before reading: no FIFO
    return Fingerprint("import-sweethome3d", {"resources": None if resources is None else os.fspath(Path(resources).resolve())},
                       {home.name: file_sha256(home)})


def _recorded(report: Path) -> dict | None:
    try:
        return json.loads(report.read_text(encoding="utf-8")).get(FINGERPRINT)
    except (OSError, ValueError, AttributeError):
        return None


def import_sweethome3d(home: str | os.PathLike, out: str | os.PathLike, resources: str | os.PathLike | None = None,
                       progress: bool = True, overwrite: bool = False) -> Path:
    """Turn a Sweet Home 3D home (``Home.xml`` or ``.sh3d``) into a labelled GLB scene; return its path.

    ``resources`` is the folder the ``model`` attributes are relative to (default: the home's folder,
    then ``../resources`` beside it; models inside a ``.sh3d`` are read from the archive). A missing
    model is replaced by its box with a warning in the report. Existing complete outputs are kept
    unless ``overwrite``.
    """
    t0 = time.perf_counter()
    out = Path(out)
    levels_path, report_path = sidecar_paths(out)
    fp = import_fingerprint(home, resources)
    with output_lock(out.parent, [out.name, levels_path.name, report_path.name]):
        done = out.is_file() and levels_path.is_file() and report_path.is_file()
        if resume(out, done, _recorded(report_path) if done else None, fp, overwrite):
            log.info("%s is up to date; skipped (use overwrite to redo)", out)
            return out
        sh = read_home(home)
        levels = _sorted_levels(sh)
        by_id = {lv.id: lv for lv in levels}

        def level_of(level_id: str | None) -> Sh3dLevel:
            return by_id.get(level_id, levels[0])

        mapper = LabelMapper("mp3d")
        lib = ModelLibrary(sh, Path(resources) if resources is not None else None)
        warnings: list[str] = []
        nodes: list[_Node] = []
        pieces_report = []
        openings: dict[str | None, list] = {}
        hidden = 0
        try:
            for k, piece in enumerate(tqdm(sh.pieces, desc=f"import {sh.source.name}", unit="piece",
                                           disable=not progress, leave=False)):
                if not piece.visible:
                    hidden += 1
                    continue
                level = level_of(piece.level)
                label = piece_label(piece)
                node_name = f"{label} | {k}"
                cls = mapper.preset.names[mapper(node_name)]
                if piece.is_door_or_window:
                    openings.setdefault(level.id, []).append(opening_of(piece, level.elevation))
                walk = is_walk_through(piece, cls)
                node = _build_piece_node(piece, node_name, lib, level.elevation, walk, warnings)
                nodes.append(node)
                pieces_report.append({
                    "node": node_name, "class": cls, "kind": piece.kind, "level": levels.index(level),
                    "level_id": level.id, "center_xz": [piece.x / 100.0, piece.y / 100.0],
                    "size_wdh": [piece.width / 100.0, piece.depth / 100.0, piece.height / 100.0],
                    "angle": piece.angle, "bottom_y": (level.elevation + piece.elevation) / 100.0, "open": walk,
                })
        finally:
            lib.close()
        missing = [w for w in warnings if "not found or unreadable" in w]
        if missing:
            log.warning("%s: %d of %d models not found or unreadable (replaced by their boxes, open doors left out); "
                        "the report lists them; pass the furniture folder with --resources", sh.source.name,
                        len(missing), len(pieces_report))
        for k, wall in enumerate(sh.walls):
            level = level_of(wall.level)
            bottom = level.elevation - level.floor_thickness  # down to the slab's bottom: doorways keep a threshold
            v, f = wall_mesh(wall, bottom, level.elevation, openings.get(level.id, []))
            nodes.append(_Node(f"wall_{k}", v / 100.0, f, np.broadcast_to(WALL_RGBA, (len(v), 4))))
        rooms_per_level: dict[str | None, int] = {}
        n_floors = n_ceilings = 0
        holes = stair_holes(sh.pieces, level_of)
        n_cuts = 0

        def cut(v: np.ndarray, f: np.ndarray, y_lo: float, y_hi: float) -> tuple[np.ndarray, np.ndarray]:
            """``(v, f)`` without the stairwells of the staircases whose span meets ``(y_lo, y_hi]``."""
            nonlocal n_cuts
            for poly, bottom, top in holes:
                if bottom < y_hi and y_lo < top:
                    before = len(f)
                    v, f = cut_hole(v, f, poly)
                    n_cuts += len(f) != before
            return v, f

        for k, room in enumerate(sh.rooms):
            level = level_of(room.level)
            rooms_per_level[level.id] = rooms_per_level.get(level.id, 0) + 1
            if room.floor_visible:
                v, f = cut(*floor_slab(room.points, level.elevation, level.floor_thickness),
                           level.elevation - level.floor_thickness, level.elevation)
                nodes.append(_Node(f"floor_{k}", v / 100.0, f, np.broadcast_to(FLOOR_RGBA, (len(v), 4))))
                n_floors += 1
            if room.ceiling_visible:
                y = level.elevation + level.height
                v, f = cut(*ceiling_surface(room.points, y), y - 1e-3, y)
                nodes.append(_Node(f"ceiling_{k}", v / 100.0, f, np.broadcast_to(CEILING_RGBA, (len(v), 4))))
                n_ceilings += 1
        floors: list[dict[str, Any]] = []
        all_levels = []
        for i, lv in enumerate(levels):
            entry = {"index": len(floors), "name": lv.name, "id": lv.id, "floor_y": lv.elevation / 100.0,
                     "top_y": (lv.elevation + lv.height) / 100.0}
            if rooms_per_level.get(lv.id):
                floors.append(entry)
            all_levels.append({**entry, "index": i, "floor_index": entry["index"] if rooms_per_level.get(lv.id) else None,
                               "rooms": rooms_per_level.get(lv.id, 0), "visible": lv.visible})
        per_class: dict[str, int] = {}
        for p in pieces_report:
            per_class[p["class"]] = per_class.get(p["class"], 0) + 1
        report: dict[str, Any] = {
            "source": str(Path(home)), "home": sh.name, "glb": out.name,
            "counts": {"walls": len(sh.walls), "rooms": len(sh.rooms), "floors": n_floors, "ceilings": n_ceilings,
                       "pieces": len(pieces_report), "hidden_pieces": hidden,
                       "stair_holes": len(holes), "stair_hole_cuts": n_cuts},
            "pieces_per_class": dict(sorted(per_class.items())),
            "unlabeled": sorted(p["node"] for p in pieces_report if p["class"] == "unlabeled"),
            "warnings": warnings, "levels": all_levels, "pieces": pieces_report,
        }
        if not any(len(node.faces) for node in nodes):
            raise SomgenError(home, "the home has no walls, rooms or visible furniture", "draw the home in Sweet Home 3D first")
        report_path.unlink(missing_ok=True)     # the report, written last with the fingerprint, marks the import complete
        _write_glb(nodes, out)
        write_text_atomic(levels_path, json.dumps({"levels": floors}, indent=1))
        report[FINGERPRINT] = fp.to_dict()
        report["seconds"] = round(time.perf_counter() - t0, 3)
        write_text_atomic(report_path, json.dumps(report, indent=1))
        return out
