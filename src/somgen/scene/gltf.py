"""Named-node scenes: GLB/glTF/OBJ/PLY whose nodes, meshes or materials name what they are.

Each node of the trimesh scene graph is one object instance; its triangles are moved to the world
by the node's world transform. Its label is the first of (node name, mesh name, material name) that
the :class:`~somgen.labels.LabelMapper` resolves (``IKEA_chair_PELLO``, ``Sofa.003``,
``IfcFurniture|Armchair``, ``sofa_3``); when none does, the node name is counted as unknown.

A material name is weaker evidence than a node name: it never makes a node floor, wall or ceiling
(:data:`~somgen.labels.STRUCTURAL`; "DarkBrownWoodMat" on a console is not a floor), and every class it
did decide is reported (``material_labels``). Nodes whose name or mesh name matches an ``exclude``
pattern (case-insensitive regular expression) are dropped, and so are IFC-style nodes of entities that
are not physical (IfcSpace, IfcOpeningElement, annotations, grids; ``keep_non_physical`` keeps them):
they would be ray-cast as solid boxes and seal the doorways. Both are counted in ``excluded_nodes``.
"""
from __future__ import annotations

import logging
import os
import re
from collections import Counter
from collections.abc import Iterable
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterator, cast

import numpy as np

from ..errors import SomgenError
from ..labels import STRUCTURAL, LabelMapper, LabelRules, PresetArg, is_non_physical
from .assemble import LabelTable, assemble, require_file, to_world
from .mesh import LabelledMesh

if TYPE_CHECKING:
    import trimesh

log = logging.getLogger("somgen")

#: Up axis a file is read with when the caller does not say: glTF is Y-up by specification, most OBJ
#: exporters (Blender, Sweet Home 3D) write Y-up, scanned PLY meshes (Matterport, ScanNet) are Z-up.
DEFAULT_UP = {".glb": "y", ".gltf": "y", ".obj": "y", ".ply": "z"}
SUPPORTED = tuple(DEFAULT_UP)


@dataclass
class NodeMesh:
    """One scene-graph node that carries triangles, already in the world frame: float64 vertices (float32 as the
    file stores them where somgen's glTF reader applied no transform) and integer faces of any dtype, both
    cast exactly by :func:`concatenate`."""

    node: str
    geometry: str
    material: str
    vertices: np.ndarray
    faces: np.ndarray
    geom: object


def default_up(path: str | os.PathLike) -> str:
    """The up axis assumed for ``path`` from its extension (see :data:`DEFAULT_UP`)."""
    return DEFAULT_UP.get(Path(path).suffix.lower(), "y")


@contextmanager
def _without_textures():
    """trimesh's glTF reader with its image decoding switched off: somgen reads triangles and names only,
    and decoding textures was 95-99 % of the load time of textured GLBs (materials keep their names)."""
    from trimesh.exchange import gltf

    original = getattr(gltf, "_parse_textures", None)
    if original is None:
        yield
        return
    gltf._parse_textures = lambda *args, **kwargs: None
    try:
        yield
    finally:
        gltf._parse_textures = original


def read_scene(path: str | os.PathLike, textures: bool = False) -> trimesh.Scene:
    """``trimesh.Scene`` of ``path`` (textures decoded only when asked); SomgenError naming the file if it is
    missing or unreadable."""
    import trimesh

    p = require_file(path)
    if p.suffix.lower() not in SUPPORTED:
        raise SomgenError(p, f"unsupported mesh format {p.suffix or '(no extension)'}",
                          f"give one of {', '.join(SUPPORTED)}")
    kwargs: dict[str, Any] = {"process": False}
    if p.suffix.lower() == ".obj":
        kwargs.update(split_objects=True, split_groups=True, group_material=False)
    try:
        with nullcontext() if textures else _without_textures():
            scene = cast(trimesh.Scene, trimesh.load(os.fspath(p), force="scene", **kwargs))
    except Exception as exc:  # noqa: BLE001 - any parser failure is a bad input file
        msg = f"cannot read the mesh ({exc.__class__.__name__}: {exc})".replace("\n", " ")
        raise SomgenError(p, msg[:300], "check that it is a valid GLB/glTF/OBJ/PLY file") from None
    return scene


def _read_without_trimesh(path: str | os.PathLike) -> list | None:
    """:func:`somgen.scene.gltf_read.read_nodes`, or None for trimesh to read the file (a feature left to it,
    or a broken file, which trimesh's reader then reports in its own words)."""
    from .gltf_read import read_nodes

    if not Path(path).is_file():           # missing, a folder, a FIFO: read_scene's checks say which
        return None
    try:
        return read_nodes(path)
    except Exception as exc:  # noqa: BLE001 - any failure here is trimesh's to report
        log.debug("%s: read by trimesh (%s: %s)", path, type(exc).__name__, exc)
        return None


def iter_nodes(path: str | os.PathLike, up: str, textures: bool = False) -> Iterator[NodeMesh]:
    """Triangle-carrying nodes of the scene at ``path``, world-transformed and converted to +Y up
    (``textures``: decode images too, for labels baked in a texture)."""
    if not textures and Path(path).suffix.lower() in (".glb", ".gltf"):
        fast = _read_without_trimesh(path)
        if fast is not None:
            for raw in fast:
                verts = raw.vertices if up == "y" else to_world(raw.vertices, up)  # float32 kept until concatenated
                yield NodeMesh(raw.node, raw.geometry, raw.material, verts, raw.faces, None)
            return
    import trimesh

    scene = read_scene(path, textures)
    for node in scene.graph.nodes_geometry:
        transform, geom_name = scene.graph[node]
        geom = scene.geometry.get(geom_name)
        if not isinstance(geom, trimesh.Trimesh) or len(geom.faces) == 0:
            continue
        material = getattr(getattr(geom.visual, "material", None), "name", None) or ""
        verts = trimesh.transformations.transform_points(np.asarray(geom.vertices, dtype=np.float64), transform)
        yield NodeMesh(str(node), str(geom_name), str(material), to_world(verts, up),
                       np.asarray(geom.faces, dtype=np.int64), geom)


def concatenate(parts: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stack ``(vertices, faces)`` parts: one float64 vertex and int64 face array (each part cast exactly,
    whatever its float and index dtypes), and the part index of every face (int32, the dtype of
    ``LabelledMesh.face_instance``: no conversion later)."""
    if not parts:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), np.zeros(0, dtype=np.int32)
    nf = np.array([len(f) for _, f in parts])
    vertices = np.concatenate([np.asarray(v).reshape(-1, 3) for v, _ in parts], dtype=np.float64)
    faces = np.empty((int(nf.sum()), 3), dtype=np.int64)
    f0, v0 = 0, 0
    for (v, f), n in zip(parts, nf):   # each part's faces shifted by its first vertex, written in place
        # an int64 loop whatever f's dtype (numpy 1.x would add uint8 / uint16 faces in their own type)
        np.add(f, v0, out=faces[f0:f0 + n], dtype=np.int64, casting="unsafe")
        f0, v0 = f0 + n, v0 + len(v)
    return vertices, faces, np.repeat(np.arange(len(parts), dtype=np.int32), nf)


_MATERIAL_NOISE = {"mat", "material", "materials", "mtl"}


def excluded(nm: NodeMesh, patterns: list[re.Pattern], keep_non_physical: bool = False) -> str | None:
    """Why a node is dropped (``"exclude <pattern>"``, ``"non-physical"``), or None to keep it."""
    for pat in patterns:
        if pat.search(nm.node) or pat.search(nm.geometry):
            return f"exclude {pat.pattern}"
    if not keep_non_physical and (is_non_physical(nm.node) or is_non_physical(nm.geometry)):
        return "non-physical"
    return None


def compile_patterns(exclude: str | Iterable[str] | None) -> list[re.Pattern]:
    """``--exclude`` patterns (a string or a list of strings) as case-insensitive regular expressions."""
    items = [exclude] if isinstance(exclude, str) else list(exclude or [])
    out = []
    for pattern in items:
        try:
            out.append(re.compile(pattern, re.IGNORECASE))
        except re.error as exc:
            raise SomgenError(None, f"exclude={pattern!r} is not a regular expression ({exc})",
                              "give e.g. exclude='IfcSpace|Helper'", ("exclude",)) from None
    return out


def label_node(mapper: LabelMapper, nm: NodeMesh) -> tuple[str | None, int | None, bool]:
    """The name that labels a node, its class and whether only the material name said it ((None, None, False):
    unknown)."""
    for c in (nm.node, nm.geometry):
        idx = mapper.resolve(c) if c else None
        if idx is not None:
            return c, idx, False
    if nm.material:
        idx = mapper.resolve(material_words(nm.material))
        if idx is not None and mapper.preset.classes[idx].name not in STRUCTURAL:
            return nm.material, idx, True
    return None, None, False


def material_words(material: str) -> str:
    """A material name without its ``Mat``/``Material``/``Mtl`` words ("WhiteRiceLampMat" -> "White Rice Lamp"),
    which would otherwise read as a floor mat."""
    return " ".join(w for w in re.split(r"[^A-Za-z]+|(?<=[a-z])(?=[A-Z])", material)
                    if w and w.lower() not in _MATERIAL_NOISE)


def load_named(path: str | os.PathLike, preset: PresetArg = "mp3d", labels: LabelRules = None, up: str | None = None,
               exclude: str | Iterable[str] | None = None,
               keep_non_physical: bool = False) -> LabelledMesh:
    """Load a named-node scene (see the module docstring); one instance per node, ids 0, 1, ... in graph order."""
    up = up or default_up(path)
    mapper = LabelMapper(preset, labels)
    patterns = compile_patterns(exclude)
    table = LabelTable(mapper)
    parts: list[tuple[np.ndarray, np.ndarray]] = []
    rows: list[int] = []
    names: dict[int, str] = {}
    dropped: dict[str, dict] = {}
    by_material: Counter[str] = Counter()
    refused: Counter[str] = Counter()
    nm: NodeMesh | None = None
    for nm in iter_nodes(path, up):
        why = excluded(nm, patterns, keep_non_physical)
        if why is not None:
            d = dropped.setdefault(nm.node, {"reason": why, "faces": 0})
            d["faces"] += int(len(nm.faces))
            continue
        chosen, idx, by_mat = label_node(mapper, nm)
        if by_mat:
            assert idx is not None  # (by_mat: the material named a class)
            by_material[f"{chosen} -> {mapper.preset.classes[idx].name}"] += len(nm.faces)
        elif chosen is None and nm.material and mapper.resolve(material_words(nm.material)) is not None:
            refused[nm.material] += len(nm.faces)
        first = next((c for c in (nm.node, nm.geometry, nm.material) if c), "")
        rows.append(table.add(chosen, idx) if chosen else table.add(first, None))
        names[len(parts)] = chosen or first
        parts.append((nm.vertices, nm.faces))
    if not parts and dropped:
        raise SomgenError(path, f"every node was excluded ({len(dropped)} nodes)", "loosen `exclude`", ("exclude",))
    nodes = len(parts)
    vertices, faces, part = concatenate(parts)
    parts.clear()   # the nodes' arrays may be views of the file's bytes: let them go before the mesh is built
    nm = None
    face_label = np.asarray(rows, dtype=np.int64)[part] if rows else np.zeros(0, dtype=np.int64)
    return assemble(path, "named-nodes", [path], vertices, faces, face_label, part, table, up,
                    instance_names=names, extra={"nodes": nodes, "excluded_nodes": dropped,
                                                 "material_labels": dict(by_material),
                                                 "material_refused": dict(refused)})
