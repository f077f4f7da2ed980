"""find_floors: levels first, else walkable heights with clearance; spurious surfaces rejected."""
from __future__ import annotations

import math

import pytest

from somgen import SomgenError, load_scene
from somgen.scene.floors import Floor, find_floors, walkable_area
from somgen.scene.mesh import Level
from test_scene_helpers import ROOM, labelled


def two_storeys():
    """Ground floor at 0 and first floor at 3.0 (slab 2.8..3.0), a roof slab on top (6.0), two beds
    (8 m2 of bed tops at 0.5), a 4.5 m2 table at 0.75 and a straight stair of 16 steps of 0.1875 m."""
    b = [("floor", "floor", (0, -0.2, 0), (10, 0, 8)),
         ("slab_1", "floor", (0, 2.8, 0), (10, 3.0, 8)),
         ("roof", "ceiling", (-0.2, 5.8, -0.2), (10.2, 6.0, 8.2))]
    for k, y0 in enumerate((0.0, 3.0)):
        top = y0 + 2.8
        b += [(f"wall_{k}a", "wall", (-0.1, y0, -0.1), (10.1, top, 0)), (f"wall_{k}b", "wall", (-0.1, y0, 8), (10.1, top, 8.1)),
              (f"wall_{k}c", "wall", (-0.1, y0, 0), (0, top, 8)), (f"wall_{k}d", "wall", (10, y0, 0), (10.1, top, 8)),
              (f"wall_{k}e", "wall", (5, y0, 0), (5.1, top, 3))]
    b += [("bed_1", "bed", (1, 0, 5), (3, 0.5, 7)), ("bed_2", "bed", (6, 0, 5), (8, 0.5, 7)),
          ("table", "table", (6, 0, 1), (9, 0.75, 2.5))]
    b += [(f"step_{k}", "stairs", (1 + 0.3 * k, 0, 0.5), (1.3 + 0.3 * k, 0.1875 * (k + 1), 1.5)) for k in range(16)]
    return b


def test_single_room_floor():
    floors = find_floors(labelled(ROOM))
    assert floors == [Floor(index=0, floor_y=0.0, top_y=math.inf, area_m2=pytest.approx(24.0))]


def test_two_storeys_reject_roof_beds_tables_and_steps():
    floors = find_floors(labelled(two_storeys()))
    assert [f.index for f in floors] == [0, 1]
    assert [f.floor_y for f in floors] == pytest.approx([0.0, 3.0], abs=1e-6)
    assert [f.top_y for f in floors] == [pytest.approx(3.0), math.inf]
    assert floors[0].area_m2 == pytest.approx(80.3)  # the floor and the first step (0.1875 m)


def test_roof_is_a_floor_once_something_stands_on_it():
    boxes = two_storeys() + [("parapet", "wall", (0, 6.0, 0), (10, 7.0, 0.1)), ("chair_r", "chair", (2, 6.0, 2), (3, 7.0, 3))]
    assert [f.floor_y for f in find_floors(labelled(boxes))] == pytest.approx([0.0, 3.0, 6.0], abs=1e-6)


def test_low_clearance_surface_is_not_a_floor():
    """A crawl space (1.0 m under a slab) is larger than the storey on the slab, but only its uncovered
    20 m2 has headroom: the slab top, with more clear area, is the floor and suppresses it."""
    boxes = [("ground", "floor", (0, -0.1, 0), (10, 0, 10)),
             ("slab", "floor", (0, 1.0, 0), (10, 1.2, 8)),
             ("wall", "wall", (0, 1.2, 0), (10, 3.8, 0.1))]
    floors = find_floors(labelled(boxes))
    assert [f.floor_y for f in floors] == pytest.approx([1.2], abs=1e-6)


def test_levels_win():
    mesh = labelled(two_storeys())
    mesh.levels = [Level(1, 3.0, 5.8, "first"), Level(0, 0.0, 2.8, "ground")]
    floors = find_floors(mesh)
    assert [(f.index, f.floor_y, f.top_y, f.label) for f in floors] == [(0, 0.0, 3.0, "ground"), (1, 3.0, math.inf, "first")]
    assert floors[0].area_m2 == pytest.approx(walkable_area(mesh, 0.0)) == pytest.approx(80.3)
    assert [f.floor_y for f in find_floors(mesh, use_levels=False)] == pytest.approx([0.0, 3.0], abs=1e-6)


def test_floor_heights_follow_the_surface_not_the_bins():
    boxes = [(n, c, (lo[0], lo[1] + 0.537, lo[2]), (hi[0], hi[1] + 0.537, hi[2])) for n, c, lo, hi in ROOM]
    assert find_floors(labelled(boxes))[0].floor_y == pytest.approx(0.537, abs=1e-9)


@pytest.mark.parametrize("boxes", [
    [("table", "table", (0, 0, 0), (1.5, 0.75, 1))],                       # too small
    [b for b in ROOM if b[1] == "wall"],                                      # walls only
])
def test_no_floor(boxes):
    with pytest.raises(SomgenError, match="no floor found") as err:
        find_floors(labelled(boxes, path="/data/x.glb"))
    assert str(err.value).startswith("/data/x.glb")


@pytest.fixture(scope="module")
def synth_two_storeys(tmp_path_factory):
    from somgen.scene.synth import synth_house

    out = tmp_path_factory.mktemp("synth") / "h.glb"
    house = synth_house(seed=5, storeys=2, out=out)
    return house, out


@pytest.mark.parametrize("form", ["h.glb", "h_mp3d/h.glb", "h_hm3d/h.semantic.glb"])
def test_synthetic_two_storey_house_floors(synth_two_storeys, form):
    house, out = synth_two_storeys
    floors = find_floors(load_scene(out.parent / form))
    truth = [s["floor_y"] for s in house.truth["storeys"]]
    assert [f.floor_y for f in floors] == pytest.approx(truth, abs=1e-4)
    assert all(f.area_m2 > 40 for f in floors)


def test_walkable_faces_are_made_once_per_slope_and_read_only():
    """Floors, their checks and the navigable area share one selection per slope limit; no caller can edit it."""
    from boxscenes import boxes_mesh, room_boxes

    from somgen.scene.floors import walkable_faces

    mesh = boxes_mesh(room_boxes())
    first, again = walkable_faces(mesh), walkable_faces(mesh)
    assert all(a is b for a, b in zip(first, again))
    assert walkable_faces(mesh, 10.0)[0] is not first[0]
    with pytest.raises(ValueError):
        first[2][0] = 0.0


def test_height_index_equals_the_mask():
    """find_floors' sorted height index gives exactly the faces (ascending) of the mask it replaces, at the
    boundaries too."""
    import numpy as np

    from somgen.scene.floors import _HeightIndex

    rng = np.random.default_rng(5)
    ys = np.concatenate([rng.normal(0, 1, 5000), np.repeat([0.0, 0.125, -0.125, 2.75], 50),
                         np.nextafter(0.125, 1.0) * np.ones(3), np.nextafter(-0.125, -1.0) * np.ones(3)])
    rng.shuffle(ys)
    index = _HeightIndex(ys)
    for peak, dist in [(0.0, 0.125), (2.625, 0.125), (0.1, 0.0), (-3.0, 0.5), (50.0, 0.1), (1e6, 0.125)]:
        assert np.array_equal(index(peak, dist), np.flatnonzero(np.abs(ys - peak) <= dist))
