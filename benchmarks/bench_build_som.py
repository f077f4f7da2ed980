"""Benchmark of build-som's capture stage on a large, dense floor; prints one JSON object.

The scene: a 24 m x 16 m floor (384 m2) split into 12 rooms joined by doors, with ~330 furniture
boxes, every box subdivided so that the mesh has about 1M triangles. Measured, each in a fresh process
so that its peak memory (``ru_maxrss``) belongs to it alone:

1. ``timing`` (one process): :func:`somgen.som.build.build_floor` + ``write_som`` with ``map_size="auto"``,
   then the very same rays (same lattice, same batches) cast alone through open3d's
   ``RaycastingScene.cast_rays`` (the physical limit of the method), twice in turn; the best of each;
2. ``mp3d``: the same floor on a 2001 x 2001 x 43 map (``map_size="mp3d"``), built and written.

Ratios: ``capture_ratio`` = (lattice + rays + ray casting + vote + SOM assembly) / ray casting alone
(target <= 1.25), in wall-clock seconds; ``capture_cpu_ratio`` the same in process CPU seconds (all
threads), which measures the work and does not depend on what else runs on the machine;
``capture_over_its_own_raycast`` divides a build's capture seconds by the seconds of its own
``cast_rays`` calls, which alternate with the rest batch by batch (the same load for both);
``floor_ratio`` additionally counts the navigable area and the file write. Peak memory: ``ru_maxrss``
of each process (it includes generating the mesh: ``mp3d_rss_before_build_mb`` is the figure just
before building) and numpy's traced peak during the 2001 x 2001 x 43 build.

Usage: ``python benchmarks/bench_build_som.py [--quick]`` (``--quick``: a small floor, for a smoke run).
"""
from __future__ import annotations

import json
import multiprocessing as mp
import resource
import sys
import os
import queue
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np
import trimesh

from somgen import load_preset
from somgen.scene.mesh import LabelledMesh

FURNITURE = ("chair", "table", "sofa", "bed", "cabinet", "chest_of_drawers", "plant", "stool", "counter",
             "shelving", "tv_monitor", "bathtub")


def _box(lo, hi, subdivisions: int) -> trimesh.Trimesh:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    b = trimesh.creation.box(extents=hi - lo)
    b.apply_translation((lo + hi) / 2)
    for _ in range(subdivisions):
        b = b.subdivide()
    return b


def make_floor(size=(24.0, 16.0), rooms=(4, 3), objects_per_room=28, seed=0) -> LabelledMesh:
    """A furnished storey of ``rooms`` rooms over ``size`` metres, ~1M triangles at the defaults."""
    rng = np.random.default_rng(seed)
    preset = load_preset("mp3d")
    wx, wz = size
    parts: list[tuple[str, trimesh.Trimesh]] = []
    t = 0.1
    parts.append(("floor", _box((-t, -0.1, -t), (wx + t, 0.0, wz + t), 5)))
    parts.append(("ceiling", _box((-t, 2.6, -t), (wx + t, 2.7, wz + t), 5)))
    for lo, hi in (((-t, 0, -t), (wx + t, 2.6, 0)), ((-t, 0, wz), (wx + t, 2.6, wz + t)),
                   ((-t, 0, 0), (0, 2.6, wz)), ((wx, 0, 0), (wx + t, 2.6, wz))):
        parts.append(("wall", _box(lo, hi, 4)))
    nx, nz = rooms
    rx, rz = wx / nx, wz / nz
    for i in range(1, nx):  # interior walls along z, one 1 m door per room
        x = i * rx
        for k in range(nz):
            z0, z1 = k * rz, (k + 1) * rz
            door = z0 + rz / 2
            parts.append(("wall", _box((x - t / 2, 0, z0), (x + t / 2, 2.6, door - 0.5), 3)))
            parts.append(("wall", _box((x - t / 2, 0, door + 0.5), (x + t / 2, 2.6, z1), 3)))
    for k in range(1, nz):  # interior walls along x
        z = k * rz
        for i in range(nx):
            x0, x1 = i * rx, (i + 1) * rx
            door = x0 + rx / 2
            parts.append(("wall", _box((x0, 0, z - t / 2), (door - 0.5, 2.6, z + t / 2), 3)))
            parts.append(("wall", _box((door + 0.5, 0, z - t / 2), (x1, 2.6, z + t / 2), 3)))
    for i in range(nx):
        for k in range(nz):
            for _ in range(objects_per_room):
                sx, sz = rng.uniform(0.3, 1.2, 2)
                h = rng.uniform(0.3, 2.0)
                x = rng.uniform(i * rx + 0.3, (i + 1) * rx - 0.3 - sx)
                z = rng.uniform(k * rz + 0.3, (k + 1) * rz - 0.3 - sz)
                name = FURNITURE[rng.integers(len(FURNITURE))]
                parts.append((name, _box((x, 0, z), (x + sx, h, z + sz), 4)))
    verts, faces, fcls, finst, off = [], [], [], [], 0
    for j, (name, m) in enumerate(parts):
        verts.append(m.vertices)
        faces.append(m.faces + off)
        off += len(m.vertices)
        fcls.append(np.full(len(m.faces), preset.index(name)))
        finst.append(np.full(len(m.faces), j))
    return LabelledMesh(np.concatenate(verts), np.concatenate(faces), np.concatenate(fcls), np.concatenate(finst),
                        preset, report={"path": "bench-floor", "form": "generated"})


def _maxrss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _cast_alone(mesh, floor, settings, caster) -> dict:
    """The rays of the build (same lattice, same batches), cast alone: wall and CPU seconds of cast_rays."""
    from somgen.capture.camera import ViewBlock
    from somgen.capture.lattice import capture_poses
    from somgen.capture.raycast import iter_batches, views_per_batch
    from somgen.grid import MapGrid
    from somgen.scene.navigable import floor_extent, navigable_mask
    from somgen.som.build import MARGIN

    extent = floor_extent(mesh, floor)
    grid = MapGrid.fit(*extent, resolution=0.05, margin=MARGIN, size="auto")
    nav = navigable_mask(mesh, floor, grid, **settings.agent)
    caps = capture_poses(grid, nav, floor.floor_y, settings.camera_height, settings.headings, settings.lattice_step)
    p = settings.camera.num_pixels
    block = ViewBlock(settings.camera, settings.headings,
                      min(views_per_batch(p, len(settings.headings), settings.max_rays_per_call), len(caps)))
    wall = cpu = 0.0
    for sl in iter_batches(len(caps), block.views_per_batch):
        rays = block.batch(caps.positions[sl]).rays
        t, c = time.perf_counter(), time.process_time()
        caster.cast_raw(rays)
        wall += time.perf_counter() - t
        cpu += time.process_time() - c
    return {"rays": int(len(caps) * p), "wall": wall, "cpu": cpu}


def _build(mesh, floor, settings, caster, map_size: str) -> dict:
    from somgen.som.build import build_floor
    from somgen.som.io import write_som

    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        som, record = build_floor(mesh, floor, settings, map_size, caster=caster)
        t_build = time.perf_counter() - t
        t = time.perf_counter()
        write_som(Path(tmp) / "som.h5", som)
        t_write = time.perf_counter() - t
    s, c = record["seconds"], record["cpu_seconds"]
    return {"rays": record["rays"], "map_shape": list(som.data.shape), "navigable_m2": record["navigable_m2"],
            "captures": record["captures"], "stages": s, "cpu_stages": c,
            "wall": sum(s[k] for k in ("lattice", "rays", "raycast", "vote", "som")),
            "cpu": sum(c[k] for k in ("rays", "raycast", "vote")) + s["lattice"] + s["som"],
            "floor_seconds": t_build + t_write}


def _job(kind: str, quick: bool, queue) -> None:
    """``timing``: builds and casts-alone in turn, twice (load drift hits both alike); ``mp3d``: memory."""
    from somgen.capture.raycast import SceneCaster
    from somgen.capture.views import CaptureSettings
    from somgen.scene.floors import find_floors

    mesh = make_floor(size=(8.0, 6.0), rooms=(2, 1), objects_per_room=10) if quick else make_floor()
    floor = find_floors(mesh)[0]
    settings = CaptureSettings()
    caster = SceneCaster(mesh)
    out: dict = {"triangles": int(len(mesh.faces)), "floor_m2": floor.area_m2, "rss_before_build_mb": _maxrss_mb()}
    if kind == "timing":
        out["builds"], out["casts"] = [], []
        for _ in range(2):
            out["builds"].append(_build(mesh, floor, settings, caster, "auto"))
            out["casts"].append(_cast_alone(mesh, floor, settings, caster))
    else:
        tracemalloc.start()  # numpy's own peak during the build, apart from generating the mesh
        out["build"] = _build(mesh, floor, settings, caster, "mp3d")
        out["traced_peak_mb"] = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
    out["peak_rss_mb"] = _maxrss_mb()
    queue.put(out)


def _run(kind: str, quick: bool) -> dict:
    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    proc = ctx.Process(target=_job, args=(kind, quick, q))
    proc.start()
    while True:
        try:
            result = q.get(timeout=5)
            break
        except queue.Empty:
            if not proc.is_alive():
                raise SystemExit(f"the {kind} measurement failed (exit status {proc.exitcode})")
    proc.join()
    return result


def main(argv: list[str]) -> None:
    quick = "--quick" in argv
    load_before = os.getloadavg()[0]
    timing = _run("timing", quick)
    mp3d = _run("mp3d", quick)
    builds, casts = timing["builds"], timing["casts"]
    assert all(b["rays"] == c["rays"] for b, c in zip(builds, casts)), "the baseline must cast the same rays"
    best = min(builds, key=lambda b: b["wall"])
    wall_b, wall_c = min(b["wall"] for b in builds), min(c["wall"] for c in casts)
    cpu_b, cpu_c = min(b["cpu"] for b in builds), min(c["cpu"] for c in casts)
    result = {
        "triangles": timing["triangles"], "floor_m2": round(timing["floor_m2"], 1),
        "navigable_m2": round(best["navigable_m2"], 1), "captures": best["captures"], "rays": best["rays"],
        "raycast_only_seconds": round(wall_c, 3), "capture_seconds": round(wall_b, 3),
        "capture_ratio": round(wall_b / wall_c, 3),
        "raycast_only_cpu_seconds": round(cpu_c, 3), "capture_cpu_seconds": round(cpu_b, 3),
        "capture_cpu_ratio": round(cpu_b / cpu_c, 3),
        # Within one build the cast_rays calls and the rest alternate batch by batch, under the same load:
        "capture_over_its_own_raycast": round(best["wall"] / best["stages"]["raycast"], 3),
        "runs_wall_seconds": {"capture": [round(b["wall"], 3) for b in builds],
                              "raycast_only": [round(c["wall"], 3) for c in casts]},
        "floor_seconds": round(best["floor_seconds"], 3), "floor_ratio": round(best["floor_seconds"] / wall_c, 3),
        "stages_seconds": {k: round(v, 3) for k, v in best["stages"].items()},
        "cpu_stages_seconds": {k: round(v, 3) for k, v in best["cpu_stages"].items()},
        "mrays_per_second": round(best["rays"] / wall_b / 1e6, 2),
        "peak_rss_mb": round(timing["peak_rss_mb"], 1),
        "mp3d_map_shape": mp3d["build"]["map_shape"], "mp3d_floor_seconds": round(mp3d["build"]["floor_seconds"], 3),
        "mp3d_peak_rss_mb": round(mp3d["peak_rss_mb"], 1),
        "mp3d_rss_before_build_mb": round(mp3d["rss_before_build_mb"], 1),
        "mp3d_numpy_traced_peak_mb": round(mp3d["traced_peak_mb"], 1),
        "load_average": [round(load_before, 2), round(os.getloadavg()[0], 2)], "cpus": os.cpu_count(),
        "targets": {"capture_ratio_max": 1.25, "mp3d_peak_rss_mb_max": 2048},
    }
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main(sys.argv[1:])
