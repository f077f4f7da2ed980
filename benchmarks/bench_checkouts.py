"""Before / after: the whole ``somgen build-som`` CLI of two source trees on the same scene; prints JSON.

On a machine whose speed moves between runs (a shared virtual machine), comparing figures of two benchmark
runs an hour apart compares the hours as much as the code. This runs the two checkouts' CLIs interleaved
(ABBA order), after one warm-up run of each that is not counted, and reports per side the medians of CPU
(user + system, both also apart), wall seconds and peak memory (each run's own rusage), with
``cpu_ratio_after_over_before``. Both sides use this interpreter and its installed packages; only
``somgen`` comes from each tree (``PYTHONPATH``).

Usage: ``python benchmarks/bench_checkouts.py BEFORE_SRC AFTER_SRC SCENE [--rounds K] [-- build-som options]``
(``*_SRC``: a checkout's ``src`` folder, e.g. of ``git worktree add /tmp/before <commit>``; default 5 rounds).
With no arguments (as ``make bench`` runs it) it compares this tree with itself on a small benchmark floor
(``bench_build_som.make_floor``, 3 rounds): the ratio's distance from 1 is the noise of the comparison here.
The seventh pass of docs/build-som.md quotes it.
"""
from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def rusage_child(cmd: list[str]) -> None:
    """Child: run ``cmd`` and print its wall seconds and own rusage (CPU s, user, system, peak MB) as JSON."""
    import resource

    t = time.perf_counter()
    proc = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, check=False)
    wall = time.perf_counter() - t
    if proc.returncode:
        sys.stderr.write(proc.stderr)
        raise SystemExit(proc.returncode)
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    print(json.dumps({"wall": wall, "user": ru.ru_utime, "system": ru.ru_stime, "peak_mb": ru.ru_maxrss / 1024.0}))


def run_side(src: str, scene: str, out: str, options: list[str]) -> dict:
    """One build of ``scene`` by the CLI of the tree ``src``, measured by :func:`rusage_child`."""
    env = {**os.environ, "PYTHONPATH": src}
    cli = [sys.executable, "-m", "somgen.cli", "--quiet", "build-som", scene, "--out", out, "--overwrite", *options]
    proc = subprocess.run([sys.executable, __file__, "--rusage", *cli], env=env, capture_output=True, text=True,
                          check=False)
    if proc.returncode:
        raise SystemExit(f"build-som with {src} failed: {proc.stderr.strip()[-500:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def compare(before: str, after: str, scene: str, rounds: int, options: list[str]) -> dict:
    """The figures of the module docstring."""
    sides = {"before": before, "after": after}
    runs: dict[str, list[dict]] = {k: [] for k in sides}
    load = [os.getloadavg()[0]]
    with tempfile.TemporaryDirectory() as tmp:
        for name, src in sides.items():   # warm-up, not counted
            run_side(src, scene, str(Path(tmp) / name), options)
        for i in range(rounds):
            order = list(sides) if i % 2 == 0 else list(reversed(list(sides)))
            for name in order:
                runs[name].append(run_side(sides[name], scene, str(Path(tmp) / name), options))
    load.append(os.getloadavg()[0])

    def med(rs: list[dict], key) -> float:
        return round(statistics.median(key(r) for r in rs), 3)

    result: dict = {}
    for name, rs in runs.items():
        result[name] = {"src": sides[name], "cpu_seconds": med(rs, lambda r: r["user"] + r["system"]),
                        "user_seconds": med(rs, lambda r: r["user"]), "system_seconds": med(rs, lambda r: r["system"]),
                        "wall_seconds": med(rs, lambda r: r["wall"]), "peak_rss_mb": med(rs, lambda r: r["peak_mb"]),
                        "cpu_runs": [round(r["user"] + r["system"], 2) for r in rs]}
    result.update({"scene": scene, "options": options, "rounds": rounds,
                   "cpu_ratio_after_over_before": round(result["after"]["cpu_seconds"] / result["before"]["cpu_seconds"], 3),
                   "load_average": [round(x, 2) for x in load], "cpus": os.cpu_count()})
    return result


def main(argv: list[str]) -> None:
    options = argv[argv.index("--") + 1:] if "--" in argv else []
    argv = argv[:argv.index("--")] if "--" in argv else argv
    rounds = 5
    if "--rounds" in argv:
        i = argv.index("--rounds")
        rounds = int(argv[i + 1])
        argv = argv[:i] + argv[i + 2:]
    if not argv:   # this tree against itself on a small floor
        sys.path.insert(0, str(Path(__file__).parent))
        from bench_build_som import make_floor, write_glb

        src = str(Path(__file__).resolve().parent.parent / "src")
        with tempfile.TemporaryDirectory() as tmp:
            glb = write_glb(make_floor(size=(8.0, 6.0), rooms=(2, 1), objects_per_room=10), Path(tmp) / "small.glb")
            print(json.dumps(compare(src, src, str(glb), 3, options), indent=1))
        return
    if len(argv) != 3:
        raise SystemExit(__doc__)
    before, after, scene = argv
    print(json.dumps(compare(before, after, scene, rounds, options), indent=1))


if __name__ == "__main__":
    if sys.argv[1:2] == ["--rusage"]:
        rusage_child(sys.argv[2:])
    else:
        main(sys.argv[1:])
