"""validate.py, untrusted.py and translate.py: numbers, the memory limit, safe readers, one-line failures."""
from __future__ import annotations

import errno
import gzip
import os
import zipfile

import h5py
import numpy as np
import pytest

from somgen.errors import SomgenError
from somgen.translate import as_somgen_error
from somgen.untrusted import NpzReader, confined, read_gzip, regular_file
from somgen.validate import (
    check_bytes,
    integer,
    max_memory,
    memory_limit_scope,
    number,
    parse_bytes,
    set_max_memory,
)


def test_numbers_are_finite_in_range_and_whole_where_needed():
    assert number(0.05, "resolution", 0.001, 10.0) == 0.05
    assert integer(10.0, "episodes") == 10 and integer(np.int64(3), "k", 0) == 3
    for value, what in ((float("nan"), "not finite"), (float("inf"), "not finite"), (-1.0, "out of range"),
                        ("0.05", "not a number"), (True, "not a number"), (None, "not a number")):
        with pytest.raises(SomgenError, match=what):
            number(value, "resolution", 0.001, 10.0)
    with pytest.raises(SomgenError, match=r"give hfov in \(0, 180\)"):
        number(180.0, "hfov", 0.0, 180.0, lo_open=True, hi_open=True)
    with pytest.raises(SomgenError, match="not a whole number"):
        integer(10.5, "episodes")


def test_sizes_and_the_memory_limit():
    assert parse_bytes("4G") == 4 << 30 and parse_bytes("512m") == 512 << 20 and parse_bytes("1.5KB") == 1536
    assert parse_bytes(1000) == 1000
    for bad in ("abc", "0", "-5G", "4 X"):
        with pytest.raises(ValueError):
            parse_bytes(bad)
    with memory_limit_scope():
        set_max_memory("1M")
        assert max_memory() == 1 << 20 and os.environ["SOMGEN_MAX_MEMORY"] == str(1 << 20)
        assert check_bytes(1000, "x") == 1000
        with pytest.raises(SomgenError, match=r"a map would need 2\.0 MB, above the memory limit of 1\.0 MB"):
            check_bytes(2 << 20, "a map")
    assert max_memory() != 1 << 20 and "SOMGEN_MAX_MEMORY" not in os.environ


def test_regular_files_only(tmp_path):
    (tmp_path / "f").write_text("x")
    os.mkfifo(tmp_path / "p")
    assert regular_file(tmp_path / "f") == tmp_path / "f"
    for path, what in ((tmp_path / "p", "is a FIFO"), (tmp_path, "is a folder"), ("/dev/null", "is a device"),
                       (tmp_path / "none", "no such file")):
        with pytest.raises(SomgenError, match=what):
            regular_file(path)


def test_confined_resolves_symlinks_before_the_check(tmp_path):
    root, outside = tmp_path / "res", tmp_path / "secret"
    (root / "m").mkdir(parents=True)
    outside.write_text("s")
    (root / "m/a.obj").write_text("v")
    (root / "m/link.obj").symlink_to(outside)
    assert confined([root], "m/a.obj") == (root / "m/a.obj").resolve()
    assert confined([root], "m/../m/a.obj") == (root / "m/a.obj").resolve()
    for name in ("m/link.obj", "../secret", str(outside), "m/none.obj"):
        assert confined([root], name) is None


def test_gzip_and_npz_limits(tmp_path):
    (tmp_path / "a.gz").write_bytes(gzip.compress(b"x" * 5000))
    assert read_gzip(tmp_path / "a.gz", limit=5000) == b"x" * 5000
    with pytest.raises(SomgenError, match="decompresses to more than 4.9 KB"):
        read_gzip(tmp_path / "a.gz", limit=4999)
    np.savez(tmp_path / "p.npz", a=np.arange(6).reshape(2, 3), big=np.zeros(300_000))
    with memory_limit_scope():
        set_max_memory("1M")
        with NpzReader(tmp_path / "p.npz") as z:
            assert z.files == ["a", "big"] and z.header("big") == ((300_000,), np.dtype("<f8"))
            np.testing.assert_array_equal(z["a"], np.arange(6).reshape(2, 3))
            with pytest.raises(SomgenError, match=r"member 'big' float64 \(300000,\) would need 2\.3 MB"):
                z["big"]


def test_npz_members_read_in_one_pass_equal_what_numpy_reads(tmp_path):
    """Every layout np.savez writes reads back equal (and writable): C and Fortran order, scalars, empty, text,
    bool, a compressed member larger than one 1 MB read; a member cut short is one error naming it."""
    arrays = {"c": np.arange(12.0).reshape(3, 4), "f": np.asfortranarray(np.arange(12).reshape(3, 4)),
              "scalar": np.array(5), "empty": np.zeros((0, 3)), "text": np.array(["ab", "c"]),
              "bits": np.packbits(np.eye(9, 11, dtype=bool), axis=-1),
              "big": np.random.default_rng(0).random((700, 300))}
    np.savez_compressed(tmp_path / "p.npz", **arrays)
    with NpzReader(tmp_path / "p.npz") as z:
        for key, want in arrays.items():
            got = z[key]
            assert got.dtype == want.dtype and got.shape == want.shape and got.flags.writeable, key
            np.testing.assert_array_equal(got, want)
        assert z["f"].flags.f_contiguous
    np.savez(tmp_path / "q.npz", big=arrays["big"])
    raw = (tmp_path / "q.npz").read_bytes()
    start = raw.index(b"\x93NUMPY")
    with zipfile.ZipFile(tmp_path / "short.npz", "w") as zf:  # a member whose data stops 100 bytes early
        zf.writestr("big.npy", raw[start:start + 128 + arrays["big"].nbytes - 100])
    with NpzReader(tmp_path / "short.npz") as z, pytest.raises(SomgenError, match=r"short.npz: member 'big' cannot "
                                                                  r"be read \(EOFError: 1679900 of 1680000 bytes"):
        z["big"]


def test_failures_the_user_causes_become_one_line():
    err = as_somgen_error(OSError(errno.ENOSPC, "No space left on device", "/data/out"))
    assert err.line() == "/data/out: no space left on the device; free disk space or write to another folder"
    err = as_somgen_error(PermissionError(errno.EACCES, "Permission denied", "/root/x"))
    assert err.line() == "/root/x: permission denied; check the permissions or choose another folder"
    assert "out of memory" in as_somgen_error(MemoryError()).line()
    try:
        h5py.File(b"\0not a path", "r")
    except Exception as exc:  # noqa: BLE001 - whatever h5py raises, it has a one-line form
        assert as_somgen_error(exc) is not None
    try:  # a bug in somgen (here a KeyError raised in this file) keeps its traceback
        {}["x"]
    except KeyError as exc:
        assert as_somgen_error(exc) is None
