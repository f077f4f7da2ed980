"""``SpotTheDifference-v0``: navigation whose outcome is the agent's map, scored by the Spot measures.

The agent (or its trainer) hands its current map to the task with :meth:`SpotTheDifferenceTask.set_prediction`:
``occupancy`` ``(H, W)`` in [0, 1] or bool and ``seen`` ``(H, W)`` bool, on the episode's SOM grid (the
prediction format of ``somgen evaluate``). The measures read it at every step; before any prediction they
score the outdated map itself with nothing seen. A new episode clears it.
"""
from __future__ import annotations

from typing import Any

import numpy as np
from habitat.core.registry import registry
from habitat.tasks.nav.nav import NavigationTask


class PredictionHolder:
    """The agent's latest map and a version counter (the measures cache per version)."""

    prediction: tuple[np.ndarray, np.ndarray] | None = None
    prediction_version: int = 0

    def set_prediction(self, occupancy: np.ndarray, seen: np.ndarray) -> None:
        """The agent's map now: ``occupancy`` (H, W) probabilities or bool, ``seen`` (H, W) bool."""
        occupancy, seen = np.asarray(occupancy), np.asarray(seen, dtype=bool)
        if occupancy.shape != seen.shape or occupancy.ndim != 2:
            raise ValueError(f"occupancy {occupancy.shape} and seen {seen.shape} must be (H, W) maps of one shape")
        self.prediction = (occupancy, seen)
        self.prediction_version += 1

    def clear_prediction(self) -> None:
        """Forget the map (a new episode)."""
        self.prediction = None
        self.prediction_version += 1


@registry.register_task(name="SpotTheDifference-v0")
class SpotTheDifferenceTask(PredictionHolder, NavigationTask):
    """habitat's NavigationTask plus the agent's map (see the module docstring)."""

    def reset(self, episode: Any):
        """Clear the previous episode's map, then reset as NavigationTask does."""
        self.clear_prediction()
        return super().reset(episode)
