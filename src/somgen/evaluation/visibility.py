"""Seen from the true path: what an agent's sensor could observe from the poses it really took.

The evaluator does not trust an agent's own ``seen`` mask (an agent could claim everything, and under
noisy pose its mask lies in a drifted frame). When the run folder holds the episode's trajectory
(``trajectories/<episode_id>.npz`` with ``true_pose``) and the run's sensor model (``run.json``), the
visible cells are recomputed on the ground truth M*: the range sensor of :mod:`somgen.agent.sensor`
(field of view ``hfov``, reach ``sensor_range``) is cast from every true pose over M*'s ray-casting
codes, and a cell is seen if any ray of any pose observed it (free up to an obstacle, the obstacle's
run of occupied cells). ``--sensor depth`` runs are replayed with the same 2-D model, their camera's
field of view and the mapper's projection range: the cells the camera could see in the height band,
without re-rendering the mesh (docs/choices.md). Without a trajectory the agent's mask is used and the
episode's row says ``self-reported``.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from ..agent.sensor import RangeSensor
from ..agent.sim import Pose
from ..errors import SomgenError
from .truth import FloorTruth

#: ``seen_source`` of a row whose Seen was replayed from the true path / taken from the agent's mask.
TRUE_PATH, SELF_REPORTED = "true path", "self-reported"


def sensor_model(pred_dir: str | os.PathLike) -> dict | None:
    """The run's sensor model from ``PRED_DIR/run.json``: ``{"sensor", "sensor_range", "hfov"}`` (None: no run.json).

    Runs written before the depth sensor existed record only ``sensor_range``: the range sensor with a
    90-degree field of view.
    """
    path = Path(pred_dir) / "run.json"
    if not path.is_file():
        return None
    try:
        run = json.loads(path.read_text())
        sensor, reach, hfov = str(run.get("sensor", "range")), float(run["sensor_range"]), float(run.get("hfov", 90.0))
    except (OSError, ValueError, KeyError, TypeError):
        raise SomgenError(path, "is not a readable run.json with a sensor_range",
                          "re-run the agent with 'somgen agent', or remove run.json to score its own seen masks") from None
    if not (reach > 0 and 0 < hfov <= 360):
        raise SomgenError(path, f"sensor range {reach} or field of view {hfov} is out of bounds", "re-run the agent")
    return {"sensor": sensor, "sensor_range": reach, "hfov": hfov}


def read_true_path(path: str | os.PathLike, episode_id: str) -> np.ndarray | None:
    """``(T + 1, 3)`` true poses ``(x, z, heading)`` from a trajectory file (None if there is none)."""
    path = Path(path)
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            poses = np.asarray(z["true_pose"], dtype=np.float64)
    except (OSError, ValueError, KeyError, EOFError) as exc:
        raise SomgenError(path, f"episode {episode_id}: trajectory without a readable true_pose ({exc.__class__.__name__})",
                          "re-run the agent on this episode") from None
    if poses.ndim != 2 or poses.shape[1] != 3 or not np.isfinite(poses).all():
        raise SomgenError(path, f"episode {episode_id}: true_pose must be finite (T + 1, 3) rows, got {poses.shape}",
                          "re-run the agent on this episode")
    return poses


def path_visibility(floor: FloorTruth, poses: np.ndarray, model: dict,
                    steps: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None]:
    """Cells of the floor's window visible from ``poses`` ``(T + 1, 3)``: ``(window mask, (K, ...) per step)``.

    Pose ``t`` is where the agent observed at step ``t``; the mask at a snapshot step ``s`` (of ``steps``)
    holds what poses ``0..s`` saw, like the agent's own ``seen_steps``.
    """
    grid, codes = floor.grid, floor.codes
    if grid is None or codes is None:
        raise ValueError("the floor truth has no ray-casting codes (made by floor_truth)")
    sensor = RangeSensor(grid.resolution, model["sensor_range"], model["hfov"])
    seen = np.zeros(codes.shape, dtype=bool)
    flat = seen.reshape(-1)
    w = codes.shape[1]
    marks = [] if steps is None else list(np.asarray(steps, dtype=np.int64))
    out, k = [], 0
    for t, (x, z, heading) in enumerate(poses):
        pose = Pose(float(x), float(z), float(heading))
        (fr, fc), (orow, ocol) = sensor.project(sensor.cast(codes, grid, pose), grid, pose)
        flat[fr * w + fc] = True
        flat[orow * w + ocol] = True
        while k < len(marks) and marks[k] <= t:
            out.append(seen.copy())
            k += 1
    while len(out) < len(marks):  # snapshots past the last pose hold everything seen
        out.append(seen.copy())
    return seen, (np.stack(out) if marks else None)
