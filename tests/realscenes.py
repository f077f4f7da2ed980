"""Adversarial real-world-like scenes, generated in code as labelled GLBs (Y up), with their truth.

Each factory writes ``<dir>/<name>.glb`` (one node per box, named like the scenes that broke somgen:
node names, IFC-style names, unknown names with material names) and returns its path. The geometry
is boxes (and sloped slabs), so what each floor should be is known exactly (docs/build-som.md).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import trimesh

WALL = 0.1
DOOR_W, DOOR_H = 0.9, 2.0


class SceneBuilder:
    """Boxes with node names (and optional material names), exported as one GLB."""

    def __init__(self) -> None:
        self.scene = trimesh.Scene()
        self.count = 0

    def box(self, name: str, lo, hi, material: str | None = None, node: str | None = None) -> None:
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        b = trimesh.creation.box(extents=hi - lo)
        b.apply_translation((lo + hi) / 2)
        self.mesh(name, b, material, node)

    def mesh(self, name: str, mesh: trimesh.Trimesh, material: str | None = None, node: str | None = None) -> None:
        if material:
            mesh.visual = trimesh.visual.TextureVisuals(material=trimesh.visual.material.PBRMaterial(name=material))
        self.count += 1
        node = node or (f"{name}|{self.count}" if name.startswith("Ifc") else f"{name}_{self.count}")
        self.scene.add_geometry(mesh, node_name=node, geom_name=node)

    def room(self, x0, z0, x1, z1, y=0.0, height=2.6, doors=(), names=("floor", "ceiling", "wall"),
             ceiling: bool = True, slab: float = 0.1) -> None:
        """Floor slab (top at ``y``), ceiling slab, four walls; ``doors`` = ``[(side, centre)]`` with side in
        ``"x0" "x1" "z0" "z1"`` and centre the opening's coordinate along the wall."""
        fl, ce, wa = names
        self.box(fl, (x0 - WALL, y - slab, z0 - WALL), (x1 + WALL, y, z1 + WALL))
        if ceiling:
            self.box(ce, (x0 - WALL, y + height, z0 - WALL), (x1 + WALL, y + height + slab, z1 + WALL))
        top = y + height
        walls = {"z0": ((x0 - WALL, z0 - WALL), (x1 + WALL, z0), "x"), "z1": ((x0 - WALL, z1), (x1 + WALL, z1 + WALL), "x"),
                 "x0": ((x0 - WALL, z0), (x0, z1), "z"), "x1": ((x1, z0), (x1 + WALL, z1), "z")}
        for side, ((ax, az), (bx, bz), along) in walls.items():
            gaps = sorted(c for s, c in doors if s == side)
            lo_, hi_ = (ax, bx) if along == "x" else (az, bz)
            start = lo_
            for c in gaps:
                self._wall(wa, along, (ax, az), (bx, bz), start, c - DOOR_W / 2, y, top)
                self._wall(wa, along, (ax, az), (bx, bz), c - DOOR_W / 2, c + DOOR_W / 2, y + DOOR_H, top)
                start = c + DOOR_W / 2
            self._wall(wa, along, (ax, az), (bx, bz), start, hi_, y, top)

    def _wall(self, name, along, a, b, s0, s1, y0, y1) -> None:
        if s1 - s0 <= 1e-6 or y1 - y0 <= 1e-6:
            return
        if along == "x":
            self.box(name, (s0, y0, a[1]), (s1, y1, b[1]))
        else:
            self.box(name, (a[0], y0, s0), (b[0], y1, s1))

    def sloped(self, name: str, x0, x1, z0, z1, y0, y1, thickness=0.15) -> None:
        """A slab rising from height ``y0`` at ``z0`` to ``y1`` at ``z1`` (a roof pitch) over x0..x1."""
        length = float(np.hypot(z1 - z0, y1 - y0))
        b = trimesh.creation.box(extents=[x1 - x0, thickness, length])
        angle = np.arctan2(y1 - y0, z1 - z0)
        b.apply_transform(trimesh.transformations.rotation_matrix(-angle, [1, 0, 0]))
        b.apply_translation([(x0 + x1) / 2, (y0 + y1) / 2 + thickness / 2, (z0 + z1) / 2])
        self.mesh(name, b)

    def furnish(self, x0, z0, y=0.0) -> None:
        """A bed, a sofa, a table with two chairs and a cabinet, from corner ``(x0, z0)`` (needs 6 x 5 m)."""
        self.box("bed", (x0 + 0.3, y, z0 + 0.3), (x0 + 1.9, y + 0.5, z0 + 2.3))
        self.box("sofa", (x0 + 3.5, y, z0 + 0.3), (x0 + 5.5, y + 0.8, z0 + 1.2))
        self.box("table", (x0 + 2.5, y, z0 + 3.0), (x0 + 3.7, y + 0.75, z0 + 3.8))
        self.box("chair", (x0 + 2.0, y, z0 + 3.1), (x0 + 2.4, y + 0.9, z0 + 3.5))
        self.box("chair", (x0 + 3.9, y, z0 + 3.1), (x0 + 4.3, y + 0.9, z0 + 3.5))
        self.box("chest_of_drawers", (x0 + 5.0, y, z0 + 3.8), (x0 + 5.8, y + 0.9, z0 + 4.6))

    def write(self, path: Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        self.scene.export(path)
        return path


def house_on_ground(d: Path) -> Path:
    """A 6 x 5 m furnished house with an open front door, on a 30 x 30 m ground plane with garden furniture."""
    s = SceneBuilder()
    s.box("floor", (-12, -0.2, -12), (18, -0.0, 18), node="ground_floor_plane")
    s.room(0, 0, 6, 5, doors=[("z1", 3.0)])
    s.furnish(0, 0)
    s.box("table", (2.0, 0, 8.0), (3.2, 0.75, 9.0), node="garden_table")
    s.box("chair", (1.5, 0, 8.2), (1.9, 0.9, 8.6), node="garden_chair")
    return s.write(d / "house_ground.glb")


def building_on_ground_box(d: Path) -> Path:
    """The house standing on a 1.6 m solid plinth on top of a 24 x 24 m solid ground box."""
    s = SceneBuilder()
    s.box("floor", (-9, -4.0, -9), (15, -1.6, 15), node="terrain_floor")
    s.box("floor", (0.5, -1.6, 0.5), (5.5, -0.1, 4.5), node="plinth_floor")
    s.room(0, 0, 6, 5)
    s.furnish(0, 0)
    return s.write(d / "ground_box.glb")


def shelving_office(d: Path) -> Path:
    """A 10 x 8 m office with a 3.6 m ceiling and two 6 x 1.5 m shelving units along its walls, tops at 1.5 m."""
    s = SceneBuilder()
    s.room(0, 0, 10, 8, height=3.6)
    s.box("shelving", (0.0, 0, 0.0), (6.0, 1.5, 1.5))
    s.box("shelving", (0.0, 0, 6.5), (6.0, 1.5, 8.0))
    s.box("table", (7.0, 0, 3.0), (8.5, 0.75, 4.0))
    s.box("chair", (7.5, 0, 4.3), (7.9, 0.9, 4.7))
    return s.write(d / "office_shelves.glb")


def roof_house(d: Path, hidden_level: bool = False) -> Path:
    """The furnished house with an attic slab (top 2.7 m) under a sloped roof (eaves 2.7 m, ridge 5 m);
    ``hidden_level`` adds a ``.levels.json`` naming the empty attic slab as a level, as Sweet Home 3D's "Roof"."""
    s = SceneBuilder()
    s.room(0, 0, 6, 5, doors=[("x0", 2.5)])
    s.box("floor", (-0.1, 2.6, -0.1), (6.1, 2.7, 5.1), node="attic_floor")
    s.furnish(0, 0)
    s.sloped("ceiling", -0.3, 6.3, -0.3, 2.5, 2.7, 5.0)
    s.sloped("ceiling", -0.3, 6.3, 5.3, 2.5, 2.7, 5.0)
    path = s.write(d / ("roof_levels.glb" if hidden_level else "roof_house.glb"))
    if hidden_level:
        levels = {"levels": [{"index": 0, "floor_y": 0.0, "top_y": 2.7, "name": "Ground"},
                             {"index": 1, "floor_y": 2.7, "top_y": None, "name": "Roof"}]}
        path.with_name(path.stem + ".levels.json").write_text(json.dumps(levels))
    return path


def two_storeys_one_empty(d: Path) -> Path:
    """Ground floor furnished, upper floor (y = 3.0) an empty room: walls, door, window sill, no furniture."""
    s = SceneBuilder()
    s.room(0, 0, 6, 5, doors=[("z1", 3.0)])
    s.furnish(0, 0)
    s.room(0, 0, 6, 5, y=3.0, doors=[("z1", 3.0)])
    return s.write(d / "two_storeys.glb")


def wc_flat(d: Path) -> Path:
    """A 5 x 4 m room with a 1.4 x 1 m WC off its +x wall behind a door (a toilet at its far end): the
    paper's headings (0-180: -z, -x, +z) never look into it."""
    s = SceneBuilder()
    s.room(0, 0, 5, 4, doors=[("x1", 0.5)])
    s.box("wall", (5.0, 0, -0.1), (6.6, 2.6, 0.0))
    s.box("wall", (5.0, 0, 1.0), (6.6, 2.6, 1.1))
    s.box("wall", (6.5, 0, 0.0), (6.6, 2.6, 1.0))
    s.box("floor", (5.0, -0.1, -0.1), (6.6, 0.0, 1.1))
    s.box("ceiling", (5.0, 2.6, -0.1), (6.6, 2.7, 1.1))
    s.box("toilet", (5.95, 0, 0.2), (6.45, 0.4, 0.8))
    s.furnish(-0.5, -0.5)
    return s.write(d / "wc_flat.glb")


def material_named(d: Path) -> Path:
    """A room whose nodes have meaningless names ("Mesh.00k"); only the materials say anything."""
    s = SceneBuilder()
    s.box("x", (-0.1, -0.1, -0.1), (6.1, 0.0, 5.1), material="WoodFloorMat", node="Mesh.001")
    s.box("x", (-0.1, 2.6, -0.1), (6.1, 2.7, 5.1), material="WhitePlasterMat", node="Mesh.002")
    for k, (lo, hi) in enumerate([((-0.1, 0, -0.1), (6.1, 2.6, 0)), ((-0.1, 0, 5), (6.1, 2.6, 5.1)),
                                  ((-0.1, 0, 0), (0, 2.6, 5)), ((6, 0, 0), (6.1, 2.6, 5))]):
        s.box("x", lo, hi, material="WallPaintMat", node=f"Mesh.01{k}")
    s.box("x", (0.5, 0, 0.2), (2.3, 0.8, 0.6), material="DarkBrownWoodMat", node="Mesh.020")
    s.box("x", (4.5, 0, 4.3), (4.9, 1.4, 4.7), material="WhiteRiceLampMat", node="Mesh.021")
    s.box("x", (2.5, 0, 2.0), (4.0, 0.75, 3.0), material="OakTableMat", node="Mesh.022")
    return s.write(d / "materials.glb")


def ifc_house(d: Path) -> Path:
    """The house as an IFC exporter names it: IfcWallStandardCase|Wand|k, IfcSlab|Decke|k, an IfcSpace box
    filling the room and an IfcOpeningElement box in the doorway (both not physical)."""
    s = SceneBuilder()
    s.room(0, 0, 6, 5, doors=[("z0", 3.0)], names=("IfcSlab|Boden", "IfcSlab|Decke", "IfcWallStandardCase|Wand"))
    s.box("IfcSpace|Raum", (0, 0, 0), (6, 2.6, 5), node="IfcSpace|Raum|7")
    s.box("IfcOpeningElement|Tuer", (3.0 - DOOR_W / 2, 0, -0.1), (3.0 + DOOR_W / 2, DOOR_H, 0.0),
          node="IfcOpeningElement|Tuer|8")
    s.box("x", (0.3, 0, 0.3), (1.9, 0.5, 2.3), node="IfcFurniture|Doppelbett|4")
    s.box("x", (3.5, 0, 0.3), (5.5, 0.8, 1.2), node="IfcFurnishingElement|Sofa|5")
    s.box("x", (2.5, 0, 3.0), (3.7, 0.75, 3.8), node="IfcFurniture|Esstisch|6")
    s.box("x", (5.2, 0, 4.2), (5.7, 0.4, 4.8), node="IfcSanitaryTerminal|WC|9")
    return s.write(d / "ifc_house.glb")


def roof_levels(d: Path) -> Path:
    """:func:`roof_house` with the Sweet Home 3D style hidden "Roof" level."""
    return roof_house(d, hidden_level=True)


def wardrobe_room(d: Path) -> Path:
    """A 6 x 5 m room with a free-standing 1.2 x 0.6 x 2.2 m wardrobe: taller than the band, seen only from the side."""
    s = SceneBuilder()
    s.room(0, 0, 6, 5)
    s.box("cabinet", (2.4, 0, 2.2), (3.6, 2.2, 2.8), node="wardrobe_1")
    s.box("bed", (0.3, 0, 0.3), (1.9, 0.5, 2.3))
    return s.write(d / "wardrobe.glb")


#: House footprint of the house fixtures (walls included), for "nothing outside" checks.
HOUSE = (-WALL, -WALL, 6 + WALL, 5 + WALL)


def house_without_ceiling(d: Path) -> Path:
    """:func:`house_on_ground` drawn without a ceiling, as simulator buildings often are."""
    s = SceneBuilder()
    s.box("floor", (-12, -0.2, -12), (18, -0.0, 18), node="ground_floor_plane")
    s.room(0, 0, 6, 5, doors=[("z1", 3.0)], ceiling=False)
    s.furnish(0, 0)
    s.box("table", (2.0, 0, 8.0), (3.2, 0.75, 9.0), node="garden_table")
    return s.write(d / "house_open.glb")
