"""Baseline policies: ``random``, ``frontier`` (coverage), ``prior`` (difference-driven), ``frontier+prior``.

All but ``random`` are hierarchical like the paper's agents (section III-C): a *global goal* is chosen
every 25 steps (or when the last one is reached or becomes unreachable) on the agent's own map, a
planner (:mod:`somgen.agent.planner`) finds a path to it, and a local controller turns towards the
farthest path point in straight free sight within 1.2 m (at least the first one 0.35 m ahead) when it is
more than 10 degrees off, or steps forward. On arrival the agent turns to face what it came to see,
and the goal's surroundings (0.5 m) are not chosen again. A collision marks the cell ahead as blocked
for planning and forces a replan; three in a row trigger a few random turns. With no goal or no path the
agent turns in place; after a full turn it wanders a few random steps and plans again.

- ``frontier``: the nearest reachable frontier (Yamauchi's classic exploration; "nearest" by travel
  cost, see below): a coarse cell holding
  at least two known-free cells next to *stale* cells (cells the agent has not seen yet that the outdated
  map calls free: the unseen inside of walls and furniture is invisible to a range sensor and would make
  endless frontiers).
- ``prior``: uses the outdated map M0. Its targets are the outlines of the objects of M0 whose class
  may change (channels of the preset's ``removal``, ``displacement`` and ``overlap_removal`` classes above
  0.5; weights 1, 1, 0.5). An object counts as checked once a quarter of its outline has been observed
  (seen as still there or as free floor). The goal maximises ``gain / (travel cost + 1)``, where gain is the
  weight of unchecked outline within 1.5 m (0.6 x range if smaller) and the travel cost is the path
  length plus 0.25 m per 10-degree turn needed to face the goal. When every object is checked it falls
  back to ``frontier``: displaced objects can have gone to any free place.
- ``frontier+prior``: the same utility with frontier cells added to the gain.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage

from .. import defaults as D
from ..grid import MapGrid
from .mapper import Mapper
from .planner import Planner
from .pose import Localiser
from .sim import FORWARD, LEFT, RIGHT, disk_kernel, wrap_angle

POLICIES = ("random", "frontier", "prior", "frontier+prior")
GOAL_EVERY = 25
#: weights of the prior's targets by class action
PRIOR_WEIGHTS = {"removal": 1.0, "displacement": 1.0, "overlap_removal": 0.5}
_SEGMENT_SAMPLES = np.linspace(0.0, 1.0, 10)[None, :]  # where the controller checks a straight segment


@dataclass
class AgentState:
    """What a policy may use: the agent's map and pose estimate, and the outdated map M0 (cropped to ``roi``)."""

    grid: MapGrid
    roi: tuple[int, int, int, int]
    mapper: Mapper
    loc: Localiser
    explorable0: np.ndarray  # ROI bool: M0's explorable space
    enterable0: np.ndarray  # ROI bool: not outside M0's explorable space (sim.outside): where the agent may plan
    occupied0: np.ndarray  # ROI bool: B(M0)
    prior_weight: np.ndarray  # ROI float32: weight of M0's changeable objects, 0 elsewhere
    sensor_range: float = D.SENSOR_RANGE
    radius: float = 0.1

    def crop(self, a: np.ndarray) -> np.ndarray:
        """The ``roi`` part of a full-grid array (a view)."""
        r0, r1, c0, c1 = self.roi
        return a[r0:r1, c0:c1]


class Policy:
    """Chooses one action per step from the agent's state and whether the last action collided."""

    def __init__(self, state: AgentState, rng: np.random.Generator) -> None:
        self.state = state
        self.rng = rng
        self.queue: list[int] = []

    def act(self, t: int, collided: bool) -> int:
        """The action (``FORWARD``, ``LEFT`` or ``RIGHT``) for step ``t``."""
        raise NotImplementedError

    def _turns(self, k: int | np.integer, direction: int | None = None) -> list[int]:
        d = direction if direction is not None else (LEFT if self.rng.random() < 0.5 else RIGHT)
        return [d] * int(k)


class RandomPolicy(Policy):
    """Walks forward; after a collision turns 3-18 times in a random direction; now and then (5%) turns once."""

    def act(self, t: int, collided: bool) -> int:
        if collided:
            self.queue = self._turns(self.rng.integers(3, 19))
        if self.queue:
            return self.queue.pop()
        if self.rng.random() < 0.05:
            return self._turns(1)[0]
        return FORWARD


class GoalPolicy(Policy):
    """Global goal every 25 steps, coarse-grid planning, waypoint following (subclasses pick the goal)."""

    factor = 4
    lookahead = 0.35
    max_lookahead = 1.2
    reach = 0.3
    turn_threshold = math.radians(10.0)

    def __init__(self, state: AgentState, rng: np.random.Generator) -> None:
        super().__init__(state, rng)
        self.planner = Planner(state.grid, state.roi, self.factor, state.radius)
        self.coarse = self.planner.coarse
        self.bump: np.ndarray = np.zeros(state.explorable0.shape, dtype=bool)
        self.visited = np.zeros(self.coarse.shape, dtype=bool)
        self.goal: tuple[int, int] | None = None
        self.look: tuple[float, float] | None = None
        self.path = np.zeros((0, 2))
        self.path_i = 0
        self.need_plan = True
        self.stuck = 0  # collisions since the last successful forward step
        self.last: int | None = None
        self.lost = 0  # steps without a goal or a path
        self.repeat = 0
        self.view = min(1.5, 0.6 * state.sensor_range)
        self._view_kernel = disk_kernel(self.view / self.coarse.resolution).astype(np.float32)
        self._visit_kernel = disk_kernel(0.5 / self.coarse.resolution)
        self._centres: tuple[np.ndarray, np.ndarray] | None = None

    # ------------------------------------------------------------------ maps
    def seen_roi(self) -> np.ndarray:
        """ROI bool: cells the agent has observed."""
        return self.state.crop(self.state.mapper.seen)

    def occupied_roi(self) -> np.ndarray:
        """ROI bool: ``B`` of the agent's current map."""
        return self.state.crop(self.state.mapper.occupancy) > 0.5

    def frontier(self) -> tuple[np.ndarray, np.ndarray]:
        """Fine ROI frontier cells and stale cells (unseen cells that M0 calls free)."""
        seen = self.seen_roi()
        stale = ~seen & self.state.explorable0 & ~self.state.occupied0
        known_free = seen & ~self.occupied_roi()
        near = cv2.dilate(stale.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
        return known_free & near, stale

    def gain(self, fine: np.ndarray) -> np.ndarray:
        """Sum of ``fine`` within the view radius of every coarse cell."""
        return cv2.filter2D(self.planner.pool(fine, "sum").astype(np.float32), -1, self._view_kernel,
                            borderType=cv2.BORDER_CONSTANT)

    def candidates(self, cum: np.ndarray) -> np.ndarray:
        """Coarse cells that may be a goal: reachable, traversable and not visited before."""
        return np.isfinite(cum) & ~self.visited & self.planner.traversable

    def travel_cost(self, cum: np.ndarray) -> np.ndarray:
        """Metres of path plus the initial turn towards each coarse cell, counted as the distance a
        forward step covers per 10-degree turn: the steps a goal really costs."""
        est = self.state.loc.estimate
        if self._centres is None:
            self._centres = self.coarse.cell_centres()
        x, z = self._centres
        bearing = np.arctan2(-(x - est.x), -(z - est.z)) - est.heading
        turn = np.abs(np.arctan2(np.sin(bearing), np.cos(bearing)))
        sim = self.state.loc.sim
        return cum + turn / sim.turn * sim.forward_step

    def nearest_frontier(self, cum: np.ndarray):
        """The frontier goal of least travel cost and the centroid of its stale cells (to face on arrival);
        ``(None, None)`` when no frontier is reachable."""
        frontier, stale = self.frontier()
        cand = self.candidates(cum) & (self.planner.pool(frontier, "sum") >= 2)
        if not cand.any():
            return None, None
        goal = np.unravel_index(int(np.argmin(np.where(cand, self.travel_cost(cum), np.inf))), cum.shape)
        return goal, self._centroid(stale, goal)

    def select_goal(self, cum: np.ndarray):
        """``(coarse goal, world look-at point or None)``; ``(None, None)`` when nothing is left to do."""
        raise NotImplementedError

    def _centroid(self, weights: np.ndarray, goal) -> tuple[float, float] | None:
        """World centroid of ``weights`` (fine ROI) within the view radius box of a coarse ``goal``."""
        f = self.factor
        r = int(math.ceil(self.view / self.state.grid.resolution))
        cr, cc = goal[0] * f + f // 2, goal[1] * f + f // 2
        r0, c0 = max(cr - r, 0), max(cc - r, 0)
        win = np.asarray(weights[r0:cr + r + 1, c0:cc + r + 1], dtype=np.float64)
        total = win.sum()
        if total <= 0:
            return None
        rows, cols = np.indices(win.shape)
        x, z = self.planner.fine.cell_to_world((rows * win).sum() / total + r0, (cols * win).sum() / total + c0)
        return float(x), float(z)

    # ------------------------------------------------------------------ control
    def act(self, t: int, collided: bool) -> int:
        action = self._act(t, collided)
        self.last = action
        return action

    def _act(self, t: int, collided: bool) -> int:
        est = self.state.loc.estimate
        if not collided and self.last == FORWARD:
            self.stuck = 0
        if collided:
            self._mark_bump()
            self.need_plan = True
            self.stuck += 1
            if self.stuck >= 3:
                self.stuck = 0
                self.queue = [FORWARD] + self._turns(self.rng.integers(4, 13))
        if self.queue:
            return self.queue.pop()
        if self.goal is not None:
            gx, gz = self.coarse.cell_to_world(*self.goal)
            if math.hypot(float(gx) - est.x, float(gz) - est.z) < self.reach:
                self._arrive()
                if self.queue:
                    return self.queue.pop()
        new_goal = self.goal is None or t % GOAL_EVERY == 0
        if new_goal or self.need_plan:
            self._plan(new_goal)
        if len(self.path) == 0:
            return self._lost()
        self.lost = 0
        return self._follow()

    def _lost(self) -> int:
        """No goal or no path: look around (one turn); after a full turn in place, wander a few random
        steps: the planner's inflated map may have closed the gap the agent came through."""
        self.lost += 1
        if self.lost > 36:
            self.lost = 0
            self.need_plan = True
            self.queue = [FORWARD] * int(self.rng.integers(2, 7)) + self._turns(self.rng.integers(0, 18))
            return self.queue.pop()
        return self._turns(1, LEFT)[0]

    def _plan(self, new_goal: bool) -> None:
        s = self.state
        est = s.loc.estimate
        allowed = s.enterable0 | self.seen_roi()
        cum = self.planner.plan_from(est.x, est.z, self.occupied_roi() | self.bump, allowed)
        if not new_goal and self.goal is not None and not np.isfinite(cum[self.goal]):
            new_goal = True
        if new_goal:
            goal, look = self.select_goal(cum)
            self.repeat = self.repeat + 1 if goal is not None and goal == self.goal else 0
            if goal is not None and self.repeat >= 4:
                self._block_goal(goal)
                goal, look = self.select_goal(cum)
                self.repeat = 0
            self.goal, self.look = goal, look
        self.path = self.planner.path_to(self.goal) if self.goal is not None else np.zeros((0, 2))
        self.path_i = 0
        self.need_plan = False

    def _follow(self) -> int:
        """Head for the farthest path point within ``max_lookahead`` in straight free sight (at least the
        first one ``lookahead`` away), which smooths the coarse grid path's zig-zags."""
        est = self.state.loc.estimate
        d = np.hypot(self.path[:, 0] - est.x, self.path[:, 1] - est.z)
        ahead = np.flatnonzero(d[self.path_i:] > self.lookahead)
        self.path_i = self.path_i + int(ahead[0]) if ahead.size else len(self.path) - 1
        beyond = np.flatnonzero(d[self.path_i:] > self.max_lookahead)
        near = self.path_i + np.arange(beyond[0] if beyond.size else len(d) - self.path_i)  # the run right after path_i
        target = self.path_i
        if len(near) > 1:
            free = self._line_free(est.x, est.z, self.path[near])
            if free.any():
                target = int(near[np.flatnonzero(free)[-1]])
        tx, tz = self.path[target]
        return self._face(float(tx), float(tz))

    def _line_free(self, x: float, z: float, points: np.ndarray) -> np.ndarray:
        """Whether the straight segments from (x, z) to each point cross only traversable coarse cells (the
        agent's own cell counts as traversable)."""
        t = _SEGMENT_SAMPLES
        xs = x + t * (points[:, :1] - x)
        zs = z + t * (points[:, 1:2] - z)
        r, c = self.coarse.world_to_cell(xs, zs)
        h, w = self.coarse.shape
        np.minimum(np.maximum(r, 0, out=r), h - 1, out=r)  # = np.clip, without its per-call cost
        np.minimum(np.maximum(c, 0, out=c), w - 1, out=c)
        sr, sc = self.planner.coarse_cell(x, z)
        return (self.planner.traversable[r, c] | ((r == sr) & (c == sc))).all(axis=1)

    def _face(self, tx: float, tz: float) -> int:
        """Turn towards (tx, tz) if it is more than the threshold off the heading, else step forward."""
        est = self.state.loc.estimate
        err = wrap_angle(math.atan2(-(tx - est.x), -(tz - est.z)) - est.heading)
        if err > self.turn_threshold:
            return LEFT
        if err < -self.turn_threshold:
            return RIGHT
        return FORWARD

    def _arrive(self) -> None:
        """At the goal: queue the turns that face the look-at point and never pick this place again."""
        self._block_goal(self.goal)
        if self.look is not None:
            est = self.state.loc.estimate
            err = wrap_angle(math.atan2(-(self.look[0] - est.x), -(self.look[1] - est.z)) - est.heading)
            k = int(round(abs(err) / self.state.loc.sim.turn))
            self.queue = self._turns(k, LEFT if err > 0 else RIGHT)
        self.goal, self.look, self.path = None, None, np.zeros((0, 2))

    def _block_goal(self, goal) -> None:
        mark = np.zeros(self.coarse.shape, np.uint8)
        mark[goal] = 1
        self.visited |= cv2.dilate(mark, self._visit_kernel).astype(bool)

    def _mark_bump(self) -> None:
        """Block the fine cells just ahead of the estimated pose (what the bump sensor felt)."""
        est = self.state.loc.estimate
        fx, fz = est.forward_vector()
        reach = self.state.radius + self.state.grid.resolution
        r, c = (int(v) for v in self.planner.fine.world_to_cell(est.x + reach * fx, est.z + reach * fz))
        h, w = self.bump.shape
        if not (0 <= r < h and 0 <= c < w):
            return
        self.bump[max(r - 1, 0):r + 2, max(c - 1, 0):c + 2] = True


class FrontierPolicy(GoalPolicy):
    """Nearest reachable frontier: the coverage baseline."""

    def select_goal(self, cum):
        """The nearest reachable frontier."""
        return self.nearest_frontier(cum)


class PriorPolicy(GoalPolicy):
    """Visit the changeable objects of the outdated map first, then explore frontiers."""

    use_frontier_gain = False

    def __init__(self, state: AgentState, rng: np.random.Generator) -> None:
        super().__init__(state, rng)
        mask = state.prior_weight > 0
        labels, n = ndimage.label(mask, structure=np.ones((3, 3)))
        outline = mask & ~ndimage.binary_erosion(mask, structure=np.ones((3, 3)), border_value=0)
        #: flat ROI index, object label and weight of every outline cell
        self.outline_idx = np.flatnonzero(outline)
        self.outline_label = labels.reshape(-1)[self.outline_idx]
        self.outline_weight = state.prior_weight.reshape(-1)[self.outline_idx].astype(np.float32)
        self.outline_total = np.bincount(self.outline_label, minlength=n + 1)
        self.outline_rc = np.column_stack(np.unravel_index(self.outline_idx, mask.shape))
        #: objects visited once: no longer targets, even if part of their outline stayed hidden
        self.visited_object = np.zeros(n + 1, dtype=bool)

    def targets(self) -> np.ndarray:
        """Fine ROI weights of the unseen outline cells of unchecked objects."""
        seen = self.seen_roi().reshape(-1)[self.outline_idx]
        seen_count = np.bincount(self.outline_label[seen], minlength=len(self.outline_total))
        checked = (seen_count >= 0.25 * self.outline_total) | self.visited_object
        keep = ~seen & ~checked[self.outline_label]
        out = np.zeros(self.state.prior_weight.shape, np.float32)
        out.reshape(-1)[self.outline_idx[keep]] = self.outline_weight[keep]
        return out

    def select_goal(self, cum):
        targets = self.targets()
        gain = self.gain(targets)
        weights = targets
        if self.use_frontier_gain:
            frontier, stale = self.frontier()
            gain = gain + self.gain(frontier.astype(np.float32))
            weights = targets + stale
        cand = self.candidates(cum) & (gain > 1e-6)
        if not cand.any():
            return self.nearest_frontier(cum)
        cost = self.travel_cost(np.where(np.isfinite(cum), cum, 0.0))
        utility = np.where(cand, gain / (cost + 1.0), -1.0)
        goal = np.unravel_index(int(np.argmax(utility)), cum.shape)
        return goal, self._centroid(weights, goal)

    def _arrive(self) -> None:
        """At a goal, the objects whose outline lies within view of it count as visited: an outline
        hidden behind other furniture would otherwise pull the agent back again and again."""
        assert self.goal is not None  # (called on arriving at it)
        f = self.factor
        centre = np.array([self.goal[0] * f + f // 2, self.goal[1] * f + f // 2])
        near = np.hypot(*(self.outline_rc - centre).T) * self.state.grid.resolution <= self.view
        self.visited_object[self.outline_label[near]] = True
        super()._arrive()


class FrontierPriorPolicy(PriorPolicy):
    """Prior targets and frontiers in one utility."""

    use_frontier_gain = True


def make_policy(name: str, state: AgentState, rng: np.random.Generator) -> Policy:
    """The policy called ``name`` (one of :data:`POLICIES`)."""
    classes = {"random": RandomPolicy, "frontier": FrontierPolicy, "prior": PriorPolicy,
               "frontier+prior": FrontierPriorPolicy}
    if name not in classes:
        raise ValueError(f"unknown policy {name!r}; expected one of {', '.join(POLICIES)}")
    return classes[name](state, rng)
