"""``run_agent`` / ``somgen agent``: prediction and trajectory files, re-runs, jobs, bad input; the trajectory render."""
from __future__ import annotations

import gzip
import json
import math
import os

import numpy as np
import pytest
from PIL import Image

from cli_helpers import run_cli
from somgen import SomgenError, read_som, write_som
from somgen.agent.gridworld import outdated_variant, rooms_som
from somgen.agent.run import run_agent
from somgen.evaluation.predictions import read_prediction
from somgen.render.trajectory import END, START, TRUE_PATH, render_trajectory


def _episode(eid: str, x: float, z: float, heading: float, variant: str = "h/floor_0/variant_00.h5") -> dict:
    return {"episode_id": eid, "scene_id": "gridworld/rooms.glb", "start_position": [x, 0.0, z],
            "start_rotation": [0.0, math.sin(heading / 2), 0.0, math.cos(heading / 2)], "goals": [],
            "info": {"floor": 0, "variant": 0, "som_path": "h/floor_0/som.h5", "manipulated_map_path": variant,
                     "time_budget": 1000}}


def write_episodes(path, episodes) -> None:
    with gzip.open(path, "wt", encoding="utf-8") as f:
        json.dump({"episodes": episodes}, f)


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("agentdata")
    gt = rooms_som((140, 140), rooms=(2, 2), room_size=3.0, seed=4)
    write_som(root / "h/floor_0/som.h5", gt)
    write_som(root / "h/floor_0/variant_00.h5", outdated_variant(gt, seed=1))
    eps = [_episode("0", -1.5, -1.5, 0.0), _episode("1", 1.5, 1.5, 1.0), _episode("2", 1.4, -1.2, -2.0)]
    write_episodes(root / "episodes.json.gz", eps)
    return root


def load(path):
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


def test_outputs_in_the_evaluate_format(data, tmp_path):
    out = run_agent(data / "episodes.json.gz", "frontier", tmp_path / "pred", steps=120, progress=False)
    gt = read_som(data / "h/floor_0/som.h5")
    for eid in ("0", "1", "2"):
        stored = load(out / f"{eid}.npz")  # what is written: every map bit-packed along rows, and the grid
        assert sorted(stored) == ["grid_shape", "occupancy_bits", "occupancy_steps_bits", "seen_bits",
                                  "seen_steps_bits", "steps"]
        assert stored["grid_shape"].tolist() == list(gt.shape)
        assert stored["occupancy_bits"].shape == (gt.shape[0], -(-gt.shape[1] // 8))
        assert stored["occupancy_steps_bits"].shape == (4, gt.shape[0], -(-gt.shape[1] // 8))
        p = read_prediction(out / f"{eid}.npz", gt.shape, eid)
        assert p.occupancy.shape == gt.shape and p.seen.any()
        assert p.steps.tolist() == [0, 50, 100, 120]
        np.testing.assert_array_equal(p.seen_steps[-1], p.seen)
        np.testing.assert_array_equal(p.occupancy_steps[-1], p.occupancy)
        t = load(out / "trajectories" / f"{eid}.npz")
        assert t["true_pose"].shape == (121, 3) and t["actions"].shape == (120,) and t["collisions"].dtype == np.bool_
        meta = json.loads(str(t["meta"]))
        assert meta["policy"] == "frontier" and meta["episode_id"] == eid
    t = load(out / "trajectories" / "1.npz")
    assert t["true_pose"][0].tolist() == pytest.approx([1.5, 1.5, 1.0])  # start position and heading of the episode
    assert json.loads((out / "run.json").read_text())["policy"] == "frontier"
    assert not list(out.rglob(".*.tmp"))


def test_the_evaluator_reads_the_predictions(data, tmp_path):
    from somgen.evaluation import predictions as evaluate
    out = run_agent(data / "episodes.json.gz", "prior", tmp_path / "pred", steps=60, progress=False)
    gt = read_som(data / "h/floor_0/som.h5")
    pred = evaluate.read_prediction(out / "0.npz", gt.shape, "0")
    assert pred.has_snapshots and pred.occupancy_steps.shape[0] == 3


@pytest.mark.slow
def test_reruns_skip_and_jobs_do_not_change_results(data, tmp_path):
    one = run_agent(data / "episodes.json.gz", "frontier+prior", tmp_path / "a", pose="noisy", steps=80,
                    seed=7, progress=False)
    two = run_agent(data / "episodes.json.gz", "frontier+prior", tmp_path / "b", pose="noisy", steps=80,
                    seed=7, jobs=2, progress=False)
    for eid in ("0", "1", "2"):
        a, b = load(one / f"{eid}.npz"), load(two / f"{eid}.npz")
        for k in a:
            np.testing.assert_array_equal(a[k], b[k])
        ta, tb = load(one / "trajectories" / f"{eid}.npz"), load(two / "trajectories" / f"{eid}.npz")
        np.testing.assert_array_equal(ta["true_pose"], tb["true_pose"])
    before = os.stat(one / "1.npz").st_mtime_ns
    (one / "2.npz").unlink()
    run_agent(data / "episodes.json.gz", "frontier+prior", one, pose="noisy", steps=80, seed=7, progress=False)
    assert os.stat(one / "1.npz").st_mtime_ns == before  # finished episode skipped
    assert (one / "2.npz").is_file()  # missing one recomputed
    np.testing.assert_array_equal(read_prediction(one / "2.npz", None, "2").seen, read_prediction(two / "2.npz", None, "2").seen)
    run_agent(data / "episodes.json.gz", "frontier+prior", one, pose="noisy", steps=80, seed=7, overwrite=True,
              progress=False)
    assert os.stat(one / "1.npz").st_mtime_ns != before


def test_other_settings_in_the_same_folder_are_refused(data, tmp_path, capsys):
    out = tmp_path / "pred"
    code, _, err = run_cli(capsys, "-q", "agent", "--episodes", data / "episodes.json.gz", "--policy", "random",
                           "--steps", "30", "--out", out)
    assert code == 0 and (out / "0.npz").is_file()
    code, _, err = run_cli(capsys, "-q", "agent", "--episodes", data / "episodes.json.gz", "--policy", "frontier",
                           "--steps", "30", "--out", out)
    assert code == 1 and err.startswith("somgen: error: ") and "other settings" in err and len(err.strip().splitlines()) == 1
    assert json.loads((out / "run.json").read_text())["policy"] == "random"


def test_cli_runs_and_reports(data, tmp_path, capsys):
    out = tmp_path / "pred"
    code, stdout, _ = run_cli(capsys, "agent", "-e", data / "episodes.json.gz", "--policy", "frontier+prior",
                              "--pose", "noisy", "--steps", "40", "--seed", "3", "--out", out)
    assert code == 0 and "wrote predictions" in stdout
    assert sorted(p.name for p in out.glob("*.npz")) == ["0.npz", "1.npz", "2.npz"]
    assert json.loads((out / "run.json").read_text())["noise"]["turn_sigma_deg"] > 0


@pytest.mark.parametrize("case", ["policy", "missing_file", "grid", "no_som", "start", "budget"])
def test_bad_input_is_one_line_and_leaves_nothing(data, tmp_path, capsys, case):
    out = tmp_path / "pred"
    episodes = data / "episodes.json.gz"
    args = ["--policy", "frontier"]
    if case == "policy":
        args = ["--policy", "greedy"]
    elif case == "missing_file":
        episodes = tmp_path / "nope.json.gz"
    elif case == "grid":
        other = rooms_som((120, 140), rooms=(2, 2), room_size=2.5)
        write_som(tmp_path / "h/floor_0/som.h5", read_som(data / "h/floor_0/som.h5"))
        write_som(tmp_path / "h/floor_0/variant_09.h5", outdated_variant(other))
        episodes = tmp_path / "eps.json.gz"
        write_episodes(episodes, [_episode("0", -1.0, -1.0, 0.0, "h/floor_0/variant_09.h5")])
    elif case == "no_som":
        episodes = tmp_path / "eps.json.gz"
        ep = _episode("0", -1.0, -1.0, 0.0)
        ep["info"]["som_path"] = "h/floor_7/som.h5"
        write_episodes(episodes, [ep])
    elif case in ("start", "budget"):
        episodes = tmp_path / "eps.json.gz"
        for name in ("som.h5", "variant_00.h5"):
            write_som(tmp_path / "h/floor_0" / name, read_som(data / "h/floor_0" / name))
        ep = _episode("0", -1.0, -1.0, 0.0)
        if case == "start":
            ep["start_position"] = [-1.0, None, -1.0]
        else:
            ep["info"]["time_budget"] = -5
        write_episodes(episodes, [ep])
    code, _, err = run_cli(capsys, "agent", "--episodes", episodes, *args, "--steps", "20", "--out", out)
    assert code == (2 if case == "policy" else 1)
    lines = err.strip().splitlines()
    if case == "policy":  # a usage error: click's message, exit status 2
        assert "Invalid value for '--policy'" in err
        with pytest.raises(SomgenError, match="unknown policy"):
            run_agent(episodes, "greedy", out, progress=False)
    else:
        assert len(lines) == 1 and lines[0].startswith("somgen: error: ")
    if case == "grid":
        assert "variant_09.h5" in lines[0] and "grid" in lines[0]
    if case == "start":
        assert "start_position" in lines[0]
    if case == "budget":
        assert "time_budget -5" in lines[0]
    assert not out.exists()


def test_render_trajectory_draws_the_path(data, tmp_path):
    out = run_agent(data / "episodes.json.gz", "frontier", tmp_path / "pred", steps=150, progress=False)
    som = read_som(data / "h/floor_0/som.h5")
    png = render_trajectory(data / "h/floor_0/som.h5", out / "trajectories" / "0.npz", tmp_path / "t.png",
                            prediction=out / "0.npz", scale=3, crop=False, legend=False)
    img = np.asarray(Image.open(png).convert("RGB"))
    assert img.shape == (som.shape[0] * 3, som.shape[1] * 3, 3)
    traj = load(out / "trajectories" / "0.npz")["true_pose"]
    r, c = som.grid.world_to_continuous(traj[:, 0], traj[:, 1])
    mid = len(traj) // 2
    px = img[int(r[mid] * 3), int(c[mid] * 3)]
    assert tuple(px) in (TRUE_PATH, END, START)
    start = img[int(r[0] * 3), int(c[0] * 3)]
    assert tuple(start) == START
    assert (img == np.array(TRUE_PATH, np.uint8)).all(axis=-1).sum() > 50


def test_render_trajectory_finds_its_som_and_prediction(data, tmp_path):
    out = run_agent(data / "episodes.json.gz", "random", tmp_path / "pred", steps=60, progress=False)
    traj = out / "trajectories" / "1.npz"
    a = render_trajectory(None, traj, tmp_path / "a.png", episodes=data / "episodes.json.gz")
    b = render_trajectory(data / "h/floor_0/som.h5", traj, tmp_path / "b.png", prediction=out / "1.npz")
    c = render_trajectory(data / "h/floor_0/som.h5", traj, tmp_path / "c.png", prediction=None)
    ia, ib, ic = (np.asarray(Image.open(p).convert("RGB")) for p in (a, b, c))
    np.testing.assert_array_equal(ia, ib)  # the SOM from meta + data root, the prediction beside the trajectory
    assert (ia != ic).any()  # the seen tint
    with pytest.raises(SomgenError, match="no SOM"):
        render_trajectory(None, traj, tmp_path / "d.png")


def test_render_cli_draws_a_trajectory_and_bad_trajectories_are_one_line(data, tmp_path, capsys):
    out = run_agent(data / "episodes.json.gz", "frontier", tmp_path / "pred", steps=30, progress=False)
    traj = out / "trajectories" / "0.npz"
    code, stdout, err = run_cli(capsys, "render", data / "h/floor_0/som.h5", "--trajectory", traj,
                                "--out", tmp_path / "t.png")
    assert code == 0, err
    assert "the trajectory over h/floor_0/som.h5 (real floor)" in stdout
    direct = render_trajectory(data / "h/floor_0/som.h5", traj, tmp_path / "d.png")
    np.testing.assert_array_equal(np.asarray(Image.open(tmp_path / "t.png")), np.asarray(Image.open(direct)))
    arrays = load(traj)
    with pytest.raises(SomgenError, match="som_path"):
        render_trajectory(None, {**arrays, "meta": np.array("{}")}, tmp_path / "x.png", data_root=data)
    with pytest.raises(SomgenError, match="true_pose"):
        render_trajectory(data / "h/floor_0/som.h5", {**arrays, "true_pose": arrays["true_pose"][:, :2]},
                          tmp_path / "x.png", prediction=None)
    code, _, err = run_cli(capsys, "render", data / "h/floor_0/som.h5", "--trajectory", traj, "--navigable",
                           "--out", tmp_path / "y.png")
    assert code == 2 and "--navigable" in err
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    code, _, err = run_cli(capsys, "render", data / "h/floor_0/som.h5", "--trajectory", bad, "--out", tmp_path / "y.png")
    assert code == 1 and len(err.strip().splitlines()) == 1 and str(bad) in err
    assert not (tmp_path / "x.png").exists() and not (tmp_path / "y.png").exists()


def test_predictions_of_other_episodes_or_maps_are_refused(data, tmp_path, capsys):
    import shutil

    root = tmp_path / "root"
    shutil.copytree(data, root)
    out = tmp_path / "pred"
    args = ["-q", "agent", "--episodes", root / "episodes.json.gz", "--policy", "random", "--steps", "20", "--out", out]
    assert run_cli(capsys, *args)[0] == 0
    stamp = os.stat(out / "1.npz").st_mtime_ns
    assert run_cli(capsys, *args)[0] == 0 and os.stat(out / "1.npz").st_mtime_ns == stamp   # same inputs: kept
    write_som(root / "h/floor_0/variant_00.h5", outdated_variant(rooms_som((140, 140), rooms=(2, 2), room_size=3.0,
                                                                           seed=4), seed=2))
    code, _, err = run_cli(capsys, *args)
    assert code == 1 and "inputs=" in err and "--overwrite" in err and len(err.strip().splitlines()) == 1
    assert run_cli(capsys, *args, "--overwrite")[0] == 0 and os.stat(out / "1.npz").st_mtime_ns != stamp
