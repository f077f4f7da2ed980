"""Benchmark of the whole build-som process against ray casting alone; prints one JSON object.

The scene: a 24 m x 16 m floor (384 m2) split into 12 rooms joined by doors, with ~330 furniture
boxes, every box subdivided so that the mesh has about 1.1 M triangles (``--detail 1``: 4.4 M), written as
a GLB of named nodes. Measured, in ``--rounds`` interleaved rounds (default 5; medians and spread reported)
after one warm-up round of each side that is not counted (``--quick``: none; on a virtual machine whose idle
memory goes back to the host, the first process to touch it again pays up to 1 CPU s more at 4.4 M triangles):

1. ``cli``: the whole process ``somgen build-som scene.glb`` (interpreter start, imports, load, floors,
   BVH, navigable area, captures, vote, write), wall and CPU seconds (the child's own rusage; CPU = user +
   system, both also given: system time is mostly page faults) and its peak memory (``ru_maxrss``), with the
   stage seconds of its build report (medians over the rounds);
2. ``raycast``: a process that reads the same scene and builds the floor the same way (the same lattice and
   coverage views, batches and far limits: the very same rays), timing only the engine's BVH and casts,
   with the same engine and threads.

``ratio_wall`` / ``ratio_cpu`` = whole process / casting alone (``..._with_bvh``: the BVH counted once on
the casting side too). The engine is the one ``auto`` picks (``--engine`` to choose).

``vote_cpu_seconds`` is the vote's own CPU (the build report's), and ``ratio_cpu_without_vote`` the ratio
with it taken out, so that the ratio can be re-measured when the vote changes.

Usage: ``python benchmarks/bench_build_som.py [--quick] [--detail 0,1] [--rounds K] [--engine E] [--jobs J]``
(``--detail``: the sizes to run, default both, 1.1 M and 4.4 M triangles; ``--quick``: a small floor, for a
smoke run).
"""
from __future__ import annotations

import compileall
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import trimesh

from somgen import load_preset
from somgen.scene.mesh import LabelledMesh

FURNITURE = ("chair", "table", "sofa", "bed", "cabinet", "chest_of_drawers", "plant", "stool", "counter",
             "shelving", "tv_monitor", "bathtub")
SRC = str(Path(__file__).resolve().parent.parent / "src")


def _box(lo, hi, subdivisions: int) -> trimesh.Trimesh:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    b = trimesh.creation.box(extents=hi - lo)
    b.apply_translation((lo + hi) / 2)
    for _ in range(subdivisions):
        b = b.subdivide()
    return b


def make_floor(size=(24.0, 16.0), rooms=(4, 3), objects_per_room=28, seed=0, detail: int = 0) -> LabelledMesh:
    """A furnished storey of ``rooms`` rooms over ``size`` metres, ~1.1 M triangles at the defaults
    (each extra ``detail`` subdivides every box once more: 4 x the triangles, the same shapes)."""
    rng = np.random.default_rng(seed)
    preset = load_preset("mp3d")
    wx, wz = size
    parts: list[tuple[str, trimesh.Trimesh]] = []
    t = 0.1
    parts.append(("floor", _box((-t, -0.1, -t), (wx + t, 0.0, wz + t), 5 + detail)))
    parts.append(("ceiling", _box((-t, 2.6, -t), (wx + t, 2.7, wz + t), 5 + detail)))
    for lo, hi in (((-t, 0, -t), (wx + t, 2.6, 0)), ((-t, 0, wz), (wx + t, 2.6, wz + t)),
                   ((-t, 0, 0), (0, 2.6, wz)), ((wx, 0, 0), (wx + t, 2.6, wz))):
        parts.append(("wall", _box(lo, hi, 4 + detail)))
    nx, nz = rooms
    rx, rz = wx / nx, wz / nz
    for i in range(1, nx):  # interior walls along z, one 1 m door per room
        x = i * rx
        for k in range(nz):
            z0, z1 = k * rz, (k + 1) * rz
            door = z0 + rz / 2
            parts.append(("wall", _box((x - t / 2, 0, z0), (x + t / 2, 2.6, door - 0.5), 3 + detail)))
            parts.append(("wall", _box((x - t / 2, 0, door + 0.5), (x + t / 2, 2.6, z1), 3 + detail)))
    for k in range(1, nz):  # interior walls along x
        z = k * rz
        for i in range(nx):
            x0, x1 = i * rx, (i + 1) * rx
            door = x0 + rx / 2
            parts.append(("wall", _box((x0, 0, z - t / 2), (door - 0.5, 2.6, z + t / 2), 3 + detail)))
            parts.append(("wall", _box((door + 0.5, 0, z - t / 2), (x1, 2.6, z + t / 2), 3 + detail)))
    for i in range(nx):
        for k in range(nz):
            for _ in range(objects_per_room):
                sx, sz = rng.uniform(0.3, 1.2, 2)
                h = rng.uniform(0.3, 2.0)
                x = rng.uniform(i * rx + 0.3, (i + 1) * rx - 0.3 - sx)
                z = rng.uniform(k * rz + 0.3, (k + 1) * rz - 0.3 - sz)
                name = FURNITURE[rng.integers(len(FURNITURE))]
                parts.append((name, _box((x, 0, z), (x + sx, h, z + sz), 4 + detail)))
    verts, faces, fcls, finst, off = [], [], [], [], 0
    for j, (name, m) in enumerate(parts):
        verts.append(m.vertices)
        faces.append(m.faces + off)
        off += len(m.vertices)
        fcls.append(np.full(len(m.faces), preset.index(name)))
        finst.append(np.full(len(m.faces), j))
    return LabelledMesh(np.concatenate(verts), np.concatenate(faces), np.concatenate(fcls), np.concatenate(finst),
                        preset, report={"path": "bench-floor", "form": "generated"})


def write_glb(mesh: LabelledMesh, path: Path) -> Path:
    """The mesh as a GLB, one node per instance named after its class (how build-som reads labels)."""
    scene = trimesh.Scene()
    for inst in np.unique(mesh.face_instance):
        sel = mesh.face_instance == inst
        used, faces = np.unique(mesh.faces[sel], return_inverse=True)
        name = mesh.preset.names[int(mesh.face_class[sel][0])]
        scene.add_geometry(trimesh.Trimesh(mesh.vertices[used], faces.reshape(-1, 3), process=False),
                           node_name=f"{name}_{inst}", geom_name=f"{name}_{inst}")
    scene.export(path)
    return path


def _arg(argv, name, default):
    return type(default)(argv[argv.index(name) + 1]) if name in argv else default


def _child(cmd: list[str], src: str = SRC) -> dict:
    """Run ``cmd`` with the sources ``src`` (default: this checkout's) first on the path; its wall seconds and
    stdout."""
    env = {**os.environ, "PYTHONPATH": src + os.pathsep + os.environ.get("PYTHONPATH", "")}
    t = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t
    if proc.returncode:
        raise SystemExit(f"{' '.join(cmd)} failed: {proc.stderr.strip()[-500:]}")
    return {"wall": wall, "out": proc.stdout}


def _timed(cmd: list[str], src: str = SRC) -> dict:
    """``cmd`` run under this script's ``--rusage`` wrapper, which reports the child's own resource use."""
    res = _child([sys.executable, __file__, "--rusage", *cmd], src)
    return json.loads(res["out"].strip().splitlines()[-1])


def rusage_wrapper(cmd: list[str]) -> None:
    """Run ``cmd`` and print its own wall seconds and rusage as JSON (cpu = user + system; peak RSS in MB):
    the wrapper's own start (this script imports trimesh to make floors) is not the command's."""
    t = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    _, err = proc.communicate()
    wall = time.perf_counter() - t
    if proc.returncode:
        sys.stderr.write(err)
        raise SystemExit(proc.returncode)
    import resource

    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    print(json.dumps({"wall": wall, "cpu": ru.ru_utime + ru.ru_stime, "user": ru.ru_utime, "system": ru.ru_stime,
                      "peak_rss_mb": ru.ru_maxrss / 1024.0}))


class _TimedCaster:
    """A :class:`~somgen.capture.raycast.SceneCaster` whose casts are timed (wall, process CPU) and counted."""

    def __init__(self, inner) -> None:
        self.inner, self.wall, self.cpu, self.rays = inner, 0.0, 0.0, 0
        self.far_limits, self.face_class = inner.far_limits, inner.face_class
        self.makes_rays = inner.makes_rays

    def __getattr__(self, name: str):
        return getattr(self.inner, name)  # everything else of the SceneCaster (classes, num_faces, ...)

    def _timed(self, n: int, call):
        t, c = time.perf_counter(), time.process_time()
        out = call()
        self.wall += time.perf_counter() - t
        self.cpu += time.process_time() - c
        self.rays += n
        return out

    def cast(self, rays, tfar=None):
        return self._timed(len(rays), lambda: self.inner.cast(rays, tfar))

    def cast_batch(self, batch, tfar=None):
        """A batch of views, with the engine's own ray making where it makes rays (the packet kernel)."""
        return self._timed(batch.num_views * batch.pixels_per_view, lambda: self.inner.cast_batch(batch, tfar))


def cast_alone(scene: str, engine: str, threads: int | None) -> None:
    """Child: the build's own casts for ``scene``'s floor 0 (the same lattice and coverage views, batches and
    far limits, as :func:`somgen.som.build.build_floor` makes them), timed alone; prints JSON seconds (BVH, casts)."""
    import resource

    from somgen.capture.raycast import SceneCaster
    from somgen.capture.threads import set_threads
    from somgen.scene.floors import find_floors
    from somgen.scene.load import load_scene
    from somgen.scene.navigable import mesh_caster
    from somgen.som.build import build_floor

    set_threads(threads)
    mesh = load_scene(scene)
    t, c = time.perf_counter(), time.process_time()
    mesh_caster(mesh, engine)  # the one BVH of the scene, by the engine asked for (floors, navigable area and captures share it), timed
    bvh_wall, bvh_cpu = time.perf_counter() - t, time.process_time() - c
    floor = find_floors(mesh)[0]
    caster = _TimedCaster(SceneCaster(mesh, engine, threads))
    build_floor(mesh, floor, caster=caster, engine=engine)
    print(json.dumps({"rays": caster.rays, "wall": caster.wall, "cpu": caster.cpu, "bvh_wall": bvh_wall,
                      "bvh_cpu": bvh_cpu, "engine": caster.inner.engine.name,
                      "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}))


def _stage_medians(reports: list[dict], key: str) -> dict[str, float]:
    """Per stage of the build reports (scene-wide, then floor 0's as ``floor_<stage>``), the median over the rounds."""
    rows = [{**{k: v for k, v in r.get(key, {}).items() if k != "build_floors"},
             **{f"floor_{k}": v for k, v in r["floors"][0].get(key, {}).items()}} for r in reports]
    return {k: round(statistics.median(row[k] for row in rows if k in row), 4) for k in rows[0]}


def _stats(xs: list[float]) -> dict:
    return {"median": round(statistics.median(xs), 3), "min": round(min(xs), 3), "max": round(max(xs), 3)}


def measure(detail: int, quick: bool, rounds: int, engine: str, jobs: int, threads: int | None,
            warmup: bool = True) -> dict:
    """The figures of the module docstring for one size of the benchmark floor."""
    load = [os.getloadavg()[0]]
    mesh = make_floor(size=(8.0, 6.0), rooms=(2, 1), objects_per_room=10, detail=detail) if quick \
        else make_floor(detail=detail)
    with tempfile.TemporaryDirectory() as tmp:
        glb = write_glb(mesh, Path(tmp) / "bench.glb")
        del mesh
        extra = ["--threads", str(threads)] if threads else []
        cli = [sys.executable, "-m", "somgen.cli", "--quiet", "build-som", str(glb), "--out", str(Path(tmp) / "out"),
               "--overwrite", "--engine", engine, "--jobs", str(jobs), *extra]
        alone = [sys.executable, __file__, "--cast-alone", str(glb), engine, str(threads or 0)]
        runs, casts, reports = [], [], []
        if warmup:  # one round of each side first, not counted: the pages a first process touches cost most
            _timed(cli)
            _child(alone)
        for _ in range(rounds):  # interleaved: load drift hits both sides alike
            runs.append(_timed(cli))
            reports.append(json.loads((Path(tmp) / "out" / "bench" / "build_report.json").read_text()))
            res = _child(alone)
            casts.append(json.loads(res["out"].strip().splitlines()[-1]))
    load.append(os.getloadavg()[0])
    rep = reports[len(reports) // 2]
    floor = rep["floors"][0]
    wall, cpu = [r["wall"] for r in runs], [r["cpu"] for r in runs]
    cwall, ccpu = [c["wall"] for c in casts], [c["cpu"] for c in casts]
    bwall, bcpu = [c["wall"] + c["bvh_wall"] for c in casts], [c["cpu"] + c["bvh_cpu"] for c in casts]
    vote = [r["floors"][0]["cpu_seconds"].get("vote", 0.0) for r in reports]
    med = statistics.median
    return {
        "triangles": rep["faces"], "engine": engine, "jobs": jobs, "threads": rep.get("threads"),
        "floor_m2": round(floor["area_m2"], 1), "navigable_m2": round(floor["navigable_m2"], 1),
        "captures": floor["captures"], "rays": rep["rays"], "raycast_rays": casts[0]["rays"],
        "map_shape": floor["map_shape"], "rounds": rounds,
        "process_wall_seconds": _stats(wall), "process_cpu_seconds": _stats(cpu),
        "process_user_seconds": _stats([r["user"] for r in runs]),
        "process_system_seconds": _stats([r["system"] for r in runs]),
        "raycast_wall_seconds": _stats(cwall), "raycast_cpu_seconds": _stats(ccpu),
        "bvh_wall_seconds": _stats([c["bvh_wall"] for c in casts]),
        "bvh_cpu_seconds": _stats([c["bvh_cpu"] for c in casts]),
        "ratio_wall": round(med(wall) / med(cwall), 3), "ratio_cpu": round(med(cpu) / med(ccpu), 3),
        "ratio_wall_with_bvh": round(med(wall) / med(bwall), 3), "ratio_cpu_with_bvh": round(med(cpu) / med(bcpu), 3),
        # the vote (capture/vote.py) apart, to re-measure the ratio when its compiled form lands
        "vote_cpu_seconds": _stats(vote),
        "ratio_cpu_without_vote": round((med(cpu) - med(vote)) / med(ccpu), 3),
        "mrays_per_core_s_casting": round(casts[0]["rays"] / med(ccpu) / 1e6, 2),
        "stage_seconds": _stage_medians(reports, "seconds"),
        "stage_cpu_seconds": _stage_medians(reports, "cpu_seconds"),
        "peak_rss_mb": _stats([r["peak_rss_mb"] for r in runs]),
        "raycast_peak_rss_mb": round(med([c["peak_rss_mb"] for c in casts]), 1),
        "load_average": [round(x, 2) for x in load], "cpus": os.cpu_count(), "warmup_round": warmup,
        "targets": {"ratio_max": 1.3, "peak_rss_mb_max": 2048},
    }


def main(argv: list[str]) -> None:
    from somgen.capture.engines import resolve

    quick = "--quick" in argv
    details = [int(d) for d in str(_arg(argv, "--detail", "0,1")).split(",")]
    rounds = _arg(argv, "--rounds", 1 if quick else 5)
    engine = resolve(_arg(argv, "--engine", "auto"))
    jobs = _arg(argv, "--jobs", 1)
    threads = _arg(argv, "--threads", 0) or None
    # somgen's bytecode, made once: a process that compiles its sources each run (PYTHONDONTWRITEBYTECODE=1,
    # as on some CI machines) spends 0.1-0.15 s on it, which no installed somgen does.
    compileall.compile_dir(str(Path(SRC) / "somgen"), quiet=1)
    result = {f"detail_{d}": measure(d, quick, rounds, engine, jobs, threads, not quick) for d in details}
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    if sys.argv[1:2] == ["--rusage"]:
        rusage_wrapper(sys.argv[2:])
    elif sys.argv[1:2] == ["--cast-alone"]:
        cast_alone(sys.argv[2], sys.argv[3], int(sys.argv[4]) or None)
    else:
        main(sys.argv[1:])
