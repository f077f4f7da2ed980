"""Before / after: the whole ``somgen build-som`` CLI of two source trees on the same scene; prints JSON.

On a machine whose speed moves between runs (a shared virtual machine), comparing figures of two benchmark
runs an hour apart compares the hours as much as the code. This runs the two checkouts' CLIs interleaved
(before, after, after, before, ...), after one warm-up run of each that is not counted, and reports per side
the medians (and spreads) of CPU seconds (user + system, both also apart), wall seconds and peak memory, each
run's own rusage (:func:`bench_build_som._timed`), with ``cpu_ratio_after_over_before``. Both sides use this
interpreter and its installed packages; only ``somgen`` comes from each tree (first on ``PYTHONPATH``), its
bytecode compiled first as :mod:`bench_build_som` does.

Usage: ``python benchmarks/bench_checkouts.py BEFORE_SRC AFTER_SRC SCENE [--rounds K] [-- build-som options]``
(``*_SRC``: a checkout's ``src`` folder, e.g. of ``git worktree add /tmp/before <commit>``; default 5 rounds).
With no arguments (as ``make bench`` runs it) it compares this tree with itself on a small benchmark floor
(``bench_build_som.make_floor``, 3 rounds): the ratio's distance from 1 is the noise of the comparison here.
The seventh pass of docs/build-som.md quotes it.
"""
from __future__ import annotations

import compileall
import json
import os
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from bench_build_som import SRC, _arg, _stats, _timed, make_floor, write_glb


def order(rounds: int) -> list[str]:
    """The sides of each counted run: before, after, then after, before, ... (each side as often first)."""
    return [side for i in range(rounds) for side in (("before", "after") if i % 2 == 0 else ("after", "before"))]


def run_side(src: str, scene: str, out: str, options: list[str]) -> dict:
    """One build of ``scene`` by the CLI of the tree ``src``, measured by ``bench_build_som``'s rusage wrapper."""
    cli = [sys.executable, "-m", "somgen.cli", "--quiet", "build-som", scene, "--out", out, "--overwrite", *options]
    return _timed(cli, src)


def compare(before: str, after: str, scene: str, rounds: int, options: list[str]) -> dict:
    """The figures of the module docstring."""
    sides = {"before": before, "after": after}
    for src in set(sides.values()):
        compileall.compile_dir(str(Path(src) / "somgen"), quiet=1)
    runs: dict[str, list[dict]] = {k: [] for k in sides}
    load = [os.getloadavg()[0]]
    with tempfile.TemporaryDirectory() as tmp:
        for name, src in sides.items():   # warm-up, not counted
            run_side(src, scene, str(Path(tmp) / name), options)
        for name in order(rounds):
            runs[name].append(run_side(sides[name], scene, str(Path(tmp) / name), options))
    load.append(os.getloadavg()[0])
    result: dict = {name: {"src": sides[name], **{f"{key}_seconds": _stats([r[key] for r in rs])
                                                  for key in ("cpu", "user", "system", "wall")},
                           "peak_rss_mb": _stats([r["peak_rss_mb"] for r in rs])} for name, rs in runs.items()}
    result.update({"scene": scene, "options": options, "rounds": rounds,
                   "cpu_ratio_after_over_before": round(result["after"]["cpu_seconds"]["median"]
                                                        / result["before"]["cpu_seconds"]["median"], 3),
                   "load_average": [round(x, 2) for x in load], "cpus": os.cpu_count()})
    return result


def main(argv: list[str]) -> None:
    options = argv[argv.index("--") + 1:] if "--" in argv else []
    argv = argv[:argv.index("--")] if "--" in argv else argv
    rounds = _arg(argv, "--rounds", 5)
    if "--rounds" in argv:
        i = argv.index("--rounds")
        argv = argv[:i] + argv[i + 2:]
    if not argv:   # this tree against itself on a small floor
        with tempfile.TemporaryDirectory() as tmp:
            glb = write_glb(make_floor(size=(8.0, 6.0), rooms=(2, 1), objects_per_room=10), Path(tmp) / "small.glb")
            print(json.dumps(compare(SRC, SRC, str(glb), 3, options), indent=1))
        return
    if len(argv) != 3:
        raise SystemExit(__doc__)
    before, after, scene = argv
    print(json.dumps(compare(before, after, scene, rounds, options), indent=1))


if __name__ == "__main__":
    main(sys.argv[1:])
