"""Ray casting: z-depth to known surfaces, class of the hit triangle, misses, many views per call."""
import numpy as np
import pytest

from boxscenes import boxes_mesh
from somgen.capture.camera import PinholeCamera, ViewBlock, view_rays
from somgen.capture.raycast import MISS, SceneCaster, iter_batches, views_per_batch


@pytest.fixture(scope="module")
def caster():
    mesh = boxes_mesh([
        ("wall", (-20, -20, -5.1), (20, 20, -5.0)),    # 5 m in front at heading 0
        ("door", (-3.1, -20, -4.99), (-3.0, 20, 20)),  # 3 m to the left (-X), seen at heading 90
        ("floor", (-20, -0.1, -4.99), (20, 0.0, 20)),
    ])
    return SceneCaster(mesh), mesh.preset


def test_depth_is_distance_to_a_wall(caster):
    sc, preset = caster
    cam = PinholeCamera(33, 17, 90.0)
    depth, cls = sc.render(cam, (0.0, 1.25, 0.0), 0.0)
    # Rows above the horizon, columns right of the centre (x > 0, past the door) see the wall 5 m ahead.
    upper = depth[:8, 17:]
    np.testing.assert_allclose(upper, 5.0, rtol=1e-5)  # z-depth: the same for every pixel of a fronto-parallel wall
    assert (cls[:8, 17:] == preset.index("wall")).all()
    assert (depth[:8, :6] < 5.0).all() and (cls[:8, :6] == preset.index("door")).all()  # the door, nearer
    d90, c90 = sc.render(cam, (0.0, 1.25, 0.0), 90.0)
    np.testing.assert_allclose(d90[:8], 3.0, rtol=1e-5)
    assert (c90[:8] == preset.index("door")).all()


def test_floor_pixel_depth_and_euclidean_distance(caster):
    sc, preset = caster
    cam = PinholeCamera(33, 17, 90.0)
    depth, cls = sc.render(cam, (0.0, 1.25, 0.0), 90.0)
    row = 16  # bottom row: direction y = -(16.5 - 8.5) / f
    dy = -(row + 0.5 - 8.5) / cam.focal
    assert depth[row, 16] == pytest.approx(1.25 / -dy, rel=1e-5)
    assert cls[row, 16] == preset.index("floor")
    # The hit point is origin + depth * direction, at Euclidean distance depth * |direction|.
    rays = view_rays(cam, np.array([[0.0, 1.25, 0.0]]), np.array([90.0]))
    p = row + 16 * 17
    hit = rays[p, :3] + depth[row, 16] * rays[p, 3:]
    assert hit[1] == pytest.approx(0.0, abs=1e-5)


def test_miss_is_infinite_and_miss_class(caster):
    sc, _ = caster
    depth, cls = sc.render(PinholeCamera(9, 9, 60.0), (0.0, 30.0, 0.0), 180.0)  # above everything, facing +Z
    assert np.isinf(depth[:4]).all() and (cls[:4] == MISS).all()


def test_many_views_per_call_equal_single_renders(caster):
    sc, _ = caster
    cam = PinholeCamera(12, 10, 90.0)
    headings = (0.0, 60.0, 120.0, 180.0)
    pos = np.repeat([[0.0, 1.25, 0.0], [-1.0, 1.25, 2.0]], 4, axis=0)
    block = ViewBlock(cam, headings, 8)
    depth, faces = sc.cast(block.batch(pos).rays)
    cls = sc.classes(faces)
    p = cam.num_pixels
    for v in range(8):
        d1, c1 = sc.render(cam, pos[v], headings[v % 4])
        np.testing.assert_allclose(cam.image(depth[v * p:(v + 1) * p]), d1, rtol=1e-6)
        np.testing.assert_array_equal(cam.image(cls[v * p:(v + 1) * p]), c1)


def test_batches_bound_rays_and_keep_whole_fans():
    per = views_per_batch(16384, 7, 1 << 20)
    assert per % 7 == 0 and per * 16384 <= 1 << 20 and (per + 7) * 16384 > 1 << 20
    assert views_per_batch(16384, 7, 1000) == 7  # at least one fan
    sl = list(iter_batches(100, 21))
    assert [s.start for s in sl] == [0, 21, 42, 63, 84] and sl[-1].stop == 100
