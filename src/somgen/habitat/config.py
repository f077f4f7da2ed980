"""Structured configs of the Spot the Difference task, stored in hydra's ConfigStore under habitat's groups.

- ``habitat/task: spot_the_difference``: task ``SpotTheDifference-v0``, the four discrete actions, every
  Spot measure and the outdated-map sensor; success measure ``spot_iou``.
- ``habitat/task/measurements: spot_seen, spot_acc, ... spot_miou`` one node per measure.
- ``habitat/task/lab_sensors: outdated_map_sensor``.
- ``habitat/dataset/spot_the_difference: mp3d | gibson``: dataset type ``SpotTheDifference-v1`` with the
  default paths of ``somgen episodes`` (``data/datasets/spot_the_difference/<dataset>/v1/{split}/{split}.json.gz``).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from habitat.config.default_structured_configs import (
    DatasetConfig,
    LabSensorConfig,
    MeasurementConfig,
    MoveForwardActionConfig,
    StopActionConfig,
    TaskConfig,
    TurnLeftActionConfig,
    TurnRightActionConfig,
)
from hydra.core.config_store import ConfigStore

from .measures import MEASURES

TASK_TYPE = "SpotTheDifference-v0"
DATASET_TYPE = "SpotTheDifference-v1"


@dataclass
class OutdatedMapSensorConfig(LabSensorConfig):
    """The outdated map M0: occupancy (H, W), or the SOM stack (H, W, channels) with ``semantic``."""

    type: str = "OutdatedMapSensor"
    height: int = 2001
    width: int = 2001
    semantic: bool = False
    channels: int = 43


MEASURE_CONFIGS: dict[str, type] = {
    f"spot_{metric}": dataclass(type(f"{name}MeasurementConfig", (MeasurementConfig,),
                                     {"__annotations__": {"type": str}, "type": name}))
    for name, metric in MEASURES.items()
}


def _measures() -> dict[str, Any]:
    return {key: cfg() for key, cfg in MEASURE_CONFIGS.items()}


@dataclass
class SpotTheDifferenceTaskConfig(TaskConfig):
    """Spot the Difference: navigate, keep a map, be scored on the changes found (paper Sec. III)."""

    type: str = TASK_TYPE
    success_measure: str = "spot_iou"
    reward_measure: str = "spot_iou"
    actions: dict[str, Any] = field(default_factory=lambda: {
        "stop": StopActionConfig(), "move_forward": MoveForwardActionConfig(),
        "turn_left": TurnLeftActionConfig(), "turn_right": TurnRightActionConfig()})
    measurements: dict[str, Any] = field(default_factory=_measures)
    lab_sensors: dict[str, Any] = field(default_factory=lambda: {"outdated_map_sensor": OutdatedMapSensorConfig()})


def _dataset(name: str) -> DatasetConfig:
    return DatasetConfig(type=DATASET_TYPE, split="val",
                         data_path=f"data/datasets/spot_the_difference/{name}/v1/{{split}}/{{split}}.json.gz")


def register() -> None:
    """Store every node (idempotent)."""
    cs = ConfigStore.instance()
    cs.store(package="habitat.task", group="habitat/task", name="spot_the_difference", node=SpotTheDifferenceTaskConfig)
    for key, cfg in MEASURE_CONFIGS.items():
        cs.store(package=f"habitat.task.measurements.{key}", group="habitat/task/measurements", name=key, node=cfg)
    cs.store(package="habitat.task.lab_sensors.outdated_map_sensor", group="habitat/task/lab_sensors",
             name="outdated_map_sensor", node=OutdatedMapSensorConfig)
    for name in ("mp3d", "gibson"):
        cs.store(package="habitat.dataset", group="habitat/dataset/spot_the_difference", name=name, node=_dataset(name))


register()
