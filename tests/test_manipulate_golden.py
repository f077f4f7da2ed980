"""Variants are byte-identical to those of the reference implementation (stored digests), and a process's
state between calls (the floor-model cache, OpenCV's thread count) never changes them.

The digests were recorded before manipulate was made incremental (issue 15), with the one disk kernel of
issue 11 (which moved placement footprints): any speed work must keep them.
"""
from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

import somgen
from somgen.manipulation import variants as variants_mod
from somgen.som.io import read_som, write_som

from test_manipulate import random_floor, synthetic_home

RATES = {"removal": 0.3, "displacement": 0.5, "keep_one_per_class": False}


def crowded_floor(rooms: int = 3, cells: int = 60, seed: int = 4) -> somgen.SOM:
    """``rooms x rooms`` random floors side by side (doors between them): many objects, several rooms."""
    tiles = [random_floor(seed + k) for k in range(rooms * rooms)]
    h, w = tiles[0].data.shape[:2]
    d = np.zeros((rooms * h, rooms * w, tiles[0].data.shape[2]), np.uint8)
    for k, t in enumerate(tiles):
        r, c = divmod(k, rooms)
        d[r * h:(r + 1) * h, c * w:(c + 1) * w] = t.data
    grid = somgen.MapGrid(0.0, 0.0, 0.05, d.shape[:2])
    return somgen.SOM(d, d[..., -1] > 127, grid, tiles[0].preset, {"scene_id": "golden/crowded.glb", "floor_index": 0})


def variant_digest(v: somgen.SOM) -> str:
    """SHA-256 of a variant's data, diff, navigable mask, ops and manipulation record."""
    h = hashlib.sha256()
    for a in (v.data, v.variant.diff, v.navigable):
        h.update(np.ascontiguousarray(a).tobytes())
    h.update(json.dumps([v.variant.ops, v.meta.get("manipulation")], sort_keys=True).encode())
    return h.hexdigest()[:16]


def floors() -> dict[str, somgen.SOM]:
    return {"home": synthetic_home(), "crowded": crowded_floor()}
GOLDEN = {  # recorded with the one disk kernel (issue 11) before the incremental work
    'crowded/busy': ['7f022fbfeebc3f3f', '54d6cea3b539e5d1', 'f6fa1eb8b20dd7af', 'bacbcecc092cdcb6', '95d237a145022938', '24774d019a50ba1d', 'b5b3799b48be415e', 'b867561129773187', '3254f5ae214d3a25', '80fc717bc545bc62'],
    'crowded/default': ['520091c5b6d57587', 'ad3be1dc8af046c8', '166c40881307fdc9', 'fb31dfe3718252e9', '585be35fa6af44be', '6b717733b1038494', '346f0577d1d1bb5e', '0171b23d5545f8f0', 'bbbb64ce0329eb24', 'ad485eaad6359f3d'],
    'home/busy': ['f18e3f662768bd31', '6d9d1e701b463f6c', '38580bb4690c1eb5', '7a606ac425e86481', '4d45e39a6a2a9fbb', '24ea6c83631a35fc', '5dc5f4583e6d35ae', 'd4e126a34a519d43', '549c7b126813b922', '28d892bb54bfd127'],
    'home/default': ['bbc9689e9ca4c698', 'f353e93c0ff7deaa', '44d94e507a866be1', 'a1102d01b3107ea0', 'e5f3cc0fdc54dc80', '824ce000539ec0a7', '8d956a6aea864b8e', '598a24ea81727e42', '3c314db084676d44', '0447c167a0be164c'],
}


@pytest.mark.parametrize("case", sorted(GOLDEN))
def test_variants_match_the_stored_digests(case):
    name, kind = case.split("/")
    vs = somgen.manipulate(floors()[name], variants=10, seed=3, rates=RATES if kind == "busy" else None,
                           progress=False)
    assert [variant_digest(v) for v in vs] == GOLDEN[case]


def test_opencv_threads_do_not_change_variants():
    som = floors()["crowded"]
    before = cv2.getNumThreads()
    try:
        cv2.setNumThreads(1)
        one = [variant_digest(v) for v in somgen.manipulate(som, variants=3, seed=3, rates=RATES, progress=False)]
    finally:
        cv2.setNumThreads(before)
    assert one == GOLDEN["crowded/busy"][:3]


_FRESH = ("import sys, json; from somgen.manipulation.variants import manipulate_files; "
          "manipulate_files([sys.argv[1]], variants=3, seed=3, rates=json.loads(sys.argv[2]), out_dir=sys.argv[3], "
          "progress=False)")


def _bytes(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.glob("variant_*.h5"))}


def test_one_process_in_any_order_gives_the_fresh_process_files(tmp_path):
    """Floors manipulated one after another in one process (both orders, then again) give the bytes of a
    fresh process per floor: nothing a call leaves behind (the floor-model cache) changes the next."""
    srcs = {}
    for name, som in floors().items():
        srcs[name] = write_som(tmp_path / "in" / name / "floor_0" / "som.h5", som)
        subprocess.run([sys.executable, "-c", _FRESH, str(srcs[name]), json.dumps(RATES), str(tmp_path / "fresh")],
                       check=True, timeout=300)
    fresh = {name: _bytes(tmp_path / "fresh" / name / "floor_0") for name in srcs}
    for k, order in enumerate((["home", "crowded"], ["crowded", "home"], ["home", "crowded"])):
        for name in order:
            out = tmp_path / f"run{k}"
            variants_mod.manipulate_files([srcs[name]], variants=3, seed=3, rates=RATES, out_dir=out, progress=False)
            assert _bytes(out / name / "floor_0") == fresh[name], (k, name)
    for name in srcs:          # the files (made on the reused scratch buffer) hold the in-memory variants
        files = sorted((tmp_path / "run2" / name / "floor_0").glob("variant_*.h5"))
        assert [variant_digest(read_som(p)) for p in files] == GOLDEN[f"{name}/busy"][:3]


def test_a_som_rewritten_in_place_is_labelled_again(tmp_path):
    """The floor-model cache is keyed by the file's content: a SOM replaced by another of the same size and
    modification time (a rebuild within one clock tick) is not served from the old model."""
    som = floors()["crowded"]
    path = write_som(tmp_path / "s" / "floor_0" / "som.h5", som)
    first = variants_mod.manipulate(path, variants=2, seed=3, rates=RATES, progress=False)
    st = path.stat()
    other = som.copy()
    other.meta["scene_id"] = "golden/crowdex.glb"          # same length: same file size, other random streams
    write_som(path, other)
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert path.stat().st_size == st.st_size
    again = variants_mod.manipulate(path, variants=2, seed=3, rates=RATES, progress=False, overwrite=True)
    expected = somgen.manipulate(other, variants=2, seed=3, rates=RATES, progress=False)
    assert [variant_digest(v) for v in again] == [variant_digest(v) for v in expected]
    assert [variant_digest(v) for v in again] != [variant_digest(v) for v in first]


def test_the_cached_floor_model_is_read_only(tmp_path):
    """A variant that wrote into the floor model shared by the next variants would fail, not leak."""
    path = write_som(tmp_path / "s" / "floor_0" / "som.h5", floors()["home"])
    variants_mod.manipulate_files([path], variants=1, seed=3, progress=False)
    (model,) = variants_mod._CACHE.values()
    for a in (model.som.data, model.som.navigable, model.keepout, model.obstacle, model.rooms, model.walls,
              *(o.mask for o in model.objects)):
        assert a is None or not a.flags.writeable


def test_a_serial_run_labels_each_floor_once(tmp_path, monkeypatch):
    """The skip check counts the movable objects on the floor model the variants then use (not a second labelling)."""
    import somgen.manipulation.objects as objects_mod

    calls: list = []
    real = objects_mod.find_objects
    monkeypatch.setattr(objects_mod, "find_objects", lambda *a, **k: calls.append(1) or real(*a, **k))
    monkeypatch.setattr(variants_mod, "find_objects", objects_mod.find_objects)
    variants_mod._CACHE.clear()
    path = write_som(tmp_path / "s" / "floor_0" / "som.h5", floors()["home"])
    variants_mod.manipulate_files([path], variants=3, seed=3, progress=False)
    assert len(calls) == 1


def test_the_floors_pieces_erode_with_the_workspaces_agent_disk_at_any_radius():
    """The floor's labelled pieces, which every variant's workspace copies, are eroded by the same agent disk
    as the workspace's own (a radius of 0.12 m at 5 cm, 2.4 cells, rounded to 2 cells before)."""
    from somgen.kernels import disk
    from somgen.manipulation.placement import PlacementConfig
    from somgen.manipulation.variants import prepare_floor

    som = floors()["home"]
    model = prepare_floor(som, placement=PlacementConfig(agent_radius_m=0.12).to_dict())
    np.testing.assert_array_equal(model.pieces()._agent, disk(0.12 / som.grid.resolution))
