"""Where a stage's tasks run: this machine's process pool, or a Dask cluster (the optional extra ``somgen[dask]``).

:func:`open_executor` gives the :class:`concurrent.futures.Executor` that :func:`somgen.stages.run_tasks`
submits to: ``None`` for ``local`` (the runner makes its own pool of ``--jobs`` processes), or a Dask client's
executor for ``dask`` (``--scheduler tcp://host:8786`` connects to a running cluster, otherwise a
``LocalCluster`` of ``--jobs`` single-threaded worker processes is started and stopped around the work).
Tasks are pure functions of their inputs, so outputs are identical whatever runs them; a task whose worker
dies is rescheduled by Dask on another worker.
"""
from __future__ import annotations

import contextlib
import logging
from collections.abc import Iterator
from concurrent.futures import Executor

from .errors import SomgenError

log = logging.getLogger("somgen")

EXECUTORS = ("local", "dask")


def _distributed():
    try:
        import distributed
    except ImportError:
        raise SomgenError(None, "executor='dask' needs Dask's distributed scheduler, which is not installed",
                          "pip install 'somgen[dask]'", ("executor",)) from None
    return distributed


@contextlib.contextmanager
def open_executor(kind: str = "local", jobs: int = 1, scheduler: str | None = None) -> Iterator[Executor | None]:
    """The executor of ``kind`` for the duration of the ``with`` block (None: the runner's local pool)."""
    if scheduler and kind == "local":
        kind = "dask"
    if kind not in EXECUTORS:
        raise SomgenError(None, f"unknown executor {kind!r}", f"use one of: {', '.join(EXECUTORS)}")
    if kind == "local":
        yield None
        return
    distributed = _distributed()
    with contextlib.ExitStack() as stack:
        if scheduler:
            try:
                client = stack.enter_context(distributed.Client(scheduler, timeout="20s"))
            except (OSError, TimeoutError) as exc:
                raise SomgenError(None, f"cannot reach the Dask scheduler {scheduler} ({exc})",
                                  "start it (dask scheduler) or check the address") from None
        else:
            cluster = stack.enter_context(distributed.LocalCluster(
                n_workers=int(jobs), threads_per_worker=1, processes=True, dashboard_address=None,
                silence_logs=logging.ERROR))
            client = stack.enter_context(distributed.Client(cluster))
        log.info("dask: %d worker(s) at %s", len(client.scheduler_info().get("workers", {})), client.scheduler.address)
        # pure=False: the same task submitted twice (a re-run in one session) runs again, as the stages expect
        yield client.get_executor(pure=False)
