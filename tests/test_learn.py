"""Plug-in policies (``module:Class``), ``somgen train`` (PPO) and learned policies, scored by ``somgen evaluate``."""
from __future__ import annotations

import csv
import json
import sys

import numpy as np
import pytest
from cli_helpers import run_cli
from envhelpers import one_room, rooms, small_house

from somgen import SomgenError
from somgen.agent.run import run_agent
from somgen.evaluation.predictions import read_prediction

POLICY_FILE = '''
class TurnLeft:
    """Turns in place: in the one-room floor it sees every change."""
    env_kwargs = {"action_mode": "low", "obs_size": 16}

    def reset(self, observation, info):
        self.shape = observation.shape

    def act(self, observation):
        assert observation.shape == self.shape
        return 1


class NoAct:
    pass
'''


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("learndata")
    (root / "my_agents.py").write_text(POLICY_FILE)
    return {"rooms": rooms(root), "room": one_room(root), "root": root}


def test_a_module_class_policy_produces_predictions_that_evaluate_scores(data, tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(data["root"]))
    out = run_agent(data["room"], "my_agents:TurnLeft", tmp_path / "pred", steps=36, progress=False)
    pred = read_prediction(out / "room.npz", None, "room")
    assert pred.steps.tolist() == [0, 36] and pred.occupancy.shape == (80, 80)
    with np.load(out / "trajectories" / "room.npz") as z:
        assert z["actions"].tolist() == [1] * 36 and z["true_pose"].shape == (37, 3)
        assert json.loads(str(z["meta"]))["policy"] == "my_agents:TurnLeft"
    report = tmp_path / "report"
    import somgen

    somgen.evaluate(out, data["room"], report, progress=False)
    with open(report / "per_episode.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 1
    # a full turn sees the chair (+16 cells) and the table's floor (-9): every change found
    assert float(rows[0]["acc"]) == pytest.approx(1.0) and float(rows[0]["iou"]) == pytest.approx(1.0)


def test_a_plugin_policy_sees_as_far_as_the_runs_sensor_range(data, tmp_path, monkeypatch):
    """The range reaches a plug-in episode's environment through the one options record (its sensor_range)."""
    from somgen.env import SpotTheDifferenceEnv

    monkeypatch.syspath_prepend(str(data["root"]))
    seen = {}
    for reach in (1.0, 2.5):
        out = run_agent(data["room"], "my_agents:TurnLeft", tmp_path / str(reach), steps=36, progress=False,
                        sensor_range=reach)
        seen[reach] = read_prediction(out / "room.npz", None, "room").seen_steps[-1]
    env = SpotTheDifferenceEnv(data["room"], action_mode="low", obs_size=16, sensor_range=1.0)
    env.reset(seed=0, options={"episode_id": "room"})
    for _ in range(36):
        env.step(1)
    assert np.array_equal(seen[1.0], env._current().mapper.seen)
    assert seen[1.0].sum() < seen[2.5].sum()


def test_a_file_policy_from_the_command_line(data, tmp_path, capsys):
    spec = f"{data['root'] / 'my_agents.py'}:TurnLeft"
    code, _, _ = run_cli(capsys, "agent", "-e", data["room"], "--policy", spec, "--steps", "10",
                              "--out", tmp_path / "pred")
    assert code == 0 and (tmp_path / "pred" / "room.npz").is_file()
    code, _, err = run_cli(capsys, "agent", "-e", data["room"], "--policy", f"{data['root'] / 'my_agents.py'}:NoAct",
                           "--out", tmp_path / "p2")
    assert code == 1 and "has no act(observation)" in err and len(err.strip().splitlines()) == 1
    code, _, err = run_cli(capsys, "agent", "-e", data["room"], "--policy", "no_such_module_xyz:A", "--out", tmp_path / "p3")
    assert code == 1 and "cannot import the policy module" in err


def test_train_takes_the_agents_sensor_options(data, tmp_path, capsys):
    """``somgen train --sensor depth`` trains on the depth camera: on floors without a mesh it stops in one line
    naming the missing mesh, as ``somgen agent --sensor depth`` does."""
    pytest.importorskip("stable_baselines3")
    args = ("-e", data["rooms"], "--steps", "2", "--action-mode", "low", "--obs-size", "16", "--max-steps", "2")
    for command in (("train", *args, "--out", tmp_path / "run"), ("agent", "-e", data["rooms"], "--policy", "random",
                                                                    "--out", tmp_path / "pred")):
        code, _, err = run_cli(capsys, *command, "--sensor", "depth", "--image-size", "16")
        assert code == 1 and "the mesh of scene_id 'gridworld/rooms.glb' was not found" in err, err
        assert len(err.strip().splitlines()) == 1


@pytest.fixture(scope="module")
def house(tmp_path_factory):
    return small_house(tmp_path_factory.mktemp("learnhouse"))


@pytest.mark.slow
def test_plugin_agents_and_training_observe_with_the_chosen_sensor(data, house, tmp_path, monkeypatch):
    """A plug-in agent run with ``sensor="depth"`` maps what the depth camera shows (not the range sensor's
    map), and ``train(sensor="depth")`` records the sensor with the environment it trained in."""
    from somgen.env import SpotTheDifferenceEnv
    from somgen.learn.train import train

    monkeypatch.syspath_prepend(str(data["root"]))
    maps = {}
    for sensor in ("range", "depth"):
        out = run_agent(house, "my_agents:TurnLeft", tmp_path / sensor, steps=36, progress=False, sensor=sensor,
                        image_size=32)
        eid = sorted(p.stem for p in out.glob("*.npz"))[0]
        maps[sensor] = read_prediction(out / f"{eid}.npz", None, eid).seen_steps[-1]
    env = SpotTheDifferenceEnv(house, action_mode="low", obs_size=16, sensor="depth", image_size=32)
    env.reset(seed=0, options={"episode_id": eid})
    for _ in range(36):
        env.step(1)
    assert np.array_equal(maps["depth"], env._current().mapper.seen) and not np.array_equal(maps["depth"], maps["range"])
    run = train(house, tmp_path / "run", steps=4, action_mode="low", obs_size=16, max_steps=4, n_steps=4,
                sensor="depth", image_size=16)
    env_config = json.loads((run / "config.json").read_text())["env"]
    assert env_config["sensor"] == "depth" and env_config["image_size"] == 16


def test_missing_learn_extra_is_one_line(monkeypatch):
    from somgen.learn.deps import require

    monkeypatch.setitem(sys.modules, "stable_baselines3", None)
    with pytest.raises(SomgenError, match=r"pip install 'somgen\[learn\]'"):
        require()


def _curve(run) -> list[list[str]]:
    rows = _curve_rows(run)
    keys = [k for k in rows[0] if not k.startswith("time/")]
    return [[r[k] for k in keys] for r in rows]


@pytest.mark.slow
def test_same_seed_same_training_curve(data, tmp_path):
    from somgen.learn.train import train

    kwargs = {"steps": 64, "action_mode": "low", "obs_size": 16, "max_steps": 16, "n_steps": 16}
    a = train(data["rooms"], tmp_path / "a", seed=3, **kwargs)
    b = train(data["rooms"], tmp_path / "b", seed=3, **kwargs)
    c = train(data["rooms"], tmp_path / "c", seed=4, **kwargs)
    assert len(_curve(a)) == 4
    assert _curve(a) == _curve(b)
    assert _curve(a) != _curve(c)
    config = json.loads((a / "config.json").read_text())
    assert config["ppo"]["learning_rate"] == 2.5e-4 and config["ppo"]["n_epochs"] == 4 and config["reward"]["beta2"] == 1e-2
    with pytest.raises(SomgenError, match="already holds"):
        train(data["rooms"], tmp_path / "a", seed=3, **kwargs)


@pytest.mark.slow
def test_a_2000_step_training_run_and_its_model_produce_predictions(data, tmp_path, capsys):
    run = tmp_path / "run"
    code, _, err = run_cli(capsys, "train", "-e", data["rooms"], "--reward", "cr+dr", "--steps", "2000",
                                "--out", run, "--action-mode", "low", "--obs-size", "16", "--max-steps", "200",
                                "--checkpoint-every", "1000")
    assert code == 0, err
    assert (run / "model.zip").is_file() and (run / "checkpoints" / "model_2000_steps.zip").is_file()
    assert list((run / "logs").glob("events.out.tfevents.*"))
    assert int(_curve_rows(run)[-1]["time/total_timesteps"]) == 2000
    out = run_agent(data["rooms"], f"learned:{run / 'model.zip'}", tmp_path / "pred", steps=60, progress=False)
    import somgen

    summary = somgen.evaluate(out, data["rooms"], tmp_path / "report", progress=False)
    with open(tmp_path / "report" / "per_episode.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert sorted(r["episode_id"] for r in rows) == ["0", "1", "2"] and summary


def _curve_rows(run) -> list[dict]:
    with open(run / "logs" / "progress.csv", newline="") as fh:
        return list(csv.DictReader(fh))
