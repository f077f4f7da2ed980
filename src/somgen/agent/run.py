"""``run_agent``: run a baseline policy on every episode of a split and write predictions + trajectories.

For each episode the real environment is the ground-truth SOM (``info.som_path``) and the agent's
starting map is the outdated variant (``info.manipulated_map_path``). Outputs, on the episode's SOM grid:

- ``OUT/<episode_id>.npz``: ``occupancy`` (H, W) float32, ``seen`` (H, W) bool, ``steps`` (K,),
  ``occupancy_steps`` and ``seen_steps`` (K, H, W) bool: snapshots every 50 steps, step 0 included;
- ``OUT/trajectories/<episode_id>.npz``: ``true_pose`` and ``estimated_pose`` (T + 1, 3) as
  ``(x, z, heading)``, ``actions`` (T,) int8 (0 forward, 1 left, 2 right), ``collisions`` (T,) bool, ``meta``
  (JSON text);
- ``OUT/run.json``: the settings, so that a re-run with other settings is refused rather than mixed in.

Files are written atomically and the prediction last, so an existing prediction marks a finished
episode; re-runs skip those. Each episode's random streams come from (seed, episode_id) alone.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import re
import zipfile
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path

import numpy as np
from scipy import ndimage

from .. import layout
from ..atomic import atomic_path, write_text_atomic
from ..errors import SomgenError
from ..stages import run_tasks
from ..grid import MapGrid
from ..som.io import grid_from_attrs, read_attrs, read_som
from .mapper import Mapper, expand_snapshots
from .planner import aligned_roi
from .policies import POLICIES, PRIOR_WEIGHTS, AgentState, GoalPolicy, make_policy
from .pose import POSE_MODES, ActuationNoise, Localiser
from .sensor import VOID, RangeSensor, low_obstacles, sensing_codes
from .sim import ACTION_NAMES, Pose, Simulator, heading_from_quaternion, outside

SNAPSHOT_EVERY = 50
DEFAULT_BUDGET = 1000
_SAFE_ID = re.compile(r"^[A-Za-z0-9._+-]+$")


@dataclass
class World:
    """The arrays an episode needs from its ground-truth SOM and its outdated variant."""

    grid: MapGrid
    obstacles: np.ndarray  # B(M*)
    explorable: np.ndarray  # E of M*
    codes: np.ndarray  # ray-casting codes of M* (sensor.sensing_codes)
    initial: np.ndarray  # occupancy of M0, float32
    explorable0: np.ndarray
    prior_weight: np.ndarray  # float32 weights of M0's changeable objects
    navigable: np.ndarray | None = None  # navigable floor of M*


def _content_box(*soms) -> tuple[slice, slice]:
    """Slices of the box holding every explorable cell of the SOMs (plus one cell). Cells never observed
    carry no class votes (DESIGN.md), so everything outside is empty floor nobody saw."""
    mask = np.zeros(soms[0].shape, bool)
    for som in soms:
        mask |= som.data[..., som.num_classes] > 0
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if rows.size == 0:
        return slice(0, 0), slice(0, 0)
    h, w = mask.shape
    return slice(max(rows[0] - 1, 0), min(rows[-1] + 2, h)), slice(max(cols[0] - 1, 0), min(cols[-1] + 2, w))


def world_from_soms(gt, m0, where: str | os.PathLike = "") -> World:
    """Extract a :class:`World` from a ground-truth SOM and its outdated variant (same grid).

    The per-cell work runs on the box of the explorable space only (a house fills a small part of a
    2001 x 2001 map); the full-grid arrays are empty outside it.
    """
    if gt.grid != m0.grid:
        raise SomgenError(where, f"the outdated map's grid {m0.grid} differs from the SOM's {gt.grid}",
                          "give a variant made from this SOM by 'somgen manipulate'")
    box = _content_box(gt, m0)
    r, c = box
    if r.stop == r.start:
        raise SomgenError(where, "the SOM and its outdated map have no explorable cell",
                          "rebuild the SOM with 'somgen build-som'")
    crop = gt.grid.crop(r.start, c.start, r.stop - r.start, c.stop - c.start)
    gt_c, m0_c = (replace(s, data=s.data[box], navigable=s.navigable[box], grid=crop, variant=None)
                  for s in (gt, m0))
    shape = gt.shape
    obstacles, explorable = np.zeros(shape, bool), np.zeros(shape, bool)
    codes = np.full(shape, VOID, np.uint8)
    initial, explorable0, weight = np.zeros(shape, np.float32), np.zeros(shape, bool), np.zeros(shape, np.float32)
    navigable = np.zeros(shape, bool)
    obstacles[box], explorable[box], navigable[box] = gt_c.obstacles(), gt_c.explorable, gt_c.navigable
    codes[box] = sensing_codes(obstacles[box], explorable[box], low_obstacles(gt_c))
    initial[box], explorable0[box] = m0_c.occupancy(), m0_c.explorable
    for c, action in enumerate(m0.preset.actions):
        w = PRIOR_WEIGHTS.get(action, 0.0)
        if w > 0:
            cells = m0_c.data[..., c] > 127
            weight[box][cells] = np.maximum(weight[box][cells], np.float32(w))
    return World(gt.grid, obstacles, explorable, codes, initial, explorable0, weight, navigable)


@lru_cache(maxsize=2)
def _load_world(som_path: str, variant_path: str) -> World:
    return world_from_soms(read_som(som_path), read_som(variant_path), variant_path)


def _snap_start(sim: Simulator, grid: MapGrid, x: float, z: float) -> tuple[float, float]:
    """The start itself if collision-free, else the nearest collision-free cell centre (starts sampled on
    navigable cells may lie within the agent radius of an obstacle)."""
    if sim.is_free(x, z):
        return x, z
    r, c = grid.world_to_cell(x, z)
    r, c = int(np.clip(r, 0, grid.shape[0] - 1)), int(np.clip(c, 0, grid.shape[1] - 1))
    pad = grid.cells_for_length(2.0)
    r0, c0 = max(r - pad, 0), max(c - pad, 0)
    win = sim.blocked[r0:r + pad + 1, c0:c + pad + 1]
    if win.all():
        raise SomgenError(None, f"episode start ({x:.2f}, {z:.2f}) is not within 2 m of any free place",
                          "regenerate the episodes on this SOM")
    _, (ir, ic) = ndimage.distance_transform_edt(win, return_indices=True)
    fr, fc = ir[r - r0, c - c0] + r0, ic[r - r0, c - c0] + c0
    sx, sz = grid.cell_to_world(fr, fc)
    return float(sx), float(sz)


def run_episode(world: World, start: Pose, policy: str, pose: str = "oracle", steps: int = DEFAULT_BUDGET,
                seed: int | np.random.SeedSequence = 0, sensor_range: float = 2.5,
                snapshot_every: int = SNAPSHOT_EVERY, noise: ActuationNoise | None = None) -> tuple[dict, dict]:
    """Run one episode; returns ``(prediction arrays, trajectory arrays)`` (see the module docstring).

    ``seed`` (an int or a SeedSequence) gives two independent streams: the policy's and the actuation noise's.
    """
    seq = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(int(seed))
    policy_rng, noise_rng = (np.random.default_rng(s) for s in seq.spawn(2))
    grid = world.grid
    sim = Simulator(world.obstacles, world.explorable, grid, navigable=world.navigable)
    sx, sz = _snap_start(sim, grid, start.x, start.z)
    start = Pose(sx, sz, start.heading)
    sensor = RangeSensor(grid.resolution, sensor_range)
    loc = Localiser(sim, start, pose, noise_rng, noise)
    mapper = Mapper(world.initial)
    factor = GoalPolicy.factor  # the planner's coarse cell: the ROI must be a multiple of it
    srow, scol = grid.world_to_cell(sx, sz)
    pad = int(math.ceil(sensor_range / grid.resolution)) + 2 * factor
    roi = aligned_roi(world.explorable0 | world.explorable, pad, factor, (int(srow), int(scol)))
    r0, r1, c0, c1 = roi
    enterable0 = ~outside(world.explorable0[r0:r1, c0:c1])
    state = AgentState(grid, roi, mapper, loc, world.explorable0[r0:r1, c0:c1], enterable0,
                       world.initial[r0:r1, c0:c1] > 0.5, world.prior_weight[r0:r1, c0:c1], sensor_range, sim.radius)
    agent = make_policy(policy, state, policy_rng)

    true_pose = np.zeros((steps + 1, 3))
    est_pose = np.zeros((steps + 1, 3))
    actions = np.zeros(steps, np.int8)
    collisions = np.zeros(steps, bool)
    snapshots = []
    collided = False
    for t in range(steps + 1):
        scan = sensor.cast(world.codes, grid, loc.true)
        mapper.update(*sensor.project(scan, grid, loc.estimate), box=sensor.footprint(grid, loc.estimate))
        true_pose[t] = loc.true.as_tuple()
        est_pose[t] = loc.estimate.as_tuple()
        if t % snapshot_every == 0 or t == steps:
            snapshots.append(mapper.snapshot(t))
        if t == steps:
            break
        action = agent.act(t, collided)
        collided = loc.step(action)
        actions[t], collisions[t] = action, collided
    step_ids, occ_steps, seen_steps = expand_snapshots(snapshots, world.initial)
    prediction = {"occupancy": mapper.occupancy, "seen": mapper.seen, "steps": step_ids,
                  "occupancy_steps": occ_steps, "seen_steps": seen_steps}
    trajectory = {"true_pose": true_pose, "estimated_pose": est_pose, "actions": actions, "collisions": collisions}
    return prediction, trajectory


def episode_seed(seed: int, episode_id: str) -> np.random.SeedSequence:
    """The episode's seed sequence, from (seed, episode_id) alone."""
    digest = int.from_bytes(hashlib.sha256(str(episode_id).encode("utf-8")).digest()[:8], "little")
    return np.random.SeedSequence([int(seed), digest])


def _save_npz(path: Path, arrays: dict) -> None:
    """A compressed ``.npz`` (what ``np.savez_compressed`` writes, at deflate level 1: the snapshot stacks
    of a 2001 x 2001 map are ~170 MB of booleans and level 1 packs them 3x faster, to nearly the same size),
    written atomically."""
    with atomic_path(path, suffix=".npz.tmp") as tmp:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as zf:
            for name, array in arrays.items():
                with zf.open(f"{name}.npy", "w", force_zip64=True) as f:
                    np.lib.format.write_array(f, np.asanyarray(array), allow_pickle=False)


def _episode_start(ep: dict) -> Pose:
    x, _, z = (float(v) for v in ep["start_position"])
    return Pose(x, z, heading_from_quaternion(ep["start_rotation"]))


def _run_one(task: dict) -> str:
    """Worker: run and write one episode (top-level so that processes can pickle it)."""
    ep, out = task["episode"], Path(task["out"])
    world = _load_world(task["som_path"], task["variant_path"])
    prediction, trajectory = run_episode(world, _episode_start(ep), task["policy"], task["pose"], task["steps"],
                                         episode_seed(task["seed"], ep["episode_id"]), task["sensor_range"])
    meta = {"episode_id": ep["episode_id"], "scene_id": ep.get("scene_id"), "policy": task["policy"],
            "pose": task["pose"], "seed": task["seed"], "steps": task["steps"], "actions": list(ACTION_NAMES),
            "som_path": ep["info"]["som_path"], "manipulated_map_path": ep["info"]["manipulated_map_path"]}
    trajectory["meta"] = np.array(json.dumps(meta, sort_keys=True))
    _save_npz(layout.trajectory_path(out, ep["episode_id"]), trajectory)
    _save_npz(layout.prediction_path(out, ep["episode_id"]), prediction)
    return ep["episode_id"]


@lru_cache(maxsize=256)
def _check_pair(som_path: str, variant_path: str) -> None:
    """The outdated map must be a SOM file on the same grid as the ground truth (attributes only)."""
    a, b = read_attrs(som_path), read_attrs(variant_path)
    if grid_from_attrs(a) != grid_from_attrs(b):  # the same test as world_from_soms
        raise SomgenError(variant_path, f"grid {b['shape'][:2]} at {list(b['origin_xz'])} differs from its SOM's "
                          f"{a['shape'][:2]} at {list(a['origin_xz'])}", "give a variant made from this SOM by 'somgen manipulate'")


def _check_episode(ep: dict, root: Path, source) -> None:
    """One-line errors for an episode ``run_agent`` could not run: bad id, missing files, bad start or budget."""
    eid = ep.get("episode_id")
    if not isinstance(eid, str) or not _SAFE_ID.match(eid):
        raise SomgenError(source, f"episode id {eid!r} is not a plain string usable as a file name",
                          "write episodes with 'somgen episodes'")
    info = ep.get("info")
    if not isinstance(info, dict):
        raise SomgenError(source, f"episode {eid} has no info", "write episodes with 'somgen episodes'")
    for key in ("som_path", "manipulated_map_path"):
        if not info.get(key):
            raise SomgenError(source, f"episode {eid} has no info.{key}", "write episodes with 'somgen episodes'")
        if not (root / info[key]).is_file():
            raise SomgenError(root / info[key], f"file of episode {eid} (info.{key}) not found",
                              "pass --data-root (the folder given to 'somgen episodes --soms')")
    _check_pair(str(root / info["som_path"]), str(root / info["manipulated_map_path"]))
    for key, n in (("start_position", 3), ("start_rotation", 4)):
        value = ep.get(key)
        if not (isinstance(value, list) and len(value) == n and all(_is_number(v) for v in value)):
            raise SomgenError(source, f"episode {eid} has no valid {key}", "write episodes with 'somgen episodes'")
    budget = info.get("time_budget", DEFAULT_BUDGET)
    if not (_is_number(budget) and budget >= 1):
        raise SomgenError(source, f"episode {eid} has info.time_budget {budget!r}, not a positive number of steps",
                          "write episodes with 'somgen episodes --time-budget'")


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def run_agent(episodes, policy: str, out_dir, pose: str = "oracle", steps: int | None = None, seed: int = 0,
              data_root=None, jobs: int = 1, sensor_range: float = 2.5, overwrite: bool = False,
              progress: bool = True, keep_going: bool = False, executor=None) -> Path:
    """Run ``policy`` on every episode and write predictions to ``out_dir``; returns ``out_dir``.

    Args:
        episodes: an episode file (``.json.gz``) or a list of episode dicts (then ``data_root`` is required).
        policy: one of ``random``, ``frontier``, ``prior``, ``frontier+prior``.
        pose: ``oracle`` or ``noisy`` (see :mod:`somgen.agent.pose`).
        steps: steps per episode; default each episode's ``info.time_budget`` (1000).
        seed: base seed; each episode's streams come from (seed, episode_id).
        jobs: worker processes over episodes (results do not depend on it).
        sensor_range: range sensor reach in metres.
        overwrite: recompute finished episodes (and accept other settings in ``out_dir``).
        keep_going: run the other episodes when one fails, then raise :class:`somgen.stages.TasksFailed`.
        executor: any concurrent.futures.Executor to run the episodes on instead of ``jobs`` local processes.
    """
    from ..episodes.io import read_episodes, resolve_data_root

    if policy not in POLICIES:
        raise SomgenError(None, f"unknown policy {policy!r}", f"use one of {', '.join(POLICIES)}")
    if pose not in POSE_MODES:
        raise SomgenError(None, f"unknown pose mode {pose!r}", f"use one of {', '.join(POSE_MODES)}")
    if steps is not None and steps < 1:
        raise SomgenError(None, f"steps must be positive, got {steps}", "pass --steps 1 or more")
    if not sensor_range > 0:
        raise SomgenError(None, f"sensor range must be positive, got {sensor_range}", "pass a range in metres")
    if isinstance(episodes, (str, os.PathLike)):
        source = Path(episodes)
        eps = read_episodes(source)
        root = resolve_data_root(source, eps, data_root)
    else:
        source, eps = "<episodes>", list(episodes)
        if data_root is None:
            raise SomgenError(None, "episodes given as a list need a data_root", "pass data_root")
        root = Path(data_root)
        if not eps:
            raise SomgenError(None, "no episodes given", "pass at least one episode")
    for ep in eps:
        _check_episode(ep, root, source)
    ids = [ep["episode_id"] for ep in eps]
    if len(set(ids)) != len(ids):
        raise SomgenError(source, "episode ids are not unique", "write episodes with 'somgen episodes'")

    out = Path(out_dir)
    settings = {"policy": policy, "pose": pose, "steps": steps, "seed": int(seed), "sensor_range": float(sensor_range),
                "noise": ActuationNoise().to_dict() if pose == "noisy" else None}
    run_file = layout.run_settings_path(out)
    if run_file.is_file() and not overwrite:
        try:
            previous = json.loads(run_file.read_text())
        except (OSError, json.JSONDecodeError):
            previous = None
        if previous != settings:
            if isinstance(previous, dict):
                diff = ", ".join(f"{k}={previous.get(k)!r} (now {settings[k]!r})" for k in settings
                                 if previous.get(k) != settings[k])
            else:
                diff = "an unreadable run.json"
            raise SomgenError(out, f"holds predictions made with other settings: {diff}",
                              "use another --out folder or pass --overwrite")
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(run_file, json.dumps(settings, sort_keys=True, indent=1) + "\n")

    tasks = []
    for ep in eps:
        if not overwrite and layout.prediction_path(out, ep["episode_id"]).is_file() \
                and layout.trajectory_path(out, ep["episode_id"]).is_file():
            continue
        budget = steps if steps is not None else int(ep["info"].get("time_budget", DEFAULT_BUDGET))
        tasks.append({"episode": ep, "out": str(out), "som_path": str(root / ep["info"]["som_path"]),
                      "variant_path": str(root / ep["info"]["manipulated_map_path"]), "policy": policy,
                      "pose": pose, "steps": budget, "seed": int(seed), "sensor_range": float(sensor_range)})
    run_tasks(_run_one, tasks, jobs=jobs, executor=executor, desc=f"agent {policy}", unit="episode",
              progress=progress, keep_going=keep_going, labels=[f"episode {t['episode']['episode_id']}" for t in tasks])
    return out
