"""Furnishing the rooms of a synthetic house: plausible, non-overlapping, leaving the floor connected.

Each room type has a programme of objects (a sofa with cushions facing a TV, a bed with pillows and
nightstands, a counter with a sink...). An object is tried at random places (mostly backed against a
wall); a place is accepted when its footprint stays inside the room, clear of door zones and the
stairs, clear of the other floor objects, and when the room's free floor, eroded by the agent's
radius, is still one piece that reaches every door. Objects marked required make the whole draw fail
when they do not fit, so the caller redraws the house.
"""
from __future__ import annotations

import itertools
import math

import cv2
import numpy as np

from ...grid import MapGrid
from ...kernels import disk
from .catalogue import BED_TOP, KINDS, SOFA_ARM, SOFA_BACK, SOFA_SEAT
from .layout import (DOOR_CLEAR_DEPTH, WALL_HEIGHT, ObjectSink, Rect, Room, Stairs, StoreyPlan,
                           rect_minus, rect_overlap)
from .model import SynthObject, draw_uniform, fill_polygons

CELL = 0.05
#: Erosion radii of the per-room connectivity check: the agent radius (0.1 m) and a margin above it
#: (a narrow pocket can open at one radius and not the other, so both must leave one piece).
CLEAR_RADII = (0.1, 0.15)
#: Mounted objects whose bottom is below this height (DESIGN.md's h_max) are obstacles on the map.
H_MAX = 1.5
WALL_GAP = 0.01
#: Gaps between obstacles (or an obstacle and a wall) are kept out of this band: narrower ones are
#: closed to the agent on any 5 cm grid, wider ones open on any grid, so the map's connectivity does
#: not depend on where the grid's cells fall.
GAP_BAND = (0.12, 0.4)
TURNED_CLEARANCE = GAP_BAND[1]
#: yaw and inward (front) direction of an object backed against each side of a room
SIDE_YAW = (0.0, math.pi, math.pi / 2, -math.pi / 2)
SIDE_FRONT = ((0.0, 1.0), (0.0, -1.0), (1.0, 0.0), (-1.0, 0.0))


class Unfurnishable(Exception):
    """A required object did not fit: the house must be redrawn."""


def _aabb(cx: float, cz: float, w: float, d: float, yaw: float) -> Rect:
    c, s = abs(math.cos(yaw)), abs(math.sin(yaw))
    hx, hz = (w * c + d * s) / 2, (w * s + d * c) / 2
    return (cx - hx, cz - hz, cx + hx, cz + hz)


def _corners(cx: float, cz: float, w: float, d: float, yaw: float) -> np.ndarray:
    """(4, 2) world (x, z) corners of a w x d footprint centred at (cx, cz) and turned by yaw."""
    local = np.array([[-w / 2, -d / 2], [w / 2, -d / 2], [w / 2, d / 2], [-w / 2, d / 2]])
    c, s = math.cos(yaw), math.sin(yaw)
    return np.stack([cx + local[:, 0] * c + local[:, 1] * s, cz - local[:, 0] * s + local[:, 1] * c], axis=1)


def _rect_corners(r: Rect) -> np.ndarray:
    return np.array([[r[0], r[1]], [r[2], r[1]], [r[2], r[3]], [r[0], r[3]]])


def norm_yaw(yaw: float) -> float:
    """A yaw in (-pi, pi]: multiples of 90 degrees exactly (0, pi/2, pi, -pi/2), others to 1e-4 rad."""
    q = yaw / (math.pi / 2)
    if abs(q - round(q)) < 1e-6:
        return (0.0, math.pi / 2, math.pi, -math.pi / 2)[int(round(q)) % 4]
    wrapped = math.atan2(math.sin(yaw), math.cos(yaw))
    return round(wrapped, 4)


def _square(yaw: float) -> bool:
    """True for a yaw that is a multiple of 90 degrees."""
    q = yaw / (math.pi / 2)
    return abs(q - round(q)) < 1e-6


def _gap(a: Rect, b: Rect) -> float:
    """Distance between two rectangles (-1 if they overlap)."""
    dx, dz = max(b[0] - a[2], a[0] - b[2]), max(b[1] - a[3], a[1] - b[3])
    return math.hypot(max(dx, 0.0), max(dz, 0.0)) if (dx > 0 or dz > 0) else -1.0


def _gap_ok(a: Rect, b: Rect, clearance: float) -> bool:
    """At least ``clearance`` apart and not in GAP_BAND (with a little slack for rounding)."""
    g = _gap(a, b)
    return g >= clearance - 1e-9 and not (GAP_BAND[0] - 1e-6 <= g < GAP_BAND[1] + 1e-6)


def _grow(r: Rect, m: float) -> Rect:
    return (r[0] - m, r[1] - m, r[2] + m, r[3] + m)


class RoomFurnisher:
    """Places objects in one room and keeps its free floor connected."""

    def __init__(self, rng: np.random.Generator, sink: ObjectSink, plan: StoreyPlan, room: Room, t: float,
                 stairs: Stairs | None) -> None:
        self.rng, self.sink, self.plan, self.room, self.t = rng, sink, plan, room, t
        self.inner = room.interior
        self.floor_y = plan.floor_y
        #: obstacles on the floor: (axis-aligned box, top y, least gap any later obstacle must keep)
        self.floor_items: list[tuple[Rect, float, float]] = []
        self.shapes: list[np.ndarray] = []
        self.mounted: list[Rect] = []
        self.blocked: list[Rect] = []
        self.mount_blocked: list[Rect] = []
        self.anchors: list[tuple[float, float]] = []
        self._door_zones()
        self._windows()
        if plan.keepout is not None and rect_overlap(plan.keepout, self.inner):
            self.blocked.append(plan.keepout)
            self.mount_blocked.append(plan.keepout)
            if stairs is not None:
                self.floor_items.append((stairs.rect, 99.0, 0.0))
                self.shapes.append(_rect_corners(stairs.rect))
                self.anchors.append(self._landing(stairs))
        x0, z0, x1, z1 = self.inner
        self.shape = (int(math.ceil((z1 - z0) / CELL)), int(math.ceil((x1 - x0) / CELL)))
        #: The room's own raster for the connectivity check: cell (0, 0) at the inner corner.
        self.grid = MapGrid(x0, z0, CELL, self.shape)
        self.kernels = [disk(r / CELL) for r in CLEAR_RADII]

    # ------------------------------------------------------------------ room facts
    def _door_zones(self) -> None:
        h = self.t / 2
        for door in self.plan.doors:
            if self.room.index not in door.rooms:
                continue
            side = -1 if door.rooms[0] == self.room.index else 1
            lo_extra = door.leaf_width if (door.hinge < 0 and door.leaf_side == side) else 0.0
            hi_extra = door.leaf_width if (door.hinge > 0 and door.leaf_side == side) else 0.0
            s, e = door.g0 - 0.15 - lo_extra, door.g1 + 0.15 + hi_extra
            a0, a1 = sorted((door.c + side * h, door.c + side * (h + DOOR_CLEAR_DEPTH)))
            zone = (a0, s, a1, e) if door.axis == "x" else (s, a0, e, a1)
            self.blocked.append(zone)
            self.mount_blocked.append(zone)
            mid, across = (door.g0 + door.g1) / 2, door.c + side * (h + 0.4)
            self.anchors.append((across, mid) if door.axis == "x" else (mid, across))
            if door.leaf_width > 0 and door.leaf_side == side:
                ls, le = (door.g0 - door.leaf_width, door.g0) if door.hinge < 0 else (door.g1, door.g1 + door.leaf_width)
                b0, b1 = sorted((door.c + side * h, door.c + side * (h + 0.06)))
                leaf = (b0, ls, b1, le) if door.axis == "x" else (ls, b0, le, b1)
                self.floor_items.append((leaf, self.floor_y + 2.05, 0.0))
                self.shapes.append(_rect_corners(leaf))

    def _windows(self) -> None:
        x0, z0, x1, z1 = self.inner
        for axis, c, s0, s1 in self.plan.windows:
            if axis == "x" and abs(c - self.room.rect[0]) < 1e-6:
                band = (x0, s0, x0 + 0.2, s1)
            elif axis == "x" and abs(c - self.room.rect[2]) < 1e-6:
                band = (x1 - 0.2, s0, x1, s1)
            elif axis == "z" and abs(c - self.room.rect[1]) < 1e-6:
                band = (s0, z0, s1, z0 + 0.2)
            elif axis == "z" and abs(c - self.room.rect[3]) < 1e-6:
                band = (s0, z1 - 0.2, s1, z1)
            else:
                continue
            if rect_overlap(band, self.inner):
                self.mount_blocked.append(band)

    def _landing(self, stairs: Stairs) -> tuple[float, float]:
        x0, z0, x1, z1 = stairs.rect
        dx, dz = stairs.direction
        upper = self.plan.index > 0
        step = 0.5 if upper else -0.5
        if dx:
            end = (x1 if dx > 0 else x0) if upper else (x0 if dx > 0 else x1)
            return end + step * dx, (z0 + z1) / 2
        end = (z1 if dz > 0 else z0) if upper else (z0 if dz > 0 else z1)
        return (x0 + x1) / 2, end + step * dz

    # ------------------------------------------------------------------ checks
    def fits(self, box: Rect, clearance: float = 0.05, wall_clearance: float = 0.0) -> bool:
        """Inside the room, out of door zones and stairs, and at an allowed gap from walls and obstacles."""
        x0, z0, x1, z1 = self.inner
        if box[0] < x0 - 1e-6 or box[1] < z0 - 1e-6 or box[2] > x1 + 1e-6 or box[3] > z1 + 1e-6:
            return False
        if any(rect_overlap(box, b) for b in self.blocked):
            return False
        for g in (box[0] - x0, box[1] - z0, x1 - box[2], z1 - box[3]):
            if g < wall_clearance - 1e-9 or GAP_BAND[0] - 1e-6 <= g < GAP_BAND[1] + 1e-6:
                return False
        return all(_gap_ok(box, r, max(clearance, keep)) for r, _, keep in self.floor_items)

    def connected(self, extra: list[np.ndarray]) -> bool:
        """True if the free floor, eroded by each of CLEAR_RADII, is one piece holding every door anchor.

        Obstacles are rasterised by their exact (possibly turned) footprints, cell centres inside.
        """
        free = np.ones(self.shape, np.uint8)
        pixels = []
        for p in self.shapes + extra:
            p = np.asarray(p, dtype=np.float64)
            row, col = self.grid.world_to_continuous(p[:, 0], p[:, 1])
            pixels.append(np.stack([col - 0.5, row - 0.5], axis=1))  # fill_polygons: cell centres at integers
        fill_polygons(self.shape, pixels, 0, out=free)
        ax, az = np.asarray(self.anchors, dtype=np.float64).reshape(-1, 2).T
        ar, ac = self.grid.world_to_cell(ax, az)
        ar, ac = np.clip(ar, 0, self.shape[0] - 1), np.clip(ac, 0, self.shape[1] - 1)
        for kernel in self.kernels:
            eroded = cv2.erode(free, kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0)
            n, labels = cv2.connectedComponents(eroded, connectivity=8)
            if n != 2 or np.any(labels[ar, ac] != 1):
                return False
        return True

    # ------------------------------------------------------------------ making objects
    def _add(self, name: str, size, cx: float, cz: float, yaw: float, y: float | None = None,
             support: int | None = None) -> SynthObject:
        kind = KINDS[name]
        lo, hi = kind.boxes(size)
        origin = (round(cx, 4), self.floor_y if y is None else y, round(cz, 4))
        return self.sink.add(kind.cls, kind.raw, self.plan.index, self.room.index, lo, hi, origin, yaw, support, name)

    def _wall_pose(self, side: int, along: float, d: float) -> tuple[float, float]:
        x0, z0, x1, z1 = self.inner
        if side == 0:
            return along, z0 + WALL_GAP + d / 2
        if side == 1:
            return along, z1 - WALL_GAP - d / 2
        if side == 2:
            return x0 + WALL_GAP + d / 2, along
        return x1 - WALL_GAP - d / 2, along

    def _along_range(self, side: int, w: float) -> tuple[float, float]:
        x0, z0, x1, z1 = self.inner
        lo, hi = (x0, x1) if side < 2 else (z0, z1)
        return lo + w / 2 + WALL_GAP, hi - w / 2 - WALL_GAP

    def wall_length(self, side: int) -> float:
        """Inner length of wall ``side`` (0, 1: along x; 2, 3: along z)."""
        x0, z0, x1, z1 = self.inner
        return (x1 - x0) if side < 2 else (z1 - z0)

    def commit(self, items: list[tuple[str, tuple, float, float, float]]) -> list[SynthObject]:
        """Create floor objects ``(kind, size, cx, cz, yaw)`` already checked to fit, and record their footprints."""
        objs = []
        for name, size, cx, cz, yaw in items:
            obj = self._add(name, size, cx, cz, yaw)
            keep = 0.0 if _square(yaw) else TURNED_CLEARANCE
            self.floor_items.append((_aabb(cx, cz, size[0], size[1], yaw), self.floor_y + size[2], keep))
            self.shapes.append(_corners(cx, cz, size[0], size[1], yaw))
            objs.append(obj)
        return objs

    def try_group(self, items: list[tuple[str, tuple, float, float, float]], clearance: float) -> list[SynthObject] | None:
        """Place several floor objects at once if they all fit and the floor stays connected.

        An object turned by other than a multiple of 90 degrees keeps TURNED_CLEARANCE from walls and
        obstacles, since its box overstates its footprint and would misjudge the gaps beside it.
        """
        boxes = [_aabb(cx, cz, s[0], s[1], yaw) for _, s, cx, cz, yaw in items]
        for b, (_, _, _, _, yaw) in zip(boxes, items):
            turned = not _square(yaw)
            if not self.fits(b, max(clearance, TURNED_CLEARANCE) if turned else clearance,
                             TURNED_CLEARANCE if turned else 0.0):
                return None
        if not all(_gap_ok(a, b, 0.0) for a, b in itertools.combinations(boxes, 2)):
            return None
        if not self.connected([_corners(cx, cz, s[0], s[1], yaw) for _, s, cx, cz, yaw in items]):
            return None
        return self.commit(items)

    def against_wall(self, name: str, size=None, sides=None, along: float | None = None, clearance: float = 0.05,
                     tries: int = 40, required: bool = False) -> tuple[SynthObject, int] | None:
        """An object backed against a wall (its front facing into the room)."""
        size = size or KINDS[name].draw_size(self.rng)
        sides = list(sides) if sides is not None else [0, 1, 2, 3]
        w, d = size[0], size[1]
        for k in range(tries):
            side = int(sides[int(self.rng.integers(len(sides)))])
            lo, hi = self._along_range(side, w)
            if hi < lo:
                continue
            pos = along if (along is not None and k == 0) else draw_uniform(self.rng, lo, hi)
            pos = round(min(max(pos, lo), hi), 2)
            cx, cz = self._wall_pose(side, pos, d)
            placed = self.try_group([(name, size, cx, cz, SIDE_YAW[side])], clearance)
            if placed:
                return placed[0], side
        if required:
            raise Unfurnishable(f"{name} in room {self.room.index}")
        return None

    def free_standing(self, name: str, size=None, clearance: float = 0.3, tries: int = 30,
                      any_yaw: bool = False, required: bool = False) -> SynthObject | None:
        """An object somewhere on the free floor (any yaw when ``any_yaw``, else square to the walls)."""
        size = size or KINDS[name].draw_size(self.rng)
        x0, z0, x1, z1 = self.inner
        for _ in range(tries):
            square = SIDE_YAW[int(self.rng.integers(4))]
            yaw = float(self.rng.uniform(-math.pi, math.pi)) if (any_yaw and self.rng.random() < 0.5) else square
            box = _aabb(0, 0, size[0], size[1], yaw)
            if box[2] - box[0] > x1 - x0 or box[3] - box[1] > z1 - z0:
                continue
            cx = round(draw_uniform(self.rng, x0 - box[0], x1 - box[2]), 2)
            cz = round(draw_uniform(self.rng, z0 - box[1], z1 - box[3]), 2)
            placed = self.try_group([(name, size, cx, cz, norm_yaw(yaw))], clearance)
            if placed:
                return placed[0]
        if required:
            raise Unfurnishable(f"{name} in room {self.room.index}")
        return None

    def on_top(self, support: SynthObject, name: str, local_xz: tuple[float, float], top: float, size=None) -> SynthObject:
        """An object resting on ``support`` at a point of its frame (``top`` = support's surface height)."""
        size = size or KINDS[name].draw_size(self.rng)
        p = support.to_world(np.array([[local_xz[0], top, local_xz[1]]]))[0]
        kind = KINDS[name]
        lo, hi = kind.boxes(size)
        return self.sink.add(kind.cls, kind.raw, self.plan.index, self.room.index, lo, hi,
                             (round(p[0], 4), round(p[1], 4), round(p[2], 4)), support.yaw, support.instance_id, name)

    def mount(self, name: str, side: int, along: float, bottom: float, size=None, check_below: bool = True) -> SynthObject | None:
        """A thin object on a wall (picture, mirror, towel, wall cabinet) with its bottom at ``bottom`` above the floor."""
        size = size or KINDS[name].draw_size(self.rng)
        w, d = size[0], size[1]
        lo, hi = self._along_range(side, w)
        if hi < lo:
            return None
        along = round(min(max(along, lo), hi), 2)
        cx, cz = self._wall_pose(side, along, d)
        box = _aabb(cx, cz, w, d, SIDE_YAW[side])
        if any(rect_overlap(box, b) for b in self.mount_blocked) or any(rect_overlap(box, m) for m in self.mounted):
            return None
        if check_below:
            probe = _grow(box, 0.1)
            if any(rect_overlap(probe, r) and top > self.floor_y + bottom - 0.05 for r, top, _ in self.floor_items):
                return None
        low = bottom < H_MAX
        if low and not (all(_gap(box, r) < 0 or _gap_ok(box, r, keep) for r, _, keep in self.floor_items)
                        and self.connected([_rect_corners(box)])):
            return None
        if low:
            self.shapes.append(_rect_corners(box))
            self.floor_items.append((box, self.floor_y + bottom + size[2], 0.0))
        self.mounted.append(box)
        return self._add(name, size, cx, cz, SIDE_YAW[side], y=self.floor_y + bottom)

    def random_mount(self, name: str, bottom: tuple[float, float], tries: int = 12) -> SynthObject | None:
        """:meth:`mount` on a random wall and place, its bottom drawn from the ``bottom`` range."""
        for _ in range(tries):
            side = int(self.rng.integers(4))
            lo, hi = self._along_range(side, 1.0)
            if hi < lo:
                continue
            obj = self.mount(name, side, draw_uniform(self.rng, lo, hi), round(float(self.rng.uniform(*bottom)), 2))
            if obj is not None:
                return obj
        return None

    def ceiling_light(self) -> SynthObject:
        """A lamp under the ceiling, at the middle of the room's largest part clear of the stair hole."""
        parts = [self.inner]
        if self.plan.keepout is not None and rect_overlap(self.plan.keepout, self.inner):
            ko = self.plan.keepout
            clip = (max(ko[0], self.inner[0]), max(ko[1], self.inner[1]), min(ko[2], self.inner[2]), min(ko[3], self.inner[3]))
            parts = rect_minus(self.inner, clip) or parts
        best = max(parts, key=lambda r: (r[2] - r[0]) * (r[3] - r[1]))
        size = KINDS["ceiling_lamp"].draw_size(self.rng)
        cx, cz = (best[0] + best[2]) / 2, (best[1] + best[3]) / 2
        return self._add("ceiling_lamp", size, cx, cz, 0.0, y=self.floor_y + WALL_HEIGHT - size[2])

    def facing(self, side: int) -> int:
        """The wall opposite ``side``."""
        return {0: 1, 1: 0, 2: 3, 3: 2}[side]

    def longest_sides(self) -> list[int]:
        """Wall sides, longest first."""
        return sorted(range(4), key=lambda s: -self.wall_length(s))


# ---------------------------------------------------------------------------------------------- programmes

def _sofa_corner(f: RoomFurnisher) -> None:
    placed = f.against_wall("sofa", sides=f.longest_sides()[:2], required=True, tries=60)
    assert placed is not None
    sofa, side = placed
    w, d = sofa.hi[:, 0].max() * 2, sofa.hi[:, 2].max() * 2
    seat_w = w - 2 * SOFA_ARM
    n = 3 if seat_w >= 3 * 0.45 + 0.16 else 2
    cw = round(min(0.55, (seat_w - 0.04 * (n + 1)) / n), 2)
    cd = 0.45
    zc = -d / 2 + SOFA_BACK + 0.02 + cd / 2
    for k in range(n):
        xc = -seat_w / 2 + 0.04 + cw / 2 + k * (cw + 0.04)
        f.on_top(sofa, "cushion", (xc, zc), SOFA_SEAT, size=(cw, cd, 0.15))
    fx, fz = SIDE_FRONT[side]
    size = KINDS["coffee_table"].draw_size(f.rng)
    gap = 0.45
    cx = sofa.origin[0] + fx * (d / 2 + gap + size[1] / 2)
    cz = sofa.origin[2] + fz * (d / 2 + gap + size[1] / 2)
    f.try_group([("coffee_table", size, round(cx, 2), round(cz, 2), SIDE_YAW[side])], clearance=0.3)
    opposite = f.facing(side)
    along = sofa.origin[0] if side < 2 else sofa.origin[2]
    stand = f.against_wall("tv_stand", sides=[opposite], along=along, tries=20) or f.against_wall("tv_stand", required=True)
    assert stand is not None
    sw = stand[0].hi[0, 0] * 2
    tv_size = (round(min(1.1, sw - 0.1), 2), 0.3, KINDS["tv"].draw_size(f.rng)[2])
    f.on_top(stand[0], "tv", (0.0, 0.0), float(stand[0].hi[0, 1]), size=tv_size)
    f.mount("picture", side, along, 1.25, check_below=False)


def _living(f: RoomFurnisher) -> None:
    _sofa_corner(f)
    f.against_wall("armchair")
    f.against_wall("bookshelf")
    f.free_standing("plant", any_yaw=True, clearance=0.1)
    if f.room.area > 18:
        _dining(f, required=False)
    f.random_mount("picture", (1.2, 1.4))


def _dining(f: RoomFurnisher, required: bool = True) -> None:
    rng = f.rng
    x0, z0, x1, z1 = f.inner
    size = KINDS["dining_table"].draw_size(rng)
    chair = KINDS["dining_chair"].draw_size(rng)
    for _ in range(40):
        yaw = 0.0 if rng.random() < 0.5 else math.pi / 2
        w, d = size[0], size[1]
        ex, ez = (w / 2 + chair[1] + 0.05, d / 2 + chair[1] + 0.05)
        if yaw:
            ex, ez = ez, ex
        if 2 * ex > x1 - x0 or 2 * ez > z1 - z0:
            continue
        cx = round(draw_uniform(rng, x0 + ex, x1 - ex), 2)
        cz = round(draw_uniform(rng, z0 + ez, z1 - ez), 2)
        items = [("dining_table", size, cx, cz, yaw)]
        for u in (-(chair[0] + 0.45) / 2, (chair[0] + 0.45) / 2):
            for s in (-1, 1):
                off = s * (d / 2 + 0.05 + chair[1] / 2)
                # chair at local (u, off) of the table, facing the table
                lx, lz = u, off
                wx = cx + lx * math.cos(yaw) + lz * math.sin(yaw)
                wz = cz - lx * math.sin(yaw) + lz * math.cos(yaw)
                cyaw = yaw if s < 0 else yaw + math.pi
                items.append(("dining_chair", chair, round(wx, 3), round(wz, 3), norm_yaw(cyaw)))
        if f.try_group(items, clearance=0.5):
            break
    else:
        if required:
            raise Unfurnishable(f"dining set in room {f.room.index}")
        return
    if required:
        f.against_wall("kitchen_cabinet" if f.room.code == "k" else "dresser")
        f.free_standing("plant", any_yaw=True, clearance=0.1)
        f.random_mount("picture", (1.2, 1.4))


def _kitchen(f: RoomFurnisher) -> None:
    placed = f.against_wall("kitchen_counter", sides=f.longest_sides(), required=True, tries=60)
    assert placed is not None
    counter, side = placed
    cw = counter.hi[0, 0] * 2
    sink = KINDS["counter_sink"].draw_size(f.rng)
    xs = round(draw_uniform(f.rng, -cw / 2 + sink[0] / 2 + 0.05, cw / 2 - sink[0] / 2 - 0.05), 2)
    f.on_top(counter, "counter_sink", (xs, 0.0), float(counter.hi[0, 1]), size=sink)
    along = counter.origin[0] if side < 2 else counter.origin[2]
    f.mount("wall_cabinet", side, along, 1.55, size=(round(min(1.2, cw - 0.2), 2), 0.35, 0.65), check_below=False)
    f.against_wall("kitchen_cabinet", required=True)
    f.against_wall("refrigerator")
    if f.room.area > 12:
        _dining(f, required=False)
    island = KINDS["kitchen_island"].draw_size(f.rng)
    stool = KINDS["stool"].draw_size(f.rng)
    placed_island = None
    x0, z0, x1, z1 = f.inner
    for _ in range(20):
        yaw = SIDE_YAW[2 * int(f.rng.integers(2))]
        ex, ez = island[0] / 2, island[1] / 2 + stool[1] + 0.05
        if abs(yaw) > 1e-6:
            ex, ez = ez, ex
        if 2 * ex > x1 - x0 or 2 * ez > z1 - z0:
            break
        cx = round(draw_uniform(f.rng, x0 + ex, x1 - ex), 2)
        cz = round(draw_uniform(f.rng, z0 + ez, z1 - ez), 2)
        fx, fz = math.sin(yaw), math.cos(yaw)
        off = island[1] / 2 + 0.05 + stool[1] / 2
        rx, rz = math.cos(yaw), -math.sin(yaw)
        items = [("kitchen_island", island, cx, cz, yaw)]
        for u in (-(stool[0] + 0.45) / 2, (stool[0] + 0.45) / 2):
            items.append(("stool", stool, round(cx + fx * off + rx * u, 3), round(cz + fz * off + rz * u, 3), 0.0))
        placed_island = f.try_group(items, clearance=0.55)
        if placed_island:
            break
    if not placed_island:
        f.free_standing("stool", clearance=0.1, tries=40, any_yaw=True, required=True)
    f.free_standing("small_plant", any_yaw=True, clearance=0.1)


def _bedroom(f: RoomFurnisher) -> None:
    kind = "bed" if min(f.wall_length(s) for s in range(4)) >= 2.9 else "single_bed"
    placed = f.against_wall(kind, required=True, tries=60)
    assert placed is not None
    bed, side = placed
    w, d = bed.hi[:, 0].max() * 2, bed.hi[:, 2].max() * 2
    n = 2 if w >= 1.3 else 1
    pw = round(min(0.65, (w - 0.1 * (n + 1)) / n), 2)
    for k in range(n):
        xc = -w / 2 + 0.1 + pw / 2 + k * (pw + 0.1)
        f.on_top(bed, "pillow", (xc, -d / 2 + 0.12 + 0.35 / 2), BED_TOP, size=(pw, 0.35, 0.14))
    along = bed.origin[0] if side < 2 else bed.origin[2]
    ns = KINDS["nightstand"].draw_size(f.rng)
    rx, rz = math.cos(bed.yaw), -math.sin(bed.yaw)
    for s in (-1, 1):
        off = s * (w / 2 + 0.05 + ns[0] / 2)
        pos = along + off * (rx if side < 2 else rz)
        cx, cz = f._wall_pose(side, pos, ns[1])
        f.try_group([("nightstand", ns, round(cx, 3), round(cz, 3), SIDE_YAW[side])], clearance=0.02)
    f.mount("picture", side, along, 1.3, check_below=False)
    f.against_wall("wardrobe")
    f.against_wall("dresser")
    f.free_standing("plant", any_yaw=True, clearance=0.1)


def _bathroom(f: RoomFurnisher) -> None:
    f.against_wall("bathtub", required=True, tries=60, clearance=0.0)
    f.against_wall("toilet", required=True, tries=60)
    placed = f.against_wall("pedestal_sink", required=True, tries=60)
    assert placed is not None
    sink, side = placed
    f.mount("mirror", side, sink.origin[0] if side < 2 else sink.origin[2], 1.15, check_below=False)
    f.random_mount("towel", (0.85, 0.95))
    f.against_wall("bathroom_cabinet")


def _office(f: RoomFurnisher) -> None:
    placed = f.against_wall("desk", required=True, tries=60)
    assert placed is not None
    desk, side = placed
    chair = KINDS["office_chair"].draw_size(f.rng)
    fx, fz = SIDE_FRONT[side]
    off = desk.hi[0, 2] + 0.1 + chair[1] / 2
    f.try_group([("office_chair", chair, round(desk.origin[0] + fx * off, 3), round(desk.origin[2] + fz * off, 3),
                  norm_yaw(SIDE_YAW[side] + math.pi))],
                clearance=0.1) or f.free_standing("office_chair", clearance=0.1, required=True)
    f.against_wall("bookshelf")
    f.against_wall("kitchen_cabinet")
    f.free_standing("plant", any_yaw=True, clearance=0.1)
    f.random_mount("picture", (1.2, 1.4))


def _hall(f: RoomFurnisher) -> None:
    f.against_wall("bench")
    f.against_wall("dresser")
    f.free_standing("plant", any_yaw=True, clearance=0.1)
    f.random_mount("picture", (1.2, 1.4))


PROGRAMMES = {"l": _living, "k": _kitchen, "b": _bedroom, "a": _bathroom, "o": _office, "d": _dining, "h": _hall}


def assign_room_types(plan: StoreyPlan, storeys: int) -> None:
    """Room codes (Matterport region labels): the largest is the living room, the smallest a bathroom..."""
    rooms = sorted(plan.rooms, key=lambda r: (-r.area, r.index))
    stair_rooms = [r for r in rooms if plan.keepout is not None and rect_overlap(plan.keepout, r.interior)]
    others = [r for r in rooms if r not in stair_rooms]
    if storeys == 1:
        order = ["l", "k", "b", "o", "b", "d"]
    elif plan.index == 0:
        order = ["l", "k", "d", "o", "h"]
    else:
        order = ["b", "b", "o", "b", "h"]
    bath = others[-1]
    bath.code = "a"
    rest = [r for r in rooms if r is not bath]
    if plan.index > 0 or len(rooms) >= 5:
        for r in stair_rooms:
            r.code = "h"
        rest = [r for r in rest if r not in stair_rooms]
    for r, code in zip(rest, order):
        r.code = code


def furnish_storey(rng: np.random.Generator, sink: ObjectSink, plan: StoreyPlan, t: float, stairs: Stairs | None,
                   storeys: int) -> None:
    """Furnish every room of a storey (raises :class:`Unfurnishable` if a required object does not fit)."""
    assign_room_types(plan, storeys)
    for room in plan.rooms:
        f = RoomFurnisher(rng, sink, plan, room, t, stairs)
        PROGRAMMES[room.code](f)
        f.ceiling_light()
