"""The agent's simulator, localisation, sensor, mapper and planner on maps whose truth is known."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import ndimage

from somgen import MapGrid
from somgen.agent.mapper import Mapper, expand_snapshots
from somgen.agent.planner import Planner, aligned_roi
from somgen.agent.pose import ActuationNoise, Localiser
from somgen.agent.sensor import LOW, OBSTACLE, RangeSensor, sensing_codes
from somgen.agent.sim import FORWARD, LEFT, RIGHT, Pose, Simulator, heading_from_quaternion

RES = 0.05


def room(shape=(80, 80), wall_rows=(), wall_cols=()):
    """An empty walled room (1-cell walls at the border), explorable inside; extra wall rows/cols."""
    obst = np.zeros(shape, bool)
    obst[0, :] = obst[-1, :] = obst[:, 0] = obst[:, -1] = True
    for r in wall_rows:
        obst[r, :] = True
    for c in wall_cols:
        obst[:, c] = True
    return obst, np.ones(shape, bool), MapGrid(0.0, 0.0, RES, shape)


# ---------------------------------------------------------------------- simulator
def test_heading_convention_forward_and_turns():
    obst, expl, grid = room((200, 200))
    sim = Simulator(obst, expl, grid)
    p, hit = sim.move(Pose(5.0, 5.0, 0.0), FORWARD)
    assert not hit and p.x == pytest.approx(5.0) and p.z == pytest.approx(4.75)  # heading 0 looks along -Z
    p, _ = sim.move(Pose(5.0, 5.0, math.pi / 2), FORWARD)
    assert p.x == pytest.approx(4.75) and p.z == pytest.approx(5.0)  # a left yaw of 90 deg looks along -X
    p, _ = sim.move(Pose(5.0, 5.0, 0.0), LEFT)
    assert p.heading == pytest.approx(math.radians(10))
    p, _ = sim.move(Pose(5.0, 5.0, 0.0), RIGHT)
    assert p.heading == pytest.approx(math.radians(-10))
    t = 0.7
    assert heading_from_quaternion([0, math.sin(t / 2), 0, math.cos(t / 2)]) == pytest.approx(t)


def test_blocked_step_does_not_move():
    obst, expl, grid = room((80, 80))
    sim = Simulator(obst, expl, grid)
    # wall row 0 spans z in [0, 0.05]; the agent (radius 0.1) at z = 0.3 facing -Z would end at z = 0.05
    start = Pose(2.0, 0.3, 0.0)
    p, hit = sim.move(start, FORWARD)
    assert hit and p.as_tuple() == start.as_tuple()
    p, hit = sim.move(Pose(2.0, 0.45, 0.0), FORWARD)
    assert not hit and p.z == pytest.approx(0.2)


def test_whole_swept_segment_is_checked():
    """A thin wall between the two ends of a step blocks it, even though both ends are free."""
    obst, expl, grid = room((80, 80), wall_rows=(40,))  # wall cells z in [2.0, 2.05]
    sim = Simulator(obst, expl, grid, radius=0.0)
    start = Pose(1.0, 2.15, 0.0)  # ends at z = 1.90: both ends free, the wall in between
    assert sim.is_free(1.0, 2.15) and sim.is_free(1.0, 1.90)
    p, hit = sim.move(start, FORWARD)
    assert hit and p.z == pytest.approx(2.15)


def test_unobserved_holes_block_unless_navigable():
    """A hole no capture saw inside the floor: a stairwell (not navigable) blocks the agent, an unseen
    patch of navigable floor does not; without the navigable mask both are passable."""
    obst, expl, grid = room((80, 80))
    expl[20:30, 20:30] = False  # a stairwell: not explorable, not navigable
    expl[50:60, 50:60] = False  # an unseen patch of floor that is navigable
    navigable = expl & ~obst
    navigable[50:60, 50:60] = True
    sim = Simulator(obst, expl, grid, navigable=navigable)
    stairwell, patch = grid.cell_to_world(25, 25), grid.cell_to_world(55, 55)
    assert not sim.is_free(*stairwell) and sim.is_free(*patch)
    assert not sim.is_free(*grid.cell_to_world(25, 31))  # within the radius of the stairwell's edge
    loose = Simulator(obst, expl, grid)
    assert loose.is_free(*stairwell) and loose.is_free(*patch)


def test_random_walk_never_enters_an_obstacle():
    from somgen.agent.gridworld import rooms_som

    som = rooms_som((120, 120), rooms=(2, 2), room_size=2.5, furniture=3, seed=3)
    obst, grid = som.obstacles(), som.grid
    sim = Simulator(obst, som.explorable, grid)
    rng = np.random.default_rng(0)
    loc = Localiser(sim, Pose(-1.0, -1.0, 0.3), "noisy", rng)
    poses, hits = [], 0
    for _ in range(3000):
        a = FORWARD if rng.random() < 0.7 else int(rng.integers(1, 3))
        hits += loc.step(a)
        poses.append(loc.true.as_tuple())
    poses = np.array(poses)
    # independent check: distance (in cells) from every pose to the nearest obstacle cell centre
    dist = ndimage.distance_transform_edt(~obst)
    r, c = grid.world_to_cell(poses[:, 0], poses[:, 1])
    assert (dist[r, c] > 0.1 / RES).all()
    assert hits > 50  # the walk did bump into things
    assert np.ptp(poses[:, 0]) > 2.0 and np.ptp(poses[:, 1]) > 2.0  # and went through doors


# ---------------------------------------------------------------------- localisation
def open_sim():
    shape = (500, 500)
    return Simulator(np.zeros(shape, bool), np.ones(shape, bool), MapGrid(0.0, 0.0, RES, shape))


def test_oracle_estimate_is_the_truth():
    sim = open_sim()
    loc = Localiser(sim, Pose(12.0, 12.0, 0.0), "oracle")
    for a in [FORWARD, LEFT, FORWARD, RIGHT, RIGHT, FORWARD] * 5:
        loc.step(a)
        assert loc.estimate.as_tuple() == loc.true.as_tuple()
    assert loc.true.as_tuple() != (12.0, 12.0, 0.0)


def _drift(noise: ActuationNoise, actions: list[int], runs: int) -> np.ndarray:
    """(runs, 3) final (along-track, lateral, heading) error of the estimate w.r.t. the truth."""
    sim = open_sim()
    out = np.zeros((runs, 3))
    for k in range(runs):
        loc = Localiser(sim, Pose(12.5, 22.0, 0.0), "noisy", np.random.default_rng(k), noise)
        for a in actions:
            loc.step(a)
        e, t = loc.estimate, loc.true
        # heading 0 moves along -Z: along-track error is -dz, lateral (to the right, +X) is dx
        out[k] = (-(t.z - e.z), t.x - e.x, math.remainder(t.heading - e.heading, 2 * math.pi))
    return out


def test_noisy_turns_drift_with_documented_variance():
    noise = ActuationNoise()
    n = 36
    drift = _drift(noise, [LEFT] * n, runs=400)
    expected = math.radians(noise.turn_sigma_deg) * math.sqrt(n)
    assert drift[:, 2].std() == pytest.approx(expected, rel=0.12)
    assert abs(drift[:, 2].mean()) < 3 * expected / math.sqrt(400)
    assert np.abs(drift[:, :2]).max() == 0.0  # turning in place does not move the agent


def test_noisy_forward_steps_drift_with_documented_variance():
    n = 40
    noise = ActuationNoise(forward_sigma=0.02, lateral_sigma=0.01, forward_turn_sigma_deg=0.0)
    drift = _drift(noise, [FORWARD] * n, runs=300)
    assert drift[:, 0].std() == pytest.approx(0.02 * math.sqrt(n), rel=0.12)
    assert drift[:, 1].std() == pytest.approx(0.01 * math.sqrt(n), rel=0.12)
    default = ActuationNoise()
    heading = _drift(default, [FORWARD] * n, runs=250)[:, 2]
    assert heading.std() == pytest.approx(math.radians(default.forward_turn_sigma_deg) * math.sqrt(n), rel=0.12)


def test_noisy_pose_is_deterministic_per_stream():
    sim = open_sim()
    finals = []
    for seed in (5, 5, 6):
        loc = Localiser(sim, Pose(12.0, 12.0, 0.0), "noisy", np.random.default_rng(seed))
        for a in [FORWARD, LEFT] * 10:
            loc.step(a)
        finals.append(loc.true.as_tuple())
    assert finals[0] == finals[1] != finals[2]


# ---------------------------------------------------------------------- sensor
def test_sensor_sees_nothing_through_walls():
    obst, expl, grid = room((120, 120), wall_cols=(60,))  # wall cells x in [3.0, 3.05]
    codes = sensing_codes(obst, expl)
    sensor = RangeSensor(RES, 2.5)
    mapper = Mapper(np.zeros(obst.shape, np.float32))
    for heading in np.radians(np.arange(0, 360, 10)):
        for x in (1.5, 2.2, 2.85):
            pose = Pose(x, 3.0, float(heading))
            mapper.update(*sensor.project(sensor.cast(codes, grid, pose), grid, pose))
    assert not mapper.seen[:, 61:].any()  # beyond the wall: never seen
    assert mapper.seen[1:-1, 60].sum() > 40 and (mapper.occupancy[mapper.seen[:, 60], 60] == 1).all()
    assert mapper.seen[:, 1:60].mean() > 0.5


def test_sensor_field_of_view_range_and_free_cells():
    obst, expl, grid = room((120, 120))
    codes = sensing_codes(obst, expl)
    sensor = RangeSensor(RES, 1.0)
    pose = Pose(3.0, 3.0, 0.0)  # looking along -Z (towards smaller rows)
    (fr, fc), (orr, oc) = sensor.project(sensor.cast(codes, grid, pose), grid, pose)
    assert orr.size == 0  # no obstacle within 1 m
    x, z = grid.cell_to_world(fr, fc)
    d = np.hypot(x - 3.0, z - 3.0)
    assert d.max() <= 1.0 + RES
    behind = z > 3.0 + RES
    assert not behind.any()
    bearing = np.degrees(np.arctan2(-(x - 3.0), -(z - 3.0)))[d > 0.2]
    assert np.abs(bearing).max() <= 45.0 + 3.0 and np.abs(bearing).max() > 40.0


def test_sensor_sees_over_low_obstacles_but_not_behind_them():
    obst, expl, grid = room((120, 120))
    low = np.zeros(obst.shape, bool)
    obst[40:50, 50:70] = low[40:50, 50:70] = True  # a sofa: rows 40-49 (z in [2.0, 2.5])
    codes = sensing_codes(obst, expl, low)
    assert (codes[40:50, 50:70] == LOW).all() and codes[0, 0] == OBSTACLE
    sensor = RangeSensor(RES, 2.5)
    pose = Pose(3.0, 3.2, 0.0)  # south of the sofa, looking north (-Z) across it
    (fr, fc), (orr, oc) = sensor.project(sensor.cast(codes, grid, pose), grid, pose)
    seen_occ = np.zeros(obst.shape, bool)
    seen_occ[orr, oc] = True
    assert seen_occ[40:50, 58:62].all()  # its whole depth under the rays straight ahead
    seen_free = np.zeros(obst.shape, bool)
    seen_free[fr, fc] = True
    assert not seen_free[30:40, 57:63].any()  # the floor just behind it stays hidden
    assert not seen_free[obst].any()


# ---------------------------------------------------------------------- mapper
def test_mapper_overwrites_the_outdated_map_and_keeps_the_rest():
    initial = np.full((50, 60), 0.3, np.float32)
    initial[10:20, 10:20] = 0.9
    m = Mapper(initial)
    m.update((np.array([12, 13]), np.array([12, 13])), (np.array([30]), np.array([40])))
    assert m.occupancy[12, 12] == 0 and m.occupancy[30, 40] == 1 and m.occupancy[11, 11] == pytest.approx(0.9)
    assert m.seen.sum() == 3 and m.seen[12, 12] and m.seen[30, 40]
    s0 = m.snapshot(0)
    m.update((np.array([45]), np.array([5])), (np.array([], int), np.array([], int)))
    s1 = m.snapshot(50)
    steps, occ, seen = expand_snapshots([s0, s1], initial)
    assert steps.tolist() == [0, 50]
    assert (occ[1] == (m.occupancy > 0.5)).all() and (seen[1] == m.seen).all()
    assert seen[0].sum() == 3 and not seen[0][45, 5] and occ[0][15, 15] and not occ[0][12, 12]


def test_mapper_window_update_writes_what_the_index_update_writes():
    """``update_window`` (masks over a box, the depth vote's form) = ``update`` with the same cells as indices:
    observed cells free, occupied ones occupied, the rest of the map and of the box untouched."""
    initial = np.full((40, 50), 0.7, np.float32)
    initial[5:8, 5:8] = 0.2
    observed = np.zeros((6, 8), bool)
    observed[1:5, 2:7] = True
    occupied = np.zeros((6, 8), bool)
    occupied[2, 3:5] = True
    a, b = Mapper(initial), Mapper(initial)
    a.update_window((10, 16, 20, 28), observed, occupied)
    fr, fc = np.nonzero(observed & ~occupied)
    orow, ocol = np.nonzero(occupied)
    b.update((fr + 10, fc + 20), (orow + 10, ocol + 20), box=(10, 16, 20, 28))
    assert np.array_equal(a.occupancy, b.occupancy) and np.array_equal(a.seen, b.seen) and a.box == b.box
    assert a.occupancy[12, 23] == 1.0 and a.occupancy[11, 22] == 0.0 and a.occupancy[10, 20] == pytest.approx(0.7)
    assert a.seen.sum() == 20 and a.box == (10, 16, 20, 28)


# ---------------------------------------------------------------------- planner
def test_planner_goes_through_the_door_and_never_through_walls():
    obst, expl, grid = room((120, 120), wall_cols=(60,))
    obst[50:70, 60] = False  # a 1 m door at rows 50-69
    roi = aligned_roi(expl, 0, 4)
    planner = Planner(grid, roi, 4, 0.1)
    cum = planner.plan_from(1.0, 1.0, obst, expl)
    goal = planner.coarse_cell(5.0, 1.0)
    path = planner.path_to(goal)
    assert len(path) > 2 and np.isfinite(cum[goal])
    r, c = grid.world_to_cell(path[:, 0], path[:, 1])
    dist = ndimage.distance_transform_edt(~obst)
    assert (dist[r, c] > 0.1 / RES).all()
    crossing = np.flatnonzero(np.diff(np.sign(path[:, 0] - 3.0)) != 0)
    assert crossing.size and (np.abs(path[crossing, 1] - 3.0) < 0.5).all()  # crosses at the door (z 2.5-3.5)
    # a path length close to the straight-line detour through the door
    assert cum[goal] == pytest.approx(math.hypot(2.0, 2.0) * 2, rel=0.25)
    obst[50:70, 60] = True
    cum = planner.plan_from(1.0, 1.0, obst, expl)
    assert not np.isfinite(cum[goal]) and len(planner.path_to(goal)) == 0


def test_aligned_roi_is_a_multiple_of_the_factor():
    mask = np.zeros((101, 97), bool)
    mask[10:33, 20:21] = True
    r0, r1, c0, c1 = aligned_roi(mask, 3, 4, extra=(50, 90))
    assert (r1 - r0) % 4 == 0 and (c1 - c0) % 4 == 0
    assert r0 <= 7 and r1 >= 53 and c0 <= 17 and c1 >= 93 and c1 <= 97


def test_gridworld_variant_changes_objects_and_records_its_diff():
    from somgen.agent.gridworld import outdated_variant, rooms_som

    gt = rooms_som((150, 150), rooms=(2, 2), room_size=3.0, seed=2)
    v = outdated_variant(gt, seed=0, changes=4)
    diff = gt.obstacles().astype(np.int8) - v.obstacles().astype(np.int8)
    np.testing.assert_array_equal(v.variant.diff, diff)
    assert (diff == 1).sum() > 0 and (diff == -1).sum() > 0  # removed and moved objects
    assert [op["action"] for op in v.variant.ops] == ["removed", "moved", "removed", "moved"]
    np.testing.assert_array_equal(v.explorable, gt.explorable)
    wall = gt.preset.index("wall")
    np.testing.assert_array_equal(v.data[..., wall], gt.data[..., wall])  # structure never changes
    # the rooms are connected through their doors (only slivers between furniture and walls are cut off)
    labels, _ = ndimage.label(gt.navigable)
    assert np.bincount(labels.ravel())[1:].max() > 0.99 * gt.navigable.sum()


def test_unseen_holes_inside_the_floor_are_walkable_and_transparent_but_the_outside_is_not():
    from somgen.agent.sim import outside

    shape = (120, 120)
    obst = np.zeros(shape, bool)
    expl = np.zeros(shape, bool)
    expl[10:110, 10:110] = True
    expl[50:60, 40:80] = False  # a hole no capture saw, in the middle of the floor
    grid = MapGrid(0.0, 0.0, RES, shape)
    out = outside(expl)
    assert out[0, 0] and out[5, 60] and not out[55, 60] and not out[expl].any()
    sim = Simulator(obst, expl, grid)
    p, hit = sim.move(Pose(3.0, 3.2, 0.0), FORWARD)  # across the hole (z 2.5-3.0)
    assert not hit
    for _ in range(3):
        p, hit = sim.move(p, FORWARD)
    assert not hit and p.z == pytest.approx(2.2)
    p, hit = sim.move(Pose(3.0, 0.62, 0.0), FORWARD)  # into the outside (z < 0.5)
    assert hit
    # the sensor looks across the hole without observing it
    codes = sensing_codes(obst, expl)
    sensor = RangeSensor(RES, 2.5)
    pose = Pose(3.0, 3.2, 0.0)
    (fr, fc), _ = sensor.project(sensor.cast(codes, grid, pose), grid, pose)
    seen = np.zeros(shape, bool)
    seen[fr, fc] = True
    assert not seen[50:60, 40:80].any() and seen[40:50, 55:65].any()
    assert not seen[~expl].any()


def test_planner_squeezes_through_a_gap_only_the_margin_closes():
    obst, expl, grid = room((80, 80), wall_cols=(40,))
    obst[36:44, 40] = False  # a 0.4 m gap: closed with radius + margin, open with the radius alone
    planner = Planner(grid, aligned_roi(expl, 0, 4), 4, 0.1)
    cum = planner.plan_from(1.0, 2.0, obst, expl)
    goal = planner.coarse_cell(3.0, 2.0)
    gap = planner.coarse_cell(2.02, 2.0)
    assert not planner.traversable[gap] and np.isfinite(cum[goal])
    obst[38:42, 40] = True  # 0.2 m: no way through
    assert not np.isfinite(planner.plan_from(1.0, 2.0, obst, expl)[goal])
