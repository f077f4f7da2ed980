"""Killed and concurrent runs: nothing partial is trusted, re-runs equal an uninterrupted run, reports never mix."""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from boxscenes import write_glb
from test_resume import FAST, ROOM

pytestmark = pytest.mark.slow
SRC = str(Path(__file__).resolve().parents[1] / "src")


def _somgen(*args) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.Popen([sys.executable, "-m", "somgen.cli", "-q", *map(str, args)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _files(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def floor(tmp_path_factory):
    """A built SOM of a furnished room: <root>/house/floor_0/som.h5."""
    root = tmp_path_factory.mktemp("interrupts")
    (root / "scene" / "house").mkdir(parents=True)
    glb = root / "scene" / "house" / "house.glb"
    write_glb(glb, ROOM)
    proc = _somgen("build-som", glb, *FAST, "--out", root / "soms")
    assert proc.wait() == 0, proc.stderr.read()
    return root / "soms"


#: The last object of a class may go: the tiny test house has one object of most classes.
ANY_REMOVAL = Path(__file__).parent / "configs" / "any_removal.json"
#: Files whose appearance marks a kill point of each stage: the lock taken, a temporary being written, a first output.
POINTS = {"manipulate": [".somgen.lock", ".variant_0*", "variant_01.h5"],
          "episodes": [".somgen.lock", ".content.*", "content"]}
STAGES = {
    "manipulate": lambda soms: ["manipulate", soms / "house" / "floor_0" / "som.h5", "-n", "6", "--min-area", "4",
                                "--config", ANY_REMOVAL],
    "episodes": lambda soms: ["episodes", "--split", "custom", "--soms", soms, "--episodes-per-floor", "500",
                              "--layout", "content", "--out", soms / "eps" / "custom.json.gz"],
}


def _prepared(floor: Path, dest: Path, stage: str) -> Path:
    shutil.copytree(floor, dest)
    if stage == "episodes":          # episodes need the variants first
        proc = _somgen(*STAGES["manipulate"](dest))
        assert proc.wait() == 0, proc.stderr.read()
    return dest


def _wait_for(folder: Path, point, duration: float, proc: subprocess.Popen) -> None:
    """Until ``point`` (a glob in ``folder``, or a fraction of ``duration``) is reached, or the run ended."""
    if isinstance(point, float):
        time.sleep(duration * point)
        return
    deadline = time.perf_counter() + 4 * duration
    while proc.poll() is None and time.perf_counter() < deadline and not list(folder.glob(point)):
        time.sleep(0.002)


@pytest.mark.parametrize("stage", sorted(STAGES))
def test_sigkill_at_several_points_then_rerun_equals_an_uninterrupted_run(floor, tmp_path, stage):
    ref = _prepared(floor, tmp_path / "ref", stage)
    t0 = time.perf_counter()
    proc = _somgen(*STAGES[stage](ref))
    assert proc.wait() == 0, proc.stderr.read()
    duration = time.perf_counter() - t0
    want = _files(ref)
    for k, point in enumerate([*POINTS[stage], 0.5]):
        work = _prepared(floor, tmp_path / f"kill{k}", stage)
        folder = work / "house" / "floor_0" if stage == "manipulate" else work / "eps"
        proc = _somgen(*STAGES[stage](work))
        _wait_for(folder, point, duration, proc)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        rerun = _somgen(*STAGES[stage](work))                      # no --overwrite: resumes
        assert rerun.wait() == 0, rerun.stderr.read()
        got = _files(work)
        assert got.keys() == want.keys(), (point, sorted(set(got) ^ set(want)))   # no temporaries left
        assert [n for n in got if got[n] != want[n]] == [], point


def test_two_runs_into_one_folder_never_mix(floor, tmp_path):
    work = _prepared(floor, tmp_path / "two", "manipulate")
    som = work / "house" / "floor_0" / "som.h5"
    a = _somgen("manipulate", som, "-n", "6", "--min-area", "4", "--config", ANY_REMOVAL, "--seed", "1")
    b = _somgen("manipulate", som, "-n", "6", "--min-area", "4", "--config", ANY_REMOVAL, "--seed", "2")
    codes = sorted([a.wait(), b.wait()])
    errs = a.stderr.read() + b.stderr.read()
    assert codes == [0, 1], errs                                     # one wins, the other waits, then refuses
    assert "exists but was made differently: setting seed" in errs
    summary = json.loads((som.parent / "manipulate_summary.json").read_text())
    from somgen.som.io import read_attrs

    seeds = {read_attrs(som.parent / f"variant_{k:02d}.h5")["fingerprint"]["settings"]["seed"] for k in range(6)}
    assert seeds == {summary["seed"]} and summary["fingerprint"]["settings"]["seed"] == summary["seed"]
    # the same run twice at once: the second waits for the first and then skips
    c = _somgen("manipulate", som, "-n", "6", "--min-area", "4", "--config", ANY_REMOVAL, "--seed", str(summary["seed"]), "--overwrite")
    d = _somgen("manipulate", som, "-n", "6", "--min-area", "4", "--config", ANY_REMOVAL, "--seed", str(summary["seed"]))
    assert (c.wait(), d.wait()) == (0, 0)
    assert not [p for p in som.parent.iterdir() if p.name.startswith(".")]


def test_the_lock_of_a_killed_run_does_not_block(tmp_path):
    from somgen.locks import LOCK_NAME, output_lock

    folder = tmp_path / "locked"
    holder = subprocess.Popen([sys.executable, "-c", f"import sys; sys.path.insert(0, {SRC!r})\n"
                               "from somgen.locks import output_lock\nimport time\n"
                               f"with output_lock({str(folder)!r}):\n    print('held', flush=True); time.sleep(60)"],
                              stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().strip() == "held"
    (folder / ".variant_03.h5.abc.h5.tmp").write_bytes(b"half")     # an orphan of a killed writer
    holder.kill()
    holder.wait()
    with output_lock(folder, ["variant_*.h5"]):
        assert (folder / LOCK_NAME).is_file() and not (folder / ".variant_03.h5.abc.h5.tmp").exists()
    assert not (folder / LOCK_NAME).exists()
