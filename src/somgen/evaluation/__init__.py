"""Evaluation: the paper's change-detection metrics, rewards, tables and curves.

``somgen.evaluate(predictions, episodes, out_dir, ...)`` (:func:`somgen.evaluation.run.evaluate`) scores
prediction folders; :mod:`.metrics` holds the one implementation of the metrics and
:mod:`.rewards` the training rewards built on it.
"""
from __future__ import annotations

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

