"""``somgen/SpotTheDifference-v0``: a Gymnasium environment over the agent simulator (docs/agents.md).

An episode file (+ data root) gives the episodes; ``reset(seed=...)`` picks one (or
``options={"episode_id": ...}``), ``step(action)`` moves the agent. Two action modes:

- ``global`` (the paper's global policy): ``MultiDiscrete([G, G])``, a long-term goal on the G x G
  global view; the planner and controller of the baselines (:class:`somgen.agent.policies.GoalPolicy`)
  walk towards it for ``goal_every`` (N = 25) low-level steps, fewer at the end of the budget;
- ``low``: ``Discrete(3)``, 0 forward 0.25 m, 1 left 10 deg, 2 right 10 deg.

Observations: ``(8, G, G)`` uint8 in the layout of the paper's global policy input: channels 0-3 are an
agent-centred, north-up crop of ``G * local_scale`` cells max-pooled to G x G, channels 4-7 the floor's
square box max-pooled to G x G, each with M0's occupancy, M_t's occupancy (``round(255 p)``), explored
cells (255) and the agent's position (255). The reward is ``beta1 * r_exp + beta2 * r_diff``
(:data:`REWARDS`): ``r_exp`` the coverage or anticipation reward in m^2, ``r_diff`` the difference reward in
cells, all counted with :mod:`somgen.evaluation.rewards` on the window a scan can change, so a step never
touches a full map. ``info`` holds the step's metrics.
"""
from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import defaults as D
from .agent.mapper import Mapper, Snapshot, expand_snapshots
from .agent.planner import aligned_roi
from .agent.policies import AgentState, GoalPolicy
from .agent.pose import POSE_MODES, Localiser
from .agent.run import (
    RangeObserver,
    DEFAULT_BUDGET,
    SNAPSHOT_EVERY,
    World,
    snap_start,
    world_from_soms,
)
from .agent.depth import SENSORS, DepthOptions, DepthSensor, depth_sensor, scene_mesh_path
from .agent.sim import Pose, Simulator, heading_from_quaternion, outside
from .episodes.record import SOM_PATH, VARIANT_PATH
from .errors import SomgenError
from .evaluation.rewards import anticipation_reward, coverage_reward, difference_reward

ENV_ID = "somgen/SpotTheDifference-v0"
ACTION_MODES = ("global", "low")
CHANNELS = ("m0", "m_t", "explored", "agent")


@dataclass(frozen=True)
class RewardSpec:
    """``beta1 * r_exp + beta2 * r_diff``; ``exploration`` is ``coverage`` or ``anticipation``."""

    exploration: str
    beta1: float
    beta2: float


#: The paper's rewards (section IV): betas {1, 1e-2} with coverage, {1, 1e-1} with anticipation.
REWARDS = {
    "cr": RewardSpec("coverage", 1.0, 0.0),
    "ar": RewardSpec("anticipation", 1.0, 0.0),
    "dr": RewardSpec("coverage", 0.0, 1.0),
    "cr+dr": RewardSpec("coverage", 1.0, 1e-2),
    "ar+dr": RewardSpec("anticipation", 1.0, 1e-1),
}


def reward_spec(reward: str | RewardSpec) -> RewardSpec:
    """A preset name of :data:`REWARDS` (any case) or a :class:`RewardSpec`."""
    if isinstance(reward, RewardSpec):
        return reward
    key = str(reward).lower()
    if key not in REWARDS:
        raise SomgenError(None, f"unknown reward {reward!r}", f"use one of {', '.join(REWARDS)}")
    return REWARDS[key]


def window(a: np.ndarray, r0: int, r1: int, c0: int, c1: int, fill=0) -> np.ndarray:
    """``a[r0:r1, c0:c1]`` with the cells off the grid set to ``fill`` (a view when inside the grid)."""
    h, w = a.shape[:2]
    if r0 >= 0 and c0 >= 0 and r1 <= h and c1 <= w:
        return a[r0:r1, c0:c1]
    out = np.full((r1 - r0, c1 - c0), fill, dtype=a.dtype)
    ir0, ir1, ic0, ic1 = max(r0, 0), min(r1, h), max(c0, 0), min(c1, w)
    if ir0 < ir1 and ic0 < ic1:
        out[ir0 - r0:ir1 - r0, ic0 - c0:ic1 - c0] = a[ir0:ir1, ic0:ic1]
    return out


def max_pool(a: np.ndarray, k: int) -> np.ndarray:
    """Block maximum (k x k blocks) of a uint8, bool or float32 array whose sides are multiples of ``k``: an
    OpenCV dilation anchored at the block's corner, sampled every ``k`` cells (5x faster than numpy's)."""
    if k == 1:
        return a
    src = a.view(np.uint8) if a.dtype == np.bool_ else a
    out = cv2.dilate(src, np.ones((k, k), np.uint8), anchor=(0, 0), borderType=cv2.BORDER_REPLICATE)[::k, ::k]
    return out.view(np.bool_) if a.dtype == np.bool_ else out


class _Floor:
    """What the environment keeps per (SOM, variant): the world, simulator, sensor, mapper and planning crops."""

    def __init__(self, world: World, obs_size: int, sensor_range: float, depth: DepthSensor | None = None) -> None:
        self.world = world
        grid = world.grid
        self.sim = Simulator(world.obstacles, world.explorable, grid, navigable=world.navigable)
        self.mapper = Mapper(world.initial)
        # the agents' sensor interface (observe, footprint, points, map_into): the 2-D range sensor or the depth camera
        self.sensor: RangeObserver | DepthSensor = depth if depth is not None else RangeObserver(world, sensor_range)
        self.m0_u8 = np.round(world.initial * 255).astype(np.uint8)
        both = world.explorable0 | world.explorable
        factor = GoalPolicy.factor
        pad = math.ceil(sensor_range / grid.resolution) + 2 * factor
        self.roi = aligned_roi(both, pad, factor)
        r0, r1, c0, c1 = self.roi
        self.explorable0 = world.explorable0[r0:r1, c0:c1]
        self.enterable0 = ~outside(self.explorable0)
        self.occupied0 = world.initial[r0:r1, c0:c1] > 0.5
        self.prior_weight = world.prior_weight[r0:r1, c0:c1]
        # the square box of the global view: the ROI's longer side rounded up to a multiple of obs_size
        side = math.ceil(max(r1 - r0, c1 - c0) / obs_size) * obs_size
        self.pool = side // obs_size
        self.box0 = ((r0 + r1) // 2 - side // 2, (c0 + c1) // 2 - side // 2)
        self.side = side
        self.m0_global = self.pooled(self.m0_u8)

    def pooled(self, full: np.ndarray, rows: tuple[int, int] | None = None,
               cols: tuple[int, int] | None = None) -> np.ndarray:
        """Global-view blocks ``rows x cols`` (block indices, default all) of a full-grid array, max-pooled."""
        k, (br, bc) = self.pool, self.box0
        i0, i1 = rows or (0, self.side // k)
        j0, j1 = cols or (0, self.side // k)
        return max_pool(window(full, br + i0 * k, br + i1 * k, bc + j0 * k, bc + j1 * k), k)


class SpotTheDifferenceEnv(gym.Env):
    """The *Spot the Difference* task as a Gymnasium environment (see the module docstring).

    Args:
        episodes: an episode file (``.json.gz``) or a list of episode dicts (then ``data_root`` is needed).
        data_root: the folder ``info.som_path`` is relative to (default: found as ``somgen agent`` does).
        reward: a preset of :data:`REWARDS` (``cr``, ``ar``, ``dr``, ``cr+dr``, ``ar+dr``) or a :class:`RewardSpec`.
        action_mode: ``global`` (goal every ``goal_every`` steps) or ``low`` (one action per step).
        obs_size: G, the side of every observation channel and of the global action grid (the paper: 240).
        local_scale: the local crop covers ``obs_size * local_scale`` cells, max-pooled by this factor.
        goal_every: N, low-level steps per global action.
        pose: ``oracle`` or ``noisy`` (see :mod:`somgen.agent.pose`).
        sensor_range: range sensor reach in metres (with ``sensor="depth"``: the depth projection's range).
        sensor: ``range`` (2-D rays in the ground-truth SOM, fast) or ``depth`` (a depth camera ray cast in the
            scene's mesh, :mod:`somgen.agent.depth`; the mesh is found as ``somgen agent --sensor depth`` finds it).
        scene_root: with ``sensor="depth"``: the folder episodes' ``scene_id`` is relative to.
        depth_noise, depth_sigma, image_size: with ``sensor="depth"``: the depth noise model (``none``,
            ``gaussian``, ``kinect``), its sigma and the image side, as ``somgen agent`` takes them (``image_size``
            None: the SOM's own camera, :data:`somgen.agent.depth.SOM_CAMERA`); the noise stream is drawn from
            the environment's seeded stream at every reset.
        max_steps: low-level steps per episode (default each episode's ``info.time_budget``).
        record: keep map snapshots every 50 steps for :meth:`prediction` (``somgen agent`` sets it).
        cache_floors: floors kept in memory at once.
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, episodes, data_root=None, reward: str | RewardSpec = "cr+dr", action_mode: str = "global",
                 obs_size: int = 64, local_scale: int = 4, goal_every: int = 25, pose: str = "oracle",
                 sensor_range: float = D.SENSOR_RANGE, max_steps: int | None = None, record: bool = False,
                 cache_floors: int = 2, sensor: str = "range", scene_root=None, depth_noise: str = D.DEPTH_NOISE,
                 depth_sigma: float | None = None, image_size: int | None = D.DEPTH_IMAGE_SIZE) -> None:
        from .episodes.io import read_episodes, resolve_data_root

        if action_mode not in ACTION_MODES:
            raise SomgenError(None, f"unknown action mode {action_mode!r}", f"use one of {', '.join(ACTION_MODES)}")
        if pose not in POSE_MODES:
            raise SomgenError(None, f"unknown pose mode {pose!r}", f"use one of {', '.join(POSE_MODES)}")
        if sensor not in SENSORS:
            raise SomgenError(None, f"unknown sensor {sensor!r}", f"use one of {', '.join(SENSORS)}")
        self.sensor_kind, self.scene_root = sensor, scene_root
        self.depth = DepthOptions(depth_noise, depth_sigma, image_size, sensor_range)
        if sensor == "depth":
            self.depth.settings()  # bad settings: one line
        if obs_size < 8 or local_scale < 1 or goal_every < 1 or not sensor_range > 0:
            raise SomgenError(None, f"bad settings obs_size={obs_size}, local_scale={local_scale}, "
                              f"goal_every={goal_every}, sensor_range={sensor_range}",
                              "use obs_size >= 8, local_scale >= 1, goal_every >= 1 and a positive range")
        if isinstance(episodes, (str, Path)):
            self.episodes = read_episodes(episodes)
            self.root = resolve_data_root(episodes, self.episodes, data_root)
        else:
            self.episodes = list(episodes)
            if data_root is None or not self.episodes:
                raise SomgenError(None, "episodes given as a list need a data_root and at least one episode",
                                  "pass data_root and episodes")
            self.root = Path(data_root)
        self.reward_spec = reward_spec(reward)
        self.action_mode, self.obs_size, self.local_scale = action_mode, int(obs_size), int(local_scale)
        self.goal_every, self.pose_mode = int(goal_every), pose
        self.max_steps, self.record, self.cache_floors = max_steps, bool(record), max(int(cache_floors), 1)
        g = self.obs_size
        self.observation_space = spaces.Box(0, 255, (2 * len(CHANNELS), g, g), np.uint8)
        self.action_space = spaces.MultiDiscrete([g, g]) if action_mode == "global" else spaces.Discrete(3)
        self._floors: OrderedDict[tuple[str, str], _Floor] = OrderedDict()
        self.floor: _Floor | None = None

    # ------------------------------------------------------------------ episodes
    def _load_floor(self, ep: dict) -> _Floor:
        from .som.io import read_som

        info = ep.get("info") or {}
        paths = (str(self.root / info.get(SOM_PATH, "")), str(self.root / info.get(VARIANT_PATH, "")))
        if paths in self._floors:
            self._floors.move_to_end(paths)
            return self._floors[paths]
        for p in paths:
            if not Path(p).is_file():
                raise SomgenError(p, f"file of episode {ep.get('episode_id')} not found",
                                  "pass `data_root` (the folder the episodes' SOMs came from)", ("data_root",))
        depth = None
        if self.sensor_kind == "depth":
            mesh = scene_mesh_path(str(ep.get("scene_id", "")), paths[0], self.scene_root)
            depth = depth_sensor(mesh, paths[0], self.depth)
        floor = _Floor(world_from_soms(read_som(paths[0]), read_som(paths[1]), paths[1]), self.obs_size,
                       self.depth.sensor_range, depth)
        self._floors[paths] = floor
        while len(self._floors) > self.cache_floors:
            self._floors.popitem(last=False)
        return floor

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode: ``options["episode_id"]`` or one drawn with the environment's seeded stream."""
        super().reset(seed=seed)
        wanted = (options or {}).get("episode_id")
        if wanted is not None:
            matches = [e for e in self.episodes if str(e.get("episode_id")) == str(wanted)]
            if not matches:
                raise SomgenError(None, f"no episode {wanted!r}", "pass an episode_id of the episode file")
            ep = matches[0]
        else:
            ep = self.episodes[int(self.np_random.integers(len(self.episodes)))]
        self.episode = ep
        floor = self._load_floor(ep)
        self.floor = floor
        floor.mapper.reset()
        grid = floor.world.grid
        x, _, z = (float(v) for v in ep["start_position"])
        sx, sz = snap_start(floor.sim, grid, x, z)
        policy_rng, noise_rng = (np.random.default_rng(int(s)) for s in self.np_random.integers(2 ** 63, size=2))
        if isinstance(floor.sensor, DepthSensor) and floor.sensor.settings.noise != "none":
            floor.sensor.rng = np.random.default_rng(int(self.np_random.integers(2 ** 63)))  # the depth noise's stream
        self.loc = Localiser(floor.sim, Pose(sx, sz, heading_from_quaternion(ep["start_rotation"])), self.pose_mode,
                             noise_rng)
        state = AgentState(grid, floor.roi, floor.mapper, self.loc, floor.explorable0, floor.enterable0,
                           floor.occupied0, floor.prior_weight, self.depth.sensor_range, floor.sim.radius)
        self.follower = GoalFollower(state, policy_rng)
        self.budget = int(self.max_steps or (ep.get("info") or {}).get("time_budget", DEFAULT_BUDGET))
        self.t, self.collided, self.collisions = 0, False, 0
        self.totals = {"r_exp": 0.0, "r_diff": 0.0, "reward": 0.0}
        self.m_t_global = floor.m0_global.copy()
        self.seen_global = np.zeros_like(floor.m0_global)
        self.poses: list[tuple[float, float, float]] = []
        self.estimates: list[tuple[float, float, float]] = []
        self.actions: list[int] = []
        self.hits: list[bool] = []
        self.snapshots: list[Snapshot] = []
        self._observe()
        return self._observation(), self._info(0.0, 0.0)

    # ------------------------------------------------------------------ stepping
    def _current(self) -> _Floor:
        """The floor of the running episode (set by :meth:`reset`)."""
        assert self.floor is not None, "call reset() first"
        return self.floor

    def _observe(self) -> tuple[float, float]:
        """Scan from the true pose, map with the estimate; returns ``(r_exp, r_diff)`` of the scan."""
        floor = self._current()
        grid, sensor, mapper = floor.world.grid, floor.sensor, floor.mapper
        scan = sensor.observe(self.loc.true)
        h, w = grid.shape
        r0, r1, c0, c1 = sensor.footprint(grid, self.loc.estimate)
        r0, r1, c0, c1 = max(r0, 0), min(r1, h), max(c0, 0), min(c1, w)
        before_occ = mapper.occupancy[r0:r1, c0:c1] > 0.5
        before_seen = mapper.seen[r0:r1, c0:c1].copy()
        sensor.map_into(mapper, scan, grid, self.loc.estimate)
        after_occ, after_seen = mapper.occupancy[r0:r1, c0:c1], mapper.seen[r0:r1, c0:c1]
        world, area = floor.world, grid.resolution ** 2
        gt, e = world.obstacles[r0:r1, c0:c1], world.explorable[r0:r1, c0:c1]
        if self.reward_spec.exploration == "anticipation":
            r_exp = anticipation_reward(before_occ, after_occ, before_seen, after_seen, gt, e, area)
        else:
            r_exp = coverage_reward(before_seen, after_seen, e, area)
        r_diff = float(difference_reward(before_occ, after_occ, gt, e)) if e.any() else 0.0
        self._update_global(r0, r1, c0, c1)
        self.poses.append(self.loc.true.as_tuple())
        self.estimates.append(self.loc.estimate.as_tuple())
        if self.record and (self.t % SNAPSHOT_EVERY == 0 or self.t == self.budget):
            self.snapshots.append(mapper.snapshot(self.t))
        return r_exp, r_diff

    def _update_global(self, r0: int, r1: int, c0: int, c1: int) -> None:
        """Re-pool the global-view blocks that the cells ``[r0:r1, c0:c1]`` fall in."""
        floor = self._current()
        k, (br, bc) = floor.pool, floor.box0
        g = self.obs_size
        i0, i1 = max((r0 - br) // k, 0), min((r1 - 1 - br) // k + 1, g)
        j0, j1 = max((c0 - bc) // k, 0), min((c1 - 1 - bc) // k + 1, g)
        if i0 >= i1 or j0 >= j1:
            return
        occ = floor.mapper.occupancy
        rows, cols = (i0, i1), (j0, j1)
        block = window(occ, br + i0 * k, br + i1 * k, bc + j0 * k, bc + j1 * k)
        self.m_t_global[i0:i1, j0:j1] = np.round(max_pool(block, k) * 255).astype(np.uint8)
        self.seen_global[i0:i1, j0:j1] = floor.pooled(floor.mapper.seen, rows, cols).view(np.uint8) * 255

    def _low_step(self, action: int) -> tuple[float, float]:
        self.collided = self.loc.step(int(action))
        self.collisions += int(self.collided)
        self.actions.append(int(action))
        self.hits.append(self.collided)
        self.t += 1
        return self._observe()

    def step(self, action):
        """One low-level action, or (``global``) walk towards the goal for up to ``goal_every`` steps."""
        r_exp = r_diff = 0.0
        if self.t >= self.budget:
            raise RuntimeError("the episode is over: call reset()")
        if self.action_mode == "low":
            r_exp, r_diff = self._low_step(int(action))
        else:
            self.follower.target = self._goal_cell(action)
            self.follower.goal = None
            for sub in range(min(self.goal_every, self.budget - self.t)):
                a = self.follower.act(sub, self.collided)  # sub 0 makes the follower take the new goal
                e, d = self._low_step(a)
                r_exp, r_diff = r_exp + e, r_diff + d
        spec = self.reward_spec
        reward = spec.beta1 * r_exp + spec.beta2 * r_diff
        for key, v in (("r_exp", r_exp), ("r_diff", r_diff), ("reward", reward)):
            self.totals[key] += v
        truncated = self.t >= self.budget
        return self._observation(), float(reward), False, truncated, self._info(r_exp, r_diff)

    def _goal_cell(self, action) -> tuple[float, float]:
        """World (x, z) of the centre of global-view cell ``action = (row, col)``."""
        i, j = (int(v) for v in np.asarray(action).reshape(-1)[:2])
        floor = self._current()
        k, (br, bc) = floor.pool, floor.box0
        x, z = floor.world.grid.cell_to_world(br + i * k + (k - 1) / 2.0, bc + j * k + (k - 1) / 2.0)
        return float(x), float(z)

    # ------------------------------------------------------------------ observations
    def _observation(self) -> np.ndarray:
        g, s = self.obs_size, self.local_scale
        floor = self._current()
        grid, est = floor.world.grid, self.loc.estimate
        r, c = (int(v) for v in grid.world_to_cell(est.x, est.z))
        half = g * s // 2
        r0, c0 = r - half, c - half
        r1, c1 = r0 + g * s, c0 + g * s
        shape = self.observation_space.shape
        assert shape is not None
        obs = np.zeros(shape, np.uint8)
        obs[0] = max_pool(window(floor.m0_u8, r0, r1, c0, c1), s)
        occ = window(floor.mapper.occupancy, r0, r1, c0, c1)
        obs[1] = np.round(max_pool(occ, s) * 255).astype(np.uint8)
        obs[2] = max_pool(window(floor.mapper.seen, r0, r1, c0, c1), s).view(np.uint8) * 255
        obs[3, half // s, half // s] = 255
        obs[4], obs[5], obs[6] = floor.m0_global, self.m_t_global, self.seen_global
        k, (br, bc) = floor.pool, floor.box0
        i, j = (r - br) // k, (c - bc) // k
        if 0 <= i < g and 0 <= j < g:
            obs[7, i, j] = 255
        return obs

    def _info(self, r_exp: float, r_diff: float) -> dict:
        return {"episode_id": str(self.episode.get("episode_id")), "t": self.t, "r_exp": r_exp, "r_diff": r_diff,
                "collisions": self.collisions, "pose": self.loc.true.as_tuple(),
                "return_exp": self.totals["r_exp"], "return_diff": self.totals["r_diff"]}

    # ------------------------------------------------------------------ outputs
    def prediction(self) -> dict:
        """The episode's prediction arrays (``somgen agent``'s format; snapshots only with ``record=True``)."""
        floor = self._current()
        mapper = floor.mapper
        pred = {"occupancy": mapper.occupancy.copy(), "seen": mapper.seen.copy()}
        if self.record:
            snaps = list(self.snapshots)
            if not snaps or snaps[-1].step != self.t:
                snaps.append(mapper.snapshot(self.t))
            steps, occ, seen = expand_snapshots(snaps, floor.world.initial)
            pred.update(steps=steps, occupancy_steps=occ, seen_steps=seen)
        return pred

    def trajectory(self) -> dict:
        """The episode's trajectory arrays (``somgen agent``'s format)."""
        return {"true_pose": np.array(self.poses, float).reshape(-1, 3),
                "estimated_pose": np.array(self.estimates, float).reshape(-1, 3),
                "actions": np.array(self.actions, np.int8), "collisions": np.array(self.hits, bool)}


class GoalFollower(GoalPolicy):
    """The baselines' planner and controller walking towards a goal given from outside (the global action):
    the reachable, traversable coarse cell nearest to ``target``."""

    target: tuple[float, float] | None = None

    def select_goal(self, cum):
        ok = np.isfinite(cum) & self.planner.traversable & ~self.visited  # visited: reached before, look nearby
        if self.target is None or not ok.any():
            return None, None
        if self._centres is None:
            self._centres = self.coarse.cell_centres()
        x, z = self._centres
        d = np.where(ok, np.hypot(x - self.target[0], z - self.target[1]), np.inf)
        goal = np.unravel_index(int(np.argmin(d)), d.shape)
        return (int(goal[0]), int(goal[1])), None


gym.register(ENV_ID, entry_point="somgen.env:SpotTheDifferenceEnv")
