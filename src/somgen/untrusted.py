"""Reading files that may be hostile without leaving them or exhausting memory (docs/untrusted-inputs.md).

- :func:`regular_file`: only regular files are opened (a FIFO would block, a device never ends).
- :func:`check_hdf5`: no external storage, virtual datasets or external links (they read other files).
- :func:`confined`: a relative path from a file resolved (symlinks included) inside its allowed folders.
- :class:`NpzReader`: ``.npz`` members read by name, each one's declared size checked before reading.
- :func:`read_gzip`, :func:`read_zip_member`: decompression stops at a size limit.
"""
from __future__ import annotations

import gzip
import math
import os
import stat
import zipfile
import zlib
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from .errors import SomgenError, SomgenFileNotFoundError
from .validate import check_bytes, human_bytes, max_memory

_CHUNK = 1 << 20


def regular_file(path: str | os.PathLike, what: str = "file", todo: str = "check the path") -> Path:
    """``path`` if it is a regular file (after symlinks); a SomgenError for missing, folders, FIFOs, devices."""
    p = Path(path)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise SomgenFileNotFoundError(p, f"no such {what}", todo) from None
    except OSError as exc:
        raise SomgenError(p, f"cannot read the {what} ({exc.strerror})", todo) from None
    if stat.S_ISDIR(st.st_mode):
        raise SomgenError(p, f"is a folder, not a {what}", todo)
    if not stat.S_ISREG(st.st_mode):
        kind = "FIFO" if stat.S_ISFIFO(st.st_mode) else "socket" if stat.S_ISSOCK(st.st_mode) else "device"
        raise SomgenError(p, f"is a {kind}, not a regular {what}", "give a regular file")
    return p


def check_hdf5(f: Any, path: str | os.PathLike) -> None:  # f: an open h5py.File
    """Refuse an open h5py file holding external links, externally stored or virtual datasets."""
    import h5py

    def visit(group: Any, prefix: str) -> None:
        for name in group:
            link = group.get(name, getlink=True)
            full = f"{prefix}/{name}"
            if isinstance(link, h5py.ExternalLink):
                raise SomgenError(path, f"'{full}' is an external link to {link.filename}",
                                  "give a self-contained HDF5 file (external links read other files)")
            if isinstance(link, h5py.SoftLink):
                continue
            obj = group[name]
            if isinstance(obj, h5py.Dataset):
                if obj.is_virtual:
                    raise SomgenError(path, f"dataset '{full}' is a virtual dataset",
                                      "give a self-contained HDF5 file (virtual datasets read other files)")
                if obj.id.get_create_plist().get_external_count() > 0:
                    raise SomgenError(path, f"dataset '{full}' uses external storage",
                                      "give a self-contained HDF5 file (external storage reads other files)")
            elif isinstance(obj, h5py.Group):
                visit(obj, full)

    visit(f, "")


def confined(folders: Iterable[str | os.PathLike], rel: str) -> Path | None:
    """The first existing regular file ``folder/rel`` whose real path stays inside its real ``folder``.

    Absolute paths and ``..`` that escape, directly or through a symlink, give None (as if missing).
    """
    for folder in folders:
        root = Path(folder).resolve()
        try:
            target = (root / rel).resolve()
        except (OSError, RuntimeError):
            continue
        if target != root and root not in target.parents:
            continue
        if target.is_file():
            return target
    return None


def _read_limited(stream, limit: int, path, what: str) -> bytes:
    out = bytearray()
    while True:
        block = stream.read(min(_CHUNK, limit + 1 - len(out)))
        if not block:
            return bytes(out)
        out += block
        if len(out) > limit:
            raise SomgenError(path, f"{what} decompresses to more than {human_bytes(limit)}",
                              "give a smaller file, or raise `max_memory` if it is genuine", ("max_memory",))


def read_gzip(path: str | os.PathLike, limit: int | None = None, what: str = "gzip file") -> bytes:
    """The decompressed bytes of a gzip file, refusing more than ``limit`` (default :func:`max_memory` / 4)."""
    limit = max_memory() // 4 if limit is None else limit
    with gzip.open(regular_file(path, what), "rb") as f:
        return _read_limited(f, limit, path, what)


def read_zip_member(z: zipfile.ZipFile, name: str, path: str | os.PathLike | None, limit: int | None = None) -> bytes:
    """One member of an open zip archive, refusing a declared or actual size above ``limit``."""
    limit = max_memory() // 4 if limit is None else limit
    info = z.getinfo(name)
    if info.file_size > limit:
        raise SomgenError(path, f"'{name}' declares {human_bytes(info.file_size)}, above the limit of {human_bytes(limit)}",
                          "give a smaller file, or raise `max_memory` if it is genuine", ("max_memory",))
    with z.open(info) as f:
        return _read_limited(f, limit, path, f"'{name}'")


class NpzReader:
    """A ``.npz`` whose members are read lazily by name, each checked against its declared size first."""

    def __init__(self, path: str | os.PathLike, what: str = ".npz file", todo: str = "check the file") -> None:
        self.path = regular_file(path, what, todo)
        self.todo = todo
        try:
            self._zip = zipfile.ZipFile(self.path)
        except (OSError, zipfile.BadZipFile, ValueError, EOFError) as exc:
            raise SomgenError(self.path, f"not a readable {what} ({exc.__class__.__name__})", todo) from None
        self.files = [n[:-4] for n in self._zip.namelist() if n.endswith(".npy")]

    def __enter__(self) -> NpzReader:  # noqa: PYI034 - not subclassed
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._zip.close()

    def __contains__(self, key: str) -> bool:
        return key in self.files

    def header(self, key: str) -> tuple[tuple[int, ...], np.dtype]:
        """The declared shape and dtype of member ``key`` (reads only its header)."""
        with self._member(key) as f:
            shape, _, dtype = self._header(key, f)
        return shape, dtype

    def _member(self, key: str):
        try:
            return self._zip.open(f"{key}.npy")
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            raise SomgenError(self.path, f"member '{key}' is not a readable array ({exc.__class__.__name__})", self.todo) from None

    def _header(self, key: str, f) -> tuple[tuple[int, ...], bool, np.dtype]:
        """``(shape, fortran_order, dtype)`` of the ``.npy`` header at the start of the open member ``f``."""
        try:
            version = np.lib.format.read_magic(f)
            read = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
            shape, fortran, dtype = read(f)
        except (OSError, ValueError, EOFError, zipfile.BadZipFile, SyntaxError, TypeError) as exc:
            raise SomgenError(self.path, f"member '{key}' is not a readable array ({exc.__class__.__name__})", self.todo) from None
        if dtype.hasobject:
            raise SomgenError(self.path, f"member '{key}' holds Python objects", self.todo)
        return tuple(int(d) for d in shape), bool(fortran), dtype

    def __getitem__(self, key: str) -> np.ndarray:
        """Member ``key``, refused above the memory limit before a byte of data is read.

        One pass over the member: numpy's header reader (:meth:`_header`) once, then the data read in 1 MB
        pieces straight into the array. ``np.lib.format.read_array`` after the same header check gives the
        same arrays and is not faster (it parses the header again and copies every piece out of a bytes
        object): 0.97-1.16 x our CPU seconds on a compressed 2001 x 2001 prediction, 0.91-1.28 x (mostly
        1.1-1.2 x) on a stored one, the agents' 1-2 ms packed file within noise (best of 7-15, several runs
        of ``benchmarks/bench_evaluate.py --episodes 0``, ``npz_member_read``, load 0.6-0.8): this loop stays."""
        if key not in self.files:
            raise KeyError(key)
        with self._member(key) as f:
            shape, fortran, dtype = self._header(key, f)
            count = math.prod(shape)
            check_bytes(float(count) * dtype.itemsize, f"member '{key}' {dtype} {shape}",
                        self.path, "give a smaller array, or raise `max_memory` if it is genuine")
            raw = np.empty(count * dtype.itemsize, dtype=np.uint8)
            data = raw.data  # a memoryview of the bytes
            try:
                got = 0
                while got < len(data):
                    n = f.readinto(data[got:got + _CHUNK])
                    if not n:
                        break
                    got += n
            except (OSError, ValueError, EOFError, TypeError, zipfile.BadZipFile, zlib.error) as exc:
                raise SomgenError(self.path, f"member '{key}' cannot be read ({exc.__class__.__name__}; truncated?)",
                                  self.todo) from None
        if got != len(data):
            raise SomgenError(self.path, f"member '{key}' cannot be read (EOFError: {got} of {len(data)} bytes; "
                              "truncated?)", self.todo)
        try:
            return raw.view(dtype).reshape(shape, order="F" if fortran else "C")
        except ValueError as exc:  # e.g. a dtype of no size
            raise SomgenError(self.path, f"member '{key}' is not a readable array ({exc})", self.todo) from None
