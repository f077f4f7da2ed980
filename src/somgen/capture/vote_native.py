"""The fused vote: ``vote_kernel.c`` (one pass per view, no per-ray temporaries) through ctypes.

Compiled and cached by :func:`somgen.capture.native.build` (no Embree needed). :class:`FusedVote` holds
one scratch set per thread and votes a batch's views into the accumulator's counts in place; threads
take contiguous ranges of views and add their counts atomically (integer additions commute, so the
counts do not depend on the split). :mod:`somgen.capture.vote`'s numpy vote is the reference it equals.
"""
from __future__ import annotations

import ctypes
from dataclasses import dataclass, fields
from functools import cached_property
from pathlib import Path

import numpy as np

from ..errors import SomgenValueError
from . import native
from .threads import run, view_chunks

SOURCE = Path(__file__).with_name("vote_kernel.c")
#: Per-ray constants the kernel reads, in this order (``NCONST`` in the C source).
CONSTANTS = ("lo", "hi", "drow", "dcol", "dy")
#: Integer dtypes the kernel reads labels and lookups in, by its code (negative: unsigned).
KINDS = {np.dtype(np.int8): 1, np.dtype(np.int16): 2, np.dtype(np.int32): 4, np.dtype(np.uint32): -4,
         np.dtype(np.int64): 8}
#: Portable flags (-O3 vectorises the first pass with the SSE2 every x86-64 has).
FLAGS = ("-O3",)
_LIB: list = []  # [] not tried yet, [None] cannot be built here, [CDLL]
#: Entries the run path's vector stores may write past the last run (``RUN_PAD`` in the C source).
RUN_PAD = 16


def run_columns(num_classes: int) -> int:
    """Columns of the run path's class counts: the classes and one for free space, rounded up to 16."""
    return (num_classes + 16) // 16 * 16


def lookup_error(entries: int) -> SomgenValueError:
    """The error of a label outside the class lookup (both votes raise it)."""
    return SomgenValueError(None, f"a label indexes outside the class lookup of {entries} entries",
                            "pass hit triangle ids of this mesh")


def class_error(num_classes: int) -> SomgenValueError:
    """The error of a class outside ``0 .. num_classes - 1`` (both votes raise it)."""
    return SomgenValueError(None, f"a class outside 0..{num_classes - 1}",
                            "pass labels (or a lookup) with classes of the preset")


def takes_run_path(label_kind: int, lookup_kind: int, num_classes: int, pixels: int, lookup_len: int = 1) -> bool:
    """Whether the kernel votes these labels on its run path: build-som's uint32 triangle ids with an int8 /
    int16 class lookup of 1 to 2^31 - 1 entries (every run reads an entry; the gathers index in int32), up to
    255 classes (a class fits a byte of the majority's key) and 2^24 pixels a view (a count fits the key's
    other 24 bits)."""
    return (label_kind == KINDS[np.dtype(np.uint32)] and lookup_kind in (1, 2) and 0 < lookup_len < 1 << 31
            and num_classes <= 255 and pixels < 1 << 24)


def kernel() -> ctypes.CDLL | None:
    """The loaded vote kernel, or None where it cannot be compiled (no C compiler)."""
    return native.load_once(_LIB, lambda: load(FLAGS))


def load(flags: tuple[str, ...]) -> ctypes.CDLL:
    """The kernel compiled with ``flags`` (OSError when it cannot be), its argument types declared."""
    lib = ctypes.CDLL(str(native.build(SOURCE, flags)))
    sz, vp, i32, i64 = ctypes.c_size_t, ctypes.c_void_p, ctypes.c_int32, ctypes.c_int64
    lib.somgen_vote.restype = i64
    lib.somgen_vote.argtypes = [sz, sz, sz, sz, vp, vp, ctypes.c_int, vp, i64, ctypes.c_int, vp, vp,
                                i32, i32, i32, ctypes.c_float, vp, vp, ctypes.c_int, ctypes.c_int,
                                vp, vp, vp, vp, vp, vp, vp, vp, vp, ctypes.c_int, sz]
    return lib


def _ints(a: np.ndarray | None) -> tuple[np.ndarray | None, int]:
    """``a`` as a contiguous array of a dtype the kernel reads, and that dtype's code (0 for None)."""
    if a is None:
        return None, 0
    a = np.asarray(a)
    if a.dtype not in KINDS:
        a = a.astype(np.int64)
    a = np.ascontiguousarray(a)
    return a, KINDS[a.dtype]


@dataclass(frozen=True, eq=False)   # arrays: compared and hashed by identity
class Scratch:
    """One thread's working memory of the kernel for views of a given number of pixels: made once, reset
    by the kernel, which takes the arrays in this order (``mark`` .. ``dense`` in ``somgen_vote``). The run
    path (build-som's labels) uses the last three, the other labels the first six; arrays made with
    ``np.zeros`` / ``np.empty`` take memory only where the kernel writes."""

    mark: np.ndarray     # (2 * cells,) uint32: each cell's view stamp and slot
    token: np.ndarray    # (1,) uint32: the last view's stamp
    slot_of: np.ndarray  # (5 * slots,) int32: each slot's cell and its class counts' state
    records: np.ndarray  # (2 * pixels,) int32
    counts: np.ndarray   # (slots * classes,) uint32: the class counts of each slot
    code: np.ndarray     # (pixels,) int32: each pixel's cell code
    owner: np.ndarray    # (cells + 1,) uint32: each cell's last run in the current view
    runs: np.ndarray     # (3 * (pixels + RUN_PAD + 1),) int32: each run's first ray, code and key
    dense: np.ndarray    # ((pixels + 1) * run_columns(classes),) uint32: class counts per run, zero between views

    @classmethod
    def make(cls, cells: int, pixels: int, num_classes: int) -> Scratch:
        """The scratch of views of ``pixels`` rays on ``cells`` cells (slots: cells a view may touch)."""
        slots = min(pixels, cells)
        return cls(np.zeros(2 * cells, np.uint32), np.zeros(1, np.uint32), np.empty(5 * slots, np.int32),
                   np.empty(2 * pixels, np.int32), np.zeros(slots * num_classes, np.uint32), np.empty(pixels, np.int32),
                   np.zeros(cells + 1, np.uint32), np.empty(3 * (pixels + RUN_PAD + 1), np.int32),
                   np.zeros((pixels + 1) * run_columns(num_classes), np.uint32))

    @cached_property
    def addresses(self) -> tuple[int, ...]:
        """The arrays' addresses in the kernel's order, taken on first use and kept with the arrays they
        point into (``ctypes.data`` costs microseconds a call, which a one-image vote at every agent step
        would pay six times)."""
        return tuple(getattr(self, f.name).ctypes.data for f in fields(self))


class FusedVote:
    """The compiled vote of one :class:`~somgen.capture.vote.VoteAccumulator` (its counts, its scratch)."""

    def __init__(self, lib: ctypes.CDLL, cells: int, num_classes: int) -> None:
        self.lib, self.cells, self.num_classes = lib, int(cells), int(num_classes)
        self._scratch: dict[tuple[int, int], Scratch] = {}  # (thread, pixels) -> the thread's scratch

    def scratch(self, part: int, pixels: int) -> Scratch:
        """Thread ``part``'s :class:`Scratch` for views of ``pixels`` rays (made once)."""
        key = (part, pixels)
        s = self._scratch.get(key)
        if s is None:
            s = self._scratch[key] = Scratch.make(self.cells, pixels, self.num_classes)
        return s

    def add(self, n_obs: np.ndarray, votes: np.ndarray, window_shape: tuple[int, int], h_obstacle: float,
            consts: np.ndarray, views: np.ndarray, pixels: int, depth: np.ndarray, labels: np.ndarray,
            lookup: np.ndarray | None, threads: int) -> int:
        """Vote ``len(views)`` views into ``n_obs`` / ``votes`` in place; the number of points in the band.

        ``consts`` ``(5, period)`` float32 per-ray :data:`CONSTANTS` (ray i uses column ``i % period``),
        ``views`` ``(V, 3)`` float32 (continuous row and column of the origin, camera height).
        """
        depth = np.ascontiguousarray(depth, dtype=np.float32)
        labels_c, label_kind = _ints(labels)
        lookup_c, lookup_kind = _ints(lookup)
        period = consts.shape[1]
        rows, cols = window_shape
        size = n_obs.dtype.itemsize
        jobs = view_chunks(len(views), threads)
        run_path = int(takes_run_path(label_kind, lookup_kind, self.num_classes, pixels,
                                      0 if lookup_c is None else len(lookup_c)))

        def part(i: int, v0: int, v1: int) -> int:
            s = self.scratch(i, pixels).addresses
            assert labels_c is not None
            return int(self.lib.somgen_vote(
                v1 - v0, pixels, period, v0 * pixels, depth[v0 * pixels:].ctypes.data,
                labels_c[v0 * pixels:].ctypes.data, label_kind,
                None if lookup_c is None else lookup_c.ctypes.data, 0 if lookup_c is None else len(lookup_c),
                lookup_kind, consts.ctypes.data, views[v0:].ctypes.data, rows, cols, self.num_classes,
                h_obstacle, n_obs.ctypes.data, votes.ctypes.data, size, int(len(jobs) > 1),
                *s, run_path, self.cells))

        if not len(views):
            return 0
        order = {job: i for i, job in enumerate(jobs)}
        results = run(jobs, lambda v0, v1: part(order[(v0, v1)], v0, v1))
        if min(results) == -1:
            raise lookup_error(0 if lookup_c is None else len(lookup_c))
        if min(results) == -2:
            raise class_error(self.num_classes)
        return sum(results)
