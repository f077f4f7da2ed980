"""Failures the user can cause that are not SomgenErrors, turned into one: OS errors, memory, library errors.

:func:`as_somgen_error` is what the CLI's ``main`` prints (``somgen: error: <file>: <what>; <what to do>``, the
parameters an error names as flags: :func:`cli_line`);
an exception it does not recognise is a bug in somgen and keeps its traceback.
"""
from __future__ import annotations

import errno
import functools
import re
import traceback

from .errors import SomgenError
from .validate import human_bytes, max_memory

_OS_TODO: dict[int | None, tuple[str, str]] = {
    errno.ENOSPC: ("no space left on the device", "free disk space or write to another folder"),
    errno.EDQUOT: ("disk quota exceeded", "free disk space or write to another folder"),
    errno.EFBIG: ("file too large for this file system or process limit", "write to another folder or raise the limit"),
    errno.EROFS: ("read-only file system", "write to a writable folder"),
    errno.EACCES: ("permission denied", "check the permissions or choose another folder"),
    errno.EPERM: ("operation not permitted", "check the permissions or choose another folder"),
    errno.EISDIR: ("is a folder", "give a file path, not a folder"),
    errno.ENOTDIR: ("a part of the path is a file, not a folder", "give a path whose folders are folders"),
    errno.ENOENT: ("no such file or folder", "check the path"),
    errno.EEXIST: ("already exists", "remove it or choose another path"),
    errno.ENAMETOOLONG: ("file name too long", "give a shorter path"),
    errno.EMFILE: ("too many open files", "raise the open-file limit (ulimit -n) or use fewer --jobs"),
    errno.EIO: ("input/output error", "check the disk"),
}
_LIBRARIES = ("h5py", "open3d", "trimesh", "PIL", "zipfile", "gzip", "zlib", "json", "cv2")


def _origin(exc: BaseException) -> str | None:
    """The third-party library whose frame raised ``exc`` (the innermost frame from one of them), if any."""
    for frame in reversed(traceback.extract_tb(exc.__traceback__)):
        for lib in _LIBRARIES:
            if f"/{lib}/" in frame.filename or frame.filename.endswith(f"/{lib}.py"):
                return lib
    return None


def as_somgen_error(exc: BaseException) -> SomgenError | None:
    """The one-line error of a failure the user can cause (or fix), or None for a bug in somgen."""
    if isinstance(exc, SomgenError):
        return exc
    if isinstance(exc, MemoryError):
        return SomgenError(None, f"out of memory ({exc or 'allocation failed'}; the limit is {human_bytes(max_memory())})",
                           "use a smaller map or coarser resolution, free memory, or use fewer --jobs")
    if isinstance(exc, OSError) and (exc.errno in _OS_TODO or exc.filename is not None):
        what, todo = _OS_TODO.get(exc.errno, (exc.strerror or str(exc), "check the path and the disk"))
        return SomgenError(exc.filename, what, todo)
    lib = _origin(exc)
    if lib is not None:
        detail = f"{exc.__class__.__name__}: {exc}".replace("\n", " ").strip()
        return SomgenError(None, f"{lib} failed ({detail[:300]})", "check the input file (it may be damaged); --debug shows where")
    if isinstance(exc, OSError):
        what, todo = _OS_TODO.get(exc.errno, (exc.strerror or str(exc), "check the paths and the disk"))
        return SomgenError(None, what, todo)
    return None


#: CLI flags whose name is not the parameter's with dashes (``max_memory`` -> ``--max-memory`` needs no entry).
FLAGS: dict[str, str] = {
    "project_root": "--data-root",
    "min_area_cells": "--min-area",
    "out_dir": "--out",
    "map_range": "--sensor-range",
    "sigma": "--depth-sigma",
    "predictions": "a PREDICTIONS_DIR",
    "runs": "--run NAME=DIR",
}


def flag(param: str) -> str:
    """The CLI flag of a library parameter: :data:`FLAGS`, else ``--`` and the name with dashes."""
    return FLAGS.get(param, "--" + param.replace("_", "-"))


def _as_flag(flag_name: str, m: re.Match) -> str:
    """``--flag value`` for a ``name=value`` match (the value without its quotes)."""
    return f"{flag_name} {next(g for g in m.groups() if g is not None)}"


def cli_text(text: str, params: tuple[str, ...]) -> str:
    """``text`` with the spellings of ``params`` as the CLI's flags.

    ``name=True`` -> ``--name``; ``name=value`` (quotes dropped) -> ``--name value``; `` `name` `` -> ``--name``.
    Only the parameters the error lists are rewritten, so a word like "floor" elsewhere stays as it is.
    """
    for p in params:
        f = flag(p)
        text = re.sub(rf"(?<![\w.]){re.escape(p)}=True\b", f, text)
        text = re.sub(rf"(?<![\w.]){re.escape(p)}=(?:'([^']*)'|\"([^\"]*)\"|([^\s,;)'\"]+))",
                      functools.partial(_as_flag, f), text)
        text = text.replace(f"`{p}`", f)
    return text


def cli_line(err: SomgenError) -> str:
    """:meth:`SomgenError.line` as the CLI says it: the parameters the error names as flags (not in its path)."""
    what, todo = cli_text(err.what, err.params), err.todo and cli_text(err.todo, err.params)
    parts = f"{err.path}: {what}" if err.path else what
    return f"{parts}; {todo}" if todo else parts


def cli_lines(err: SomgenError) -> list[str]:
    """The CLI's lines for ``err``: one, or for a batch that went on past failures (``keep_going``) one per
    failed task and then the count."""
    from .stages import TasksFailed

    if isinstance(err, TasksFailed) and err.errors:
        tail = f"{err.heading}; {err.todo}" if err.todo else err.heading
        return [f"{name}: {cli_line(e)}" for (name, _), e in zip(err.failed, err.errors)] + [tail]
    return [cli_line(err)]
