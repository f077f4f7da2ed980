"""load_scene: every form, auto-detection, frames, label mapping, sidecar levels and bad inputs."""
from __future__ import annotations

import json
import time

import numpy as np
import pytest
import trimesh

from somgen import SomgenError, load_preset, load_scene
from test_scene_helpers import (ROOM, box, box_quads, hm3d_glb, merged, named_glb, write_all_forms, write_house, write_ply,
                                write_polygon_ply, y_to_z)

MP3D = load_preset("mp3d")


def cls(name: str) -> int:
    return MP3D.index(name)


def counts_by_class(mesh) -> dict[str, int]:
    return mesh.face_counts()


# ------------------------------------------------------------------ named nodes
def test_named_nodes_map_names_and_apply_node_transforms(tmp_path):
    boxes = [("IKEA_chair_PELLO", "chair", (0, 0, 0), (1, 1, 1)), ("Sofa.003", "sofa", (2, 0, 0), (4, 1, 1)),
             ("IfcFurniture|Armchair", "chair", (0, 0, 2), (1, 1, 3)), ("sofa_3", "sofa", (2, 0, 2), (3, 1, 3)),
             ("xyzzy_thing", "", (5, 0, 0), (6, 1, 1))]
    path = named_glb(tmp_path / "s.glb", boxes, transform_offset=(10.0, 0.0, 0.0))
    mesh = load_scene(path)
    assert mesh.report["form"] == "named-nodes"
    assert mesh.report["faces"] == 60
    assert counts_by_class(mesh) == {"chair": 24, "sofa": 24, "unlabeled": 12}
    assert mesh.report["unknown_labels"] == {"xyzzy_thing": 12}
    assert len(np.unique(mesh.face_instance)) == 5
    by_name = {v: k for k, v in mesh.instance_names.items()}
    pello = mesh.vertices[np.unique(mesh.faces[mesh.face_instance == by_name["IKEA_chair_PELLO"]])]
    np.testing.assert_allclose(pello.min(axis=0), [10, 0, 0], atol=1e-6)
    np.testing.assert_allclose(pello.max(axis=0), [11, 1, 1], atol=1e-6)
    assert set(mesh.face_class[mesh.face_instance == by_name["IfcFurniture|Armchair"]]) == {cls("chair")}


def test_named_nodes_fall_back_to_material_name(tmp_path):
    boxes = [("Cube.003", "", (0, 0, 0), (1, 1, 1)), ("floor_0", "floor", (0, -0.1, 0), (3, 0, 3))]
    mesh = load_scene(named_glb(tmp_path / "m.glb", boxes, materials={"Cube.003": "Wood_Chair"}))
    assert counts_by_class(mesh) == {"chair": 12, "floor": 12}
    assert "Wood_Chair" in mesh.instance_names.values()


def test_obj_objects_are_nodes_and_up_override(tmp_path):
    scene = trimesh.Scene()
    for name, lo, hi in [("sofa_1", (0, 0, 0), (2, 1, 1)), ("table_2", (3, 0, 0), (4, 1, 1))]:
        v, f = box(lo, hi)
        scene.add_geometry(trimesh.Trimesh(v, f, process=False), node_name=name, geom_name=name)
    path = tmp_path / "s.obj"
    scene.export(path)
    mesh = load_scene(path)
    assert counts_by_class(mesh) == {"sofa": 12, "table": 12}
    assert mesh.report["up"] == "y"
    np.testing.assert_allclose(mesh.bounds, [[0, 0, 0], [4, 1, 1]], atol=1e-6)
    z = load_scene(path, up="z")
    np.testing.assert_allclose(z.bounds, [[0, 0, -1], [4, 1, 0]], atol=1e-6)


def test_rules_win_over_names(tmp_path):
    rules = tmp_path / "rules.txt"
    rules.write_text("xyzzy -> bed\nsofa -> chair\n")
    boxes = [("xyzzy_thing", "", (0, 0, 0), (1, 1, 1)), ("sofa_3", "", (2, 0, 0), (3, 1, 1))]
    mesh = load_scene(named_glb(tmp_path / "r.glb", boxes), labels=rules)
    assert counts_by_class(mesh) == {"bed": 12, "chair": 12}
    assert mesh.report["unknown_labels"] == {}


def test_gibson_preset(tmp_path):
    boxes = [("sofa_3", "", (0, 0, 0), (1, 1, 1)), ("chair_1", "", (2, 0, 0), (3, 1, 1))]
    mesh = load_scene(named_glb(tmp_path / "g.glb", boxes), preset="gibson")
    assert mesh.preset.name == "gibson"
    assert counts_by_class(mesh) == {"couch": 12, "chair": 12}


# ------------------------------------------------------------------ Matterport3D
def _mp3d_scan(tmp_path, id_prop="object_id", segments=False):
    v, f, ids = merged(ROOM)
    cats = [("floor", 2, "floor"), ("wall", 1, "wall"), ("dining table", 5, "table"), ("double bed", 11, "bed")]
    cat_of = {"floor": 0, "wall": 1, "table": 2, "bed": 3}
    objects = [(k, cat_of[c]) for k, (_, c, _, _) in enumerate(ROOM)]
    seg = [(1000 + k, k) for k in range(len(ROOM))] if segments else []
    face_ids = ids + 1000 if segments else ids
    write_ply(tmp_path / "scan_semantic.ply", y_to_z(v), f, {id_prop: face_ids})
    write_house(tmp_path / "scan.house", cats, objects, levels=[((-1, -5, -0.3), (7, 1, 2.6))], segments=seg)
    return tmp_path / "scan_semantic.ply"


def test_mp3d_semantic_ply_and_house(tmp_path):
    ply = _mp3d_scan(tmp_path)
    (tmp_path / "scan.glb").write_bytes(b"not read")
    for entry in (ply, tmp_path / "scan.glb", tmp_path / "scan.house", tmp_path):
        mesh = load_scene(entry)
        assert mesh.report["form"] == "mp3d"
        assert counts_by_class(mesh) == {"wall": 48, "floor": 12, "table": 12, "bed": 12}
    v, _, _ = merged(ROOM)
    np.testing.assert_allclose(mesh.vertices, v, atol=1e-6)  # Z-up file back in the world frame
    assert set(mesh.face_instance) == set(range(len(ROOM)))
    assert mesh.instance_names[5] == "dining table"
    # level from the L record: box z from -0.3, floor height = the walkable surface in it (y = 0)
    assert len(mesh.levels) == 1
    assert mesh.levels[0].floor_y == pytest.approx(0.0, abs=1e-6)
    assert mesh.levels[0].top_y == pytest.approx(2.6)


@pytest.mark.parametrize("prop,segments", [("objectId", False), ("face_segment", True), ("segment_id", False)])
def test_mp3d_id_property_names(tmp_path, prop, segments):
    mesh = load_scene(_mp3d_scan(tmp_path, prop, segments))
    assert counts_by_class(mesh) == {"wall": 48, "floor": 12, "table": 12, "bed": 12}
    assert mesh.report["id_property"] == prop


def test_mp3d_face_category_only(tmp_path):
    v, f, ids = merged(ROOM[:2])
    write_ply(tmp_path / "h.ply", y_to_z(v), f, {"face_category": np.where(ids == 0, 0, 1)})
    write_house(tmp_path / "h.house", [("floor", 2, "floor"), ("wall", 1, "wall")], [])
    mesh = load_scene(tmp_path / "h.ply")
    assert counts_by_class(mesh) == {"floor": 12, "wall": 12}
    assert (mesh.face_instance == -1).all()


def test_mp3d_objects_without_category_are_unknown(tmp_path):
    v, f, ids = merged(ROOM[:2])
    write_ply(tmp_path / "s_semantic.ply", y_to_z(v), f, {"object_id": np.where(ids == 0, 0, 7)})
    write_house(tmp_path / "s.house", [("floor", 2, "floor")], [(0, 0)])
    mesh = load_scene(tmp_path / "s_semantic.ply")
    assert counts_by_class(mesh) == {"floor": 12, "unlabeled": 12}
    assert mesh.report["unknown_labels"] == {"(no label)": 12}


def test_mp3d_semantics_option_names_the_house(tmp_path):
    ply = _mp3d_scan(tmp_path)
    other = tmp_path / "elsewhere.house"
    (tmp_path / "scan.house").rename(other)
    with pytest.raises(SomgenError, match="scan.house not found"):
        load_scene(ply)
    mesh = load_scene(ply, semantics=other)
    assert counts_by_class(mesh)["bed"] == 12


# ------------------------------------------------------------------ HM3D
def test_hm3d_colours_and_names_with_commas(tmp_path):
    v, f, ids = merged(ROOM)
    colours = np.array([[10 * k, 255 - k, 3] for k in range(len(ROOM))])
    vid = np.zeros(len(v), int)
    vid[f.ravel()] = np.repeat(ids, 3)
    vc = colours[vid]
    vc[vid == 6] = [1, 2, 3]  # the bed's colour is in no line
    hm3d_glb(tmp_path / "x.semantic.glb", y_to_z(v), f, vc)
    names = ["floor", "wall", "wall, painted", "wall", "wall", "table, dining", "bed"]
    lines = ["HM3D Semantic Annotations"] + [f'{k + 1},{"%02X%02X%02X" % tuple(colours[k])},"{n}",{k % 2}'
                                             for k, n in enumerate(names)]
    (tmp_path / "x.semantic.txt").write_text("\n".join(lines) + "\n")
    mesh = load_scene(tmp_path / "x.semantic.glb")
    assert mesh.report["form"] == "hm3d"
    assert counts_by_class(mesh) == {"wall": 48, "floor": 12, "table": 12, "unlabeled": 12}
    assert mesh.report["unknown_labels"] == {"#010203": 12}
    assert set(mesh.face_instance) == {1, 2, 3, 4, 5, 6, -1}
    np.testing.assert_allclose(mesh.vertices, v, atol=1e-6)
    assert load_scene(tmp_path / "x.semantic.txt").report["faces"] == 84


def test_hm3d_textured_semantic_mesh(tmp_path):
    """Semantic colours baked in a texture are sampled at the vertices' UVs."""
    from PIL import Image

    v, f, ids = merged(ROOM[:2])
    vid = np.zeros(len(v), int)
    vid[f.ravel()] = np.repeat(ids, 3)
    uv = np.stack([np.where(vid == 0, 0.25, 0.75), np.full(len(v), 0.5)], axis=1)
    image = Image.fromarray(np.array([[[200, 10, 10], [10, 200, 10]]], np.uint8))
    mesh = trimesh.Trimesh(y_to_z(v), f, visual=trimesh.visual.TextureVisuals(uv=uv, image=image), process=False)
    trimesh.Scene(mesh).export(tmp_path / "t.semantic.glb")
    (tmp_path / "t.semantic.txt").write_text('HM3D Semantic Annotations\n1,C80A0A,"floor",0\n2,0AC80A,"wall",0\n')
    loaded = load_scene(tmp_path / "t.semantic.glb")
    assert counts_by_class(loaded) == {"floor": 12, "wall": 12}
    assert set(loaded.face_instance[loaded.face_class == cls("wall")]) == {2}


def test_instanced_geometry_gives_one_instance_per_node(tmp_path):
    scene = trimesh.Scene()
    chair = trimesh.creation.box(extents=(0.5, 0.9, 0.5))
    for k in range(3):
        scene.add_geometry(chair, node_name=f"chair_{k}", geom_name="chair_mesh",
                           transform=trimesh.transformations.translation_matrix([2.0 * k, 0.45, 0]))
    scene.export(tmp_path / "c.glb")
    mesh = load_scene(tmp_path / "c.glb")
    assert counts_by_class(mesh) == {"chair": 36}
    assert sorted(mesh.instance_names.values()) == ["chair_0", "chair_1", "chair_2"]
    for i, name in mesh.instance_names.items():
        centre = mesh.vertices[np.unique(mesh.faces[mesh.face_instance == i])].mean(axis=0)
        np.testing.assert_allclose(centre, [2.0 * int(name[-1]), 0.45, 0], atol=1e-6)


def test_hm3d_bad_header(tmp_path):
    v, f, _ = merged(ROOM[:1])
    hm3d_glb(tmp_path / "x.semantic.glb", v, f, np.zeros((len(v), 3), int))
    (tmp_path / "x.semantic.txt").write_text('1,000000,"floor",0\n')
    with pytest.raises(SomgenError, match="HM3D Semantic Annotations") as err:
        load_scene(tmp_path / "x.semantic.glb")
    assert str(err.value).startswith(str(tmp_path / "x.semantic.txt"))


# ------------------------------------------------------------------ PLY labels
@pytest.mark.parametrize("ascii_", [False, True])
def test_ply_label_property_as_mpcat40(tmp_path, ascii_):
    v, f, ids = merged(ROOM)
    label = np.array([2, 1, 1, 1, 1, 5, 99])[ids]
    inst = ids + 100
    path = write_ply(tmp_path / "l.ply", v, f, {"label": label, "instance": inst}, ascii=ascii_)
    mesh = load_scene(path, up="y")
    assert mesh.report["form"] == "ply-labels"
    assert counts_by_class(mesh) == {"wall": 48, "floor": 12, "table": 12, "unlabeled": 12}
    assert mesh.report["unknown_labels"] == {"label 99": 12}
    assert set(mesh.face_instance) == set(range(100, 107))


def test_ply_label_table_in_comments(tmp_path):
    v, f, ids = merged(ROOM)
    label = np.array([7, 8, 8, 8, 8, 9, 3])[ids]
    comments = ["label 7 wooden floor", "label 8 wall", "category 9 coffee table"]
    mesh = load_scene(write_ply(tmp_path / "t.ply", y_to_z(v), f, {"category": label}, comments=comments))
    assert counts_by_class(mesh) == {"wall": 48, "floor": 12, "table": 12, "unlabeled": 12}
    assert mesh.report["unknown_labels"] == {"label 3": 12}
    np.testing.assert_allclose(mesh.vertices, v, atol=1e-6)  # PLY default Z-up


ROOM_MPCAT40 = [2, 1, 1, 1, 1, 5, 11]  # floor, 4 walls, table, bed


def _room_quads() -> tuple[list, list, list]:
    """ROOM as quads: vertex blocks, quads (6 per box) and each quad's mpcat40 label."""
    vs, polys, label = [], [], []
    for k, (_, _, lo, hi) in enumerate(ROOM):
        v, q = box_quads(lo, hi)
        polys.extend((q + sum(map(len, vs))).tolist()), vs.append(v), label.extend([ROOM_MPCAT40[k]] * 6)
    return vs, polys, label


def _area_by_class(mesh) -> dict[str, float]:
    t = mesh.triangles
    area = 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)
    return {name: float(area[mesh.face_class == cls(name)].sum()) for name in ("wall", "floor", "table", "bed")}


ROOM_AREA = {name: sum(2 * (e[0] * e[1] + e[1] * e[2] + e[0] * e[2]) for e in (np.subtract(hi, lo) for _, n, lo, hi in ROOM if n == name))
             for name in ("wall", "floor", "table", "bed")}


def test_ply_quads_keep_their_labels(tmp_path):
    """Replica-style binary quad PLYs: each quad gives two triangles with its label, covering the box."""
    vs, polys, label = _room_quads()
    mesh = load_scene(write_polygon_ply(tmp_path / "q.ply", np.concatenate(vs), polys, {"label": np.array(label)}), up="y")
    assert counts_by_class(mesh) == {"wall": 48, "floor": 12, "table": 12, "bed": 12}
    assert _area_by_class(mesh) == pytest.approx(ROOM_AREA, rel=1e-5)
    # mixed corner counts in a binary file: trimesh misreads them (here 4 + 6 + 2 corners read as three quads)
    # or fails, so they are refused
    for name, mixed in (("m.ply", polys[:5] + [[0, 1, 2]]), ("n.ply", [polys[0], list(range(6)), [0, 1]])):
        with pytest.raises(SomgenError, match="corner counts|cannot read the PLY") as err:
            load_scene(write_polygon_ply(tmp_path / name, np.concatenate(vs), mixed, {"label": np.ones(len(mixed), int)}))
        assert str(err.value).startswith(str(tmp_path / name))


def test_ascii_ply_polygons_keep_their_labels(tmp_path):
    """ASCII PLY polygons of any corner count are triangulated; each triangle keeps its polygon's label."""
    vs, polys, label = _room_quads()
    off = sum(map(len, vs))
    hexagon = 1.0 + 0.5 * np.array([[np.cos(a), 0.0, np.sin(a)] for a in np.arange(6) * np.pi / 3])
    vs.append(hexagon), polys.append(list(range(off, off + 6))), label.append(2)  # a floor hexagon: 4 triangles
    polys.append([0, 1]), label.append(2)  # a degenerate two-corner face gives no triangle
    mesh = load_scene(write_polygon_ply(tmp_path / "q.ply", np.concatenate(vs), polys, {"label": np.array(label)}, ascii=True), up="y")
    assert counts_by_class(mesh) == {"wall": 48, "floor": 16, "table": 12, "bed": 12}
    hexagon_area = 6 * 0.25 * np.sqrt(3) / 4
    assert _area_by_class(mesh) == pytest.approx({**ROOM_AREA, "floor": ROOM_AREA["floor"] + hexagon_area}, rel=1e-5)


# ------------------------------------------------------------------ levels sidecar
def test_levels_json_sidecar(tmp_path):
    path = named_glb(tmp_path / "home.glb", ROOM)
    (tmp_path / "home.levels.json").write_text(json.dumps(
        {"levels": [{"index": 0, "floor_y": 0.0, "top_y": 2.5, "name": "ground"},
                    {"index": 1, "floor_y": 2.8, "top_y": 5.3, "name": "first"}]}))
    mesh = load_scene(path)
    assert [(lv.floor_y, lv.top_y, lv.label) for lv in mesh.levels] == [(0.0, 2.5, "ground"), (2.8, 5.3, "first")]
    assert mesh.report["levels_source"] == "levels.json"
    (tmp_path / "home.levels.json").write_text("{not json")
    with pytest.raises(SomgenError, match="cannot read levels") as err:
        load_scene(path)
    assert str(err.value).startswith(str(tmp_path / "home.levels.json"))


# ------------------------------------------------------------------ cross-form agreement
def test_three_forms_of_one_scene_agree(tmp_path):
    paths = write_all_forms(tmp_path, ROOM)
    meshes = {k: load_scene(p) for k, p in paths.items()}
    assert {m.report["form"] for m in meshes.values()} == {"named-nodes", "mp3d", "hm3d"}
    ref = meshes["glb"]
    for m in meshes.values():
        assert m.face_counts() == ref.face_counts() == {"wall": 48, "floor": 12, "table": 12, "bed": 12}
        key = lambda mesh: np.lexsort(np.round(mesh.triangles.reshape(-1, 9), 5).T)  # noqa: E731
        np.testing.assert_allclose(m.triangles[key(m)], ref.triangles[key(ref)], atol=1e-6)
        np.testing.assert_array_equal(m.face_class[key(m)], ref.face_class[key(ref)])


def test_synthetic_house_forms_agree(tmp_path):
    from somgen.scene.synth import synth_house

    synth_house(seed=3, out=tmp_path / "h.glb")
    meshes = [load_scene(tmp_path / "h.glb"), load_scene(tmp_path / "h_mp3d" / "h.glb"),
              load_scene(tmp_path / "h_hm3d" / "h.semantic.glb")]
    assert [m.report["form"] for m in meshes] == ["named-nodes", "mp3d", "hm3d"]
    ref = meshes[0]
    order = lambda mesh: np.lexsort(np.round(mesh.triangles.reshape(-1, 9), 4).T)  # noqa: E731
    for m in meshes[1:]:
        assert m.face_counts() == ref.face_counts()
        assert m.report["unknown_labels"] == {}
        np.testing.assert_allclose(m.triangles[order(m)], ref.triangles[order(ref)], atol=1e-5)
        np.testing.assert_array_equal(m.face_class[order(m)], ref.face_class[order(ref)])


# ------------------------------------------------------------------ performance
def test_a_million_triangles_load_in_seconds(tmp_path):
    sphere = trimesh.creation.icosphere(subdivisions=5)  # 20480 faces
    n_obj = 49
    v = np.concatenate([sphere.vertices + [3 * k, 0, 0] for k in range(n_obj)])
    f = np.concatenate([sphere.faces + k * len(sphere.vertices) for k in range(n_obj)])
    ids = np.repeat(np.arange(n_obj), len(sphere.faces))
    write_ply(tmp_path / "big_semantic.ply", y_to_z(v), f, {"object_id": ids})
    write_house(tmp_path / "big.house", [("chair", 3, "chair")], [(k, 0) for k in range(n_obj)])
    start = time.perf_counter()
    mesh = load_scene(tmp_path / "big_semantic.ply")
    seconds = time.perf_counter() - start
    assert mesh.report["faces"] == n_obj * 20480 > 1_000_000
    assert counts_by_class(mesh) == {"chair": mesh.report["faces"]}
    assert seconds < 10.0, seconds


# ------------------------------------------------------------------ bad inputs
def test_missing_file(tmp_path):
    with pytest.raises(SomgenError, match="no such scene file") as err:
        load_scene(tmp_path / "nope.glb")
    assert str(err.value).startswith(str(tmp_path / "nope.glb"))


@pytest.mark.parametrize("name", ["bad.glb", "bad.ply", "bad.obj"])
def test_unreadable_mesh(tmp_path, name):
    path = tmp_path / name
    path.write_bytes(b"\x00\x01garbage" * 10)
    with pytest.raises(SomgenError) as err:
        load_scene(path)
    assert str(err.value).startswith(str(path))
    assert "cannot read" in str(err.value) or "no triangles" in str(err.value)


def test_unsupported_extension(tmp_path):
    path = tmp_path / "scene.fbx"
    path.write_bytes(b"x")
    with pytest.raises(SomgenError, match="unsupported mesh format"):
        load_scene(path)


def test_no_labels(tmp_path):
    boxes = [("mesh_0", "", (0, 0, 0), (1, 1, 1)), ("geometry_1", "", (2, 0, 0), (3, 1, 1))]
    path = named_glb(tmp_path / "plain.glb", boxes)
    with pytest.raises(SomgenError) as err:
        load_scene(path)
    text = str(err.value)
    assert text.startswith(str(path))
    for kind in ("named nodes/meshes/materials", "_semantic.ply + .house", ".semantic.glb + .semantic.txt",
                 "per-face label property", "pass `semantics` or `labels`"):
        assert kind in text


def test_bad_up_and_bad_house(tmp_path):
    path = named_glb(tmp_path / "a.glb", ROOM[:1])
    with pytest.raises(SomgenError, match="unknown up axis"):
        load_scene(path, up="x")
    ply = _mp3d_scan(tmp_path)
    (tmp_path / "scan.house").write_text("not a house\n")
    with pytest.raises(SomgenError, match="not a Matterport .house") as err:
        load_scene(ply)
    assert str(err.value).startswith(str(tmp_path / "scan.house"))



# ------------------------------------------------------------------ real data
def test_real_sweet_home_3d_models_as_named_nodes(shared_data, tmp_path):
    """Sweet Home 3D catalogue models (OBJ, Debian's sweethome3d package) placed as named GLB nodes."""
    models = shared_data / "sweethome3d/resources/com/eteks/sweethome3d/io/resources"
    expected = {"armchair": "chair", "bed140x190": "bed", "squareTable": "table", "fridgeFreezer": "appliances",
                "bath": "bathtub", "piano": "furniture"}
    scene, faces = trimesh.Scene(), {}
    for k, name in enumerate(expected):
        m = trimesh.load(models / f"{name}.obj", force="mesh")
        faces[name] = len(m.faces)
        scene.add_geometry(m, node_name=name, transform=trimesh.transformations.translation_matrix([3.0 * k, 0, 0]))
    scene.export(tmp_path / "catalogue.glb")
    mesh = load_scene(tmp_path / "catalogue.glb")
    want: dict[str, int] = {}
    for name, c in expected.items():
        want[c] = want.get(c, 0) + faces[name]
    assert counts_by_class(mesh) == want
    assert mesh.report["unknown_labels"] == {}


def test_real_obj_groups_with_rules(shared_data, tmp_path):
    """The armchair's OBJ groups are French part names: nothing maps until a rule says so."""
    obj = shared_data / "sweethome3d/resources/com/eteks/sweethome3d/io/resources/armchair.obj"
    with pytest.raises(SomgenError, match="no semantic labels found"):
        load_scene(obj)
    rules = tmp_path / "fr.txt"
    rules.write_text("Accoudoir|Assise -> chair\n")
    mesh = load_scene(obj, labels=rules)
    assert mesh.report["nodes"] >= 3
    assert set(counts_by_class(mesh)) <= {"chair", "unlabeled"} and counts_by_class(mesh)["chair"] > 0


# ------------------------------------------------------------------ Gibson (habitat's 3DSceneGraph form)
def test_gibson_form_of_the_synthetic_house(tmp_path):
    """The Gibson form (per-face ushort object_id + .scn) gives the named-nodes classes on every annotated
    object; walls, floors and ceilings carry id 0 as in 3DSceneGraph and count as unlabelled."""
    from somgen.scene.synth import synth_house
    from somgen.scene.synth.export import gibson_id

    house = synth_house(seed=3, out=tmp_path / "h.glb")
    header = house.gibson_ply.read_bytes().split(b"end_header")[0].decode()
    assert "property ushort object_id" in header and "element face" in header
    ref = load_scene(house.path)
    for path in (house.gibson_glb, house.gibson_ply, house.gibson_scn, house.gibson_ply.parent):
        m = load_scene(path)
        assert m.report["form"] == "gibson"
        order = lambda mesh: np.lexsort(np.round(mesh.triangles.reshape(-1, 9), 4).T)  # noqa: E731
        np.testing.assert_allclose(m.triangles[order(m)], ref.triangles[order(ref)], atol=1e-5)
        structural = np.isin(ref.face_class[order(ref)],
                             [ref.preset.index(c) for c in ("wall", "floor", "ceiling")])
        got, want = m.face_class[order(m)], ref.face_class[order(ref)]
        np.testing.assert_array_equal(got[~structural], want[~structural])
        assert (got[structural] == m.preset.unknown_index).all()
        assert m.report["unknown_labels"] == {"(no label)": int(structural.sum())}
    annotated = [o for o in house.objects if gibson_id(o)]
    assert set(np.unique(m.face_instance[m.face_instance >= 0])) == {gibson_id(o) for o in annotated}


def test_gibson_scn_follows_habitat_sim(tmp_path):
    """``class_`` names the category (first appearance order is irrelevant), ids above 10000 are skipped,
    faces whose id has no object are unlabelled; the gibson preset maps the names."""
    from somgen.scene.gibson import parse_scn
    from somgen.scene.synth.ply import ply_bytes

    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    faces = np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]])
    (tmp_path / "Ab_semantic.ply").write_bytes(ply_bytes(v, np.zeros((4, 3)), faces, [1, 2, 0, 7], id_type="ushort"))
    (tmp_path / "Ab.scn").write_text(json.dumps({"objects": [
        {"id": 1, "class_": "couch", "location": None, "size": None},
        {"id": 2, "class_": "chair", "location": [0, 0, 0], "size": [1, 1, 1]},
        {"id": 12000, "class_": "bed", "location": None, "size": None}], "rooms": []}))
    assert parse_scn(tmp_path / "Ab.scn") == {1: "couch", 2: "chair"}
    m = load_scene(tmp_path / "Ab_semantic.ply", preset="gibson")
    names = [m.preset.names[c] for c in m.face_class]
    assert names[:2] == ["couch", "chair"] and m.face_instance.tolist() == [1, 2, -1, -1]
    assert m.report["unknown_labels"] == {"(no label)": 2}
    (tmp_path / "Ab.scn").write_text('{"rooms": []}')
    with pytest.raises(SomgenError, match="not a 3DSceneGraph .scn"):
        load_scene(tmp_path / "Ab.scn")


def test_hm3d_basis_glb_finds_its_semantic_files(tmp_path):
    from somgen.scene.synth import synth_house

    house = synth_house(seed=3, out=tmp_path / "h.glb")
    ref = load_scene(house.hm3d_glb)
    for kwargs in ({}, {"semantics": house.hm3d_txt}):
        m = load_scene(house.hm3d_basis, **kwargs)
        assert m.report["form"] == "hm3d"
        assert m.report["files"] == ref.report["files"]
        np.testing.assert_array_equal(m.face_class, ref.face_class)


def test_hm3d_basis_glb_without_semantic_files_names_them(tmp_path):
    from somgen.scene.synth import synth_house

    house = synth_house(seed=3, out=tmp_path / "h.glb")
    house.hm3d_txt.unlink()
    with pytest.raises(SomgenError, match=r"h\.semantic\.txt: no such HM3D semantic\.txt"):
        load_scene(house.hm3d_basis)
def test_glb_textures_are_not_decoded_but_material_names_are_kept(tmp_path):
    """Decoding textures was nearly all of a textured GLB's load time, and no label comes from a texture."""
    from PIL import Image

    from somgen.scene.gltf import read_scene

    box = trimesh.creation.box(extents=(1, 1, 1))
    image = Image.fromarray(np.full((64, 64, 3), 120, np.uint8))
    material = trimesh.visual.material.PBRMaterial(name="Wood_Chair", baseColorTexture=image)
    box.visual = trimesh.visual.TextureVisuals(uv=np.zeros((len(box.vertices), 2)), material=material)
    trimesh.Scene({"Cube.003": box}).export(tmp_path / "t.glb")
    geom = next(iter(read_scene(tmp_path / "t.glb").geometry.values()))
    assert geom.visual.material.name == "Wood_Chair" and geom.visual.material.baseColorTexture is None
    decoded = next(iter(read_scene(tmp_path / "t.glb", textures=True).geometry.values()))
    assert decoded.visual.material.baseColorTexture is not None
    assert counts_by_class(load_scene(tmp_path / "t.glb")) == {"chair": 12}


def test_distinct_instance_count_equals_unique():
    """The report's instance count (a table for small ids, np.unique for sparse ones) is the number of distinct
    non-negative ids."""
    from somgen.scene.assemble import _distinct

    rng = np.random.default_rng(3)
    for ids in (rng.integers(-1, 50, 1000), rng.integers(-1, 2**30, 1000), np.full(5, -1), np.zeros(0, np.int64),
                rng.integers(0, 7, 10).astype(np.int32), np.sort(rng.integers(-1, 50, 1000)),
                np.sort(rng.integers(0, 2**40, 100)), np.repeat(np.arange(9, dtype=np.int32), 3), np.array([4]),
                np.array([-1, 3, 3, 2])):
        assert _distinct(ids) == len(np.unique(ids[ids >= 0]))

