"""Ray engines side by side on the same rays: the build's own rays of the benchmark floor; prints JSON.

The floor is :func:`bench_build_som.make_floor` (about 1.1 M triangles); the rays are those build-som
casts for it (same lattice, headings, image size and batches), ``--rays`` of them (default 8.4 M, batches
taken evenly across the floor). Each engine is built once (BVH seconds reported apart) and casts every
batch, in ``--rounds`` interleaved rounds (the median is reported, with the spread): without far limits,
and, where the engine has them, with the captures' per-ray far limits at the band exit. ``mrays_per_core_s``
is rays / process CPU seconds (all threads), ``mrays_per_s`` rays / wall seconds. Agreement: the share of
rays whose hit triangle equals open3d's (unclipped), and for clipped casts the share of rays whose
in-band vote (hit inside the band, same triangle) equals open3d's.

Usage: ``python benchmarks/bench_raycast.py [--quick] [--rays N] [--rounds K] [--threads T]``.
"""
from __future__ import annotations

import json
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from bench_build_som import make_floor


def _arg(argv, name, default):
    return type(default)(argv[argv.index(name) + 1]) if name in argv else default


def build_rays(mesh, max_rays: int):
    """The build's batches of the floor (RayBatch list, evenly chosen) and the vote accumulator's far limits."""
    from somgen.capture.camera import ViewBlock
    from somgen.capture.lattice import capture_poses
    from somgen.capture.raycast import iter_batches, views_per_batch
    from somgen.capture.views import CaptureSettings
    from somgen.capture.vote import VoteAccumulator
    from somgen.grid import MapGrid
    from somgen.scene.floors import find_floors
    from somgen.scene.navigable import floor_extent, navigable_mask
    from somgen.som.build import MARGIN

    floor = find_floors(mesh)[0]
    s = CaptureSettings()
    grid = MapGrid.fit(*floor_extent(mesh, floor), resolution=0.05, margin=MARGIN, size="auto")
    nav = navigable_mask(mesh, floor, grid, **s.agent)
    caps = capture_poses(grid, nav, floor.floor_y, s.camera_height, s.headings, s.lattice_step)
    p = s.camera.num_pixels
    per = views_per_batch(p, len(s.headings), s.max_rays_per_call)
    slices = list(iter_batches(len(caps), per))
    keep = max(1, min(len(slices), max_rays // (per * p) or 1))
    chosen = [slices[i] for i in np.linspace(0, len(slices) - 1, keep).round().astype(int)]
    acc = VoteAccumulator(grid, len(mesh.preset), floor.floor_y, s.h_max, s.h_obstacle, s.h_min, s.max_depth)
    out = []
    for sl in chosen:
        block = ViewBlock(s.camera, s.headings, per)
        b = block.batch(caps.positions[sl])
        lo, hi = acc._batch_constants(b)[:2]
        out.append((b.rays.copy(), acc.far_limits(b), lo, hi, b.origins.copy(), block.cycle.copy(), p))
    return out, int(len(caps) * p)


def main(argv: list[str]) -> None:
    from somgen.capture.engines import ENGINES, OPT_IN, available, make_caster

    quick = "--quick" in argv
    rounds = _arg(argv, "--rounds", 1 if quick else 3)
    threads = _arg(argv, "--threads", 0) or None
    load = [os.getloadavg()[0]]
    mesh = make_floor(size=(8.0, 6.0), rooms=(2, 1), objects_per_room=10) if quick else make_floor()
    batches, floor_rays = build_rays(mesh, _arg(argv, "--rays", 1 << 20 if quick else 8 << 20))
    n = sum(len(b[0]) for b in batches)
    engines = [e for e in (*reversed(ENGINES), *OPT_IN) if available(e)]   # embree-native: Embree's own ISA
    # Variants of the packet kernel, on the same rays: the other packet width, Embree's high-quality BVH, its
    # incoherent traversal.
    variants = {}
    if "embree-packet" in engines:
        from somgen.capture.engines.packet import PacketCaster, packet_width

        other = 16 if packet_width() == 8 else 8
        variants = {f"embree-packet/{other}": lambda: PacketCaster(mesh.vertices, mesh.faces, threads, width=other),
                    "embree-packet/high": lambda: PacketCaster(mesh.vertices, mesh.faces, threads, quality=2),
                    "embree-packet/incoherent": lambda: PacketCaster(mesh.vertices, mesh.faces, threads, coherent=False)}
    casters, build = {}, {}
    for e in engines + list(variants):
        t, c = time.perf_counter(), time.process_time()
        casters[e] = variants[e]() if e in variants else make_caster(mesh.vertices, mesh.faces, e, threads)
        build[e] = {"wall": time.perf_counter() - t, "cpu": time.process_time() - c}
    # (caster, far limits, rays made by the engine from origins and directions: Caster.cast_views)
    modes = [(e, False, False) for e in engines] + [(e, True, False) for e in engines if casters[e].far_limits]
    modes += [(e, True, True) for e in engines if casters[e].makes_rays] + [(e, True, False) for e in variants]
    runs: dict = {m: [] for m in modes}
    results: dict = {}
    for _ in range(rounds):
        for e, clip, views in modes:
            wall = cpu = 0.0
            hits = []
            for rays, far, _lo, _hi, origins, cycle, p in batches:
                t, c = time.perf_counter(), time.process_time()
                if views:
                    hits.append(casters[e].cast_views(origins, cycle, p, far))
                else:
                    hits.append(casters[e].cast(rays, far if clip else None))
                wall += time.perf_counter() - t
                cpu += time.process_time() - c
            runs[(e, clip, views)].append((wall, cpu))
            results[(e, clip, views)] = hits
    ref = results[("open3d", False, False)]

    def agreement(hits, clip: bool) -> float:
        same = 0
        for (t, prim), (t0, prim0), (_r, _f, lo, hi, *_) in zip(hits, ref, batches):
            if clip:  # the vote sees (in band?, triangle if in band)
                a, b = (t >= lo) & (t <= hi), (t0 >= lo) & (t0 <= hi)
                same += int(np.count_nonzero((a == b) & (~a | (prim == prim0))))
            else:
                same += int(np.count_nonzero(prim == prim0))
        return same / n

    table = []
    base_cpu = statistics.median(c for _, c in runs[("open3d", False, False)])
    for e, clip, views in modes:
        walls, cpus = [w for w, _ in runs[(e, clip, views)]], [c for _, c in runs[(e, clip, views)]]
        mw, mc = statistics.median(walls), statistics.median(cpus)
        table.append({"engine": e, "far_limits": clip, "rays_made_in_engine": views, "mrays_per_core_s": round(n / mc / 1e6, 2),
                      "mrays_per_s": round(n / mw / 1e6, 2), "cpu_seconds": round(mc, 3), "wall_seconds": round(mw, 3),
                      "cpu_spread": [round(min(cpus), 3), round(max(cpus), 3)],
                      "wall_spread": [round(min(walls), 3), round(max(walls), 3)],
                      "speed_vs_open3d_cpu": round(base_cpu / mc, 2),
                      "hit_agreement": round(agreement(results[(e, clip, views)], clip), 6),
                      "bvh_seconds": round(build[e]["wall"], 3), "bvh_cpu_seconds": round(build[e]["cpu"], 3)})
    load.append(os.getloadavg()[0])
    print(json.dumps({"triangles": len(mesh.faces), "rays": n, "floor_rays": floor_rays, "rounds": rounds,
                      "threads": threads or os.cpu_count(), "engines": table,
                      "load_average": [round(x, 2) for x in load], "cpus": os.cpu_count()}, indent=1))


if __name__ == "__main__":
    main(sys.argv[1:])
