"""navigable_mask and floor_extent against scenes whose free space is known exactly."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from somgen import MapGrid, SomgenError, load_scene
from somgen.scene.floors import Floor, find_floors
from somgen.scene.navigable import floor_extent, navigable_mask
from test_scene_helpers import labelled

R = 0.1  # agent radius (Habitat's default)
FLOOR0 = Floor(index=0, floor_y=0.0, top_y=np.inf, area_m2=0.0)


def room(x1=6.0, z1=4.0, extra=()):
    """A closed room [0, x1] x [0, z1] (walls 0.1 thick, 2.5 high, ceiling slab) plus ``extra`` boxes."""
    return [("floor", "floor", (0, -0.1, 0), (x1, 0, z1)),
            ("w1", "wall", (-0.1, 0, -0.1), (x1 + 0.1, 2.5, 0)), ("w2", "wall", (-0.1, 0, z1), (x1 + 0.1, 2.5, z1 + 0.1)),
            ("w3", "wall", (-0.1, 0, 0), (0, 2.5, z1)), ("w4", "wall", (x1, 0, 0), (x1 + 0.1, 2.5, z1)),
            ("ceiling", "ceiling", (-0.1, 2.5, -0.1), (x1 + 0.1, 2.6, z1 + 0.1)), *extra]


def grid_for(x1, z1) -> MapGrid:
    return MapGrid.fit(0.0, 0.0, x1, z1, resolution=0.05, margin=0.5)


def centres(grid):
    return grid.cell_centres()


def dist_to_rect(x, z, rect):
    x0, z0, x1, z1 = rect
    dx = np.maximum(np.maximum(x0 - x, x - x1), 0)
    dz = np.maximum(np.maximum(z0 - z, z - z1), 0)
    return np.hypot(dx, dz)


def within_one_cell(got: np.ndarray, truth: np.ndarray) -> bool:
    """Every disagreement lies within one cell of the truth's boundary."""
    k = np.ones((3, 3), np.uint8)
    band = cv2.dilate(truth.astype(np.uint8), k).astype(bool) & cv2.dilate((~truth).astype(np.uint8), k).astype(bool)
    return bool(((got ^ truth) & ~band).sum() == 0)


def test_room_with_furniture_matches_free_space_within_one_cell():
    furniture = {"table": (2.0, 1.0, 3.0, 2.0, 0.4),   # low table: top at 0.4 blocks
                 "bed": (4.0, 2.0, 5.6, 3.9, 0.5),
                 "chair": (0.8, 2.5, 1.3, 3.0, 0.9)}
    extra = [(n, n, (x0, 0, z0), (x1, h, z1)) for n, (x0, z0, x1, z1, h) in furniture.items()]
    mesh = labelled(room(extra=extra))
    grid = grid_for(6, 4)
    nav = navigable_mask(mesh, FLOOR0, grid)
    x, z = centres(grid)
    truth = (x >= R) & (x <= 6 - R) & (z >= R) & (z <= 4 - R)
    for x0, z0, x1, z1, _ in furniture.values():
        truth &= dist_to_rect(x, z, (x0, z0, x1, z1)) >= R
    assert within_one_cell(nav, truth)
    assert not (nav & ~truth).any()  # conservative: every navigable centre is at least R from all geometry
    assert (nav & truth).sum() / (nav | truth).sum() > 0.9
    r, c = grid.world_to_cell(2.5, 1.5)
    assert not nav[r, c]  # under the low table
    r, c = grid.world_to_cell(1.0, 1.0)
    assert nav[r, c]


def test_doorway_stays_passable_and_a_slit_does_not():
    def two_rooms(gap):
        # a partition at x = 3 .. 3.1 with a gap [1.6, 1.6 + gap]; the right room is smaller
        part = [("p1", "wall", (3.0, 0, 0), (3.1, 2.5, 1.6)), ("p2", "wall", (3.0, 0, 1.6 + gap), (3.1, 2.5, 4))]
        shrink = [("cab", "cabinet", (4.5, 0, 0), (5, 2.0, 4))]
        return labelled(room(extra=part + shrink))
    grid = grid_for(6, 4)
    x, _ = centres(grid)
    nav = navigable_mask(two_rooms(0.8), FLOOR0, grid)
    assert nav[x < 2.9].any() and nav[x > 3.2].any()
    door = grid.world_to_cell(3.05, 2.0)
    assert nav[door]
    slit = navigable_mask(two_rooms(0.15), FLOOR0, grid)
    assert slit[x < 2.9].any() and not slit[x > 3.2].any()  # only the larger room is kept
    both = navigable_mask(two_rooms(0.15), FLOOR0, grid, connected=False)
    assert both[x > 3.2].any()


@pytest.mark.parametrize("bottom,top,blocks", [(1.55, 1.8, False), (1.2, 1.4, True), (0.25, 0.3, True)])
def test_overhangs(bottom, top, blocks):
    mesh = labelled(room(extra=[("shelf", "shelving", (2, bottom, 1), (4, top, 3))]))
    grid = grid_for(6, 4)
    nav = navigable_mask(mesh, FLOOR0, grid)
    assert nav[grid.world_to_cell(3.0, 2.0)] == (not blocks)


@pytest.mark.parametrize("height,walkable", [(0.15, True), (0.19, True), (0.3, False)])
def test_steps_up_to_max_climb_are_walkable(height, walkable):
    mesh = labelled(room(extra=[("step", "stairs", (2, 0, 1), (4, height, 3))]))
    grid = grid_for(6, 4)
    nav = navigable_mask(mesh, FLOOR0, grid)
    assert nav[grid.world_to_cell(3.0, 2.0)] == walkable
    assert nav[grid.world_to_cell(1.0, 2.0)]


def test_steep_ramp_is_not_walkable():
    from somgen.scene.mesh import LabelledMesh

    base = labelled(room())
    # a 60 degree slope patch lying on the floor (0.01 m above it), 1 m wide
    ramp = np.array([[2, 0.01, 1], [3, 0.01, 1], [3, 0.01 + np.tan(np.radians(60)) * 0.1, 1.1], [2, 0.01 + np.tan(np.radians(60)) * 0.1, 1.1]])
    gentle = ramp.copy()
    gentle[:, 0] += 2
    gentle[2:, 1] = 0.01 + np.tan(np.radians(20)) * 0.1
    v = np.concatenate([base.vertices, ramp, gentle])
    n = len(base.vertices)
    quads = np.array([[n, n + 2, n + 1], [n, n + 3, n + 2]])  # facing up (+Y), counter-clockwise seen from above
    f = np.concatenate([base.faces, quads, quads + 4])
    mesh = LabelledMesh(v, f, np.r_[base.face_class, [2] * 4], np.r_[base.face_instance, [99] * 4], base.preset)
    grid = grid_for(6, 4)
    nav = navigable_mask(mesh, FLOOR0, grid, agent_radius=0.0)
    assert not nav[grid.world_to_cell(2.5, 1.05)]
    assert nav[grid.world_to_cell(4.5, 1.05)]


def test_floor_extent():
    mesh = labelled(room(x1=7.0, z1=3.0, extra=[("bed", "bed", (1, 0, 1), (3, 0.5, 2.5))]))
    assert floor_extent(mesh, FLOOR0) == pytest.approx((0.0, 0.0, 7.0, 3.0))
    with pytest.raises(SomgenError, match="no walkable surface") as err:
        floor_extent(mesh, Floor(1, 10.0, np.inf, 0.0))
    assert str(err.value).startswith("scene.glb")


def test_no_navigable_area():
    mesh = labelled(room(extra=[("low", "ceiling", (0, 1.0, 0), (6, 1.1, 4))]), path="/data/low.glb")
    with pytest.raises(SomgenError, match="no navigable area") as err:
        navigable_mask(mesh, FLOOR0, grid_for(6, 4))
    assert str(err.value).startswith("/data/low.glb")


def test_upper_floor_excludes_the_storey_below_and_its_stair_hole():
    boxes = room(x1=6, z1=4) + [
        ("slab_a", "floor", (0, 2.8, 0), (6, 3.0, 1.0)), ("slab_b", "floor", (0, 2.8, 2.0), (6, 3.0, 4)),
        ("slab_c", "floor", (0, 2.8, 1.0), (3, 3.0, 2.0)),  # a hole x 3..6, z 1..2
        ("up1", "wall", (-0.1, 3.0, -0.1), (6.1, 5.5, 0)), ("up2", "wall", (-0.1, 3.0, 4), (6.1, 5.5, 4.1)),
        ("up3", "wall", (-0.1, 3.0, 0), (0, 5.5, 4)), ("up4", "wall", (6, 3.0, 0), (6.1, 5.5, 4))]
    boxes = [b for b in boxes if b[0] != "ceiling"]
    mesh = labelled(boxes)
    floors = find_floors(mesh)
    assert [f.floor_y for f in floors] == pytest.approx([0.0, 3.0])
    grid = grid_for(6, 4)
    up = navigable_mask(mesh, floors[1], grid)
    down = navigable_mask(mesh, floors[0], grid)
    assert not up[grid.world_to_cell(4.5, 1.5)] and down[grid.world_to_cell(4.5, 1.5)]
    assert up[grid.world_to_cell(1.5, 1.5)] and up[grid.world_to_cell(4.5, 3.0)]
    assert down.sum() > 0.9 * (5.8 * 3.8 / 0.0025)


@pytest.fixture(scope="module")
def synth_house_two_storeys(tmp_path_factory):
    from somgen.scene.synth import synth_house

    out = tmp_path_factory.mktemp("synth") / "h.glb"
    return synth_house(seed=5, storeys=2, out=out), out


def test_synthetic_house_known_free_space(synth_house_two_storeys):
    """Navigable = the cells whose centre is at least R from everything but the known free space, within
    one cell, on both storeys (stair footprints aside: their lowest and highest steps are within max
    climb of a floor). The exact clearance comes from the truth rasterised at 1 cm and its distance transform."""
    from scipy.ndimage import distance_transform_edt

    from somgen.scene.synth import house_grid, truth_masks

    house, out = synth_house_two_storeys
    mesh = load_scene(out)
    grid = house_grid(house)
    k = 5
    fine = MapGrid(grid.origin_x, grid.origin_z, grid.resolution / k, (grid.shape[0] * k, grid.shape[1] * k))
    x, z = grid.cell_centres()
    stairs = np.zeros(grid.shape, bool)
    for s in house.truth["storeys"]:
        for h in map(np.asarray, s["free_space"]["holes"]):
            stairs |= ((x >= h[:, 0].min() - 0.3) & (x <= h[:, 0].max() + 0.3)
                       & (z >= h[:, 1].min() - 0.3) & (z <= h[:, 1].max() + 0.3))
    for o in house.truth["objects"]:
        if o["class"] == "stairs":
            lo, hi = np.asarray(o["bbox_min"]), np.asarray(o["bbox_max"])
            stairs |= (x >= lo[0] - 0.3) & (x <= hi[0] + 0.3) & (z >= lo[2] - 0.3) & (z <= hi[2] + 0.3)
    ok = ~stairs
    floors = find_floors(mesh)
    assert len(floors) == 2
    for f in floors:
        nav = navigable_mask(mesh, f, grid)
        clearance = distance_transform_edt(truth_masks(house, fine, f.index)["free"]) * fine.resolution
        centre = clearance[k // 2::k, k // 2::k]
        expected = centre >= R
        assert within_one_cell(nav & ok, expected & ok)
        assert not (nav & ok & (centre < R - fine.resolution)).any()  # conservative, to the truth's 1 cm
        assert (nav & expected & ok).sum() / ((nav | expected) & ok).sum() > 0.9


def test_all_forms_give_the_same_navigable_area(tmp_path, synth_house_two_storeys):
    """Float32 files and Z-up conversions move vertices by ~1e-7 m; the masks must not move with them."""
    from somgen.scene.synth import house_grid
    from test_scene_helpers import ROOM, write_all_forms

    paths = write_all_forms(tmp_path, ROOM)
    grid = grid_for(6, 4)
    masks = [navigable_mask(load_scene(p), FLOOR0, grid) for p in paths.values()]
    assert all((m == masks[0]).all() for m in masks)
    house, out = synth_house_two_storeys
    grid = house_grid(house)
    forms = [load_scene(out.parent / f) for f in ("h.glb", "h_mp3d/h.glb", "h_hm3d/h.semantic.glb")]
    for k in range(2):
        masks = [navigable_mask(m, find_floors(m)[k], grid) for m in forms]
        assert all((m == masks[0]).all() for m in masks[1:]), k


def test_clearance_kernel_blocks_cells_within_the_radius_of_a_touched_square():
    """The one disk grown by half a diagonal: every cell whose centre lies within the radius of some point
    of the middle cell's square (the exact rule: distance to the square <= r) is blocked."""
    from somgen.kernels import HALF_DIAGONAL, disk
    from somgen.scene.navigable import clearance_kernel

    plus = np.zeros((3, 3), np.uint8)
    plus[1, :] = plus[:, 1] = 1
    np.testing.assert_array_equal(clearance_kernel(0.5), np.pad(plus, 1))  # a side neighbour's centre is 0.5 from the square
    np.testing.assert_array_equal(clearance_kernel(1.0), np.pad(np.ones((3, 3), np.uint8), 1))  # a diagonal neighbour's square is 0.71 cells away
    five = np.ones((5, 5), np.uint8)
    five[[0, 0, 4, 4], [0, 4, 0, 4]] = 0  # the corners' squares are 2.12 cells away, the rest at most 1.58
    np.testing.assert_array_equal(clearance_kernel(R / 0.05), np.pad(five, 1))
    for r in (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 7.3):
        kernel = clearance_kernel(r)
        np.testing.assert_array_equal(kernel, disk(r + HALF_DIAGONAL))
        n = kernel.shape[0] // 2
        i, j = np.mgrid[-n:n + 1, -n:n + 1]
        to_square = np.hypot(np.maximum(np.abs(i) - 0.5, 0), np.maximum(np.abs(j) - 0.5, 0))
        assert kernel[to_square <= r].all(), r  # conservative: never a cell the geometry may be near


def test_obstacle_cells_do_not_depend_on_the_chunk_size(monkeypatch):
    """Band triangles are rasterised in chunks to bound memory; the touched cells are a union."""
    from boxscenes import boxes_mesh, room_boxes

    from somgen.scene import mesh_native, navigable

    monkeypatch.setenv(mesh_native.DISABLE_ENV, "1")   # the numpy code chunks; the compiled kernel needs none
    mesh = boxes_mesh(room_boxes() + [("chair", (1.0, 0.0, 1.0), (1.5, 0.9, 1.6)), ("table", (3, 0, 2), (4.2, 0.75, 3))])
    grid = MapGrid.fit(-0.5, -0.5, 6.5, 5.5, 0.05)
    whole = navigable.obstacle_cells(mesh, grid, 0.2, 1.5)
    monkeypatch.setattr(navigable, "TRIANGLES_PER_CHUNK", 5)
    chunked = navigable.obstacle_cells(mesh, grid, 0.2, 1.5)
    assert whole.sum() > 1000
    np.testing.assert_array_equal(chunked, whole)
