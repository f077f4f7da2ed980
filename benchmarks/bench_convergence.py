"""Convergence of the SOM with capture density: image size and lattice step against a dense reference.

For each scene floor, builds the SOM with image sizes 64/128/192/256 on the 0.5 m lattice and with
lattice steps 0.25/1.0 m at 128 x 128, and compares every map with the reference (256 x 256 on the 0.5 m
lattice, the densest the machine affords for the whole table): the share of cells that differ in
occupied (``B(occupancy)``, DESIGN.md) and in explorable, relative to the reference's occupied /
explorable cells, the mean absolute difference of the class probabilities over explorable cells, and
what each build cost (rays, CPU seconds of the whole build). Prints one JSON object; docs/build-som.md
quotes it.

Scenes: synthetic houses (seeds 0 and 3, one storey). The real MORSE building of shared/data is left
out: its 1,180 m2 floor needs 2.1 G rays for the reference alone. Usage: ``python benchmarks/bench_convergence.py [--quick]``.
"""
from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

SIZES = (64, 128, 192, 256)
LATTICES = (0.25, 1.0)
REFERENCE = (256, 0.5)


def _build(scene, out: Path, size: int, step: float, **kw):
    from somgen.som.build import build_som

    t, c = time.perf_counter(), time.process_time()
    soms = build_som(scene, out, width=size, height=size, lattice_step=step, progress=False, overwrite=True, **kw)
    report = json.loads(next(out.glob("*/build_report.json")).read_text())
    return soms[0], {"rays": report["rays"], "cpu_seconds": round(time.process_time() - c, 2),
                     "wall_seconds": round(time.perf_counter() - t, 2)}


def compare(som, ref) -> dict:
    """Cells that differ from the reference, relative to its occupied / explorable cells."""
    occ, occ_ref = som.obstacles(), ref.obstacles()
    exp, exp_ref = som.explorable, ref.explorable
    c = ref.num_classes
    p = som.data[..., :c].astype(np.int16)
    p_ref = ref.data[..., :c].astype(np.int16)
    both = exp | exp_ref
    return {"occupied_cells": int(occ.sum()), "occupied_differ_pct": round(100 * (occ != occ_ref).sum() / max(1, occ_ref.sum()), 2),
            "explorable_differ_pct": round(100 * (exp != exp_ref).sum() / max(1, exp_ref.sum()), 2),
            "probability_mad": round(float(np.abs(p - p_ref)[both].mean() / 255.0), 4)}


def study(scene, tmp: Path, sizes, lattices, **kw) -> dict:
    ref, ref_cost = _build(scene, tmp / "ref", *REFERENCE, **kw)
    rows = []
    for size in sizes:
        som, cost = (ref, ref_cost) if (size, 0.5) == REFERENCE else _build(scene, tmp / f"s{size}", size, 0.5, **kw)
        rows.append({"image": size, "lattice_m": 0.5, **compare(som, ref), **cost})
    for step in lattices:
        som, cost = _build(scene, tmp / f"l{step}", 128, step, **kw)
        rows.append({"image": 128, "lattice_m": step, **compare(som, ref), **cost})
    return {"map_shape": list(ref.shape), "reference_occupied_cells": int(ref.obstacles().sum()),
            "reference_explorable_cells": int(ref.explorable.sum()), "rows": rows}


def main(argv: list[str]) -> None:
    from somgen.scene.synth import synth_house

    quick = "--quick" in argv
    load = [os.getloadavg()[0]]
    sizes, lattices = ((64, 128, 256), ()) if quick else (SIZES, LATTICES)
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        for seed in ((0,) if quick else (0, 3)):
            house = synth_house(seed, out=root / f"synth_{seed}" / f"synth_{seed}.glb")
            out[f"synth_{seed}"] = study(house.path, root / f"b{seed}", sizes, lattices)
    load.append(os.getloadavg()[0])
    print(json.dumps({"reference": {"image": REFERENCE[0], "lattice_m": REFERENCE[1]}, "scenes": out,
                      "load_average": [round(x, 2) for x in load], "cpus": os.cpu_count()}, indent=1))


if __name__ == "__main__":
    main(sys.argv[1:])
