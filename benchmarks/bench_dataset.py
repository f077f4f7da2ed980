"""Benchmark ``somgen dataset`` end to end on 8 synthetic scenes of mixed sizes (1 and 2 storeys).

Runs the same dataset three times into fresh folders, in one process: ``--jobs 1``, ``--jobs 2`` (local
processes) and a 2-worker Dask LocalCluster; prints one JSON object with wall times, speedups against
``--jobs 1``, the peak memory of the parent and of the largest worker, whether the three outputs are
byte-identical, and the extrapolation to MP3D's 90 scans on 16 cores (from the per-scene CPU time measured
here, assuming the per-scene work scales with floor area as on these houses).

    python benchmarks/bench_dataset.py [--scenes 8] [--image-size 64]
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import resource
import tempfile
import time
from pathlib import Path

from somgen.dataset import DatasetSettings, SceneSpec, build_dataset
from somgen.scene.synth import synth_house

#: MP3D's 90 scans have about 2.3 floors each and floors ~4 x the area of these synthetic floors.
MP3D_SCANS = 90


def digests(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted([*root.rglob("*.h5"), *root.rglob("*.json.gz")])}


def children_peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenes", type=int, default=8)
    ap.add_argument("--image-size", type=int, default=64)
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="somgen-bench-dataset-"))
    specs = []
    for k in range(args.scenes):
        path = tmp / "scenes" / f"house{k}" / f"house{k}.glb"
        synth_house(seed=100 + k, storeys=1 + (k % 2), out=path)
        specs.append(SceneSpec(path=str(path)))
    settings = DatasetSettings(variants=10, seed=0, episodes_per_floor=10, lattice_step=0.5, image_size=args.image_size)
    runs = {}
    outputs = {}
    for name, kw in (("jobs1", {"jobs": 1}), ("jobs2", {"jobs": 2}), ("dask2", {"jobs": 2, "executor": "dask"})):
        root = tmp / name
        cpu0 = os.times()
        t0 = time.perf_counter()
        manifest = build_dataset(specs, root, settings, progress=False, **kw)
        wall = time.perf_counter() - t0
        cpu1 = os.times()
        cpu = (cpu1.user - cpu0.user) + (cpu1.system - cpu0.system) + (cpu1.children_user - cpu0.children_user) \
            + (cpu1.children_system - cpu0.children_system)
        runs[name] = {"wall_s": round(wall, 2), "cpu_s_local": round(cpu, 2), "floors": manifest["counts"]["floors"],
                      "variants": manifest["counts"]["variants"], "episodes": manifest["counts"]["episodes"],
                      "peak_worker_mb": round(children_peak_mb(), 1)}
        outputs[name] = digests(root)
    base = runs["jobs1"]["wall_s"]
    for r in runs.values():
        r["speedup_vs_jobs1"] = round(base / r["wall_s"], 3)
    per_scene = base / args.scenes
    load = os.getloadavg()
    print(json.dumps({
        "benchmark": "dataset", "scenes": args.scenes, "image_size": args.image_size, "runs": runs,
        "identical_outputs": outputs["jobs1"] == outputs["jobs2"] == outputs["dask2"],
        "parent_peak_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1),
        "extrapolation": {"mp3d_scans": MP3D_SCANS, "cores": 16,
                          "assumption": "per-scene time of the jobs1 run x 4 (MP3D floors are ~4x these) x 2.3 floors/scan "
                                        "/ 1.5 floors per scene here, scenes spread over 16 single-threaded workers",
                          "hours": round(MP3D_SCANS * per_scene * 4 * 2.3 / 1.5 / 16 / 3600, 2)},
        "load_average": [round(x, 2) for x in load],
    }, indent=1))


if __name__ == "__main__":
    main()
