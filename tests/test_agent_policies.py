"""Baseline policies: determinism, the oracle map, frontier vs random coverage, the prior's targets."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from somgen.agent.gridworld import outdated_variant, rooms_som
from somgen.agent.run import run_episode, world_from_soms
from somgen.agent.sim import Pose


@pytest.fixture(scope="module")
def house():
    gt = rooms_som((200, 200), rooms=(3, 3), room_size=3.0, furniture=3, seed=1)
    m0 = outdated_variant(gt, seed=2, changes=4)
    return gt, m0, world_from_soms(gt, m0)


START = Pose(-3.5, -3.5, 0.5)  # in the north-west room


def seen_fraction(gt, seen):
    return float((seen & gt.explorable).sum() / gt.explorable.sum())


@pytest.mark.parametrize("policy", ["random", "frontier", "prior", "frontier+prior"])
def test_policies_are_deterministic_per_seed(house, policy):
    _, _, world = house
    a = run_episode(world, START, policy, "noisy", 120, seed=3)
    b = run_episode(world, START, policy, "noisy", 120, seed=3)
    c = run_episode(world, START, policy, "noisy", 120, seed=4)
    for key in ("true_pose", "estimated_pose", "actions"):
        np.testing.assert_array_equal(a[1][key], b[1][key])
    np.testing.assert_array_equal(a[0]["occupancy"], b[0]["occupancy"])
    assert not np.array_equal(a[1]["true_pose"], c[1]["true_pose"])  # the noise differs with the seed


def test_oracle_map_equals_the_truth_on_seen_cells_and_m0_elsewhere(house):
    gt, m0, world = house
    pred, traj = run_episode(world, START, "frontier+prior", "oracle", 400, seed=0)
    seen, occ = pred["seen"], pred["occupancy"] > 0.5
    assert seen_fraction(gt, seen) > 0.4
    np.testing.assert_array_equal(occ[seen], gt.obstacles()[seen])
    np.testing.assert_array_equal(pred["occupancy"][~seen], m0.occupancy()[~seen])
    np.testing.assert_array_equal(traj["true_pose"], traj["estimated_pose"])
    # snapshots: every 50 steps, seen only grows, the last one is the final map
    assert pred["steps"].tolist() == list(range(0, 401, 50))
    assert (pred["seen_steps"][1:] >= pred["seen_steps"][:-1]).all()
    np.testing.assert_array_equal(pred["seen_steps"][-1], seen)
    np.testing.assert_array_equal(pred["occupancy_steps"][-1], occ)
    # changed cells the agent saw are now right: the map found some of the differences
    diff = gt.obstacles() != m0.obstacles()
    assert (diff & seen).sum() > 0 and (occ[diff & seen] == gt.obstacles()[diff & seen]).all()


def test_noisy_pose_maps_with_the_drifting_estimate(house):
    gt, _, world = house
    pred, traj = run_episode(world, START, "frontier", "noisy", 300, seed=0)
    drift = np.hypot(*(traj["true_pose"][:, :2] - traj["estimated_pose"][:, :2]).T)
    assert drift[-1] > 0.05 and drift[0] == 0.0
    wrong = (pred["occupancy"] > 0.5)[pred["seen"]] != gt.obstacles()[pred["seen"]]
    assert wrong.sum() > 0  # a map built with a drifting pose disagrees with the truth somewhere


@pytest.mark.slow
def test_frontier_sees_more_than_random(house):
    gt, _, world = house
    for start in (START, Pose(0.5, 0.5, 2.0)):
        f, _ = run_episode(world, start, "frontier", "oracle", 500, seed=0)
        r, _ = run_episode(world, start, "random", "oracle", 500, seed=0)
        assert seen_fraction(gt, f["seen"]) > seen_fraction(gt, r["seen"]) + 0.1


def test_prior_goes_to_changeable_objects_of_the_outdated_map_first(house):
    """The prior policy's first goals sit next to the outdated map's furniture; frontier's do not need to."""
    gt, m0, world = house
    pred, traj = run_episode(world, START, "prior", "oracle", 150, seed=0)
    weight = world.prior_weight > 0
    seen_objects = (weight & pred["seen"]).sum()
    fpred, _ = run_episode(world, START, "frontier", "oracle", 150, seed=0)
    assert seen_objects > (weight & fpred["seen"]).sum()


def test_random_walk_turns_on_collision(house):
    _, _, world = house
    _, traj = run_episode(world, START, "random", "oracle", 400, seed=1)
    hits = np.flatnonzero(traj["collisions"][:-1])
    assert hits.size > 0
    acts = traj["actions"]
    for h in hits[hits < len(acts) - 4]:
        assert acts[h + 1] != 0 and (acts[h + 1:h + 4] == acts[h + 1]).all()  # 3+ turns the same way after a bump
    assert (acts == 0).mean() > 0.3


def test_a_start_too_close_to_a_wall_moves_to_the_nearest_free_place(house):
    gt, _, world = house
    from somgen.agent.sim import Simulator

    sim = Simulator(world.obstacles, world.explorable, gt.grid, navigable=world.navigable)
    rows, cols = np.nonzero(world.obstacles & ~np.roll(world.obstacles, 3, axis=1))
    # a free cell centre right beside a wall, within the agent radius of it
    x, z = gt.grid.cell_to_world(rows[len(rows) // 2], cols[len(cols) // 2] - 1)
    assert not sim.is_free(x, z)
    _, traj = run_episode(world, Pose(float(x), float(z), 0.0), "frontier", "oracle", 5, seed=0)
    sx, sz = traj["true_pose"][0, :2]
    assert sim.is_free(sx, sz) and np.hypot(sx - x, sz - z) < 0.2


def test_a_som_with_no_explorable_cell_is_a_one_line_error(house):
    from dataclasses import replace

    from somgen import SomgenError

    gt, m0, _ = house
    data = gt.data.copy()
    data[..., gt.num_classes] = 0
    empty = replace(gt, data=data)
    with pytest.raises(SomgenError, match="no explorable cell"):
        world_from_soms(empty, replace(m0, data=data))


def test_prior_visits_an_unobservable_object_once(house):
    """An object of the outdated map whose outline can never be seen (here: behind the outer wall) is a
    target until the agent has been there once, not for ever (without the rule: 28 % of 600 steps near it)."""
    gt, _, world = house
    explorable = world.explorable | world.explorable0
    top = int(np.flatnonzero(explorable.any(axis=1))[0])
    mid = int(np.flatnonzero(explorable.any(axis=0)).mean())
    weight = world.prior_weight.copy()
    block = (slice(top - 6, top - 2), slice(mid - 10, mid + 10))
    assert not explorable[block].any()
    weight[block] = 1.0
    x, z = gt.grid.cell_to_world(top - 4, mid)
    _, traj = run_episode(replace(world, prior_weight=weight), START, "prior", "oracle", 600, seed=0)
    pose = traj["true_pose"]
    assert np.mean(np.hypot(pose[:, 0] - x, pose[:, 1] - z) < 1.6) < 0.1
