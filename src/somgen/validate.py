"""Validation of numbers at the boundary: finite, in range, and within the memory they would need.

Library functions call these on their parameters (errors name the parameter); the CLI uses the click
types at the bottom, which report the flag. Memory: :func:`check_bytes` compares an estimate of what an
allocation needs with :func:`max_memory` (``--max-memory``, the environment variable ``SOMGEN_MAX_MEMORY``,
or by default a quarter of the machine's RAM, so that a few ``--jobs`` workers fit) and refuses with both
figures in the message.
"""
from __future__ import annotations

import contextlib
import math
import os
import re
from collections.abc import Iterable, Iterator
from typing import Any

import click

from .errors import SomgenError

_DEFAULT_SHARE = 0.25
_UNITS = {"": 1, "b": 1, "k": 1 << 10, "kb": 1 << 10, "m": 1 << 20, "mb": 1 << 20, "g": 1 << 30, "gb": 1 << 30,
          "t": 1 << 40, "tb": 1 << 40}
_limit: int | None = None


def number(value: Any, name: str, lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
           hi_open: bool = False, todo: str | None = None, path: str | os.PathLike | None = None) -> float:
    """``value`` as a finite float in ``[lo, hi]`` (open ends with ``lo_open``/``hi_open``), else a SomgenError."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) and not _is_numpy_number(value):
        raise SomgenError(path, f"{name} is {value!r}, not a number", todo or _range_todo(name, lo, hi, lo_open, hi_open))
    x = float(value)
    bad = (not math.isfinite(x) or (lo is not None and (x <= lo if lo_open else x < lo))
           or (hi is not None and (x >= hi if hi_open else x > hi)))
    if bad:
        raise SomgenError(path, f"{name} {x:g} is {'not finite' if not math.isfinite(x) else 'out of range'}",
                          todo or _range_todo(name, lo, hi, lo_open, hi_open))
    return x


def integer(value: Any, name: str, lo: int | None = None, hi: int | None = None, *, todo: str | None = None,
            path: str | os.PathLike | None = None) -> int:
    """``value`` as an int in ``[lo, hi]``; floats must be whole (``10.0`` is 10, ``10.5`` is refused)."""
    x = number(value, name, lo, hi, todo=todo, path=path)
    if x != int(x):
        raise SomgenError(path, f"{name} {x:g} is not a whole number", todo or _range_todo(name, lo, hi, False, False))
    return int(x)


def _is_numpy_number(value: Any) -> bool:
    import numpy as np

    return isinstance(value, np.generic) and np.issubdtype(type(value), np.number)


def _range_todo(name: str, lo, hi, lo_open: bool, hi_open: bool) -> str:
    if lo is not None and hi is not None:
        return f"give {name} in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    if lo is not None:
        return f"give {name} {'>' if lo_open else '>='} {lo:g}"
    if hi is not None:
        return f"give {name} {'<' if hi_open else '<='} {hi:g}"
    return f"give {name} a finite number"


def parse_bytes(text: str | int) -> int:
    """``"4G"``, ``"512M"``, ``"1.5GB"`` or a plain number of bytes as an int; ValueError otherwise."""
    if isinstance(text, int) and not isinstance(text, bool):
        if text <= 0:
            raise ValueError(f"{text} is not a positive size")
        return text
    m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+)\s*([kmgt]?b?)\s*", str(text).lower())
    if not m:
        raise ValueError(f"{text!r} is not a size like 4G, 512M or 1000000")
    size = int(float(m.group(1)) * _UNITS[m.group(2)])
    if size <= 0:
        raise ValueError(f"{text!r} is not a positive size")
    return size


def machine_memory() -> int:
    """The machine's physical RAM in bytes (8 GiB when the OS does not say)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 8 << 30


def max_memory() -> int:
    """Bytes one allocation may need: :func:`set_max_memory`, else ``$SOMGEN_MAX_MEMORY``, else a quarter of the RAM."""
    if _limit is not None:
        return _limit
    env = os.environ.get("SOMGEN_MAX_MEMORY")
    if env:
        try:
            return parse_bytes(env)
        except ValueError:
            raise SomgenError(None, f"SOMGEN_MAX_MEMORY={env!r} is not a size", "give e.g. SOMGEN_MAX_MEMORY=4G") from None
    return int(machine_memory() * _DEFAULT_SHARE)


def set_max_memory(limit: int | str | None) -> None:
    """Set the limit of :func:`check_bytes` for this process (None restores the default).

    The value also goes to ``$SOMGEN_MAX_MEMORY`` so ``--jobs`` worker processes inherit it.
    """
    global _limit
    _limit = None if limit is None else parse_bytes(limit)
    if _limit is None:
        os.environ.pop("SOMGEN_MAX_MEMORY", None)
    else:
        os.environ["SOMGEN_MAX_MEMORY"] = str(_limit)


@contextlib.contextmanager
def memory_limit_scope() -> Iterator[None]:
    """Restore the limit (and ``$SOMGEN_MAX_MEMORY``) on exit: for in-process runs of the CLI."""
    global _limit
    saved = (_limit, os.environ.get("SOMGEN_MAX_MEMORY"))
    try:
        yield
    finally:
        _limit = saved[0]
        if saved[1] is None:
            os.environ.pop("SOMGEN_MAX_MEMORY", None)
        else:
            os.environ["SOMGEN_MAX_MEMORY"] = saved[1]


def human_bytes(n: float) -> str:
    """``1.5 GB``-style figure (powers of 1024)."""
    for unit in ("B", "KB", "MB", "GB", "TB", "PB"):
        if abs(n) < 1024 or unit == "PB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} PB"


def check_bytes(nbytes: float, what: str, path: str | os.PathLike | None = None, todo: str | None = None) -> int:
    """Refuse an allocation of about ``nbytes`` above :func:`max_memory`, naming ``what`` and both figures."""
    limit = max_memory()
    if not math.isfinite(nbytes) or nbytes > limit:
        raise SomgenError(path, f"{what} would need {human_bytes(nbytes)}, above the memory limit of {human_bytes(limit)}",
                          todo or "use a smaller size or coarser resolution, or raise `max_memory`", ("max_memory",))
    return int(nbytes)


def check_shape(shape: Iterable[Any], itemsize: int, what: str, path: str | os.PathLike | None = None,
                todo: str | None = None) -> tuple[int, ...]:
    """Non-negative whole dimensions whose array of ``itemsize`` bytes fits :func:`check_bytes`."""
    dims = tuple(integer(d, f"{what} dimension", 0, path=path, todo=todo) for d in shape)
    check_bytes(float(math.prod(dims)) * itemsize, what, path, todo)
    return dims


class FiniteFloat(click.ParamType):
    """A click float that is finite and within bounds (the message names the flag)."""

    name = "float"

    def __init__(self, lo: float | None = None, hi: float | None = None, lo_open: bool = False,
                 hi_open: bool = False) -> None:
        self.lo, self.hi, self.lo_open, self.hi_open = lo, hi, lo_open, hi_open

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> float:
        if isinstance(value, float) and not isinstance(value, bool) and self._ok(value):
            return value
        try:
            x = float(value)
        except (TypeError, ValueError):
            self.fail(f"{value!r} is not a number", param, ctx)
        if not self._ok(x):
            self.fail(f"{x:g} is {'not finite' if not math.isfinite(x) else 'out of range'}; "
                      f"{_range_todo('a value', self.lo, self.hi, self.lo_open, self.hi_open)}", param, ctx)
        return x

    def _ok(self, x: float) -> bool:
        return (math.isfinite(x) and not (self.lo is not None and (x <= self.lo if self.lo_open else x < self.lo))
                and not (self.hi is not None and (x >= self.hi if self.hi_open else x > self.hi)))


class ByteSize(click.ParamType):
    """A size such as ``4G`` or ``512M`` (for ``--max-memory``)."""

    name = "size"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> int:
        try:
            return parse_bytes(value)
        except ValueError as exc:
            self.fail(str(exc), param, ctx)
