"""A shared thread pool for the array work of the captures (numpy releases the GIL in its loops).

open3d's ``cast_rays`` already uses every core but holds the GIL; between two casts, filling the next
rays and voting the last hits are split by views over a few threads, so that they too use the cores.
Results never depend on the number of threads: each thread writes its own rows or returns counts
that are summed.
"""
from __future__ import annotations

import contextlib
import functools
import os
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

T = TypeVar("T")

#: At most this many threads.
MAX_THREADS = 8
_POOLS: dict[int, ThreadPoolExecutor] = {}
_LIMIT: list[int] = []


@functools.cache
def cores() -> int:
    """CPU cores this process may run on (its affinity mask where the platform has one), read once."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def default_threads() -> int:
    """The number of cores, at most :data:`MAX_THREADS` (or what :func:`set_threads` chose)."""
    if _LIMIT:
        return _LIMIT[-1]
    return max(1, min(cores(), MAX_THREADS))


def set_threads(threads: int | None) -> None:
    """Make :func:`default_threads` return ``threads`` in this process (None: the cores again); build-som's
    ``--threads``, and each ``--jobs`` worker's share of the cores."""
    _LIMIT.clear()
    if threads is not None:
        _LIMIT.append(max(1, min(int(threads), MAX_THREADS)))


@contextlib.contextmanager
def thread_limit(threads: int | None) -> Iterator[None]:
    """:func:`set_threads` for the duration of a block, then the limit that was there before (a build's
    ``--threads`` over every stage of it, the mesh kernels' threads included)."""
    saved = list(_LIMIT)
    set_threads(threads)
    try:
        yield
    finally:
        _LIMIT[:] = saved


def pool(workers: int) -> ThreadPoolExecutor:
    """A shared pool of ``workers`` threads, created on first use."""
    if workers not in _POOLS:
        _POOLS[workers] = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="somgen-capture")
    return _POOLS[workers]


def view_chunks(num_views: int, parts: int) -> list[tuple[int, int]]:
    """``parts`` (or fewer) contiguous, non-empty ``(start, stop)`` ranges covering ``num_views`` views."""
    parts = max(1, min(parts, num_views))
    edges = [round(i * num_views / parts) for i in range(parts + 1)]
    return [(a, b) for a, b in zip(edges[:-1], edges[1:]) if b > a]


def run(jobs: list[tuple[int, int]], fn: Callable[[int, int], T]) -> list[T]:
    """``[fn(start, stop) for each job]``, on the pool when there are several."""
    if len(jobs) == 1:
        return [fn(*jobs[0])]
    return list(pool(len(jobs)).map(lambda j: fn(*j), jobs))
