"""The vote against a memory-bandwidth bound, on the build's own rays and hits; prints JSON.

Rays and hits: build-som's batches of the quick benchmark floor (:func:`bench_build_som.make_floor`),
cast with the captures' far limits by the default engine. ``ns_per_ray`` is :meth:`VoteAccumulator.add`'s
process CPU time per ray (one thread, so that it is the work, best of 3 interleaved rounds), for the numpy
vote (``fused=False``, the fallback and reference) and the compiled fused one, with whether their counts
are identical. The bound: a fused vote must at least
read each ray's depth and hit triangle once (8 bytes); ``bandwidth_gb_s`` is this machine's streaming
rate measured in the same run in CPU seconds (``np.add`` of two float32 arrays into a third, 12 bytes per element, one
thread; the output's pages touched first, so that page faults do not count as streaming; best of 3, the tightest
bound; ``bandwidth_runs_gb_s`` lists the 3), and ``bound_ns_per_ray`` = 8 bytes / that rate. ``runs``: the mean rays per run in
pixel order (``rays_per_run``: the same code and, for obstacle points, triangle, the runs the kernel's run path
lists; ``rays_per_merged_run``: the same code and class, once it has merged them; ``rays_per_code_run``: the same
code). ``vector_width``: rays at a time of the kernel's run path on this CPU (16: AVX-512, 8: AVX2, 1).
Usage: ``python benchmarks/bench_vote.py``.
"""
from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from bench_build_som import make_floor


def run_lengths(acc, block, caps, slices, hits, caster) -> dict:
    """Mean rays per run in each view's pixel order, as the kernel's run path meets them: a run of the same
    code (cell and obstacle flag, or out of the band / the window) and, for obstacle points, the same
    triangle (the runs it lists), or the same class (once merged); and per run of the same code alone."""
    rows, cols = acc.window.shape
    rays = code_runs = key_runs = class_runs = 0
    for sl, (t, f) in zip(slices, hits):
        batch = block.batch(caps.positions[sl])
        lo, hi, ch, drow, dcol = acc._batch_constants(batch)
        view = acc._view_constants(batch, ch)
        v = np.repeat(np.arange(batch.num_views), batch.pixels_per_view)
        ok = (t >= lo) & (t <= hi)
        d = np.where(ok, t, 0.0)
        r, c = view[v, 0] + d * drow, view[v, 1] + d * dcol
        ok &= (r >= 0) & (r < rows) & (c >= 0) & (c < cols)
        ob = ok & (view[v, 2] + d * batch.dy > acc.h_obstacle)
        code = np.where(ok, 2 * (r.astype(np.int64) * cols + c.astype(np.int64)) + ob, -1)
        key = np.where(ob, f.astype(np.int64), -1)
        cls = np.where(ob, caster.classes(f).astype(np.int64), -1)
        starts = np.diff(v) != 0
        rays += len(v)
        new_code = np.diff(code) != 0
        code_runs += batch.num_views + int(np.count_nonzero(~starts & new_code))
        key_runs += batch.num_views + int(np.count_nonzero(~starts & (new_code | (np.diff(key) != 0))))
        class_runs += batch.num_views + int(np.count_nonzero(~starts & (new_code | (np.diff(cls) != 0))))
    return {"rays_per_code_run": round(rays / code_runs, 2), "rays_per_run": round(rays / key_runs, 2),
            "rays_per_merged_run": round(rays / class_runs, 2)}


def main(argv: list[str]) -> None:
    from somgen.capture import vote_native
    from somgen.capture.camera import ViewBlock
    from somgen.capture.lattice import capture_poses
    from somgen.capture.raycast import SceneCaster, iter_batches, views_per_batch
    from somgen.capture.threads import set_threads
    from somgen.capture.views import CaptureSettings
    from somgen.capture.vote import VoteAccumulator
    from somgen.grid import MapGrid
    from somgen.scene.floors import find_floors
    from somgen.scene.navigable import floor_extent, navigable_mask

    set_threads(1)
    load = [os.getloadavg()[0]]
    mesh = make_floor(size=(8.0, 6.0), rooms=(2, 1), objects_per_room=10)
    floor = find_floors(mesh)[0]
    s = CaptureSettings()
    grid = MapGrid.fit(*floor_extent(mesh, floor), resolution=0.05, margin=1.0, size="auto")
    caps = capture_poses(grid, navigable_mask(mesh, floor, grid, **s.agent), floor.floor_y, s.camera_height,
                         s.headings, s.lattice_step)
    block = ViewBlock(s.camera, s.headings, views_per_batch(s.camera.num_pixels, len(s.headings)))
    caster = SceneCaster(mesh)
    acc = VoteAccumulator(grid, len(mesh.preset), floor.floor_y, threads=1)
    slices = list(iter_batches(len(caps), block.views_per_batch))
    hits = []
    for sl in slices:  # cast first, so that the timed loop below is the vote alone
        batch = block.batch(caps.positions[sl])
        hits.append(caster.cast(batch.rays, acc.far_limits(batch)))
    runs = run_lengths(acc, block, caps, slices, hits, caster)
    rounds: dict = {False: [], True: []}
    counts = {}
    for _ in range(3):  # the two votes interleaved, same batches
        for fused in (False, True):
            acc = VoteAccumulator(grid, len(mesh.preset), floor.floor_y, threads=1, fused=fused)
            cpu = 0.0
            for sl, (t, f) in zip(slices, hits):
                batch = block.batch(caps.positions[sl])
                c = time.process_time()
                acc.add(batch, t, f, caster.face_class)
                cpu += time.process_time() - c
            rounds[fused].append(cpu)
            counts[fused] = (acc.n_obs.copy(), acc.votes.copy(), acc.points_in_band)
    n = len(caps) * s.camera.num_pixels
    a = np.ones(1 << 24, np.float32)
    b, out = a.copy(), np.empty_like(a)
    np.add(a, b, out=out)     # the output's pages touched first: their page faults are not streaming
    rates = []
    for _ in range(3):        # best of 3: the machine's streaming rate, the tightest bound
        c = time.process_time()
        for _ in range(5):
            np.add(a, b, out=out)
        rates.append(5 * 12 * len(a) / (time.process_time() - c) / 1e9)
    bw = max(rates)
    bound = 8 / bw
    votes = {}
    for fused, name in ((False, "numpy"), (True, "fused")):
        ns = min(rounds[fused]) / n * 1e9
        votes[name] = {"ns_per_ray": round(ns, 2), "cpu_seconds": [round(x, 3) for x in rounds[fused]],
                       "ratio_to_bound": round(ns / bound, 2)}
    (o0, v0, b0), (o1, v1, b1) = counts[False], counts[True]
    load.append(os.getloadavg()[0])
    print(json.dumps({"rays": n, "engine": caster.engine.name, "votes": votes,
                      "fused_speedup": round(min(rounds[False]) / min(rounds[True]), 2),
                      "identical_counts": bool(np.array_equal(o0, o1) and np.array_equal(v0, v1) and b0 == b1),
                      "bandwidth_gb_s": round(bw, 2), "bandwidth_runs_gb_s": [round(r, 2) for r in rates],
                      "bound_ns_per_ray": round(bound, 2),
                      "points_in_band_share": round(b1 / n, 3), "runs": runs, "target_ratio_max": 4,
                      "vector_width": lib.somgen_vote_width() if (lib := vote_native.kernel()) else None,
                      "load_average": [round(x, 2) for x in load], "cpus": os.cpu_count()}, indent=1))


if __name__ == "__main__":
    main(sys.argv[1:])
