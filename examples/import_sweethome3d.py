"""Import a Sweet Home 3D home as a labelled scene, then build its Semantic Occupancy Map.

    python examples/import_sweethome3d.py [OUT_DIR] [HOME.xml|HOME.sh3d]

Without a home it takes the Studio example of ../shared/data/sweethome3d (or $SOMGEN_SHARED/data/...).
Writes OUT_DIR/Studio.glb (+ .levels.json, .import.json) and OUT_DIR/soms/Studio/floor_0/som.h5
(OUT_DIR defaults to a temporary folder).
"""
from __future__ import annotations

import json
import os
import sys
import tempfile
from pathlib import Path

from somgen import build_som, import_sweethome3d

SHARED = Path(os.environ.get("SOMGEN_SHARED", Path(__file__).resolve().parents[2] / "shared"))


def main(out_dir: Path, home: Path) -> None:
    glb = import_sweethome3d(home, out_dir / f"{home.stem}.glb", progress=False)
    report = json.loads(glb.with_name(f"{home.stem}.import.json").read_text())
    levels = json.loads(glb.with_name(f"{home.stem}.levels.json").read_text())["levels"]
    print(f"{glb}: {report['counts']['pieces']} pieces, {report['counts']['walls']} walls, "
          f"{len(levels)} level(s) with rooms, {len(report['warnings'])} warning(s)")
    print("pieces per class:", ", ".join(f"{k} {v}" for k, v in report["pieces_per_class"].items()))
    soms = build_som(glb, out_dir / "soms", progress=False, width=64, height=64)
    for som in soms:
        occupied = som.obstacles().mean() * 100
        print(f"floor {som.meta['floor_index']}: SOM {som.shape[0]} x {som.shape[1]} cells, "
              f"{som.navigable.sum()} navigable, {occupied:.1f}% of the map occupied")


if __name__ == "__main__":
    home = Path(sys.argv[2]) if len(sys.argv) > 2 else SHARED / "data" / "sweethome3d" / "examples" / "Studio.xml"
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp()), home)
