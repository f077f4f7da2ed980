"""The triangles, names and world transforms of a glTF 2.0 file (GLB or .gltf), read with numpy alone.

A named-node scene needs only each node's name, mesh name, material name and world-space triangles.
Reading them through trimesh cost about a CPU second of every build (importing trimesh and the SciPy,
networkx and shapely it imports, then its per-primitive bookkeeping), more than the rest of the load.
:func:`read_nodes` gives what trimesh 5's glTF loader gives :func:`somgen.scene.gltf.iter_nodes`: the same
nodes in the same order, with the same unique names (trimesh's naming rule, :func:`unique_name`) and
the same world transforms computed by the same float operations (tested equal, array for array, against
trimesh on every glTF file of the tests and of the shared data). A file that uses anything it does not
read returns None, and trimesh reads it: extensions the file requires, sparse, normalised or non-float
positions, compressed (Draco, meshopt) or non-triangle primitives, cameras, a mesh without primitives.
"""
from __future__ import annotations

import base64
import json
import os
import struct
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Collection, MutableMapping

import numpy as np

#: trimesh's name of the scene graph's base frame.
BASE_FRAME = "world"
_EYE = np.eye(4)
_TRIANGLES = 4
_COMPONENTS = {5121: np.uint8, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}
_WIDTH = {"SCALAR": 1, "VEC3": 3}
_GLB_MAGIC, _JSON_CHUNK, _BIN_CHUNK = 0x46546C67, 0x4E4F534A, 0x004E4942
#: Primitive extensions that leave the triangles as they are (assimp's n-gon hint, material variants);
#: any other (Draco, meshopt, ...) is trimesh's to decode.
HARMLESS_PRIMITIVE_EXTENSIONS = frozenset({"FB_ngon_encoding", "KHR_materials_variants"})


class Unsupported(Exception):
    """The file uses a glTF feature this reader leaves to trimesh."""


@dataclass
class RawNode:
    """One triangle-carrying frame: trimesh's node name, geometry name and material name, and the mesh in
    the world frame: vertices as trimesh transforms them (float64), or where the transform is the identity
    the file's float32 positions themselves (a view of the file's bytes, read-only), which trimesh's float64
    equal exactly; faces as the file indexes them (uint8, uint16, uint32; int64 where it has no indices).
    :func:`somgen.scene.gltf.concatenate` casts both, so a Y-up file's nodes are not copied one by one."""

    node: str
    geometry: str
    material: str
    vertices: np.ndarray
    faces: np.ndarray


def unique_name(start: str | None, contains: Collection[str], counts: MutableMapping[str | None, int]) -> str:
    """trimesh's ``util.unique_name``: ``start`` if free, else ``start_<i>`` (counting on from a trailing
    ``_<int>``, or ``geometry_<i>`` for an empty name); ``counts`` remembers the last ``i`` per start."""
    if start is not None and len(start) > 0 and start not in contains:
        return start
    increment = counts.get(start, 0)
    if start is not None and len(start) > 0:
        formatter = start + "_{}"
        split = start.rsplit("_", 1)
        if len(split) == 2 and increment == 0:
            try:
                increment = int(split[1])
                formatter = split[0] + "_{}"
            except ValueError:
                pass
    else:
        formatter = "geometry_{}"
    for i in range(increment + 1, 2 + increment + len(contains)):
        check = formatter.format(i)
        if check not in contains:
            counts[start] = i
            return check
    raise Unsupported("no unique name")


def _glb(raw: bytes) -> tuple[dict, list[bytes | memoryview]]:
    magic, version, _ = struct.unpack_from("<3I", raw, 0)
    data = memoryview(raw)  # chunks are views of the file's bytes, not copies
    if magic != _GLB_MAGIC or version != 2:
        raise Unsupported("not a GLB 2 file")
    pos, header, binary = 12, None, None
    while pos + 8 <= len(data):
        size, kind = struct.unpack_from("<2I", data, pos)
        chunk = data[pos + 8:pos + 8 + size]
        if kind == _JSON_CHUNK and header is None:
            header = json.loads(bytes(chunk))
        elif kind == _BIN_CHUNK and binary is None:
            binary = chunk
        pos += 8 + size
    if not isinstance(header, dict):
        raise Unsupported("no JSON chunk")
    _check_file(header)
    buffers = header.get("buffers", [])
    return header, [binary if (k == 0 and "uri" not in b and binary is not None) else _uri(b, None)
                    for k, b in enumerate(buffers)]


def _uri(buffer: dict, folder: Path | None) -> bytes:
    uri = buffer.get("uri")
    if not isinstance(uri, str):
        raise Unsupported("a buffer without data")
    if uri.startswith("data:"):
        return base64.b64decode(uri.split(",", 1)[1])
    if folder is None or "://" in uri or uri.startswith("/"):
        raise Unsupported("a buffer outside the file")
    from urllib.parse import unquote

    raw = folder / uri                      # as trimesh resolves it; the spec's percent-encoding as well
    return (raw if raw.is_file() else folder / unquote(uri)).read_bytes()


def _accessor(header: dict, buffers: list[bytes | memoryview], index: int, kinds: tuple[int, ...], width: int) -> np.ndarray:
    """Accessor ``index`` as a ``(count, width)`` array (or ``(count,)`` for scalars), as trimesh reads it."""
    a = header["accessors"][index]
    if "sparse" in a or "bufferView" not in a or a.get("normalized") or a["componentType"] not in kinds \
            or _WIDTH.get(a["type"]) != width:
        raise Unsupported("an accessor of a kind this reader leaves to trimesh")
    dtype = np.dtype(_COMPONENTS[a["componentType"]]).newbyteorder("<")
    view = header["bufferViews"][a["bufferView"]]
    start = view.get("byteOffset", 0)
    data = memoryview(buffers[view["buffer"]])[start:start + view["byteLength"]]  # a view: no copy per accessor
    offset, count = a.get("byteOffset", 0), a["count"]
    stride = view.get("byteStride")
    if stride and stride != width * dtype.itemsize:
        rows = np.frombuffer(data, np.uint8, (count - 1) * stride + width * dtype.itemsize, offset)
        out = np.lib.stride_tricks.as_strided(rows, (count, width * dtype.itemsize), (stride, 1)).copy()
        arr = out.view(dtype)
    else:
        arr = np.frombuffer(data, dtype, count * width, offset)
    return arr.reshape((count, width)) if width > 1 else arr


def _quaternion_matrix(xyzw: Any) -> np.ndarray:
    """trimesh's ``transformations.quaternion_matrix`` of one glTF ``(x, y, z, w)`` rotation, op for op."""
    q = np.array(np.reshape(xyzw, 4)[[3, 0, 1, 2]], dtype=np.float64).reshape((-1, 4))
    n = np.dot(q * q, [1.0] * 4)
    identities = n < np.finfo(float).eps * 4.0
    q[~identities, :] *= np.sqrt(2.0 / n[~identities, None])
    q = q[:, None, :] * q[:, :, None]
    ret = np.zeros((len(n), 4, 4))
    ret[:, 0, 0] = 1.0 - q[:, 2, 2] - q[:, 3, 3]
    ret[:, 0, 1] = q[:, 1, 2] - q[:, 3, 0]
    ret[:, 0, 2] = q[:, 1, 3] + q[:, 2, 0]
    ret[:, 1, 0] = q[:, 1, 2] + q[:, 3, 0]
    ret[:, 1, 1] = 1.0 - q[:, 1, 1] - q[:, 3, 3]
    ret[:, 1, 2] = q[:, 2, 3] - q[:, 1, 0]
    ret[:, 2, 0] = q[:, 1, 3] - q[:, 2, 0]
    ret[:, 2, 1] = q[:, 2, 3] + q[:, 1, 0]
    ret[:, 2, 2] = 1.0 - q[:, 1, 1] - q[:, 2, 2]
    ret[:, 3, 3] = 1.0
    ret[identities] = np.eye(4)[None, ...]
    return ret.squeeze()


def _local(node: dict) -> np.ndarray:
    """A node's matrix (parent <- node) as trimesh composes it: matrix, then T, R, S."""
    m = np.array(node["matrix"], dtype=np.float64).reshape((4, 4)).T if "matrix" in node else _EYE
    if "translation" in node:
        t = np.eye(4)
        t[:3, 3] = node["translation"][:3]
        m = np.dot(m, t)
    if "rotation" in node:
        m = np.dot(m, _quaternion_matrix(node["rotation"]))
    if "scale" in node:
        m = np.dot(m, np.diag(np.concatenate((node["scale"], [1.0]))))
    return m


def _world(path: list[np.ndarray]) -> np.ndarray:
    """trimesh's ``SceneGraph.get``: the near-identity matrices of the path dropped, the rest multiplied with
    ``np.linalg.multi_dot``, then a nearly rigid result repaired as ``fix_rigid`` does."""
    kept = [m for m in path if np.abs(m - _EYE).max() > 1e-8]
    matrix = _EYE if not kept else kept[0] if len(kept) == 1 else np.linalg.multi_dot(kept)
    check = np.abs(np.dot(matrix[:3, :3], matrix[:3, :3].T) - _EYE[:3, :3]).max()
    if 1e-13 < check < 1e-5:
        u, _, v = np.linalg.svd(matrix[:3, :3])
        repaired = np.eye(4)
        repaired[:3, :3] = np.dot(u, v)
        repaired[:3, 3] = matrix[:3, 3]
        return repaired
    return matrix


def _transform(vertices: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """trimesh's ``transform_points`` (the identity returns ``vertices`` themselves: their float64 cast is
    trimesh's result)."""
    if len(vertices) == 0 or np.abs(matrix - _EYE).max() < 1e-8:
        return vertices
    points = np.asanyarray(vertices, dtype=np.float64)
    stack = np.column_stack((points, np.ones(len(points))))
    return np.dot(matrix, stack.T).T[:, :3]


def _primitives(header: dict, buffers: list[bytes | memoryview]) -> tuple[dict[str, tuple], dict[int, list[str]]]:
    """Every primitive as trimesh names it (geometry name -> (vertices, faces, material)), and each mesh's names."""
    geometries: dict[str, tuple] = {}
    names: dict[int, list[str]] = {}
    counts: dict = {}
    materials = header.get("materials", [])
    for index, m in enumerate(header.get("meshes", [])):
        if not m.get("primitives") or "extensions" in m:
            raise Unsupported("a mesh without primitives, or a mesh extension")
        for p in m["primitives"]:
            if set(p.get("extensions", {})) - HARMLESS_PRIMITIVE_EXTENSIONS or p.get("mode", _TRIANGLES) != _TRIANGLES \
                    or "POSITION" not in p["attributes"]:
                raise Unsupported("a primitive this reader leaves to trimesh")
            name = unique_name(m.get("name", "GLTF"), geometries, counts)
            vertices = _accessor(header, buffers, p["attributes"]["POSITION"], (5126,), 3)
            if "indices" in p:
                faces = _accessor(header, buffers, p["indices"], (5121, 5123, 5125), 1).reshape((-1, 3))
            else:
                faces = np.arange(len(vertices), dtype=np.int64).reshape((-1, 3))
            material = materials[p["material"]].get("name") if "material" in p else None
            geometries[name] = (vertices, faces, material or "")
            names.setdefault(index, []).append(name)
    return geometries, names


def _edges(header: dict, mesh_names: dict[int, list[str]]) -> list[tuple[str, str, np.ndarray, str | None]]:
    """The scene graph's edges ``(parent frame, frame, matrix, geometry)`` in trimesh's order and names."""
    nodes = header.get("nodes", [])
    name_index: dict[str, int] = {}
    counts: dict = {}
    for i, n in enumerate(nodes):
        name_index[unique_name(n.get("name", str(i)), name_index, counts)] = i
    names: dict[Any, str] = {v: k for k, v in name_index.items()}
    if BASE_FRAME in name_index:
        names[name_index[BASE_FRAME]] = unique_name(BASE_FRAME, set(names.values()), {})
    names[BASE_FRAME] = BASE_FRAME
    frame_names = set(names.values())
    queue: deque = deque()
    if "scenes" in header:
        for root in header["scenes"][header.get("scene", 0)].get("nodes", []):
            queue.append((BASE_FRAME, root))
    consumed: set = set()
    edges: list[tuple[str, str, np.ndarray, str | None]] = []
    while queue:
        edge = queue.pop()
        if edge in consumed:
            continue
        consumed.add(edge)
        a, b = edge
        child = nodes[b]
        queue.extend((b, i) for i in child.get("children", []))
        if "camera" in child or "extensions" in child:
            raise Unsupported("a camera or a node extension")
        matrix = _local(child)
        if "mesh" not in child:
            edges.append((names[a], names[b], matrix, None))
            continue
        geoms = mesh_names.get(child["mesh"], [])
        if len(geoms) == 1:
            edges.append((names[a], names[b], matrix, geoms[0]))
            continue
        edges.append((names[a], names[b], matrix, None))
        for g in geoms:
            frame = unique_name(names[b], frame_names, counts)
            frame_names.add(frame)
            edges.append((names[b], frame, _EYE, g))
    return edges


def _check_file(header: dict) -> None:
    """Refuse (Unsupported) a file-level feature left to trimesh before any buffer is read: another glTF
    version, required extensions (e.g. Draco)."""
    if not str(header.get("asset", {}).get("version", "2")).startswith("2") or header.get("extensionsRequired"):
        raise Unsupported("glTF version or required extensions")


def _header_and_buffers(path: Path) -> tuple[dict, list[bytes | memoryview]]:
    data = path.read_bytes()
    if path.suffix.lower() == ".glb":
        return _glb(data)
    header = json.loads(data)
    if not isinstance(header, dict):
        raise Unsupported("not a glTF JSON object")
    _check_file(header)
    return header, [_uri(b, path.parent) for b in header.get("buffers", [])]


def read_nodes(path: str | os.PathLike) -> list[RawNode] | None:
    """The triangle-carrying frames of glTF file ``path`` as trimesh's loader gives them, or None when the
    file uses a feature left to trimesh (see the module docstring). Broken files raise (the caller reports
    them through trimesh's reader, which gives the user its own message)."""
    p = Path(path)
    try:
        header, buffers = _header_and_buffers(p)
        geometries, mesh_names = _primitives(header, buffers)
        edges = _edges(header, mesh_names)
    except Unsupported:
        return None
    parents: dict[str, str] = {}
    matrix_of: dict[tuple[str, str], np.ndarray] = {}
    geometry_of: dict[str, str] = {}
    order: dict[str, None] = {}
    for u, v, m, g in edges:                       # SceneGraph.update: the last edge into a frame wins
        parents[v] = u
        matrix_of[(u, v)] = m
        order.setdefault(u, None)
        order.setdefault(v, None)
        if g is not None:
            geometry_of[v] = g
    out = []
    for frame in order:
        g = geometry_of.get(frame)
        if g is None:
            continue
        vertices, faces, material = geometries[g]
        if len(faces) == 0:
            continue
        path_up, f = [], frame
        while f in parents:
            path_up.append(matrix_of[(parents[f], f)])
            f = parents[f]
        if f != BASE_FRAME:
            return None                            # a frame trimesh could not place: let trimesh decide
        world = _world(path_up[::-1])
        out.append(RawNode(frame, g, material, _transform(vertices, world), faces))
    return out
