"""Build the Semantic Occupancy Map of a synthetic house and print what it holds.

Usage: python examples/build_som.py [OUT_DIR]   (default: a temporary folder)

Writes OUT_DIR/house/house.glb (+ its other label forms), OUT_DIR/soms/house/floor_0/som.h5 and
OUT_DIR/soms/house/build_report.json. Captures use 64 x 64 images to stay fast; the command line
default is 128 x 128.
"""
import json
import sys
import tempfile
from pathlib import Path

import somgen


def main(out: Path) -> None:
    house = somgen.synth_house(seed=0, out=out / "house" / "house.glb")
    soms = somgen.build_som(house.path, out / "soms", width=64, height=64, progress=False)
    report = json.loads((out / "soms" / "house" / "build_report.json").read_text())
    for som in soms:
        names = som.preset.names
        area = (som.class_probabilities() > 0.5).sum(axis=(0, 1)) * som.grid.resolution ** 2
        top = sorted(((a, names[c]) for c, a in enumerate(area) if a > 0), reverse=True)[:6]
        cell = som.grid.resolution ** 2
        print(f"floor {som.meta['floor_index']} at y = {som.meta['floor_height']:.2f} m: {som.shape[0]} x {som.shape[1]} "
              f"cells, explorable {som.explorable.sum() * cell:.1f} m2, navigable {som.navigable.sum() * cell:.1f} m2")
        print("  largest classes (m2): " + ", ".join(f"{n} {a:.2f}" for a, n in top))
        chair = som.channel("chair")
        print(f"  chair cells with p > 0.5: {int((chair > 0.5).sum())}, mean p there {float(chair[chair > 0.5].mean()):.2f}"
              if (chair > 0.5).any() else "  no chair on this floor")
    print(f"{report['captures']} captures, {report['rays']} rays, {report['seconds']['total']:.1f} s "
          f"-> {out / 'soms' / 'house'}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp()))
