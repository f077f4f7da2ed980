"""Replica scenes (habitat/mesh_semantic.ply + info_semantic.json): detection, labels, quads, bad input."""
from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from somgen import SomgenError, build_som, load_scene
from somgen.scene.synth import synth_house
from test_scene_helpers import ROOM, box_quads, write_polygon_ply

#: Replica-style class names of the ROOM boxes (floor, four walls, table, bed)
REPLICA_NAMES = ["floor", "wall", "wall", "wall", "wall", "table", "bed"]


def replica_room(root, info: dict | None = None, drop: int | None = None):
    """ROOM as a Replica scene folder: Z-up binary quads with a per-face object_id (box k has id 10 + k)."""
    habitat = root / "room_0" / "habitat"
    habitat.mkdir(parents=True)
    vs, polys, ids, off = [], [], [], 0
    for k, (_, _, lo, hi) in enumerate(ROOM):
        v, q = box_quads(lo, hi)
        vs.append(v), polys.extend((q + off).tolist()), ids.extend([10 + k] * 6)
        off += len(v)
    v = np.concatenate(vs)
    v = np.column_stack([v[:, 0], -v[:, 2], v[:, 1]])  # world (x, y, z) -> Z-up file (x, -z, y)
    write_polygon_ply(habitat / "mesh_semantic.ply", v, polys, {"object_id": np.array(ids)})
    classes = sorted(set(REPLICA_NAMES))
    if info is None:
        info = {"classes": [{"id": i + 1, "name": n} for i, n in enumerate(classes)],
                "objects": [{"id": 10 + k, "class_id": classes.index(n) + 1} for k, n in enumerate(REPLICA_NAMES)
                            if k != drop]}
    (habitat / "info_semantic.json").write_text(json.dumps(info))
    return root / "room_0"


def test_replica_folder_ply_and_semantics_option_agree(tmp_path):
    scene = replica_room(tmp_path)
    ply, info = scene / "habitat" / "mesh_semantic.ply", scene / "habitat" / "info_semantic.json"
    meshes = [load_scene(scene), load_scene(ply), load_scene(ply, semantics=info)]
    for mesh in meshes:
        assert mesh.report["form"] == "replica"
        assert mesh.face_counts() == {"wall": 48, "floor": 12, "table": 12, "bed": 12}
        assert set(mesh.face_instance) == set(range(10, 17))
    mesh = meshes[0]
    assert mesh.instance_names[15] == "table"
    assert mesh.vertices[:, 1].min() == pytest.approx(-0.1) and mesh.vertices[:, 1].max() == pytest.approx(2.5)  # Z-up read


def test_id_to_label_and_objects_missing_from_the_json(tmp_path):
    classes = sorted(set(REPLICA_NAMES))
    info = {"classes": [{"id": i, "name": n} for i, n in enumerate(classes)],
            "id_to_label": [-1] * 10 + [classes.index(n) for n in REPLICA_NAMES]}
    assert load_scene(replica_room(tmp_path / "a", info)).face_counts() == {"wall": 48, "floor": 12, "table": 12, "bed": 12}
    mesh = load_scene(replica_room(tmp_path / "b", drop=6))  # the bed is not listed
    assert mesh.face_counts() == {"wall": 48, "floor": 12, "table": 12, "unlabeled": 12}
    assert mesh.report["unknown_labels"] == {"object 16": 12}


def test_synthetic_house_in_replica_form_equals_its_mp3d_form(tmp_path):
    """The synthetic house's MP3D semantic PLY (Z-up, per-face object_id) with its objects' raw names in
    an info_semantic.json is a Replica scene: the same triangles get the same classes."""
    house = synth_house(seed=2, out=tmp_path / "h.glb")
    habitat = tmp_path / "replica_h" / "habitat"
    habitat.mkdir(parents=True)
    shutil.copy(house.mp3d_ply, habitat / "mesh_semantic.ply")
    raws = sorted({o.raw for o in house.objects})
    (habitat / "info_semantic.json").write_text(json.dumps({
        "classes": [{"id": i, "name": r} for i, r in enumerate(raws)],
        "objects": [{"id": o.instance_id, "class_id": raws.index(o.raw)} for o in house.objects]}))
    replica, mp3d = load_scene(tmp_path / "replica_h"), load_scene(house.mp3d_ply)
    assert replica.report["form"] == "replica" and mp3d.report["form"] == "mp3d"
    np.testing.assert_array_equal(replica.faces, mp3d.faces)
    np.testing.assert_array_equal(replica.face_class, mp3d.face_class)
    np.testing.assert_allclose(replica.vertices, mp3d.vertices)


def test_build_som_names_replica_scenes_by_their_folder(tmp_path):
    scene = replica_room(tmp_path)
    # the synthetic room has no ceiling: keep it as open ground
    som = build_som(scene, tmp_path / "soms", progress=False, lattice_step=1.0, width=32, height=32, outdoor=True)[0]
    assert (tmp_path / "soms" / "room_0" / "floor_0" / "som.h5").is_file()
    assert som.meta["scene_id"] == "room_0/habitat/mesh_semantic.ply"
    assert som.channel("table").max() > 0.5 and som.channel("bed").max() > 0.5


@pytest.mark.parametrize("content,what", [("{not json", "not readable JSON"), ('{"classes": []}', "no 'objects'"),
                                          ('{"objects": [{"class_name": "bed"}]}', "malformed")])
def test_bad_info_semantic_is_one_line(tmp_path, content, what):
    scene = replica_room(tmp_path)
    info = scene / "habitat" / "info_semantic.json"
    info.write_text(content)
    with pytest.raises(SomgenError, match=what) as err:
        load_scene(scene)
    assert str(err.value).startswith(str(info)) and "\n" not in str(err.value)


def test_cli_prints_the_path_it_wrote_for_replica_files(tmp_path, capsys):
    from cli_helpers import run_cli

    ply = replica_room(tmp_path) / "habitat" / "mesh_semantic.ply"
    code, out, err = run_cli(capsys, "build-som", ply, "--image-size", "32x32", "--out", tmp_path / "soms")
    assert code == 0, err
    printed = out.split(":")[0]
    assert printed == str(tmp_path / "soms" / "room_0" / "floor_0" / "som.h5")
    assert (tmp_path / "soms" / "room_0" / "floor_0" / "som.h5").is_file()
