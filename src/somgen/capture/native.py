"""Small C kernels compiled once per machine with the system compiler and loaded with ctypes.

The one compile-and-cache helper of somgen's native code (the Embree packet kernel and the fused vote):
a kernel is compiled into somgen's cache folder (``$SOMGEN_CACHE`` or ``~/.cache/somgen``) under a name
made from a hash of its source, its compiler flags and whatever it links, so a change of any of them
builds a new file and an old one is never loaded by mistake. A cached kernel needs no compiler; the
file is written under a temporary name and renamed, so concurrent builders leave one complete file.
ctypes releases the GIL during every call, so Python threads run kernels in parallel.
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
from collections.abc import Callable
from pathlib import Path

#: Flags every kernel is compiled with: no FMA contraction, so float results equal numpy's to the bit.
BASE_FLAGS = ("-shared", "-fPIC", "-std=c99", "-ffp-contract=off")
#: Portable optimisation flags (any x86-64 / aarch64 machine runs the result).
PORTABLE = ("-O2",)


def cache_dir() -> Path:
    """Where compiled kernels are cached: ``$SOMGEN_CACHE``, else ``~/.cache/somgen``."""
    return Path(os.environ.get("SOMGEN_CACHE") or Path.home() / ".cache" / "somgen")


def compiler() -> str | None:
    """The C compiler: ``$CC``, else ``cc`` or ``gcc`` on the PATH (None when there is none)."""
    return os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")


def build(source: Path, flags: tuple[str, ...] = PORTABLE, link: tuple[str, ...] = ()) -> Path:
    """Path of ``source`` compiled into a shared library, compiling it first when it is not cached.

    ``flags`` are the optimisation flags (added to :data:`BASE_FLAGS`), ``link`` the linker arguments
    (libraries); both are part of the cache key. Raises OSError when there is no compiler or the
    compilation fails.
    """
    options = (*BASE_FLAGS, *flags)
    key = hashlib.sha256(source.read_bytes() + " ".join(options + link).encode()).hexdigest()[:16]
    target = cache_dir() / f"{source.stem}-{key}.so"
    if target.exists():
        return target
    cc = compiler()
    if cc is None:
        raise OSError(f"no C compiler (cc) to build {source.name}")
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=target.parent) as tmp:
        out = Path(tmp) / target.name
        try:
            res = subprocess.run([cc, *options, str(source), "-o", str(out), *link], capture_output=True,
                                 text=True, check=False)
        except OSError as exc:
            raise OSError(f"cannot compile {source.name}: {exc}") from exc
        if res.returncode != 0:
            raise OSError(f"cannot compile {source.name}: {res.stderr.strip()[:300]}")
        os.replace(out, target)
    return target


def load_once(cache: list, load: Callable[[], ctypes.CDLL]) -> ctypes.CDLL | None:
    """A kernel loaded once per process: ``load()`` the first time (kept in ``cache``, a module's ``[]``),
    then the same library; None for good when it raised OSError (no C compiler, a failed build)."""
    if not cache:
        try:
            cache.append(load())
        except OSError:
            cache.append(None)
    return cache[0]
