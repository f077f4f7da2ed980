"""build_som end to end: box rooms whose truth is exact, synthetic houses in all label forms, the CLI."""
import hashlib
import json

import cv2
import numpy as np
import pytest

from boxscenes import footprint, room_boxes, write_glb
from cli_helpers import run_cli
from somgen import SomgenError, read_som
from somgen.capture.lattice import lattice_points
from somgen.som.build import build_som
from somgen.som.jobs import cores

SMALL = {"width": 64, "height": 64, "progress": False}
CHAIR = ("chair", (1.0, 0.0, 1.0), (1.6, 0.8, 1.6))
TABLE = ("table", (3.0, 0.0, 2.0), (4.2, 0.75, 3.0))
RUG = ("box", (1.0, 0.0, 3.0), (2.4, 0.1, 4.2))          # 0.1 m high: below h_obstacle, class 'objects'
CABINET = ("cabinet", (5.3, 0.0, 0.2), (5.9, 2.0, 1.2))  # taller than h_max: only its sides are in the band
LAMP = ("lamp", (2.8, 1.8, 0.8), (3.2, 2.0, 1.2))        # floating above h_max: never projected
ROOM = room_boxes(0, 0, 6, 5) + [CHAIR, TABLE, RUG, CABINET, LAMP]


def _shrink(grid, lo, hi, m):
    return footprint(grid, (lo[0] + m, 0, lo[2] + m), (hi[0] - m, 0, hi[2] - m))


@pytest.fixture(scope="module")
def room(tmp_path_factory):
    root = tmp_path_factory.mktemp("room")
    (root / "house").mkdir()
    glb = root / "house" / "house.glb"
    write_glb(glb, ROOM)
    out = root / "out"
    soms = build_som(glb, out, **SMALL)
    return glb, out, soms


def test_room_files_and_metadata(room):
    glb, out, soms = room
    assert len(soms) == 1
    som = soms[0]
    path = out / "house" / "floor_0" / "som.h5"
    back = read_som(path)
    np.testing.assert_array_equal(back.data, som.data)
    np.testing.assert_array_equal(back.navigable, som.navigable)
    m = back.meta
    assert m["scene_id"] == "house/house.glb" and m["floor_index"] == 0 and m["floor_height"] == pytest.approx(0.0)
    assert m["source_sha256"] == hashlib.sha256(glb.read_bytes()).hexdigest()
    assert (m["h_max"], m["h_obstacle"]) == (1.5, 0.2)
    cap = m["capture"]
    assert cap["headings"] == [0, 30, 60, 90, 120, 150, 180] and cap["lattice_step"] == 0.5
    assert (cap["width"], cap["height"], cap["hfov"], cap["camera_height"], cap["max_depth"]) == (64, 64, 90, 1.25, 10)
    assert cap["agent"] == {"agent_height": 1.5, "agent_radius": 0.1, "max_climb": 0.2, "max_slope_deg": 45.0}
    pts = lattice_points(som.grid, som.navigable)
    assert cap["lattice_points"] == len(pts) and cap["views"] == 7 * len(pts) and cap["rays"] == 7 * len(pts) * 64 * 64
    report = json.loads((out / "house" / "build_report.json").read_text())
    assert report["form"] == "named-nodes" and report["scene_id"] == "house/house.glb"
    assert report["faces_per_class"]["chair"] == 12 and report["faces_per_class"]["wall"] == 48
    assert report["unknown_labels"] == {}
    assert report["captures"] == cap["views"] and report["rays"] == cap["rays"]
    assert {"load", "floors", "total"} <= set(report["seconds"])
    assert {"navigable", "lattice", "raycast", "vote", "write"} <= set(report["floors"][0]["seconds"])


def test_objects_are_labelled_with_their_class(room):
    som = room[2][0]
    g, p = som.grid, som.preset
    chair = som.channel("chair")
    fp = footprint(g, CHAIR[1], CHAIR[2])
    inner = _shrink(g, CHAIR[1], CHAIR[2], 0.05)
    assert (som.data[inner, p.index("chair")] == 255).all()  # every view that observed it saw the chair: p = 1
    assert (chair[fp] > 0.5).mean() >= 0.95
    assert (som.data[_shrink(g, TABLE[1], TABLE[2], 0.05), p.index("table")] == 255).all()
    # The tall cabinet's top is above the band: only the cells of its sides are observed, and they are cabinet.
    cab = som.channel("cabinet")
    assert cab.max() == 1.0 and not som.explorable[_shrink(g, CABINET[1], CABINET[2], 0.15)].any()


def test_walls_are_walls(room):
    som = room[2][0]
    wall = som.channel("wall") > 0.5
    g = som.grid
    r, c = g.world_to_cell(np.array([0.0, 6.0]), np.array([0.0, 5.0]))
    rows = np.arange(r[0] + 4, r[1] - 4)  # along the walls, away from the corners and the cabinet
    cols = np.arange(c[0] + 4, c[1] - 4)
    west = wall[rows, c[0] - 1] | wall[rows, c[0]]
    behind_cabinet = g.cell_to_world(0, cols)[0] > CABINET[1][0] - 0.3
    north = (wall[r[0] - 1, cols] | wall[r[0], cols])[~behind_cabinet]
    south = wall[r[1] - 1, cols] | wall[r[1], cols]
    assert west.mean() >= 0.98 and north.mean() >= 0.98 and south.mean() >= 0.98
    # Wall points never leak into the room beyond the cell holding the face.
    inside = footprint(g, (0.1, 0, 0.1), (5.9, 0, 4.9))
    assert not (wall & inside).any()


def test_free_floor_rug_and_ceiling(room):
    som = room[2][0]
    g, p = som.grid, som.preset
    free = footprint(g, (0.1, 0, 0.1), (5.9, 0, 4.9))
    for _, lo, hi in (CHAIR, TABLE, CABINET):
        free &= ~footprint(g, (lo[0] - 0.1, 0, lo[2] - 0.1), (hi[0] + 0.1, 0, hi[2] + 0.1))
    occ = som.occupancy()
    assert (occ[free] == 0).all()  # the floor under free space is free...
    assert som.explorable[free].mean() >= 0.98  # ...and observed
    rug = _shrink(g, RUG[1], RUG[2], 0.05)
    assert som.explorable[rug].all() and (occ[rug] == 0).all()  # 0.1 m high: h <= h_obstacle votes free
    assert (som.data[..., p.index("objects")] == 0).all()
    assert (som.data[..., p.index("ceiling")] == 0).all()  # above h_max: never projected
    assert (som.data[..., p.index("lighting")] == 0).all()
    assert (som.data[..., p.index("floor")] == 0).all()  # floor points lie at h ~ 0: free votes
    # Channels of a cell sum to at most 1 (up to the rounding of each channel to 1/255).
    probs = som.class_probabilities()
    nonzero = (som.data[..., : len(p)] > 0).sum(-1)
    assert (probs.sum(-1) <= 1.0 + nonzero * 0.5 / 255 + 1e-6).all()
    assert set(np.unique(som.data[..., len(p)])) <= {0, 255}


def test_fixed_map_size_holds_the_same_cells(room, tmp_path):
    glb, _, soms = room
    auto = soms[0]
    big = build_som(glb, tmp_path, map_size=400, **SMALL)[0]
    assert big.shape == (400, 400)
    # The fixed-size grid is the auto grid shifted by whole cells: the same captures and the same votes, up
    # to the float32 rounding of points lying exactly on a cell edge (the boxes' faces here).
    x, z = auto.grid.cell_to_world(0, 0)
    r0, c0 = big.grid.world_to_cell(x, z)
    h, w = auto.shape
    crop = big.data[r0:r0 + h, c0:c0 + w]
    assert (crop != auto.data).mean() < 1e-4 and np.abs(crop.astype(int) - auto.data).max() <= 4
    np.testing.assert_array_equal(big.navigable[r0:r0 + h, c0:c0 + w], auto.navigable)
    assert big.navigable.sum() == auto.navigable.sum() and big.data[..., -1].sum() == crop[..., -1].sum()
    # Centred on the navigable area.
    rr, cc = np.nonzero(big.navigable)
    assert abs((rr.min() + rr.max()) / 2 - 199.5) <= 1 and abs((cc.min() + cc.max()) / 2 - 199.5) <= 1
    with pytest.raises(SomgenError, match="at least"):
        build_som(glb, tmp_path / "small", map_size=50, **SMALL)
    assert not list((tmp_path / "small").rglob("som.h5"))


def test_rerun_skips_and_overwrite_rebuilds_identically(room, tmp_path):
    glb = room[0]
    opts = {**SMALL, "headings": (0, 90, 180), "width": 24, "height": 24}
    first = build_som(glb, tmp_path, **opts)[0]
    path = tmp_path / "house" / "floor_0" / "som.h5"
    stamp, data = path.stat().st_mtime_ns, path.read_bytes()
    again = build_som(glb, tmp_path, **opts)[0]
    assert path.stat().st_mtime_ns == stamp
    np.testing.assert_array_equal(again.data, first.data)
    report = json.loads((tmp_path / "house" / "build_report.json").read_text())
    assert report["floors"][0]["skipped"] is True and report["floors"][0]["captures"] > 0
    build_som(glb, tmp_path, overwrite=True, **opts)
    assert path.read_bytes() == data  # deterministic: identical bytes
    path.write_bytes(b"broken")  # an invalid file is rebuilt, not skipped
    build_som(glb, tmp_path, **opts)
    assert path.read_bytes() == data
    # Batching bounds memory and changes nothing: one fan of views per cast_rays call, identical bytes.
    build_som(glb, tmp_path / "small_batches", max_rays_per_call=1000, **opts)
    assert (tmp_path / "small_batches" / "house" / "floor_0" / "som.h5").read_bytes() == data


def test_a_som_of_an_older_format_version_is_not_kept(room, tmp_path):
    """A SOM recorded under fingerprint format 2 (the packet engine's incoherent traversal) is refused by a
    re-run, naming the version, and rebuilt with ``overwrite``."""
    import h5py

    from somgen.fingerprint import format_version

    glb = room[0]
    opts = {**SMALL, "headings": (0, 90, 180), "width": 24, "height": 24}
    build_som(glb, tmp_path, **opts)
    path = tmp_path / "house" / "floor_0" / "som.h5"
    data = path.read_bytes()
    with h5py.File(path, "r+") as f:                          # as somgen of format 2 wrote it
        f.attrs["fingerprint"] = json.dumps({**json.loads(f.attrs["fingerprint"]), "format_version": 2})
    with pytest.raises(SomgenError, match=rf"format version 2 \(now {format_version('build-som')}\)"):
        build_som(glb, tmp_path, **opts)
    build_som(glb, tmp_path, overwrite=True, **opts)
    assert path.read_bytes() == data


# ---------------------------------------------------------------------------------------- synthetic houses
@pytest.fixture(scope="module")
def house2(tmp_path_factory):
    from somgen.scene.synth import synth_house

    root = tmp_path_factory.mktemp("synth2")
    house = synth_house(0, storeys=2, out=root / "house" / "house.glb")
    soms = build_som(house.path, root / "out", **SMALL)
    return house, soms


def _solid_floor_objects(house, storey):
    """Objects standing on the storey's floor, one solid box, top below the camera, nothing on top."""
    floor_y = house.storeys[storey].floor_y
    supports = {o.support for o in house.objects if o.support is not None}
    for o in house.objects:
        lo, hi = o.bbox()
        if (o.storey == storey and len(o.lo) == 1 and abs(lo[1] - floor_y) < 1e-6 and 0.3 < hi[1] - floor_y < 1.25
                and o.instance_id not in supports and o.cls not in ("wall", "floor", "ceiling")):
            yield o


@pytest.mark.slow
def test_two_storeys_two_soms_with_their_own_objects(house2):
    from somgen.scene.synth import truth_masks

    house, soms = house2
    assert len(soms) == 2
    assert [s.meta["floor_height"] for s in soms] == pytest.approx([st.floor_y for st in house.storeys])
    k = np.ones((5, 5), np.uint8)
    for s, som in enumerate(soms):
        occ = som.occupancy() > 0.5
        own = cv2.dilate(truth_masks(house, som.grid, storey=s)["obstacle"].astype(np.uint8), k).astype(bool)
        other = cv2.dilate(truth_masks(house, som.grid, storey=1 - s)["obstacle"].astype(np.uint8), k).astype(bool)
        assert occ.sum() > 1000
        assert own[occ].mean() >= 0.99  # everything occupied is an obstacle of this storey...
        assert (occ & other & ~own).sum() == 0  # ...and nothing comes from the other storey


@pytest.mark.slow
def test_footprints_match_the_truth(house2):
    from somgen.scene.synth import _fill

    house, soms = house2
    fractions = []
    for s, som in enumerate(soms):
        for o in _solid_floor_objects(house, s):
            fp = _fill(som.grid, [o.footprint()])
            inner = cv2.erode(fp.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
            if inner.sum() < 4:  # thin objects on walls (a flat cabinet front): no inner footprint
                continue
            p = som.channel(o.cls)
            fractions.append(((p[fp] > 0.5).mean(), (p[inner] > 0.5).mean()))
    fractions = np.array(fractions)
    assert len(fractions) >= 8
    assert fractions[:, 0].mean() >= 0.9  # whole footprints, including the rim shared with walls
    assert fractions[:, 1].min() >= 0.9  # every object's footprint less its 5 cm rim


@pytest.mark.slow
def test_walls_and_free_space_match_the_truth(house2):
    from somgen.scene.synth import truth_masks

    house, soms = house2
    k3 = np.ones((3, 3), np.uint8)
    for s, som in enumerate(soms):
        m = truth_masks(house, som.grid, storey=s)
        wall, inside = m["wall"], m["inside"] & ~m["wall"]
        face = wall & cv2.dilate(inside.astype(np.uint8), k3).astype(bool)
        labelled = cv2.dilate((som.channel("wall") > 0.5).astype(np.uint8), k3).astype(bool)
        assert labelled[face].mean() >= 0.9  # wall faces are walls (within the cell holding the face)
        free = cv2.erode(m["free"].astype(np.uint8), k3).astype(bool)
        assert (som.occupancy()[free] == 0).all()
        assert som.explorable[free].mean() >= 0.97


def test_all_label_forms_give_the_same_som(tmp_path):
    from somgen.scene.synth import synth_house

    house = synth_house(1, out=tmp_path / "h" / "house.glb")
    opts = {"width": 24, "height": 24, "headings": (0, 90, 180), "progress": False}
    forms = {"glb": house.path, "mp3d": house.mp3d_glb, "hm3d": house.hm3d_glb}
    soms = {k: build_som(p, tmp_path / k, **opts) for k, p in forms.items()}
    reports = {k: json.loads(next((tmp_path / k).rglob("build_report.json")).read_text())["form"] for k in forms}
    assert len(set(reports.values())) == 3
    for k in ("mp3d", "hm3d"):
        assert len(soms[k]) == len(soms["glb"])
        for a, b in zip(soms["glb"], soms[k]):
            assert a.grid == b.grid
            np.testing.assert_array_equal(a.data, b.data)
            np.testing.assert_array_equal(a.navigable, b.navigable)
    assert soms["glb"][0].obstacles().sum() > 500


# ---------------------------------------------------------------------------------------- CLI
def test_cli_builds(room, tmp_path, capsys):
    glb = room[0]
    code, out, err = run_cli(capsys, "-q", "build-som", glb, "--headings", "0,90,180", "--image-size", "24x16",
                             "--map-size", "300", "--out", tmp_path)
    assert code == 0, err
    som = read_som(tmp_path / "house" / "floor_0" / "som.h5")
    assert som.shape == (300, 300) and som.meta["capture"]["headings"] == [0, 90, 180]
    assert (som.meta["capture"]["width"], som.meta["capture"]["height"]) == (24, 16)
    code, out, err = run_cli(capsys, "build-som", glb, "--headings", "0,90,180", "--image-size", "24x16",
                             "--map-size", "300", "--out", tmp_path)
    assert code == 0 and "floor_0/som.h5" in out


def _bad(tmp_path, capsys, *args):
    code, out, err = run_cli(capsys, "build-som", *args, "--image-size", "16x16", "--out", tmp_path / "out")
    lines = [line for line in err.splitlines() if line.strip().startswith("somgen: error")]
    assert code == 1, err
    assert len(lines) == 1 and err.rstrip().endswith(lines[0]), err
    assert not list((tmp_path / "out").rglob("som.h5"))
    return lines[0]


def test_cli_bad_inputs(tmp_path, capsys):
    line = _bad(tmp_path, capsys, tmp_path / "missing.glb")
    assert "missing.glb" in line and "no such" in line
    junk = tmp_path / "junk.glb"
    junk.write_bytes(b"this is not a mesh")
    assert "junk.glb" in _bad(tmp_path, capsys, junk)
    unnamed = tmp_path / "unnamed.glb"
    write_glb(unnamed, room_boxes(0, 0, 4, 4), names=[f"geometry_{k}" for k in range(6)])
    assert "label" in _bad(tmp_path, capsys, unnamed)
    tiny = tmp_path / "tiny.glb"
    write_glb(tiny, [("chair", (0, 0, 0), (0.5, 0.8, 0.5))])
    assert "no floor" in _bad(tmp_path, capsys, tiny)
    glb = tmp_path / "room.glb"
    write_glb(glb, room_boxes(0, 0, 4, 4))
    assert "navigable" in _bad(tmp_path, capsys, glb, "--agent-radius", "2.5")
    line = _bad(tmp_path, capsys, glb, "--map-size", "20")
    assert "20 x 20" in line and "at least" in line
    assert "floor" in _bad(tmp_path, capsys, glb, "--floor", "3")
    assert "--map-size" in _bad(tmp_path, capsys, glb, "--map-size", "huge")
    code, _, err = run_cli(capsys, "build-som", glb, "--out", glb)
    assert code == 2 and "file" in err  # click refuses a file for --out: a usage error


@pytest.mark.slow
def test_jobs_give_identical_files(house2, tmp_path):
    house = house2[0]
    opts = {"width": 16, "height": 16, "headings": (0, 90, 180), "progress": False}
    serial = build_som(house.path, tmp_path / "serial", jobs=1, **opts)
    # one thread per process: two floor workers fit the cores (somgen.som.jobs), so the workers really run
    parallel = build_som(house.path, tmp_path / "parallel", jobs=2, threads=1, **opts)
    assert json.loads(parallel.report.read_text())["workers"] == min(2, cores())
    assert len(serial) == len(parallel) == 2
    for k in range(2):
        a = (tmp_path / "serial" / "house" / f"floor_{k}" / "som.h5").read_bytes()
        b = (tmp_path / "parallel" / "house" / f"floor_{k}" / "som.h5").read_bytes()
        assert a == b
        np.testing.assert_array_equal(serial[k].data, parallel[k].data)
    # An error in a worker process reaches the caller as the same one-line SomgenError.
    with pytest.raises(SomgenError, match="at least"):
        build_som(house.path, tmp_path / "failed", jobs=2, threads=1, map_size=40, **opts)
    assert not list((tmp_path / "failed").rglob("som.h5"))


def test_place_map_sizes():
    from somgen import MapGrid
    from somgen.som.build import place_map

    base = MapGrid(0.013, -0.021, 0.05, (100, 120))
    nav = np.zeros(base.shape, bool)
    nav[10:90, 10:100] = True
    assert place_map(base, nav, "auto") == (base, nav)
    for size, n in (("mp3d", 2001), ("GIBSON", 961), (300, 300), ("300", 300)):
        grid, moved = place_map(base, nav, size)
        assert grid.shape == (n, n) and moved.sum() == nav.sum()
        x, z = base.cell_to_world(10, 10)
        r, c = grid.world_to_cell(x, z)
        assert moved[r, c] and not moved[r - 1, c - 1]  # the cells coincide: the mask moved by whole cells
    with pytest.raises(SomgenError, match=r"at least 9\d"):
        place_map(base, nav, 60)
    with pytest.raises(SomgenError):
        place_map(base, nav, "huge")


def test_real_sweet_home_3d_home(shared_data, tmp_path):
    """A home drawn by people (Debian's Sweet Home 3D examples), imported, then mapped."""
    from somgen import import_sweethome3d

    glb = import_sweethome3d(shared_data / "sweethome3d/examples/Studio.xml", tmp_path / "studio" / "studio.glb",
                             progress=False)
    soms = build_som(glb, tmp_path / "out", width=32, height=32, progress=False)
    assert len(soms) == 1
    som = soms[0]
    area = dict(zip(som.preset.names, (som.class_probabilities() > 0.5).sum(axis=(0, 1)) * som.grid.resolution ** 2))
    for cls, least in (("wall", 1.0), ("bed", 1.5), ("table", 0.5), ("toilet", 0.05), ("sink", 0.2), ("chair", 0.1)):
        assert area[cls] >= least, (cls, area[cls])
    assert area["floor"] == 0 and area["ceiling"] == 0
    assert 20 < som.explorable.sum() * som.grid.resolution ** 2 < 40  # a 37 m2 studio
    report = json.loads((tmp_path / "out" / "studio" / "build_report.json").read_text())
    assert report["form"] == "named-nodes" and report["faces_per_class"]["bed"] > 0


def test_map_size_and_cli_options():
    from somgen.som.build import map_size_option, parse_cli_options, scene_name

    for text, size in (("auto", "auto"), (None, "auto"), (" MP3D ", "mp3d"), ("gibson", "gibson"), ("300", 300),
                       (300, 300), (np.int64(7), 7)):
        assert map_size_option(text) == size
    for bad in ("huge", "0", "-5", 0, -3, 2.5, True):
        with pytest.raises(SomgenError, match="map_size"):
            map_size_option(bad)
    assert parse_cli_options("2001", "0, 90", "24x16") == {"map_size": 2001, "headings": (0.0, 90.0),
                                                           "width": 24, "height": 16}
    for args, option in ((("auto", "0,x", "8x8"), "headings=0,30"), (("auto", "0", "8"), "image_size=128x128"),
                         (("auto", "0", "0x8"), "image_size")):
        with pytest.raises(SomgenError, match=option):
            parse_cli_options(*args)
    assert [scene_name(p) for p in ("a/x.semantic.glb", "x_semantic.ply", "x.SEMANTIC.TXT", "x.glb")] == ["x"] * 4


@pytest.mark.parametrize("kwargs, what", [({"resolution": 0.0}, "resolution .* out of range"), ({"map_size": "huge"}, "map_size='auto'"),
                                          ({"h_max": 0.1}, "h_obstacle <= h_max"), ({"lattice_step": 0.0}, "lattice"),
                                          ({"max_depth": -1.0}, "max_depth")])
def test_bad_settings_fail_before_the_scene_is_read(tmp_path, kwargs, what):
    """Each is a one-line SomgenError raised before loading (the scene does not even exist)."""
    with pytest.raises(SomgenError, match=what) as err:
        build_som(tmp_path / "missing.glb", tmp_path / "out", progress=False, **kwargs)
    assert "missing.glb" not in str(err.value)


def test_scene_id_and_vote_window(tmp_path):
    from somgen import MapGrid
    from somgen.som.build import MARGIN, scene_id, vote_window

    scene = tmp_path / "data" / "mp3d" / "abc" / "abc.glb"
    assert scene_id(scene) == "abc/abc.glb"
    assert scene_id(scene, tmp_path / "data") == "mp3d/abc/abc.glb"
    with pytest.raises(SomgenError, match="scene root"):
        scene_id(scene, tmp_path / "elsewhere")
    grid = MapGrid(0.0, 0.0, 0.05, (200, 200))  # 10 m x 10 m
    window, (rs, cs) = vote_window(grid, (2.0, 3.0, 4.0, 5.0))
    assert MARGIN == 1.0 and (rs, cs) == (slice(40, 121), slice(20, 101))  # rows follow z, columns x
    assert window == grid.crop(40, 20, 81, 81)
    window, (rs, cs) = vote_window(grid, (-5.0, -5.0, 20.0, 20.0))  # clipped to the grid
    assert window == grid and (rs, cs) == (slice(0, 200), slice(0, 200))
