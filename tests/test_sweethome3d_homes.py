"""The seven real Sweet Home 3D homes: labels, boxes, levels and doorways, checked against their XML."""
from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from conftest import SWEETHOME
from sh3d_helpers import glb_nodes, sidecars, to_local, triangles_in_box
from somgen import LabelMapper, import_sweethome3d

HOMES = sorted(p.stem for p in (SWEETHOME / "examples").glob("*.xml"))
PIECE_TAGS = ("pieceOfFurniture", "doorOrWindow", "light")

#: (catalogId, name) -> class, for every piece in the seven homes (docs/sweethome3d.md has this table).
EXPECTED = {
    ("eTeks#armchair", "Armchair"): "chair", ("eTeks#bath", "Bath"): "bathtub", ("eTeks#bed", "Bed"): "bed",
    ("eTeks#bed140x190", "Bed 140x190"): "bed", ("eTeks#bed90x190", "Bed 90x190"): "bed",
    ("eTeks#bedsideTable", "Bedside table"): "table", ("eTeks#bedsideTable", "Coffee table"): "table",
    ("eTeks#bedsideTable", "Table"): "table", ("eTeks#bookcase", "Bookcase"): "shelving",
    ("eTeks#bunkBed90x190", "Bunk bed"): "bed", ("eTeks#chair", "Chair"): "chair",
    ("eTeks#chest", "Chest"): "chest_of_drawers", ("eTeks#clothesWasher", "Clothes washer"): "appliances",
    ("eTeks#cooker", "Cooker"): "appliances", ("eTeks#cornerBunkBed90x190", "Corner bunk bed"): "bed",
    ("eTeks#cornerSofa", "Corner sofa"): "sofa", ("eTeks#curveStaircase", "Curve staircase"): "stairs",
    ("eTeks#curveStaircase", "Staircase"): "stairs", ("eTeks#dishwasher", "Dishwasher"): "appliances",
    ("eTeks#door", "Door"): "door", ("eTeks#doorFrame", "Door frame"): "door",
    ("eTeks#doubleFrenchWindow126x200", "Double French window"): "window",
    ("eTeks#doubleFrenchWindow126x200", "Double door"): "window",
    ("eTeks#doubleHungWindow80x122", "Double-hung window"): "window",
    ("eTeks#doubleWindow126x123", "Double small window"): "window",
    ("eTeks#doubleWindow126x163", "Double window"): "window",
    ("eTeks#electricRadiator", "Electric radiator"): "appliances", ("eTeks#fittedBath", "Fitted bath"): "bathtub",
    ("eTeks#fixedWindow85x123", "Fixed window"): "window", ("eTeks#flatTV", "Flat TV"): "tv_monitor",
    ("eTeks#floorUplight", "Floor uplight"): "lighting", ("eTeks#flowers", "Flowers"): "plant",
    ("eTeks#frenchWindow85x200", "French window"): "window", ("eTeks#fridgeFreezer", "Fridge & Freezer"): "appliances",
    ("eTeks#frontDoor", "Front door"): "door", ("eTeks#halfRoundWindow", "Half round window"): "window",
    ("eTeks#hotWaterRadiator", "Hot water radiator"): "appliances",
    ("eTeks#kitchenCabinet", "Kitchen cabinet"): "cabinet",
    ("eTeks#kitchenUpperCabinet", "Kitchen upper cabinet"): "cabinet",
    ("eTeks#loftBed140x190", "Loft bed 140x190"): "bed", ("eTeks#openDoor", "Open door"): "door",
    ("eTeks#pendantLamp", "Pendant lamp"): "lighting", ("eTeks#piano", "Piano"): "furniture",
    ("eTeks#plant", "Plant"): "plant", ("eTeks#roundTable", "Round table"): "table",
    ("eTeks#roundTable", "TV table"): "table", ("eTeks#roundTable", "Table"): "table",
    ("eTeks#roundWindow", "Round window"): "window", ("eTeks#roundedDoor", "Rounded door"): "door",
    ("eTeks#serviceHatch", "Service hatch"): "window", ("eTeks#shower", "Shower"): "shower",
    ("eTeks#sink", "Sink"): "sink", ("eTeks#sliderWindow126x200", "Slider window"): "window",
    ("eTeks#slidingDoors", "Sliding doors"): "door", ("eTeks#sofa", "Sofa"): "sofa",
    ("eTeks#spotlight", "Spotlight"): "lighting", ("eTeks#squareTable", "Bank"): "table",
    ("eTeks#squareTable", "Coffee table"): "table", ("eTeks#squareTable", "Square table"): "table",
    ("eTeks#squareTable", "Table"): "table", ("eTeks#staircase", "Staircase"): "stairs",
    ("eTeks#stool", "Stool"): "stool", ("eTeks#toiletUnit", "Toilet unit"): "toilet",
    ("eTeks#tvUnit", "TV unit"): "tv_monitor", ("eTeks#wallUplight", "Wall uplight"): "lighting",
    ("eTeks#wardrobe", "Wardrobe"): "cabinet", ("eTeks#washbasin", "Washbasin"): "sink",
    ("eTeks#washbasinWithCabinet", "Washbasin with cabinet"): "sink",
    ("eTeks#window85x123", "Small window"): "window", ("eTeks#window85x163", "Window"): "window",
    ("eTeks#workLamp", "Work lamp"): "lighting",
    # generic shapes are known by their name
    ("eTeks#texturableBox", "Beam"): "beam", ("eTeks#texturableBox", "Bedside table"): "table",
    ("eTeks#texturableBox", "Carpet"): "floor", ("eTeks#texturableBox", "Garage door"): "door",
    ("eTeks#texturableBox", "Garage roof"): "ceiling", ("eTeks#texturableBox", "Hood"): "appliances",
    ("eTeks#texturableBox", "Kitchen cabinet"): "cabinet", ("eTeks#texturableBox", "Mirror"): "mirror",
    ("eTeks#texturableBox", "Railing"): "railing", ("eTeks#texturableBox", "Roof part"): "ceiling",
    ("eTeks#texturableBox", "Roof"): "ceiling", ("eTeks#texturableBox", "Shelf"): "shelving",
    ("eTeks#texturableBox", "Slope"): "floor", ("eTeks#texturableCylinder", "Carpet"): "floor",
    ("eTeks#texturableCylinder", "Cylinder"): "objects", ("eTeks#texturableCylinder", "Pipe"): "misc",
    ("eTeks#texturableCylinder", "Pole"): "column",
}
#: a generic shape named only "Box"/"Border"/"Triangle" takes its furniture group's name
EXPECTED_IN_GROUP = {"Bar": "counter", "Bed": "bed", "Fireplace": "fireplace", "Railing": "railing",
                     "Roof": "ceiling", "Staircase": "stairs", None: "objects"}


def _pieces(xml_root):
    """(element, innermost group name, level id) of every piece in document order, groups expanded."""
    out = []

    def walk(parent, group, level):
        for e in parent:
            if e.tag == "furnitureGroup":
                walk(e, e.get("name"), e.get("level", level))
            elif e.tag in PIECE_TAGS:
                out.append((e, group, e.get("level", level)))

    walk(xml_root, None, None)
    return out


@pytest.fixture(scope="module")
def homes(tmp_path_factory):
    folder = tmp_path_factory.mktemp("homes")
    out = {}
    for name in HOMES:
        xml = SWEETHOME / "examples" / f"{name}.xml"
        glb = import_sweethome3d(xml, folder / f"{name}.glb", progress=False)
        out[name] = (ET.parse(xml).getroot(), glb_nodes(glb), *sidecars(glb))
    return out


def _by_index(nodes) -> dict[int, tuple[str, np.ndarray, np.ndarray]]:
    return {int(n.rsplit("|", 1)[1]): (n, *vf) for n, vf in nodes.items() if "|" in n}


@pytest.mark.parametrize("name", HOMES)
def test_imports_quickly_without_warnings(homes, name):
    _, _, _, report = homes[name]
    assert report["seconds"] < 10.0, report["seconds"]  # a few seconds on 2 shared cores
    assert report["warnings"] == [] and report["unlabeled"] == []


@pytest.mark.parametrize("name", HOMES)
def test_every_piece_maps_to_its_class(homes, name):
    root, nodes, _, _ = homes[name]
    mapper = LabelMapper("mp3d")
    by_k = _by_index(nodes)
    pieces = _pieces(root)
    assert sorted(by_k) == list(range(len(pieces)))
    for k, (e, group, _) in enumerate(pieces):
        key = (e.get("catalogId"), e.get("name").strip())
        want = EXPECTED[key] if key in EXPECTED else EXPECTED_IN_GROUP[group]
        got = mapper.preset.names[mapper(by_k[k][0])]
        assert got == want, (by_k[k][0], got, want)
        if e.tag == "doorOrWindow":
            assert got in ("door", "window")


def _levels(root) -> dict[str | None, float]:
    levels = {e.get("id"): float(e.get("elevation")) for e in root.iter("level")}
    return levels or {None: 0.0}


@pytest.mark.parametrize("name", HOMES)
def test_pieces_fill_their_boxes_on_their_levels(homes, name):
    """Turned back by its angle, each piece spans width x height x depth (1 cm) about its centre,
    its bottom at its level's elevation plus its own."""
    root, nodes, _, _ = homes[name]
    by_k = _by_index(nodes)
    elevations = _levels(root)
    first = min(elevations, key=lambda k: elevations[k]) if None not in elevations else None
    checked = 0
    for k, (e, _, level) in enumerate(_pieces(root)):
        if float(e.get("pitch", 0)) or float(e.get("roll", 0)) or e.tag == "doorOrWindow":
            continue  # pitched beams and roofs; doors and windows lose their leaves
        v = by_k[k][1]
        w, d, h = (float(e.get(a)) / 100 for a in ("width", "depth", "height"))
        x, y = float(e.get("x")) / 100, float(e.get("y")) / 100
        bottom = (elevations[level if level in elevations else first] + float(e.get("elevation", 0))) / 100
        local = to_local(v, (x, y), float(e.get("angle", 0)))
        assert np.allclose(np.ptp(local, axis=0), [w, h, d], atol=0.01), by_k[k][0]
        assert np.allclose((local.min(axis=0) + local.max(axis=0))[[0, 2]] / 2, 0, atol=0.01), by_k[k][0]
        assert local[:, 1].min() == pytest.approx(bottom, abs=0.01), by_k[k][0]
        checked += 1
    assert checked > 30


@pytest.mark.parametrize("name", HOMES)
def test_levels_sidecar_lists_levels_with_rooms(homes, name):
    root, _, levels, _ = homes[name]
    with_rooms = {r.get("level") for r in root.iter("room")}
    want = sorted((float(e.get("elevation")) / 100, (float(e.get("elevation")) + float(e.get("height"))) / 100)
                  for e in root.iter("level") if e.get("id") in with_rooms) or [(0.0, 2.5)]
    got = [(lv["floor_y"], lv["top_y"]) for lv in levels["levels"]]
    assert len(got) == len(want) and np.allclose(got, want)
    assert [lv["index"] for lv in levels["levels"]] == list(range(len(want)))


@pytest.mark.parametrize("name", HOMES)
def test_doors_leave_a_passable_gap(homes, name):
    """No wall triangle inside a door's box from 0.05 m to 1.5 m above its floor, and no triangle of
    the door itself in the middle 0.6 m of its doorway (its leaf is left out)."""
    root, nodes, _, report = homes[name]
    by_k = _by_index(nodes)
    walls = [nodes[n] for n in nodes if n.startswith("wall_")]
    elevations = _levels(root)
    doors = 0
    for k, (e, _, level) in enumerate(_pieces(root)):
        node = by_k[k][0]
        if e.tag != "doorOrWindow" or report["pieces"][k]["class"] != "door":
            continue
        w, d = float(e.get("width")) / 100, float(e.get("depth")) / 100
        centre = (float(e.get("x")) / 100, float(e.get("y")) / 100)
        angle = float(e.get("angle", 0))
        floor = (elevations.get(level, 0.0) + float(e.get("elevation", 0))) / 100
        for v, f in walls:
            lo, hi = [-w / 2 + 0.01, floor + 0.05, -d / 2], [w / 2 - 0.01, floor + 1.5, d / 2]
            assert triangles_in_box(to_local(v, centre, angle), f, lo, hi) == 0, node
        half = min(0.3, w / 2 - 0.1)
        v, f = by_k[k][1], by_k[k][2]
        assert triangles_in_box(to_local(v, centre, angle), f, [-half, floor + 0.2, -d], [half, floor + 1.5, d]) == 0, node
        doors += 1
    assert doors >= 2


def test_round_wall_follows_the_room_it_bounds(homes):
    """The arc of 1BedroomApartmentWithRoundWall keeps half its thickness (11 cm) from the living room."""
    root, nodes, _, _ = homes["1BedroomApartmentWithRoundWall"]
    k = next(i for i, e in enumerate(root.iter("wall")) if e.get("arcExtent"))
    v, f = nodes[f"wall_{k}"]
    room = next(r for r in root.iter("room") if r.get("name") == "Living room")
    pts = np.array([[float(p.get("x")), float(p.get("y"))] for p in room.iter("point")]) / 100
    arc = pts[pts[:, 1] > 10.30]  # the room's edge along the round wall
    a = v[f[:, [0, 1, 2]].ravel()][:, [0, 2]]
    b = v[f[:, [1, 2, 0]].ravel()][:, [0, 2]]  # every triangle edge, in plan
    ab = b - a
    t = np.clip(np.einsum("pkj,kj->pk", arc[:, None, :] - a[None], ab) / np.maximum((ab ** 2).sum(1), 1e-12), 0, 1)
    dist = np.linalg.norm(arc[:, None, :] - (a[None] + t[..., None] * ab[None]), axis=2).min(axis=1)
    assert len(arc) > 10 and np.all(dist < 0.03)  # the wall's inner face runs along the room's edge
