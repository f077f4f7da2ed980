"""scene_id (and HM3D scene_dataset_config) in each dataset's habitat convention, from the input layout."""
from __future__ import annotations

import pytest

from somgen import SomgenError
from somgen.scene.habitat_paths import habitat_scene, scan_name


def touch(path):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"")
    return path


def test_mp3d_and_gibson_conventions_whatever_the_folders(tmp_path):
    assert habitat_scene(touch(tmp_path / "x" / "17DRP5sb8fy" / "17DRP5sb8fy.glb"), "mp3d") == \
        ("mp3d/17DRP5sb8fy/17DRP5sb8fy.glb", None)
    assert habitat_scene(tmp_path / "x" / "17DRP5sb8fy" / "17DRP5sb8fy.house", "mp3d")[0] == "mp3d/17DRP5sb8fy/17DRP5sb8fy.glb"
    assert habitat_scene(tmp_path / "gib" / "Darden_semantic.ply", "gibson") == ("gibson/Darden.glb", None)
    assert habitat_scene(tmp_path / "gib" / "Darden.scn", "gibson") == ("gibson/Darden.glb", None)
    assert habitat_scene(tmp_path / "a" / "b" / "room.glb", "named-nodes") == ("b/room.glb", None)


def test_hm3d_convention_from_the_layout(tmp_path):
    config = "data/scene_datasets/hm3d/hm3d_annotated_basis.scene_dataset_config.json"
    # a semantic file given: scene_id still names the .basis.glb habitat renders
    assert habitat_scene(tmp_path / "dl" / "hm3d" / "val" / "00800-TEE" / "TEE.semantic.glb", "hm3d") == \
        ("hm3d/val/00800-TEE/TEE.basis.glb", config)
    # no hm3d folder above: the split folder and the scene folder still give the path
    assert habitat_scene(tmp_path / "dl" / "val" / "00800-TEE" / "TEE.semantic.txt", "hm3d") == \
        ("hm3d/val/00800-TEE/TEE.basis.glb", config)
    assert habitat_scene(tmp_path / "dl" / "00800-TEE" / "TEE.basis.glb", "hm3d") == ("hm3d/00800-TEE/TEE.basis.glb", config)
    # an hm3d_v0.2 root with its config inside the split folder (as some downloads have it)
    touch(tmp_path / "hm3d_v0.2" / "val" / "hm3d_annotated_val_basis.scene_dataset_config.json")
    assert habitat_scene(tmp_path / "hm3d_v0.2" / "val" / "00800-TEE" / "TEE.basis.glb", "hm3d") == \
        ("hm3d_v0.2/val/00800-TEE/TEE.basis.glb",
         "data/scene_datasets/hm3d_v0.2/val/hm3d_annotated_val_basis.scene_dataset_config.json")


def test_scene_root_overrides(tmp_path):
    root = tmp_path / "scenes"
    glb = touch(root / "mine" / "17DRP5sb8fy" / "17DRP5sb8fy.glb")
    assert habitat_scene(glb, "mp3d", root) == ("mine/17DRP5sb8fy/17DRP5sb8fy.glb", None)
    touch(root / "hm" / "hm3d_annotated_basis.scene_dataset_config.json")
    sem = touch(root / "hm" / "00800-TEE" / "TEE.semantic.glb")
    assert habitat_scene(sem, "hm3d", root) == ("hm/00800-TEE/TEE.basis.glb",
                                                f"{root}/hm/hm3d_annotated_basis.scene_dataset_config.json")
    with pytest.raises(SomgenError, match="not inside the scene root"):
        habitat_scene(glb, "mp3d", tmp_path / "elsewhere")


@pytest.mark.parametrize("name, scan", [("X.basis.glb", "X"), ("X.semantic.glb", "X"), ("X_semantic.ply", "X"),
                                        ("X.house", "X"), ("X.scn", "X"), ("X.glb", "X"), ("X.obj", "X")])
def test_scan_name(tmp_path, name, scan):
    assert scan_name(tmp_path / name) == scan
