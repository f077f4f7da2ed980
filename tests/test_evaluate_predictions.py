"""The prediction reader: accepted layouts, binarisation, and one-line errors naming episode and file."""
from __future__ import annotations

import numpy as np
import pytest

from predhelpers import prediction_forms
from somgen.errors import SomgenError
from somgen.evaluation.predictions import empty_prediction, prediction_path, read_prediction

SHAPE = (5, 7)


@pytest.fixture
def occ():
    return np.linspace(0, 1, 35, dtype=np.float32).reshape(SHAPE)


def test_occupancy_and_seen_are_binarised(tmp_path, occ):
    seen = np.zeros(SHAPE, bool)
    seen[1:3] = True
    np.savez_compressed(tmp_path / "a.npz", occupancy=occ, seen=seen)
    p = read_prediction(tmp_path / "a.npz", SHAPE, "a")
    np.testing.assert_array_equal(p.occupancy, occ > 0.5)
    np.testing.assert_array_equal(p.seen, seen)
    assert p.occupancy.dtype == bool and not p.has_snapshots and not p.missing


@pytest.mark.parametrize("dtype", [np.float16, np.float64, np.uint8, np.bool_])
def test_other_dtypes(tmp_path, occ, dtype):
    a = (occ > 0.5).astype(dtype) if np.dtype(dtype).kind in "ub" else occ.astype(dtype)
    np.savez(tmp_path / "a.npz", occupancy=a, seen=np.ones(SHAPE, np.uint8))
    p = read_prediction(tmp_path / "a.npz", SHAPE, "a")
    np.testing.assert_array_equal(p.occupancy, occ > 0.5)
    assert p.seen.all()


@pytest.mark.parametrize("layout", ["hw2", "2hw"])
def test_occant_two_channel_map(tmp_path, occ, layout):
    explored = np.zeros(SHAPE, np.float32)
    explored[:, :3] = 0.9
    m = np.stack([occ, explored], axis=-1 if layout == "hw2" else 0)
    np.savez(tmp_path / "a.npz", map=m)
    p = read_prediction(tmp_path / "a.npz", SHAPE, "a")
    np.testing.assert_array_equal(p.occupancy, occ > 0.5)
    np.testing.assert_array_equal(p.seen, explored > 0.5)


def test_snapshots(tmp_path, occ):
    steps = np.array([100, 200, 300])
    occ_s = np.stack([occ * 0, occ, occ > 0.2])
    seen_s = np.stack([np.zeros(SHAPE, bool), np.ones(SHAPE, bool), np.ones(SHAPE, bool)])
    np.savez(tmp_path / "a.npz", occupancy=occ, seen=seen_s[-1], steps=steps, occupancy_steps=occ_s, seen_steps=seen_s)
    p = read_prediction(tmp_path / "a.npz", SHAPE, "a")
    assert p.has_snapshots and p.steps.tolist() == [100, 200, 300]
    np.testing.assert_array_equal(p.occupancy_steps, occ_s > 0.5)


@pytest.mark.parametrize("layout", ["khw2", "k2hw"])
def test_occant_map_snapshots(tmp_path, occ, layout):
    steps = np.array([0, 50])
    explored = np.stack([np.zeros(SHAPE, np.float32), np.ones(SHAPE, np.float32)])
    occupied = np.stack([occ * 0, occ])
    m = np.stack([occupied, explored], axis=-1 if layout == "khw2" else 1)
    np.savez(tmp_path / "a.npz", map=m[-1], steps=steps, map_steps=m)
    p = read_prediction(tmp_path / "a.npz", SHAPE, "a")
    assert p.has_snapshots and p.steps.tolist() == [0, 50]
    np.testing.assert_array_equal(p.occupancy_steps, occupied > 0.5)
    np.testing.assert_array_equal(p.seen_steps, explored > 0.5)
    np.testing.assert_array_equal(p.occupancy, occ > 0.5)


def test_empty_prediction():
    p = empty_prediction(SHAPE)
    assert p.missing and not p.occupancy.any() and not p.seen.any()


def test_prediction_path_is_episode_id_npz(tmp_path):
    assert prediction_path(tmp_path, "17") == tmp_path / "17.npz"


def _error(tmp_path, **arrays) -> str:
    path = tmp_path / "ep7.npz"
    np.savez(path, **arrays)
    with pytest.raises(SomgenError) as info:
        read_prediction(path, SHAPE, "ep7")
    line = info.value.line()
    assert str(path) in line and "episode ep7" in line and "\n" not in line
    return line


def test_bad_inputs(tmp_path, occ):
    seen = np.ones(SHAPE, bool)
    assert "shape (5, 6)" in _error(tmp_path, occupancy=occ[:, :6], seen=seen)
    nan = occ.copy()
    nan[0, 0] = np.nan
    assert "NaN" in _error(tmp_path, occupancy=nan, seen=seen)
    assert "outside [0, 1]" in _error(tmp_path, occupancy=occ * 2, seen=seen)
    assert "outside [0, 1]" in _error(tmp_path, occupancy=(occ * 255).astype(np.uint8), seen=seen)
    assert "no 'seen'" in _error(tmp_path, occupancy=occ)
    assert "neither" in _error(tmp_path, foo=occ)
    assert "'map' has shape" in _error(tmp_path, map=np.stack([occ] * 3))
    assert "need all of" in _error(tmp_path, occupancy=occ, seen=seen, steps=np.array([1]))
    assert "strictly increasing" in _error(tmp_path, occupancy=occ, seen=seen, steps=np.array([2, 1]),
                                           occupancy_steps=np.stack([occ, occ]), seen_steps=np.stack([seen, seen]))
    assert "'occupancy_steps' has shape" in _error(tmp_path, occupancy=occ, seen=seen, steps=np.array([1, 2]),
                                                   occupancy_steps=occ[None], seen_steps=np.stack([seen, seen]))
    assert "dtype" in _error(tmp_path, occupancy=np.full(SHAPE, "x"), seen=seen)
    m = np.stack([occ, occ], axis=-1)
    assert "'map_steps' has shape" in _error(tmp_path, map=m, steps=np.array([1, 2]), map_steps=m[None])
    assert "or steps and map_steps" in _error(tmp_path, map=m, map_steps=m[None])


def test_missing_and_unreadable_files(tmp_path):
    with pytest.raises(SomgenError, match="episode 3: no prediction file.*allow_missing=True"):
        read_prediction(tmp_path / "3.npz", SHAPE, "3")
    (tmp_path / "4.npz").write_bytes(b"not a zip")
    with pytest.raises(SomgenError, match="episode 4: not a readable .npz"):
        read_prediction(tmp_path / "4.npz", SHAPE, "4")


def test_bit_packed_maps_and_snapshots_read_like_bool(tmp_path, occ):
    from somgen.evaluation.predictions import pack_prediction

    rng = np.random.default_rng(3)
    seen_s = rng.random((3, *SHAPE)) < 0.5  # W = 7: one padding bit per packed row
    occ_s = rng.random((3, *SHAPE)) < 0.5
    arrays = pack_prediction({"occupancy": occ, "seen": seen_s[-1], "steps": np.array([0, 50, 60]),
                              "occupancy_steps": occ_s, "seen_steps": seen_s})
    assert sorted(arrays) == ["grid_shape", "occupancy_bits", "occupancy_steps_bits", "seen_bits", "seen_steps_bits", "steps"]
    assert arrays["occupancy_bits"].shape == (5, 1) and arrays["seen_steps_bits"].shape == (3, 5, 1)
    assert arrays["grid_shape"].tolist() == [5, 7]
    np.savez_compressed(tmp_path / "a.npz", **arrays)
    np.savez(tmp_path / "b.npz", occupancy_bits=np.packbits(occ > 0.5, axis=-1) | 1,  # padding bits set: ignored
             seen_bits=np.packbits(seen_s[0], axis=-1))
    p = read_prediction(tmp_path / "a.npz", SHAPE, "a")
    np.testing.assert_array_equal(p.occupancy, occ > 0.5)
    np.testing.assert_array_equal(p.seen, seen_s[-1])
    np.testing.assert_array_equal(p.occupancy_steps, occ_s)
    np.testing.assert_array_equal(p.seen_steps, seen_s)
    q = read_prediction(tmp_path / "b.npz", SHAPE, "b")
    np.testing.assert_array_equal(q.occupancy, occ > 0.5)
    np.testing.assert_array_equal(q.seen, seen_s[0])
    r = read_prediction(tmp_path / "a.npz", None, "a")  # no grid given: the one the file records
    np.testing.assert_array_equal(r.occupancy, occ > 0.5)


def test_every_form_written_reads_back_the_same_arrays(tmp_path, occ):
    """The agents' writer (bit-packed, deflate level 1), older agents' files, bool, uint8 and float32: the
    reader returns exactly ``B`` of what was written, the same arrays for every form."""
    from somgen.agent.run import _save_npz

    rng = np.random.default_rng(5)
    seen = rng.random(SHAPE) < 0.5
    occ_s = rng.random((2, *SHAPE)).astype(np.float32)
    seen_s = rng.random((2, *SHAPE)) < 0.5
    steps = np.array([0, 50])
    for i, (form, arrays) in enumerate(prediction_forms(occ, seen, steps, occ_s, seen_s).items()):
        path = tmp_path / f"{i}.npz"
        _save_npz(path, arrays)
        p = read_prediction(path, SHAPE, str(i))
        for got, want in ((p.occupancy, occ > 0.5), (p.seen, seen), (p.occupancy_steps, occ_s > 0.5),
                          (p.seen_steps, seen_s)):
            assert got.dtype == np.bool_, form
            np.testing.assert_array_equal(got, want, err_msg=form)
        assert p.steps.tolist() == [0, 50], form


def test_corrupt_or_short_bit_arrays_are_one_error_naming_the_file(tmp_path, occ):
    from somgen.agent.run import _save_npz
    from somgen.evaluation.predictions import pack_prediction

    good = pack_prediction({"occupancy": occ, "seen": occ > 0.2})
    cases = {
        "short rows": ({**good, "seen_bits": good["seen_bits"][:4]}, r"'seen_bits' is uint8 \(4, 1\), expected uint8"),
        "no grid": (dict(good, grid_shape=np.array([5])), r"'grid_shape' is int64 \(1,\), expected 2 positive"),
        "other grid": (dict(good, grid_shape=np.array([5, 9])), r"records a 5 x 9 grid, the episode's SOM grid is 5 x 7"),
        "snapshots short": ({**good, "steps": np.array([0, 1]),
                             "occupancy_steps_bits": np.stack([good["occupancy_bits"]]),
                             "seen_steps_bits": np.stack([good["seen_bits"]] * 2)},
                            r"'occupancy_steps_bits' has shape \(1, 5, 7\), expected \(2, 5, 7\)"),
    }
    for name, (arrays, match) in cases.items():
        path = tmp_path / "ep7.npz"
        _save_npz(path, arrays)
        with pytest.raises(SomgenError, match=match) as info:
            read_prediction(path, SHAPE, "ep7")
        assert str(path) in info.value.line() and "episode ep7" in info.value.line(), name
    # the stored bytes of a packed map damaged (its CRC fails) or cut short
    np.savez(tmp_path / "plain.npz", **pack_prediction({"occupancy": np.ones((64, 64)), "seen": np.ones((64, 64))}))
    raw = (tmp_path / "plain.npz").read_bytes()
    at = raw.index(b"\xff" * 64)  # inside the first packed map (the zip headers hold no such run)
    (tmp_path / "crc.npz").write_bytes(raw[:at] + b"\x00" + raw[at + 1:])
    with pytest.raises(SomgenError, match=r"crc.npz: episode e: member 'occupancy_bits' (is not a readable array|cannot be read)"):
        read_prediction(tmp_path / "crc.npz", (64, 64), "e")
    (tmp_path / "cut.npz").write_bytes(raw[:at + 100])
    with pytest.raises(SomgenError, match=r"cut.npz: episode e: "):
        read_prediction(tmp_path / "cut.npz", (64, 64), "e")


def test_bad_packed_and_uint8_maps_are_refused(tmp_path, occ):
    np.savez(tmp_path / "a.npz", occupancy_bits=np.zeros((5, 2), np.uint8), seen=np.ones(SHAPE, bool))
    with pytest.raises(SomgenError, match=r"'occupancy_bits' is uint8 \(5, 2\), expected uint8 \(\.\.\., 5, 1\)"):
        read_prediction(tmp_path / "a.npz", SHAPE, "a")
    np.savez(tmp_path / "b.npz", occupancy=np.full(SHAPE, 255, np.uint8), seen=np.ones(SHAPE, bool))
    with pytest.raises(SomgenError, match=r"'occupancy' has values in \[255, 255\], outside \[0, 1\]"):
        read_prediction(tmp_path / "b.npz", SHAPE, "b")
