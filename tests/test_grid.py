"""MapGrid: round trips, Habitat conventions, fitting and its errors."""
import numpy as np
import pytest

from somgen import MapGrid, SomgenError


def habitat_to_grid(realworld_x, realworld_y, grid_resolution, lower_bound, upper_bound):
    """habitat-lab's ``maps.to_grid`` (utils/visualizations/maps.py), with the pathfinder bounds passed in.

    Called as ``to_grid(z, x, ...)``: ``grid_resolution`` is the map shape, ``grid_size`` metres per cell.
    """
    grid_size = (abs(upper_bound[2] - lower_bound[2]) / grid_resolution[0],
                 abs(upper_bound[0] - lower_bound[0]) / grid_resolution[1])
    grid_x = int((realworld_x - lower_bound[2]) / grid_size[0])
    grid_y = int((realworld_y - lower_bound[0]) / grid_size[1])
    return grid_x, grid_y


def test_cell_centres_follow_design_formula():
    g = MapGrid(-3.0, 2.0, 0.05, (40, 60))
    x, z = g.cell_to_world(7, 11)
    assert x == pytest.approx(-3.0 + 11.5 * 0.05)
    assert z == pytest.approx(2.0 + 7.5 * 0.05)


def test_round_trip_cells_exact():
    g = MapGrid(-12.345, 7.89, 0.05, (2001, 2001))
    rows, cols = np.indices(g.shape)
    x, z = g.cell_to_world(rows, cols)
    r2, c2 = g.world_to_cell(x, z)
    assert np.array_equal(r2, rows) and np.array_equal(c2, cols)


def test_round_trip_points_within_half_cell():
    g = MapGrid(-5.0, -5.0, 0.05, (200, 200))
    rng = np.random.default_rng(0)
    x, z = rng.uniform(-5, 5, 1000), rng.uniform(-5, 5, 1000)
    r, c = g.world_to_cell(x, z)
    cx, cz = g.cell_to_world(r, c)
    assert np.all(np.abs(cx - x) <= 0.025 + 1e-12) and np.all(np.abs(cz - z) <= 0.025 + 1e-12)
    fr, fc = g.world_to_continuous(x, z)
    assert np.array_equal(np.floor(fr).astype(int), r) and np.array_equal(np.floor(fc).astype(int), c)


def test_rows_follow_z_and_cols_follow_x_like_habitat_to_grid():
    lower, upper = (-4.0, 0.0, -6.0), (6.0, 3.0, 4.0)  # x, y, z bounds of a navmesh
    shape = (200, 200)  # 10 m / 200 = 5 cm cells
    g = MapGrid(lower[0], lower[2], 0.05, shape)
    rng = np.random.default_rng(1)
    for x, z in zip(rng.uniform(-4, 6, 200), rng.uniform(-6, 4, 200)):
        row, col = g.world_to_cell(x, z)
        assert (int(row), int(col)) == habitat_to_grid(z, x, shape, lower, upper)


def test_contains_flat_index_and_extent():
    g = MapGrid(0, 0, 0.5, (3, 4))
    assert g.contains(np.array([-1, 0, 2, 3]), np.array([0, 3, 3, 0])).tolist() == [False, True, True, False]
    assert g.flat_index(2, 3) == 11
    assert g.extent == (0.0, 0.0, 2.0, 1.5)
    assert g.cells_for_length(1.0) == 2


def test_fit_auto_and_presets():
    g = MapGrid.fit(-2, -1, 3, 4, margin=1.0)
    assert g.shape == (140, 140)
    xmin, zmin, xmax, zmax = g.extent
    assert xmin <= -3 + 1e-9 and xmax >= 4 - 1e-9 and zmin <= -2 + 1e-9 and zmax >= 5 - 1e-9
    m = MapGrid.fit(-2, -1, 3, 4, size="mp3d")
    assert m.shape == (2001, 2001)
    cx, cz = (m.extent[0] + m.extent[2]) / 2, (m.extent[1] + m.extent[3]) / 2
    assert cx == pytest.approx(0.5) and cz == pytest.approx(1.5)
    assert MapGrid.fit(0, 0, 1, 1, size="gibson").shape == (961, 961)


def test_fit_too_large_names_needed_size():
    with pytest.raises(SomgenError, match=r"at least 1200"):
        MapGrid.fit(0, 0, 60, 10, size="gibson")


@pytest.mark.parametrize("kwargs", [dict(resolution=0), dict(shape=(0, 5))])
def test_invalid_grid(kwargs):
    args = dict(origin_x=0, origin_z=0, resolution=0.05, shape=(5, 5)) | kwargs
    with pytest.raises(ValueError):
        MapGrid(**args)


def test_point_to_cell_is_world_to_cell_of_one_point():
    """The scalar form the agents call every step: the same floor, as Python ints, on cell edges (where
    rounding decides), off the grid and at negative coordinates."""
    grid = MapGrid(-3.1234567, 1.05, 0.05, (40, 50))
    rng = np.random.default_rng(0)
    edges = grid.origin_x + np.arange(-3, 60) * 0.05, grid.origin_z + np.arange(-3, 60) * 0.05
    xs = np.concatenate([edges[0], np.nextafter(edges[0], -np.inf), rng.uniform(-6, 2, 200)])
    zs = np.concatenate([edges[1], np.nextafter(edges[1], np.inf), rng.uniform(-1, 4, 200)])
    for x, z in zip(xs.tolist(), zs.tolist()):
        r, c = grid.point_to_cell(x, z)
        assert type(r) is int and type(c) is int
        assert (r, c) == tuple(int(v) for v in grid.world_to_cell(x, z))
