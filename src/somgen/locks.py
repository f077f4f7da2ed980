"""One lock per output folder: a second run into the same folder waits for the first, then resumes.

``output_lock(folder, outputs)`` holds an exclusive ``flock`` on ``folder/.somgen.lock`` while a stage
writes there. The kernel drops the lock when its process dies (even by ``kill -9``), so a lock is never
stale; the file itself is removed on release. Once the lock is held no other somgen run writes in the
folder, so the temporary files of the given outputs (``.<name>.*`` from :mod:`somgen.atomic`) are orphans of
a killed run and are removed. A waiting run then finds the first run's outputs and applies the resume rule
(:mod:`somgen.fingerprint`): it skips them when they match, else refuses; reports are never mixed.
"""
from __future__ import annotations

import contextlib
import fnmatch
import logging
import os
import shutil
import time
from collections.abc import Iterable, Iterator
from pathlib import Path

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows: no locking, single runs only
    fcntl = None  # type: ignore[assignment]

log = logging.getLogger("somgen")

LOCK_NAME = ".somgen.lock"


def _acquire(path: Path) -> int:
    """An fd holding the exclusive lock of ``path`` (waiting for another holder, logged once)."""
    waited = False
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
        if fcntl is None:
            return fd
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            if not waited:
                holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "?"
                log.info("%s: waiting for the somgen run (pid %s) writing there", path.parent, holder)
                waited = True
            fcntl.flock(fd, fcntl.LOCK_EX)
        try:
            same = os.fstat(fd).st_ino == os.stat(path).st_ino     # not a file the previous holder unlinked
        except FileNotFoundError:
            same = False
        if same:
            os.ftruncate(fd, 0)
            os.pwrite(fd, str(os.getpid()).encode("ascii"), 0)
            return fd
        os.close(fd)
        time.sleep(0.01)


def clean_orphans(folder: Path, outputs: Iterable[str]) -> list[Path]:
    """Remove the temporary files and folders (``.<output>.*``) that writing ``outputs`` leaves when killed.

    ``outputs`` are file names or glob patterns of them (``variant_*.h5``); ``content`` covers the
    ``.content.*`` folders of an episode split's content layout.
    """
    removed = []
    names = list(outputs)
    for p in folder.iterdir() if folder.is_dir() else ():
        if not p.name.startswith(".") or p.name == LOCK_NAME:
            continue
        if any(fnmatch.fnmatchcase(p.name, f".{n}.*") for n in names):
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p, ignore_errors=True)
            else:
                with contextlib.suppress(FileNotFoundError):
                    p.unlink()
            removed.append(p)
    if removed:
        log.info("%s: removed %d temporary file(s) of an interrupted run", folder, len(removed))
    return removed


@contextlib.contextmanager
def output_lock(folder: str | os.PathLike, outputs: Iterable[str] = ()) -> Iterator[Path]:
    """Hold the lock of ``folder`` (created if needed) and clean the orphaned temporaries of ``outputs``."""
    folder = Path(folder)
    created = not folder.exists()
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / LOCK_NAME
    fd = _acquire(path)
    try:
        clean_orphans(folder, outputs)
        yield folder
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(path)
        os.close(fd)
        if created:
            with contextlib.suppress(OSError):
                folder.rmdir()          # only if the run left it empty


@contextlib.contextmanager
def output_locks(folders: Iterable[str | os.PathLike], outputs: Iterable[str] = ()) -> Iterator[list[Path]]:
    """The locks of several folders, taken in sorted order (two runs never wait on each other)."""
    names = list(outputs)
    with contextlib.ExitStack() as stack:
        held = [stack.enter_context(output_lock(f, names))
                for f in sorted({os.path.abspath(f) for f in folders})]
        yield held
