"""Starts taken from an existing habitat episode file (``--starts-from``), as the paper did.

The paper's MP3D episodes start where habitat's exploration episodes start, its Gibson ones where the
PointGoal episodes start. Any habitat PointNav-style file works (single file or ``content/`` layout):
each episode's ``scene_id`` names its scan (``mp3d/X/X.glb``, ``gibson/X.glb``, ``hm3d/../X.basis.glb``
-> ``X``), its ``start_position`` y decides the floor (the floor whose SOM ``floor_height`` is within
:data:`FLOOR_TOLERANCE`), and its ``start_rotation`` ``[x, y, z, w]`` gives the heading ``2 atan2(y, w)``.
Starts outside the floor's map are dropped (counted in the log). A floor takes the file's starts in file
order; when it needs more than the file has, the rest is sampled as without ``--starts-from``.
"""
from __future__ import annotations

import logging
import os
from pathlib import Path, PurePosixPath

import numpy as np

from ..errors import SomgenError
from ..grid import MapGrid
from ..scene.habitat_paths import scan_name
from .io import iter_episodes

log = logging.getLogger("somgen")

#: Metres between a start's height and its floor's ``floor_height`` (MP3D storeys are >= 2 m apart).
FLOOR_TOLERANCE = 0.5


def read_starts(path: str | os.PathLike) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """``scan -> (positions (n, 3), headings (n,))`` of a habitat episode file, in file order."""
    p = Path(path)
    if not p.is_file():
        raise SomgenError(p, "no such episode file", "give a habitat .json.gz episode file as `starts_from`", ("starts_from",))
    by_scan: dict[str, tuple[list, list]] = {}
    for k, ep in enumerate(iter_episodes(p)):
        try:
            scan = scan_name(PurePosixPath(str(ep["scene_id"])))
            pos = [float(v) for v in ep["start_position"]]
            q = [float(v) for v in ep["start_rotation"]]
            if len(pos) != 3 or len(q) != 4 or not np.isfinite(pos + q).all():
                raise ValueError
        except (KeyError, TypeError, ValueError):
            raise SomgenError(p, f"episode {k} has no valid scene_id, start_position [x, y, z] and start_rotation "
                              "[x, y, z, w]", "give a habitat PointNav-style episode file") from None
        positions, headings = by_scan.setdefault(scan, ([], []))
        positions.append(pos)
        headings.append(float(np.mod(2.0 * np.arctan2(q[1], q[3]), 2.0 * np.pi)))
    if not by_scan:
        raise SomgenError(p, "holds no episodes", "give a habitat episode file with episodes")
    return {s: (np.asarray(v[0], dtype=np.float64), np.asarray(v[1], dtype=np.float64)) for s, v in by_scan.items()}


def floor_starts(starts: tuple[np.ndarray, np.ndarray] | None, floor_height: float,
                 grid: MapGrid) -> tuple[np.ndarray, np.ndarray]:
    """The starts of one floor: height within :data:`FLOOR_TOLERANCE` of ``floor_height`` and inside ``grid``."""
    if starts is None:
        return np.zeros((0, 3)), np.zeros(0)
    positions, headings = starts
    on_floor = np.abs(positions[:, 1] - floor_height) <= FLOOR_TOLERANCE
    rows, cols = grid.world_to_cell(positions[:, 0], positions[:, 2])
    inside = (rows >= 0) & (rows < grid.shape[0]) & (cols >= 0) & (cols < grid.shape[1])
    if (on_floor & ~inside).any():
        log.warning("%d start(s) at floor height %.2f lie outside the floor's map and are dropped",
                    int((on_floor & ~inside).sum()), floor_height)
    keep = on_floor & inside
    return positions[keep], headings[keep]
