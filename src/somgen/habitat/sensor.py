"""``OutdatedMapSensor``: the episode's outdated map M0 (``info.manipulated_map_path``) as an observation.

The observation is the variant's occupancy ``sum_c p_c`` (float32 ``(H, W)`` in [0, 1], the SOM grid);
with ``semantic: true`` the whole SOM stack ``(H, W, C + 1)`` (classes and explorable channel). The
observation space is sized by the config's ``height``/``width`` (default 2001, the paper's MP3D maps;
961 for Gibson); a map of another size is an error naming the setting to change.
"""
from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np
from gym import spaces
from habitat.core.registry import registry
from habitat.core.simulator import Sensor, SensorTypes

from ..episodes.record import VARIANT_PATH
from ..errors import SomgenError
from ..som.io import read_som


@lru_cache(maxsize=4)
def outdated_map(path: str, semantic: bool) -> np.ndarray:
    """The variant at ``path``: occupancy (H, W) or the full stack (H, W, C + 1), float32."""
    som = read_som(path)
    return som.probabilities().astype(np.float32) if semantic else som.occupancy().astype(np.float32)


@registry.register_sensor(name="OutdatedMapSensor")
class OutdatedMapSensor(Sensor):
    """The outdated map handed to the agent at the start of a Spot the Difference episode."""

    cls_uuid: str = "outdated_map"

    def __init__(self, sim: Any = None, config: Any = None, *args: Any, **kwargs: Any) -> None:
        self._sim = sim
        self.config = config
        super().__init__(*args, config=config, **kwargs)

    def _get_uuid(self, *args: Any, **kwargs: Any) -> str:
        return self.cls_uuid

    def _get_sensor_type(self, *args: Any, **kwargs: Any) -> SensorTypes:
        return SensorTypes.TENSOR

    def _get_observation_space(self, *args: Any, **kwargs: Any) -> spaces.Box:
        shape: tuple[int, ...] = (int(self.config.height), int(self.config.width))
        if self.config.semantic:
            shape += (int(self.config.channels),)
        return spaces.Box(low=0.0, high=1.0, shape=shape, dtype=np.float32)

    def get_observation(self, *args: Any, episode: Any, **kwargs: Any) -> np.ndarray:
        obs = outdated_map(str(episode.info[VARIANT_PATH]), bool(self.config.semantic))
        if obs.shape != self.observation_space.shape:
            raise SomgenError(episode.info[VARIANT_PATH], f"map {obs.shape} differs from the sensor's "
                              f"{self.observation_space.shape}", "set the outdated_map_sensor's height/width (and channels)")
        return obs
