"""Baseline agents: a grid simulator on the ground-truth SOM, a range sensor, a mapper and policies.

The pieces an environment or a wrapper needs are public here (docs/agents.md): :class:`Simulator`,
:class:`RangeSensor`, :class:`Localiser`, :class:`Mapper`, :class:`World` / :func:`world_from_soms` and
:func:`snap_start`. They are imported on first use, so that a module needing one piece (the evaluator's
workers need only the sensor) does not import the whole agent (``run``, the depth camera, the planners).
"""
from __future__ import annotations

from typing import Any

_LAZY = {
    "ActuationNoise": "somgen.agent.pose", "Localiser": "somgen.agent.pose", "Mapper": "somgen.agent.mapper",
    "Pose": "somgen.agent.sim", "RangeSensor": "somgen.agent.sensor", "Simulator": "somgen.agent.sim",
    "World": "somgen.agent.run", "sensing_codes": "somgen.agent.sensor", "snap_start": "somgen.agent.run",
    "world_from_soms": "somgen.agent.run",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'somgen.agent' has no attribute {name!r}")
