"""The compiled mesh kernels equal the numpy code to the bit: face geometry, band faces, obstacle cells.

Triangle soups of every awkward kind (slivers, zero-area faces, vertical walls, faces lying on the band's
planes or on cell borders, faces reaching off the grid, huge faces), a box room and the real MORSE
building, on grids placed at several offsets; and the floors and navigable area they feed.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from boxscenes import boxes_mesh, room_boxes
from somgen import MapGrid, load_preset
from somgen.scene import floors, mesh_native, navigable
from somgen.scene.mesh import LabelledMesh

MORSE = Path(__file__).resolve().parents[2] / "shared" / "data" / "morse" / "indoor-1.glb"
LIB = mesh_native.kernel()
pytestmark = pytest.mark.skipif(LIB is None, reason="no C compiler for the mesh kernel")


def soup(seed: int, n: int = 4000) -> LabelledMesh:
    """Triangles of mixed sizes around a 6 m x 4 m area, with snapped, vertical, flat and degenerate ones."""
    rng = np.random.default_rng(seed)
    centre = rng.uniform([-1.0, -0.2, -1.0], [7.0, 2.2, 5.0], (n, 1, 3))
    scale = np.exp(rng.uniform(np.log(0.005), np.log(3.0), (n, 1, 1)))
    tri = centre + rng.normal(size=(n, 3, 3)) * scale
    k = n // 8
    tri[:k] = np.round(tri[:k] / 0.05) * 0.05                        # corners on cell borders
    tri[k:2 * k, :, 1] = rng.choice([0.2, 1.5, 0.2 + 1e-6, 1.5 - 1e-6], (k, 1))   # flat on / near the planes
    tri[2 * k:3 * k, 1, [0, 2]] = tri[2 * k:3 * k, 0, [0, 2]]           # vertical (projects to a segment)
    tri[3 * k:3 * k + 50, 2] = tri[3 * k:3 * k + 50, 1]                 # zero area
    tri[3 * k + 50:3 * k + 60] *= 40.0                                  # huge, far off the grid
    faces = np.arange(3 * n).reshape(n, 3)
    return LabelledMesh(tri.reshape(-1, 3), faces, np.zeros(n, np.int32), np.arange(n, dtype=np.int32),
                        load_preset("mp3d"))


def both_obstacles(monkeypatch, mesh: LabelledMesh, grid: MapGrid, lo: float, hi: float) -> tuple[np.ndarray, np.ndarray]:
    fast = navigable.obstacle_cells(mesh, grid, lo, hi)
    monkeypatch.setenv(mesh_native.DISABLE_ENV, "1")
    slow = navigable.obstacle_cells(mesh, grid, lo, hi)
    monkeypatch.delenv(mesh_native.DISABLE_ENV)
    return fast, slow


def assert_geometry_equal(mesh: LabelledMesh) -> None:
    ref = floors._face_geometry_numpy(mesh)
    got = mesh_native.face_geometry(LIB, mesh.vertices, mesh.faces)
    for name, a in zip(("ny", "areas", "centroids", "ymin", "ymax"), got):
        np.testing.assert_array_equal(a, getattr(ref, name), err_msg=name)
        assert a.tobytes() == getattr(ref, name).tobytes(), name   # signed zeros too


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_face_geometry_equals_numpy_to_the_bit(seed):
    assert_geometry_equal(soup(seed))


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("offset", [(0.0, 0.0), (0.0137, -0.021), (-0.5, 0.025)])
def test_obstacle_cells_equal_numpy(monkeypatch, seed, offset):
    mesh = soup(seed)
    grid = MapGrid.fit(-0.5 + offset[0], -0.5 + offset[1], 6.5, 4.5, 0.05)
    fast, slow = both_obstacles(monkeypatch, mesh, grid, 0.2, 1.5)
    assert fast.dtype == bool and fast.shape == grid.shape
    assert 500 < slow.sum() < slow.size   # the soup touches many cells but not all
    np.testing.assert_array_equal(fast, slow)


def test_obstacle_cells_of_a_furnished_room_equal_numpy(monkeypatch):
    mesh = boxes_mesh(room_boxes() + [("chair", (1.0, 0.0, 1.0), (1.5, 0.9, 1.6)), ("table", (3, 0, 2), (4.2, 0.75, 3)),
                                      ("lighting", (2.0, 1.4, 2.0), (2.3, 1.6, 2.3))])
    grid = MapGrid.fit(-0.5, -0.5, 6.5, 5.5, 0.05)
    fast, slow = both_obstacles(monkeypatch, mesh, grid, 0.2, 1.5)
    assert slow.sum() > 1000
    np.testing.assert_array_equal(fast, slow)


def test_band_faces_select_what_numpy_selects():
    mesh = soup(3)
    geo = floors._face_geometry_numpy(mesh)
    box, lo, hi = (0.5, 0.25, 4.0, 3.0), 0.4, 1.2
    ref = floors.band_faces_numpy(geo, box, lo, hi)
    got = mesh_native.band_faces(LIB, geo.ymin, geo.ymax, geo.centroids, lo, hi, box)
    assert len(ref) > 100
    np.testing.assert_array_equal(got, ref)


@pytest.mark.parametrize("threads", [2, 3])
def test_kernels_split_over_threads_give_what_one_thread_gives(monkeypatch, threads):
    """Each thread takes its own range of triangles (its own slice of the outputs, its own raster): the same
    geometry and obstacle cells as one pass, whatever the split."""
    from somgen.capture.threads import thread_limit

    mesh = soup(5)
    geo = floors._face_geometry_numpy(mesh)
    grid = MapGrid.fit(-0.5, -0.5, 6.5, 4.5, 0.05)
    args = (LIB, mesh.vertices, mesh.faces, geo.ymin, geo.ymax, (grid.origin_x, grid.origin_z), grid.resolution,
            grid.shape, 0.2, 1.5, navigable.HEIGHT_TOL, navigable.TOUCH_TOL)
    one = (mesh_native.face_geometry(LIB, mesh.vertices, mesh.faces), mesh_native.obstacle_cells(*args))
    calls: list[int] = []
    real_run = mesh_native.run
    monkeypatch.setattr(mesh_native, "FACES_PER_THREAD", 512)
    monkeypatch.setattr(mesh_native, "run", lambda jobs, fn: calls.append(len(jobs)) or real_run(jobs, fn))
    with thread_limit(threads):
        split = (mesh_native.face_geometry(LIB, mesh.vertices, mesh.faces), mesh_native.obstacle_cells(*args))
    assert calls == [threads] * 2
    for a, b in zip(one[0], split[0]):
        assert a.tobytes() == b.tobytes()
    assert one[1].sum() > 500 and np.array_equal(one[1], split[1])


def test_a_mesh_without_triangles_gives_empty_geometry_and_no_obstacles():
    empty = np.zeros((0, 3), np.int64)
    geo = mesh_native.face_geometry(LIB, np.zeros((3, 3)), empty)
    assert all(len(a) == 0 for a in geo)
    cells = mesh_native.obstacle_cells(LIB, np.zeros((3, 3)), empty, geo[3], geo[4], (0.0, 0.0), 0.05, (4, 5),
                                       0.2, 1.5, navigable.HEIGHT_TOL, navigable.TOUCH_TOL)
    assert cells.shape == (4, 5) and not cells.any()


def test_bad_face_indexes_fall_back_to_numpy_and_raise_its_error():
    mesh = soup(4, n=10)
    mesh.faces[3, 1] = len(mesh.vertices) + 7          # the kernel would read outside the vertices
    assert not mesh_native.indexes_ok(mesh.vertices, mesh.faces)
    with pytest.raises(IndexError):
        floors.face_geometry(mesh)


def test_disabling_the_kernel_gives_none(monkeypatch):
    monkeypatch.setenv(mesh_native.DISABLE_ENV, "1")
    assert mesh_native.kernel() is None


@pytest.mark.skipif(not MORSE.exists(), reason="shared data not present")
def test_morse_floors_and_navigable_area_are_the_same_with_and_without_the_kernel(monkeypatch):
    from somgen import load_scene

    def run() -> tuple:
        mesh = load_scene(MORSE, up="z")   # a fresh mesh object: nothing cached from the other run
        found = floors.find_floors(mesh)
        grid = MapGrid.fit(*navigable.floor_extent(mesh, found[0]), resolution=0.05, margin=1.0)
        nav = navigable.navigable_mask(mesh, found[0], grid)
        obstacles = navigable.obstacle_cells(mesh, grid, found[0].floor_y + 0.2, found[0].floor_y + 1.5)
        return mesh, [(f.floor_y, f.top_y, f.area_m2) for f in found], nav, obstacles

    mesh, fl, nav, obs = run()
    assert_geometry_equal(mesh)
    monkeypatch.setenv(mesh_native.DISABLE_ENV, "1")
    _, fl0, nav0, obs0 = run()
    assert fl == fl0
    assert nav.sum() > 1000 and obs.sum() > 1000
    np.testing.assert_array_equal(nav, nav0)
    np.testing.assert_array_equal(obs, obs0)

