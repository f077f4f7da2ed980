"""Sweet Home 3D importer on synthetic homes whose geometry is known exactly."""
from __future__ import annotations

import zipfile

import numpy as np
import pytest

from cli_helpers import run_cli
from conftest import SWEETHOME
from sh3d_helpers import (HOME, MARKER_OBJ, MODELS, RES, STAIR_HOLE, STAIRS, TWO_LEVELS, glb_nodes, sidecars, to_local,
                          triangles_in_box, write_home)
from somgen import LabelMapper, SomgenError, import_sweethome3d
from somgen.scene.sweethome3d.geometry import cut_hole, floor_slab, staircase_hole, svg_path_points, triangulate_polygon, wall_chords
from somgen.scene.sweethome3d.parse import Sh3dPiece, Sh3dWall

@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    folder = tmp_path_factory.mktemp("sh3d")
    out = import_sweethome3d(write_home(folder, HOME), folder / "out" / "scene.glb", resources=RES, progress=False)
    return out, glb_nodes(out), *sidecars(out)


def _node(nodes, prefix: str):
    names = [n for n in nodes if n.startswith(prefix)]
    assert len(names) == 1, (prefix, sorted(nodes))
    return nodes[names[0]]


def test_nodes_are_labelled(synthetic):
    _, nodes, levels, report = synthetic
    mapper = LabelMapper("mp3d")
    classes = {name: mapper.preset.names[mapper(name)] for name in nodes}
    assert sorted(n for n in nodes if n.startswith("wall_")) == ["wall_0", "wall_1", "wall_2", "wall_3"]
    assert {classes[n] for n in nodes if n.startswith("wall_")} == {"wall"}
    assert classes["floor_0"] == "floor" and classes["ceiling_0"] == "ceiling"
    piece_classes = sorted(c for n, c in classes.items() if "|" in n)
    assert piece_classes == ["bathtub", "bed", "chair", "door", "window", "window"]
    assert report["pieces_per_class"] == {"bathtub": 1, "bed": 1, "chair": 1, "door": 1, "window": 2}
    assert {p["node"].split(" |")[0]: p["open"] for p in report["pieces"] if p["kind"] == "doorOrWindow"} == {
        "Door": True, "Small window": False, "French window": True}
    assert levels == {"levels": [{"index": 0, "name": "", "id": None, "floor_y": 0.0, "top_y": 2.5}]}


def test_piece_fills_its_box_after_rotation(synthetic):
    _, nodes, _, _ = synthetic
    v, _ = _node(nodes, "Bed 140x190")
    # angle pi/2: the 1.40 m width runs along world z, the 1.90 m depth along x
    assert np.allclose(v.min(axis=0), [2.0 - 0.95, 0.10, 1.5 - 0.70], atol=0.01)
    assert np.allclose(v.max(axis=0), [2.0 + 0.95, 0.60, 1.5 + 0.70], atol=0.01)
    local = to_local(v, (2.0, 1.5), 1.5707964)
    assert np.allclose(np.ptp(local, axis=0), [1.40, 0.50, 1.90], atol=0.01)


def _marker(v: np.ndarray, centre_xz, angle: float) -> np.ndarray:
    """The one vertex strictly inside the piece's box: the marker's inner corner (1.8, 0.9, 3.8)."""
    local = to_local(v, centre_xz, angle)
    inside = np.all((local > local.min(axis=0) + 1e-4) & (local < local.max(axis=0) - 1e-4), axis=1)
    assert inside.sum() == 1
    return v[inside][0]


def test_marker_follows_rotation_and_mirroring(synthetic):
    """The model's marker corner lands where Sweet Home 3D's transform chain puts it."""
    _, nodes, _, _ = synthetic
    bed, _ = _node(nodes, "Bed 140x190")
    # normalised marker (0.4, 0.4, 0.45) x (w, h, d), turned by angle pi/2: x = cx - lz, z = cz + lx
    assert np.allclose(_marker(bed, (2.0, 1.5), 1.5707964),
                       [2.0 - 0.45 * 1.90, 0.10 + 0.25 + 0.4 * 0.50, 1.5 + 0.4 * 1.40], atol=0.005)
    bath, _ = _node(nodes, "Fitted bath")
    # modelRotation rows (0 0 -1; 0 1 0; 1 0 0): x' = -z, z' = x puts it at (-0.45, 0.4, 0.4); mirroring negates x
    assert np.allclose(_marker(bath, (1.0, 0.6), 0.0), [1.0 + 0.45 * 1.00, 0.20 + 0.4 * 0.40, 0.6 + 0.4 * 0.60],
                       atol=0.005)
    assert np.allclose(np.ptp(bath, axis=0), [1.00, 0.40, 0.60], atol=0.01)


def test_missing_model_warns_and_keeps_its_box(synthetic):
    _, nodes, _, report = synthetic
    assert len(report["warnings"]) == 1 and "missing/chair.obj" in report["warnings"][0]
    v, _ = _node(nodes, "Chair")
    assert np.allclose(v.min(axis=0), [0.80, 0.0, 1.80], atol=0.005)
    assert np.allclose(v.max(axis=0), [1.20, 0.90, 2.20], atol=0.005)


def test_door_leaves_a_passable_gap(synthetic):
    _, nodes, _, _ = synthetic
    walls = [nodes[n] for n in nodes if n.startswith("wall_")]
    # the door's opening box (x 1.55..2.45 on the wall z = 3.0), from 0.05 m to 1.5 m above the floor
    lo, hi = [1.55 + 0.005, 0.05, 2.9], [2.45 - 0.005, 1.5, 3.1]
    assert sum(triangles_in_box(v, f, lo, hi) for v, f in walls) == 0
    # and the wall is still there beside the door and above it
    assert sum(triangles_in_box(v, f, [1.2, 0.05, 2.9], [1.5, 1.5, 3.1]) for v, f in walls) > 0
    assert sum(triangles_in_box(v, f, [1.6, 2.15, 2.9], [2.4, 2.45, 3.1]) for v, f in walls) > 0
    # the door is imported open: nothing of its own model in the central 0.6 m of the doorway
    v, f = _node(nodes, "Door")
    assert triangles_in_box(v, f, [1.7, 0.05, 2.9], [2.3, 1.5, 3.1]) == 0
    assert triangles_in_box(v, f, [1.5, 0.05, 2.9], [1.6, 2.0, 3.1]) > 0  # its frame stays


def test_french_window_is_walked_through(synthetic):
    """A window reaching the floor opens like a door: its sashes are left out, its wall is cut."""
    _, nodes, _, _ = synthetic
    walls = [nodes[n] for n in nodes if n.startswith("wall_")]
    box = ([-0.1, 0.05, 1.15], [0.1, 1.5, 1.85])
    assert sum(triangles_in_box(v, f, *box) for v, f in walls) == 0
    v, f = _node(nodes, "French window")
    # only its frame's sill (15 cm, under the agent's 0.2 m climb) stays across the opening
    assert triangles_in_box(v, f, [-0.1, 0.2, 1.15], [0.1, 1.5, 1.85]) == 0 and len(f) > 0
    assert v[:, 1].max() == pytest.approx(2.0, abs=0.005)
    small, sf = _node(nodes, "Small window")
    assert triangles_in_box(small, sf, [3.9, 1.2, 1.3], [4.1, 1.8, 1.7]) > 0  # a plain window stays shut


def test_window_cuts_only_its_span(synthetic):
    _, nodes, _, _ = synthetic
    walls = [nodes[n] for n in nodes if n.startswith("wall_")]
    span = lambda y0, y1: sum(triangles_in_box(v, f, [3.9, y0, 1.005], [4.1, y1, 1.995]) for v, f in walls)
    assert span(1.005, 1.995) == 0
    assert span(0.05, 0.95) > 0 and span(2.05, 2.45) > 0


def test_two_levels_each_piece_on_its_level(tmp_path):
    out = import_sweethome3d(write_home(tmp_path, TWO_LEVELS), tmp_path / "two.glb", progress=False)
    nodes = glb_nodes(out)
    levels, report = sidecars(out)
    assert [(lv["index"], lv["name"], lv["floor_y"], lv["top_y"]) for lv in levels["levels"]] == [
        (0, "Ground", 0.0, 2.5), (1, "Upstairs", 2.62, 5.02)]  # the roof level has no room
    assert np.isclose(_node(nodes, "Bed")[0][:, 1].min(), 2.62 + 0.20, atol=0.005)
    assert np.isclose(_node(nodes, "Chair")[0][:, 1].min(), 0.0, atol=0.005)
    upper_floors = [v for n, (v, _) in nodes.items() if n.startswith("floor_") and v[:, 1].max() > 1]
    assert len(upper_floors) == 1 and np.isclose(upper_floors[0][:, 1].max(), 2.62)
    assert {p["node"].split(" |")[0]: p["level"] for p in report["pieces"]} == {"Bed": 1, "Chair": 0}
    assert report["counts"]["hidden_pieces"] == 1 and not any(n.startswith("Sofa") for n in nodes)


def test_arc_wall_follows_sweet_home_3d_centre():
    wall = Sh3dWall("w", (0.0, 0.0), (100.0, 0.0), 10.0, 250.0, None, np.pi / 2, None)
    chords = wall_chords(wall)
    pts = np.array([c[0] for c in chords] + [chords[-1][1]])
    assert len(chords) >= 12 and np.allclose(pts[0], [0, 0]) and np.allclose(pts[-1], [100, 0])
    # Wall.getArcCircleCenter puts the centre at (50, 50): the arc bulges towards -y
    assert np.allclose(np.linalg.norm(pts - [50, 50], axis=1), 50 * np.sqrt(2), atol=1e-6)
    assert pts[:, 1].min() == pytest.approx(50 - 50 * np.sqrt(2), abs=0.5)


def test_triangulation_of_a_concave_room():
    poly = np.array([[0, 0], [4, 0], [4, 1], [1, 1], [1, 3], [0, 3]], float)  # an L, area 6
    pts, tris = triangulate_polygon(poly)
    a = pts[tris]
    u, w = a[:, 1] - a[:, 0], a[:, 2] - a[:, 0]
    area = 0.5 * np.abs(u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0]).sum()
    assert len(tris) == 4 and area == pytest.approx(6.0)
    centroids = a.mean(axis=1)
    assert not np.any((centroids[:, 0] > 1) & (centroids[:, 1] > 1))  # nothing in the notch


def _area_facing(v: np.ndarray, f: np.ndarray, up: bool) -> float:
    t = v[f]
    n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    keep = n[:, 1] > 0 if up else n[:, 1] < 0
    return float(0.5 * np.linalg.norm(n[keep], axis=1).sum())


def test_svg_cut_out_shapes():
    np.testing.assert_allclose(svg_path_points("M0,0 v1 h1 v-1 z"), [[0, 0], [0, 1], [1, 1], [1, 0]])
    np.testing.assert_allclose(svg_path_points("m 0.5 0 l 0.5 0.5 L 0.5 1 0 0.5 Z"), [[0.5, 0], [1, 0.5], [0.5, 1], [0, 0.5]])
    np.testing.assert_allclose(svg_path_points("M0 0 C 0 1 1 1 1 0"), [[0, 0], [0, 1], [1, 1], [1, 0]])  # control points
    np.testing.assert_allclose(svg_path_points("M0,0 v1 L 1"), [[0, 0], [0, 1]])  # truncated: what came before
    assert svg_path_points("M 0 L 1 1").shape == (0, 2)  # a moveto missing its y: nothing readable, no crash


def test_staircase_hole_follows_the_footprint():
    piece = Sh3dPiece("pieceOfFurniture", "Staircase", None, None, x=320, y=150, elevation=0, width=200, depth=80,
                      height=300, angle=np.pi / 2, staircase_cut_out="M0,0 v1 h1 v-1 z")
    hole = staircase_hole(piece)
    assert hole.min(axis=0) == pytest.approx([280, 50]) and hole.max(axis=0) == pytest.approx([360, 250])
    # the shape's first half (v in 0..0.5) is on the depth axis's negative side: x 320..360 after the turn
    piece.staircase_cut_out = "M0,0 v0.5 h1 v-0.5 z"
    half = staircase_hole(piece)
    assert half.min(axis=0) == pytest.approx([320, 50]) and half.max(axis=0) == pytest.approx([360, 250])
    piece.staircase_cut_out = "M0,0 L1,1 L0.5,0.5 z"  # no area: the whole footprint
    line = staircase_hole(piece)
    assert line.min(axis=0) == pytest.approx([280, 50]) and line.max(axis=0) == pytest.approx([360, 250])
    piece.staircase_cut_out = None
    assert staircase_hole(piece) is None


def test_cut_hole_removes_exactly_the_hole():
    v, f = floor_slab(np.array([[0, 0], [400, 0], [400, 300], [0, 300]], float), 0.0, 12.0)
    hole = np.array([[280, 50], [360, 50], [360, 250], [280, 250]], float)
    v2, f2 = cut_hole(v, f, hole)
    assert _area_facing(v2, f2, up=True) == pytest.approx(400 * 300 - 80 * 200)
    centres = v2[f2].mean(axis=1)
    assert not np.any((centres[:, 0] > 280) & (centres[:, 0] < 360) & (centres[:, 2] > 50) & (centres[:, 2] < 250))
    far = np.array([[500, 0], [600, 0], [600, 100], [500, 100]], float)
    v3, f3 = cut_hole(v, f, far)
    assert v3 is v or np.array_equal(v3, v)
    assert np.array_equal(f3, f)


def test_staircase_cuts_the_floor_above_and_the_ceiling_below(tmp_path):
    glb = import_sweethome3d(write_home(tmp_path, STAIRS), tmp_path / "stairs.glb", progress=False)
    nodes = glb_nodes(glb)
    report = sidecars(glb)[1]
    assert report["counts"]["stair_holes"] == 1 and report["counts"]["stair_hole_cuts"] == 2
    floors = sorted((nodes[n] for n in nodes if n.startswith("floor_")), key=lambda vf: vf[0][:, 1].max())
    ceilings = sorted((nodes[n] for n in nodes if n.startswith("ceiling_")), key=lambda vf: vf[0][:, 1].max())
    (x0, x1), (z0, z1) = STAIR_HOLE
    hole_m2 = (x1 - x0) * (z1 - z0)
    assert _area_facing(*floors[0], up=True) == pytest.approx(12.0)  # the ground floor keeps its whole floor
    assert _area_facing(*floors[1], up=True) == pytest.approx(12.0 - hole_m2)  # upstairs: the stairwell is open
    assert _area_facing(*ceilings[0], up=False) == pytest.approx(12.0 - hole_m2)
    assert _area_facing(*ceilings[1], up=False) == pytest.approx(12.0)  # the staircase ends below it
    v, f = floors[1]
    c = v[f].mean(axis=1)
    assert not np.any((c[:, 0] > x0) & (c[:, 0] < x1) & (c[:, 2] > z0) & (c[:, 2] < z1))


def test_sh3d_archive_matches_its_xml(tmp_path):
    xml = SWEETHOME / "examples" / "Studio.xml"
    archive = tmp_path / "Studio.sh3d"
    with zipfile.ZipFile(archive, "w") as z:
        z.writestr("Home.xml", xml.read_bytes())
        for f in (RES / MODELS).rglob("*"):
            if f.is_file() and f.suffix in (".obj", ".mtl"):
                z.write(f, f.relative_to(RES).as_posix())
    a = glb_nodes(import_sweethome3d(archive, tmp_path / "a.glb", resources=tmp_path / "nowhere", progress=False))
    b = glb_nodes(import_sweethome3d(xml, tmp_path / "b.glb", progress=False))
    assert sorted(a) == sorted(b) and len(a) > 50
    assert all(np.allclose(a[n][0], b[n][0]) for n in a)
    assert sidecars(tmp_path / "a.glb")[1]["warnings"] == []


def test_sh3d_entry_without_extension(tmp_path, synthetic):
    """Sweet Home 3D names archive entries freely (``model='0'``): an entry without extension is read as OBJ."""
    archive = tmp_path / "home.sh3d"
    with zipfile.ZipFile(archive, "w") as z:
        z.writestr("Home.xml", HOME.replace("test/marker.obj", "0"))
        z.writestr("0", MARKER_OBJ)
    nodes = glb_nodes(import_sweethome3d(archive, tmp_path / "z.glb", resources=RES, progress=False))
    bed, _ = _node(nodes, "Bed 140x190")
    assert np.allclose(bed, _node(synthetic[1], "Bed 140x190")[0])
    assert len(sidecars(tmp_path / "z.glb")[1]["warnings"]) == 1  # only the chair's missing model


def test_rerun_skips_only_the_same_home_unless_overwrite(tmp_path):
    home = write_home(tmp_path, HOME)
    out = import_sweethome3d(home, tmp_path / "s.glb", resources=RES, progress=False)
    first = out.read_bytes()
    out.write_bytes(first)
    kept = out.stat().st_mtime_ns
    import_sweethome3d(home, out, resources=RES, progress=False)          # same home: skipped
    assert out.stat().st_mtime_ns == kept
    home.write_text(home.read_text().replace("Bed 140x190", "Bed 160x200"))
    with pytest.raises(SomgenError, match=r"input .*: content changed.*overwrite=True"):
        import_sweethome3d(home, out, resources=RES, progress=False)      # an edited home is never kept silently
    assert out.read_bytes() == first
    import_sweethome3d(home, out, resources=RES, progress=False, overwrite=True)
    fresh = import_sweethome3d(home, tmp_path / "fresh" / "s.glb", resources=RES, progress=False)
    assert out.read_bytes() == fresh.read_bytes() != first


def test_empty_home_is_a_clear_error(tmp_path):
    empty = tmp_path / "empty.xml"
    empty.write_text("<home version='5500' wallHeight='250'/>")
    with pytest.raises(SomgenError, match="no walls, rooms or visible furniture"):
        import_sweethome3d(empty, tmp_path / "x.glb", progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty.xml"]


@pytest.mark.parametrize("content, what", [
    ("<foo/>", "root element <foo>"),
    ("not xml at all", "XML error"),
])
def test_not_a_home_is_a_clear_error(tmp_path, content, what):
    bad = tmp_path / "bad.xml"
    bad.write_text(content)
    with pytest.raises(SomgenError, match="not a Sweet Home 3D home") as exc:
        import_sweethome3d(bad, tmp_path / "x.glb", progress=False)
    assert what in str(exc.value) and exc.value.todo == "give a Home.xml or .sh3d"
    assert list(tmp_path.iterdir()) == [bad]


def test_cli_imports_and_fails_in_one_line(tmp_path, capsys):
    home = write_home(tmp_path, HOME)
    code, out, _ = run_cli(capsys, "import-sweethome3d", home, "--resources", RES, "--out", tmp_path / "o" / "s.glb")
    assert code == 0 and "6 pieces" in out and "1 warning" in out
    assert (tmp_path / "o" / "s.levels.json").is_file() and (tmp_path / "o" / "s.import.json").is_file()
    archive = tmp_path / "empty.sh3d"
    with zipfile.ZipFile(archive, "w") as z:
        z.writestr("Home", b"java serialised")
    code, _, err = run_cli(capsys, "import-sweethome3d", archive, "--out", tmp_path / "e" / "s.glb")
    lines = err.strip().splitlines()
    assert code == 1 and len(lines) == 1 and lines[0].startswith(f"somgen: error: {archive}: ")
    assert "without Home.xml" in lines[0] and not (tmp_path / "e").exists()


def test_sloping_wall_with_a_window():
    """A wall 3 m high at its start and 1 m at its end keeps its slope above a window it lets through."""
    from somgen.scene.sweethome3d.geometry import Opening, wall_mesh

    wall = Sh3dWall("w", (0.0, 0.0), (400.0, 0.0), 10.0, 300.0, 100.0, None, None)
    window = Opening(np.array([[150, -5], [150, 5], [250, -5], [250, 5]], float), np.array([1.0, 0.0]), 50.0, 150.0)
    v, f = wall_mesh(wall, 0.0, 0.0, [window])
    top = lambda x: v[np.isclose(v[:, 0], x), 1].max()
    assert top(0) == pytest.approx(300) and top(400) == pytest.approx(100)
    assert top(150) == pytest.approx(225) and top(250) == pytest.approx(175)
    assert triangles_in_box(v, f, [150.5, 50.5, -6], [249.5, 149.5, 6]) == 0
    assert triangles_in_box(v, f, [150.5, 0.5, -6], [249.5, 49.5, 6]) > 0  # the sill under it


@pytest.mark.parametrize("xml, what", [
    (b'<home><wall xStart="a" yStart="0" xEnd="100" yEnd="0"/></home>', "<wall> xStart='a' is not a number"),
    (b'<home><wall yStart="0" xEnd="100" yEnd="0"/></home>', "<wall> without xStart"),
    (b'<home><room><point x="0" y="0"/><point x="1"/><point x="1" y="1"/></room></home>', "<point> without y"),
    (b'<home><level id="l" elevationIndex="first"/></home>', "elevationIndex"),
    (b'<home><pieceOfFurniture name="x" color="red"/></home>', "malformed"),
])
def test_malformed_home_is_a_clear_error(tmp_path, xml, what):
    path = tmp_path / "Home.xml"
    path.write_bytes(xml)
    with pytest.raises(SomgenError, match=what) as err:
        import_sweethome3d(path, tmp_path / "out.glb", progress=False)
    assert str(err.value).startswith(str(path)) and not (tmp_path / "out.glb").exists()
