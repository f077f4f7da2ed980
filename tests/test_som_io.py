"""SOM container and HDF5 files: round trips, reproducible bytes, validation with clear errors."""
import sys

import h5py
import numpy as np
import pytest

from somgen import SOM, SomgenError, read_som, write_som
from somgen.som import io as som_io
from somgen.som.container import binarise, quantise
from somgen.som.io import read_attrs
from somfactory import box_som, variant_of


def test_quantise_and_occupancy():
    som = box_som()
    assert som.data.dtype == np.uint8 and som.data.shape == (60, 80, 43)
    assert som.data[25, 30, som.preset.index("sofa")] == round(255 * 0.9)
    occ = som.occupancy()
    assert occ[23, 25] == 1.0  # sofa 0.9 + cushion 0.6, clipped to 1
    assert occ[28, 30] == pytest.approx(round(255 * 0.9) / 255)
    assert occ[10, 10] == 0.0
    assert np.array_equal(som.obstacles(), occ > 0.5)
    assert som.explorable.sum() == 50 * 70
    # B applies to the stored value: p = 0.5 is stored as round(127.5) = 128 > 127.5, an obstacle.
    assert quantise(np.array([0.5]))[0] == 128
    assert np.array_equal(binarise(quantise(np.array([0.49, 0.5, 0.51]))), [False, True, True])
    assert np.array_equal(binarise(np.array([0.49, 0.5, 0.51])), [False, False, True])


def test_round_trip_all_fields(tmp_path):
    som = box_som()
    path = write_som(tmp_path / "som.h5", som)
    back = read_som(path)
    assert np.array_equal(back.data, som.data) and np.array_equal(back.navigable, som.navigable)
    assert back.grid == som.grid
    assert back.preset.names == som.preset.names and back.preset.actions == som.preset.actions
    assert np.array_equal(back.preset.colors, som.preset.colors)
    for key, value in som.meta.items():
        assert back.meta[key] == value
    attrs = read_attrs(path)
    for key in ("format", "format_version", "preset", "class_names", "class_actions", "resolution", "origin_xz",
                "floor_index", "floor_height", "h_max", "h_obstacle", "scene_id", "source_sha256", "capture", "somgen_version"):
        assert key in attrs
    with h5py.File(path) as f:
        assert f["som"].compression == "gzip" and f["som"].chunks is not None
        assert f["navigable"].dtype == np.bool_


def test_variant_round_trip(tmp_path):
    som = box_som()
    var = variant_of(som, 3)
    write_som(tmp_path / "variant_03.h5", var)
    back = read_som(tmp_path / "variant_03.h5")
    assert back.variant.variant_index == 3 and back.variant.seed == 7 and back.variant.original == "som.h5"
    assert back.variant.ops == var.variant.ops
    assert back.variant.diff.dtype == np.int8 and np.array_equal(back.variant.diff, var.variant.diff)
    assert back.variant.diff[42, 52] == 1 and (back.variant.diff == -1).sum() == 0


def test_byte_identical_rewrite(tmp_path):
    som = box_som()
    a, b = write_som(tmp_path / "a.h5", som), write_som(tmp_path / "b.h5", read_som(write_som(tmp_path / "c.h5", som)))
    assert a.read_bytes() == b.read_bytes()
    va, vb = write_som(tmp_path / "va.h5", variant_of(som)), write_som(tmp_path / "vb.h5", variant_of(som))
    assert va.read_bytes() == vb.read_bytes()


def _write_holding_frames(path, som: SOM) -> bool:
    """``write_som`` with every frame that returns during it held until the write is over, as long as a sampling
    profiler could hold one; True if the frames of the datasets' writes were among them."""
    held: list = []

    def keep(frame, event, arg):
        if event == "return":
            held.append(frame)
        return keep

    before = sys.gettrace()
    sys.settrace(lambda frame, event, arg: keep)
    try:
        write_som(path, som)
    finally:
        sys.settrace(before)
    return any(f.f_code is som_io._dataset.__code__ for f in held)


def test_bytes_do_not_depend_on_how_long_dataset_handles_live(tmp_path):
    """A sampling profiler (Dask's worker profiler, every 10 ms) holds the frames it samples, and with them their
    locals: an h5py dataset handle then closed later, its chunks went after the next dataset's, and the same
    data came out in other bytes (the intermittent Dask ``variant_00`` mismatch, docs/dataset.md)."""
    for som in (box_som(), variant_of(box_som())):
        plain = write_som(tmp_path / "plain.h5", som).read_bytes()
        assert _write_holding_frames(tmp_path / "held.h5", som)
        assert (tmp_path / "held.h5").read_bytes() == plain


def test_truncated_file_rejected(tmp_path):
    path = write_som(tmp_path / "som.h5", box_som())
    data = path.read_bytes()
    bad = tmp_path / "trunc.h5"
    bad.write_bytes(data[: len(data) // 2])
    with pytest.raises(SomgenError, match="trunc.h5") as err:
        read_som(bad)
    assert "truncated" in str(err.value)


def test_wrong_version_and_format_rejected(tmp_path):
    path = write_som(tmp_path / "som.h5", box_som())
    with h5py.File(path, "a") as f:
        f.attrs["format_version"] = 99
    with pytest.raises(SomgenError, match="version 99 is not supported"):
        read_som(path)
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f["x"] = 1
    with pytest.raises(SomgenError, match="not a somgen SOM file"):
        read_som(other)
    with pytest.raises(SomgenError, match="no such file"):
        read_som(tmp_path / "missing.h5")


def test_wrong_shape_rejected(tmp_path):
    path = write_som(tmp_path / "som.h5", box_som())
    with h5py.File(path, "a") as f:
        del f["navigable"]
        f["navigable"] = np.zeros((3, 3), bool)
    with pytest.raises(SomgenError, match="navigable"):
        read_som(path)


def test_failed_write_leaves_previous_file(tmp_path):
    path = write_som(tmp_path / "som.h5", box_som())
    before = path.read_bytes()

    bad = box_som()
    bad.meta["capture"] = object()  # not storable: the write fails midway
    with pytest.raises(TypeError):
        write_som(path, bad)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["som.h5"]


def test_container_validates_shapes():
    som = box_som()
    with pytest.raises(ValueError):
        SOM(som.data[..., :5], som.navigable, som.grid, som.preset)


def test_written_files_have_normal_permissions(tmp_path):
    import os
    import stat

    path = write_som(tmp_path / "som.h5", box_som())
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~mask
