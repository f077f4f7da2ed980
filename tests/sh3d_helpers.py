"""Helpers for the Sweet Home 3D importer tests: synthetic homes, a GLB's nodes, box tests on triangles."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import trimesh

from conftest import SWEETHOME

RES = SWEETHOME / "resources"
MODELS = "com/eteks/sweethome3d/io/resources"

#: A 2 x 1 x 4 box with a small marker box in its (+x, +y, +z) corner, as two OBJ groups.
MARKER_OBJ = """g body
v 0 0 0
v 2 0 0
v 2 1 0
v 0 1 0
v 0 0 4
v 2 0 4
v 2 1 4
v 0 1 4
f 1 2 3 4
f 5 8 7 6
f 1 5 6 2
f 4 3 7 8
f 1 4 8 5
f 2 6 7 3
g marker
v 1.8 0.9 3.8
v 2 0.9 3.8
v 2 1 3.8
v 1.8 1 3.8
v 1.8 0.9 4
v 2 0.9 4
v 2 1 4
v 1.8 1 4
f 9 10 11 12
f 13 16 15 14
f 9 13 14 10
f 12 11 15 16
f 9 12 16 13
f 10 14 15 11
"""

WALLS = """
  <wall id='w0' wallAtStart='w3' wallAtEnd='w1' xStart='0' yStart='0' xEnd='400' yEnd='0' height='250' thickness='10'/>
  <wall id='w1' wallAtStart='w0' wallAtEnd='w2' xStart='400' yStart='0' xEnd='400' yEnd='300' height='250' thickness='10'/>
  <wall id='w2' wallAtStart='w1' wallAtEnd='w3' xStart='400' yStart='300' xEnd='0' yEnd='300' height='250' thickness='10'/>
  <wall id='w3' wallAtStart='w2' wallAtEnd='w0' xStart='0' yStart='300' xEnd='0' yEnd='0' height='250' thickness='10'/>
  <room name='Room'><point x='0' y='0'/><point x='400' y='0'/><point x='400' y='300'/><point x='0' y='300'/></room>
"""

HOME = f"""<?xml version='1.0'?>
<home version='5500' name='Test.sh3d' wallHeight='250.0'>
  <pieceOfFurniture catalogId='eTeks#bed140x190' name='Bed 140x190' model='test/marker.obj'
      x='200' y='150' elevation='10' angle='1.5707964' width='140' depth='190' height='50'/>
  <pieceOfFurniture catalogId='eTeks#fittedBath' name='Fitted bath' model='test/marker.obj'
      x='100' y='60' width='100' depth='60' height='40' modelRotation='0 0 -1 0 1 0 1 0 0' modelMirrored='true'/>
  <pieceOfFurniture catalogId='eTeks#chair' name='Chair' model='missing/chair.obj'
      x='100' y='200' width='40' depth='40' height='90'/>
  <doorOrWindow catalogId='eTeks#door' name='Door' model='{MODELS}/door.obj'
      x='200' y='300' width='90' depth='10' height='210'/>
  <doorOrWindow catalogId='eTeks#window85x123' name='Small window' model='{MODELS}/window85x123.obj'
      x='400' y='150' elevation='100' angle='1.5707964' width='100' depth='10' height='100'/>
  <doorOrWindow catalogId='eTeks#frenchWindow85x200' name='French window' model='{MODELS}/frenchWindow85x200.obj'
      x='0' y='150' angle='1.5707964' width='80' depth='10' height='200'/>
  {WALLS}
</home>
"""

TWO_LEVELS = f"""<?xml version='1.0'?>
<home version='5500' name='Two.sh3d' wallHeight='250.0'>
  <level id='L0' name='Ground' elevation='0' floorThickness='12' height='250' elevationIndex='0'/>
  <level id='L1' name='Upstairs' elevation='262' floorThickness='12' height='240' elevationIndex='0'/>
  <level id='L2' name='Roof' elevation='502' floorThickness='12' height='100' elevationIndex='0'/>
  <pieceOfFurniture level='L1' catalogId='eTeks#bed' name='Bed' model='test/marker.obj'
      x='200' y='150' elevation='20' width='100' depth='200' height='50'/>
  <pieceOfFurniture level='L0' catalogId='eTeks#chair' name='Chair' model='test/marker.obj'
      x='100' y='100' width='40' depth='40' height='90'/>
  <pieceOfFurniture level='L0' catalogId='eTeks#sofa' name='Sofa' model='test/marker.obj' visible='false'
      x='300' y='100' width='150' depth='80' height='80'/>
  {WALLS.replace("<wall ", "<wall level='L0' ").replace("<room ", "<room level='L0' ")}
  {WALLS.replace("<wall id='w", "<wall level='L1' id='u").replace("<room ", "<room level='L1' ")}
</home>
"""


def _steps_obj(n: int = 4) -> str:
    """A staircase model of ``n`` boxes along x, step k rising to (k + 1) / n of the height."""
    lines = []
    for k in range(n):
        x0, x1, y1 = k / n, (k + 1) / n, (k + 1) / n
        lines += [f"v {x} {y} {z}" for x in (x0, x1) for y in (0, y1) for z in (0, 1)]
        o = 8 * k + 1  # corners 4x + 2y + z of this box, 1-based
        quads = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]
        lines += ["f " + " ".join(str(o + i) for i in q) for q in quads]
    return "g steps\n" + "\n".join(lines) + "\n"


STEPS_OBJ = _steps_obj()

#: TWO_LEVELS with a four-step staircase on the ground floor (turned 90 degrees, 3 m high, so its top
#: step rises 38 cm above the upstairs floor): its hole in the upstairs floor and in the ground-floor
#: ceiling is plan x 280..360 cm, y 50..250 cm.
STAIRS = TWO_LEVELS.replace("  <pieceOfFurniture level='L0' catalogId='eTeks#chair'", """  <pieceOfFurniture level='L0' catalogId='eTeks#staircase' name='Staircase' model='test/steps.obj'
      x='320' y='150' angle='1.5707964' width='200' depth='80' height='300' movable='false'
      staircaseCutOutShape='M0,0 v1 h1 v-1 z'/>
  <pieceOfFurniture level='L0' catalogId='eTeks#chair'""")
STAIR_HOLE = ((2.8, 3.6), (0.5, 2.5))


def write_home(folder: Path, text: str, name: str = "home.xml") -> Path:
    """Write a home XML and the marker model it uses into ``folder``."""
    (folder / "test").mkdir(parents=True, exist_ok=True)
    (folder / "test" / "marker.obj").write_text(MARKER_OBJ)
    (folder / "test" / "steps.obj").write_text(STEPS_OBJ)
    path = folder / name
    path.write_text(text)
    return path


def glb_nodes(path: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Node name -> (world vertices, faces) of a GLB."""
    scene = trimesh.load(str(path), force="scene", process=False)
    out = {}
    for node in scene.graph.nodes_geometry:
        transform, geom_name = scene.graph[node]
        geom = scene.geometry[geom_name]
        out[str(node)] = (trimesh.transformations.transform_points(np.asarray(geom.vertices, float), transform),
                          np.asarray(geom.faces))
    return out


def sidecars(glb: Path) -> tuple[dict, dict]:
    """(levels.json, import.json) beside a GLB."""
    stem = glb.with_suffix("")
    levels = json.loads(stem.with_name(stem.name + ".levels.json").read_text())
    report = json.loads(stem.with_name(stem.name + ".import.json").read_text())
    return levels, report


def to_local(vertices: np.ndarray, centre_xz, angle: float) -> np.ndarray:
    """World vertices in a piece's frame: plan offset from its centre, turned back by its angle."""
    c, s = np.cos(angle), np.sin(angle)
    dx, dz = vertices[:, 0] - centre_xz[0], vertices[:, 2] - centre_xz[1]
    return np.column_stack([dx * c + dz * s, vertices[:, 1], -dx * s + dz * c])


def triangles_in_box(vertices: np.ndarray, faces: np.ndarray, lo, hi) -> int:
    """Number of triangles whose bounding box overlaps the open box ``lo < p < hi`` (conservative)."""
    if len(faces) == 0:
        return 0
    tri = vertices[faces]
    tmin, tmax = tri.min(axis=1), tri.max(axis=1)
    hit = np.all((tmax > np.asarray(lo)) & (tmin < np.asarray(hi)), axis=1)
    return int(hit.sum())
