"""The paper's actions and the change rates that decide, per variant, which objects change and how.

- ``no_op`` / ``empty``: never change.
- ``removal``: the object may be removed.
- ``displacement``: the object may be removed or moved.
- ``overlap_removal``: the object is removed when an object of another channel that it overlaps is
  removed or moved (the cushion goes with its sofa), transitively.

Default rates (calibration, docs/manipulate.md): AI2-THOR's room rearrangement changes 1-5 objects per
room and counts a move only when the box IoU with the old place is < 0.5. A home floor has a handful of
rooms holding some 5-10 Removal/Displacement objects each, so each such object changes with probability
about 0.12 (Displacement 0.15, of which 70 % are moves; Removal 0.08), which gives 1-5 changes per room
on average and at least one change per variant.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

import cv2
import numpy as np

from ..errors import SomgenError
from ..textfiles import dataclass_from_mapping, read_yaml_or_json
from .objects import SomObject
from .placement import PlacementConfig, load_placement

MOVABLE_ACTIONS = ("removal", "displacement")


@dataclass(frozen=True)
class ChangeRates:
    """How often objects change.

    Attributes:
        removal: probability that a Removal object is removed in a variant.
        displacement: probability that a Displacement object changes in a variant.
        move_fraction: share of the changed Displacement objects that are moved (the rest are removed).
        per_class: class name -> change probability, overriding the group's.
        min_changes: a variant changes at least this many objects (drawn at random if too few were).
        max_changes: at most this many objects change (a random subset is kept); None for no cap.
        on_no_place: what happens to an object that should move but has no valid place:
            ``"remove"`` (removed, the op says why) or ``"leave"`` (an op with action ``left``).
        keep_one_per_class: a variant never removes the last object of a Removal/Displacement class (a
            planned removal of it is skipped; a failed move of it is left in place).
    """

    removal: float = 0.08
    displacement: float = 0.15
    move_fraction: float = 0.7
    per_class: dict = field(default_factory=dict)
    min_changes: int = 1
    max_changes: int | None = None
    on_no_place: str = "remove"
    keep_one_per_class: bool = True

    def __post_init__(self) -> None:
        for name in ("removal", "displacement", "move_fraction", *self.per_class):
            value = self.per_class[name] if name in self.per_class else getattr(self, name)
            if not 0.0 <= float(value) <= 1.0:
                raise ValueError(f"rate {name}={value} is not in [0, 1]")
        if self.min_changes < 1:
            raise ValueError("min_changes must be at least 1 (every variant has a change)")
        if self.max_changes is not None and self.max_changes < self.min_changes:
            raise ValueError("max_changes must be >= min_changes")
        if self.on_no_place not in ("remove", "leave"):
            raise ValueError("on_no_place must be 'remove' or 'leave'")

    def probability(self, obj: SomObject) -> float:
        """Change probability of ``obj``: its class's ``per_class`` rate, else its action group's."""
        if obj.class_name in self.per_class:
            return float(self.per_class[obj.class_name])
        return self.removal if obj.action == "removal" else self.displacement

    def to_dict(self) -> dict:
        """JSON-ready fields (recorded in every variant and the floor summary)."""
        return asdict(self)


def load_rates(rates: "ChangeRates | dict | None") -> ChangeRates:
    """A :class:`ChangeRates` from None (defaults), an instance or a mapping of its fields."""
    return dataclass_from_mapping(ChangeRates, rates, "change-rate", "see docs/manipulate.md")


@dataclass(frozen=True)
class Change:
    """A planned change of one movable object: ``"remove"`` or ``"move"``."""

    key: tuple[int, int]
    kind: str


def plan_changes(objects: list[SomObject], rates: ChangeRates, rng: np.random.Generator) -> list[Change]:
    """Draw which movable objects change in one variant, removals first then moves in random order.

    The draws are a fixed number per object (so one object's rate does not shift the others' draws).
    """
    movable = [o for o in objects if o.action in MOVABLE_ACTIONS]
    if not movable:
        return []
    n = len(movable)
    u_change, u_move = rng.random(n), rng.random(n)
    prob = np.array([rates.probability(o) for o in movable])
    chosen = u_change < prob
    if chosen.sum() < rates.min_changes:
        extra = rng.permutation(np.flatnonzero(~chosen))[: rates.min_changes - int(chosen.sum())]
        chosen[extra] = True
    if rates.max_changes is not None and chosen.sum() > rates.max_changes:
        keep = rng.permutation(np.flatnonzero(chosen))[: rates.max_changes]
        chosen[:] = False
        chosen[keep] = True
    removes, moves = [], []
    for o, pick, um in zip(movable, chosen, u_move):
        if not pick:
            continue
        if o.action == "displacement" and um < rates.move_fraction:
            moves.append(Change(o.key, "move"))
        else:
            removes.append(Change(o.key, "remove"))
    return removes + [moves[i] for i in rng.permutation(len(moves))]


#: Share of an Overlap Removal object's cells that must lie within a changed object's footprint for it to go
#: with that object (it is "on top of it"); see :func:`on_top`.
ON_TOP_SHARE = 0.5


def footprint(obj: SomObject, margin: int = 1) -> np.ndarray:
    """The object's footprint on its ``bbox`` grown by ``margin``: its convex hull, dilated by ``margin`` cells.

    The convex hull holds the holes and notches where something on top of it hides the object (a cushion
    on a sofa); the margin is the one-cell touch of :func:`..objects._link_overlaps`.
    """
    mask = np.pad(obj.mask.view(np.uint8), margin)
    pts = cv2.findNonZero(mask)
    hull: np.ndarray = np.zeros_like(mask)
    cv2.fillConvexPoly(hull, cv2.convexHull(pts), 1)
    if margin:
        hull = cv2.dilate(hull, np.ones((2 * margin + 1, 2 * margin + 1), np.uint8))
    return hull.astype(bool)


def on_top(dep: SomObject, base: SomObject, share: float = ON_TOP_SHARE, margin: int = 1) -> bool:
    """True if ``dep`` lies on top of ``base``: not larger, and at least ``share`` of its cells in ``base``'s footprint."""
    if dep.area > base.area:
        return False
    fp = footprint(base, margin)
    r0, c0 = base.bbox[0] - margin, base.bbox[1] - margin
    rr, cc = dep.cells()
    rr, cc = rr - r0, cc - c0
    inside = (rr >= 0) & (rr < fp.shape[0]) & (cc >= 0) & (cc < fp.shape[1])
    hits = int(np.count_nonzero(fp[rr[inside], cc[inside]]))
    return hits >= share * dep.area


def dependents(key: tuple[int, int], by_key: dict, gone: set,
               share: float = ON_TOP_SHARE) -> list[tuple[SomObject, tuple[int, int]]]:
    """Overlap Removal objects that go with object ``key``, each with the key of the object they lie on.

    Those overlapping ``key`` and on top of it (:func:`on_top`), then those on top of them (objects on a
    cushion on a sofa), not yet gone. A large fixed structure that merely touches the object stays.
    """
    out, stack, seen = [], [key], {key}
    while stack:
        cur = stack.pop()
        for k in by_key[cur].overlaps:
            obj = by_key[k]
            if k in seen or k in gone or obj.action != "overlap_removal" or not on_top(obj, by_key[cur], share):
                continue
            seen.add(k)
            out.append((obj, cur))
            stack.append(k)
    return sorted(out, key=lambda pair: pair[0].key)


def load_config(path) -> tuple[ChangeRates, PlacementConfig]:
    """A YAML/JSON file with optional ``rates`` (ChangeRates fields) and ``placement`` (PlacementConfig fields)."""
    p = Path(path)
    data = read_yaml_or_json(p, "manipulation config", "write it as YAML or JSON with 'rates' and 'placement' keys")
    if not isinstance(data, dict) or set(data) - {"rates", "placement"}:
        raise SomgenError(p, "a manipulation config is a mapping with only 'rates' and 'placement' keys",
                          "see docs/manipulate.md")
    try:
        return load_rates(data.get("rates")), load_placement(data.get("placement"))
    except SomgenError as exc:
        raise SomgenError(p, exc.what, exc.todo) from None

