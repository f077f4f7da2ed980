"""How build-som spends ``--jobs`` and ``--threads``: the rule that keeps ``--jobs N`` from being slower than 1.

One build-som process already keeps ``threads`` cores busy while it casts (the engine's threads share each
batch) and votes (the capture's array work). Extra worker processes pay off only where they use cores that
one process leaves idle, and only when they do not redo work:

- *several scenes*: the scenes go to ``min(jobs, scenes, cores)`` workers, each building whole scenes (load,
  floors, BVH once per scene, as ``--jobs 1`` does), with ``cores // workers`` threads each; no work is done
  twice, and ``workers x threads`` never exceeds the cores;
- *one scene, several floors*: a floor worker must load the scene and build its BVH again, so floors go to
  workers only for the cores one process cannot use: ``min(jobs, floors, cores // threads)`` workers of
  ``threads`` threads each (``threads``: ``--threads``, else the cores up to
  :data:`somgen.capture.threads.MAX_THREADS`); with the default threads on a machine of at most that many
  cores, that is one worker, i.e. the ``--jobs 1`` build.

Results never depend on the plan (each floor's map is the same whatever process and threads build it).
"""
from __future__ import annotations

from dataclasses import dataclass

from ..capture.threads import cores


@dataclass(frozen=True)
class JobPlan:
    """``workers`` processes over ``over`` (``"scenes"``, ``"floors"`` or ``"none"``: this process alone),
    each with ``threads`` threads."""

    over: str
    workers: int
    threads: int


def plan_jobs(jobs: int, scenes: int, floors: int, threads: int | None = None, ncores: int | None = None,
              max_threads: int | None = None) -> JobPlan:
    """The plan of the module docstring for ``jobs`` over ``scenes`` scenes (``floors``: floors to build
    when there is one scene), ``threads`` per process (None: the cores, at most ``max_threads``) on
    ``ncores`` cores (None: :func:`cores`)."""
    from ..capture.threads import MAX_THREADS, default_threads

    n = cores() if ncores is None else max(1, int(ncores))
    cap = MAX_THREADS if max_threads is None else max_threads
    if threads is not None:
        one = max(1, min(int(threads), cap))
    elif ncores is None and max_threads is None:
        one = default_threads()  # this machine: the cores, or what set_threads chose
    else:
        one = max(1, min(n, cap))
    if scenes > 1:
        workers = min(jobs, scenes, n)
        if workers > 1:
            share = max(1, min(one, n // workers))
            return JobPlan("scenes", workers, share)
    else:
        workers = min(jobs, floors, max(1, n // one))
        if workers > 1:
            return JobPlan("floors", workers, one)
    return JobPlan("none", 1, one)
