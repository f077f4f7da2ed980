"""Make a small SOM in memory, write it, read it back and query it with MapGrid.

Run: python examples/read_som.py [OUT_DIR]
"""
import sys
import tempfile
from pathlib import Path

import numpy as np

import somgen

out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp())
preset = somgen.load_preset("mp3d")
grid = somgen.MapGrid.centred(0.0, 0.0, shape=(80, 100))          # 4 m x 5 m at 5 cm
probs = np.zeros(grid.shape + (len(preset),), np.float32)
row, col = grid.world_to_cell(np.array([0.5]), np.array([-0.2]))   # a chair at x = 0.5, z = -0.2
probs[row[0] - 4:row[0] + 4, col[0] - 4:col[0] + 4, preset.index("chair")] = 1.0
explorable = np.ones(grid.shape, bool)
som = somgen.SOM.from_probabilities(probs, explorable, explorable.copy(), grid, preset,
                                    {"floor_index": 0, "floor_height": 0.0, "scene_id": "example"})
path = somgen.write_som(out / "som.h5", som)
back = somgen.read_som(path)
x, z = back.grid.cell_to_world(row, col)
print(f"wrote {path}; cell {int(row[0]), int(col[0])} at x={x[0]:.3f} z={z[0]:.3f} holds "
      f"{back.preset.names[int(back.data[row[0], col[0], :-1].argmax())]}, occupancy {back.occupancy()[row[0], col[0]]:.2f}")
somgen.render_som(back, out / "som.png")
print(f"rendered {out / 'som.png'}")
