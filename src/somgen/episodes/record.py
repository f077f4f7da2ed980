"""The typed episode where stages meet: one ``from_json`` and one validation for agent, evaluate and render.

An episode file holds habitat PointNav-v1 episodes (FORMATS.md); somgen's own fields live in ``info``:
``som_path`` (the ground truth M*) and ``manipulated_map_path`` (the outdated map M0), both relative
to the data root, plus ``floor``, ``variant`` and ``time_budget``.
"""
from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .. import defaults as D
from ..errors import SomgenValueError

#: ``info`` keys of the two maps of an episode.
SOM_PATH = "som_path"
VARIANT_PATH = "manipulated_map_path"
#: The paper's time budget T, in agent steps (``info.time_budget`` when absent).
DEFAULT_TIME_BUDGET = D.TIME_BUDGET
#: Episode ids name prediction files: plain characters only.
SAFE_ID = re.compile(r"^[A-Za-z0-9._+-]+$")
_TODO = "write episodes with 'somgen episodes'"


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


#: The largest ``info.time_budget`` read (a trajectory is 24 bytes a step: 10**7 steps are 240 MB).
MAX_TIME_BUDGET = 10**7


@dataclass(frozen=True)
class Episode:
    """One validated episode (``raw`` keeps the JSON object it came from)."""

    episode_id: str
    scene_id: str
    start_position: tuple[float, ...]
    start_rotation: tuple[float, ...]
    som_path: str
    variant_path: str
    floor: Any = None
    variant: Any = None
    time_budget: int = DEFAULT_TIME_BUDGET
    raw: dict = field(default_factory=dict, compare=False, repr=False)

    @classmethod
    def from_json(cls, ep: Any, source: str | os.PathLike | None = None, index: int | None = None) -> Episode:
        """Validate one episode object; a bad one raises a one-line SomgenError naming ``source``."""
        where = f"episode {index}" if index is not None else "an episode"
        if not isinstance(ep, dict):
            raise SomgenValueError(source, f"{where} is not a JSON object", _TODO)
        eid = ep.get("episode_id")
        if not isinstance(eid, str) or not SAFE_ID.match(eid):
            raise SomgenValueError(source, f"episode id {eid!r} is not a plain string usable as a file name", _TODO)
        info = ep.get("info")
        if not isinstance(info, dict):
            raise SomgenValueError(source, f"episode {eid} has no info", _TODO)
        for key in (SOM_PATH, VARIANT_PATH):
            if not isinstance(info.get(key), str) or not info[key]:
                raise SomgenValueError(source, f"episode {eid} has no info.{key}", _TODO)
        if os.path.normpath(info[SOM_PATH]) == os.path.normpath(info[VARIANT_PATH]):
            raise SomgenValueError(source, f"episode {eid}: info.{VARIANT_PATH} is not a manipulated variant (it is "
                                   "the SOM)", "give a variant_XX.h5 made from the SOM by 'somgen manipulate'")
        for key, n in (("start_position", 3), ("start_rotation", 4)):
            value = ep.get(key)
            if not (isinstance(value, list) and len(value) == n and all(_is_number(v) for v in value)):
                raise SomgenValueError(source, f"episode {eid} has no valid {key}", _TODO)
        budget = info.get("time_budget", DEFAULT_TIME_BUDGET)
        if not (_is_number(budget) and 1 <= budget <= MAX_TIME_BUDGET):
            raise SomgenValueError(source, f"episode {eid} has info.time_budget {budget!r}, not a positive number "
                                   "of steps", "write episodes with a `time_budget` of 1 or more steps", ("time_budget",))
        return cls(eid, str(ep.get("scene_id", "")), tuple(float(v) for v in ep["start_position"]),
                   tuple(float(v) for v in ep["start_rotation"]), info[SOM_PATH], info[VARIANT_PATH],
                   info.get("floor"), info.get("variant"), int(budget), ep)

    def maps(self, root: str | os.PathLike) -> tuple[Path, Path]:
        """The episode's ground-truth SOM and outdated variant under the data root ``root``."""
        return Path(root) / self.som_path, Path(root) / self.variant_path


def read_records(episodes: list, source: str | os.PathLike | None = None) -> list[Episode]:
    """Every episode of a list validated, with unique ids (predictions are ``<episode_id>.npz``)."""
    records = [Episode.from_json(ep, source, i) for i, ep in enumerate(episodes)]
    seen: set[str] = set()
    for r in records:
        if r.episode_id in seen:
            raise SomgenValueError(source, f"episode_id {r.episode_id} appears twice, so predictions/<episode_id>.npz "
                                   "is ambiguous", "give every episode a unique episode_id")
        seen.add(r.episode_id)
    return records
