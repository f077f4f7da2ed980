"""Import the seven Sweet Home 3D example homes, build their SOMs and check every movable piece.

Prints one JSON object: per home the cold import time (and its ratio to a baseline measured in the same
run: trimesh loading the home's distinct OBJ models, the I/O any importer pays), the warm import time
(models already parsed by this process), the SOM build time, the levels with rooms, the fraction of
movable pieces found as objects of their class in the SOM of their level, and how many opened doorways
are navigable at their centre. ``--images DIR`` also renders each SOM to
``DIR/sweethome3d_<home>[_floor<k>].png``.

    python benchmarks/bench_sweethome3d.py [--images docs/images] [--homes Studio,...] [--work DIR]
"""
from __future__ import annotations

import argparse
import json
import logging
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import trimesh

from somgen.render.som import render_som
from somgen.scene.sweethome3d.check import check_pieces
from somgen.scene.sweethome3d.models import clear_model_cache
from somgen.scene.sweethome3d import import_sweethome3d, sidecar_paths
from somgen.som.build import build_som

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "sweethome3d"


def baseline_seconds(xml: Path, resources: Path) -> float:
    """Seconds for trimesh to load every distinct model the home names (no placement, no output)."""
    models = sorted({e.get("model") for e in ET.parse(xml).getroot().iter() if e.get("model")})
    logging.getLogger("trimesh").setLevel(logging.WARNING)
    t = time.perf_counter()
    for m in models:
        if (resources / m).is_file():
            trimesh.load(str(resources / m), split_groups=True, group_material=False)
    return time.perf_counter() - t


def doorways_navigable(report: dict, soms: list) -> dict:
    """How many opened doors and windows have a navigable cell at their centre in the SOM of their level."""
    by_floor = {int(s.meta["floor_index"]): s for s in soms}
    checked, blocked = 0, []
    for p in report["pieces"]:
        som = by_floor.get(report["levels"][p["level"]]["floor_index"])
        if not p["open"] or som is None:
            continue
        r, c = som.grid.world_to_cell(*p["center_xz"])
        checked += 1
        if not (som.grid.contains(r, c) and som.navigable[int(r), int(c)]):
            blocked.append(p["node"])
    return {"checked": checked, "navigable": checked - len(blocked), "blocked": blocked}


def run(homes: list[str], work: Path, images: Path | None) -> dict:
    results = {}
    for name in homes:
        xml = DATA / "examples" / f"{name}.xml"
        base = baseline_seconds(xml, DATA / "resources")
        clear_model_cache()  # a cold import: every model parsed again
        t = time.perf_counter()
        glb = import_sweethome3d(xml, work / f"{name}.glb", progress=False, overwrite=True)
        t_import = time.perf_counter() - t
        t = time.perf_counter()
        import_sweethome3d(xml, work / f"{name}_warm.glb", progress=False, overwrite=True)
        t_warm = time.perf_counter() - t
        report = json.loads(sidecar_paths(glb)[1].read_text())
        t = time.perf_counter()
        soms = build_som(glb, work / "soms", progress=False, overwrite=True)
        t_build = time.perf_counter() - t
        check = check_pieces(report, soms)
        doorways = doorways_navigable(report, soms)
        if images is not None:
            for som in soms:
                k = int(som.meta["floor_index"])
                suffix = f"_floor{k}" if len(soms) > 1 else ""
                render_som(som, images / f"sweethome3d_{name}{suffix}.png")
        results[name] = {
            "pieces": report["counts"]["pieces"], "unlabeled": len(report["unlabeled"]),
            "warnings": len(report["warnings"]), "levels_with_rooms": len(soms),
            "import_s": round(t_import, 3), "baseline_model_load_s": round(base, 3),
            "import_over_baseline": round(t_import / base, 2) if base else None,
            "import_warm_s": round(t_warm, 3),
            "build_som_s": round(t_build, 2), "movable_checked": check["checked"],
            "movable_found": check["found"], "found_fraction": round(check["fraction"], 4),
            "missed": check["missed"], "doorways": doorways["checked"],
            "doorways_navigable": doorways["navigable"], "doorways_blocked": doorways["blocked"],
        }
    total_checked = sum(r["movable_checked"] for r in results.values())
    total_found = sum(r["movable_found"] for r in results.values())
    doors = sum(r["doorways"] for r in results.values())
    return {"homes": results, "movable_checked": total_checked, "movable_found": total_found,
            "doorways": doors, "doorways_navigable": sum(r["doorways_navigable"] for r in results.values()),
            "found_fraction": round(total_found / total_checked, 4) if total_checked else None}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--homes", default=",".join(sorted(p.stem for p in (DATA / "examples").glob("*.xml"))))
    ap.add_argument("--images", type=Path, default=None)
    ap.add_argument("--work", type=Path, default=None)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        work = args.work or Path(tmp)
        print(json.dumps(run(args.homes.split(","), work, args.images), indent=1))
    sys.stdout.flush()


if __name__ == "__main__":
    main()
