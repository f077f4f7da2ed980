"""Variants are byte-identical to those of the reference implementation (stored digests), and a process's
state between calls (the floor-model cache, OpenCV's thread count) never changes them.

The digests were recorded before manipulate was made incremental (issue 15), with the one disk kernel of
issue 11 (which moved placement footprints): any speed work must keep them. They leave out the ``digest`` string
of each variant's ``manipulation`` record (tested on its own against its definition) and were recorded, in that
form, by the code before the digest became the changed-cells digest (:func:`edits_digest`).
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
from somgen.fingerprint import format_version
from somgen.manipulation.variants import crop_digest, edits_digest, make_variant, prepare_floor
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
    """SHA-256 of a variant's data, diff, navigable mask, ops and manipulation record (its ``digest`` string left out)."""
    h = hashlib.sha256()
    for a in (v.data, v.variant.diff, v.navigable):
        h.update(np.ascontiguousarray(a).tobytes())
    record = {k: x for k, x in (v.meta.get("manipulation") or {}).items() if k != "digest"}  # the digest has its own test
    h.update(json.dumps([v.variant.ops, record], sort_keys=True).encode())
    return h.hexdigest()[:16]


def floors() -> dict[str, somgen.SOM]:
    return {"home": synthetic_home(), "crowded": crowded_floor()}
GOLDEN = {  # recorded with the one disk kernel (issue 11) before the incremental work; re-recorded when the
    # variant digest became the changed-cells digest, by the code before that change and without the digest
    # string, so they show that data, diff, ops and the rest of the record did not change
    'crowded/busy': ['6b456da28b3800d2', '04a9e83e144d5c5e', '9d84b343fb57724f', '021597ef91b7fe2c', 'a291793e44248a7e', '6debb91cd7f0c9f7', 'bc03bc970dab7cf8', '5df45ac6f4a381b3', 'e2c6f998fd996c51', '325f5f9d4aa823bb'],
    'crowded/default': ['a474f60e2594a893', '89d1457d364bb39c', '3191838a0e06cc2f', '8dd872c6beae5679', 'e997a79cad6c6f43', '07ebc3fd22cf0eff', '79b8e66ed3e2ab8d', 'a2fc7b86bb5a434e', 'f1dc206e2a8e572d', 'cec103bd19bb4237'],
    'home/busy': ['21f27021008018ef', '69e3f441b318519a', '292ff7d12b23c74f', '330baca2536c5636', '5ae82b8babc0d5df', '7a4698a1df8709e4', '66c366eba3323407', 'df7b7f93ca7c0a65', 'e84bfbbd8d7bf76c', 'ffb3c1669fe00baa'],
    'home/default': ['ae22263bf60f8ea9', '1e4f70317e93494a', 'df9a03f46d42a8d1', '3dea6a3c68305b77', '1a4e4a8e9bdb0c41', '111308d869485788', '63e816255ae625ea', 'ddd1fbde3e88a77e', '29da096b1ee5f873', '6f2f53d1598e842a'],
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


def _reference_digest(variant: somgen.SOM, original: somgen.SOM, crop: tuple[int, int, int, int]) -> str:
    """The changed-cells digest by its definition: every crop cell compared, none assumed unchanged."""
    r0, c0, r1, c1 = crop
    new, old = variant.data[r0:r1, c0:c1], original.data[r0:r1, c0:c1]
    cells = np.flatnonzero((new != old).any(axis=-1))
    h = hashlib.sha256(crop_digest(original.data, crop).encode("ascii"))
    h.update(cells.astype("<i8").tobytes())
    h.update(new.reshape(-1, new.shape[-1])[cells].tobytes())
    return h.hexdigest()


@pytest.mark.parametrize("name", ["home", "crowded"])
def test_the_variant_digest_is_the_changed_cells_digest_of_the_whole_crop(name):
    """The digest hashes only the edited windows; comparing the whole crop gives the same, so no changed cell
    lies outside the windows and equal digests mean equal data."""
    som = floors()[name]
    model = prepare_floor(som)
    for rates in (None, RATES):   # the default rates and busier ones
        for k in range(10):
            res = make_variant(model, k, 3, **({} if rates is None else {"rates": rates}), reuse=k % 2 == 1)
            assert res.digest == _reference_digest(res.som, som, model.crop)
            assert res.som.meta["manipulation"]["digest"] == res.digest


def test_equal_data_gives_equal_digests_whatever_the_edited_windows():
    rng = np.random.default_rng(0)
    original = rng.integers(0, 255, (20, 30, 4), dtype=np.uint8)
    data = original.copy()
    data[5, 7, 2] ^= 1
    crop = (2, 3, 18, 27)
    base = crop_digest(original, crop)
    one = edits_digest(data, original, crop, [(3, 4, 4, 5)], base)
    assert one == edits_digest(data, original, crop, [(0, 0, 16, 24), (3, 4, 4, 5)], base)   # wider, overlapping
    assert one != edits_digest(original, original, crop, [(3, 4, 4, 5)], base)
    data[5, 7, 2] ^= 1                                            # edited back: the original's digest again
    assert edits_digest(data, original, crop, [(3, 4, 4, 5)], base) == edits_digest(original, original, crop, [], base)


def test_variants_of_an_older_format_version_are_not_kept(tmp_path):
    """Variants recorded by somgen's fingerprint format 1 (before the disk kernel and the changed-cells digest)
    are not kept by a re-run, and the refusal names the version."""
    import h5py

    src = write_som(tmp_path / "in" / "home" / "floor_0" / "som.h5", floors()["home"])
    variants_mod.manipulate_files([src], variants=2, seed=3, progress=False)
    before = _bytes(src.parent)
    variants_mod.manipulate_files([src], variants=2, seed=3, progress=False)          # same version: kept
    assert _bytes(src.parent) == before
    with h5py.File(src.parent / "variant_00.h5", "r+") as f:                            # as an older somgen wrote it
        fp = json.loads(f.attrs["fingerprint"])
        f.attrs["fingerprint"] = json.dumps({**fp, "format_version": 1})
    with pytest.raises(somgen.SomgenError, match=rf"made differently: format version 1 \(now {format_version('manipulate')}\)"):
        variants_mod.manipulate_files([src], variants=2, seed=3, progress=False)
