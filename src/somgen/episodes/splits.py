"""The paper's dataset splits (scans, floors, episodes per scan) shipped as package data.

``data/splits/*.json`` are copied from the supplementary tables of Landi et al. (ICPR 2022):
``tab:sup_mp3dtrain``, ``tab:sup_mp3dval``, ``tab:sup_mp3dtest`` and ``tab:sup_gibsonval``. Each file holds
``split``, ``dataset``, ``source``, ``floor_multiple`` (10 where the paper resampled starts so that every
floor has a multiple of 10 episodes; 1 for train, whose per-scan totals come from the exploration dataset
and are not multiples of 10), the table's ``totals`` and one ``{scan, floors, episodes}`` record per row.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from importlib import resources

from ..errors import SomgenError

#: ``--split`` name -> package data file.
SPLIT_FILES: dict[str, str] = {
    "train": "mp3d_train.json",
    "val": "mp3d_val.json",
    "test": "mp3d_test.json",
    "gibson-val": "gibson_val.json",
}
#: Every ``--split`` choice: the paper's splits and ``custom`` (every SOM under ``--soms``).
SPLIT_NAMES: tuple[str, ...] = (*SPLIT_FILES, "custom")
#: The paper's map side in cells per split (Sec. IV: 2001 x 2001 MP3D maps, 961 x 961 Gibson maps).
PAPER_MAP_SIZES: dict[str, int] = {"train": 2001, "val": 2001, "test": 2001, "gibson-val": 961}
#: The paper's minimum number of episodes per floor.
MIN_PER_FLOOR = 10


@dataclass(frozen=True)
class ScanSpec:
    """One row of a split table: a scan, its selected floors and its number of episodes."""

    scan: str
    floors: tuple[int, ...]
    episodes: int


@dataclass(frozen=True)
class Split:
    """A split table: name (``val``...), dataset (``mp3d``/``gibson``), its rows and the paper's totals."""

    name: str
    dataset: str
    source: str
    floor_multiple: int
    scans: tuple[ScanSpec, ...]
    totals: dict

    @property
    def num_floors(self) -> int:
        """Floors listed in the table."""
        return sum(len(s.floors) for s in self.scans)

    @property
    def num_episodes(self) -> int:
        """Sum of the rows' episodes."""
        return sum(s.episodes for s in self.scans)

    @property
    def folder(self) -> str:
        """The split's folder in habitat's layout (``gibson-val`` -> ``val`` of the ``gibson`` dataset)."""
        return self.name.split("-")[-1]


def load_split(name: str) -> Split:
    """The paper's split ``name`` (one of :data:`SPLIT_FILES`)."""
    if name not in SPLIT_FILES:
        raise SomgenError(None, f"unknown split {name!r}", f"choose one of {', '.join(SPLIT_NAMES)}")
    text = (resources.files("somgen") / "data" / "splits" / SPLIT_FILES[name]).read_text("utf-8")
    raw = json.loads(text)
    scans = tuple(ScanSpec(r["scan"], tuple(int(f) for f in r["floors"]), int(r["episodes"])) for r in raw["scans"])
    return Split(raw["split"], raw["dataset"], raw["source"], int(raw["floor_multiple"]), scans, dict(raw["totals"]))


def floor_counts(total: int, num_floors: int, multiple: int = MIN_PER_FLOOR) -> list[int]:
    """Spread a scan's ``total`` episodes over its floors in table order.

    ``total`` is cut into units of ``multiple`` episodes; every floor gets ``units // num_floors`` units and
    the first ``units % num_floors`` floors one more, so counts differ by at most one unit and sum to
    ``total``. With ``multiple = 10`` (val, test, Gibson val) every floor gets at least 10 and a multiple of
    10, the paper's rule; with ``multiple = 1`` (train) the split is as even as possible.
    """
    if num_floors < 1:
        raise ValueError("a scan needs at least one floor")
    if total % multiple or total < max(multiple, MIN_PER_FLOOR if multiple > 1 else 1) * num_floors:
        raise ValueError(f"{total} episodes cannot be spread over {num_floors} floors in multiples of {multiple}")
    units = total // multiple
    base, extra = divmod(units, num_floors)
    return [(base + (i < extra)) * multiple for i in range(num_floors)]


def check_episodes_per_floor(n: int) -> int:
    """The paper's rule for a fixed number of episodes per floor: at least 10 and a multiple of 10."""
    if n < MIN_PER_FLOOR or n % MIN_PER_FLOOR:
        raise SomgenError(None, f"episodes_per_floor={n} breaks the paper's rule (at least {MIN_PER_FLOOR} and a multiple "
                          "of 10)", "give 10, 20, 30, ...", ("episodes_per_floor",))
    return n
