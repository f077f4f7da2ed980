"""Benchmark of `somgen evaluate` on MP3D-sized maps (2001 x 2001 cells, 42 classes).

Prints one JSON object:
- ``metrics_s``: seconds per episode for the metrics alone (maps in memory, ground truth prepared),
  with ``baseline_metrics_s`` for a direct transcription of DESIGN.md on int8 difference maps and
  the ratio between them; ``truth_s``: preparing the ground truth side (ChangeTruth) of one episode;
- ``read_*_s``: reading a real som.h5 (+ occupancy), a variant (diff fast path and full read) and
  a prediction .npz (float32 compressed / plain, bool compressed, the older agents' bool finals, what the
  agents write now);
- ``full``: a real run of :func:`somgen.evaluate` over N episodes (default 610, like MP3D test) on
  26 floors x 10 variants x 610 prediction files (hard links of one written set, so the disk holds a
  single copy), with ``jobs`` workers: wall and CPU seconds (this process and its workers), seconds per
  episode, peak memory and the 1-minute load average when the run started, for predictions written as the
  agents now write them (every map bit-packed, :func:`pack_prediction`, deflate level 1) and, as the
  baselines of the same run, as the older agents wrote them (``full_bool_finals``: bool ``occupancy`` and
  ``seen``) and as float32 ``np.savez_compressed`` files (``full_before``, the first agents' format);
  ``full_speedup`` and ``full_speedup_vs_bool_finals`` are the wall ratios, ``cpu_ratio_vs_bool_finals``
  the CPU one, and ``target_6s_met`` says whether the packed run took under 6 s of wall time;
- ``npz_member_read``: CPU seconds of :class:`somgen.untrusted.NpzReader` reading every member of a
  prediction file (its own one-pass data loop) against, as the baseline of the same run, numpy's
  ``np.lib.format.read_array`` after the same header check, and the ratio (numpy's / ours);
  ``--episodes 0`` runs only these parts, not the full evaluation.

Usage: ``python benchmarks/bench_evaluate.py [--episodes N] [--jobs J] [--keep DIR]``.
"""
from __future__ import annotations

import argparse
import gzip
import json
import os
import resource
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from somgen import SOM, MapGrid, VariantInfo, load_preset, read_som, write_som
from somgen.evaluation.metrics import EPS, ChangeTruth
from somgen.agent.run import _save_npz
from somgen.evaluation.predictions import pack_prediction, read_prediction
from somgen.evaluation.truth import clear_caches, floor_truth, outdated_obstacles
from somgen.som.io import read_variant_diff

N = 2001


def npz_member_read(path: Path) -> dict:
    """NpzReader's members of ``path`` against ``np.lib.format.read_array`` after the same header check."""
    from somgen.untrusted import NpzReader

    def numpy_read(z, key):
        with z._member(key) as f:
            z._header(key, f)          # the size and object checks NpzReader makes first
            f.seek(0)
            return np.lib.format.read_array(f, allow_pickle=False)

    with NpzReader(path) as z:
        keys = list(z.files)
        assert all(np.array_equal(z[k], numpy_read(z, k)) for k in keys)
        ours = _timeit(lambda: [z[k] for k in keys], 15, time.process_time)
        numpy_s = _timeit(lambda: [numpy_read(z, k) for k in keys], 15, time.process_time)
    return {"ours_cpu_s": round(ours, 4), "numpy_read_array_cpu_s": round(numpy_s, 4),
            "numpy_over_ours": round(numpy_s / ours, 2)}


def _timeit(fn, repeat: int = 5, clock=time.perf_counter) -> float:
    """Best of ``repeat`` calls of ``fn`` by ``clock`` (wall by default; CPU with ``time.process_time``)."""
    best = float("inf")
    for _ in range(repeat):
        t = clock()
        fn()
        best = min(best, clock() - t)
    return best


def make_floor(rng: np.random.Generator):
    """A 30 m x 30 m house (600 x 600 cells) in the middle of a 2001 x 2001 map, with ~200 objects."""
    preset = load_preset("mp3d")
    probs = np.zeros((N, N, len(preset)), np.float32)
    e = np.zeros((N, N), bool)
    e[700:1300, 700:1300] = True
    boxes = []
    for _ in range(200):
        c, r, q = rng.integers(1, 40), rng.integers(700, 1270), rng.integers(700, 1270)
        hh, ww = rng.integers(8, 30, size=2)
        probs[r:r + hh, q:q + ww, c] = rng.uniform(0.6, 1.0)
        boxes.append((c, r, q, hh, ww))
    probs[..., 1][e & (rng.random((N, N)) < 0.02)] = 1.0  # walls and clutter
    som = SOM.from_probabilities(probs, e, e, MapGrid(0.0, 0.0, 0.05, (N, N)), preset, {"floor_index": 0})
    vprobs = probs.copy()
    for c, r, q, hh, ww in boxes[:15]:  # 15 objects removed
        vprobs[r:r + hh, q:q + ww, c] = 0.0
    for c, r, q, hh, ww in boxes[15:25]:  # 10 objects the real scene no longer has
        vprobs[r + 40:r + 40 + hh, q:q + ww, c] = 0.9
    variant = SOM.from_probabilities(vprobs, e, e, som.grid, preset, {"floor_index": 0})
    diff = som.obstacles().astype(np.int8) - variant.obstacles().astype(np.int8)
    variant.variant = VariantInfo(0, 0, "som.h5", [], diff)
    return som, variant


def baseline_metrics(gt, m0, pred, e, seen) -> dict:
    """DESIGN.md written out literally with int8 difference maps over the whole grid."""
    out = {}
    d_gt = (gt.astype(np.int8) - m0.astype(np.int8)) * e
    d_pr = (pred.astype(np.int8) - m0.astype(np.int8)) * e
    for name, mask in (("", None), ("m", seen)):
        g, p = (d_gt, d_pr) if mask is None else (d_gt * mask, d_pr * mask)
        ag, rg, ap, rp = g == 1, g == -1, p == 1, p == -1
        ip, up = np.count_nonzero(ag & ap), np.count_nonzero(ag | ap)
        im, um = np.count_nonzero(rg & rp), np.count_nonzero(rg | rp)
        out[name + "acc"] = (ip + im) / (np.count_nonzero(ag) + np.count_nonzero(rg) + EPS)
        out[name + "iou"] = (ip + im) / (up + um + EPS)
    out["seen"] = np.count_nonzero(seen & e) / np.count_nonzero(e)
    return out


def full_run(work: Path, som_file: Path, variant_file: Path, pred_file: Path, episodes: int, jobs: int) -> dict:
    """Lay out 26 floors x 10 variants x ``episodes`` predictions as hard links, then evaluate."""
    work.mkdir(parents=True, exist_ok=True)
    from somgen.evaluation.run import evaluate

    floors, variants = 26, 10
    eps = []
    preds = work / "preds"
    preds.mkdir()
    for f in range(floors):
        folder = work / "soms" / f"scan{f:02d}" / "floor_0"
        folder.mkdir(parents=True)
        os.link(som_file, folder / "som.h5")
        for v in range(variants):
            os.link(variant_file, folder / f"variant_{v:02d}.h5")
    for i in range(episodes):
        f, v = (i * floors) // episodes, i % variants
        eps.append({"episode_id": str(i), "scene_id": f"scan{f:02d}.glb", "start_position": [0, 0, 0],
                    "start_rotation": [0, 0, 0, 1], "goals": [],
                    "info": {"floor": 0, "variant": v, "time_budget": 1000,
                             "som_path": f"soms/scan{f:02d}/floor_0/som.h5",
                             "manipulated_map_path": f"soms/scan{f:02d}/floor_0/variant_{v:02d}.h5"}})
        os.link(pred_file, preds / f"{i}.npz")
    ep_file = work / "test.json.gz"
    with gzip.open(ep_file, "wt") as fh:
        json.dump({"episodes": eps}, fh)
    sampler = _MemorySampler()
    sampler.start()
    load = os.getloadavg()[0]
    t, cpu = time.perf_counter(), _cpu_s()
    evaluate(preds, ep_file, work / "report", data_root=work, jobs=jobs, progress=False)
    wall, cpu = time.perf_counter() - t, _cpu_s() - cpu
    sampler.stop()
    return {"episodes": episodes, "floors": floors, "variants_per_floor": variants, "jobs": jobs,
            "wall_s": round(wall, 2), "cpu_s": round(cpu, 2), "s_per_episode": round(wall / episodes, 4),
            "cpu_s_per_episode": round(cpu / episodes, 4),
            "peak_rss_total_mb": round(sampler.peak / 2**20), "load_1min_at_start": round(load, 2),
            "wall_on_idle_cores_estimate_s": round(cpu / jobs, 2),
            "target_met": bool(wall < 60 and sampler.peak < 2 * 2**30),
            "target_met_on_idle_cores": bool(cpu / jobs < 60 and sampler.peak < 2 * 2**30)}


def _cpu_s() -> float:
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


class _MemorySampler(threading.Thread):
    """Peak of the summed resident memory of this process and its children, polled from /proc."""

    def __init__(self) -> None:
        super().__init__(daemon=True)
        self.peak, self._stop_flag = 0, threading.Event()

    @staticmethod
    def _rss(pid: int) -> int:
        try:
            for line in Path(f"/proc/{pid}/status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) * 1024
        except OSError:
            pass
        return 0

    def _children(self, pid: int) -> list[int]:
        try:
            return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
        except OSError:
            return []

    def run(self) -> None:
        me = os.getpid()
        while not self._stop_flag.is_set():
            self.peak = max(self.peak, self._rss(me) + sum(self._rss(c) for c in self._children(me)))
            time.sleep(0.02)

    def stop(self) -> None:
        self._stop_flag.set()
        self.join()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=610)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--keep", type=Path, help="work folder to keep (default: a temporary one)")
    ap.add_argument("--full-run-in", type=Path, help=argparse.SUPPRESS)  # internal: the full run, in a fresh process
    ap.add_argument("--pred", default="pred_agent.npz", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.full_run_in:
        data = args.full_run_in / "data"
        print(json.dumps(full_run(args.full_run_in / f"full_{args.pred[:-4]}", data / "som.h5", data / "variant_00.h5",
                                  data / args.pred, args.episodes, args.jobs)))
        return
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as tmp:
        work = args.keep or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        som, variant = make_floor(rng)
        data = work / "data"
        data.mkdir()
        write_som(data / "som.h5", som)
        write_som(data / "variant_00.h5", variant)
        gt, e, m0 = som.obstacles(), som.explorable, variant.obstacles()
        # an agent's map: M0 corrected on a 300 x 600 seen part, with some noise
        seen = np.zeros((N, N), bool)
        seen[700:1000, 700:1300] = True
        occ = np.where(seen, gt, m0).astype(np.float32) * 0.9 + 0.05
        occ[seen & (rng.random((N, N)) < 0.01)] = 0.7
        occ[e] += rng.uniform(-0.05, 0.05, size=int(e.sum())).astype(np.float32)  # a network's noisy output
        pred_file = data / "pred.npz"
        np.savez_compressed(pred_file, occupancy=occ, seen=seen)
        np.savez(data / "pred_plain.npz", occupancy=occ, seen=seen)
        np.savez_compressed(data / "pred_bool.npz", occupancy=occ > 0.5, seen=seen)
        _save_npz(data / "pred_agent.npz", pack_prediction({"occupancy": occ, "seen": seen}))
        _save_npz(data / "pred_bool_finals.npz", {"occupancy": occ > 0.5, "seen": seen})  # older somgen agents
        np.savez_compressed(data / "pred_bits.npz", occupancy_bits=np.packbits(occ > 0.5, axis=-1),
                            seen_bits=np.packbits(seen, axis=-1))

        truth = ChangeTruth.from_maps(gt, m0, e)
        pred_b = occ > 0.5
        metrics_s = _timeit(lambda: truth.counts(pred_b, seen), 10)
        base_s = _timeit(lambda: baseline_metrics(gt, m0, pred_b, e, seen), 5)
        truth_s = _timeit(lambda: ChangeTruth.from_maps(gt, m0, e), 5)
        snaps = np.stack([pred_b] * 10)
        seen_snaps = np.stack([seen] * 10)
        snap_s = _timeit(lambda: truth.counts(snaps, seen_snaps), 3)

        def read_floor():
            clear_caches()
            return floor_truth(str(data / "som.h5"))

        def read_variant():
            clear_caches()
            return outdated_obstacles(str(data / "variant_00.h5"), str(data / "som.h5"), floor)

        floor = read_floor()
        figures = {
            "map": f"{N}x{N}x{len(som.preset) + 1}",
            "metrics_s": round(metrics_s, 5), "baseline_metrics_s": round(base_s, 5),
            "metrics_speedup_vs_baseline": round(base_s / metrics_s, 1),
            "truth_s": round(truth_s, 4), "snapshots10_s": round(snap_s, 4),
            "read_som_and_occupancy_s": round(_timeit(read_floor, 3), 3),
            "read_variant_diff_fast_s": round(_timeit(read_variant, 3), 4),
            "read_variant_full_s": round(_timeit(lambda: read_som(data / "variant_00.h5").obstacles(), 3), 3),
            "read_diff_only_s": round(_timeit(lambda: read_variant_diff(data / "variant_00.h5"), 3), 4),
            "read_pred_f32_compressed_s": round(_timeit(lambda: read_prediction(pred_file, (N, N), "0")), 4),
            "read_pred_f32_plain_s": round(_timeit(lambda: read_prediction(data / "pred_plain.npz", (N, N), "0")), 4),
            "read_pred_bool_compressed_s": round(_timeit(lambda: read_prediction(data / "pred_bool.npz", (N, N), "0")), 4),
            "read_pred_bool_finals_s": round(_timeit(lambda: read_prediction(data / "pred_bool_finals.npz", (N, N), "0")), 4),
            "read_pred_agent_format_s": round(_timeit(lambda: read_prediction(data / "pred_agent.npz", (N, N), "0")), 4),
            "read_pred_bits_compressed_s": round(_timeit(lambda: read_prediction(data / "pred_bits.npz", (N, N), "0")), 4),
            "pred_file_mb": {k: round(os.path.getsize(data / k) / 1e6, 2)
                             for k in ("pred.npz", "pred_plain.npz", "pred_bool.npz", "pred_bool_finals.npz", "pred_agent.npz",
                                       "pred_bits.npz")},
        }
        figures["npz_member_read"] = {"load_1min": os.getloadavg()[0], **{
            k: npz_member_read(data / k) for k in ("pred.npz", "pred_plain.npz", "pred_agent.npz")}}
        figures["episode_with_reading_warm_s"] = round(
            figures["read_pred_f32_compressed_s"] + figures["metrics_s"], 4)
        del som, variant, gt, e, m0, occ, seen, truth, pred_b, snaps, seen_snaps
        if args.episodes > 0:  # in a fresh process each, so that its memory is the evaluation's alone
            for key, pred in (("full_before", "pred.npz"), ("full_bool_finals", "pred_bool_finals.npz"),
                              ("full", "pred_agent.npz")):
                res = subprocess.run([sys.executable, __file__, "--full-run-in", str(work), "--episodes", str(args.episodes),
                                      "--jobs", str(args.jobs), "--pred", pred], check=True, capture_output=True, text=True)
                figures[key] = json.loads(res.stdout)
            figures["full_speedup"] = round(figures["full_before"]["wall_s"] / figures["full"]["wall_s"], 2)
            figures["full_speedup_vs_bool_finals"] = round(figures["full_bool_finals"]["wall_s"] / figures["full"]["wall_s"], 2)
            figures["cpu_ratio_vs_bool_finals"] = round(figures["full_bool_finals"]["cpu_s"] / figures["full"]["cpu_s"], 2)
            figures["target_6s_met"] = bool(figures["full"]["wall_s"] < 6.0)
            figures["load_1min"] = os.getloadavg()[0]
        print(json.dumps(figures, indent=1))
    sys.stdout.flush()


if __name__ == "__main__":
    main()
