"""The paper's metrics as habitat measures, computed by the evaluator's own code.

Each measure reads the episode's ground truth M* (``info.som_path``) and outdated map M0
(``info.manipulated_map_path``) through :func:`somgen.evaluation.truth.episode_truth` and the agent's map from
the task (:class:`~somgen.habitat.task.PredictionHolder`), and takes one value of
:func:`somgen.evaluation.metrics.metrics_from_counts`: exactly what ``somgen evaluate`` reports for the same
maps (fractions in [0, 1]; the tables print x100). Without a prediction a measure is 0.
"""
from __future__ import annotations

import os
from typing import Any

from habitat.core.embodied_task import Measure
from habitat.core.registry import registry

from ..episodes.record import SOM_PATH, VARIANT_PATH
from ..evaluation.metrics import metrics_from_counts
from ..evaluation.truth import episode_truth

#: habitat measure name -> somgen metric key (:data:`somgen.evaluation.metrics.METRICS`).
MEASURES: dict[str, str] = {
    "SpotSeen": "seen", "SpotAcc": "acc", "SpotIoUPlus": "iou_plus", "SpotIoUMinus": "iou_minus", "SpotIoU": "iou",
    "SpotMAcc": "macc", "SpotMIoUPlus": "miou_plus", "SpotMIoUMinus": "miou_minus", "SpotMIoU": "miou",
}


def episode_metrics(episode: Any, task: Any) -> dict[str, float] | None:
    """All metrics of the task's current prediction on ``episode`` (None without a prediction), cached on
    the task per prediction version so the nine measures share one count."""
    prediction = getattr(task, "prediction", None)
    if prediction is None:
        return None
    key = (episode.episode_id, getattr(task, "prediction_version", 0))
    cache = getattr(task, "_spot_metrics", None)
    if cache is not None and cache[0] == key:
        return cache[1]
    info = episode.info
    truth = episode_truth(os.fspath(info[SOM_PATH]), os.fspath(info[VARIANT_PATH]))
    values = {k: float(v) for k, v in metrics_from_counts(truth.counts(*prediction)).items()}
    task._spot_metrics = (key, values)
    return values


class SpotMeasure(Measure):
    """One metric of :data:`MEASURES`; subclasses set ``metric``."""

    metric: str = ""

    def __init__(self, *args: Any, sim: Any = None, config: Any = None, **kwargs: Any) -> None:
        self._sim, self._config = sim, config
        super().__init__(*args, **kwargs)

    def _get_uuid(self, *args: Any, **kwargs: Any) -> str:
        return f"spot_{self.metric}"

    def reset_metric(self, *args: Any, episode: Any, task: Any, **kwargs: Any) -> None:
        self.update_metric(episode=episode, task=task)

    def update_metric(self, *args: Any, episode: Any, task: Any, **kwargs: Any) -> None:
        values = episode_metrics(episode, task)
        self._metric = 0.0 if values is None else values[self.metric]


for _name, _metric in MEASURES.items():
    registry.register_measure(type(_name, (SpotMeasure,), {"metric": _metric, "__doc__": f"The {_metric} metric."}),
                              name=_name)
