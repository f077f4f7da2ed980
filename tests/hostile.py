"""Hostile and broken input files for the untrusted-input table and the fuzz suite, and an audit of opens.

Every maker writes into the folder it is given and returns the path; a valid source file is never changed.
:class:`OpenAudit` is a ``sys.addaudithook`` hook that records the files Python opens and can make chosen
folders read-only (EROFS) or full (ENOSPC) for writes: the tests run as root, where ``chmod`` stops nothing.
"""
from __future__ import annotations

import errno
import gzip
import io
import json
import os
import shutil
import sys
import zipfile
from pathlib import Path

import h5py
import numpy as np
from sh3d_helpers import MARKER_OBJ, WALLS

#: A one-room home whose only model is ``test/marker.obj`` beside it.
MIN_HOME = ("<?xml version='1.0'?>\n<home version='5500' name='T' wallHeight='250.0'>\n"
            "  <pieceOfFurniture catalogId='eTeks#bed' name='Bed' model='{model}' x='200' y='150' "
            "width='140' depth='190' height='50'/>\n{walls}\n</home>\n")


def home_text(model: str = "test/marker.obj", walls: str = WALLS) -> str:
    return MIN_HOME.format(model=model, walls=walls)


def write_min_home(folder: Path, text: str | None = None, obj: str = MARKER_OBJ, name: str = "home.xml") -> Path:
    (folder / "test").mkdir(parents=True, exist_ok=True)
    (folder / "test" / "marker.obj").write_text(obj)
    path = folder / name
    path.write_text(home_text() if text is None else text)
    return path


# ------------------------------------------------------------------------------------------ SOM files
def som_copy(src: Path, dst: Path, **attrs) -> Path:
    """A copy of a SOM with attributes replaced (``None`` deletes one)."""
    dst.parent.mkdir(parents=True, exist_ok=True)
    shutil.copy(src, dst)
    with h5py.File(dst, "r+") as f:
        for key, value in attrs.items():
            if value is None:
                del f.attrs[key]
            else:
                f.attrs[key] = value
    return dst


def som_rebuilt(src: Path, dst: Path, replace: dict | None = None, skip: tuple[str, ...] = ()) -> Path:
    """A SOM written anew with its attributes, some datasets replaced by ``replace[name](f, original)``."""
    replace = replace or {}
    dst.parent.mkdir(parents=True, exist_ok=True)
    with h5py.File(src, "r") as a, h5py.File(dst, "w") as b:
        for k, v in a.attrs.items():
            b.attrs[k] = v
        for name in a:
            if name in skip:
                continue
            if name in replace:
                replace[name](b, a[name])
            else:
                a.copy(a[name], b, name)
    return dst


def external_storage(secret: Path):
    """A ``replace`` maker: the dataset's bytes live in ``secret`` (HDF5 external storage)."""
    def make(f, ds):
        f.create_dataset(ds.name.lstrip("/"), shape=ds.shape, dtype=ds.dtype,
                         external=[(os.fspath(secret), 0, h5py.h5f.UNLIMITED)])
    return make


def external_link(target: Path):
    def make(f, ds):
        with h5py.File(target, "w") as t:
            t.create_dataset("x", data=ds[()])
        f[ds.name.lstrip("/")] = h5py.ExternalLink(os.fspath(target), "/x")
    return make


def virtual(target: Path):
    def make(f, ds):
        with h5py.File(target, "w") as t:
            t.create_dataset("x", data=ds[()])
        layout = h5py.VirtualLayout(shape=ds.shape, dtype=ds.dtype)
        layout[...] = h5py.VirtualSource(os.fspath(target), "x", shape=ds.shape)
        f.create_virtual_dataset(ds.name.lstrip("/"), layout, fillvalue=0)
    return make


def declared(shape: tuple[int, ...], dtype=None):
    """A ``replace`` maker: a chunked dataset of ``shape`` with no chunk written (a few KB on disk)."""
    def make(f, ds):
        chunks = tuple(min(s, 64) for s in shape)
        f.create_dataset(ds.name.lstrip("/"), shape=shape, dtype=dtype or ds.dtype, chunks=chunks, fillvalue=0)
    return make


def retyped(dtype, shape=None):
    def make(f, ds):
        f.create_dataset(ds.name.lstrip("/"), data=np.zeros(shape or ds.shape, dtype=dtype))
    return make


def huge_som(src: Path, dst: Path, rows: int, cols: int) -> Path:
    """An ~10 KB SOM that declares a ``rows x cols`` map (every dataset, consistently)."""
    with h5py.File(src, "r") as a:
        c1 = a["som"].shape[2]
        variant = "diff" in a
    replace = {"som": declared((rows, cols, c1)), "navigable": declared((rows, cols))}
    if variant:
        replace["diff"] = declared((rows, cols))
    return som_rebuilt(src, dst, replace)


# ------------------------------------------------------------------------------ episodes, npz, zips
def write_gz_json(path: Path, obj, raw: bytes | None = None) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(gzip.compress(raw if raw is not None else json.dumps(obj).encode(), mtime=0))
    return path


def gzip_bomb(path: Path, nbytes: int) -> Path:
    """A small gzip file of ``nbytes`` of spaces after a JSON opening."""
    comp = gzip.compress(b'{"episodes": [' + b" " * nbytes, compresslevel=9, mtime=0)
    path.write_bytes(comp)
    return path


def write_npz(path: Path, **arrays) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as f:
        np.savez(f, **arrays)
    return path


def npz_with_header(path: Path, members: dict[str, np.ndarray], key: str, shape: tuple[int, ...], dtype="<f4") -> Path:
    """An .npz of ``members`` plus ``key.npy`` whose header declares ``shape`` and holds no data."""
    write_npz(path, **members)
    buf = io.BytesIO()
    np.lib.format.write_array_header_2_0(buf, {"descr": dtype, "fortran_order": False, "shape": shape})
    with zipfile.ZipFile(path, "a") as z:
        z.writestr(f"{key}.npy", buf.getvalue())
    return path


def zip_bomb(path: Path, member: str, nbytes: int, prefix: bytes = b"") -> Path:
    block = b" " * (1 << 20)
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=9) as z, \
            z.open(member, "w", force_zip64=True) as f:
        f.write(prefix)
        for _ in range(nbytes // len(block) + 1):
            f.write(block)
    return path


def flip_bits(data: bytes, positions: list[int]) -> bytes:
    out = bytearray(data)
    for p in positions:
        out[p % len(out)] ^= 1 << (p % 8)
    return bytes(out)


# ------------------------------------------------------------------------------------------ the audit
_WRITE_FLAGS = os.O_WRONLY | os.O_RDWR | os.O_CREAT | os.O_APPEND | os.O_TRUNC


class OpenAudit:
    """Records Python-level opens while active; writes under ``readonly``/``full`` folders fail like the OS would."""

    def __init__(self) -> None:
        self.active = False
        self.opened: list[str] = []
        self.readonly: list[str] = []
        self.full: list[str] = []
        sys.addaudithook(self._hook)

    def start(self, readonly=(), full=()) -> None:
        self.opened, self.active = [], True
        self.readonly = [os.path.realpath(p) for p in readonly]
        self.full = [os.path.realpath(p) for p in full]

    def stop(self) -> list[str]:
        self.active = False
        return self.opened

    @staticmethod
    def _under(path: str, roots: list[str]) -> bool:
        return any(path == r or path.startswith(r + os.sep) for r in roots)

    def _refuse(self, path: str) -> None:
        if self._under(path, self.readonly):
            raise OSError(errno.EROFS, "Read-only file system", path)
        if self._under(path, self.full):
            raise OSError(errno.ENOSPC, "No space left on device", path)

    def _hook(self, event: str, args) -> None:
        if not self.active:
            return
        if event == "open":
            path, mode, flags = (tuple(args) + (None, None))[:3]
            if isinstance(path, int) or path is None:
                return
            path = os.path.realpath(os.fsdecode(path))
            self.opened.append(path)
            writing = (isinstance(mode, str) and any(c in mode for c in "wax+")) or \
                      (isinstance(flags, int) and bool(flags & _WRITE_FLAGS))
            if writing:
                self._refuse(path)
        elif event in ("os.mkdir", "os.rename", "os.remove", "os.rmdir", "os.truncate"):
            target = args[1] if event == "os.rename" else args[0]
            if isinstance(target, (str, bytes, os.PathLike)):
                self._refuse(os.path.realpath(os.fsdecode(target)))
