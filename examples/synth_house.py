"""Make a two-storey synthetic house, read its truth back and rasterise the ground-truth masks.

Run: python examples/synth_house.py [OUT_DIR]
"""
import sys
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np

import somgen
from somgen.scene.synth import house_grid, read_truth, truth_masks

out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp())
house = somgen.synth_house(seed=3, storeys=2, out=out / "house.glb")
print(f"wrote {house.path} and {', '.join(p.name for p in house.files.values() if p is not None and p != house.path)}")

truth = read_truth(house.truth_path)
counts = Counter(o["class"] for o in truth["objects"])
print(f"{len(truth['objects'])} objects: " + ", ".join(f"{c} {n}" for c, n in counts.most_common(8)) + ", ...")

grid = house_grid(house, resolution=0.05)
for storey in house.storeys:
    masks = truth_masks(house, grid, storey.index)
    cell = grid.resolution ** 2
    busiest = sorted(masks["classes"].items(), key=lambda kv: -kv[1].sum())[:3]
    print(f"storey {storey.index} (floor y = {storey.floor_y} m): {len(storey.rooms)} rooms, "
          f"{masks['inside'].sum() * cell:.1f} m2 inside, {masks['free'].sum() * cell:.1f} m2 free; largest footprints: "
          + ", ".join(f"{c} {m.sum() * cell:.1f} m2" for c, m in busiest))

sofa = house.by_class("sofa")[0]
cushions = [o for o in house.objects if o.support == sofa.instance_id]
print(f"{sofa.name} at {np.round(sofa.footprint().mean(axis=0), 2).tolist()} carries {[c.name for c in cushions]}")
