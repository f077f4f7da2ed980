"""The numpy glTF reader gives exactly the nodes trimesh's loader gives (names, order, materials, world
vertices to the bit, faces), on real files and on files written here to stress every naming and transform
rule; files it leaves to trimesh fall back and still read the same."""
from __future__ import annotations

import base64
import json
import struct
from pathlib import Path

import numpy as np
import pytest

from somgen.errors import SomgenError
from somgen.scene import gltf
from somgen.scene.gltf_read import read_nodes, unique_name

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"


def with_trimesh(path, up="y"):
    """iter_nodes through trimesh's loader only."""
    original = gltf._read_without_trimesh
    gltf._read_without_trimesh = lambda p: None
    try:
        return list(gltf.iter_nodes(path, up))
    finally:
        gltf._read_without_trimesh = original


def assert_same(path, up="y"):
    ours, theirs = list(gltf.iter_nodes(path, up)), with_trimesh(path, up)
    assert [(n.node, n.geometry, n.material) for n in ours] == [(n.node, n.geometry, n.material) for n in theirs]
    for a, b in zip(ours, theirs):
        # the same values; the reader may keep the file's float32 positions and index dtype (cast exactly later)
        assert a.vertices.dtype in (np.float32, np.float64) and np.array_equal(a.vertices, b.vertices), a.node
        assert a.faces.dtype.kind in "iu" and np.array_equal(a.faces, b.faces), a.node
        va, fa, _ = gltf.concatenate([(a.vertices, a.faces)])
        vb, fb, _ = gltf.concatenate([(b.vertices, b.faces)])
        assert va.dtype == vb.dtype == np.float64 and fa.dtype == fb.dtype == np.int64
        assert np.array_equal(va, vb) and np.array_equal(fa, fb), a.node
    return ours


class Writer:
    """A minimal glTF 2.0 writer: accessors, meshes, nodes and scenes as the test builds them."""

    def __init__(self):
        self.bin = bytearray()
        self.h: dict = {"asset": {"version": "2.0"}, "buffers": [{}], "bufferViews": [], "accessors": [],
                        "meshes": [], "nodes": [], "materials": [{"name": "Wood"}, {}]}

    def accessor(self, a: np.ndarray, ctype: int, kind: str, stride: int | None = None) -> int:
        while len(self.bin) % 4:
            self.bin.append(0)
        raw = np.ascontiguousarray(a).tobytes()
        view = {"buffer": 0, "byteOffset": len(self.bin), "byteLength": len(raw)}
        if stride:
            view["byteStride"] = stride
        self.bin += raw
        self.h["bufferViews"].append(view)
        count = len(a) if stride is None else len(raw) // stride
        self.h["accessors"].append({"bufferView": len(self.h["bufferViews"]) - 1, "componentType": ctype,
                                    "count": count, "type": kind})
        return len(self.h["accessors"]) - 1

    def box(self, offset=(0.0, 0.0, 0.0), index_type: int | None = 5125, material: int | None = 0) -> dict:
        v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]],
                     np.float32) * np.float32(0.7) + np.asarray(offset, np.float32)
        f = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4]])
        prim: dict = {}
        if index_type is None:
            prim["attributes"] = {"POSITION": self.accessor(v[f.ravel()], 5126, "VEC3")}
        else:
            dtype = {5121: np.uint8, 5123: np.uint16, 5125: np.uint32}[index_type]
            prim["attributes"] = {"POSITION": self.accessor(v, 5126, "VEC3")}
            prim["indices"] = self.accessor(f.ravel().astype(dtype), index_type, "SCALAR")
        if material is not None:
            prim["material"] = material
        return prim

    def mesh(self, prims: list[dict], name: str | None = None) -> int:
        self.h["meshes"].append({"primitives": prims, **({"name": name} if name is not None else {})})
        return len(self.h["meshes"]) - 1

    def node(self, **kw) -> int:
        self.h["nodes"].append(kw)
        return len(self.h["nodes"]) - 1

    def glb(self, path: Path) -> Path:
        self.h["buffers"][0] = {"byteLength": len(self.bin)}
        js = json.dumps(self.h).encode()
        js += b" " * (-len(js) % 4)
        binary = bytes(self.bin) + b"\0" * (-len(self.bin) % 4)
        body = struct.pack("<2I", len(js), 0x4E4F534A) + js + struct.pack("<2I", len(binary), 0x004E4942) + binary
        path.write_bytes(struct.pack("<3I", 0x46546C67, 2, 12 + len(body)) + body)
        return path

    def gltf(self, path: Path, external: bool) -> Path:
        if external:
            (path.parent / "data.bin").write_bytes(bytes(self.bin))
            self.h["buffers"][0] = {"byteLength": len(self.bin), "uri": "data.bin"}
        else:
            self.h["buffers"][0] = {"byteLength": len(self.bin), "uri": "data:application/octet-stream;base64,"
                                    + base64.b64encode(bytes(self.bin)).decode()}
        path.write_text(json.dumps(self.h))
        return path


def tricky() -> Writer:
    """Every naming and transform rule: duplicate, missing, empty and "world" names, a name ending in _<int>,
    a mesh of three primitives, an instanced mesh, nested matrix/TRS nodes, a near-rigid matrix, a scale,
    non-indexed and uint8/uint16 indices, a strided (interleaved) position view, a material without a name,
    nodes outside the scene and a second scene."""
    w = Writer()
    chair = w.mesh([w.box()], "chair")
    multi = w.mesh([w.box((2, 0, 0)), w.box((3, 0, 0), 5123, 1), w.box((4, 0, 0), None, None)], "table")
    small = w.mesh([w.box((0, 2, 0), 5121)], "chair")                 # same mesh name: chair_1
    plain = w.mesh([w.box((1, 1, 1), 5125, None)])                    # no name: GLTF
    inter = np.zeros((8, 6), np.float32)
    inter[:, :3] = np.array(np.meshgrid([0, 1], [0, 1], [0, 1])).reshape(3, -1).T
    stride_prim = {"attributes": {"POSITION": w.accessor(inter, 5126, "VEC3", stride=24)},
                   "indices": w.accessor(np.array([0, 1, 2, 1, 3, 2], np.uint32), 5125, "SCALAR")}
    w.h["accessors"][stride_prim["attributes"]["POSITION"]]["count"] = 8
    strided = w.mesh([stride_prim], "sofa_3")
    theta = 0.3
    near = np.eye(4)
    near[:3, :3] = [[np.cos(theta), 0, np.sin(theta)], [0, 1, 0], [-np.sin(theta), 0, np.cos(theta)]]
    near[:3, :3] += 1e-7                                              # repaired by trimesh's fix_rigid
    near[:3, 3] = [0.5, 0.0, -2.0]
    leaf = [w.node(name="chair", mesh=chair), w.node(name="chair", mesh=small), w.node(mesh=plain),
            w.node(name="", mesh=chair), w.node(name="world", mesh=multi), w.node(name="chair_1", mesh=strided),
            w.node(name="lamp", mesh=multi, scale=[1.0, 2.5, 1.0]),
            w.node(name="tilted", mesh=chair, matrix=list(near.T.ravel()))]
    inner = w.node(name="group", children=leaf[3:6], translation=[1.0, 0.0, 2.0],
                   rotation=[0.0, 0.3826834, 0.0, 0.9238795])
    root = w.node(name="root", children=[leaf[0], leaf[1], leaf[2], inner, leaf[6], leaf[7]],
                  matrix=[1, 0, 0, 0, 0, 0, -1, 0, 0, 1, 0, 0, 0.25, 0.5, 0.75, 1])
    w.node(name="outside", mesh=chair)
    w.h["scenes"] = [{"nodes": [w.node(name="other", mesh=chair)]}, {"nodes": [root]}]
    w.h["scene"] = 1
    return w


def test_tricky_glb_reads_as_trimesh_reads_it(tmp_path):
    path = tricky().glb(tmp_path / "tricky.glb")
    assert read_nodes(path) is not None                  # read here, not left to trimesh
    nodes = assert_same(path)
    assert [(n.node, n.geometry, n.material) for n in nodes] == [     # trimesh's names and depth-first order
        ("tilted", "chair", "Wood"), ("lamp_1", "table", "Wood"), ("lamp_2", "table_1", ""), ("lamp_3", "table_2", ""),
        ("chair_2", "sofa_3", ""), ("world_2", "table", "Wood"), ("world_1_3", "table_1", ""),
        ("world_1_4", "table_2", ""), ("geometry_1", "chair", "Wood"), ("2", "GLTF", ""), ("chair_1", "chair_1", "Wood"),
        ("chair", "chair", "Wood")]


@pytest.mark.parametrize("external", [False, True])
def test_gltf_with_data_uri_or_external_buffer(tmp_path, external):
    path = tricky().gltf(tmp_path / "tricky.gltf", external)
    assert read_nodes(path) is not None
    assert_same(path, up="z")


def test_files_left_to_trimesh_read_the_same(tmp_path):
    cases = {}
    w = tricky()
    w.h["extensionsRequired"] = ["KHR_mesh_quantization"]
    cases["required"] = w
    w = tricky()
    w.h["nodes"].append({"name": "cam", "camera": 0})
    w.h["cameras"] = [{"type": "perspective", "perspective": {"yfov": 1.0, "znear": 0.1}}]
    w.h["scenes"][1]["nodes"].append(len(w.h["nodes"]) - 1)
    cases["camera"] = w
    w = tricky()
    w.h["meshes"][0]["primitives"][0]["mode"] = 5                     # a triangle strip
    cases["strip"] = w
    for name, w in cases.items():
        path = w.glb(tmp_path / f"{name}.glb")
        assert read_nodes(path) is None, name
        assert_same(path)


def test_a_file_left_to_trimesh_is_refused_before_its_buffers_are_read(tmp_path, monkeypatch):
    """Required extensions are seen in the header: no external buffer is opened (trimesh reads the file
    again anyway)."""
    from somgen.scene import gltf_read

    w = tricky()
    w.h["extensionsRequired"] = ["KHR_draco_mesh_compression"]
    path = w.gltf(tmp_path / "draco.gltf", external=True)
    opened: list = []
    monkeypatch.setattr(gltf_read, "_uri", lambda b, folder: opened.append(b) or b"")
    assert read_nodes(path) is None and opened == []


def test_a_percent_encoded_buffer_uri_is_read(tmp_path):
    w = tricky()
    path = w.gltf(tmp_path / "t.gltf", external=True)
    (tmp_path / "data.bin").rename(tmp_path / "my data.bin")
    h = json.loads(path.read_text())
    h["buffers"][0]["uri"] = "my%20data.bin"
    path.write_text(json.dumps(h))
    ours = read_nodes(path)
    assert ours is not None and len(ours) == 12


def test_a_broken_file_is_reported_by_trimeshs_reader(tmp_path):
    path = tmp_path / "broken.glb"
    path.write_bytes(b"glTF\x02\0\0\0garbage")
    with pytest.raises(Exception, match="cannot read the mesh"):
        list(gltf.iter_nodes(path, "y"))


def test_a_fifo_is_refused_not_read(tmp_path):
    """The reader never opens what is not a regular file (reading a FIFO without a writer blocks forever)."""
    import os

    fifo = tmp_path / "scene.glb"
    os.mkfifo(fifo)
    with pytest.raises(SomgenError, match="is a FIFO, not a regular scene file"):
        list(gltf.iter_nodes(fifo, "y"))


def test_unique_name_is_trimeshs_rule():
    counts: dict = {}
    taken = {"a", "a_1", "b_7"}
    assert unique_name("c", taken, counts) == "c"
    assert unique_name("a", taken, counts) == "a_2"
    assert unique_name("b_7", taken, counts) == "b_8"
    assert unique_name("", taken, counts) == "geometry_1"


@pytest.mark.skipif(not (SHARED / "morse" / "indoor-1.glb").is_file(), reason="shared data not found")
def test_morse_indoor_building_reads_as_trimesh_reads_it():
    path = SHARED / "morse" / "indoor-1.glb"
    assert read_nodes(path) is not None                  # its FB_ngon_encoding hints do not send it to trimesh
    assert len(assert_same(path, up="z")) == 48


def test_a_synthetic_house_reads_as_trimesh_reads_it(tmp_path):
    from somgen.scene.synth import synth_house

    path = tmp_path / "h" / "h.glb"
    synth_house(seed=3, out=path)
    assert read_nodes(path) is not None
    assert len(assert_same(path)) > 20


def test_loading_a_named_node_glb_imports_neither_trimesh_nor_scipy(tmp_path):
    """The point of the reader (docs/build-som.md): a build of such a scene does not pay for trimesh's and
    SciPy's imports. Checked in a fresh interpreter."""
    import subprocess
    import sys

    from somgen.scene.synth import synth_house

    path = tmp_path / "h" / "h.glb"
    synth_house(seed=1, out=path)
    code = ("import sys; from somgen.scene.load import load_scene; m = load_scene(sys.argv[1]); "
            "print(len(m.faces), sorted({n.split('.')[0] for n in sys.modules} & {'trimesh', 'scipy'}))")
    out = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True, check=True,
                         timeout=120).stdout.split()
    assert int(out[0]) > 0 and out[1:] == ["[]"]


def test_concatenate_shifts_narrow_indices_in_int64():
    """Parts whose faces are uint8 / uint16 (as glTF stores small meshes' indices) are shifted by the vertices
    before them in int64, past 256 and 65,536 (numpy 1.x would add them in their own dtype and wrap)."""
    v8, v16 = np.zeros((250, 3), np.float32), np.zeros((66000, 3), np.float32)
    parts = [(v8, np.array([[0, 1, 249]], np.uint8)), (v16, np.array([[5, 6, 65535]], np.uint16)),
             (v8[:10], np.array([[7, 8, 9]], np.uint8)), (np.zeros((3, 3)), np.array([[0, 1, 2]], np.uint32))]
    vertices, faces, part = gltf.concatenate(parts)
    assert vertices.dtype == np.float64 and len(vertices) == 250 + 66000 + 10 + 3
    assert faces.dtype == np.int64
    assert faces.tolist() == [[0, 1, 249], [255, 256, 65785], [66257, 66258, 66259], [66260, 66261, 66262]]
    assert part.tolist() == [0, 1, 2, 3]
