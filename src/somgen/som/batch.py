"""build-som over several scenes: the scenes go to worker processes when :mod:`somgen.som.jobs` says so.

Each worker builds whole scenes with :func:`somgen.som.build.build_som` (``jobs=1``, its share of the
threads), so a scene is loaded and its BVH built once, as without ``--jobs``; the files are the same
whatever the plan. What comes back per scene is a short summary of each floor written or kept (the
SOMs themselves stay on disk).
"""
from __future__ import annotations

import logging
import os
from dataclasses import dataclass

from ..stages import run_tasks
from .jobs import plan_jobs

log = logging.getLogger("somgen")


@dataclass(frozen=True)
class FloorSummary:
    """One floor's som.h5 and its figures, as build-som prints them."""

    path: str
    shape: tuple[int, int]
    explorable: int
    occupied: int


def _summaries(soms) -> list[FloorSummary]:
    return [FloorSummary(os.fspath(path), (int(som.shape[0]), int(som.shape[1])), int(som.explorable.sum()),
                         int(som.obstacles().sum())) for som, path in zip(soms, soms.paths)]


def _scene_task(args: tuple) -> list[FloorSummary]:
    """A worker's scene: ``(scene, out_dir, keywords, log level)``; the log lines keep the CLI's form."""
    from .build import build_som

    scene, out_dir, kwargs, level = args
    root = logging.getLogger()
    if not root.handlers:
        logging.basicConfig(level=level, format="somgen: %(message)s")
    root.setLevel(level)
    return _summaries(build_som(scene, out_dir, **kwargs))


def build_scenes(scenes: list[str], out_dir: str | os.PathLike, jobs: int = 1, threads: int | None = None,
                 keep_going: bool = False, progress: bool = False, **kwargs) -> list[list[FloorSummary] | None]:
    """:func:`somgen.som.build.build_som` of each scene into ``out_dir``, in scene order (None for a scene
    that failed under ``keep_going``); ``kwargs`` go to every build."""
    plan = plan_jobs(jobs, len(scenes), 1, threads)
    labels = [os.fspath(s) for s in scenes]
    if plan.over != "scenes":
        def one(scene):
            from .build import build_som   # here only: scene workers import it themselves

            return _summaries(build_som(scene, out_dir, jobs=jobs, threads=threads, keep_going=keep_going,
                                        progress=progress, **kwargs))
        return run_tasks(one, scenes, keep_going=keep_going, unit="scene", labels=labels)
    level = logging.getLogger().getEffectiveLevel()
    opts = {**kwargs, "jobs": 1, "threads": plan.threads, "keep_going": keep_going, "progress": False}
    tasks = [(scene, out_dir, opts, level) for scene in scenes]
    return run_tasks(_scene_task, tasks, jobs=plan.workers, desc="build-som", unit="scene", progress=progress,
                     keep_going=keep_going, labels=labels)
