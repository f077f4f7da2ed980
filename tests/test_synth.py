"""Synthetic houses: determinism, the three label forms agreeing with the truth, plausible layouts."""
from __future__ import annotations

import csv
import itertools
import json
import time
from collections import Counter
from pathlib import Path

import cv2
import numpy as np
import pytest
import trimesh

import somgen
from somgen import LabelMapper, MapGrid, SomgenError, load_preset
from somgen.scene.synth import REQUIRED_CLASSES, house_grid, read_truth, synth_house, truth_masks
from somgen.scene.synth.export import hm3d_color, load_glb
from somgen.scene.synth.model import polygon_inside, rects_overlap
from somgen.kernels import disk
from somgen.scene.synth.ply import ply_bytes, read_ply

from cli_helpers import run_cli

PRESET = load_preset("mp3d")
TSV = Path(somgen.__file__).parent / "data/labels/category_mapping.tsv"
#: Classes that are not furniture standing on the floor (structure, mounted things, lamps).
NOT_FURNITURE = {"wall", "floor", "ceiling", "window", "door", "stairs", "railing", "picture", "mirror", "towel", "lighting"}


@pytest.fixture(scope="module")
def one(tmp_path_factory):
    return synth_house(seed=0, storeys=1, out=tmp_path_factory.mktemp("one") / "house.glb")


@pytest.fixture(scope="module")
def two(tmp_path_factory):
    return synth_house(seed=1, storeys=2, out=tmp_path_factory.mktemp("two") / "duplex.glb")


@pytest.fixture(scope="module")
def more():
    """A few more houses in memory, for the layout checks."""
    return [synth_house(seed=s, storeys=st) for s, st in ((2, 1), (3, 1), (4, 2), (5, 2))]


def _houses(one, two, more):
    return [one, two, *more]


def _tree(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _tsv() -> dict[str, tuple[int, int, str]]:
    out = {}
    with open(TSV, encoding="utf-8") as fh:
        for row in csv.DictReader(fh, delimiter="\t"):
            out.setdefault(row["raw_category"], (int(row["index"]), int(row["mpcat40index"] or -1), row["mpcat40"]))
    return out


def _parse_house(path: Path) -> dict[str, list[list[str]]]:
    lines = path.read_text().splitlines()
    assert lines[0] == "ASCII 1.1"
    records: dict[str, list[list[str]]] = {}
    for line in lines[1:]:
        tok = line.split()
        records.setdefault(tok[0], []).append(tok)
    return records


def _to_world(zup: np.ndarray) -> np.ndarray:
    """Habitat's rule for Z-up files: (x, y, z) -> (x, z, -y)."""
    return np.stack([zup[:, 0], zup[:, 2], -zup[:, 1]], axis=1)


# ---------------------------------------------------------------------------------------------- files

def test_file_layout(one):
    folder = one.path.parent
    names = sorted(_tree(folder))
    assert names == ["house.glb", "house.truth.json", "house_gibson/house.glb", "house_gibson/house.scn",
                     "house_gibson/house_semantic.ply", "house_hm3d/house.basis.glb",
                     "house_hm3d/house.semantic.glb", "house_hm3d/house.semantic.txt", "house_mp3d/house.glb", "house_mp3d/house.house", "house_mp3d/house_semantic.ply"]
    truth = read_truth(one.truth_path)
    assert truth["files"]["mp3d_ply"] == "house_mp3d/house_semantic.ply"
    assert truth == json.loads(json.dumps(one.truth))


def test_same_seed_same_bytes_other_seed_differs(one, tmp_path):
    again = synth_house(seed=0, storeys=1, out=tmp_path / "a" / "house.glb")
    assert _tree(again.path.parent) == _tree(one.path.parent)
    other = synth_house(seed=7, storeys=1, out=tmp_path / "b" / "house.glb")
    assert other.path.read_bytes() != one.path.read_bytes()
    assert other.truth_path.read_bytes() != one.truth_path.read_bytes()


@pytest.mark.slow
def test_same_bytes_in_another_process_with_other_hash_seed(one, tmp_path):
    import os
    import subprocess
    import sys

    env = dict(os.environ, PYTHONHASHSEED="12345")
    subprocess.run([sys.executable, "-m", "somgen.cli", "synth", "--seed", "0", "--out", str(tmp_path / "house.glb")],
                   check=True, env=env, capture_output=True)
    assert _tree(tmp_path) == _tree(one.path.parent)


def test_name_overrides_stem(tmp_path):
    house = synth_house(seed=2, out=tmp_path / "x.glb", name="scan")
    assert house.path.name == "x.glb" and house.mp3d_house == tmp_path / "scan_mp3d" / "scan.house"
    assert house.mp3d_house.read_text().splitlines()[1].split()[1] == "scan"


# ---------------------------------------------------------------------------------------------- label forms

def test_glb_nodes_are_labels_that_map_to_their_class(one, two):
    mapper = LabelMapper("mp3d")
    for house in (one, two):
        scene = trimesh.load(house.path, force="scene")
        truth = {o["name"]: o for o in house.truth["objects"]}
        assert set(scene.graph.nodes_geometry) == set(truth)
        assert set(scene.geometry) == set(truth)
        for name, o in truth.items():
            assert mapper(name) == PRESET.index(o["class"]) == o["class_index"], name
            assert name == f"{o['class']}_{o['instance_id']}"
            geom = scene.geometry[name]
            assert len(geom.faces) == o["faces"]
            np.testing.assert_allclose(geom.bounds[0], o["bbox_min"], atol=1e-5)
            np.testing.assert_allclose(geom.bounds[1], o["bbox_max"], atol=1e-5)
        assert not mapper.unknown


def test_raw_names_are_matterport_categories_of_the_right_class(one, two):
    table, mapper = _tsv(), LabelMapper("mp3d")
    for house in (one, two):
        for o in house.truth["objects"]:
            assert o["raw_name"] in table, o["raw_name"]
            assert table[o["raw_name"]][1] == PRESET.index(o["class"]), o["raw_name"]
            assert mapper(o["raw_name"]) == PRESET.index(o["class"]), o["raw_name"]


def test_expected_classes_present(one, two, more):
    for house in _houses(one, two, more):
        present = {o["class"] for o in house.truth["objects"]}
        assert set(REQUIRED_CLASSES) <= present
        assert len(present) >= 20
        if len(house.storeys) == 2:
            assert {"stairs", "railing"} <= present


def test_mp3d_house_and_ply_agree_with_truth(one, two):
    table = _tsv()
    for house in (one, two):
        objs = house.truth["objects"]
        rec = _parse_house(house.mp3d_house)
        h = rec["H"][0]
        assert len(h) == 29 and h[1] == house.name
        assert [int(v) for v in h[7:13]] == [len(objs), len(objs), len(rec["C"]), len(rec["R"]), 0, len(house.storeys)]
        assert [int(r[1]) for r in rec["L"]] == list(range(len(house.storeys)))
        assert {len(r) for r in rec["L"]} == {18} and {len(r) for r in rec["R"]} == {20}
        regions = {int(r[1]): int(r[2]) for r in rec["R"]}
        assert sorted(regions) == list(range(len(rec["R"])))
        cats = []
        for k, c in enumerate(rec["C"]):
            assert len(c) == 11 and int(c[1]) == k
            raw = c[3].replace("#", " ")
            assert table[raw] == (int(c[2]), int(c[4]), c[5])
            cats.append((raw, int(c[4]), c[5]))
        assert len(rec["O"]) == len(objs) == len(rec["E"])
        for o, rec_o, rec_e in zip(objs, rec["O"], rec["E"]):
            assert len(rec_o) == 24 and len(rec_e) == 19
            assert int(rec_o[1]) == o["instance_id"] and int(rec_o[2]) == o["region"]
            assert o["region"] == -1 or regions[o["region"]] == o["storey"]
            raw, mp_idx, mp_name = cats[int(rec_o[3])]
            assert (raw, mp_idx, mp_name) == (o["raw_name"], PRESET.index(o["class"]), o["class"])
            centre = _to_world(np.array([[float(v) for v in rec_o[4:7]]]))[0]
            np.testing.assert_allclose(centre, (np.array(o["bbox_min"]) + np.array(o["bbox_max"])) / 2, atol=1e-5)
            a0, a1 = np.array(rec_o[7:10], float), np.array(rec_o[10:13], float)
            assert abs(a0 @ a1) < 1e-6 and np.allclose(np.cross(a0, a1), [0, 0, 1], atol=1e-6)
            assert int(rec_e[2]) == o["instance_id"] and int(rec_e[3]) == o["instance_id"]
        ply = read_ply(house.mp3d_ply)
        oid = ply["face"]["object_id"]
        assert Counter(oid.tolist()) == {o["instance_id"]: o["faces"] for o in objs}
        verts = _to_world(np.stack([ply["vertex"][k] for k in "xyz"], axis=1).astype(np.float64))
        tri = verts[ply["face"]["vertex_indices"]]
        for o in objs:
            pts = tri[oid == o["instance_id"]].reshape(-1, 3)
            np.testing.assert_allclose(pts.min(axis=0), o["bbox_min"], atol=1e-5)
            np.testing.assert_allclose(pts.max(axis=0), o["bbox_max"], atol=1e-5)
        glb = load_glb(house.mp3d_glb.read_bytes())
        (mesh,) = glb.geometry.values()
        np.testing.assert_allclose(mesh.vertices, np.stack([ply["vertex"][k] for k in "xyz"], axis=1), atol=1e-6)


def test_ply_reads_back_with_trimesh(one):
    ply = read_ply(one.mp3d_ply)
    mesh = trimesh.load(one.mp3d_ply, process=False)
    np.testing.assert_array_equal(mesh.faces, ply["face"]["vertex_indices"])
    np.testing.assert_allclose(mesh.vertices[:, 2], ply["vertex"]["z"])
    raw = mesh.metadata["_ply_raw"]["face"]["data"]["object_id"]
    np.testing.assert_array_equal(np.asarray(raw).ravel(), ply["face"]["object_id"])


def test_ply_writer_round_trip_and_ascii_reader(tmp_path):
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], np.float32)
    f = np.array([[0, 1, 2], [0, 2, 3]])
    col = np.array([[255, 0, 0], [0, 255, 0], [0, 0, 255], [1, 2, 3]], np.uint8)
    (tmp_path / "m.ply").write_bytes(ply_bytes(v, col, f, np.array([7, -1])))
    back = read_ply(tmp_path / "m.ply")
    np.testing.assert_array_equal(back["face"]["object_id"], [7, -1])
    np.testing.assert_array_equal(back["face"]["vertex_indices"], f)
    np.testing.assert_array_equal(back["vertex"]["blue"], col[:, 2])
    ascii_ply = ("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
                 "element face 1\nproperty list uchar int vertex_indices\nproperty int object_id\nend_header\n"
                 "0 0 0\n1 0 0\n0 1 0\n3 0 1 2 5\n")
    (tmp_path / "a.ply").write_text(ascii_ply)
    back = read_ply(tmp_path / "a.ply")
    assert back["face"]["object_id"].tolist() == [5] and back["face"]["vertex_indices"].tolist() == [[0, 1, 2]]
    (tmp_path / "bad.ply").write_text("nope")
    with pytest.raises(SomgenError, match="not a PLY"):
        read_ply(tmp_path / "bad.ply")


def test_hm3d_txt_and_glb_agree_with_truth(one, two):
    mapper = LabelMapper("mp3d")
    for house in (one, two):
        objs = house.truth["objects"]
        lines = house.hm3d_txt.read_text().splitlines()
        assert lines[0] == "HM3D Semantic Annotations"
        colour_to_id, parsed = {}, {}
        for line in lines[1:]:
            head, name, tail = line.split('"')
            sid, hexcol = head.rstrip(",").split(",")
            parsed[int(sid)] = (hexcol, name, int(tail.lstrip(",")))
            colour_to_id[int(hexcol, 16)] = int(sid)
        assert len(parsed) == len(objs) == len(colour_to_id)
        for o in objs:
            hexcol, name, region = parsed[o["hm3d_id"]]
            assert o["hm3d_id"] == o["instance_id"] + 1
            assert hexcol == o["hm3d_color"] == "%02X%02X%02X" % hm3d_color(o["hm3d_id"]) != "000000"
            assert name == o["raw_name"] and region == o["region"]
            assert mapper(name) == PRESET.index(o["class"])
        glb = load_glb(house.hm3d_glb.read_bytes())
        (mesh,) = glb.geometry.values()
        rgb = mesh.visual.vertex_colors[:, :3].astype(np.int64)
        face_rgb = rgb[mesh.faces]
        assert np.all(face_rgb == face_rgb[:, :1])
        code = face_rgb[:, 0, 0] << 16 | face_rgb[:, 0, 1] << 8 | face_rgb[:, 0, 2]
        ids = np.array([colour_to_id[c] for c in code.tolist()])
        assert Counter(ids.tolist()) == {o["hm3d_id"]: o["faces"] for o in objs}
        world = _to_world(np.asarray(mesh.vertices, np.float64))[mesh.faces]
        for o in objs[::7]:
            pts = world[ids == o["hm3d_id"]].reshape(-1, 3)
            np.testing.assert_allclose(pts.min(axis=0), o["bbox_min"], atol=1e-5)


def test_labelled_mesh_matches_truth(two):
    mesh = two.to_labelled_mesh()
    per_class = Counter()
    for o in two.truth["objects"]:
        per_class[o["class"]] += o["faces"]
    assert mesh.face_counts() == dict(per_class)
    assert [lv.floor_y for lv in mesh.levels] == [0.0, 3.0]
    assert set(np.unique(mesh.face_instance)) == {o["instance_id"] for o in two.truth["objects"]}


# ---------------------------------------------------------------------------------------------- layout

def test_sizes_rooms_and_walls(one, two, more):
    for house in _houses(one, two, more):
        for storey in house.truth["storeys"]:
            rooms = storey["rooms"]
            assert 4 <= len(rooms) <= 7
            area = sum((r["polygon"][2][0] - r["polygon"][0][0]) * (r["polygon"][2][1] - r["polygon"][0][1]) for r in rooms)
            assert 50 <= area <= 150
        walls = [o for o in house.truth["objects"] if o["kind"] == "wall"]
        for w in walls:
            size = np.array(w["bbox_max"]) - np.array(w["bbox_min"])
            assert 0.1 - 1e-6 <= min(size[0], size[2]) <= 0.2 + 1e-6
            assert size[1] == pytest.approx(2.6)


def _floor_furniture(house):
    return [o for o in house.objects if o.cls not in NOT_FURNITURE and o.support is None
            and o.bbox()[0][1] < house.storeys[o.storey].floor_y + 0.05]


def test_no_furniture_overlaps_another_or_a_wall(one, two, more):
    for house in _houses(one, two, more):
        items = _floor_furniture(house)
        assert len(items) >= 15
        for a, b in itertools.combinations(items, 2):
            assert a.storey != b.storey or not rects_overlap(a.footprint(), b.footprint()), (a.name, b.name)
        walls = [o for o in house.objects if o.cls == "wall" and o.bbox()[0][1] < house.storeys[o.storey].floor_y + 1.5]
        for a in items + [o for o in house.objects if o.cls in ("door", "stairs")]:
            for w in walls:
                assert a.storey != w.storey or not rects_overlap(a.footprint(), w.footprint()), (a.name, w.name)


def test_supported_objects_rest_inside_their_support(one, two, more):
    for house in _houses(one, two, more):
        sofas = house.by_class("sofa")
        assert sofas
        for sofa in sofas:
            cushions = [o for o in house.objects if o.support == sofa.instance_id]
            assert len(cushions) >= 2 and {c.cls for c in cushions} == {"cushion"}
        beds = house.by_class("bed")
        assert all(any(o.cls == "cushion" and o.support == b.instance_id for o in house.objects) for b in beds)
        for o in house.objects:
            if o.support is None:
                continue
            base = house.objects[o.support]
            assert o.cls in ("cushion", "sink", "tv_monitor") and base.cls in ("sofa", "bed", "counter", "furniture")
            assert polygon_inside(o.footprint(), base.footprint()), (o.name, base.name)
            lo, _ = o.bbox()
            blo, bhi = base.bbox()
            assert blo[1] + 0.3 < lo[1] <= bhi[1] + 1e-6, (o.name, base.name)


def test_dining_tables_have_chairs_around_them_facing_them(two, more):
    tables = [(h, t) for h in (two, *more) for t in h.objects if t.kind == "dining_table"]
    assert tables
    for house, table in tables:
        tpoly = table.footprint()
        centre = tpoly.mean(axis=0)
        chairs = [c for c in house.objects if c.kind == "dining_chair" and c.storey == table.storey
                  and np.linalg.norm(c.footprint().mean(axis=0) - centre) < 1.5]
        assert len(chairs) == 4
        for chair in chairs:
            cpoly = chair.footprint()
            assert not rects_overlap(cpoly, tpoly) and rects_overlap(cpoly, _grown(tpoly, 0.1))
            front = np.array([np.sin(chair.yaw), np.cos(chair.yaw)])
            assert front @ (centre - cpoly.mean(axis=0)) > 0


def _grown(poly: np.ndarray, by: float) -> np.ndarray:
    """The axis-aligned box of ``poly`` grown by ``by`` on every side."""
    lo, hi = poly.min(axis=0) - by, poly.max(axis=0) + by
    return np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])


def test_furniture_footprints_are_at_least_30cm(one, two, more):
    for house in _houses(one, two, more):
        for o in house.objects:
            if o.cls in NOT_FURNITURE:
                continue
            lo, hi = o.local_box
            assert min(hi[0] - lo[0], hi[2] - lo[2]) >= 0.3 - 1e-9, o.name


def test_doors_are_gaps_of_at_least_80cm_with_a_lintel(one, two, more):
    for house in _houses(one, two, more):
        for storey in house.storeys:
            assert len(storey.openings) >= len(storey.rooms) - 1
            floor_walls = [o for o in house.objects if o.storey == storey.index and o.cls == "wall"
                           and o.bbox()[0][1] < storey.floor_y + 1.5]
            lintels = [o for o in house.objects if o.storey == storey.index and o.kind == "lintel"]
            for x0, z0, x1, z1 in storey.openings:
                assert max(x1 - x0, z1 - z0) >= 0.8
                gap = np.array([[x0, z0], [x1, z0], [x1, z1], [x0, z1]])
                assert not any(rects_overlap(gap, w.footprint(), tol=1e-4) for w in floor_walls)
                assert any(polygon_inside(gap, lt.footprint(), tol=1e-4) and lt.bbox()[0][1] >= storey.floor_y + 2.0
                           for lt in lintels)
        assert house.by_class("door")


def test_free_floor_is_connected_for_an_agent_of_radius_10cm(one, two, more):
    kernel = disk(0.1 / 0.05)   # the one disk kernel, radius 2 cells = 0.1 m
    for house in _houses(one, two, more):
        grid = house_grid(house, resolution=0.05)
        for storey in house.storeys:
            masks = truth_masks(house, grid, storey.index)
            eroded = cv2.erode(masks["free"].astype(np.uint8), kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0)
            n, labels = cv2.connectedComponents(eroded, connectivity=8)
            assert n == 2, f"{house.name} storey {storey.index}: {n - 1} pieces"
            for room in storey.rooms:
                x0, z0, x1, z1 = room.rect
                r0, c0 = grid.world_to_cell(x0, z0)
                r1, c1 = grid.world_to_cell(x1, z1)
                assert labels[r0:r1, c0:c1].any(), room
            for x0, z0, x1, z1 in storey.openings:
                r, c = grid.world_to_cell((x0 + x1) / 2, (z0 + z1) / 2)
                assert labels[r, c] == 1


def test_mounted_things(one, two):
    for house in (one, two):
        for o in house.truth["objects"]:
            fy = house.truth["storeys"][o["storey"]]["floor_y"]
            lo, hi = np.array(o["bbox_min"]), np.array(o["bbox_max"])
            if o["class"] == "window":
                assert lo[1] - fy >= 0.8 and min(hi[0] - lo[0], hi[2] - lo[2]) <= 0.05
            if o["class"] == "picture":
                assert lo[1] - fy >= 1.0 and min(hi[0] - lo[0], hi[2] - lo[2]) <= 0.05
            if o["class"] == "lighting":
                assert hi[1] == pytest.approx(house.truth["storeys"][o["storey"]]["ceiling_y"])
        assert house.by_class("window") and house.by_class("picture") and house.by_class("lighting")


def test_two_storeys_have_stairs_a_hole_and_furniture_on_both(two):
    (stairs,) = two.by_class("stairs")
    lo, hi = stairs.bbox()
    assert stairs.storey == 0 and lo[1] == pytest.approx(0.0) and hi[1] == pytest.approx(two.storeys[1].floor_y) == 3.0
    assert len(stairs.lo) >= 10
    (hole,) = two.storeys[1].holes
    hole_poly = np.array([[hole[0], hole[1]], [hole[2], hole[1]], [hole[2], hole[3]], [hole[0], hole[3]]])
    assert polygon_inside(stairs.footprint(), hole_poly, tol=1e-6) and polygon_inside(hole_poly, stairs.footprint(), tol=1e-6)
    slabs = [o for o in two.objects if (o.cls, o.storey) in (("floor", 1), ("ceiling", 0))]
    assert len(slabs) == 2
    for slab in slabs:
        for blo, bhi in zip(slab.lo, slab.hi):
            box = np.array([[blo[0], blo[2]], [bhi[0], blo[2]], [bhi[0], bhi[2]], [blo[0], bhi[2]]])
            assert not rects_overlap(box, hole_poly), slab.name
    grid = house_grid(two)
    m0, m1 = truth_masks(two, grid, 0), truth_masks(two, grid, 1)
    r0, c0 = grid.world_to_cell(*hole[:2])
    r1, c1 = grid.world_to_cell(*hole[2:])
    assert not m1["inside"][r0 + 1:r1, c0 + 1:c1].any()
    assert m0["classes"]["stairs"][r0 + 1:r1, c0 + 1:c1].all()
    for k in (0, 1):
        assert len([o for o in _floor_furniture(two) if o.storey == k]) >= 8
    assert "railing" in m1["classes"]


def test_truth_masks_rasterise_exactly():
    grid = MapGrid(0.0, 0.0, 0.05, (40, 40))
    box = {"storey": 0, "class": "sofa", "bbox_min": [0.5, 0.0, 0.5], "bbox_max": [1.0, 0.8, 1.0],
           "footprint": [[0.5, 0.5], [1.0, 0.5], [1.0, 1.0], [0.5, 1.0]]}
    lamp = {"storey": 0, "class": "lighting", "bbox_min": [0.2, 2.4, 0.2], "bbox_max": [0.6, 2.6, 0.6],
            "footprint": [[0.2, 0.2], [0.6, 0.2], [0.6, 0.6], [0.2, 0.6]]}
    rug = {"storey": 0, "class": "floor", "bbox_min": [0.0, 0.0, 0.0], "bbox_max": [2.0, 0.1, 2.0],
           "footprint": [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]]}
    walls = [{"storey": 0, "class": "wall", "bbox_min": [0, 0, 0], "bbox_max": [2, 2.6, 0.1],
              "footprint": [[0, 0], [2, 0], [2, 0.1], [0, 0.1]]},
             {"storey": 0, "class": "wall", "bbox_min": [0, 0, 0], "bbox_max": [0.1, 2.6, 2],
              "footprint": [[0, 0], [0.1, 0], [0.1, 2], [0, 2]]}]
    turned = {"storey": 0, "class": "plant", "bbox_min": [1.3, 0, 1.3], "bbox_max": [1.7, 1.0, 1.7],
              "footprint": [[1.5, 1.3], [1.7, 1.5], [1.5, 1.7], [1.3, 1.5]]}
    truth = {"storeys": [{"index": 0, "floor_y": 0.0, "ceiling_y": 2.6, "free_space": {
        "rooms": [[[0.1, 0.1], [1.1, 0.1], [1.1, 1.1], [0.1, 1.1]]], "openings": [[[1.1, 0.5], [1.2, 0.5], [1.2, 1.0], [1.1, 1.0]]],
        "holes": [[[0.1, 0.1], [0.3, 0.1], [0.3, 0.3], [0.1, 0.3]]]}}], "objects": [box, lamp, rug, *walls, turned]}
    m = truth_masks(truth, grid, 0)
    assert set(m["classes"]) == {"sofa", "wall", "plant"}
    assert m["classes"]["sofa"].sum() == 100 and m["classes"]["sofa"][10:20, 10:20].all()
    assert m["wall"].sum() == 40 * 2 + 40 * 2 - 4          # the overlapping corner is kept, not cancelled
    assert 30 <= m["classes"]["plant"].sum() <= 34           # a 0.08 m2 diamond at 0.0025 m2 per cell
    assert m["inside"].sum() == 400 + 20 - 16
    assert m["free"].sum() == 400 + 20 - 16 - 100
    with pytest.raises(SomgenError, match="no storey 3"):
        truth_masks(truth, grid, 3)


def test_read_truth_rejects_other_files(tmp_path):
    (tmp_path / "x.json").write_text('{"format": "other"}')
    with pytest.raises(SomgenError, match="not a somgen-synth-truth"):
        read_truth(tmp_path / "x.json")
    (tmp_path / "y.json").write_text("{")
    with pytest.raises(SomgenError, match="cannot read"):
        read_truth(tmp_path / "y.json")


def test_synthesis_is_fast(tmp_path):
    start = time.process_time()
    synth_house(seed=11, storeys=2, out=tmp_path / "h.glb")
    assert time.process_time() - start < 1.0


# ---------------------------------------------------------------------------------------------- CLI

def test_cli_writes_the_files(capsys, tmp_path):
    code, out, err = run_cli(capsys, "synth", "--seed", "4", "--storeys", "2", "--out", tmp_path / "h" / "home.glb")
    assert code == 0, err
    assert "home.glb" in out and "2 storey" in out
    truth = read_truth(tmp_path / "h" / "home.truth.json")
    assert truth["seed"] == 4 and truth["storey_count"] == 2
    assert (tmp_path / "h" / "home_mp3d" / "home_semantic.ply").is_file()
    assert (tmp_path / "h" / "home_hm3d" / "home.semantic.txt").is_file()


@pytest.mark.parametrize("bad, message", [("afile/sub/h.glb", "cannot create the folder"), ("h.txt", "must be a .glb"),
                                          ("new/my house.glb", "has spaces")])
def test_cli_bad_out_is_one_line_error(capsys, tmp_path, bad, message):
    (tmp_path / "afile").write_text("x")
    code, out, err = run_cli(capsys, "synth", "--out", tmp_path / bad)
    assert code == 1
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("somgen: error: ") and message in lines[0]
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["afile"]


def test_cli_usage_error_for_storeys(capsys, tmp_path):
    code, _, err = run_cli(capsys, "synth", "--storeys", "3", "--out", tmp_path / "h.glb")
    assert code == 2 and "--storeys" in err
