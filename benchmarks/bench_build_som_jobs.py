"""build-som ``--jobs 1`` against ``--jobs 2`` on 4 scenes (two-storey synthetic houses); prints JSON.

One command builds all four scenes (``somgen build-som a.glb b.glb c.glb d.glb``). The rule of
:mod:`somgen.som.jobs` decides what ``--jobs 2`` does (reported as ``plan``): with several scenes, the scenes
go to two worker processes, each building whole scenes (one load and one BVH per scene, as ``--jobs 1``)
with half of the cores' threads, so no work is done twice and the cores are never oversubscribed. The two
settings run interleaved, ``--rounds`` times, whole processes timed (wall and CPU, peak memory); the maps
must be identical. Usage: ``python benchmarks/bench_build_som_jobs.py [--quick] [--rounds K]``.
"""
from __future__ import annotations

import json
import os
import statistics
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from bench_build_som import _arg, _stats, _timed


def main(argv: list[str]) -> None:
    from dataclasses import asdict

    from somgen.scene.synth import synth_house
    from somgen.som.jobs import plan_jobs

    quick = "--quick" in argv
    rounds = _arg(argv, "--rounds", 1 if quick else 3)
    size = "48x48" if quick else "128x128"
    load = [os.getloadavg()[0]]
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        scenes = [str(synth_house(seed, storeys=2, out=root / f"h{seed}" / f"h{seed}.glb").path) for seed in range(4)]
        runs: dict[int, list] = {1: [], 2: []}
        for _ in range(rounds):
            for jobs in (1, 2):
                cmd = [sys.executable, "-m", "somgen.cli", "--quiet", "build-som", *scenes, "--out",
                       str(root / f"out{jobs}"), "--overwrite", "--jobs", str(jobs), "--image-size", size]
                runs[jobs].append(_timed(cmd))
        same = all((root / "out1" / f"h{s}" / f"floor_{k}" / "som.h5").read_bytes()
                   == (root / "out2" / f"h{s}" / f"floor_{k}" / "som.h5").read_bytes() for s in range(4) for k in (0, 1))
    load.append(os.getloadavg()[0])
    med = {j: statistics.median(r["wall"] for r in runs[j]) for j in runs}
    cpu = {j: statistics.median(r["cpu"] for r in runs[j]) for j in runs}
    print(json.dumps({
        "scenes": 4, "floors": 8, "image_size": size, "rounds": rounds, "identical_maps": same,
        "plan": {f"jobs_{j}": asdict(plan_jobs(j, 4, 1)) for j in runs},
        "rounds_wall_seconds": {f"jobs_{j}": [round(r["wall"], 2) for r in runs[j]] for j in runs},
        "rounds_cpu_seconds": {f"jobs_{j}": [round(r["cpu"], 2) for r in runs[j]] for j in runs},
        **{f"jobs_{j}": {"wall_seconds": _stats([r["wall"] for r in runs[j]]),
                         "cpu_seconds": _stats([r["cpu"] for r in runs[j]]),
                         "peak_rss_mb": round(max(r["peak_rss_mb"] for r in runs[j]), 1)} for j in runs},
        "speedup_wall": round(med[1] / med[2], 3), "cpu_ratio": round(cpu[2] / cpu[1], 3),
        "load_average": [round(x, 2) for x in load], "cpus": os.cpu_count(),
        "target": "jobs_2 wall <= jobs_1 wall"}, indent=1))


if __name__ == "__main__":
    main(sys.argv[1:])
