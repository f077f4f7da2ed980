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

import json
import os
import time
from pathlib import Path

import numpy as np

from .. import layout
from ..atomic import write_text_atomic
from ..capture.lattice import DEFAULT_HEADINGS, LATTICE_STEP
from ..capture.raycast import MAX_RAYS_PER_CALL, SceneCaster
from ..capture.views import CaptureSettings, capture_floor
from ..errors import SomgenError
from ..fingerprint import KEY as FINGERPRINT, Fingerprint, file_sha256, resume
from ..grid import MapGrid
from ..scene.floors import Floor
from ..scene.load import scene_base
from ..scene.mesh import LabelledMesh
from ..scene.replica import replica_scene_dir
from ..stages import TasksFailed, run_tasks
from .container import SOM
from .io import read_attrs, read_som, write_som

#: Metres of map kept around the floor's extent (``map_size="auto"``) and voted into on fixed-size maps.
MARGIN = 1.0
SOM_NAME = layout.SOM_NAME
REPORT_NAME = layout.BUILD_REPORT_NAME
#: ``out_dir/<name>/floor_<k>/som.h5``: where build_som writes the SOM of one floor.
som_path = layout.som_path


# ---------------------------------------------------------------------------------------- naming
def scene_name(path: str | os.PathLike) -> str:
    """Output folder name of a scene file: its name without ``.semantic.glb``/``_semantic.ply``/extension."""
    return scene_base(Path(path))


def scene_id(path: str | os.PathLike, scene_root: str | os.PathLike | None = None) -> str:
    """The scene path a Habitat episode carries: relative to ``scene_root``, else ``<folder>/<file>``
    (``<scene>/habitat/<file>`` for Replica's layout, whose files all have the same names)."""
    p = Path(path).resolve()
    if scene_root is not None:
        try:
            return p.relative_to(Path(scene_root).resolve()).as_posix()
        except ValueError:
            raise SomgenError(path, f"is not inside the scene root {scene_root}", "give a scene under --scene-root") from None
    replica = replica_scene_dir(p)
    if replica is not None:
        return p.relative_to(replica.parent).as_posix()
    return f"{p.parent.name}/{p.name}"


#: Hex SHA-256 of a file (the SOM's ``source_sha256``: which scene bytes a map was built from).
sha256_of = file_sha256


def parse_cli_options(map_size: str, headings: str, image_size: str) -> dict:
    """``--map-size``, ``--headings`` and ``--image-size`` text -> build_som keyword arguments."""
    from ..capture.lattice import parse_headings

    size = map_size_option(map_size)
    try:
        hd = parse_headings(headings)
    except ValueError:
        raise SomgenError(None, f"--headings {headings!r} is not a comma-separated list of degrees",
                          "give e.g. --headings 0,30,60,90,120,150,180") from None
    parts = image_size.lower().split("x")
    if len(parts) != 2 or not all(p.strip().isdigit() and int(p) > 0 for p in parts):
        raise SomgenError(None, f"--image-size {image_size!r} is not WIDTHxHEIGHT", "give e.g. --image-size 128x128")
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
    raise SomgenError(None, f"--map-size {map_size!r} is not auto, mp3d, gibson or a positive number of cells",
                      "give e.g. --map-size auto or --map-size 2001")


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
                          f"use a map size of at least {n} (e.g. --map-size auto)")
    nav[gr, gc] = True
    return grid, nav


def vote_window(grid: MapGrid, extent: tuple[float, float, float, float]) -> tuple[MapGrid, tuple[slice, slice]]:
    """The part of ``grid`` over the floor's extent plus :data:`MARGIN`: where points are voted."""
    xmin, zmin, xmax, zmax = extent
    r0, c0 = grid.world_to_cell(xmin - MARGIN, zmin - MARGIN)
    r1, c1 = grid.world_to_cell(xmax + MARGIN, zmax + MARGIN)
    rows, cols = grid.shape
    r0, c0 = int(np.clip(r0, 0, rows - 1)), int(np.clip(c0, 0, cols - 1))
    r1, c1 = int(np.clip(r1, 0, rows - 1)), int(np.clip(c1, 0, cols - 1))
    return grid.crop(r0, c0, r1 - r0 + 1, c1 - c0 + 1), (slice(r0, r1 + 1), slice(c0, c1 + 1))


def build_floor(mesh: LabelledMesh, floor: Floor, settings: CaptureSettings = CaptureSettings(),
                map_size="auto", resolution: float = 0.05, meta: dict | None = None,
                caster: SceneCaster | None = None, progress: bool = False, desc: str = "captures"
                ) -> tuple[SOM, dict]:
    """The SOM of one floor of ``mesh`` and a report record (counts and seconds per stage)."""
    from ..scene.navigable import floor_extent, navigable_mask

    path = mesh.report.get("path")
    agent = settings.agent
    seconds: dict[str, float] = {}
    t0 = time.perf_counter()
    extent = floor_extent(mesh, floor, agent["max_climb"], agent["max_slope_deg"])
    base = MapGrid.fit(*extent, resolution=resolution, margin=MARGIN, size="auto")
    nav0 = navigable_mask(mesh, floor, base, **agent)
    try:
        grid, navigable = place_map(base, nav0, map_size)
    except SomgenError as exc:
        raise SomgenError(path, f"floor {floor.index}: {exc.what}", exc.todo) from None
    window, (rs, cs) = vote_window(grid, extent)
    seconds["navigable"] = time.perf_counter() - t0
    if caster is None:
        t1 = time.perf_counter()
        caster = SceneCaster(mesh)
        seconds["scene"] = time.perf_counter() - t1
    fc = capture_floor(caster, floor.floor_y, grid, navigable, window, len(mesh.preset), settings, progress, desc)
    seconds.update(fc.seconds)
    t2 = time.perf_counter()
    data = np.zeros(grid.shape + (len(mesh.preset) + 1,), dtype=np.uint8)
    data[rs, cs] = fc.votes.quantised()
    capture = {**settings.to_dict(), "lattice_points": int(len(fc.captures.points)), "views": int(len(fc.captures)),
               "rays": int(fc.rays), "resolution": grid.resolution}
    full_meta = {**(meta or {}), "floor_index": int(floor.index), "floor_height": float(floor.floor_y),
                 "h_max": float(settings.h_max), "h_obstacle": float(settings.h_obstacle), "capture": capture}
    som = SOM(data, navigable, grid, mesh.preset, full_meta)
    seconds["som"] = time.perf_counter() - t2
    explorable = fc.votes.explorable
    record = {
        "index": int(floor.index), "floor_y": float(floor.floor_y),
        "top_y": None if not np.isfinite(floor.top_y) else float(floor.top_y), "area_m2": float(floor.area_m2),
        "extent": [float(v) for v in extent], "map_shape": list(grid.shape),
        "origin_xz": [grid.origin_x, grid.origin_z],
        "navigable_cells": int(navigable.sum()), "navigable_m2": float(navigable.sum() * grid.resolution ** 2),
        "lattice_points": int(len(fc.captures.points)), "captures": int(len(fc.captures)), "rays": int(fc.rays),
        "points_in_band": int(fc.votes.points_in_band), "explorable_cells": int(explorable.sum()),
        "occupied_cells": int((som.occupancy() > 0.5).sum()),
        "seconds": {k: round(v, 4) for k, v in seconds.items()},
        "cpu_seconds": {k: round(v, 4) for k, v in fc.cpu_seconds.items()},
    }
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
                      preset: str, up, scene_id_: str) -> Fingerprint:
    """The fingerprint of one floor's som.h5: the scene files' hashes and every setting that decides the map."""
    return Fingerprint("build-som", {"capture": settings.to_dict(), "floor": int(floor), "resolution": float(resolution),
                                     "map_size": map_size, "preset": preset, "up": up, "scene_id": scene_id_},
                       inputs)


def _previous_records(report: Path) -> dict[int, dict]:
    """Floor records of an earlier build report (for floors skipped on a re-run); {} if none or unreadable."""
    try:
        return {int(r["index"]): r for r in json.loads(report.read_text(encoding="utf-8")).get("floors", [])}
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return {}


def _with(meta: dict, fp: Fingerprint) -> dict:
    return {**meta, FINGERPRINT: fp.to_dict()}


def _floor_task(args: tuple) -> tuple[SOM, dict]:
    return _floor_job(*args)


def _floor_job(mesh: LabelledMesh, floor: Floor, settings: CaptureSettings, map_size, resolution: float, meta: dict,
               out: Path, progress: bool, desc: str, caster: SceneCaster | None = None) -> tuple[SOM, dict]:
    som, record = build_floor(mesh, floor, settings, map_size, resolution, meta, caster, progress, desc)
    t = time.perf_counter()
    write_som(out, som)
    record["seconds"]["write"] = round(time.perf_counter() - t, 4)
    return som, record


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
        raise SomgenError(None, f"--floor {floor!r} is not 'all' or a floor number", "give --floor all or --floor N") from None
    chosen = [f for f in floors if f.index == k]
    if not chosen:
        raise SomgenError(path, f"has no floor {k} (floors found: {', '.join(str(f.index) for f in floors)})",
                          "pick one of the floors found or --floor all")
    return chosen


def build_som(scene: str | os.PathLike, out_dir: str | os.PathLike, semantics=None, preset="mp3d", labels=None,
              floor="all", up: str | None = None, map_size="auto", resolution: float = 0.05,
              headings=DEFAULT_HEADINGS, camera_height: float = 1.25, hfov: float = 90.0, width: int = 128,
              height: int = 128, max_depth: float = 10.0, h_max: float = 1.5, h_obstacle: float = 0.2,
              agent_height: float = 1.5, agent_radius: float = 0.1, max_climb: float = 0.2,
              max_slope_deg: float = 45.0, lattice_step: float = LATTICE_STEP,
              max_rays_per_call: int = MAX_RAYS_PER_CALL, scene_root: str | os.PathLike | None = None,
              jobs: int = 1, overwrite: bool = False, progress: bool = True, keep_going: bool = False,
              executor=None) -> BuiltSoms:
    """Build the SOM of each floor of ``scene`` into ``out_dir/<scene>/floor_<k>/som.h5``.

    Args:
        scene: scene file (or folder holding one), any form :func:`somgen.scene.load.load_scene` reads.
        semantics, preset, labels, up: passed to the loader.
        floor: ``"all"`` or the index of one floor (0 = lowest).
        map_size: ``"auto"`` (floor extent + 1 m), ``"mp3d"`` (2001), ``"gibson"`` (961) or an int.
        headings, camera_height, hfov, width, height, max_depth, lattice_step: the captures.
        h_max, h_obstacle: the height band of DESIGN.md; agent_*: the navigable area (Habitat defaults).
        max_rays_per_call: rays per open3d call (bounds memory; the result does not depend on it).
        scene_root: folder that ``scene_id`` is relative to (default: ``<folder>/<file>``).
        jobs: floors built in parallel processes (or on ``executor``, any concurrent.futures.Executor).
        overwrite: rebuild floors whose ``som.h5`` was made from other inputs or settings (else refused).
        keep_going: build the other floors when one fails, then raise :class:`somgen.stages.TasksFailed`.

    Returns the SOMs in floor order (read back from disk for skipped floors). Raises SomgenError on
    bad input; a failed floor leaves no ``som.h5``.
    """
    from ..scene.floors import find_floors
    from ..scene.load import load_scene

    t_start = time.perf_counter()
    if not resolution > 0:
        raise SomgenError(None, f"--resolution {resolution} is not a positive cell size", "give e.g. --resolution 0.05")
    map_size = map_size_option(map_size)
    try:
        settings = CaptureSettings(lattice_step=lattice_step, headings=tuple(headings), camera_height=camera_height,
                                   hfov=hfov, width=width, height=height, max_depth=max_depth, h_max=h_max,
                                   h_obstacle=h_obstacle, max_rays_per_call=max_rays_per_call,
                                   agent={"agent_height": agent_height, "agent_radius": agent_radius,
                                          "max_climb": max_climb, "max_slope_deg": max_slope_deg})
        settings.camera  # validates image size and field of view
    except ValueError as exc:
        raise SomgenError(None, f"bad capture settings: {exc}", "see somgen build-som --help") from None
    if Path(out_dir).exists() and not Path(out_dir).is_dir():
        raise SomgenError(out_dir, "the output folder is a file", "give --out a folder")
    seconds: dict[str, float] = {}
    t = time.perf_counter()
    mesh = load_scene(scene, semantics=semantics, preset=preset, labels=labels, up=up)
    seconds["load"] = time.perf_counter() - t
    source = Path(scene) if Path(scene).is_file() else Path(mesh.report.get("path", scene))
    name = scene_name(source)
    t = time.perf_counter()
    floors = find_floors(mesh, agent_height=agent_height, max_climb=max_climb, max_slope_deg=max_slope_deg)
    chosen = _select(floors, floor, source)
    seconds["floors"] = time.perf_counter() - t
    inputs = input_hashes(mesh, source, labels, preset)
    sid = scene_id(source, scene_root)
    meta = {"scene_id": sid, "source_sha256": inputs.get(source.name) or sha256_of(source)}
    results: dict[int, tuple[SOM, dict]] = {}
    todo = []
    previous = _previous_records(layout.build_report_path(out_dir, name))
    prints = {}
    for f in chosen:
        out = som_path(out_dir, name, f.index)
        fp = floor_fingerprint(inputs, settings, f.index, resolution, map_size, mesh.preset.name,
                               mesh.report.get("up"), sid)
        prints[f.index] = fp
        complete, recorded = _recorded(out)
        if resume(out, complete, recorded, fp, overwrite):
            record = {**previous.get(int(f.index), {"index": int(f.index), "floor_y": float(f.floor_y)}), "skipped": True}
            results[f.index] = (read_som(out), {**record, FINGERPRINT: fp.digest})
        else:
            todo.append((f, out))
    t = time.perf_counter()
    serial = jobs <= 1 or len(todo) <= 1
    caster = SceneCaster(mesh) if serial and todo else None
    tasks = [(mesh, f, settings, map_size, resolution, _with(meta, prints[f.index]), out, progress,
              f"{name} floor {f.index}", caster) for f, out in todo]
    failed: TasksFailed | None = None
    try:
        built = run_tasks(_floor_task, tasks, jobs=jobs, executor=executor, desc=f"build-som {name}", unit="floor",
                          progress=progress and not serial, keep_going=keep_going,
                          labels=[f"{name} floor {f.index}" for f, _ in todo])
    except TasksFailed as exc:          # keep_going: report the floors that were built, then fail
        failed, built = exc, exc.results
    for (f, _), res in zip(todo, built):
        if res is not None:
            results[f.index] = res
    seconds["build_floors"] = time.perf_counter() - t
    seconds["total"] = time.perf_counter() - t_start
    chosen = [f for f in chosen if f.index in results]
    ordered = [results[f.index] for f in chosen]
    for f, (_, rec) in zip(chosen, ordered):
        rec[FINGERPRINT] = prints[f.index].digest
    report = {
        "scene": os.fspath(source), "scene_name": name, **meta, "form": mesh.report.get("form"),
        "files": mesh.report.get("files", []), "up": mesh.report.get("up"), "preset": mesh.preset.name,
        "faces": int(len(mesh.faces)), "faces_per_class": mesh.face_counts(),
        "unknown_labels": mesh.report.get("unknown_labels", {}),
        "floors_found": [{"index": int(f.index), "floor_y": float(f.floor_y), "area_m2": float(f.area_m2)} for f in floors],
        "floors": [rec for _, rec in ordered],
        "captures": int(sum(rec.get("captures", 0) for _, rec in ordered)),
        "rays": int(sum(rec.get("rays", 0) for _, rec in ordered)),
        "capture_settings": settings.to_dict(), "max_rays_per_call": settings.max_rays_per_call,
        "map_size": map_size, "inputs": inputs,
        "seconds": {k: round(v, 4) for k, v in seconds.items()},
    }
    report_path = layout.build_report_path(out_dir, name)
    write_text_atomic(report_path, json.dumps(report, indent=1, sort_keys=True) + "\n")
    if failed is not None:
        raise failed
    return BuiltSoms([som for som, _ in ordered], [som_path(out_dir, name, f.index) for f in chosen], report_path)
