"""``run_agent``: run a baseline policy on every episode of a split and write predictions + trajectories.

For each episode the real environment is the ground-truth SOM (``info.som_path``) and the agent's
starting map is the outdated variant (``info.manipulated_map_path``). Outputs, on the episode's SOM grid:

- ``OUT/<episode_id>.npz``: ``occupancy_bits`` (``B`` of the agent's final map) and ``seen_bits`` (H, W),
  ``steps`` (K,), ``occupancy_steps_bits`` and ``seen_steps_bits``: the (K, H, W) snapshots every 50 steps
  (step 0 included), all bit-packed along rows, and ``grid_shape`` (H, W)
  (:func:`somgen.evaluation.predictions.pack_prediction`; read them with ``read_prediction``);
- ``OUT/trajectories/<episode_id>.npz``: ``true_pose`` and ``estimated_pose`` (T + 1, 3) as
  ``(x, z, heading)``, ``actions`` (T,) int8 (0 forward, 1 left, 2 right), ``collisions`` (T,) bool, ``meta``
  (JSON text);
- ``OUT/run.json``: the settings and a hash of the episodes and maps, so that a re-run with other settings or
  inputs is refused rather than mixed in.

Files are written atomically and the prediction last, so an existing prediction marks a finished
episode; re-runs skip those. Each episode's random streams come from (seed, episode_id) alone.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import zipfile
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
from scipy import ndimage

from .. import defaults as D
from .. import layout
from ..atomic import atomic_path, write_text_atomic
from ..episodes.record import DEFAULT_TIME_BUDGET, SOM_PATH, VARIANT_PATH, Episode
from ..errors import SomgenError
from ..fingerprint import file_sha256
from ..stages import run_tasks
from ..evaluation.predictions import pack_prediction

from ..grid import MapGrid
from ..locks import clean_orphans, output_lock
from ..som.container import binarise
from ..som.io import grid_from_attrs, read_attrs, read_som
from ..shard import parse_shard, select_shard
from ..validate import integer, number
from .correction import CORRECTIONS, ScanMatcher, range_points
from .depth import SENSORS, DepthOptions, DepthSensor, depth_sensor, scene_mesh_path

from .mapper import Mapper, expand_snapshots
from .planner import aligned_roi
from .plugins import is_plugin, load_policy, run_plugin_episode
from .policies import POLICIES, PRIOR_WEIGHTS, AgentState, GoalPolicy, make_policy
from .pose import POSE_MODES, ActuationNoise, Localiser
from .sensor import VOID, RangeSensor, low_obstacles, sensing_codes
from .sim import ACTION_NAMES, Pose, Simulator, heading_from_quaternion, outside

SNAPSHOT_EVERY = 50
DEFAULT_BUDGET = DEFAULT_TIME_BUDGET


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
    gt_c, m0_c = (replace(s, data=s.data[box], navigable=s.navigable[box], grid=crop, variant=None,
                          instances=None if s.instances is None else s.instances[box])
                  for s in (gt, m0))
    shape = gt.shape
    obstacles, explorable = np.zeros(shape, bool), np.zeros(shape, bool)
    codes = np.full(shape, VOID, np.uint8)
    initial, explorable0, weight = np.zeros(shape, np.float32), np.zeros(shape, bool), np.zeros(shape, np.float32)
    navigable = np.zeros(shape, bool)
    obstacles[box], explorable[box], navigable[box] = gt_c.obstacles(), gt_c.explorable, gt_c.navigable
    codes[box] = sensing_codes(obstacles[box], explorable[box], low_obstacles(gt_c))
    initial[box], explorable0[box] = m0_c.occupancy(), m0_c.explorable
    for k, action in enumerate(m0.preset.actions):
        w = PRIOR_WEIGHTS.get(action, 0.0)
        if w > 0:
            cells = binarise(m0_c.data[..., k])
            weight[box][cells] = np.maximum(weight[box][cells], np.float32(w))
    return World(gt.grid, obstacles, explorable, codes, initial, explorable0, weight, navigable)


@lru_cache(maxsize=2)
def _load_world(som_path: str, variant_path: str) -> World:
    return world_from_soms(read_som(som_path), read_som(variant_path), variant_path)


def snap_start(sim: Simulator, grid: MapGrid, x: float, z: float) -> tuple[float, float]:
    """The start itself if collision-free, else the nearest collision-free cell centre (starts sampled on
    navigable cells may lie within the agent radius of an obstacle)."""
    if sim.is_free(x, z):
        return x, z
    cell = grid.world_to_cell(x, z)
    r, c = int(np.clip(cell[0], 0, grid.shape[0] - 1)), int(np.clip(cell[1], 0, grid.shape[1] - 1))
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


class RangeObserver:
    """The 2-D range sensor (:mod:`.sensor`) on the ground truth's codes, with the depth sensor's interface."""

    def __init__(self, world: World, sensor_range: float) -> None:
        self.sensor, self.codes, self.grid = RangeSensor(world.grid.resolution, sensor_range), world.codes, world.grid

    def observe(self, pose: Pose):
        return self.sensor.cast(self.codes, self.grid, pose)

    def map_into(self, mapper: Mapper, scan, grid: MapGrid, pose: Pose) -> tuple[int, int, int, int]:
        """Write the scan's cells into ``mapper``; returns the box written."""
        free, occ = self.sensor.project(scan, grid, pose)
        box = self.sensor.footprint(grid, pose)
        mapper.update(free, occ, box=box)
        return box

    def points(self, scan, pose: Pose) -> np.ndarray:
        return range_points(self.sensor, scan, pose)

    def footprint(self, grid: MapGrid, pose: Pose) -> tuple[int, int, int, int]:
        return self.sensor.footprint(grid, pose)


def run_episode(world: World, start: Pose, policy: str, pose: str = "oracle", steps: int = DEFAULT_BUDGET,
                seed: int | np.random.SeedSequence = 0, sensor_range: float = D.SENSOR_RANGE,
                snapshot_every: int = SNAPSHOT_EVERY, noise: ActuationNoise | None = None,
                depth: DepthSensor | None = None, correction: str = "icp") -> tuple[dict, dict]:
    """Run one episode; returns ``(prediction arrays, trajectory arrays)`` (see the module docstring).

    ``seed`` (an int or a SeedSequence) gives three independent streams: the policy's, the actuation
    noise's and the depth noise's. ``depth``: observe with this depth camera instead of the range sensor
    (its ``map_range`` then plays the part of ``sensor_range``). ``correction``: ``icp`` aligns each
    observation with the map under noisy pose (:mod:`.correction`), ``none`` keeps dead reckoning.
    """
    if correction not in CORRECTIONS:
        raise SomgenError(None, f"unknown pose correction {correction!r}", f"use one of {', '.join(CORRECTIONS)}")
    seq = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(int(seed))
    policy_rng, noise_rng = (np.random.default_rng(s) for s in seq.spawn(2))
    grid = world.grid
    sim = Simulator(world.obstacles, world.explorable, grid, navigable=world.navigable)
    sx, sz = snap_start(sim, grid, start.x, start.z)
    start = Pose(sx, sz, start.heading)
    if depth is not None:
        depth.rng = np.random.default_rng(seq.spawn(1)[0])
        sensor_range = depth.settings.map_range
    sensor = depth if depth is not None else RangeObserver(world, sensor_range)
    matcher = ScanMatcher() if pose == "noisy" and correction == "icp" else None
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
        obs = sensor.observe(loc.true)
        if matcher is not None and t > 0:
            box = _clip_box(sensor.footprint(grid, loc.estimate), grid.shape)
            loc.estimate = matcher.correct(loc.estimate, sensor.points(obs, loc.estimate), world.initial, grid, box)
        sensor.map_into(mapper, obs, grid, loc.estimate)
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


def _clip_box(box: tuple[int, int, int, int], shape: tuple[int, int]) -> tuple[int, int, int, int]:
    r0, r1, c0, c1 = box
    return max(r0, 0), min(r1, shape[0]), max(c0, 0), min(c1, shape[1])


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
    if is_plugin(task["policy"]):
        prediction, trajectory = run_plugin_episode(task["policy"], ep, task["som"], task["variant"],
                                                    task["pose"], task["steps"],
                                                    episode_seed(task["seed"], ep["episode_id"]), task["sensor"],
                                                    task["scene_root"], task["depth"])
    else:
        world = _load_world(task["som"], task["variant"])
        depth = depth_sensor(task["mesh"], task["som"], task["depth"]) if task["sensor"] == "depth" else None
        prediction, trajectory = run_episode(world, _episode_start(ep), task["policy"], task["pose"], task["steps"],
                                             episode_seed(task["seed"], ep["episode_id"]), task["depth"].sensor_range,
                                             depth=depth, correction=task["correction"])
    meta = {"episode_id": ep["episode_id"], "scene_id": ep.get("scene_id"), "policy": task["policy"],
            "pose": task["pose"], "seed": task["seed"], "steps": task["steps"], "actions": list(ACTION_NAMES),
            SOM_PATH: ep["info"][SOM_PATH], VARIANT_PATH: ep["info"][VARIANT_PATH],
            "sensor": task["sensor"], "mesh": task["mesh"], "correction": task["correction"]}
    trajectory["meta"] = np.array(json.dumps(meta, sort_keys=True))
    _save_npz(layout.trajectory_path(out, ep["episode_id"]), trajectory)
    _save_npz(layout.prediction_path(out, ep["episode_id"]), pack_prediction(prediction))
    return ep["episode_id"]


MAX_STEPS = 10**7  # an episode's steps: the trajectory alone is 24 bytes a step


@lru_cache(maxsize=256)
def _check_pair(som_path: str, variant_path: str) -> None:
    """The outdated map must be a SOM file on the same grid as the ground truth (attributes only)."""
    a, b = read_attrs(som_path), read_attrs(variant_path)
    if "variant_index" not in b or Path(som_path).resolve() == Path(variant_path).resolve():
        raise SomgenError(variant_path, f"info.{VARIANT_PATH} is not a manipulated variant (it is a SOM)",
                          "give a variant_XX.h5 made from the episode's SOM by 'somgen manipulate'")
    if grid_from_attrs(a) != grid_from_attrs(b):  # the same test as world_from_soms
        raise SomgenError(variant_path, f"grid {b['shape'][:2]} at {list(b['origin_xz'])} differs from its SOM's "
                          f"{a['shape'][:2]} at {list(a['origin_xz'])}", "give a variant made from this SOM by 'somgen manipulate'")


def _check_episode(ep: dict, root: Path, source) -> Episode:
    """The validated episode (:class:`somgen.episodes.record.Episode`), with both its maps on disk on one grid."""
    rec = Episode.from_json(ep, source)
    for key, path in zip((SOM_PATH, VARIANT_PATH), rec.maps(root)):
        if not path.is_file():
            raise SomgenError(path, f"file of episode {rec.episode_id} (info.{key}) not found",
                              "pass `data_root` (the folder the episodes' SOMs came from)", ("data_root",))
    _check_pair(*(str(p) for p in rec.maps(root)))
    return rec


def _inputs_digest(records: list[Episode], root: Path) -> str:
    """One hash of the episodes (their JSON) and of the content of every map they name: predictions made
    from other episodes or maps are never kept as if they were of these."""
    h = hashlib.sha256(json.dumps([r.raw for r in records], sort_keys=True).encode("utf-8"))
    for path in sorted({p for r in records for p in r.maps(root)}):
        h.update(file_sha256(path).encode("ascii"))
    return h.hexdigest()


def _short(value) -> str:
    text = repr(value)
    return text[:13] + "...'" if isinstance(value, str) and len(value) == 64 else text


def run_agent(episodes, policy: str, out_dir, pose: str = "oracle", steps: int | None = None, seed: int = 0,
              data_root=None, jobs: int = 1, sensor_range: float = D.SENSOR_RANGE, overwrite: bool = False,
              progress: bool = True, keep_going: bool = False, executor=None, sensor: str = "range",
              scene_root=None, depth_noise: str = D.DEPTH_NOISE, depth_sigma: float | None = None,
              image_size: int | None = D.DEPTH_IMAGE_SIZE,
              correction: str = "icp", shard: str | tuple[int, int] | None = None) -> Path:
    """Run ``policy`` on every episode and write predictions to ``out_dir``; returns ``out_dir``.

    Args:
        episodes: an episode file (``.json.gz``) or a list of episode dicts (then ``data_root`` is required).
        policy: one of ``random``, ``frontier``, ``prior``, ``frontier+prior``, or a plug-in ``module:Class``
            / ``learned:RUN/model.zip`` (see :mod:`somgen.agent.plugins`).
        pose: ``oracle`` or ``noisy`` (see :mod:`somgen.agent.pose`).
        steps: steps per episode; default each episode's ``info.time_budget`` (1000).
        seed: base seed; each episode's streams come from (seed, episode_id).
        jobs: worker processes over episodes (results do not depend on it).
        sensor_range: range sensor reach in metres; with ``sensor="depth"`` the mapper's projection range.
        overwrite: recompute finished episodes (and accept other settings in ``out_dir``).
        keep_going: run the other episodes when one fails, then raise :class:`somgen.stages.TasksFailed`.
        executor: any concurrent.futures.Executor to run the episodes on instead of ``jobs`` local processes.
        sensor: ``range`` (2-D rays in the ground-truth SOM, fast) or ``depth`` (a depth camera in the
            scene's mesh, :mod:`somgen.agent.depth`).
        scene_root: the folder episodes' ``scene_id`` is relative to (depth only; default: the scene file
            build-som recorded in ``build_report.json``).
        depth_noise, depth_sigma: the depth noise model (``none``, ``gaussian``, ``kinect``) and its sigma.
        image_size: depth image width = height in pixels (None: the SOM's captures' image).
        correction: ``icp`` (pose correction under noisy pose, :mod:`somgen.agent.correction`) or ``none``.
        shard: ``"i/n"`` or ``(i, n)``: run only episodes ``i, i + n, ...`` (job arrays); every shard writes the
            same ``run.json``, so shards fill one predictions folder.

    """
    from ..episodes.io import read_episodes, resolve_data_root

    if policy not in POLICIES and not is_plugin(policy):
        raise SomgenError(None, f"unknown policy {policy!r}", f"use one of {', '.join(POLICIES)}, module:Class "
                          "or learned:RUN/model.zip")
    if is_plugin(policy):
        load_policy(policy)  # fails here, in one line, rather than in a worker
    if pose not in POSE_MODES:
        raise SomgenError(None, f"unknown pose mode {pose!r}", f"use one of {', '.join(POSE_MODES)}")
    steps = None if steps is None else integer(steps, "steps", 1, MAX_STEPS)
    sensor_range = number(sensor_range, "sensor_range (metres)", 0.0, 100.0, lo_open=True)
    seed = integer(seed, "seed", 0, 2**63 - 1)
    source: str | Path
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
    records = [_check_episode(ep, root, source) for ep in eps]
    ids = [r.episode_id for r in records]
    if len(set(ids)) != len(ids):
        raise SomgenError(source, "episode ids are not unique", "write episodes with 'somgen episodes'")

    if sensor not in SENSORS:
        raise SomgenError(None, f"unknown sensor {sensor!r}", f"use one of {', '.join(SENSORS)}")
    if correction not in CORRECTIONS:
        raise SomgenError(None, f"unknown pose correction {correction!r}", f"use one of {', '.join(CORRECTIONS)}")
    depth = DepthOptions(depth_noise, depth_sigma, image_size, sensor_range)
    meshes = {}
    depth_settings = depth.settings() if sensor == "depth" else None   # validates the options
    if depth_settings is not None:
        for ep in eps:
            meshes[ep["episode_id"]] = str(scene_mesh_path(str(ep.get("scene_id", "")), root / ep["info"][SOM_PATH],
                                                           scene_root))
    out = Path(out_dir)
    settings = {"policy": policy, "pose": pose, "steps": steps, "seed": int(seed), "sensor_range": float(sensor_range),
                "noise": ActuationNoise().to_dict() if pose == "noisy" else None, "sensor": sensor,
                "hfov": depth_settings.capture.hfov if depth_settings is not None else 90.0,
                "correction": correction if pose == "noisy" else None,
                "depth": depth_settings.to_dict() if depth_settings is not None else None,
                "inputs": _inputs_digest(records, root),
                "episodes_file": str(Path(source).resolve()) if isinstance(episodes, (str, os.PathLike)) else None}
    with output_lock(out, ["*.npz", layout.RUN_NAME]):
        clean_orphans(out / layout.TRAJECTORIES_DIR, ["*.npz"])
        run_file = layout.run_settings_path(out)
        if run_file.is_file() and not overwrite:
            try:
                previous = json.loads(run_file.read_text())
            except (OSError, json.JSONDecodeError):
                previous = None
            if previous != settings:
                if isinstance(previous, dict):
                    diff = ", ".join(f"{k}={_short(previous.get(k))} (now {_short(settings[k])})" for k in settings
                                     if previous.get(k) != settings[k])
                else:
                    diff = "an unreadable run.json"
                raise SomgenError(out, f"holds predictions made with other settings: {diff}",
                                  "use another `out` folder or pass overwrite=True", ("out", "overwrite"))
        out.mkdir(parents=True, exist_ok=True)
        write_text_atomic(run_file, json.dumps(settings, sort_keys=True, indent=1) + "\n")

        tasks: list[dict[str, Any]] = []
        for ep in select_shard(eps, parse_shard(shard)):
            if not overwrite and layout.prediction_path(out, ep["episode_id"]).is_file() \
                    and layout.trajectory_path(out, ep["episode_id"]).is_file():
                continue
            budget = steps if steps is not None else int(ep["info"].get("time_budget", DEFAULT_BUDGET))
            tasks.append({"episode": ep, "out": str(out), "som": str(root / ep["info"][SOM_PATH]),
                          "variant": str(root / ep["info"][VARIANT_PATH]), "policy": policy,
                          "pose": pose, "steps": budget, "seed": int(seed),
                          "sensor": sensor, "mesh": meshes.get(ep["episode_id"]), "depth": depth,
                          "correction": correction, "scene_root": None if scene_root is None else str(scene_root)})
        run_tasks(_run_one, tasks, jobs=jobs, executor=executor, desc=f"agent {policy}", unit="episode",
                  progress=progress, keep_going=keep_going, labels=[f"episode {t['episode']['episode_id']}" for t in tasks])
        return out
