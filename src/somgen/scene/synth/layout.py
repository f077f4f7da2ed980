"""Floor plans of synthetic houses: rooms by binary partition, walls with door and window openings,
slabs, and the stairs between storeys.

All lengths are metres in the world frame (+Y up); the plan lives on (x, z) with the house's outer
wall centre lines at x = 0, W and z = 0, D. Rectangles are ``(x0, z0, x1, z1)``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .model import SynthObject, draw_uniform

WALL_HEIGHT = 2.6
STOREY_HEIGHT = 3.0
CEILING_THICKNESS = 0.1
DOOR_HEIGHT = 2.1
SILL_HEIGHT = 0.9
WINDOW_TOP = 2.1
MIN_ROOM_SIDE = 2.6
STAIR_WIDTH = 1.0
STAIR_TREAD = 0.27
STAIR_LANDING = 1.0
STAIR_SIDE_CLEARANCE = 0.9
DOOR_CLEAR_DEPTH = 0.9

Rect = tuple[float, float, float, float]


def snap(v: float, step: float = 0.05) -> float:
    """Round to the plan's 5 cm step (keeps coordinates exact in the truth file)."""
    return round(round(float(v) / step) * step, 4)


def rect_overlap(a: Rect, b: Rect, tol: float = 1e-9) -> bool:
    """True if the open rectangles intersect."""
    return a[0] < b[2] - tol and b[0] < a[2] - tol and a[1] < b[3] - tol and b[1] < a[3] - tol


def rect_minus(outer: Rect, hole: Rect) -> list[Rect]:
    """``outer`` without ``hole`` (inside it) as up to four rectangles."""
    x0, z0, x1, z1 = outer
    hx0, hz0, hx1, hz1 = hole
    parts = [(x0, z0, x1, hz0), (x0, hz1, x1, z1), (x0, hz0, hx0, hz1), (hx1, hz0, x1, hz1)]
    return [p for p in parts if p[2] - p[0] > 1e-9 and p[3] - p[1] > 1e-9]


@dataclass
class Door:
    """A door gap in the wall on line ``axis = c`` (``axis`` "x": the line x = c; "z": z = c), from g0 to g1."""

    storey: int
    axis: str
    c: float
    g0: float
    g1: float
    rooms: tuple[int, int]
    leaf_side: int = 0
    hinge: int = 0
    leaf_width: float = 0.0

    @property
    def width(self) -> float:
        return self.g1 - self.g0

    def gap_rect(self, t: float) -> Rect:
        """The door's opening through a wall ``t`` thick, as an ``(x0, z0, x1, z1)`` rectangle."""
        if self.axis == "x":
            return (self.c - t / 2, self.g0, self.c + t / 2, self.g1)
        return (self.g0, self.c - t / 2, self.g1, self.c + t / 2)


@dataclass
class Stairs:
    """A straight flight: footprint ``rect``, rising along ``direction`` (dx, dz) from storey 0 to 1."""

    rect: Rect
    direction: tuple[int, int]
    n_steps: int
    rise: float
    keepout: Rect


@dataclass
class Room:
    """A room of the plan: its rectangle between wall centre lines, region index and MP3D label code."""

    index: int
    storey: int
    rect: Rect
    code: str = "z"
    t: float = 0.15

    @property
    def interior(self) -> Rect:
        x0, z0, x1, z1 = self.rect
        h = self.t / 2
        return (x0 + h, z0 + h, x1 - h, z1 - h)

    @property
    def area(self) -> float:
        x0, z0, x1, z1 = self.interior
        return (x1 - x0) * (z1 - z0)


@dataclass
class StoreyPlan:
    """One storey's layout before it is built: rooms, doors, wall splits, windows and the stair hole."""

    index: int
    floor_y: float
    rooms: list[Room]
    doors: list[Door]
    splits: list[tuple[str, float, float, float]] = field(default_factory=list)
    windows: list[tuple[str, float, float, float]] = field(default_factory=list)
    hole: Rect | None = None
    keepout: Rect | None = None

    @property
    def ceiling_y(self) -> float:
        return self.floor_y + WALL_HEIGHT


class ObjectSink:
    """Collects the house's objects and hands out instance ids in creation order."""

    def __init__(self) -> None:
        self.objects: list[SynthObject] = []

    def add(self, cls: str, raw: str, storey: int, region: int, lo, hi, origin=(0.0, 0.0, 0.0),
            yaw: float = 0.0, support: int | None = None, kind: str = "") -> SynthObject:
        """Create the next object (instance id = its position in :attr:`objects`) and keep it."""
        obj = SynthObject(len(self.objects), cls, raw, storey, region, lo, hi, np.asarray(origin, float),
                          float(yaw), support, kind)
        self.objects.append(obj)
        return obj


# ---------------------------------------------------------------------------------------------- plan

def choose_stairs(rng: np.random.Generator, W: float, D: float, t: float) -> Stairs | None:
    """A straight flight along one outer wall, or None if no wall is long enough."""
    n_steps = int(round(STOREY_HEIGHT / 0.1875))
    run = round(n_steps * STAIR_TREAD, 4)
    need = run + 2 * STAIR_LANDING + t + 0.2
    sides = [s for s in range(4) if (W if s < 2 else D) >= need]
    if not sides:
        return None
    side = int(rng.choice(sides))
    length = W if side < 2 else D
    start = snap(draw_uniform(rng, t / 2 + STAIR_LANDING + 0.1, length - t / 2 - STAIR_LANDING - 0.1 - run))
    sign = 1 if rng.random() < 0.5 else -1
    h = t / 2
    if side == 0:      # along the wall z = 0
        rect = (start, h, start + run, h + STAIR_WIDTH)
    elif side == 1:    # along z = D
        rect = (start, D - h - STAIR_WIDTH, start + run, D - h)
    elif side == 2:    # along x = 0
        rect = (h, start, h + STAIR_WIDTH, start + run)
    else:              # along x = W
        rect = (W - h - STAIR_WIDTH, start, W - h, start + run)
    direction = (sign, 0) if side < 2 else (0, sign)
    x0, z0, x1, z1 = rect
    if side < 2:
        ko = (x0 - STAIR_LANDING, z0 - (h if side == 0 else STAIR_SIDE_CLEARANCE),
              x1 + STAIR_LANDING, z1 + (STAIR_SIDE_CLEARANCE if side == 0 else h))
    else:
        ko = (x0 - (h if side == 2 else STAIR_SIDE_CLEARANCE), z0 - STAIR_LANDING,
              x1 + (STAIR_SIDE_CLEARANCE if side == 2 else h), z1 + STAIR_LANDING)
    return Stairs(tuple(round(v, 4) for v in rect), direction, n_steps, STOREY_HEIGHT / n_steps,  # type: ignore[arg-type]
                  tuple(round(v, 4) for v in ko))  # type: ignore[arg-type]


def partition(rng: np.random.Generator, W: float, D: float, n_rooms: int, t: float,
              keepout: Rect | None) -> tuple[list[Rect], list[tuple[str, float, float, float]]]:
    """Split the outline into up to ``n_rooms`` rectangles; returns rooms and split lines ``(axis, c, lo, hi)``.

    A split never passes through ``keepout`` (the stairs and their landings).
    """
    rects: list[Rect] = [(0.0, 0.0, W, D)]
    splits: list[tuple[str, float, float, float]] = []
    while len(rects) < n_rooms:
        areas = np.array([(r[2] - r[0]) * (r[3] - r[1]) for r in rects])
        done = False
        for k in np.argsort(-areas * rng.uniform(0.8, 1.2, len(rects)), kind="stable"):
            x0, z0, x1, z1 = rects[int(k)]
            w, d = x1 - x0, z1 - z0
            axes = ["x", "z"] if w >= d else ["z", "x"]
            if max(w, d) < 1.25 * min(w, d) and rng.random() < 0.5:
                axes.reverse()
            for axis in axes:
                lo, hi = (x0, x1) if axis == "x" else (z0, z1)
                if hi - lo < 2 * MIN_ROOM_SIDE:
                    continue
                for _ in range(8):
                    c = snap(lo + (hi - lo) * rng.uniform(0.35, 0.65))
                    c = min(max(c, snap(lo + MIN_ROOM_SIDE + 0.025)), snap(hi - MIN_ROOM_SIDE - 0.025))
                    wall = (c - t / 2, z0, c + t / 2, z1) if axis == "x" else (x0, c - t / 2, x1, c + t / 2)
                    if keepout is not None and rect_overlap(wall, keepout):
                        continue
                    if axis == "x":
                        a, b = (x0, z0, c, z1), (c, z0, x1, z1)
                        splits.append(("x", c, z0, z1))
                    else:
                        a, b = (x0, z0, x1, c), (x0, c, x1, z1)
                        splits.append(("z", c, x0, x1))
                    rects[int(k)] = a
                    rects.append(b)
                    done = True
                    break
                if done:
                    break
            if done:
                break
        if not done:
            break
    return rects, splits


def _edge_intervals(rooms: list[Room], axis: str, c: float, lo: float, hi: float) -> list[tuple[float, float, int, int]]:
    """Stretches of the line ``axis = c`` (within [lo, hi]) with room a on the low side and b on the high side."""
    low, high = [], []
    for room in rooms:
        x0, z0, x1, z1 = room.rect
        if axis == "x":
            if abs(x1 - c) < 1e-6:
                low.append((z0, z1, room.index))
            if abs(x0 - c) < 1e-6:
                high.append((z0, z1, room.index))
        else:
            if abs(z1 - c) < 1e-6:
                low.append((x0, x1, room.index))
            if abs(z0 - c) < 1e-6:
                high.append((x0, x1, room.index))
    out = []
    for a0, a1, ra in low:
        for b0, b1, rb in high:
            s, e = max(a0, b0, lo), min(a1, b1, hi)
            if e - s > 1e-6:
                out.append((s, e, ra, rb))
    return sorted(out)


def place_doors(rng: np.random.Generator, rooms: list[Room], splits, storey: int, t: float) -> list[Door] | None:
    """One door per split line, where a room on each side meets; None if some split has no room for one."""
    doors = []
    margin = t / 2 + 0.15
    for axis, c, lo, hi in splits:
        width = snap(rng.uniform(0.85, 1.0))
        options = [iv for iv in _edge_intervals(rooms, axis, c, lo, hi) if iv[1] - iv[0] >= width + 2 * margin]
        if not options:
            return None
        s, e, ra, rb = options[int(rng.integers(len(options)))]
        centre = snap(draw_uniform(rng, s + margin + width / 2, e - margin - width / 2))
        g0, g1 = round(centre - width / 2, 4), round(centre + width / 2, 4)
        door = Door(storey, axis, c, g0, g1, (ra, rb))
        leaf = round(width - 0.05, 4)
        hinges = [h for h, room_left in ((-1, g0 - leaf - 0.03 - (s + t / 2)), (1, (e - t / 2) - (g1 + leaf + 0.03)))
                  if room_left >= 0]
        if hinges:
            door.hinge = int(hinges[int(rng.integers(len(hinges)))])
            door.leaf_side = -1 if rng.random() < 0.5 else 1
            door.leaf_width = leaf
        doors.append(door)
    return doors


def place_windows(rng: np.random.Generator, rooms: list[Room], W: float, D: float, t: float,
                  keepout: Rect | None) -> list[tuple[str, float, float, float]]:
    """Windows ``(axis, c, s0, s1)`` in the outer walls, at most one per room side, away from corners and stairs."""
    out = []
    margin = t / 2 + 0.4
    for room in rooms:
        x0, z0, x1, z1 = room.rect
        for axis, c, s, e, on in (("z", 0.0, x0, x1, z0 == 0.0), ("z", D, x0, x1, z1 == D),
                                  ("x", 0.0, z0, z1, x0 == 0.0), ("x", W, z0, z1, x1 == W)):
            if not on or rng.random() > 0.75:
                continue
            width = snap(rng.uniform(0.8, 1.4))
            if e - s < width + 2 * margin:
                continue
            centre = snap(draw_uniform(rng, s + margin + width / 2, e - margin - width / 2))
            s0, s1 = round(centre - width / 2, 4), round(centre + width / 2, 4)
            band = (c - t, s0, c + t, s1) if axis == "x" else (s0, c - t, s1, c + t)
            if keepout is not None and rect_overlap(band, keepout):
                continue
            out.append((axis, c, s0, s1))
    return out


# ---------------------------------------------------------------------------------------------- geometry

def _room_at(rooms: list[Room], x: float, z: float) -> int:
    for room in rooms:
        x0, z0, x1, z1 = room.rect
        if x0 <= x <= x1 and z0 <= z <= z1:
            return room.index
    return -1


def _line_box(axis: str, c: float, s: float, e: float, y0: float, y1: float, t: float, across: tuple[float, float] | None = None):
    a0, a1 = across if across is not None else (c - t / 2, c + t / 2)
    if axis == "x":
        return [a0, y0, s], [a1, y1, e]
    return [s, y0, a0], [e, y1, a1]


def build_structure(sink: ObjectSink, plan: StoreyPlan, W: float, D: float, t: float) -> None:
    """Walls (split at doors and windows, with lintels and sills), windows, door leaves, floor and ceiling."""
    fy, top = plan.floor_y, plan.floor_y + WALL_HEIGHT
    lines = [("z", 0.0, -t / 2, W + t / 2), ("z", D, -t / 2, W + t / 2),
             ("x", 0.0, -t / 2, D + t / 2), ("x", W, -t / 2, D + t / 2)]
    for axis, c, lo, hi in lines + list(plan.splits):
        openings = [(d.g0, d.g1, 0.0, DOOR_HEIGHT, "door") for d in plan.doors
                    if d.axis == axis and abs(d.c - c) < 1e-6 and lo - 1e-6 <= d.g0 and d.g1 <= hi + 1e-6]
        openings += [(s0, s1, SILL_HEIGHT, WINDOW_TOP, "window") for a, cc, s0, s1 in plan.windows
                     if a == axis and abs(cc - c) < 1e-6 and lo - 1e-6 <= s0 and s1 <= hi + 1e-6]
        openings.sort()
        cursor = lo
        for s0, s1, y0, y1, what in openings + [(hi, hi, 0.0, 0.0, "end")]:
            if s0 - cursor > 1e-6:
                _add_wall(sink, plan, axis, c, cursor, s0, fy, top, t, "wall")
            if what == "end":
                break
            _add_wall(sink, plan, axis, c, s0, s1, fy + y1, top, t, "lintel")
            if y0 > 0:
                _add_wall(sink, plan, axis, c, s0, s1, fy, fy + y0, t, "sill")
                lo_, hi_ = _line_box(axis, c, s0, s1, fy + y0, fy + y1, t, (c - 0.02, c + 0.02))
                mid = (s0 + s1) / 2
                px, pz = (c, mid) if axis == "x" else (mid, c)
                inward = 1 if c == 0.0 else -1
                region = _room_at(plan.rooms, px + (inward * t if axis == "x" else 0), pz + (inward * t if axis == "z" else 0))
                sink.add("window", "window", plan.index, region, [lo_], [hi_], kind="window")
            cursor = s1
    for door in plan.doors:
        if door.leaf_width <= 0:
            continue
        face = door.c + door.leaf_side * (t / 2 + 0.01)
        across = (face, face + 0.04) if door.leaf_side > 0 else (face - 0.04, face)
        s, e = (door.g0 - door.leaf_width, door.g0) if door.hinge < 0 else (door.g1, door.g1 + door.leaf_width)
        lo_, hi_ = _line_box(door.axis, door.c, s, e, fy, fy + DOOR_HEIGHT - 0.05, t, across)
        room = door.rooms[0] if door.leaf_side < 0 else door.rooms[1]
        sink.add("door", "door", plan.index, room, [lo_], [hi_], kind="door_leaf")
    outline = (-t / 2, -t / 2, W + t / 2, D + t / 2)
    slab_lo = fy - (0.1 if plan.index == 0 else STOREY_HEIGHT - WALL_HEIGHT - CEILING_THICKNESS)
    parts = rect_minus(outline, plan.hole) if plan.hole else [outline]
    sink.add("floor", "floor", plan.index, -1, [[p[0], slab_lo, p[1]] for p in parts],
             [[p[2], fy, p[3]] for p in parts], kind="floor_slab")


def add_ceiling(sink: ObjectSink, plan: StoreyPlan, W: float, D: float, t: float, hole: Rect | None) -> None:
    """The ceiling of a storey, with the stair hole of the storey above cut out."""
    outline = (-t / 2, -t / 2, W + t / 2, D + t / 2)
    parts = rect_minus(outline, hole) if hole else [outline]
    y0 = plan.floor_y + WALL_HEIGHT
    sink.add("ceiling", "ceiling", plan.index, -1, [[p[0], y0, p[1]] for p in parts],
             [[p[2], y0 + CEILING_THICKNESS, p[3]] for p in parts], kind="ceiling")


def _add_wall(sink: ObjectSink, plan: StoreyPlan, axis: str, c: float, s: float, e: float,
              y0: float, y1: float, t: float, kind: str) -> None:
    lo, hi = _line_box(axis, c, s, e, y0, y1, t)
    mid = (s + e) / 2
    probe = [(c - t, mid), (c + t, mid)] if axis == "x" else [(mid, c - t), (mid, c + t)]
    region = -1
    for px, pz in probe:
        region = _room_at(plan.rooms, px, pz)
        if region >= 0:
            break
    sink.add("wall", "wall", plan.index, region, [lo], [hi], kind=kind)


def build_stairs(sink: ObjectSink, stairs: Stairs, lower: StoreyPlan, upper: StoreyPlan) -> None:
    """The flight (one ``stairs`` object of stacked step boxes) and railings round the upper hole."""
    x0, z0, x1, z1 = stairs.rect
    dx, dz = stairs.direction
    n = stairs.n_steps
    lo, hi = [], []
    for i in range(n):
        if dx:
            a = x0 + i * (x1 - x0) / n if dx > 0 else x1 - (i + 1) * (x1 - x0) / n
            b = a + (x1 - x0) / n
            lo.append([a, lower.floor_y, z0])
            hi.append([b, lower.floor_y + (i + 1) * stairs.rise, z1])
        else:
            a = z0 + i * (z1 - z0) / n if dz > 0 else z1 - (i + 1) * (z1 - z0) / n
            b = a + (z1 - z0) / n
            lo.append([x0, lower.floor_y, a])
            hi.append([x1, lower.floor_y + (i + 1) * stairs.rise, b])
    region = _room_at(lower.rooms, (x0 + x1) / 2, (z0 + z1) / 2)
    sink.add("stairs", "stairs", lower.index, region, lo, hi, kind="stairs")
    # railings on the upper floor: along the open long side and across the bottom end of the hole
    fy, rh, th = upper.floor_y, 1.0, 0.05
    region = _room_at(upper.rooms, (x0 + x1) / 2, (z0 + z1) / 2)
    ko = stairs.keepout
    boxes = []
    if dx:
        inner = z1 if ko[3] > z1 + 1e-6 else z0
        zz = (inner, inner + th) if inner == z1 else (inner - th, inner)
        boxes.append(([x0, fy, zz[0]], [x1, fy + rh, zz[1]]))
        end = x0 if dx > 0 else x1
        xx = (end - th, end) if dx > 0 else (end, end + th)
        boxes.append(([xx[0], fy, min(z0, zz[0])], [xx[1], fy + rh, max(z1, zz[1])]))
    else:
        inner = x1 if ko[2] > x1 + 1e-6 else x0
        xx = (inner, inner + th) if inner == x1 else (inner - th, inner)
        boxes.append(([xx[0], fy, z0], [xx[1], fy + rh, z1]))
        end = z0 if dz > 0 else z1
        zz = (end - th, end) if dz > 0 else (end, end + th)
        boxes.append(([min(x0, xx[0]), fy, zz[0]], [max(x1, xx[1]), fy + rh, zz[1]]))
    for blo, bhi in boxes:
        sink.add("railing", "railing", upper.index, region, [blo], [bhi], kind="railing")


def make_storey(rng: np.random.Generator, index: int, W: float, D: float, t: float, n_rooms: int,
                stairs: Stairs | None, first_region: int) -> StoreyPlan | None:
    """Rooms, doors and windows of one storey; None when this draw gives no valid plan."""
    keepout = stairs.keepout if stairs is not None else None
    rects, splits = partition(rng, W, D, n_rooms, t, keepout)
    if len(rects) < 4:
        return None
    rects.sort(key=lambda r: (r[1], r[0]))
    rooms = [Room(first_region + k, index, tuple(round(v, 4) for v in r), t=t) for k, r in enumerate(rects)]  # type: ignore[arg-type]
    doors = place_doors(rng, rooms, splits, index, t)
    if doors is None:
        return None
    plan = StoreyPlan(index, index * STOREY_HEIGHT, rooms, doors, splits=splits, keepout=keepout)
    plan.windows = place_windows(rng, rooms, W, D, t, keepout)
    if stairs is not None and index == 1:
        plan.hole = stairs.rect
    return plan
