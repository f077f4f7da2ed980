"""Evaluation: the paper's change-detection metrics, rewards, tables and curves.

``somgen.evaluate(predictions, episodes, out_dir, ...)`` scores prediction folders (see
:func:`somgen.evaluate.run.evaluate`); :mod:`.metrics` holds the one implementation of the metrics and
:mod:`.rewards` the training rewards built on it.

The package itself is callable so that ``somgen.evaluate(...)`` keeps meaning the function (see
:mod:`somgen._callable`).
"""
from __future__ import annotations

from .._callable import make_callable
from .metrics import COUNTS, METRICS, ChangeTruth, change_metrics, change_metrics_batch, metrics_from_counts
from .rewards import CoverageReward, DifferenceReward, correct_cells, coverage_reward, difference_reward

__all__ = ["evaluate", "METRICS", "COUNTS", "ChangeTruth", "change_metrics", "change_metrics_batch",
           "metrics_from_counts", "CoverageReward", "DifferenceReward", "correct_cells", "coverage_reward",
           "difference_reward"]


def __getattr__(name: str):
    if name == "evaluate":
        from .run import evaluate

        return evaluate
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


make_callable(__name__, "somgen.evaluate.run", "evaluate")
