"""somgen.stages: one runner for every stage (order, errors, keep-going, dead workers, progress, executors)."""
from __future__ import annotations

import concurrent.futures as cf
import os

import pytest

import stage_helpers as h
from somgen.errors import SomgenError
from somgen.stages import TasksFailed, check_jobs, run_tasks


def test_results_in_task_order_for_any_jobs_and_executor():
    want = [x * x for x in range(7)]
    assert run_tasks(h.square, range(7)) == want
    assert run_tasks(h.square, range(7), jobs=2) == want
    with cf.ThreadPoolExecutor(3) as ex:                  # any Executor plugs in (e.g. Dask's get_executor())
        assert run_tasks(h.square, range(7), executor=ex) == want


@pytest.mark.parametrize("jobs", [0, -5, 1.5, True])
def test_jobs_must_be_a_whole_number_of_at_least_one(jobs):
    with pytest.raises(SomgenError, match="jobs must be a whole number >= 1"):
        check_jobs(jobs)


@pytest.mark.parametrize("jobs", [1, 2])
def test_keep_going_runs_the_others_and_lists_the_failures(jobs):
    with pytest.raises(TasksFailed) as info:
        run_tasks(h.fail_on_odd, range(5), jobs=jobs, keep_going=True, unit="floor",
                  labels=[f"f{k}" for k in range(5)])
    exc = info.value
    assert exc.results == [0, None, 2, None, 4]
    assert exc.line() == ("2 of 5 floors failed: f1: item1.h5: is odd; give an even one; f3: item3.h5: is odd; "
                          "give an even one; fix them and run again (finished outputs are kept)")
    with pytest.raises(SomgenError, match=r"^item[13].h5: is odd; give an even one$"):   # the first to fail
        run_tasks(h.fail_on_odd, range(5), jobs=jobs)


def test_tasks_failed_reads_everything_from_its_one_list_of_failures():
    import pickle

    from somgen.translate import cli_lines

    bad = [SomgenError(f"f{k}.h5", "is odd", "pass even=True", ("even",)) for k in range(7)]
    exc = TasksFailed(None, "7 of 9 floors failed", "fix them", [1, None], [(f"f{k}", e) for k, e in enumerate(bad)])
    assert exc.failures == [(f"f{k}", f"f{k}.h5: is odd; pass even=True") for k in range(7)]
    assert exc.errors == bad
    assert exc.line() == ("7 of 9 floors failed: " + "; ".join(f"f{k}: f{k}.h5: is odd; pass even=True" for k in range(5))
                          + " and 2 more; fix them")
    back = pickle.loads(pickle.dumps(exc))                 # from a worker: the same record, the same derived views
    assert (back.failed[0][0], back.failures, back.heading, back.results, back.line()) == \
        ("f0", exc.failures, exc.heading, [1, None], exc.line())
    assert cli_lines(back) == [f"f{k}: f{k}.h5: is odd; pass --even" for k in range(7)] + ["7 of 9 floors failed; fix them"]
    lines = TasksFailed("out", "2 of 3 failed", None, failed=[("a", "a: broken"), ("b", bad[0])])
    assert lines.errors == [] and cli_lines(lines) == ["out: 2 of 3 failed: a: a: broken; b: f0.h5: is odd; pass even=True"]
    assert TasksFailed(None, "nothing").line() == "nothing"


def test_a_bug_in_a_worker_is_one_line_naming_the_task():
    with pytest.raises(SomgenError) as info:
        run_tasks(h.buggy, range(3), jobs=2, labels=["a", "b", "c"])
    from somgen.translate import cli_line

    assert info.value.line() == "b: KeyError: 'missing'; rerun with `debug` (and jobs=1) for the traceback"
    assert cli_line(info.value) == "b: KeyError: 'missing'; rerun with --debug (and --jobs 1) for the traceback"


def test_a_dead_worker_is_one_line():
    with pytest.raises(SomgenError, match=r"a worker process died while running task \d"):
        run_tasks(h.die, range(3), jobs=2)


def test_workers_use_one_opencv_thread_and_are_our_children():
    assert run_tasks(h.cv2_threads, range(2), jobs=2) == [1, 1]
    assert set(run_tasks(h.parent_pid, range(2), jobs=2)) == {os.getpid()}


def test_bars_opened_in_workers_are_drawn_by_the_parent(capsys):
    assert run_tasks(h.counted, range(2), jobs=2, progress=True, desc="outer") == [0, 1]
    err = capsys.readouterr().err
    assert "outer" in err and "inner 0: " in err and "inner 1: " in err
    run_tasks(h.counted, range(2), jobs=2, progress=False)
    assert capsys.readouterr().err == ""


def _commands() -> dict:
    """Every leaf command of the CLI by its full name (``splits show``)."""
    import click

    from somgen.cli import cli

    def walk(group: click.Group, prefix: str):
        for name, command in group.commands.items():
            if isinstance(command, click.Group):
                yield from walk(command, f"{prefix}{name} ")
            else:
                yield prefix + name, command
    return dict(walk(cli, ""))


#: Stages that refuse an output made differently unless --overwrite, and those that run batches.
STAGES = {"build-som", "manipulate", "episodes", "agent", "evaluate", "import-sweethome3d", "import-ifc", "train"}
BATCHES = {"build-som", "manipulate", "episodes", "agent"}    # evaluate's --keep-going is its owner's


def test_every_command_shares_the_common_options():
    import click

    commands = _commands()
    assert STAGES | BATCHES | {"splits show", "splits floor-map"} <= set(commands)
    for name, command in commands.items():
        opts = {o: p for p in command.params for o in getattr(p, "opts", [])}
        assert {"-q", "--quiet", "--debug"} <= set(opts), name          # after the subcommand too
        if "--out" in opts:
            assert opts["-o"] is opts["--out"], name
        if "--jobs" in opts:
            jobs = opts["--jobs"]
            assert opts["-j"] is jobs and isinstance(jobs.type, click.IntRange) and jobs.type.min == 1, name
        assert ("--overwrite" in opts) == (name in STAGES), name
        if name in BATCHES:
            assert "--keep-going" in opts, name
        elif name not in STAGES:
            assert "--keep-going" not in opts, name
