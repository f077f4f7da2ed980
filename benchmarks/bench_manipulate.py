"""Benchmark ``somgen manipulate`` on an MP3D-sized SOM (2001 x 2001 x 43, a few hundred objects).

Prints one JSON object: seconds per variant split into labelling (once per floor), placement search and
writing; the labelling time against a bare ``cv2.connectedComponentsWithAlgorithm`` over the same
channels; and the wall time of ten variants with ``--jobs 2``. ``--scaling`` prints instead ten variants
at about 64 / 226 / 951 / 2,102 objects on one 3001 x 3001 map (the house growing with them), with ratios
to the smallest; ``--density`` ten variants of one 576-room house holding 200 and 2,000 objects.

    python benchmarks/bench_manipulate.py [WORK_DIR]
    python benchmarks/bench_manipulate.py --scaling
    python benchmarks/bench_manipulate.py --density
"""
from __future__ import annotations

import json
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from somgen import SOM, MapGrid, load_preset, write_som
from somgen.manipulation.objects import content_bbox, find_objects, tau_threshold
from somgen.manipulation.variants import make_variant, manipulate_files, prepare_floor

PRESET = load_preset("mp3d")
C = len(PRESET)
MOVABLE = ["chair", "table", "cabinet", "sofa", "bed", "chest_of_drawers", "plant", "toilet", "stool",
           "tv_monitor", "bathtub", "counter", "shelving", "seating", "furniture", "appliances"]


def mp3d_like_floor(seed: int = 0, rooms: int = 8, room_cells: int = 100, n: int = 2001,
                    max_objects: int | None = None) -> SOM:
    """An n x n map holding a rooms x rooms grid of 5 m rooms with doors and ~5 objects per room.

    ``max_objects``: furnish rooms in a seeded random order until the house holds that many objects (the
    same house with fewer objects; the others stay empty).
    """
    rng = np.random.default_rng(seed)
    d = np.zeros((n, n, C + 1), np.uint8)
    side = rooms * room_cells
    o = (n - side) // 2
    d[o:o + side + 4, o:o + side + 4, C] = 255
    wall, door = PRESET.index("wall"), PRESET.index("door")
    for i in range(rooms + 1):
        a = o + i * room_cells
        d[a:a + 4, o:o + side + 4, wall] = 235
        d[o:o + side + 4, a:a + 4, wall] = 235
    for i in range(rooms):
        for j in range(1, rooms):
            for horizontal in (True, False):
                start = o + i * room_cells + int(rng.integers(15, room_cells - 35))
                a = o + j * room_cells
                rows, cols = (slice(a, a + 4), slice(start, start + 18)) if horizontal else \
                             (slice(start, start + 18), slice(a, a + 4))
                d[rows, cols, wall] = 0
                d[rows, cols, door][:2] = 210
    cushion, objects = PRESET.index("cushion"), PRESET.index("objects")
    count = 0
    order = [(i, j) for i in range(rooms) for j in range(rooms)]
    if max_objects is not None:
        order = [order[k] for k in np.random.default_rng(seed + 1).permutation(len(order))]
    for i, j in order:
        if max_objects is not None and count >= max_objects:
            break
        r0, c0 = o + i * room_cells + 8, o + j * room_cells + 8
        taken = np.zeros((room_cells - 12, room_cells - 12), bool)
        placed = 0
        for _ in range(12):
            if placed == 6:
                break
            cls = PRESET.index(MOVABLE[int(rng.integers(len(MOVABLE)))])
            h, w = (int(v) for v in rng.integers(8, 36, 2))
            y, x = (int(v) for v in rng.integers(0, room_cells - 12 - 36, 2))
            if taken[max(0, y - 6):y + h + 6, max(0, x - 6):x + w + 6].any():
                continue
            taken[y:y + h, x:x + w] = True
            placed += 1
            patch = d[r0 + y:r0 + y + h, c0 + x:c0 + x + w]
            patch[..., cls] = rng.integers(150, 250, (h, w), dtype=np.uint8)
            d[r0 + y - 1:r0 + y + h + 1, c0 + x - 1:c0 + x + w + 1, cls] |= 30     # low-probability fringe
            count += 1
            if h > 12 and w > 12 and rng.random() < 0.4:
                on = cushion if PRESET.classes[cls].name in ("sofa", "bed", "seating") else objects
                patch[3:8, 3:8, cls] = 60
                patch[3:8, 3:8, on] = 180
                count += 1
    grid = MapGrid.centred(0.0, 0.0, (n, n), 0.05)
    nav = d[..., C] > 127
    return SOM(d, nav, grid, PRESET, {"scene_id": "bench/mp3d_like.glb", "floor_index": 0, "objects_placed": count})


def bare_labelling(som: SOM, bbox=None) -> None:
    """Threshold + cv2.connectedComponentsWithAlgorithm over the channels find_objects labels."""
    thr = tau_threshold(0.5)
    data = som.data if bbox is None else som.data[bbox[0]:bbox[2], bbox[1]:bbox[3]]
    for c in som.preset.channels_with_action("removal", "displacement", "overlap_removal"):
        mask = (data[..., c] >= thr).view(np.uint8)
        if mask.any():
            cv2.connectedComponentsWithAlgorithm(mask, 8, cv2.CV_32S, cv2.CCL_SPAGHETTI)


def timed(fn, repeat: int = 3) -> tuple[float, float, object]:
    """Best (wall, CPU) seconds of ``repeat`` calls, and the last result. CPU time is robust to a loaded machine."""
    walls, cpus = [], []
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
    return min(walls), min(cpus), out


def r(v) -> float:
    return round(float(v), 3)


def _cpu() -> float:
    """CPU seconds of this process and its finished children (the worker processes)."""
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def main(work: Path) -> dict:
    som = mp3d_like_floor()
    path = work / "bench" / "floor_0" / "som.h5"
    path.parent.mkdir(parents=True, exist_ok=True)
    write_som(path, som)
    w_bbox, c_bbox, bbox = timed(lambda: content_bbox(som.data))
    w_label, c_label, objects = timed(lambda: find_objects(som, bbox=bbox))
    w_bare, c_bare, _ = timed(lambda: bare_labelling(som, bbox))
    w_full, c_full, _ = timed(lambda: bare_labelling(som))
    w_prep, c_prep, model = timed(lambda: prepare_floor(som), repeat=1)
    place, write, changes = [], [], []
    for k in range(3):
        w, c, res = timed(lambda: make_variant(model, k, 0), repeat=1)
        place.append((res.search_s, w, c))
        changes.append(len(res.som.variant.ops))
        w, c, _ = timed(lambda: write_som(work / f"v{k}.h5", res.som), repeat=1)
        write.append((w, c))
    cpu0 = _cpu()
    t0 = time.perf_counter()
    manipulate_files([path], variants=10, seed=0, jobs=2, progress=False)
    t_ten = time.perf_counter() - t0
    cpu_ten = _cpu() - cpu0
    place, write = np.array(place).mean(axis=0), np.array(write).mean(axis=0)
    return {
        "map": list(som.data.shape), "objects": len(objects), "floor_crop": list(bbox),
        "cpu_count": os.cpu_count(), "load_average_1min": round(os.getloadavg()[0], 2),
        "labelling": {"find_objects_wall_s": r(w_label), "find_objects_cpu_s": r(c_label),
                      "bare_cc_same_crop_wall_s": r(w_bare), "bare_cc_same_crop_cpu_s": r(c_bare),
                      "ratio_wall": r(w_label / w_bare), "ratio_cpu": r(c_label / c_bare),
                      "content_bbox_wall_s": r(w_bbox),
                      "bare_cc_full_map_wall_s": r(w_full),
                      "ratio_ours_incl_bbox_vs_bare_full_map_wall": r((w_label + w_bbox) / w_full),
                      "prepare_floor_wall_s": r(w_prep), "prepare_floor_cpu_s": r(c_prep)},
        "per_variant": {"labelling_amortised_wall_s": r(w_prep / 10),
                        "placement_search_wall_s": r(place[0]),
                        "placement_and_edits_wall_s": r(place[1]), "placement_and_edits_cpu_s": r(place[2]),
                        "write_wall_s": r(write[0]), "write_cpu_s": r(write[1])},
        "ops_per_variant": changes,
        "ten_variants_jobs2_wall_s": round(t_ten, 2), "ten_variants_jobs2_cpu_s": round(cpu_ten, 2),
        "target_s": 15.0,
    }


#: Room grids of the scaling run: about 64, 226, 951 and 2,102 objects on one 3001 x 3001 map.
SCALING_ROOMS = (4, 8, 16, 24)


def _ten_variants(soms: list[SOM], variants: int, repeat: int) -> list[dict]:
    """Best-of-``repeat`` wall and CPU seconds of labelling each SOM once and making ``variants`` variants;
    the repeats interleaved over the SOMs (round by round), so load drift hits every size alike. Every SOM is
    held at once: ``--scaling``'s four 3001 x 3001 x 44 maps take about 1.6 GB with their models."""
    walls: list[list[float]] = [[] for _ in soms]
    cpus: list[list[float]] = [[] for _ in soms]
    stats: list[tuple[int, int]] = [(0, 0)] * len(soms)
    for _ in range(repeat):                       # the best of ``repeat``: robust to a loaded machine
        for i, som in enumerate(soms):
            t0, c0 = time.perf_counter(), time.process_time()
            model = prepare_floor(som)
            # reuse: the scratch buffer manipulate_files uses (a variant is written before the next is made)
            ops = sum(len(make_variant(model, v, 0, reuse=True).som.variant.ops) for v in range(variants))
            walls[i].append(time.perf_counter() - t0)
            cpus[i].append(time.process_time() - c0)
            stats[i] = (len(model.objects), ops)
    return [{"objects": objects, "ops": ops, "ten_variants_wall_s": r(min(w)), "ten_variants_cpu_s": r(min(c)),
             "cpu_spread": [r(min(c)), r(max(c))]} for (objects, ops), w, c in zip(stats, walls, cpus)]


def _with_ratios(out: list[dict]) -> list[dict]:
    base = out[0]
    for row in out:
        row["ratio_cpu_vs_smallest"] = r(row["ten_variants_cpu_s"] / base["ten_variants_cpu_s"])
        row["objects_ratio"] = r(row["objects"] / base["objects"])
    return out


def _warm_up(n: int) -> None:
    """First-use costs (imports, page faults) out of the timed runs."""
    warm = mp3d_like_floor(rooms=SCALING_ROOMS[0], n=n)
    make_variant(prepare_floor(warm), 0, 0, reuse=True)


def scaling(n: int = 3001, rooms: tuple[int, ...] = SCALING_ROOMS, variants: int = 10, repeat: int = 3) -> dict:
    """Ten variants (labelling once, then ``make_variant`` in this process, no writing) per object count,
    the house growing with the objects (rooms x rooms rooms).

    The ratio of each count's time to the smallest count's, measured in the same run, is the figure:
    manipulate should grow with the object count (times a log), not with its square.
    """
    _warm_up(n)
    runs = _ten_variants([mp3d_like_floor(rooms=k, n=n) for k in rooms], variants, repeat)
    out = [{"rooms": k * k, **row} for k, row in zip(rooms, runs)]
    return {"map": [n, n, C + 1], "variants": variants, "repeat": repeat, "load_average_1min": round(os.getloadavg()[0], 2),
            "runs": _with_ratios(out)}


#: Object counts of the density run: the issue's 200 and 2,000 in one house of DENSITY_ROOMS x DENSITY_ROOMS rooms.
DENSITY_OBJECTS = (200, 2000)
DENSITY_ROOMS = 24


def density(n: int = 3001, objects: tuple[int, ...] = DENSITY_OBJECTS, variants: int = 10, repeat: int = 3) -> dict:
    """Ten variants of one house (the largest of :func:`scaling`) furnished with 200 and with 2,000 objects.

    The issue's target ("2,000 objects on a 3001 x 3001 map within 3 x the time of 200"): the floor, its
    rooms and walls are the same, only the objects differ, so the ratio measures the cost per object.
    """
    _warm_up(n)
    runs = _ten_variants([mp3d_like_floor(rooms=DENSITY_ROOMS, n=n, max_objects=m) for m in objects], variants, repeat)
    out = _with_ratios([{"rooms": DENSITY_ROOMS ** 2, **row} for row in runs])
    return {"map": [n, n, C + 1], "variants": variants, "repeat": repeat, "load_average_1min": round(os.getloadavg()[0], 2),
            "runs": out, "target_ratio": 3.0, "target_met": out[-1]["ratio_cpu_vs_smallest"] <= 3.0}


if __name__ == "__main__":
    if sys.argv[1:2] in (["--scaling"], ["--density"]):
        print(json.dumps((scaling if sys.argv[1] == "--scaling" else density)(), indent=1))
        sys.exit(0)
    with tempfile.TemporaryDirectory() as tmp:
        print(json.dumps(main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tmp)), indent=1))
