"""Benchmark: episodes per second for a train-sized split (the paper's MP3D train table: 58 scans,
207 floors, 4 581 881 episodes), on synthetic SOMs standing in for the scans.

Every floor is a hard link to one MP3D-sized SOM (2001 x 2001 x 43, a 30 m x 40 m house of rooms) and its
ten variant files (2001 x 2001; variants use a 2-class preset to keep set-up short: episodes read only
their attributes). ``make_episodes`` runs in a child process so that its peak memory is measured alone.

Figures (one JSON object on stdout):
- ``episodes_per_s`` and ``seconds`` of the full split (``jobs`` 1 and, if ``--jobs2``, 2);
- ``peak_rss_mb`` of that process;
- ``read_floor_s`` (the light reader: ``navigable`` + attributes) against ``read_som_s`` (the whole SOM),
  per floor, and their ratio;
- ``format_eps`` (somgen's per-floor % template + gzip member) against ``baseline_eps``
  (``json.dumps`` of a list of episode dicts + ``gzip.compress`` at level 6) on the same 81 967 episodes.
Usage: ``python benchmarks/bench_episodes.py [--quick] [--jobs2]`` (``--quick``: 8 scans only).
"""
from __future__ import annotations

import gzip
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from somgen import SOM, MapGrid, VariantInfo, load_preset, read_som, write_som
from somgen.episodes.floor import read_floor
from somgen.episodes.sample import floor_rng, sample_starts, start_mask
from somgen.episodes.splits import load_split
from somgen.episodes.write import FloorEpisodes, format_floor, scene_member
from somgen.presets import ClassSpec, Preset

SIZE = 2001
TINY = Preset("tiny", (ClassSpec("wall", "no_op", (0, 0, 0)), ClassSpec("chair", "removal", (255, 0, 0))))


def house_navigable() -> np.ndarray:
    """A 30 m x 40 m floor cut into rooms by walls with doors, centred in a 2001 x 2001 map."""
    nav = np.zeros((SIZE, SIZE), bool)
    r0, c0 = SIZE // 2 - 300, SIZE // 2 - 400
    nav[r0:r0 + 600, c0:c0 + 800] = True
    for r in range(r0 + 100, r0 + 600, 100):
        nav[r:r + 3, c0:c0 + 800] = False
        nav[r:r + 3, c0 + 40:c0 + 60] = True
    for c in range(c0 + 160, c0 + 800, 160):
        nav[r0:r0 + 600, c:c + 3] = False
        nav[r0 + 20:r0 + 600:100, c:c + 3] = True
    return nav


def make_template(folder: Path) -> None:
    folder.mkdir(parents=True)
    nav = house_navigable()
    grid = MapGrid.centred(0.0, 0.0, (SIZE, SIZE), 0.05)
    mp3d = load_preset("mp3d")
    data = np.zeros((SIZE, SIZE, len(mp3d) + 1), np.uint8)
    data[~nav, mp3d.index("wall")] = 255
    data[nav, len(mp3d)] = 255
    meta = {"floor_index": 0, "floor_height": 0.0, "scene_id": "mp3d/bench/bench.glb"}
    write_som(folder / "som.h5", SOM(data, nav, grid, mp3d, meta))
    small = np.zeros((SIZE, SIZE, 3), np.uint8)
    for k in range(10):
        v = SOM(small, nav, grid, TINY, dict(meta))
        v.variant = VariantInfo(k, 0, "som.h5", [], np.zeros((SIZE, SIZE), np.int8))
        write_som(folder / f"variant_{k:02d}.h5", v)


def link_split(root: Path, template: Path, scans: int | None) -> int:
    count = 0
    for spec in load_split("train").scans[:scans]:
        for f in spec.floors:
            folder = root / spec.scan / f"floor_{f}"
            folder.mkdir(parents=True)
            for p in template.iterdir():
                os.link(p, folder / p.name)
        count += spec.episodes
    return count


CHILD = r"""
import sys, time
from somgen.episodes.make import make_episodes
from somgen.episodes.splits import load_split
import somgen.episodes.make as mk
soms, out, jobs, scans = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
if scans:  # a prefix of the train table, as a split of its own
    split = load_split("train")
    keep = {s.scan for s in split.scans[:scans]}
    mk.load_split = lambda name: type(split)(split.name, split.dataset, split.source, split.floor_multiple,
                                             tuple(s for s in split.scans if s.scan in keep), split.totals)
t = time.perf_counter()
make_episodes("train", soms, out, progress=False, jobs=jobs)
print(time.perf_counter() - t)
"""


def run_child(soms: Path, out: Path, jobs: int, scans: int) -> tuple[float, float]:
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    result = subprocess.run([sys.executable, "-c", CHILD, str(soms), str(out), str(jobs), str(scans)],
                            capture_output=True, text=True, check=True)
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return float(result.stdout.strip().splitlines()[-1]), max(peak, before) / 1024.0


def format_comparison(template: Path) -> dict:
    fm = read_floor(template / "som.h5")
    n = 81967
    starts = sample_starts(start_mask(fm.navigable, fm.grid, 0.2), fm.grid, 0.0, n, floor_rng(0, "b", 0))
    variants = [f"b/floor_0/variant_{k:02d}.h5" for k in range(10)]
    ep = FloorEpisodes("b", "mp3d/b/b.glb", 0, "b/floor_0/som.h5", variants, starts.positions, starts.headings, 1000)
    rotations = starts.rotations
    t = time.perf_counter()
    ours = scene_member([format_floor(ep, rotations)], True)
    ours_s = time.perf_counter() - t
    t = time.perf_counter()
    eps = [{"episode_id": f"b_0_{j}", "scene_id": "mp3d/b/b.glb", "start_position": starts.positions[j].tolist(),
            "start_rotation": rotations[j].tolist(), "goals": [],
            "info": {"floor": 0, "variant": j % 10, "som_path": "b/floor_0/som.h5",
                     "manipulated_map_path": variants[j % 10], "time_budget": 1000, "scene": "b",
                     "heading": float(starts.headings[j])}} for j in range(n)]
    base = gzip.compress(json.dumps({"episodes": eps}).encode(), compresslevel=6)
    base_s = time.perf_counter() - t
    return {"format_eps": round(n / ours_s), "baseline_eps": round(n / base_s),
            "format_speedup": round(base_s / ours_s, 2),
            "bytes_per_episode": round(len(ours) / n, 1), "baseline_bytes_per_episode": round(len(base) / n, 1)}


def main() -> None:
    quick = "--quick" in sys.argv
    scans = 8 if quick else 0
    with tempfile.TemporaryDirectory(prefix="bench_episodes.") as tmp:
        tmp = Path(tmp)
        t = time.perf_counter()
        make_template(tmp / "template")
        setup_s = time.perf_counter() - t
        total = link_split(tmp / "soms", tmp / "template", scans or None)
        t = time.perf_counter()
        read_floor(tmp / "template" / "som.h5")
        light = time.perf_counter() - t
        t = time.perf_counter()
        read_som(tmp / "template" / "som.h5")
        full = time.perf_counter() - t
        figures = {"split": "train" + (" (first 8 scans)" if quick else ""), "episodes": total,
                   "floors": sum(1 for _ in (tmp / "soms").glob("*/floor_*")), "setup_s": round(setup_s, 1),
                   "read_floor_s": round(light, 3), "read_som_s": round(full, 3),
                   "read_ratio": round(full / light, 1)}
        figures.update(format_comparison(tmp / "template"))
        for jobs in ([1, 2] if "--jobs2" in sys.argv else [1]):
            out = tmp / f"out{jobs}" / "train" / "train.json.gz"
            seconds, peak = run_child(tmp / "soms", out, jobs, scans)
            size = sum(p.stat().st_size for p in out.parent.rglob("*.json.gz"))
            figures[f"jobs{jobs}"] = {"seconds": round(seconds, 1), "episodes_per_s": round(total / seconds),
                                      "peak_rss_mb": round(peak), "output_mb": round(size / 2**20, 1)}
        figures["target"] = "4.5 M episodes < 300 s, < 1024 MB"
        print(json.dumps(figures))


if __name__ == "__main__":
    main()
