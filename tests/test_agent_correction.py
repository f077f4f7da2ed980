"""Pose correction: ICP recovers a known offset and keeps noisy-pose drift bounded on a long episode."""
from __future__ import annotations

import math

import numpy as np
import pytest

from somgen.agent.correction import ScanMatcher, SurfaceCells, subsample
from somgen.agent.gridworld import outdated_variant, rooms_som
from somgen.agent.run import run_episode, world_from_soms
from somgen.agent.sim import Pose
from somgen.grid import MapGrid


def _place(ex, ez, p: Pose):
    """Egocentric (x right-ish, z) -> world with pose ``p`` (yaw about +Y, as the camera rotations)."""
    c, s = math.cos(p.heading), math.sin(p.heading)
    return p.x + c * ex + s * ez, p.z - s * ex + c * ez


def test_icp_recovers_a_known_pose_error():
    grid = MapGrid(0.0, 0.0, 0.05, (100, 100))
    occ = np.zeros((100, 100), np.float32)
    occ[20, 20:80] = occ[20:80, 20] = 1.0  # two walls meeting in a corner
    occ[50:60, 60] = occ[70, 40:50] = 1.0  # and two short ones
    x, z = grid.cell_to_world(*np.nonzero(occ))
    true = Pose(2.5, 2.5, 0.3)
    c, s = math.cos(true.heading), math.sin(true.heading)
    ex, ez = c * (x - true.x) - s * (z - true.z), s * (x - true.x) + c * (z - true.z)
    estimate = Pose(2.55, 2.47, 0.3 + math.radians(2.0))  # 5.8 cm and 2 degrees off
    points = np.stack(_place(ex, ez, estimate), axis=1)
    out = ScanMatcher().correct(estimate, points, occ, grid, (0, 100, 0, 100))
    assert math.hypot(out.x - true.x, out.z - true.z) < 1e-3 and abs(out.heading - true.heading) < 1e-3
    # 0.5 m off: beyond the fine gate (refused without recovery), pulled back by the coarse recovery ...
    far = Pose(3.0, 2.5, 0.3)
    far_points = np.stack(_place(ex, ez, far), axis=1)
    assert ScanMatcher(recover=()).correct(far, far_points, occ, grid, (0, 100, 0, 100)) == far
    back = ScanMatcher().correct(far, far_points, occ, grid, (0, 100, 0, 100))
    assert math.hypot(back.x - true.x, back.z - true.z) < 0.05
    # ... while an implausible correction (1.5 m, beyond every recovery distance) is refused: the estimate is kept
    lost = Pose(4.0, 2.5, 0.3)
    assert ScanMatcher().correct(lost, np.stack(_place(ex, ez, lost), axis=1), occ, grid, (0, 100, 0, 100)) == lost


def test_icp_equals_open3d_registration_icp():
    """The planar ICP is open3d's point-to-point ICP (which it replaced) on the points lifted to 3-D."""
    o3d = pytest.importorskip("open3d")
    reg = o3d.pipelines.registration
    grid = MapGrid(0.0, 0.0, 0.05, (120, 120))
    occ = np.zeros((120, 120), np.float32)
    occ[10, 10:110] = occ[10:110, 10] = occ[10:110, 109] = 1.0  # a room's three walls
    occ[60:75, 40:52] = 1.0  # and a table
    rng = np.random.default_rng(3)
    x, z = grid.cell_to_world(*np.nonzero(occ))
    wall = np.stack([x, z], axis=1)[rng.choice(len(x), 400)] + rng.normal(0, 0.01, (400, 2))
    points = np.stack(_place(*(wall - (3.0, 3.0)).T, Pose(3.04, 2.97, math.radians(1.5))), axis=1)
    matcher = ScanMatcher()
    target = SurfaceCells(occ, grid, (0, 120, 0, 120), matcher.max_correspondence)
    rot, shift, before, after = matcher.align(points, target)

    def lift(p):
        pts = np.zeros((2 * len(p), 3))
        pts[:len(p), 0], pts[:len(p), 2] = p[:, 0], p[:, 1]
        pts[len(p):, 0], pts[len(p):, 2], pts[len(p):, 1] = p[:, 0], p[:, 1], 1.0
        return o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))

    src, dst = lift(points), lift(target.points)
    ref = reg.registration_icp(src, dst, matcher.max_correspondence, np.eye(4),
                               reg.TransformationEstimationPointToPoint(),
                               reg.ICPConvergenceCriteria(max_iteration=matcher.iterations))
    t = np.asarray(ref.transformation)
    assert np.allclose(rot, t[np.ix_([0, 2], [0, 2])], atol=1e-9) and np.allclose(shift, t[[0, 2], 3], atol=1e-9)
    assert after == pytest.approx((ref.fitness, ref.inlier_rmse), abs=1e-9)
    ident = reg.evaluate_registration(src, dst, matcher.max_correspondence, np.eye(4))
    assert before == pytest.approx((ident.fitness, ident.inlier_rmse), abs=1e-9)
    assert after[0] > before[0]  # the fixture's 5 cm / 1.5 degree error is one ICP can see


def test_subsample_keeps_evenly_spaced_points_in_order():
    pts = np.arange(20.0).reshape(10, 2)
    assert np.array_equal(subsample(pts, 20), pts)
    assert np.array_equal(subsample(pts, 4), pts[[0, 3, 6, 9]])


@pytest.mark.slow
def test_correction_keeps_drift_bounded_on_a_long_episode():
    gt = rooms_som((240, 240), rooms=(3, 3), room_size=3.5, seed=2)
    world = world_from_soms(gt, outdated_variant(gt, seed=1))
    drift = {}
    for mode in ("none", "icp"):
        _, traj = run_episode(world, Pose(-3.5, -3.5, 0.5), "frontier", "noisy", 1000, seed=0, correction=mode)
        drift[mode] = np.hypot(*(traj["true_pose"][:, :2] - traj["estimated_pose"][:, :2]).T)
    # measured: uncorrected max 4.19 m (final 1.12 m); corrected max 0.38 m, median ~2 cm
    assert drift["none"].max() > 2.0
    assert drift["icp"].max() < 0.5 and np.median(drift["icp"]) < 0.05


def test_icp_measures_are_numpys_means_to_the_bit():
    """ICP's fitness, RMSE, rigid fit and pair comparison skip numpy's per-call conversions (issue 17):
    they must give exactly what ``mean`` and ``array_equal`` give, or the corrected poses would move."""
    from somgen.agent.correction import _fit, _same, rigid_fit

    rng = np.random.default_rng(3)
    for n in (1, 7, 500, 4097):
        matched = rng.random(n) < 0.7
        sq = rng.random(int(matched.sum())) * 0.01
        assert _fit(matched, sq) == (float(matched.mean()), float(np.sqrt(sq.mean())) if len(sq) else 0.0)
        src = rng.normal(size=(n, 2)) * 3.0
        dst = src @ np.array([[0.99, 0.05], [-0.05, 0.99]]) + rng.normal(size=(n, 2)) * 0.01
        ps, qs = src.mean(axis=0), dst.mean(axis=0)
        p, q = src - ps, dst - qs
        yaw = np.arctan2((q[:, 0] * p[:, 1] - q[:, 1] * p[:, 0]).sum(), (q * p).sum())
        rot = np.array([[np.cos(yaw), np.sin(yaw)], [-np.sin(yaw), np.cos(yaw)]])
        r, t = rigid_fit(src, dst)
        assert np.array_equal(r, rot) and np.array_equal(t, qs - rot @ ps)
    a = rng.random((5, 2))
    for b in (a.copy(), a[:4], a + 1e-17, np.where(np.eye(5, 2, dtype=bool), a + 1.0, a)):
        assert _same(a, b) == np.array_equal(a, b)
    assert _fit(np.zeros(4, bool), np.zeros(0)) == (0.0, 0.0)
