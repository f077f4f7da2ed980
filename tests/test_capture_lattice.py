"""The capture lattice: exact multiples of 0.5 m on navigable cells, every heading at every point."""
import numpy as np
import pytest

from somgen import MapGrid
from somgen.capture.lattice import DEFAULT_HEADINGS, capture_poses, lattice_points, parse_headings


def _grid_and_mask():
    grid = MapGrid(-1.02, 0.37, 0.05, (80, 100))  # an origin that is not on the lattice
    nav = np.zeros(grid.shape, bool)
    nav[10:50, 20:70] = True
    nav[30:40, 30:40] = False
    return grid, nav


def test_points_are_exact_multiples_on_navigable_cells():
    grid, nav = _grid_and_mask()
    pts = lattice_points(grid, nav)
    assert len(pts) > 0
    np.testing.assert_array_equal(pts / 0.5, np.round(pts / 0.5))
    row, col = grid.world_to_cell(pts[:, 0], pts[:, 1])
    assert nav[row, col].all()
    # Every lattice point of the grid whose cell is navigable is there (none missed).
    xs = np.arange(np.ceil(-1.02 / 0.5), np.floor((-1.02 + 5.0) / 0.5) + 1) * 0.5
    zs = np.arange(np.ceil(0.37 / 0.5), np.floor((0.37 + 4.0) / 0.5) + 1) * 0.5
    zz, xx = np.meshgrid(zs, xs, indexing="ij")
    r, c = grid.world_to_cell(xx.ravel(), zz.ravel())
    ok = grid.contains(r, c)
    expected = int(nav[r[ok], c[ok]].sum())
    assert len(pts) == expected
    # Raster order: z first, then x.
    order = np.lexsort((pts[:, 0], pts[:, 1]))
    np.testing.assert_array_equal(order, np.arange(len(pts)))


def test_lattice_does_not_depend_on_the_grid():
    grid, nav = _grid_and_mask()
    pts = lattice_points(grid, nav)
    fine = MapGrid(-1.02, 0.37, 0.025, (160, 200))
    fnav = np.zeros(fine.shape, bool)
    # The same navigable region on a grid of half the cell size.
    rr, cc = np.nonzero(nav)
    for dr in (0, 1):
        for dc in (0, 1):
            fnav[2 * rr + dr, 2 * cc + dc] = True
    np.testing.assert_array_equal(lattice_points(fine, fnav), pts)


def test_poses_heights_and_headings():
    grid, nav = _grid_and_mask()
    caps = capture_poses(grid, nav, floor_y=2.75, camera_height=1.25)
    n = len(caps.points)
    assert len(caps) == n * len(DEFAULT_HEADINGS)
    assert DEFAULT_HEADINGS == (0, 30, 60, 90, 120, 150, 180)
    np.testing.assert_array_equal(caps.headings[:7], DEFAULT_HEADINGS)
    np.testing.assert_array_equal(caps.positions[:, 1], 4.0)
    np.testing.assert_array_equal(caps.positions[::7, [0, 2]], caps.points)
    custom = capture_poses(grid, nav, 0.0, 1.0, headings=(0, 90))
    assert len(custom) == 2 * n and set(custom.headings) == {0.0, 90.0}


def test_parse_headings():
    assert parse_headings("0, 45,90") == (0.0, 45.0, 90.0)
    with pytest.raises(ValueError):
        parse_headings("")
    with pytest.raises(ValueError):
        parse_headings("a,b")
