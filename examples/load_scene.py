"""Write one small room in the three label forms, load each, find its floor and its navigable area.

Run: python examples/load_scene.py [OUT_DIR]
"""
import json
import sys
import tempfile
from pathlib import Path

import numpy as np
import trimesh
from PIL import Image

import somgen
from somgen.scene.floors import find_floors
from somgen.scene.navigable import floor_extent, navigable_mask

out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp())
out.mkdir(parents=True, exist_ok=True)

# A 5 x 4 m room (world frame, +Y up): floor slab, four walls, a sofa, a low coffee table, a shelf
# hanging at 1.6 m (above the agent's 1.5 m: it does not block) and a 0.15 m platform (climbable).
boxes = [("floor_0", "floor", (0, -0.1, 0), (5, 0, 4)),
         ("wall_1", "wall", (-0.1, 0, -0.1), (5.1, 2.5, 0)), ("wall_2", "wall", (-0.1, 0, 4), (5.1, 2.5, 4.1)),
         ("wall_3", "wall", (-0.1, 0, 0), (0, 2.5, 4)), ("wall_4", "wall", (5, 0, 0), (5.1, 2.5, 4)),
         ("Sofa.003", "sofa", (0.2, 0, 0.2), (2.4, 0.8, 1.1)), ("coffee table", "table", (0.8, 0, 1.6), (1.8, 0.4, 2.2)),
         ("wall shelf", "shelving", (3.0, 1.6, 0.0), (4.5, 1.9, 0.4)), ("raised floor", "floor", (3.0, 0, 2.5), (4.5, 0.15, 3.8))]

# 1. Named nodes: one GLB node per object, named like an interior-design export.
scene = trimesh.Scene()
for name, _, lo, hi in boxes:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    scene.add_geometry(trimesh.creation.box(extents=hi - lo), node_name=name,
                       transform=trimesh.transformations.translation_matrix((lo + hi) / 2))
scene.export(out / "room.glb")

# 2. Matterport3D/Habitat: a Z-up semantic PLY with a per-face object_id and a .house with O and C records.
parts = [trimesh.creation.box(extents=np.subtract(hi, lo)).apply_translation(np.add(lo, hi) / 2) for _, _, lo, hi in boxes]
vertices = np.concatenate([p.vertices for p in parts])
faces = np.concatenate([p.faces + sum(len(q.vertices) for q in parts[:k]) for k, p in enumerate(parts)])
object_id = np.repeat(np.arange(len(parts)), [len(p.faces) for p in parts])
z_up = np.stack([vertices[:, 0], -vertices[:, 2], vertices[:, 1]], axis=1)   # inverse of (x, y, z) -> (x, z, -y)
mp3d = trimesh.Trimesh(z_up, faces, process=False)
mp3d.face_attributes["object_id"] = object_id.astype(np.int32)
(out / "room_mp3d").mkdir(exist_ok=True)
(out / "room_mp3d" / "room_semantic.ply").write_bytes(trimesh.exchange.ply.export_ply(mp3d, include_attributes=True))
mpcat40 = {"floor": 2, "wall": 1, "sofa": 10, "table": 5, "shelving": 31}
cats = sorted({c for _, c, _, _ in boxes})
house = ["ASCII 1.1"] + [f"C {k} {k} {c} {mpcat40[c]} {c} 0 0 0 0 0" for k, c in enumerate(cats)]
house += [f"O {k} 0 {cats.index(c)} 0 0 0 1 0 0 0 1 0 1 1 1 0 0 0 0 0 0 0 0" for k, (_, c, _, _) in enumerate(boxes)]
(out / "room_mp3d" / "room.house").write_text("\n".join(house) + "\n")

# 3. HM3D: the same Z-up mesh with one vertex colour per object, and the colour -> name table.
colours = np.array([[30 * k + 10, 255 - 20 * k, 128] for k in range(len(boxes))], np.uint8)
per_vertex = np.repeat(colours, [len(p.vertices) for p in parts], axis=0)
hm = trimesh.Trimesh(z_up, faces, vertex_colors=np.c_[per_vertex, np.full(len(per_vertex), 255, np.uint8)], process=False)
(out / "room_hm3d").mkdir(exist_ok=True)
trimesh.Scene(hm).export(out / "room_hm3d" / "room.semantic.glb")
lines = ["HM3D Semantic Annotations"] + [f'{k + 1},{"%02X%02X%02X" % tuple(int(v) for v in colours[k])},"{n}",0'
                                         for k, (n, _, _, _) in enumerate(boxes)]
(out / "room_hm3d" / "room.semantic.txt").write_text("\n".join(lines) + "\n")

report = {}
for path in (out / "room.glb", out / "room_mp3d" / "room_semantic.ply", out / "room_hm3d" / "room.semantic.glb"):
    mesh = somgen.load_scene(path)                      # the form is detected from the files present
    floor = find_floors(mesh)[0]
    grid = somgen.MapGrid.fit(*floor_extent(mesh, floor), resolution=0.05, margin=0.5)
    nav = navigable_mask(mesh, floor, grid)             # Habitat's defaults: 1.5 m tall, 0.1 m radius, 0.2 m climb
    free_m2 = float(nav.sum() * grid.resolution ** 2)
    report[mesh.report["form"]] = {"faces": mesh.report["faces"], "face_counts": mesh.report["face_counts"],
                                   "floor_y": round(floor.floor_y, 3), "navigable_m2": round(free_m2, 2)}
    print(f"{path.relative_to(out)}: {mesh.report['form']}, {mesh.report['faces']} faces {mesh.report['face_counts']}, "
          f"floor at y = {floor.floor_y:.2f} m, {free_m2:.2f} m2 navigable on a {grid.shape[0]} x {grid.shape[1]} grid")
Image.fromarray((nav[::-1] * 255).astype(np.uint8)).save(out / "navigable.png")   # rows follow +Z; flip for a plan view
(out / "report.json").write_text(json.dumps(report, indent=1))
print(f"wrote {out / 'navigable.png'} and {out / 'report.json'}")
