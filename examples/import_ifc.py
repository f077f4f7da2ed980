"""Import an IFC building model as a labelled scene, then build one Semantic Occupancy Map per storey.

    python examples/import_ifc.py [OUT_DIR] [MODEL.ifc]

Without a model it writes somgen's small two-storey fixture house (IFC4, millimetres, German and French
furniture names) with ifcopenshell's own API first. Needs the extra ``somgen[ifc]``.
Writes OUT_DIR/house.glb (+ .levels.json, .rooms.json, .import.json) and OUT_DIR/soms/house/floor_<k>/som.h5.
"""
from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

from somgen import build_som, import_ifc
from somgen.scene.ifc import sidecar_paths
from somgen.scene.ifc.fixture import write_ifc_house


def main(out_dir: Path, model: Path | None) -> None:
    model = model or write_ifc_house(out_dir / "house.ifc")
    glb = import_ifc(model, out_dir / f"{model.stem}.glb", progress=False)
    report = json.loads(sidecar_paths(glb)["report"].read_text())
    print(f"{glb}: {report['counts']['elements']} elements ({report['schema']}), "
          f"{100 * report['labelled_share']:.0f} % labelled, dropped {report['dropped']}")
    print("elements per class:", ", ".join(f"{k} {v}" for k, v in report["per_class"].items()))
    for som in build_som(glb, out_dir / "soms", progress=False, width=64, height=64):
        print(f"floor {som.meta['floor_index']} at {float(som.meta['floor_height']):.2f} m: "
              f"{som.navigable.sum() * som.grid.resolution ** 2:.1f} m2 navigable")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp()),
         Path(sys.argv[2]) if len(sys.argv) > 2 else None)
