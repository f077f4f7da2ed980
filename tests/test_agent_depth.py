"""The depth camera: analytic depths in a box room, its noise models, and a depth-mapping agent's map
of the synthetic house measured against the house's SOM."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from boxscenes import boxes_mesh, room_boxes
from somgen.agent.depth import DepthSensor, DepthSettings, scene_mesh_path
from somgen.agent.sim import Pose
from somgen.capture.raycast import SceneCaster
from somgen.capture.views import CaptureSettings
from somgen.errors import SomgenError
from somgen.evaluation.predictions import read_prediction


@pytest.fixture(scope="module")
def room():
    """A 6 m x 5 m room, floor at y = 0, ceiling at 2.6 m, seen from its centre at 1.25 m."""
    return SceneCaster(boxes_mesh(room_boxes()))


def analytic_depth(camera, front: float, side: float) -> np.ndarray:
    """z-depth of every pixel (column-major) looking straight at a wall ``front`` away, with side walls
    ``side`` to the left and right: the nearest of the front wall, a side wall, the floor 1.25 m below
    and the ceiling 1.35 m above (a ray ``(a, -b, -1)`` reaches a plane at distance D across it at D / |component|)."""
    dirs = camera.directions()
    lateral, down = np.abs(dirs[:, 0]), -dirs[:, 1]
    with np.errstate(divide="ignore"):
        floor = np.where(down > 0, 1.25 / down, np.inf)
        ceiling = np.where(down < 0, 1.35 / -down, np.inf)
        sides = side / lateral
    return np.minimum.reduce([floor, ceiling, sides, np.full(len(dirs), front)])


@pytest.mark.parametrize("heading, front, side", [(0.0, 2.5, 3.0), (math.pi / 2, 3.0, 2.5), (math.pi, 2.5, 3.0),
                                                  (-math.pi / 2, 3.0, 2.5)])
def test_depth_in_a_box_room_equals_the_analytic_distances(room, heading, front, side):
    sensor = DepthSensor(room, 0.0, DepthSettings())
    depth, classes = sensor.render(Pose(3.0, 2.5, heading), semantics=True)
    expected = analytic_depth(sensor.camera, front, side)
    np.testing.assert_allclose(depth, expected, rtol=1e-5, atol=1e-5)
    assert depth.shape == (128 * 128,) and np.isfinite(depth).all()
    assert set(np.unique(classes)) == {1, 2, 17}  # wall, floor, ceiling (mp3d ids)


@pytest.mark.parametrize("noise, sigma, power", [("gaussian", 0.02, 1), ("kinect", 0.0075, 2)])
def test_depth_noise_models_have_the_documented_spread(room, noise, sigma, power):
    exact = DepthSensor(room, 0.0, DepthSettings()).render(Pose(3.0, 2.5, 0.0))[0]
    noisy = DepthSensor(room, 0.0, DepthSettings(noise=noise), np.random.default_rng(0)).render(Pose(3.0, 2.5, 0.0))[0]
    z = (noisy - exact) / (sigma * exact.astype(np.float64) ** power)
    assert abs(z.mean()) < 0.05 and z.std() == pytest.approx(1.0, abs=0.05)


def test_projection_marks_the_wall_occupied_and_the_floor_before_it_free(room):
    from somgen.grid import MapGrid

    grid = MapGrid(0.0, 0.0, 0.05, (100, 120))  # x 0..6, z 0..5
    sensor = DepthSensor(room, 0.0, DepthSettings(map_range=3.0))
    pose = Pose(3.0, 2.5, 0.0)  # looking at the wall z = 0, 2.5 m away
    (r0, _, c0, _), seen, occupied = sensor.cells(sensor.observe(pose), grid, pose)
    fr, fc = np.nonzero(seen & ~occupied) + np.array([[r0], [c0]])
    orow, ocol = np.nonzero(occupied) + np.array([[r0], [c0]])
    assert set(orow.tolist()) == {0}  # the wall's face is in row 0 (z in [0, 0.05))
    # free: the rows where the image's floor pixels land, z = 2.5 - 1.25 / b for pixel rows b > 0.5 (nearer
    # than 1.26 m the floor is below the view; row 1 falls between two pixel rows)
    b = (np.arange(64, 128) + 0.5 - 64) / 64
    rows = np.floor((2.5 - 1.25 / b[b > 0.5]) / 0.05).astype(int)
    assert set(fr.tolist()) == set(rows.tolist()) - {0} and min(rows) == 0 and 1 not in rows and max(rows) == 24
    np.testing.assert_array_equal(np.intersect1d(fr * 120 + fc, orow * 120 + ocol), [])


def test_a_missing_mesh_is_one_line(tmp_path):
    with pytest.raises(SomgenError, match="no scene mesh for scene_id 'a/b.glb' under `scene_root`"):
        scene_mesh_path("a/b.glb", tmp_path / "soms/x/floor_0/som.h5", tmp_path)
    with pytest.raises(SomgenError, match=r"build_report.json is missing\); pass `scene_root`"):
        scene_mesh_path("a/b.glb", tmp_path / "soms/x/floor_0/som.h5")


@pytest.mark.slow
def test_depth_agent_maps_the_synthetic_house_with_measured_error(tmp_path):
    import somgen
    from somgen.agent.run import run_agent
    from somgen.episodes.io import read_episodes, resolve_data_root
    from somgen.episodes.make import make_episodes

    house = somgen.synth_house(seed=0, out=tmp_path / "scenes" / "synth_0" / "synth_0.glb")
    soms = tmp_path / "soms"
    somgen.build_som(house.path, soms, progress=False)
    som_path = next(soms.glob("*/floor_*/som.h5"))
    somgen.manipulate(som_path, variants=1, seed=0, progress=False)
    ep_file = make_episodes("custom", soms, tmp_path / "ep" / "custom.json.gz", seed=0, progress=False)
    eps = read_episodes(ep_file)
    pred = run_agent(eps[:1], "frontier", tmp_path / "depth", steps=200, sensor="depth",
                     data_root=resolve_data_root(ep_file, eps, None), progress=False)
    gt = somgen.read_som(som_path)
    first = next(pred.glob("*.npz"))
    p = read_prediction(first, gt.shape, first.stem)
    occ, seen = p.occupancy, p.seen
    e = gt.explorable
    walls_and_furniture = gt.obstacles() & e & seen
    mapped = occ & e & seen
    iou = (walls_and_furniture & mapped).sum() / (walls_and_furniture | mapped).sum()
    agree = (occ == gt.obstacles())[seen & e].mean()
    # measured on this house (200 frontier steps): obstacle IoU 0.853, cell agreement 0.976 on seen cells:
    # close to the SOM, not equal to it (a range sensor on the SOM itself would score 1.0)
    assert 0.8 < iou < 0.95 and 0.95 < agree < 0.995, (iou, agree)
    run = json.loads((pred / "run.json").read_text())
    assert run["sensor"] == "depth" and run["depth"]["capture"]["width"] == 128 and run["hfov"] == 90.0
    with np.load(pred / "trajectories" / next(pred.glob("*.npz")).name) as t:
        assert json.loads(str(t["meta"]))["mesh"].endswith("synth_0.glb")


def test_rays_are_the_capture_cameras_rays(room):
    from somgen.capture.camera import view_rays

    sensor = DepthSensor(room, 0.3, DepthSettings(CaptureSettings(width=16, height=12)))
    for pose in (Pose(1.0, 2.0, 0.0), Pose(-3.0, 0.5, 2.1), Pose(0.0, 0.0, -1.2)):
        expected = view_rays(sensor.camera, np.array([[pose.x, 0.3 + 1.25, pose.z]]), np.array([math.degrees(pose.heading)]))
        np.testing.assert_allclose(sensor.rays(pose), expected, atol=1e-6)


def test_a_cast_made_by_the_engine_equals_the_cast_of_the_ray_array(room):
    """Where the engine makes the rays (the packet kernel), :meth:`DepthSensor.cast` reads no ray array and
    gives the depths and triangles of casting :meth:`DepthSensor.rays`, to the bit."""
    sensor = DepthSensor(room, 0.3, DepthSettings(CaptureSettings(width=16, height=12)))
    if not sensor.caster.makes_rays:
        pytest.skip("the engine here casts ray arrays only")
    for pose in (Pose(1.0, 2.0, 0.0), Pose(2.5, 1.5, 2.1), Pose(1.5, 3.0, -1.2), Pose(1.0, 2.0, 0.0)):
        depth, faces = sensor.cast(pose)
        ref_depth, ref_faces = sensor.caster.cast(sensor.rays(pose))
        assert np.isfinite(depth).mean() > 0.5
        np.testing.assert_array_equal(faces, ref_faces)
        np.testing.assert_array_equal(depth, ref_depth)


@pytest.mark.slow
def test_icp_keeps_the_depth_agents_drift_bounded(tmp_path):
    """1000 noisy frontier steps with the depth camera: without the coarse recovery this episode's estimate
    drifted beyond the fine gate and was lost (measured: max 1.35 m, median 0.77 m); with it, max 0.26 m,
    median 2.8 cm."""
    import somgen
    from somgen.agent.depth import depth_sensor
    from somgen.agent.run import _load_world, run_episode

    house = somgen.synth_house(seed=0, out=tmp_path / "scenes" / "synth_0" / "synth_0.glb")
    somgen.build_som(house.path, tmp_path / "soms", progress=False)
    som_path = tmp_path / "soms" / "synth_0" / "floor_0" / "som.h5"
    somgen.manipulate(som_path, variants=1, seed=0, progress=False)
    variant = som_path.parent / "variant_00.h5"
    world = _load_world(str(som_path), str(variant))
    som = somgen.read_som(som_path)
    rows, cols = np.nonzero(som.explorable)
    x, z = som.grid.cell_to_world(rows[len(rows) // 2], cols[len(rows) // 2])
    _, traj = run_episode(world, Pose(float(x), float(z), 0.0), "frontier", "noisy", 1000, seed=0,
                          depth=depth_sensor(house.path, som_path), correction="icp")
    drift = np.hypot(*(traj["true_pose"][:, :2] - traj["estimated_pose"][:, :2]).T)
    assert drift.max() < 0.5 and np.median(drift) < 0.05, (drift.max(), np.median(drift))


@pytest.mark.parametrize("fused", [True, False])
@pytest.mark.parametrize("per_column", [True, False])
def test_the_reused_vote_equals_a_fresh_vote_of_each_image(room, monkeypatch, fused, per_column):
    """cells() reuses one accumulator per window shape and the band constants per camera height, and makes
    the yawed directions and cell steps once per image column (issue 17): every image still gets exactly
    the counts of a fresh build-som vote on its own window, whatever came before it (windows clipped by
    the grid's edge, other shapes, other headings), with the compiled and the numpy vote, per column
    and per pixel."""
    from somgen.capture import vote
    from somgen.capture.camera import RayBatch
    from somgen.grid import MapGrid

    if not fused:
        monkeypatch.setattr(vote.vote_native, "kernel", lambda: None)
    sensor = DepthSensor(room, 0.0, DepthSettings(map_range=3.0))
    assert sensor._run == 128  # a pinhole's columns share their horizontal direction
    if not per_column:
        sensor._run = None
    c = sensor.settings.capture
    wide, tight = MapGrid(-5.0, -5.0, 0.05, (300, 320)), MapGrid(0.0, 0.0, 0.05, (100, 120))
    poses = [Pose(3.0, 2.5, 0.0), Pose(3.1, 2.4, 0.7), Pose(0.4, 0.3, 2.0), Pose(3.0, 2.5, 0.0), Pose(5.5, 4.6, -2.5)]
    marked = 0
    for grid in (wide, tight, wide):
        for pose in poses:
            depth = sensor.observe(pose)
            box, observed, occupied = sensor.cells(depth, grid, pose)
            r0, r1, c0, c1 = box
            fresh = vote.VoteAccumulator(grid.crop(r0, c0, r1 - r0, c1 - c0), 1, 0.0, c.h_max, c.h_obstacle, c.h_min,
                                         3.0, max_views=1, threads=1, fused=None if fused else False)
            fresh.add(RayBatch.from_rays(sensor.rays(pose), len(depth)), depth, sensor._labels, sensor.no_class)
            np.testing.assert_array_equal(observed, fresh.explorable)
            np.testing.assert_array_equal(occupied, (fresh.votes[:, 0] > 0).reshape(observed.shape))
            marked += int(observed.any()) + int(occupied.any())
    assert marked >= 25  # images that saw floor and walls (not a vacuous equality)
    assert (sensor._accumulator((145, 145)).fused is None) == (not fused)  # the path under test was taken
    assert len(sensor._votes) >= 2  # a full window and clipped ones


def test_rays_stay_the_capture_cameras_rays_past_the_kept_headings(room):
    """The per-heading direction columns are kept for HEADINGS_KEPT headings, then the oldest are dropped:
    rays before and after eviction are the capture camera's rays."""
    from somgen.agent.depth import HEADINGS_KEPT
    from somgen.capture.camera import view_rays

    sensor = DepthSensor(room, 0.3, DepthSettings(CaptureSettings(width=8, height=6)))
    headings = [0.1 * k for k in range(HEADINGS_KEPT + 5)]
    for heading in headings + headings[:3]:
        pose = Pose(1.0, 2.0, heading)
        expected = view_rays(sensor.camera, np.array([[1.0, 1.55, 2.0]]), np.array([math.degrees(heading)]))
        np.testing.assert_allclose(sensor.rays(pose), expected, atol=1e-6)
    assert len(sensor._headings) == HEADINGS_KEPT
