"""A small furnished two-storey IFC house written with ifcopenshell's own API (tests, examples, the demo).

``write_ifc_house(path, schema="IFC4")`` writes, in millimetres, a 8 x 6 m house with two storeys (0 and
3000 mm): exterior walls with a front door and windows, an interior wall per storey with a door in it,
floor slabs and a roof slab, a straight stair, IfcSpace boxes for every room (which must not become
geometry), IfcOpeningElement boxes that void the walls, and furniture named in German and French
(``Doppelbett``, ``Sessel``, ``Canapé``, ``Badewanne``...). :data:`HOUSE_TRUTH` lists what is in it, so
tests can check the import exactly.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: Storey elevations (m) and the storey height of the fixture house.
STOREYS = (("Erdgeschoss", 0.0), ("Obergeschoss", 3.0))
STOREY_HEIGHT = 3.0
WALL_T = 0.2


@dataclass(frozen=True)
class Piece:
    """A furnishing or sanitary element of the fixture: class expected after import, storey, box (m)."""

    name: str
    entity: str
    predefined: str | None
    expected: str
    storey: int
    x: float
    y: float
    w: float
    d: float
    h: float


#: Every furnishing element of the fixture with the class the import must give it.
HOUSE_TRUTH: tuple[Piece, ...] = (
    Piece("Canapé", "IfcFurniture", None, "sofa", 0, 1.0, 4.6, 2.0, 0.9, 0.8),
    Piece("Sessel", "IfcFurniture", None, "chair", 0, 3.6, 4.4, 0.8, 0.8, 0.9),
    Piece("Couchtisch", "IfcFurniture", None, "table", 0, 1.6, 3.0, 1.0, 0.6, 0.45),
    Piece("WC", "IfcSanitaryTerminal", "TOILETPAN", "toilet", 0, 7.2, 0.4, 0.4, 0.6, 0.4),
    Piece("Badewanne", "IfcSanitaryTerminal", "BATH", "bathtub", 0, 5.4, 4.9, 1.7, 0.8, 0.6),
    Piece("Lavabo", "IfcSanitaryTerminal", "WASHHANDBASIN", "sink", 0, 7.2, 2.2, 0.5, 0.4, 0.85),
    Piece("Doppelbett", "IfcFurniture", None, "bed", 1, 0.6, 3.4, 1.6, 2.0, 0.5),
    Piece("Armoire", "IfcFurniture", None, "cabinet", 1, 0.4, 0.4, 1.2, 0.6, 2.0),
    Piece("Table de chevet", "IfcFurniture", None, "chest_of_drawers", 1, 2.4, 5.0, 0.5, 0.4, 0.5),
    Piece("Schreibtisch", "IfcFurniture", None, "table", 1, 5.6, 5.0, 1.4, 0.7, 0.75),
    Piece("Bürostuhl", "IfcFurniture", None, "chair", 1, 6.0, 4.0, 0.6, 0.6, 1.0),
)
#: Doorways (storey, centre x, centre y, width) that the navigable area must cross.
DOORS = ((0, 2.5, 0.0, 1.0), (0, 5.0, 1.6, 0.9), (1, 4.0, 2.6, 0.9))
#: Rooms (IfcSpace) per storey: (name, x0, y0, x1, y1).
ROOMS = ((0, "Wohnzimmer", 0.0, 0.0, 5.0, 6.0), (0, "Bad", 5.0, 0.0, 8.0, 6.0),
         (1, "Chambre", 0.0, 0.0, 4.0, 6.0), (1, "Bureau", 4.0, 0.0, 8.0, 6.0))


def _box(x0: float, y0: float, z0: float, x1: float, y1: float, z1: float) -> tuple[list, list]:
    """Vertices and outward quad faces of an axis-aligned box (IFC local coordinates)."""
    v = [(x0, y0, z0), (x1, y0, z0), (x1, y1, z0), (x0, y1, z0), (x0, y0, z1), (x1, y0, z1), (x1, y1, z1), (x0, y1, z1)]
    f = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]]
    return v, f


class _Writer:
    """ifcopenshell.api calls shared by the fixture's elements."""

    def __init__(self, schema: str, unit: str = "mm") -> None:
        import ifcopenshell.api

        self.api = ifcopenshell.api
        self.schema = schema
        self.f = ifcopenshell.api.run("project.create_file", version=schema)
        if schema == "IFC2X3":  # IFC2X3 requires an owner history on every rooted entity
            import ifcopenshell.api.owner.settings as owner

            person = self.f.create_entity("IfcPerson", FamilyName="somgen")
            org = self.f.create_entity("IfcOrganization", Name="somgen")
            user = self.f.create_entity("IfcPersonAndOrganization", ThePerson=person, TheOrganization=org)
            app = self.f.create_entity("IfcApplication", ApplicationDeveloper=org, Version="1",
                                       ApplicationFullName="somgen fixture", ApplicationIdentifier="somgen")
            owner.get_user = lambda ifc: user  # type: ignore[assignment]  # ifcopenshell's hook for the owner
            owner.get_application = lambda ifc: app  # type: ignore[assignment]
        self.project = self.run("root.create_entity", ifc_class="IfcProject", name="Haus")
        length = self.run("unit.add_si_unit", unit_type="LENGTHUNIT", prefix="MILLI" if unit == "mm" else None)
        self.run("unit.assign_unit", units=[length])
        model = self.run("context.add_context", context_type="Model")
        self.body = self.run("context.add_context", context_type="Model", context_identifier="Body",
                             target_view="MODEL_VIEW", parent=model)
        self.scale = 0.001 if unit == "mm" else 1.0

    def run(self, command: str, **kw):
        return self.api.run(command, self.f, **kw)

    def place(self, product, x: float, y: float, z: float, angle_deg: float = 0.0) -> None:
        m = np.eye(4)
        a = np.radians(angle_deg)
        m[:3, :3] = [[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]]
        m[:3, 3] = (x, y, z)
        self.run("geometry.edit_object_placement", product=product, matrix=m, is_si=True)

    def element(self, ifc_class: str, name: str, box: tuple[float, ...], at: tuple[float, float, float],
                container, predefined: str | None = None, angle: float = 0.0):
        el = self.run("root.create_entity", ifc_class=ifc_class, name=name, predefined_type=predefined)
        self.place(el, *at, angle_deg=angle)
        v, f = _box(*box)
        rep = self.run("geometry.add_mesh_representation", context=self.body, vertices=[v], faces=[f])
        self.run("geometry.assign_representation", product=el, representation=rep)
        if container is not None:
            self.run("spatial.assign_container", products=[el], relating_structure=container)
        return el

    def typed(self, ifc_class: str, type_class: str, name: str, predefined: str | None, box, at, container):
        """An occurrence whose predefined type sits on its type object (the IFC2X3 way)."""
        el = self.element(ifc_class, name, box, at, container)
        t = self.run("root.create_entity", ifc_class=type_class, name=name, predefined_type=predefined)
        self.run("type.assign_type", related_objects=[el], relating_type=t)
        return el


def _wall_with_openings(w: _Writer, storey, z: float, x0: float, y0: float, x1: float, y1: float,
                        holes: list[tuple[float, float, float, str, str]]) -> None:
    """A wall along x or y from (x0, y0) to (x1, y1) with ``holes`` (centre along the wall, width, sill,
    filling kind "door"/"window", name), each an IfcOpeningElement voiding the wall and filled."""
    along_x = abs(x1 - x0) >= abs(y1 - y0)
    length = abs(x1 - x0) if along_x else abs(y1 - y0)
    angle = 0.0 if along_x else 90.0
    wall = w.element("IfcWall", "Wand", (0, -WALL_T / 2, 0, length, WALL_T / 2, STOREY_HEIGHT), (x0, y0, z), storey,
                     predefined="STANDARD" if w.schema != "IFC2X3" else None, angle=angle)
    for centre, width, sill, kind, name in holes:
        height = 2.1 if kind == "door" else 1.2
        ox, oy = (x0 + centre, y0) if along_x else (x0, y0 + centre)
        opening = w.element("IfcOpeningElement", "Öffnung", (-width / 2, -WALL_T, 0, width / 2, WALL_T, height),
                            (ox, oy, z + sill), None, angle=angle)
        w.run("feature.add_feature", feature=opening, element=wall)
        if kind == "door":
            fill = w.element("IfcDoor", name, (-width / 2, -0.03, 0, width / 2, 0.03, height), (ox, oy, z + sill),
                             storey, angle=angle)
        else:
            fill = w.element("IfcWindow", name, (-width / 2, -0.03, 0, width / 2, 0.03, height), (ox, oy, z + sill),
                             storey, angle=angle)
        w.run("feature.add_filling", opening=opening, element=fill)


def write_ifc_house(path: str | os.PathLike, schema: str = "IFC4", unit: str = "mm") -> Path:
    """Write the fixture house to ``path`` in ``schema`` (``IFC4`` or ``IFC2X3``), lengths in ``unit`` (``mm`` or
    ``m``); return the path."""
    if unit not in ("mm", "m"):
        raise ValueError(f"unit must be 'mm' or 'm', not {unit!r}")
    w = _Writer(schema, unit)
    site = w.run("root.create_entity", ifc_class="IfcSite", name="Grundstück")
    building = w.run("root.create_entity", ifc_class="IfcBuilding", name="Haus")
    w.run("aggregate.assign_object", products=[site], relating_object=w.project)
    w.run("aggregate.assign_object", products=[building], relating_object=site)
    storeys = []
    for name, elev in STOREYS:
        s = w.run("root.create_entity", ifc_class="IfcBuildingStorey", name=name)
        s.Elevation = elev / w.scale
        w.place(s, 0.0, 0.0, elev)
        w.run("aggregate.assign_object", products=[s], relating_object=building)
        storeys.append(s)
    for k, (storey, (_, z)) in enumerate(zip(storeys, STOREYS)):
        slab_type = "BASESLAB" if k == 0 else "FLOOR"
        w.element("IfcSlab", "Decke" if k else "Bodenplatte", (0, 0, -0.2, 8.0, 6.0, 0.0), (0, 0, z), storey,
                  predefined=slab_type)
        front = [(2.5, 1.0, 0.0, "door", "Haustür"), (6.5, 1.2, 0.9, "window", "Fenster")] if k == 0 else \
            [(2.0, 1.2, 0.9, "window", "Fenêtre")]
        _wall_with_openings(w, storey, z, 0, 0, 8, 0, front)
        _wall_with_openings(w, storey, z, 0, 6, 8, 6, [(2.5, 1.2, 0.9, "window", "Fenster")])
        _wall_with_openings(w, storey, z, 0, 0, 0, 6, [])
        _wall_with_openings(w, storey, z, 8, 0, 8, 6, [])
        inner_x, door_y = (5.0, 1.6) if k == 0 else (4.0, 2.6)
        _wall_with_openings(w, storey, z, inner_x, 0, inner_x, 6, [(door_y, 0.9, 0.0, "door", "Innentür")])
        for sk, name, x0, y0, x1, y1 in ROOMS:
            if sk == k:
                w.element("IfcSpace", name, (0, 0, 0, x1 - x0, y1 - y0, 2.5), (x0, y0, z), None)
                space = w.f.by_type("IfcSpace")[-1]
                space.LongName = name
                w.run("aggregate.assign_object", products=[space], relating_object=storey)
    roof = w.element("IfcSlab", "Dach", (0, 0, 0, 8.0, 6.0, 0.2), (0, 0, 6.0), storeys[1], predefined="ROOF")
    assert roof is not None
    # A straight stair of 16 steps along the living room's west wall, up to the upper storey; the upper slab
    # is left whole (the fixture checks labels and doorways, not stair navigation).
    stair = w.run("root.create_entity", ifc_class="IfcStair", name="Treppe", predefined_type="STRAIGHT_RUN_STAIR")
    w.place(stair, 0.2, 0.3, 0.0)
    verts: list[tuple[float, float, float]] = []
    faces: list[list[int]] = []
    for i in range(16):
        v, f = _box(0.0, i * 0.1, 0.0, 0.9, (i + 1) * 0.1, (i + 1) * 0.18)
        faces += [[j + len(verts) for j in face] for face in f]
        verts += v
    rep = w.run("geometry.add_mesh_representation", context=w.body, vertices=[verts], faces=[faces])
    w.run("geometry.assign_representation", product=stair, representation=rep)
    w.run("spatial.assign_container", products=[stair], relating_structure=storeys[0])
    for p in HOUSE_TRUTH:
        box = (0, 0, 0, p.w, p.d, p.h)
        at = (p.x, p.y, STOREYS[p.storey][1])
        if schema == "IFC2X3":
            if p.entity == "IfcSanitaryTerminal":
                w.typed("IfcFlowTerminal", "IfcSanitaryTerminalType", p.name, p.predefined, box, at, storeys[p.storey])
            else:
                w.typed("IfcFurnishingElement", "IfcFurnitureType", p.name, None, box, at, storeys[p.storey])
        else:
            w.element(p.entity, p.name, box, at, storeys[p.storey], predefined=p.predefined)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    w.f.write(str(out))
    return out
