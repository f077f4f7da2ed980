"""Baseline agents: a grid simulator on the ground-truth SOM, a range sensor, a mapper and policies.

The pieces an environment or a wrapper needs are public here (docs/agents.md): :class:`Simulator`,
:class:`RangeSensor`, :class:`Localiser`, :class:`Mapper`, :class:`World` / :func:`world_from_soms` and
:func:`snap_start`.
"""
from .mapper import Mapper
from .pose import ActuationNoise, Localiser
from .run import World, snap_start, world_from_soms
from .sensor import RangeSensor, sensing_codes
from .sim import Pose, Simulator

__all__ = ["ActuationNoise", "Localiser", "Mapper", "Pose", "RangeSensor", "Simulator", "World", "sensing_codes",
           "snap_start", "world_from_soms"]
