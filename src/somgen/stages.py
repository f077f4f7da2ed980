"""One runner for every stage's batches: tasks -> worker processes, progress, one-line errors, ``--keep-going``.

:func:`run_tasks` maps a picklable function over tasks, in this process (``jobs=1``), in a local process
pool (``jobs > 1``) or on any :class:`concurrent.futures.Executor` passed in (e.g. a Dask client's
``get_executor()``). The rules it owns, so that no stage has its own copy:

- one start method, :data:`START_METHOD` (``spawn``: no fork of a parent whose OpenCV/open3d threads run);
- one OpenCV thread per worker (:func:`worker_setup`): the processes already fill the cores;
- workers die with their parent (Linux ``PR_SET_PDEATHSIG``), and a dead worker is one line, not a
  ``BrokenProcessPool`` traceback;
- an error in a worker reaches the parent as one line naming the task;
- progress: a bar of finished tasks in the parent, and bars opened inside workers with :func:`bar` are
  drawn by the parent too (workers send their counts through a queue);
- ``keep_going``: the other tasks finish, then :class:`TasksFailed` lists the failures (non-zero exit).

Results come back in task order and never depend on ``jobs``.
"""
from __future__ import annotations

import concurrent.futures as cf
import ctypes
import itertools
import multiprocessing
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Any

from tqdm import tqdm

from .errors import SomgenError, SomgenValueError, failure_line, first_of

#: The start method of every somgen worker process.
START_METHOD = "spawn"

_CHANNEL: Any = None          # in a worker of a local pool: the queue to the parent's progress listener
_SETUP_DONE = False
_BAR_IDS = itertools.count()


#: One failed task of a ``keep_going`` batch: its label and its error (or, from a worker that sent only
#: text, the error's line).
Failure = tuple[str, "SomgenError | str"]
#: What to do after a keep-going batch with failures (the last line the CLI prints).
RERUN_TODO = "fix them and run again (finished outputs are kept)"


class TasksFailed(SomgenError):
    """Some tasks of a ``keep_going`` batch failed; ``results`` holds the others (None where one failed).

    ``failed`` (a list of :data:`Failure`, in task order) is the one record of the failures; the message,
    ``failures`` and ``errors`` are read from it. ``heading`` is the count line (``2 of 5 floors failed``):
    the message is ``<heading>: <the first failures>``, and the CLI prints one line per failed task's
    error, then the heading with ``todo``.
    """

    def __init__(self, path: str | os.PathLike | None, heading: str, todo: str | None = None,
                 results: list | None = None, failed: Sequence[Failure] = ()) -> None:
        self.heading = heading
        self.failed: list[Failure] = list(failed)
        self.results = results or []
        shown = first_of([f"{label}: {failure_line(error)}" for label, error in self.failed])
        super().__init__(path, f"{heading}: {shown}" if shown else heading, todo)

    @property
    def failures(self) -> list[tuple[str, str]]:
        """``(label, error line)`` per failed task."""
        return [(label, failure_line(error)) for label, error in self.failed]

    @property
    def errors(self) -> list[SomgenError]:
        """The failed tasks' errors, when every failure carries one (else empty: only their lines are known)."""
        errors = [error for _, error in self.failed if isinstance(error, SomgenError)]
        return errors if len(errors) == len(self.failed) else []

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.path, self.heading, self.todo, self.results, self.failed))


def check_jobs(jobs: int) -> int:
    """``jobs`` as an int >= 1, or the SomgenError of ``jobs``."""
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise SomgenValueError(None, f"jobs must be a whole number >= 1, got {jobs!r}", "give e.g. jobs=2", ("jobs",))
    return jobs


def worker_setup(channel: Any = None) -> None:
    """Prepare a worker process once: one OpenCV thread, die with the parent, the progress channel."""
    global _CHANNEL, _SETUP_DONE
    if channel is not None:
        _CHANNEL = channel
    if _SETUP_DONE:
        return
    _SETUP_DONE = True
    try:
        import cv2

        cv2.setNumThreads(1)
    except ImportError:  # pragma: no cover - OpenCV is a dependency
        pass
    if sys.platform.startswith("linux"):
        parent = os.getppid()
        try:
            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)   # PR_SET_PDEATHSIG
        except OSError:  # pragma: no cover - no glibc
            return
        if os.getppid() != parent:      # the parent died before prctl took effect
            os._exit(1)


def _call(fn: Callable, task: Any, label: str) -> Any:
    """Run one task in a worker; any error but a SomgenError becomes a one-line SomgenError naming ``label``."""
    worker_setup()
    try:
        return fn(task)
    except SomgenError:
        raise
    except Exception as exc:
        raise SomgenError(None, f"{label}: {type(exc).__name__}: {exc}".rstrip(": "),
                          "rerun with `debug` (and jobs=1) for the traceback", ("debug", "jobs")) from exc


class _RemoteBar:
    """A progress bar in a worker whose counts are drawn by the parent."""

    def __init__(self, total: int, desc: str, unit: str) -> None:
        self.key = (os.getpid(), next(_BAR_IDS))
        _CHANNEL.put(("open", self.key, total, desc, unit))

    def update(self, n: int = 1) -> None:
        _CHANNEL.put(("update", self.key, n))

    def close(self) -> None:
        _CHANNEL.put(("close", self.key))

    def __enter__(self) -> _RemoteBar:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def bar(total: int, desc: str, unit: str = "it", disable: bool = False) -> tqdm | _RemoteBar:
    """A tqdm bar here, or in a worker of a local pool with progress on, one the parent draws."""
    if _CHANNEL is not None and not disable:
        return _RemoteBar(total, desc, unit)
    return tqdm(total=total, desc=desc, unit=unit, disable=disable or _CHANNEL is not None, leave=False)


def _listen(channel: Any) -> None:
    """Draw the workers' bars until the ``None`` sentinel."""
    bars: dict = {}
    while True:
        msg = channel.get()
        if msg is None:
            break
        kind, key = msg[0], msg[1]
        if kind == "open":
            bars[key] = tqdm(total=msg[2], desc=msg[3], unit=msg[4], leave=False)
        elif kind == "update" and key in bars:
            bars[key].update(msg[2])
        elif kind == "close" and key in bars:
            bars.pop(key).close()
    for b in bars.values():
        b.close()


def local_pool(jobs: int, progress: bool = False) -> tuple[cf.ProcessPoolExecutor, Any]:
    """A process pool of ``jobs`` somgen workers and its progress queue (None without progress)."""
    ctx = multiprocessing.get_context(START_METHOD)
    channel = ctx.Queue() if progress else None
    return cf.ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=worker_setup,
                                  initargs=(channel,)), channel


def run_tasks(fn: Callable[[Any], Any], tasks: Iterable[Any], *, jobs: int = 1,
              executor: cf.Executor | None = None, desc: str = "tasks", unit: str = "task",
              progress: bool = False, keep_going: bool = False, labels: Sequence[str] | None = None,
              weights: Sequence[int] | None = None) -> list:
    """``[fn(t) for t in tasks]`` over workers; see the module docstring for the rules.

    Args:
        fn: a picklable (module-level) function of one task.
        jobs: worker processes of the local pool; 1 runs in this process (unless ``executor``).
        executor: any Executor to submit to instead of a local pool (its owner shuts it down).
        desc, unit, progress: the parent's bar of finished tasks (``weights`` per task, default 1).
        keep_going: run every task even when some fail, then raise :class:`TasksFailed`
            (its ``results`` hold None where a task failed).
        labels: names of the tasks in error lines (default ``<unit> <k>``).
    """
    return list(iter_tasks(fn, tasks, jobs=jobs, executor=executor, desc=desc, unit=unit, progress=progress,
                           keep_going=keep_going, labels=labels, weights=weights))


def iter_tasks(fn: Callable[[Any], Any], tasks: Iterable[Any], *, jobs: int = 1,
               executor: cf.Executor | None = None, desc: str = "tasks", unit: str = "task",
               progress: bool = False, keep_going: bool = False, labels: Sequence[str] | None = None,
               weights: Sequence[int] | None = None) -> Iterator[Any]:
    """:func:`run_tasks` as a generator: results in task order as soon as each and those before it are done
    (a stage can write them one by one in bounded memory)."""
    tasks = list(tasks)
    check_jobs(jobs)
    names = list(labels) if labels is not None else [f"{unit} {k}" for k in range(len(tasks))]
    sizes = list(weights) if weights is not None else [1] * len(tasks)
    results: list = []
    failures: list[tuple[str, SomgenError]] = []
    outer = tqdm(total=sum(sizes), desc=desc, unit=unit, disable=not progress or not tasks, leave=False)
    try:
        if executor is None and (jobs <= 1 or len(tasks) <= 1):
            for k, task in enumerate(tasks):
                try:
                    res = fn(task)
                except SomgenError as exc:
                    if not keep_going:
                        raise
                    failures.append((names[k], exc))
                    res = None
                outer.update(sizes[k])
                results.append(res)
                yield res
        else:
            for res in _pool_results(fn, tasks, jobs, executor, progress, keep_going, names, sizes, failures, outer):
                results.append(res)
                yield res
    finally:
        outer.close()
    if failures:
        order = {name: k for k, name in enumerate(names)}
        failures.sort(key=lambda f: order.get(f[0], 0))        # task order, whatever order they finished in
        raise TasksFailed(None, f"{len(failures)} of {len(tasks)} {unit}s failed", RERUN_TODO, results, failures)


def _pool_results(fn, tasks, jobs, executor, progress, keep_going, names, sizes, failures, outer) -> Iterator[Any]:
    own = executor is None
    channel = None
    if own:
        executor, channel = local_pool(min(jobs, len(tasks)), progress)
    listener = threading.Thread(target=_listen, args=(channel,), daemon=True) if channel is not None else None
    if listener is not None:
        listener.start()
    futures: dict = {}
    done: dict[int, Any] = {}
    next_k = 0
    try:
        futures = {executor.submit(_call, fn, t, names[k]): k for k, t in enumerate(tasks)}
        for fut in cf.as_completed(futures):
            k = futures[fut]
            try:
                done[k] = fut.result()
            except cf.process.BrokenProcessPool:
                raise SomgenError(None, f"a worker process died while running {names[k]} (killed, or out of memory?)",
                                  "run again with fewer `jobs`", ("jobs",)) from None
            except SomgenError as exc:
                if not keep_going:
                    raise
                failures.append((names[k], exc))
                done[k] = None
            outer.update(sizes[k])
            while next_k in done:
                yield done.pop(next_k)
                next_k += 1
    finally:
        for f in futures:
            f.cancel()
        if own:
            executor.shutdown(wait=True, cancel_futures=True)
        if listener is not None and channel is not None:
            channel.put(None)
            listener.join(timeout=5)
