"""The vote and engine benchmarks still measure what they claim: their JSON on a small floor (``--quick``) shows
the fused vote's counts identical to the numpy vote's, the kernel's run path at this CPU's width, and every
engine's hits agreeing with open3d's, the opt-in engine in the table, and the whole build timed against casting
the very same rays alone. (Their speed is not tested.)"""
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from somgen.capture import vote_native
from somgen.capture.engines import available

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


def _run(script: str, *args: str) -> dict:
    result = subprocess.run([sys.executable, str(BENCH / script), *args], capture_output=True, text=True,
                            timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    return json.loads(result.stdout)


@pytest.mark.slow
@pytest.mark.skipif(vote_native.kernel() is None, reason="no C compiler for the fused vote")
def test_bench_vote_reports_identical_counts_runs_and_the_bound():
    report = _run("bench_vote.py")
    assert report["identical_counts"] is True
    assert report["vector_width"] == vote_native.kernel().somgen_vote_width()
    runs = report["runs"]
    assert 1 <= runs["rays_per_run"] <= runs["rays_per_merged_run"] <= runs["rays_per_code_run"]
    assert report["bound_ns_per_ray"] > 0 and report["votes"]["fused"]["ns_per_ray"] > 0
    assert 0 < report["points_in_band_share"] < 1


@pytest.mark.slow
def test_bench_raycast_compares_every_engine_on_the_same_rays():
    report = _run("bench_raycast.py", "--quick")
    rows = {(e["engine"], e["far_limits"], e["rays_made_in_engine"]): e for e in report["engines"]}
    if available("open3d"):   # the baseline of the speed ratios and of the hit agreement
        assert rows[("open3d", False, False)]["speed_vs_open3d_cpu"] == 1.0
    for name in ("embree-packet", "embree-native"):
        if available(name):
            assert {(name, False, False), (name, True, False), (name, True, True)} <= set(rows)
    assert all(e["hit_agreement"] > 0.9999 for e in report["engines"])


@pytest.mark.slow
def test_bench_build_som_times_the_same_rays_on_both_sides():
    report = _run("bench_build_som.py", "--quick", "--detail", "0")["detail_0"]
    assert report["rays"] == report["raycast_rays"] > 0     # the process and casting alone: the very same rays
    assert report["engine"] == "embree-packet" or not available("embree-packet")
    stages = report["stage_cpu_seconds"]
    assert {"bvh", "labels", "floors", "floor_raycast", "floor_vote"} <= set(stages) and stages["bvh"] > 0
    assert report["process_system_seconds"]["median"] > 0 and report["warmup_round"] is False


@pytest.mark.slow
def test_bench_checkouts_runs_both_trees_interleaved(tmp_path, monkeypatch):
    sys.path.insert(0, str(BENCH))
    import bench_checkouts
    from bench_build_som import make_floor, write_glb

    calls: list[tuple[str, list[str]]] = []
    real = bench_checkouts.run_side

    def recorded(src, scene, out, options):
        calls.append((src, options))
        return real(src, scene, out, options)
    monkeypatch.setattr(bench_checkouts, "run_side", recorded)
    glb = write_glb(make_floor(size=(6.0, 4.0), rooms=(1, 1), objects_per_room=4), tmp_path / "small.glb")
    src = str(Path(__file__).resolve().parents[1] / "src")
    copy = tmp_path / "copy" / "src"                 # a second tree: the same sources under another path
    shutil.copytree(src, copy, ignore=shutil.ignore_patterns("__pycache__"))
    report = bench_checkouts.compare(src, str(copy), str(glb), 2, ["--image-size", "32x32"])
    # one warm-up run of each, then before, after, after, before: each side as often first
    assert [c[0] for c in calls] == [src, str(copy), src, str(copy), str(copy), src]
    assert all(c[1] == ["--image-size", "32x32"] for c in calls)
    for side, tree in (("before", src), ("after", str(copy))):
        r = report[side]
        assert r["src"] == tree and r["peak_rss_mb"]["median"] > 0 and r["cpu_seconds"]["max"] >= r["cpu_seconds"]["min"] > 0
