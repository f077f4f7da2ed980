"""The rule that spends build-som's --jobs and --threads (somgen.som.jobs), and scenes built in workers."""
import hashlib
import itertools
import json

import pytest

from cli_helpers import run_cli
from somgen.som.jobs import JobPlan, cores, plan_jobs


@pytest.mark.parametrize("args, want", [
    ((1, 4, 1, None, 2), JobPlan("none", 1, 2)),        # --jobs 1: this process, all the cores
    ((2, 4, 1, None, 2), JobPlan("scenes", 2, 1)),      # scenes split between workers, a core each
    ((8, 3, 1, None, 16), JobPlan("scenes", 3, 5)),     # no more workers than scenes; their share of 16 cores
    ((2, 2, 1, 4, 2), JobPlan("scenes", 2, 1)),         # --threads 4 on 2 cores: cut to the cores per worker
    ((2, 1, 2, None, 2), JobPlan("none", 1, 2)),        # one scene: a floor worker would reload it for no idle core
    ((2, 1, 2, None, 8), JobPlan("none", 1, 8)),        # one process already uses every core (up to 8 threads)
    ((2, 1, 2, None, 16), JobPlan("floors", 2, 8)),     # 16 cores: a second worker uses the 8 one process leaves
    ((4, 1, 2, 1, 2), JobPlan("floors", 2, 1)),         # --threads 1: the other core is idle, a second worker uses it
    ((4, 1, 1, 1, 2), JobPlan("none", 1, 1)),           # one floor: nothing to split
])
def test_plan(args, want):
    jobs, scenes, floors, threads, ncores = args
    assert plan_jobs(jobs, scenes, floors, threads, ncores=ncores) == want


def test_plan_never_oversubscribes_and_never_exceeds_jobs_or_tasks():
    for jobs, scenes, floors, threads, ncores in itertools.product((1, 2, 3, 8), (1, 2, 5), (1, 2, 4),
                                                                   (None, 1, 2, 6), (1, 2, 4, 16, 32)):
        plan = plan_jobs(jobs, scenes, floors, threads, ncores=ncores)
        tasks = scenes if scenes > 1 else floors
        assert 1 <= plan.workers <= max(1, min(jobs, tasks, ncores))
        if plan.workers > 1:
            assert plan.workers * plan.threads <= ncores
        if threads is not None:
            assert plan.threads <= threads
        assert (plan.over == "none") == (plan.workers == 1)


@pytest.mark.slow
def test_scenes_in_workers_give_the_same_files_and_lines(tmp_path, capsys):
    from somgen.scene.synth import synth_house

    glbs = [str(synth_house(seed, out=tmp_path / f"h{seed}" / f"h{seed}.glb").path) for seed in (0, 1)]
    outs = {}
    for jobs in (1, 2):
        code, stdout, _ = run_cli(capsys, "build-som", *glbs, "--out", str(tmp_path / f"o{jobs}"), "--jobs", str(jobs),
                                  "--image-size", "16x16", "--headings", "0,90,180")
        assert code == 0
        outs[jobs] = stdout.replace(f"o{jobs}", "o")
        files = sorted((tmp_path / f"o{jobs}").rglob("som.h5"))
        assert [f.parent.parent.name for f in files] == ["h0", "h1"]
        outs[f"files{jobs}"] = [hashlib.sha256(f.read_bytes()).hexdigest() for f in files]
        report = json.loads((tmp_path / f"o{jobs}" / "h0" / "build_report.json").read_text())
        if jobs == 2 and cores() >= 2:   # built in a scene worker, with its share of the cores
            assert report["threads"] == max(1, cores() // 2)
    assert outs["files1"] == outs["files2"]
    assert outs[1] == outs[2] and outs[1].count("cells,") == 2


class _HereExecutor:
    """An Executor that runs each task at once in this process (what build_som hands it is recorded)."""

    def __init__(self):
        self.labels = []

    def submit(self, call, fn, task, label):
        import concurrent.futures as cf

        self.labels.append(label)
        fut = cf.Future()
        fut.set_result(fn(task))
        return fut


def test_floors_on_an_executor_get_the_plan_of_the_one_jobs_rule(tmp_path, monkeypatch):
    """build_som(executor=...) sizes its floor tasks by plan_jobs (there was a second rule for executors):
    each floor's BVH is built with the plan's threads, and the files are those of a build without it."""
    from somgen.scene.synth import synth_house
    from somgen.som import build

    house = synth_house(0, storeys=2, out=tmp_path / "house" / "house.glb")
    opts = {"width": 16, "height": 16, "headings": (0.0, 90.0, 180.0), "progress": False}
    plans, threads = [], []
    real_plan, real_scene = build.plan_jobs, build._worker_scene

    def plan(jobs, scenes, floors, threads_=None):
        plans.append((jobs, scenes, floors, threads_))
        return JobPlan("floors", 2, 3)

    def scene(key, load, engine, share):
        threads.append(share)
        return real_scene(key, load, engine, share)

    monkeypatch.setattr(build, "plan_jobs", plan)
    monkeypatch.setattr(build, "_worker_scene", scene)
    monkeypatch.setattr(build, "_WORKER", {})   # the scene this process loads as a "worker" is dropped after
    pool = _HereExecutor()
    soms = build.build_som(house.path, tmp_path / "pool", jobs=4, executor=pool, **opts)
    assert plans == [(4, 1, 2, None)] and threads == [3, 3]
    assert pool.labels == ["house floor 0", "house floor 1"]
    report = json.loads((tmp_path / "pool" / "house" / "build_report.json").read_text())
    assert report["workers"] == 2
    monkeypatch.setattr(build, "plan_jobs", real_plan)
    here = build.build_som(house.path, tmp_path / "here", **opts)
    assert [open(p, "rb").read() for p in soms.paths] == [open(p, "rb").read() for p in here.paths]
