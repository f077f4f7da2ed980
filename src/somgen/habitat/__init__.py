"""habitat-lab integration (optional extra ``somgen[habitat]``): Spot the Difference as a habitat task.

Importing this package registers, through ``habitat.core.registry`` and hydra's ConfigStore:

- dataset ``SpotTheDifference-v1`` (:mod:`.dataset`): somgen episode files, with each episode's
  ``info`` paths resolved to absolute ones;
- task ``SpotTheDifference-v0`` (:mod:`.task`): a NavigationTask that holds the agent's current map
  (:meth:`~.task.SpotTheDifferenceTask.set_prediction`);
- measures ``SpotSeen``, ``SpotAcc``, ``SpotIoUPlus``, ``SpotIoUMinus``, ``SpotIoU`` and the masked
  ``SpotMAcc``, ``SpotMIoUPlus``, ``SpotMIoUMinus``, ``SpotMIoU`` (:mod:`.measures`), computed by somgen's
  evaluator code (:func:`somgen.evaluation.truth.episode_truth`, :func:`somgen.evaluation.metrics.metrics_from_counts`);
- sensor ``OutdatedMapSensor`` (:mod:`.sensor`): the episode's outdated map M0;
- config nodes ``habitat/task: spot_the_difference``, ``habitat/task/measurements: spot_*`` and
  ``habitat/task/lab_sensors: outdated_map_sensor`` (:mod:`.config`), so a YAML config names them.

``configs/spot_the_difference.yaml`` is a complete example config (docs/datasets.md).
"""
from __future__ import annotations

from importlib import resources

from . import config, dataset, measures, sensor, task  # noqa: F401  (registration side effects)


def example_config() -> str:
    """Path of the packaged example YAML config (``habitat.get_config`` accepts it)."""
    return str(resources.files("somgen.habitat").joinpath("configs").joinpath("spot_the_difference.yaml"))
