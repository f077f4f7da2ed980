"""Read a Sweet Home 3D home (``Home.xml`` or a ``.sh3d`` archive) into plain dataclasses.

Only what a labelled scene needs is kept: levels, walls, rooms, and every piece of furniture, door,
window and light with its box, angles and model. Lengths stay in centimetres and coordinates in the
plan frame here; :mod:`somgen.scene.sweethome3d` converts them to the world frame.
Furniture groups are expanded: their pieces carry absolute coordinates in the file, and each keeps
the names of the groups it sits in (used for labels of generic shapes such as ``Box``).
"""
from __future__ import annotations

import os
import xml.etree.ElementTree as ET
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import overload

import numpy as np
from defusedxml import DefusedXmlException
from defusedxml.ElementTree import fromstring as defused_fromstring

from ...errors import SomgenError
from ...untrusted import read_zip_member, regular_file
from ...validate import max_memory

_TODO = "give a Home.xml or .sh3d"
_PIECE_TAGS = {"pieceOfFurniture", "doorOrWindow", "light"}


@dataclass
class Sh3dLevel:
    """A storey: floor top at ``elevation``, ceiling at ``elevation + height`` (cm)."""

    id: str | None
    name: str
    elevation: float
    height: float
    floor_thickness: float
    elevation_index: int = 0
    visible: bool = True


@dataclass
class Sh3dWall:
    """A wall segment (plan cm); ``height_at_end`` makes it slope, ``arc_extent`` (radians) bends it."""

    id: str | None
    start: tuple[float, float]
    end: tuple[float, float]
    thickness: float
    height: float
    height_at_end: float | None
    arc_extent: float | None
    level: str | None
    joined_start: bool = False
    joined_end: bool = False


@dataclass
class Sh3dRoom:
    """A room polygon (plan cm) with its floor and ceiling visibility."""

    name: str
    points: np.ndarray
    level: str | None
    floor_visible: bool = True
    ceiling_visible: bool = True


@dataclass
class Sh3dPiece:
    """A piece of furniture, door, window or light: a model scaled into its box and placed on a level."""

    kind: str
    name: str
    catalog_id: str | None
    model: str | None
    x: float
    y: float
    elevation: float
    width: float
    depth: float
    height: float
    angle: float = 0.0
    pitch: float = 0.0
    roll: float = 0.0
    model_rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    mirrored: bool = False
    level: str | None = None
    groups: tuple[str, ...] = ()
    color: int | None = None
    visible: bool = True
    staircase_cut_out: str | None = None  #: SVG path in the unit square of the footprint: the hole it cuts above

    @property
    def is_door_or_window(self) -> bool:
        return self.kind == "doorOrWindow"


@dataclass
class Sh3dHome:
    """Everything read from one home; ``archive`` is the ``.sh3d`` path when models live in it."""

    source: Path
    name: str
    wall_height: float
    levels: list[Sh3dLevel]
    walls: list[Sh3dWall]
    rooms: list[Sh3dRoom]
    pieces: list[Sh3dPiece]
    archive: Path | None = None


MAX_COORD = 1e7  # centimetres (100 km): anything beyond is not a home


@overload
def _f(e: ET.Element, key: str, default: float) -> float: ...
@overload
def _f(e: ET.Element, key: str, default: None = None) -> float | None: ...
def _f(e: ET.Element, key: str, default: float | None = None) -> float | None:
    v = e.get(key)
    if v is None:
        return default
    try:
        x = float(v)
    except ValueError:
        raise ValueError(f"<{e.tag}> {key}={v!r} is not a number") from None
    if not abs(x) <= MAX_COORD:  # also NaN
        raise ValueError(f"<{e.tag}> {key}={v!r} is not a finite number within {MAX_COORD:g}")
    return x


def _req(e: ET.Element, key: str) -> float:
    """A number attribute the element cannot do without (ValueError naming it when absent)."""
    x = _f(e, key)
    if x is None:
        raise ValueError(f"<{e.tag}> without {key}")
    return x


def _bool(e: ET.Element, key: str, default: bool) -> bool:
    v = e.get(key)
    return default if v is None else v.strip().lower() == "true"


def _read_piece(e: ET.Element, groups: tuple[str, ...], level: str | None) -> Sh3dPiece:
    rot = np.eye(3)
    model_rotation = e.get("modelRotation")
    if model_rotation:
        values = [float(t) for t in model_rotation.split()]
        if len(values) == 9:
            rot = np.array(values, dtype=np.float64).reshape(3, 3)
    color = e.get("color")
    return Sh3dPiece(
        kind=e.tag, name=(e.get("name") or "").strip(), catalog_id=e.get("catalogId"), model=e.get("model"),
        x=_f(e, "x", 0.0), y=_f(e, "y", 0.0), elevation=_f(e, "elevation", 0.0),
        width=_f(e, "width", 0.0), depth=_f(e, "depth", 0.0), height=_f(e, "height", 0.0),
        angle=_f(e, "angle", 0.0), pitch=_f(e, "pitch", 0.0), roll=_f(e, "roll", 0.0),
        model_rotation=rot, mirrored=_bool(e, "modelMirrored", False), level=e.get("level", level),
        groups=groups, color=int(color, 16) if color else None, visible=_bool(e, "visible", True),
        staircase_cut_out=e.get("staircaseCutOutShape") or None,
    )


def _walk_furniture(parent: ET.Element, groups: tuple[str, ...], level: str | None, out: list[Sh3dPiece]) -> None:
    """Collect pieces in document order, descending into furniture groups."""
    for e in parent:
        if e.tag == "furnitureGroup":
            _walk_furniture(e, groups + ((e.get("name") or "").strip(),), e.get("level", level), out)
        elif e.tag in _PIECE_TAGS:
            out.append(_read_piece(e, groups, level))


def parse_home_xml(data: bytes, source: Path, archive: Path | None = None) -> Sh3dHome:
    """Parse the bytes of a ``Home.xml``; raise :class:`SomgenError` if it is not a Sweet Home 3D home."""
    try:
        root = defused_fromstring(data)  # no entity expansion, no external entities or DTDs fetched
    except ET.ParseError as exc:
        raise SomgenError(source, f"not a Sweet Home 3D home (XML error: {exc})", _TODO) from None
    except DefusedXmlException as exc:
        raise SomgenError(source, f"refused XML ({exc.__class__.__name__}: entities or DTDs are not allowed)", _TODO) from None
    if root.tag != "home":
        raise SomgenError(source, f"not a Sweet Home 3D home (root element <{root.tag}>, expected <home>)", _TODO)
    try:
        return _parse_root(root, source, archive)
    except (ValueError, TypeError) as exc:
        raise SomgenError(source, f"malformed Sweet Home 3D home ({exc})", "re-save it with Sweet Home 3D") from None


def _parse_root(root: ET.Element, source: Path, archive: Path | None) -> Sh3dHome:
    wall_height = _f(root, "wallHeight", 250.0)
    levels = [
        Sh3dLevel(id=e.get("id"), name=e.get("name") or "", elevation=_f(e, "elevation", 0.0),
                  height=_f(e, "height", wall_height), floor_thickness=_f(e, "floorThickness", 12.0),
                  elevation_index=int(_f(e, "elevationIndex", 0)), visible=_bool(e, "visible", True))
        for e in root.iter("level")
    ]
    walls = []
    for e in root.iter("wall"):
        h = _f(e, "height", wall_height)
        walls.append(Sh3dWall(
            id=e.get("id"), start=(_req(e, "xStart"), _req(e, "yStart")), end=(_req(e, "xEnd"), _req(e, "yEnd")),
            thickness=_f(e, "thickness", 10.0), height=h, height_at_end=_f(e, "heightAtEnd"),
            arc_extent=_f(e, "arcExtent"), level=e.get("level"),
            joined_start=e.get("wallAtStart") is not None, joined_end=e.get("wallAtEnd") is not None))
    rooms = []
    for e in root.iter("room"):
        pts = np.array([[_req(p, "x"), _req(p, "y")] for p in e.iter("point")], dtype=np.float64).reshape(-1, 2)
        if len(pts) >= 3:
            rooms.append(Sh3dRoom(name=e.get("name") or "", points=pts, level=e.get("level"),
                                  floor_visible=_bool(e, "floorVisible", True),
                                  ceiling_visible=_bool(e, "ceilingVisible", True)))
    pieces: list[Sh3dPiece] = []
    _walk_furniture(root, (), None, pieces)
    return Sh3dHome(source=source, name=root.get("name") or source.stem, wall_height=wall_height,
                    levels=levels, walls=walls, rooms=rooms, pieces=pieces, archive=archive)


def read_home(path: str | os.PathLike) -> Sh3dHome:
    """Read a ``Home.xml`` file or a ``.sh3d`` archive (a zip holding ``Home.xml``)."""
    p = regular_file(path, "file", _TODO)
    if zipfile.is_zipfile(p):
        try:
            with zipfile.ZipFile(p) as z:
                if "Home.xml" not in z.namelist():
                    raise SomgenError(p, "not a Sweet Home 3D home (archive without Home.xml; saved by Sweet Home 3D < 5.3?)",
                                      "re-save it with Sweet Home 3D 5.3 or later, or give its Home.xml")
                data = read_zip_member(z, "Home.xml", p)
        except (zipfile.BadZipFile, zlib.error, EOFError, NotImplementedError) as exc:
            raise SomgenError(p, f"damaged .sh3d archive ({exc.__class__.__name__})", _TODO) from None
        return parse_home_xml(data, p, archive=p)
    if p.stat().st_size > max_memory() // 4:
        raise SomgenError(p, "Home.xml is larger than the memory limit allows", "raise `max_memory` if it is genuine", ("max_memory",))
    return parse_home_xml(p.read_bytes(), p)
