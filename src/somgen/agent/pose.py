"""Localisation: an oracle, or Gaussian actuation noise with a dead-reckoning estimate.

Under ``noisy`` every action's real outcome differs from the commanded one by independent Gaussian
errors (somgen's own simple model, in the spirit of habitat-sim's PyRobot noisy actuation, not fitted to
a robot):

- ``forward``: the agent moves ``0.25 + N(0, forward_sigma^2)`` m along its heading,
  ``N(0, lateral_sigma^2)`` m to its right, and its heading turns by ``N(0, forward_turn_sigma^2)``;
- ``left``/``right``: it turns by ``+-10 deg + N(0, turn_sigma^2)``.

The agent integrates the *commanded* motion (dead reckoning), so the error of its estimate is a random
walk: after ``n`` turns the heading error has standard deviation ``turn_sigma * sqrt(n)``; after ``n``
forward steps the heading error has ``forward_turn_sigma * sqrt(n)`` and, with no heading noise, the
along-track and lateral errors ``forward_sigma * sqrt(n)`` and ``lateral_sigma * sqrt(n)``. The agent has
a bump sensor: a collided step (which does not move the real agent) does not move the estimate either.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from .sim import FORWARD, Pose, Simulator

POSE_MODES = ("oracle", "noisy")


@dataclass(frozen=True)
class ActuationNoise:
    """Standard deviations of the per-action errors (metres, degrees)."""

    forward_sigma: float = 0.025
    lateral_sigma: float = 0.01
    forward_turn_sigma_deg: float = 1.0
    turn_sigma_deg: float = 1.0

    def sample(self, action: int, rng: np.random.Generator) -> tuple[float, float, float]:
        """Errors ``(forward, lateral, heading[rad])`` to add to the nominal motion of ``action``."""
        if action == FORWARD:
            e = rng.normal(0.0, 1.0, 3)
            return (float(e[0] * self.forward_sigma), float(e[1] * self.lateral_sigma),
                    float(e[2] * math.radians(self.forward_turn_sigma_deg)))
        return 0.0, 0.0, float(rng.normal(0.0, math.radians(self.turn_sigma_deg)))

    def to_dict(self) -> dict:
        """The sigmas by field name (recorded in ``run.json``)."""
        return asdict(self)


class Localiser:
    """Steps the real agent in a :class:`Simulator` and keeps the agent's own pose estimate.

    ``mode="oracle"`` executes actions exactly and the estimate is the true pose; ``mode="noisy"``
    perturbs the real motion with :class:`ActuationNoise` while the estimate follows the commands.
    """

    def __init__(self, sim: Simulator, start: Pose, mode: str = "oracle", rng: np.random.Generator | None = None,
                 noise: ActuationNoise | None = None) -> None:
        if mode not in POSE_MODES:
            raise ValueError(f"pose mode must be one of {POSE_MODES}, got {mode!r}")
        self.sim = sim
        self.mode = mode
        self.noise = noise or ActuationNoise()
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.true = Pose(*start.as_tuple())
        self.estimate = Pose(*start.as_tuple())

    def step(self, action: int) -> bool:
        """Execute ``action``; returns whether it collided."""
        if self.mode == "oracle":
            self.true, collided = self.sim.move(self.true, action)
            self.estimate = Pose(*self.true.as_tuple())
            return collided
        df, dl, dh = self.noise.sample(action, self.rng)
        self.true, collided = self.sim.move(self.true, action, forward=self.sim.forward_step + df, lateral=dl,
                                            dheading=dh)
        if not collided:
            self.estimate = _dead_reckon(self.sim, self.estimate, action)
        return collided


def _dead_reckon(sim: Simulator, pose: Pose, action: int) -> Pose:
    """The commanded motion, without collision checking (the agent does not know the real map)."""
    if action == FORWARD:
        fx, fz = pose.forward_vector()
        return Pose(pose.x + sim.forward_step * fx, pose.z + sim.forward_step * fz, pose.heading)
    return sim.move(pose, action)[0]  # a turn never collides
