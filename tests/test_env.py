"""``somgen.env``: Gymnasium's checker, vector environments, rewards of known steps, no full-map work per step."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from envhelpers import CHAIR, TABLE, one_room, rooms, small_house
from gymnasium.utils.env_checker import check_env

from somgen import SomgenError, read_som
from somgen.env import ENV_ID, REWARDS, SpotTheDifferenceEnv, max_pool, window
from somgen.evaluation.rewards import (
    AnticipationReward,
    anticipated_correct,
    anticipation_reward,
    correct_cells,
)

LEFT = 1


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("envdata")
    return {"rooms": rooms(root), "room": one_room(root), "root": root}


@pytest.mark.parametrize("mode", ["global", "low"])
def test_check_env_passes(data, mode):
    env = SpotTheDifferenceEnv(data["rooms"], action_mode=mode, obs_size=32, max_steps=120)
    check_env(env, skip_render_check=True)
    assert env.observation_space.shape == (8, 32, 32) and env.observation_space.dtype == np.uint8
    assert env.action_space == (gym.spaces.MultiDiscrete([32, 32]) if mode == "global" else gym.spaces.Discrete(3))


def test_registered_id_and_a_vector_env_of_two_processes(data):
    env = gym.make(ENV_ID, episodes=str(data["rooms"]), obs_size=16, max_steps=50)
    assert env.unwrapped.reward_spec == REWARDS["cr+dr"]
    env.close()
    kwargs = {"episodes": str(data["rooms"]), "obs_size": 16, "max_steps": 50}
    vec = gym.vector.AsyncVectorEnv([lambda: gym.make(ENV_ID, **kwargs)] * 2)
    obs, info = vec.reset(seed=[3, 4])
    assert obs.shape == (2, 8, 16, 16) and obs.dtype == np.uint8
    total = np.zeros(2)
    for _ in range(2):
        obs, reward, _, trunc, info = vec.step(np.array([[4, 4], [12, 12]]))
        total += reward
    vec.close()
    assert (total > 0).all()  # walking to a goal in an unexplored house sees new floor
    assert info["t"].tolist() == [50, 50] and trunc.all()  # 2 goals of 25 steps: the budget of 50


def test_reward_of_a_known_turn_equals_the_hand_count(data):
    # a full turn in place in the one-room floor sees the chair that M0 lacks (16 cells) and the floor
    # where M0's table stood (9 cells), and nothing else changes: r_diff sums to 16 + 9
    env = SpotTheDifferenceEnv(data["room"], reward="cr+dr", action_mode="low", obs_size=16)
    _, info = env.reset(seed=0)
    seen0 = int(env.floor.mapper.seen.sum())
    diffs, exps, rewards = [], [], []
    for _ in range(36):
        _obs, r, _, _, info = env.step(LEFT)
        diffs.append(info["r_diff"])
        exps.append(info["r_exp"])
        rewards.append(r)
    assert sum(diffs) == 16 + 9
    assert diffs[0] == 0  # the first turn still faces away from both
    seen = env.floor.mapper.seen
    assert seen[CHAIR].all() and seen[TABLE].all()
    assert sum(exps) == pytest.approx((int(seen.sum()) - seen0) * 0.05 ** 2)
    assert sum(rewards) == pytest.approx(sum(exps) + 1e-2 * 25)
    assert info["return_diff"] == 25
    # the same as the full-map count of the evaluator
    gt = read_som(data["root"] / "room/floor_0/som.h5")
    m0 = read_som(data["root"] / "room/floor_0/variant_00.h5")
    assert correct_cells(env.floor.mapper.occupancy, gt.occupancy()) - correct_cells(m0.occupancy(), gt.occupancy()) == 25
    # DR alone is the cell count; AR under oracle pose credits every newly seen cell (all are mapped right)
    for name, expected in (("dr", 25.0), ("ar", sum(exps)), ("ar+dr", sum(exps) + 0.1 * 25)):
        env = SpotTheDifferenceEnv(data["room"], reward=name, action_mode="low", obs_size=16)
        env.reset(seed=0)
        assert sum(env.step(LEFT)[1] for _ in range(36)) == pytest.approx(expected), name


def test_anticipation_reward_counts_only_known_cells_that_are_right():
    gt = np.zeros((4, 4), bool)
    gt[1, 1] = True
    prev_occ, prev_known = np.zeros((4, 4)), np.zeros((4, 4), bool)
    occ = np.zeros((4, 4))
    occ[1, 1], occ[2, 2] = 1.0, 1.0  # right at (1, 1), wrong at (2, 2)
    known = np.zeros((4, 4), bool)
    known[1:3, 1:3] = True  # four cells known, three right
    assert anticipated_correct(occ, known, gt) == 3
    assert anticipation_reward(prev_occ, occ, prev_known, known, gt, cell_area=0.25) == 0.75
    e = np.ones((4, 4), bool)
    e[1, 2] = False
    r = AnticipationReward(gt, e, cell_area=1.0)
    r.reset()
    assert r(occ, known) == 2.0  # (1, 2) is outside E
    occ[2, 2] = 0.0
    assert r(occ, known) == 1.0  # the wrong belief corrected


def test_a_reused_floor_resets_like_a_fresh_one(data):
    env = SpotTheDifferenceEnv(data["rooms"], action_mode="low", obs_size=16, max_steps=40)
    env.reset(seed=1)
    for _ in range(40):
        env.step(0)
    obs, _ = env.reset(seed=2)  # the floor's mapper is reused: only its written box goes back to M0
    fresh = SpotTheDifferenceEnv(data["rooms"], action_mode="low", obs_size=16, max_steps=40)
    obs2, _ = fresh.reset(seed=2)
    np.testing.assert_array_equal(obs, obs2)
    np.testing.assert_array_equal(env.floor.mapper.occupancy, fresh.floor.mapper.occupancy)
    np.testing.assert_array_equal(env.floor.mapper.seen, fresh.floor.mapper.seen)


def test_mapper_reset_restores_m0():
    from somgen.agent.mapper import Mapper

    m0 = np.linspace(0, 1, 36, dtype=np.float32).reshape(6, 6)
    m = Mapper(m0)
    m.update((np.array([1, 2]), np.array([1, 1])), (np.array([4]), np.array([5])))
    assert m.seen.sum() == 3 and m.box == (1, 5, 1, 6)
    m.reset()
    np.testing.assert_array_equal(m.occupancy, m0)
    assert not m.seen.any() and m.box is None


def test_same_seed_same_episode_and_observations(data):
    a = SpotTheDifferenceEnv(data["rooms"], obs_size=16, max_steps=100)
    b = SpotTheDifferenceEnv(data["rooms"], obs_size=16, max_steps=100)
    oa, ia = a.reset(seed=5)
    ob, ib = b.reset(seed=5)
    assert ia["episode_id"] == ib["episode_id"]
    for act in ([3, 3], [10, 2]):
        oa, ra, *_ = a.step(act)
        ob, rb, *_ = b.step(act)
        np.testing.assert_array_equal(oa, ob)
        assert ra == rb
    assert a.reset(options={"episode_id": "2"})[1]["episode_id"] == "2"


def test_observation_channels(data):
    env = SpotTheDifferenceEnv(data["room"], action_mode="low", obs_size=16, local_scale=5)
    obs, _ = env.reset(seed=0)
    assert obs[3].sum() == 255 and obs[3, 8, 8] == 255  # the agent in the middle of its crop
    assert obs[7].sum() == 255
    assert (obs[2] > 0).any() and (obs[6] > 0).any()  # explored, locally and globally
    # the local crop (16 x 5 = 80 cells) covers the whole room: M0's table is in it, pooled by 5
    table = np.zeros((80, 80), np.uint8)
    table[TABLE] = 255
    assert (obs[0][max_pool(table, 5) > 0] == 255).all()


def test_window_and_max_pool():
    a = np.arange(16, dtype=np.uint8).reshape(4, 4)
    np.testing.assert_array_equal(window(a, -1, 1, 3, 5, fill=99), [[99, 99], [3, 99]])
    np.testing.assert_array_equal(max_pool(a, 2), [[5, 7], [13, 15]])
    np.testing.assert_array_equal(max_pool(a.astype(np.float32) / 15, 2), np.float32([[5, 7], [13, 15]]) / np.float32(15))
    np.testing.assert_array_equal(max_pool(a == 4, 2), [[True, False], [False, False]])


def test_bad_settings_are_one_line_errors(data):
    with pytest.raises(SomgenError, match="unknown reward"):
        SpotTheDifferenceEnv(data["rooms"], reward="xx")
    with pytest.raises(SomgenError, match="action mode"):
        SpotTheDifferenceEnv(data["rooms"], action_mode="fly")
    with pytest.raises(SomgenError, match="not found"):
        SpotTheDifferenceEnv([{"episode_id": "x", "info": {"som_path": "no.h5", "manipulated_map_path": "no.h5"},
                               "start_position": [0, 0, 0], "start_rotation": [0, 0, 0, 1]}],
                             data_root=data["root"]).reset(seed=0)


@pytest.fixture(scope="module")
def house_episodes(tmp_path_factory):
    return small_house(tmp_path_factory.mktemp("depthenv"))


def test_the_depth_camera_maps_what_the_mesh_shows(house_episodes):
    """With sensor="depth" the agent's map comes from depth rendered in the scene's mesh (agent.depth), so it
    differs from the range sensor's, and its obstacle cells lie on the SOM's obstacles."""
    from scipy.ndimage import binary_dilation

    from somgen.agent.depth import DepthSensor
    from somgen.env import SpotTheDifferenceEnv

    maps = {}
    for sensor in ("range", "depth"):
        env = SpotTheDifferenceEnv(house_episodes, action_mode="low", sensor=sensor)
        env.reset(seed=0, options={"episode_id": env.episodes[0]["episode_id"]})
        for _ in range(36):                      # a full turn in place, 10 degrees a step
            env.step(1)
        floor = env._current()
        maps[sensor] = (floor.mapper.occupancy > 0.5) & floor.mapper.seen
        if sensor == "depth":
            assert isinstance(floor.sensor, DepthSensor)
            truth = binary_dilation(floor.world.obstacles, iterations=1)
        env.close()
    occ = maps["depth"]
    assert occ.sum() > 20 and not np.array_equal(occ, maps["range"])
    assert (occ & truth).sum() / occ.sum() > 0.8


def test_an_unknown_sensor_is_one_line(house_episodes):
    from somgen.env import SpotTheDifferenceEnv

    with pytest.raises(SomgenError, match="unknown sensor 'lidar'"):
        SpotTheDifferenceEnv(house_episodes, sensor="lidar")
