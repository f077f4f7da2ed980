"""``build_som``: a scene -> one Semantic Occupancy Map per floor, by the paper's capture procedure.

Stages (timed in the build report): load the scene (:func:`somgen.scene.load.load_scene`), find its
floors, and for each floor: the map grid and the navigable area, the lattice of captures, ray casting
and voting (:mod:`somgen.capture`), then the SOM file. Outputs::

    out_dir/<scene>/floor_<k>/som.h5      one per floor (somgen.write_som, atomic)
    out_dir/<scene>/build_report.json     what was read, found, cast and how long each stage took

Re-running skips floors whose ``som.h5`` exists and reads as a valid SOM, unless ``overwrite``.
``jobs > 1`` builds floors in separate processes; the result does not depend on ``jobs``.
"""
from __future__ import annotations

import atexit
import contextlib
import multiprocessing
from concurrent.futures import ProcessPoolExecutor

import json
import logging
from dataclasses import replace
import os
import time
from pathlib import Path
from typing import cast

import numpy as np

from .. import defaults as D
from .. import layout
from ..atomic import write_text_atomic
from ..capture.lattice import DEFAULT_HEADINGS, LATTICE_STEP
from ..capture.raycast import MAX_RAYS_PER_CALL, SceneCaster
from ..capture.coverage import fill_tall
from ..capture.views import CaptureSettings, capture_floor
from ..errors import SomgenError
from ..fingerprint import KEY as FINGERPRINT, Fingerprint, file_sha256, resume
from ..grid import PRESET_SIZES, MapGrid
from ..scene.floors import Floor
from ..scene.habitat_paths import habitat_scene
from ..scene.load import scene_base
from ..scene.mesh import LabelledMesh
from ..locks import clean_orphans, output_lock
from ..stages import START_METHOD, TasksFailed, run_tasks
from ..validate import check_bytes, integer, number
from .container import SOM
from .instances import instance_layer
from .io import read_attrs, read_som, write_som
from .jobs import plan_jobs
from .labelreport import report_labels
from .quality import floor_quality

log = logging.getLogger("somgen")

#: Metres of map kept around the floor's extent (``map_size="auto"``) and voted into on fixed-size maps.
MARGIN = 1.0
SOM_NAME = layout.SOM_NAME
REPORT_NAME = layout.BUILD_REPORT_NAME
#: ``out_dir/<name>/floor_<k>/som.h5``: where build_som writes the SOM of one floor.
som_path = layout.som_path
CELL_BYTES = 6  # per cell and channel while building: votes (uint32 at worst), the uint8 map, its quantised copy
RAY_BYTES = 64  # per pixel of a capture: ray origin and direction, hit distance, label, lifted point


# ---------------------------------------------------------------------------------------- naming
def scene_name(path: str | os.PathLike) -> str:
    """Output folder name of a scene file: its name without ``.semantic.glb``/``_semantic.ply``/extension."""
    return scene_base(Path(path))


def scene_id(path: str | os.PathLike, scene_root: str | os.PathLike | None = None, form: str | None = None) -> str:
    """The scene path a Habitat episode carries, in the convention of the scene's ``form``
    (:func:`somgen.scene.habitat_paths.habitat_scene`): relative to ``scene_root`` when given."""
    return habitat_scene(path, form, scene_root)[0]


#: Hex SHA-256 of a file (the SOM's ``source_sha256``: which scene bytes a map was built from).
sha256_of = file_sha256


def parse_cli_options(map_size: str, headings: str, image_size: str) -> dict:
    """``--map-size``, ``--headings`` and ``--image-size`` text -> build_som keyword arguments."""
    from ..capture.lattice import parse_headings

    size = map_size_option(map_size)
    try:
        hd = parse_headings(headings)
    except ValueError:
        raise SomgenError(None, f"headings={headings!r} is not a comma-separated list of degrees",
                          "give e.g. headings=0,30,60,90,120,150,180", ("headings",)) from None
    parts = image_size.lower().split("x")
    if len(parts) != 2 or not all(p.strip().isdigit() and int(p) > 0 for p in parts):
        raise SomgenError(None, f"image_size={image_size!r} is not WIDTHxHEIGHT", "give e.g. image_size=128x128",
                          ("image_size",))
    return {"map_size": size, "headings": hd, "width": int(parts[0]), "height": int(parts[1])}


def map_size_option(map_size) -> str | int:
    """``map_size`` as ``"auto"``, ``"mp3d"``, ``"gibson"`` or a positive int (from text or a number).

    None means ``"auto"``; anything else raises the SomgenError of ``--map-size``.
    """
    if map_size is None:
        return "auto"
    if isinstance(map_size, str):
        size = map_size.strip().lower()
        if size in ("auto", "mp3d", "gibson"):
            return size
        if size.isdigit() and int(size) > 0:
            return int(size)
    elif isinstance(map_size, (int, np.integer)) and not isinstance(map_size, bool) and map_size > 0:
        return int(map_size)
    raise SomgenError(None, f"map_size={map_size!r} is not auto, mp3d, gibson or a positive number of cells",
                      "give e.g. map_size='auto' or map_size=2001", ("map_size",))


# ---------------------------------------------------------------------------------------- one floor
def place_map(base: MapGrid, navigable: np.ndarray, map_size) -> tuple[MapGrid, np.ndarray]:
    """The map grid of a floor and its navigable mask, from the navigable mask on ``base``.

    ``map_size="auto"`` keeps ``base`` (the floor's extent plus :data:`MARGIN`). A fixed size
    (``"mp3d"``, ``"gibson"``, an int) is centred on the navigable area by :meth:`MapGrid.fit`, which
    raises the SomgenError naming the size needed when it does not fit; the grid is then shifted by
    under half a cell so that its cells coincide with ``base``'s and the mask is copied over exactly.
    """
    map_size = map_size_option(map_size)
    if map_size == "auto":
        return base, navigable
    rows, cols = np.nonzero(navigable)
    x, z = base.cell_to_world(np.array([rows.min(), rows.max()]), np.array([cols.min(), cols.max()]))
    half = base.resolution / 2.0
    fit = MapGrid.fit(x[0] - half, z[0] - half, x[1] + half, z[1] + half, base.resolution, MARGIN, size=map_size)
    r0, c0 = base.world_to_cell(fit.origin_x + half, fit.origin_z + half)
    grid = base.crop(int(r0), int(c0), *fit.shape)
    nav = np.zeros(grid.shape, dtype=bool)
    gr, gc = rows - int(r0), cols - int(c0)
    ok = grid.contains(gr, gc)
    if not ok.all():
        n = fit.shape[0] + 1
        raise SomgenError(None, f"the floor's navigable area does not fit a {fit.shape[0]} x {fit.shape[1]} map",
                          f"use a map size of at least {n} (e.g. map_size='auto')", ("map_size",))
    nav[gr, gc] = True
    return grid, nav


def vote_window(grid: MapGrid, extent: tuple[float, float, float, float]) -> tuple[MapGrid, tuple[slice, slice]]:
    """The part of ``grid`` over the floor's extent plus :data:`MARGIN`: where points are voted."""
    xmin, zmin, xmax, zmax = extent
    lo = grid.world_to_cell(xmin - MARGIN, zmin - MARGIN)
    hi = grid.world_to_cell(xmax + MARGIN, zmax + MARGIN)
    rows, cols = grid.shape
    r0, c0 = int(np.clip(lo[0], 0, rows - 1)), int(np.clip(lo[1], 0, cols - 1))
    r1, c1 = int(np.clip(hi[0], 0, rows - 1)), int(np.clip(hi[1], 0, cols - 1))
    return grid.crop(r0, c0, r1 - r0 + 1, c1 - c0 + 1), (slice(r0, r1 + 1), slice(c0, c1 + 1))


def build_floor(mesh: LabelledMesh, floor: Floor, settings: CaptureSettings | None = None,
                map_size="auto", resolution: float = D.RESOLUTION, meta: dict | None = None,
                caster: SceneCaster | None = None, progress: bool = False, desc: str = "captures",
                outdoor: bool = False, force: bool = True, engine: str = "auto") -> tuple[SOM | None, dict]:
    """The SOM of one floor of ``mesh`` and a report record (counts and seconds per stage).

    Explorable and navigable space are limited to the indoor mask (:mod:`somgen.scene.indoor`) unless
    ``outdoor``. The floor is checked by :func:`somgen.scene.floorcheck.check_floor`; a floor that
    fails is returned as ``(None, record)`` unless ``force`` (then the failures become doubts).
    """
    from ..scene.floorcheck import check_floor, standing_area, surface_shares
    from ..scene.indoor import ceiling_heights, indoor_from, indoor_rule, resample

    from ..scene.navigable import floor_extent, navigable_mask

    path = mesh.report.get("path")
    settings = settings if settings is not None else CaptureSettings()
    agent = settings.agent
    seconds: dict[str, float] = {}
    cpu: dict[str, float] = {}   # process CPU seconds (all threads) of the stages outside the captures
    if caster is None:   # first: the navigable area and the indoor mask cast with its engine too (one BVH)
        t1, c1 = time.perf_counter(), time.process_time()
        caster = SceneCaster(mesh, engine)
        seconds["scene"], cpu["scene"] = time.perf_counter() - t1, time.process_time() - c1
    t0, c0 = time.perf_counter(), time.process_time()
    extent = floor_extent(mesh, floor, agent["max_climb"], agent["max_slope_deg"])
    base = MapGrid.fit(*extent, resolution=resolution, margin=MARGIN, size="auto")
    size = map_size_option(map_size)
    # (map_size_option gives a name of PRESET_SIZES, "auto" or an int)
    fixed = cast("int | None", {"auto": None, **PRESET_SIZES}.get(size, size) if isinstance(size, str) else size)
    rows, cols = base.shape if fixed is None else (max(base.shape[0], fixed), max(base.shape[1], fixed))
    check_bytes(rows * cols * (len(mesh.preset) + 1) * CELL_BYTES,
                f"floor {floor.index}'s {rows} x {cols} map at {resolution:g} m", path)
    heights = ceiling_heights(mesh, floor, base, agent["agent_height"])
    layers: dict = {}
    try:
        nav0 = navigable_mask(mesh, floor, base, **agent, layers=layers, allowed=None if outdoor else
                              (lambda obstacles: indoor_from(heights, obstacles, base.resolution)))
        failure = None
    except SomgenError as exc:
        nav0, failure = None, exc
    shares = surface_shares(mesh, floor, agent["max_climb"], agent["max_slope_deg"])
    standing = standing_area(mesh, floor, extent, agent["max_climb"], agent["agent_height"])
    check = check_floor(floor.index, shares, nav0, layers, heights, base.resolution, indoor=not outdoor,
                        standing_m2=standing)
    record = {"index": int(floor.index), "floor_y": float(floor.floor_y), "check": check.to_dict()}
    if not check.kept and not force:
        return None, record
    if failure is not None:
        raise failure
    if not check.kept:
        check.doubts = [f"forced (--floor {floor.index}): {r}" for r in check.reasons] + check.doubts

    assert nav0 is not None  # (failure is None)
    try:
        grid, navigable = place_map(base, nav0, map_size)
    except SomgenError as exc:
        raise SomgenError(path, f"floor {floor.index}: {exc.what}", exc.todo) from None
    window, (rs, cs) = vote_window(grid, extent)
    seconds["navigable"], cpu["navigable"] = time.perf_counter() - t0, time.process_time() - c0
    fc = capture_floor(caster, floor.floor_y, grid, navigable, window, len(mesh.preset), settings, progress, desc)
    seconds.update(fc.seconds)
    t2, c2 = time.perf_counter(), time.process_time()
    data = np.zeros(grid.shape + (len(mesh.preset) + 1,), dtype=np.uint8)
    voted = fc.votes.quantised()
    indoor = None if outdoor or layers.get("allowed") is None else resample(layers["allowed"], base, window)
    if indoor is not None:
        voted[~indoor] = 0
    movable = [c for c, spec in enumerate(mesh.preset.classes) if spec.movable]
    filled = fill_tall(voted, navigable[rs, cs], movable, grid.resolution) if settings.fill_tall else 0
    data[rs, cs] = voted
    capture = {**settings.to_dict(), "lattice_points": int(len(fc.captures.points)), "views": int(len(fc.captures)),
               "rays": int(fc.rays), "resolution": grid.resolution, "indoor_only": not outdoor,
               "indoor_rule": None if outdoor else indoor_rule(heights, base.resolution)}
    som = SOM(data, navigable, grid, mesh.preset, {})
    quality = floor_quality(som, fc.coverage, check, filled, not outdoor)
    quality["indoor_rule"] = capture["indoor_rule"]
    if capture["indoor_rule"] == "walls":
        quality["warnings"].append("no ceiling found: indoor space is what walls enclose (gaps up to 1.6 m closed)")
    full_meta = {**(meta or {}), "floor_index": int(floor.index), "floor_height": float(floor.floor_y),
                 "h_max": float(settings.h_max), "h_obstacle": float(settings.h_obstacle), "capture": capture,
                 "quality": quality}
    som.meta = full_meta
    layer = instance_layer(mesh, floor.floor_y, window, settings.h_obstacle, settings.h_max)
    if layer is not None:
        som.instances = np.zeros(grid.shape, np.uint32)
        som.instances[rs, cs] = np.where(data[rs, cs, :len(mesh.preset)].any(axis=-1), layer, 0)
    seconds["som"], cpu["som"] = time.perf_counter() - t2, time.process_time() - c2
    explorable = data[..., len(mesh.preset)] > 127
    record.update({
        "top_y": None if not np.isfinite(floor.top_y) else float(floor.top_y), "area_m2": float(floor.area_m2),
        "extent": [float(v) for v in extent], "map_shape": list(grid.shape),
        "origin_xz": [grid.origin_x, grid.origin_z],
        "navigable_cells": int(navigable.sum()), "navigable_m2": float(navigable.sum() * grid.resolution ** 2),
        "lattice_points": int(len(fc.captures.points)), "captures": int(len(fc.captures)), "rays": int(fc.rays),
        "points_in_band": int(fc.votes.points_in_band), "explorable_cells": int(explorable.sum()),
        "occupied_cells": int(som.obstacles().sum()),
        "coverage": fc.coverage, "filled_cells": filled, "quality": quality,

        "seconds": {k: round(v, 4) for k, v in seconds.items()},
        "cpu_seconds": {k: round(v, 4) for k, v in {**cpu, **fc.cpu_seconds}.items()},
    })
    return som, record


def _recorded(path: Path) -> tuple[bool, object]:
    """Whether ``path`` is a complete SOM, and the fingerprint it records (None if none)."""
    try:
        return True, read_attrs(path).get(FINGERPRINT)
    except SomgenError:
        return False, None


def input_hashes(mesh: LabelledMesh, source: Path, *extra) -> dict[str, str]:
    """Content hashes of every file a scene was read from (plus ``extra`` files given as paths), by file name."""
    files = [source, *[Path(f) for f in mesh.report.get("files", [])], *[Path(e) for e in extra if _is_file(e)]]
    out: dict[str, str] = {}
    seen: dict[str, Path] = {}
    for f in files:
        key = f.name if seen.setdefault(f.name, f.resolve()) == f.resolve() else os.fspath(f)
        out[key] = out.get(key) or file_sha256(f)
    return dict(sorted(out.items()))


def _is_file(value) -> bool:
    return isinstance(value, (str, os.PathLike)) and Path(value).is_file()


def floor_fingerprint(inputs: dict[str, str], settings: CaptureSettings, floor: int, resolution: float, map_size,
                      preset: str, up, scene_id_: str, scene_options: dict | None = None) -> Fingerprint:
    """The fingerprint of one floor's som.h5: the scene files' hashes and every setting that decides the map
    (``scene_options``: outdoor, the excluded node patterns, keep_non_physical, the engine: :func:`engine_settings`)."""
    return Fingerprint("build-som", {"capture": settings.to_dict(), "floor": int(floor), "resolution": float(resolution),
                                     "map_size": map_size, "preset": preset, "up": up, "scene_id": scene_id_,
                                     **(scene_options or {})}, inputs)


def engine_settings(engine: str) -> dict[str, str]:
    """The engine's part of a floor's fingerprint settings: its identity, and, for an engine other than the one
    ``auto`` takes here, ``scene_casts`` naming it too. Until build-som's seventh pass of issue 15 the floors,
    the navigable area and the indoor mask were cast by ``auto``'s engine whatever ``--engine`` said, and now
    by the engine asked for, so another engine's maps differ at ties from the ones it made then: the extra key
    keeps those from being taken for today's (the default engine's SOMs are the same, and keep their
    fingerprints)."""
    from ..capture.engines import engine_identity, resolve

    name = resolve(engine)
    identity = engine_identity(name)
    return {"engine": identity, **({"scene_casts": identity} if name != resolve("auto") else {})}


def _previous_records(report: Path) -> dict[int, dict]:
    """Floor records of an earlier build report (for floors skipped on a re-run); {} if none or unreadable."""
    try:
        return {int(r["index"]): r for r in json.loads(report.read_text(encoding="utf-8")).get("floors", [])}
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return {}


def _with(meta: dict, fp: Fingerprint) -> dict:
    return {**meta, FINGERPRINT: fp.to_dict()}


def _floor_task(args: tuple) -> tuple[SOM | None, dict]:
    return _floor_job(*args)


def _floor_job(mesh: LabelledMesh | tuple, floor: Floor, settings: CaptureSettings, map_size, resolution: float,
               meta: dict, out: Path, progress: bool, desc: str, caster: SceneCaster | None = None, outdoor: bool = False,
               force: bool = True) -> tuple[SOM | None, dict]:
    from ..capture.threads import thread_limit

    # in a worker (--jobs, an executor): how to load the scene, once per worker and scene, and the worker's
    # share of the threads, for every stage of the floor
    with thread_limit(mesh[3]) if isinstance(mesh, tuple) else contextlib.nullcontext():
        if isinstance(mesh, tuple):
            mesh, caster = _worker_scene(*mesh)
        som, record = build_floor(mesh, floor, settings, map_size, resolution, meta, caster, progress, desc, outdoor,
                                  force)
    if som is None:
        return None, record
    t, c = time.perf_counter(), time.process_time()
    write_som(out, som)
    record["seconds"]["write"] = round(time.perf_counter() - t, 4)
    record["cpu_seconds"]["write"] = round(time.process_time() - c, 4)
    return som, record


_WORKER: dict = {}
_POOLS: dict = {}


def _init_worker(threads: int) -> None:
    """A ``--jobs`` worker process: its share of the threads."""
    from ..capture.threads import set_threads

    set_threads(threads)


def _worker_scene(key: tuple, load: dict, engine: str, threads: int) -> tuple[LabelledMesh, SceneCaster]:
    """The mesh and BVH of scene ``key`` in this worker, loaded and built once for all its floors (the
    last scene only is kept). ``threads``: the worker's share, which :func:`_floor_job` sets around it."""
    from ..scene.load import load_scene

    if _WORKER.get("key") != key:
        _WORKER.clear()
        mesh = load_scene(**load)
        _WORKER.update(key=key, mesh=mesh, caster=SceneCaster(mesh, engine))
    return _WORKER["mesh"], _WORKER["caster"]


def _pool(workers: int, threads: int) -> ProcessPoolExecutor:
    """A pool of ``workers`` spawned processes, kept for the next scenes of the same command: a worker's
    start (imports) is paid once, not per scene."""
    key = (workers, threads)
    if key not in _POOLS:
        for old in _POOLS.values():
            old.shutdown()
        _POOLS.clear()
        _POOLS[key] = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context(START_METHOD),
                                          initializer=_init_worker, initargs=(threads,))
        atexit.register(_POOLS[key].shutdown)
    return _POOLS[key]


# ---------------------------------------------------------------------------------------- a scene
class BuiltSoms(list):
    """What :func:`build_som` returns: the SOMs in floor order (a list, as before), plus ``paths`` (each
    floor's som.h5, written or kept) and ``report`` (the build_report.json written)."""

    def __init__(self, soms: list[SOM], paths: list[Path], report: Path) -> None:
        super().__init__(soms)
        self.paths = paths
        self.report = report


def _select(floors: list[Floor], floor, path) -> list[Floor]:
    if floor in (None, "all"):
        return floors
    try:
        k = int(floor)
    except (TypeError, ValueError):
        raise SomgenError(None, f"floor={floor!r} is not 'all' or a floor number", "give floor='all' or floor=N",
                          ("floor",)) from None
    chosen = [f for f in floors if f.index == k]
    if not chosen:
        raise SomgenError(path, f"has no floor {k} (floors found: {', '.join(str(f.index) for f in floors)})",
                          "pick one of the floors found or floor='all'", ("floor",))
    return chosen


def build_som(scene: str | os.PathLike, out_dir: str | os.PathLike, semantics=None, preset="mp3d", labels=None,
              floor="all", up: str | None = None, map_size="auto", resolution: float = D.RESOLUTION,
              headings=DEFAULT_HEADINGS, camera_height: float = D.CAMERA_HEIGHT, hfov: float = D.HFOV,
              width: int = D.IMAGE_SIZE[0], height: int = D.IMAGE_SIZE[1], max_depth: float = D.MAX_DEPTH,
              h_max: float = D.H_MAX, h_obstacle: float = D.H_OBSTACLE, agent_height: float = D.AGENT_HEIGHT,
              agent_radius: float = D.AGENT_RADIUS, max_climb: float = D.MAX_CLIMB,
              max_slope_deg: float = D.MAX_SLOPE_DEG, lattice_step: float = LATTICE_STEP,
              max_rays_per_call: int = MAX_RAYS_PER_CALL, scene_root: str | os.PathLike | None = None,
              jobs: int = 1, overwrite: bool = False, progress: bool = True, keep_going: bool = False,
              executor=None, capture: CaptureSettings | None = None, outdoor: bool = False,
              paper_captures: bool = False, exclude=None, keep_non_physical: bool = False,
              strict_labels: bool = False, engine: str = "auto", threads: int | None = None) -> BuiltSoms:
    """Build the SOM of each floor of ``scene`` into ``out_dir/<scene>/floor_<k>/som.h5``.

    Args:
        scene: scene file (or folder holding one), any form :func:`somgen.scene.load.load_scene` reads.
        semantics, preset, labels, up: passed to the loader.
        floor: ``"all"`` or the index of one floor (0 = lowest).
        map_size: ``"auto"`` (floor extent + 1 m), ``"mp3d"`` (2001), ``"gibson"`` (961) or an int.
        headings, camera_height, hfov, width, height, max_depth, lattice_step: the captures.
        h_max, h_obstacle: the height band of DESIGN.md; agent_*: the navigable area (Habitat defaults).
        max_rays_per_call: rays per open3d call (bounds memory; the result does not depend on it).
        scene_root: folder that ``scene_id`` is relative to (default: the dataset's habitat convention,
            ``mp3d/<scan>/<scan>.glb``, ``hm3d/<split>/<folder>/<scan>.basis.glb``, ``gibson/<scan>.glb``).
        jobs: floors built in parallel processes (or on ``executor``, any concurrent.futures.Executor).
        overwrite: rebuild floors whose ``som.h5`` was made from other inputs or settings (else refused).
        capture: all the capture and agent settings as one :class:`CaptureSettings`; when given, it replaces
            the keywords headings ... max_slope_deg (which stay for callers that pass them one by one).
        keep_going: build the other floors when one fails, then raise :class:`somgen.stages.TasksFailed`.
        paper_captures: the paper's captures exactly (no coverage captures, no tall-furniture fill).
        exclude, keep_non_physical: node patterns to drop / keep IFC spaces and openings (named nodes).
        strict_labels: fail when any triangle's label is unknown.
        engine: the ray engine (:mod:`somgen.capture.engines`; ``auto``: the fastest available).
        threads: threads of the engine and the capture's array work (default: the cores); ``jobs`` floor
            workers are started only for cores one process leaves idle (:mod:`somgen.som.jobs`).


    Floors failing the checks of :mod:`somgen.scene.floorcheck` are dropped (a stderr line, and
    ``floors_dropped`` in the build report) unless ``floor`` names them. Returns the SOMs of the
    kept floors in floor order (read back from disk for skipped floors). Raises SomgenError on bad
    input; a failed floor leaves no ``som.h5``.
    """
    from ..capture.engines import resolve
    from ..capture.threads import default_threads, thread_limit
    from ..scene.floors import find_floors
    from ..scene.load import load_scene
    from ..scene.navigable import mesh_caster

    t_start = time.perf_counter()
    resolution = number(resolution, "resolution (cell size in metres)", 0.001, 10.0)
    camera_height = number(camera_height, "camera_height", 0.0, 20.0, lo_open=True)
    hfov = number(hfov, "hfov", 0.0, 180.0, lo_open=True, hi_open=True)
    max_depth = number(max_depth, "max_depth", 0.0, 1000.0, lo_open=True)
    h_max, agent_height = number(h_max, "h_max", 0.0, 20.0, lo_open=True), number(agent_height, "agent_height", 0.0, 20.0, lo_open=True)
    agent_radius = number(agent_radius, "agent_radius", 0.0, 5.0)
    width, height = integer(width, "image width", 1, 8192), integer(height, "image height", 1, 8192)
    check_bytes(width * height * RAY_BYTES, f"a {width} x {height} capture")
    engine = resolve(engine)
    if threads is not None:
        threads = integer(threads, "threads", 1, 1024)
    with thread_limit(threads):   # every stage of the build within --threads (the mesh kernels too)
        map_size = map_size_option(map_size)
        try:
            settings = capture if capture is not None else CaptureSettings(
                lattice_step=lattice_step, headings=tuple(headings), camera_height=camera_height, hfov=hfov, width=width,
                height=height, max_depth=max_depth, h_max=h_max, h_obstacle=h_obstacle,
                max_rays_per_call=max_rays_per_call, agent={"agent_height": agent_height, "agent_radius": agent_radius,
                                                            "max_climb": max_climb, "max_slope_deg": max_slope_deg})
            if paper_captures:
                settings = replace(settings, coverage=False, fill_tall=False)
            _ = settings.camera  # validates image size and field of view
        except ValueError as exc:
            raise SomgenError(None, f"bad capture settings: {exc}", "see CaptureSettings (docs/build-som.md)") from None
        if Path(out_dir).exists() and not Path(out_dir).is_dir():
            raise SomgenError(out_dir, "the output folder is a file", "give a folder as `out_dir`", ("out_dir",))
        seconds: dict[str, float] = {}
        cpu: dict[str, float] = {}  # process CPU seconds (all threads) of the scene-wide stages

        def timed(stage: str, work):
            """``work()``, its wall and process CPU seconds recorded as ``stage``'s."""
            t0, c0 = time.perf_counter(), time.process_time()
            out = work()
            seconds[stage], cpu[stage] = time.perf_counter() - t0, time.process_time() - c0
            return out

        load = {"path": scene, "semantics": semantics, "preset": preset, "labels": labels, "up": up,
                "exclude": exclude, "keep_non_physical": keep_non_physical}
        mesh = timed("load", lambda: load_scene(**load))
        source = Path(scene) if Path(scene).is_file() else Path(mesh.report.get("path", scene))
        name = scene_name(source)
        # The scene's one BVH, by the engine asked for: the floors' rays, the navigable area and the captures
        # share it. Made before the per-face geometry of the label report and the floors, so that their arrays
        # reuse the pages its build freed (after them, at 4.4 M triangles, its first touches cost 0.4-1.4 CPU s
        # more: a one-off measurement, docs/build-som.md). After a --strict-labels report, whose refusal comes
        # first; and not here where the source gives the storeys, whose floors need no rays: then the first
        # floor built makes it, and a re-run that skips every floor makes none.
        steps = [("labels", lambda: report_labels(mesh, name, strict_labels)),
                 *([] if mesh.levels else [("bvh", lambda: mesh_caster(mesh, engine))])]
        done = {stage: timed(stage, work) for stage, work in (steps if strict_labels else steps[::-1])}
        labels_report = done["labels"]
        t, c = time.perf_counter(), time.process_time()
        agent = settings.agent
        floors = find_floors(mesh, agent_height=agent["agent_height"], max_climb=agent["max_climb"],
                             max_slope_deg=agent["max_slope_deg"])
        chosen = _select(floors, floor, source)
        force = floor not in (None, "all")
        scene_options = {"outdoor": bool(outdoor), "exclude": sorted(exclude or []),
                         "keep_non_physical": bool(keep_non_physical), **engine_settings(engine)}
        seconds["floors"], cpu["floors"] = time.perf_counter() - t, time.process_time() - c
        with output_lock(layout.scene_dir(out_dir, name), [REPORT_NAME]):
            inputs = input_hashes(mesh, source, labels, preset)
            sid, dataset_config = habitat_scene(source, mesh.report.get("form"), scene_root)
            meta = {"scene_id": sid, "source_sha256": inputs.get(source.name) or sha256_of(source)}
            if dataset_config:
                meta["scene_dataset_config"] = dataset_config
            results: dict[int, tuple[SOM, dict]] = {}
            todo = []
            previous = _previous_records(layout.build_report_path(out_dir, name))
            prints = {}
            for f in chosen:
                out = som_path(out_dir, name, f.index)
                clean_orphans(out.parent, [SOM_NAME])
                fp = floor_fingerprint(inputs, settings, f.index, resolution, map_size, mesh.preset.name,
                                       mesh.report.get("up"), sid, scene_options)
                prints[f.index] = fp
                complete, recorded = _recorded(out)
                if resume(out, complete, recorded, fp, overwrite):
                    record = {**previous.get(int(f.index), {"index": int(f.index), "floor_y": float(f.floor_y)}), "skipped": True}
                    results[f.index] = (read_som(out), {**record, FINGERPRINT: fp.digest})
                else:
                    todo.append((f, out))
            t = time.perf_counter()
            total_threads = int(threads) if threads is not None else default_threads()
            # the one rule of somgen.som.jobs (floor workers only for cores one process leaves idle); an executor
            # gets every floor, each built with the plan's threads
            plan = plan_jobs(jobs, 1, len(todo), threads)
            workers, share = plan.workers, plan.threads
            serial = executor is None and workers <= 1
            caster, pool = None, executor
            scene_arg: LabelledMesh | tuple = mesh  # or, for workers, how to load it
            if serial and todo:   # (its casts within --threads: thread_limit above)
                caster = SceneCaster(mesh, engine) if "bvh" in seconds else timed("bvh", lambda: SceneCaster(mesh, engine))
            elif todo:  # workers load the scene and build its BVH once each, with a share of the threads
                scene_arg = ((meta["source_sha256"], repr(sorted(load.items(), key=str))), load, engine, share)
                pool = executor if executor is not None else _pool(workers, share)
            tasks = [(scene_arg, f, settings, map_size, resolution, _with(meta, prints[f.index]), out, progress and serial,
                      f"{name} floor {f.index}", caster, outdoor, force) for f, out in todo]
            failed: TasksFailed | None = None
            try:
                built = run_tasks(_floor_task, tasks, jobs=1 if serial else max(1, workers), executor=None if serial else pool,
                                  desc=f"build-som {name}",
                                  unit="floor", progress=progress and not serial, keep_going=keep_going,
                                  labels=[f"{name} floor {f.index}" for f, _ in todo])
            except TasksFailed as exc:          # keep_going: report the floors that were built, then fail
                failed, built = exc, exc.results
            for (f, _), res in zip(todo, built):
                if res is not None:
                    results[f.index] = res
            seconds["build_floors"] = time.perf_counter() - t
            seconds["total"] = time.perf_counter() - t_start
            dropped = [rec for f in chosen if f.index in results and results[f.index][0] is None
                       and (rec := results[f.index][1]).get("check", {}).get("kept") is False]
            for rec in dropped:
                log.warning("%s: floor %d (y = %.2f m) dropped: %s; force it with --floor %d", name, rec["index"],
                            rec["floor_y"], "; ".join(rec["check"]["reasons"]), rec["index"])
                som_path(out_dir, name, rec["index"]).unlink(missing_ok=True)   # an older build of it is stale now
            chosen = [f for f in chosen if f.index in results and results[f.index][0] is not None]
            ordered = [results[f.index] for f in chosen]
            for _, rec in ordered:
                for w in rec.get("quality", {}).get("warnings", []):
                    log.warning("%s: floor %d: %s", name, rec["index"], w)
            for f, (_, rec) in zip(chosen, ordered):
                rec[FINGERPRINT] = prints[f.index].digest
            report = {
                "scene": os.fspath(source), "scene_name": name, **meta, "form": mesh.report.get("form"),
                "files": mesh.report.get("files", []), "up": mesh.report.get("up"), "preset": mesh.preset.name,
                "faces": int(len(mesh.faces)), "faces_per_class": mesh.face_counts(),
                "unknown_labels": mesh.report.get("unknown_labels", {}), "labels": labels_report,
                "floors_dropped": [{"index": r["index"], "floor_y": r["floor_y"], "reasons": r["check"]["reasons"],
                                    "figures": r["check"]["figures"]} for r in dropped],
                "outdoor": bool(outdoor), "paper_captures": bool(paper_captures),
                "floors_found": [{"index": int(f.index), "floor_y": float(f.floor_y), "area_m2": float(f.area_m2)} for f in floors],
                "floors": [rec for _, rec in ordered],
                "captures": int(sum(rec.get("captures", 0) for _, rec in ordered)),
                "rays": int(sum(rec.get("rays", 0) for _, rec in ordered)),
                "capture_settings": settings.to_dict(), "max_rays_per_call": settings.max_rays_per_call,
                "map_size": map_size, "inputs": inputs, "engine": engine, "threads": total_threads,
                "workers": max(1, workers), "seconds": {k: round(v, 4) for k, v in seconds.items()},
                "cpu_seconds": {k: round(v, 4) for k, v in cpu.items()},
            }
            report_path = layout.build_report_path(out_dir, name)
            write_text_atomic(report_path, json.dumps(report, indent=1, sort_keys=True) + "\n")
            if failed is not None:
                raise failed
            if not ordered and dropped:
                why = "; ".join(f"floor {r['index']}: {', '.join(r['check']['reasons'])}" for r in dropped)
                raise SomgenError(source, f"no floor passed the floor checks ({why})",
                                  "force one with floor=K, or pass outdoor=True if the scene has no ceilings",
                                  ("floor", "outdoor"))
            return BuiltSoms([som for som, _ in ordered], [som_path(out_dir, name, f.index) for f in chosen], report_path)
