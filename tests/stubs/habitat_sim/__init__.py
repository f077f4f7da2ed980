"""Test-only stand-in for habitat_sim (no wheels for Python 3.11).

habitat-lab subclasses ``habitat_sim.Simulator`` and annotates with the other names at import time, so
they are plain classes (a MagicMock would raise a metaclass conflict). Nothing here simulates: the
episode tests only use habitat-lab's dataset loaders.
"""
from . import _ext, agent, errors, geo, gfx, logging, metadata, nav, physics, scene, sensor, sim, simulator, utils
from .agent import AgentConfiguration, AgentState
from .nav import GreedyGeodesicFollower, MultiGoalShortestPath, ShortestPath
from .sensor import (CameraSensorSpec, EquirectangularSensorSpec, FisheyeSensorDoubleSphereSpec,
                     FisheyeSensorModelType, SensorSubType, SensorType)
from .simulator import Agent, Configuration, Simulator


class _Stub:
    def __init__(self, *args, **kwargs) -> None:
        self.args, self.kwargs = args, kwargs


class SimulatorConfiguration(_Stub):
    pass


class RigidState(_Stub):
    pass


class ActionSpec(_Stub):
    pass


class ActuationSpec(_Stub):
    pass


class ReplayRendererConfiguration(_Stub):
    pass


class ReplayRenderer(_Stub):
    pass
