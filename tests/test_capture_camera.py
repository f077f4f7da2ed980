"""Pinhole intrinsics, ray directions (K^-1) and the yaw convention of the capture camera."""
import numpy as np
import pytest

from somgen.capture.camera import PinholeCamera, RayBatch, ViewBlock, forward, view_rays, yaw_rotations


def test_intrinsics_follow_habitat_hfov():
    cam = PinholeCamera(128, 96, 90.0)
    K = cam.K
    assert K[0, 0] == pytest.approx(64.0) and K[1, 1] == pytest.approx(64.0)  # tan(45) = 1: f = W / 2
    assert (K[0, 2], K[1, 2]) == (64.0, 48.0)
    assert PinholeCamera(100, 100, 60.0).focal == pytest.approx(50.0 / np.tan(np.radians(30.0)))


def test_directions_are_k_inverse_of_pixel_centres():
    cam = PinholeCamera(6, 4, 70.0)
    row, col = cam.pixel_coordinates()
    d = cam.directions()
    # Back to pixels through K: OpenCV camera = (x, -y, -z) of Habitat's camera frame.
    cv = np.stack([d[:, 0], -d[:, 1], -d[:, 2]], axis=1)
    uv = (cam.K @ cv.T).T
    np.testing.assert_allclose(uv[:, 2], 1.0)
    np.testing.assert_allclose(uv[:, 0], col + 0.5)
    np.testing.assert_allclose(uv[:, 1], row + 0.5)
    # Column-major: the second pixel is below the first one.
    assert (row[1], col[1]) == (1, 0) and d[1, 1] < d[0, 1]


def test_centre_pixel_looks_along_heading():
    cam = PinholeCamera(5, 5, 90.0)
    centre = 2 * 5 + 2  # (row 2, col 2), column-major
    np.testing.assert_allclose(cam.directions()[centre], [0.0, 0.0, -1.0], atol=1e-12)
    for heading in (0.0, 30.0, 90.0, 180.0, 270.0):
        rays = view_rays(cam, np.zeros((1, 3)), np.array([heading]))
        np.testing.assert_allclose(rays[centre, 3:], forward(heading), atol=1e-6)


def test_heading_convention_matches_design():
    np.testing.assert_allclose(forward(0.0), [0, 0, -1], atol=1e-12)       # heading 0 looks along -Z
    np.testing.assert_allclose(forward(90.0), [-1, 0, 0], atol=1e-12)      # a yaw of +90 about +Y turns to -X
    R = yaw_rotations(np.array([30.0]))[0]
    t = np.radians(30.0)
    np.testing.assert_allclose(R @ [0, 0, -1], [-np.sin(t), 0, -np.cos(t)], atol=1e-12)
    np.testing.assert_allclose(R @ [1, 0, 0], [np.cos(t), 0, -np.sin(t)], atol=1e-12)  # right stays right
    np.testing.assert_allclose(np.linalg.det(R), 1.0)


def test_image_layout_round_trip():
    cam = PinholeCamera(4, 3, 90.0)
    row, col = cam.pixel_coordinates()
    img = cam.image(row * 10 + col)
    assert img.shape == (3, 4)
    assert img[2, 1] == 21 and img[0, 3] == 3


def test_view_block_matches_view_rays():
    cam = PinholeCamera(8, 6, 90.0)
    headings = (0.0, 45.0, 90.0)
    block = ViewBlock(cam, headings, 6)
    pos = np.array([[1.0, 1.25, 2.0], [1.0, 1.25, 2.0], [1.0, 1.25, 2.0], [3.0, 1.25, -1.0], [3.0, 1.25, -1.0],
                    [3.0, 1.25, -1.0]])
    batch = block.batch(pos[:3])
    ref = view_rays(cam, pos[:3], np.array(headings))
    np.testing.assert_allclose(batch.rays, ref, atol=1e-6)
    full = block.batch(pos)
    np.testing.assert_allclose(full.rays, view_rays(cam, pos, np.tile(headings, 2)), atol=1e-6)
    np.testing.assert_array_equal(full.dy, full.rays[:, 4])
    wrapped = RayBatch.from_rays(full.rays, cam.num_pixels)
    np.testing.assert_array_equal(wrapped.origins, pos)
    with pytest.raises(ValueError):
        ViewBlock(cam, headings, 4)


def test_view_block_makes_no_ray_buffer_for_an_engine_that_makes_its_rays():
    """``fill=False`` (Caster.makes_rays) leaves the (views x pixels, 6) buffer unmade; a filled batch makes it."""
    cam = PinholeCamera(8, 6, 90.0)
    block = ViewBlock(cam, (0.0, 90.0), 4)
    pos = np.array([[1.0, 1.25, 2.0]] * 2 + [[3.0, 1.25, -1.0]] * 2)
    lean = block.batch(pos, fill=False)
    assert block._rays is None and lean.rays.shape == (0, 6)
    np.testing.assert_array_equal(lean.dy, block.batch(pos).rays[:, 4])
    assert block._rays is not None and block._rays.shape == (4 * cam.num_pixels, 6)


def test_vote_constants_of_a_block_equal_those_of_its_every_ray():
    """Band bounds and cell steps are made from one cycle of headings and tiled: the same as from every ray."""
    from somgen import MapGrid
    from somgen.capture.vote import VoteAccumulator

    cam = PinholeCamera(16, 12, 90.0)
    block = ViewBlock(cam, (0.0, 30.0, 60.0), 9)
    pos = np.array([[1.0 + k, 1.25, 2.0] for k in range(3) for _ in range(3)])
    acc = VoteAccumulator(MapGrid(-2.0, -2.0, 0.05, (120, 160)), 4, 0.0, 1.5, 0.2, 0.0, 10.0)
    tiled = acc._batch_constants(block.batch(pos))
    every = acc._batch_constants(RayBatch.from_rays(block.batch(pos).rays, cam.num_pixels))
    for a, b in zip(tiled, every):
        np.testing.assert_array_equal(a, b)


def test_cell_steps_are_the_grids_own_mapping_of_the_directions():
    """VoteAccumulator.cell_steps (reused buffers) equals MapGrid.world_to_continuous of the direction minus
    that of the world origin, rounded once to float32."""
    from somgen import MapGrid
    from somgen.capture.vote import VoteAccumulator

    grid = MapGrid(-2.37, 1.13, 0.05, (120, 160))
    acc = VoteAccumulator(grid, 4, 0.0, 1.5, 0.2, 0.0, 10.0)
    rng = np.random.default_rng(4)
    dx, dz = rng.normal(size=(2, 500)).astype(np.float32)
    r0, c0 = grid.world_to_continuous(0.0, 0.0)
    r1, c1 = grid.world_to_continuous(dx, dz)
    drow, dcol = acc.cell_steps(dx, dz)
    np.testing.assert_array_equal(drow, (r1 - r0).astype(np.float32))
    np.testing.assert_array_equal(dcol, (c1 - c0).astype(np.float32))


def test_bad_camera():
    with pytest.raises(ValueError):
        PinholeCamera(0, 10)
    with pytest.raises(ValueError):
        PinholeCamera(10, 10, 180.0)
