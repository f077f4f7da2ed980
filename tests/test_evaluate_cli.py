"""End to end: tiny SOMs and variants written with write_som, a hand-written episode file, predictions,
then `somgen evaluate` writes per_episode.csv, summary.json, table.md and curves with known numbers."""
from __future__ import annotations

import types

import csv
import gzip
import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

import somgen
from cli_helpers import run_cli
from somgen import SOM, MapGrid, VariantInfo, load_preset, read_som, write_som
from somgen.cli import main
from somgen.errors import SomgenError
from somgen.evaluation.run import evaluate
from somgen.evaluation.truth import floor_truth, outdated_obstacles, window_obstacles

PRESET = load_preset("gibson")
CHAIR = PRESET.index("chair")


def _som(obstacles: np.ndarray, explorable: np.ndarray, channel: int = CHAIR) -> SOM:
    h, w = obstacles.shape
    probs = np.zeros((h, w, len(PRESET)), np.float32)
    probs[..., channel] = np.where(obstacles, 0.8, 0.1)
    return SOM.from_probabilities(probs, explorable, explorable, MapGrid(0.0, 0.0, 0.05, (h, w)), PRESET,
                                  {"floor_index": 0, "scene_id": "synthetic.glb"})


def _variant(orig: SOM, obstacles: np.ndarray, index: int, original: str) -> SOM:
    v = _som(obstacles, orig.explorable)
    diff = orig.obstacles().astype(np.int8) - v.obstacles().astype(np.int8)
    v.variant = VariantInfo(index, 7, original, [{"action": "test"}], diff)
    return v


def floor_a():
    e = np.zeros((10, 12), bool)
    e[1:9, 1:11] = True  # 80 explorable cells
    gt = np.zeros((10, 12), bool)
    gt[2:4, 2:5] = True   # chair, 6 cells
    gt[6:8, 6:10] = True  # table, 8 cells
    gt[0, 0] = True       # outside E
    v0 = gt.copy()
    v0[2:4, 2:5] = False  # chair removed from the outdated map: 6 additions
    v0[4:6, 8:10] = True  # an obstacle that is gone: 4 removals
    v1 = gt.copy()
    v1[6:8, 6:10] = False
    v1[6:8, 1:5] = True   # the table was elsewhere: 8 additions, 8 removals
    return gt, e, [v0, v1]


def floor_b():
    e = np.ones((8, 8), bool)
    gt = np.zeros((8, 8), bool)
    gt[2:5, 2:5] = True   # 9 cells
    v0 = np.zeros((8, 8), bool)
    v0[6, 0:4] = True     # 9 additions, 4 removals
    return gt, e, [v0]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """Data root with two floors, an episode file and two runs of predictions."""
    root = tmp_path_factory.mktemp("evaldata")
    maps = {}
    for name, (gt, e, variants) in {"house_a": floor_a(), "house_b": floor_b()}.items():
        folder = root / "soms" / name / "floor_0"
        folder.mkdir(parents=True)
        som = _som(gt, e)
        write_som(folder / "som.h5", som)
        for i, v in enumerate(variants):
            write_som(folder / f"variant_{i:02d}.h5", _variant(som, v, i, "som.h5"))
        maps[name] = (gt, e, variants)

    def ep(eid, house, variant):
        return {"episode_id": eid, "scene_id": f"{house}/{house}.glb", "start_position": [0.1, 0.0, 0.1],
                "start_rotation": [0, 0, 0, 1], "goals": [],
                "info": {"floor": 0, "variant": variant, "time_budget": 1000,
                         "som_path": f"soms/{house}/floor_0/som.h5",
                         "manipulated_map_path": f"soms/{house}/floor_0/variant_{variant:02d}.h5"}}

    episodes = [ep("ep0", "house_a", 0), ep("ep1", "house_a", 1), ep("ep2", "house_b", 0), ep("ep3", "house_a", 0)]
    ep_file = root / "episodes" / "test" / "test.json.gz"
    ep_file.parent.mkdir(parents=True)
    with gzip.open(ep_file, "wt") as f:
        json.dump({"episodes": episodes}, f)

    gt_a, e_a, (v0_a, v1_a) = maps["house_a"]
    gt_b, e_b, (v0_b,) = maps["house_b"]
    agent = root / "preds" / "agent"
    (agent / "trajectories").mkdir(parents=True)
    (agent / "trajectories" / "ep0.npz").write_bytes(b"ignored")
    (agent / "notes.txt").write_text("ignored")
    none_a = np.zeros(gt_a.shape, bool)
    np.savez_compressed(agent / "ep0.npz", occupancy=gt_a.astype(np.float32) * 0.9, seen=e_a,
                        steps=np.array([10, 20]), occupancy_steps=np.stack([v0_a, gt_a]),
                        seen_steps=np.stack([none_a, e_a]))
    np.savez(agent / "ep1.npz", map=np.stack([v1_a.astype(np.float32), none_a.astype(np.float32)]))  # OccAnt layout
    np.savez(agent / "ep2.npz", occupancy=gt_b | v0_b, seen=e_b, steps=np.array([15]),
             occupancy_steps=(gt_b | v0_b)[None], seen_steps=e_b[None])
    seen3 = np.zeros(gt_a.shape, bool)
    seen3[:5] = True
    np.savez(agent / "ep3.npz", occupancy=np.where(seen3, gt_a, v0_a), seen=seen3)
    oracle = root / "preds" / "oracle"
    oracle.mkdir()
    for eid, gt, e in (("ep0", gt_a, e_a), ("ep1", gt_a, e_a), ("ep2", gt_b, e_b), ("ep3", gt_a, e_a)):
        np.savez(oracle / f"{eid}.npz", occupancy=gt, seen=e)
    return root, ep_file, agent, oracle


# Expected per-episode values of the "agent" run (see the fixture): acc and iou are equal here.
EXPECTED = {
    "ep0": dict(seen=1, acc=1, iou_plus=1, iou_minus=1, iou=1, macc=1, miou_plus=1, miou_minus=1, miou=1),
    "ep1": dict(seen=0, acc=0, iou_plus=0, iou_minus=0, iou=0, macc=0, miou_plus=0, miou_minus=0, miou=0),
    "ep2": dict(seen=1, acc=9 / 13, iou_plus=1, iou_minus=0, iou=9 / 13, macc=9 / 13, miou_plus=1, miou_minus=0, miou=9 / 13),
    "ep3": dict(seen=0.5, acc=0.8, iou_plus=1, iou_minus=0.5, iou=0.8, macc=1, miou_plus=1, miou_minus=1, miou=1),
}


def _read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_cli_writes_the_four_outputs_with_expected_numbers(dataset, tmp_path, capsys):
    root, ep_file, agent, oracle = dataset
    out = tmp_path / "report"
    with pytest.raises(SystemExit) as exc:
        main(["-q", "evaluate", str(agent), "--episodes", str(ep_file), "--out", str(out)])
    assert exc.value.code == 0
    assert sorted(p.name for p in out.iterdir()) == ["curves.csv", "curves.png", "per_episode.csv", "summary.json", "table.md"]

    rows = {r["episode_id"]: r for r in _read_csv(out / "per_episode.csv")}
    assert list(rows) == ["ep0", "ep1", "ep2", "ep3"]
    for eid, exp in EXPECTED.items():
        for k, v in exp.items():
            assert float(rows[eid][k]) == pytest.approx(v, abs=1e-6), (eid, k)
    assert [int(rows[e]["added_gt"]) + int(rows[e]["removed_gt"]) for e in rows] == [10, 16, 13, 10]
    assert rows["ep3"]["m_removed_gt"] == "2" and rows["ep0"]["snapshots"] == "2" and rows["ep3"]["snapshots"] == "0"

    summary = json.loads((out / "summary.json").read_text())
    run = summary["runs"]["agent"]
    assert (run["episodes"], run["missing"], run["with_snapshots"], run["changed_cells"]) == (4, 0, 2, 49)
    assert (run["added_cells"], run["removed_cells"]) == (6 + 8 + 9 + 6, 4 + 8 + 4 + 4)
    for k in EXPECTED["ep0"]:
        assert run["mean"][k] == pytest.approx(np.mean([EXPECTED[e][k] for e in EXPECTED]), abs=1e-6), k
    assert run["pooled"]["acc"] == pytest.approx((10 + 0 + 9 + 8) / 49, abs=1e-6)

    table = (out / "table.md").read_text().splitlines()
    assert table[2] == "| Run | Seen [%] (navigable) | Seen [%] (explorable) | Acc. | IoU+ | IoU- | IoU | mAcc. | mIoU+ | mIoU- | mIoU |"
    acc = 100 * np.mean([1, 0, 9 / 13, 0.8])
    macc = 100 * np.mean([1, 0, 9 / 13, 1])
    assert table[4] == f"| agent (Seen self-reported) | 62.5 | 62.5 | {acc:.1f} | 75.0 | 37.5 | {acc:.1f} | {macc:.1f} | 75.0 | 50.0 | {macc:.1f} |"

    curves = _read_csv(out / "curves.csv")
    assert [int(c["step"]) for c in curves] == [10, 15, 20]
    assert [float(c["acc"]) for c in curves] == pytest.approx([0, 9 / 26, (1 + 9 / 13) / 2], abs=1e-6)
    assert [float(c["seen"]) for c in curves] == pytest.approx([0, 0.5, 1], abs=1e-6)
    assert (out / "curves.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_several_runs_in_one_table(dataset, tmp_path):
    root, ep_file, agent, oracle = dataset
    summary = evaluate(None, ep_file, tmp_path, runs={"agent": agent, "oracle": oracle}, progress=False)
    assert summary["runs"]["oracle"]["mean"]["acc"] == pytest.approx(1.0)
    assert summary["runs"]["oracle"]["mean"]["seen"] == pytest.approx(1.0)
    table = (tmp_path / "table.md").read_text().splitlines()
    assert table[4].startswith("| agent (Seen self-reported) | 62.5 |") and table[5].startswith("| oracle (Seen self-reported) | **100.0** | **100.0** | **100.0** |")
    assert summary["curves"] == ["agent"]  # the oracle run has no snapshots
    runs = {r["run"] for r in _read_csv(tmp_path / "per_episode.csv")}
    assert runs == {"agent", "oracle"}


def test_jobs_do_not_change_results(dataset, tmp_path):
    root, ep_file, agent, oracle = dataset
    evaluate(agent, ep_file, tmp_path / "j1", runs={"oracle": oracle}, jobs=1, progress=False)
    evaluate(agent, ep_file, tmp_path / "j2", runs={"oracle": oracle}, jobs=2, progress=False)
    for name in ("per_episode.csv", "table.md", "curves.csv"):
        assert (tmp_path / "j1" / name).read_bytes() == (tmp_path / "j2" / name).read_bytes()


def test_public_api_name(dataset, tmp_path):
    root, ep_file, agent, oracle = dataset
    from somgen.evaluation import evaluate as exported

    assert exported is evaluate
    import somgen.evaluation.run  # noqa: F401  (importing the package does not rebind somgen.evaluate)
    import somgen.manipulation.variants  # noqa: F401
    assert isinstance(somgen.evaluate, types.FunctionType) and isinstance(somgen.manipulate, types.FunctionType)
    for i in range(2):
        summary = somgen.evaluate(oracle, ep_file, tmp_path / str(i), progress=False)
        assert summary["runs"]["oracle"]["mean"]["iou"] == pytest.approx(1.0)


def test_allow_missing_scores_empty_maps(dataset, tmp_path, capsys):
    root, ep_file, agent, oracle = dataset
    partial = tmp_path / "partial"
    shutil.copytree(agent, partial)
    (partial / "ep1.npz").unlink()
    summary = evaluate(partial, ep_file, tmp_path / "out", allow_missing=True, progress=False)
    assert summary["runs"]["partial"]["missing"] == 1
    row = next(r for r in _read_csv(tmp_path / "out" / "per_episode.csv") if r["episode_id"] == "ep1")
    # occupancy 0 everywhere: every obstacle of M0 in E (table at its old place 8 + chair 6) counts as removed
    assert row["missing"] == "1"
    assert (float(row["acc"]), float(row["iou_minus"]), float(row["iou_plus"])) == pytest.approx((8 / 16, 8 / 14, 0), abs=1e-6)
    assert float(row["iou"]) == pytest.approx(8 / 22, abs=1e-6) and float(row["macc"]) == 0 and float(row["seen"]) == 0


def test_rerun_skips_until_an_input_changes_then_refuses_without_overwrite(dataset, tmp_path, monkeypatch, capsys):
    root, ep_file, agent, oracle = dataset
    pred = tmp_path / "pred"
    shutil.copytree(oracle, pred)
    evaluate(pred, ep_file, tmp_path / "out", progress=False)
    first = (tmp_path / "out" / "summary.json").read_text()
    assert json.loads(first)["fingerprint"]["stage"] == "evaluate"

    import somgen.evaluation.run as run_mod

    def boom(*args, **kwargs):
        raise AssertionError("recomputed an up-to-date evaluation")

    monkeypatch.setattr(run_mod, "_score_task", boom)
    assert evaluate(pred, ep_file, tmp_path / "out", progress=False)["fingerprint"] == json.loads(first)["fingerprint"]
    with pytest.raises(AssertionError):
        evaluate(pred, ep_file, tmp_path / "out", progress=False, overwrite=True)
    monkeypatch.undo()
    st = (pred / "ep0.npz").stat()
    np.savez(pred / "ep0.npz", occupancy=np.zeros((10, 12), bool), seen=np.zeros((10, 12), bool))
    os.utime(pred / "ep0.npz", ns=(st.st_atime_ns, st.st_mtime_ns))          # same time stamp: content decides
    code, _, err = run_cli(capsys, "-q", "evaluate", pred, "--episodes", ep_file, "--out", tmp_path / "out")
    lines = err.strip().splitlines()
    assert code == 1 and len(lines) == 1, err
    assert "summary.json: exists but was made differently: input run pred predictions: content changed" in lines[0]
    assert "--overwrite" in lines[0]
    assert (tmp_path / "out" / "summary.json").read_text() == first          # the report was left as it was
    summary = evaluate(pred, ep_file, tmp_path / "out", progress=False, overwrite=True)
    assert summary["runs"]["pred"]["mean"]["acc"] < 1
    code, _, err = run_cli(capsys, "-q", "evaluate", pred, "--episodes", ep_file, "--out", tmp_path / "out", "--allow-missing")
    assert code == 1 and "setting allow_missing: false -> true" in err


def test_same_inputs_under_other_paths_are_the_same_report(dataset, tmp_path, monkeypatch):
    root, ep_file, agent, oracle = dataset
    evaluate(oracle, ep_file, tmp_path / "out", progress=False)
    moved = tmp_path / "oracle"                                 # the run's folder name is its name
    shutil.copytree(oracle, moved)
    import somgen.evaluation.run as run_mod

    def boom(*args, **kwargs):
        raise AssertionError("recomputed an up-to-date evaluation")

    monkeypatch.setattr(run_mod, "_score_task", boom)
    evaluate(moved, ep_file, tmp_path / "out", progress=False)


@pytest.mark.parametrize("case", ["shape", "nan", "range", "missing"])
def test_bad_predictions_give_one_line_errors(dataset, tmp_path, capsys, case):
    root, ep_file, agent, oracle = dataset
    pred = tmp_path / "pred"
    shutil.copytree(oracle, pred)
    occ = np.zeros((10, 12), np.float32)
    if case == "shape":
        np.savez(pred / "ep3.npz", occupancy=occ[:, :11], seen=np.ones((10, 11), bool))
    elif case == "nan":
        occ[3, 3] = np.nan
        np.savez(pred / "ep3.npz", occupancy=occ, seen=np.ones((10, 12), bool))
    elif case == "range":
        occ[3, 3] = 1.5
        np.savez(pred / "ep3.npz", occupancy=occ, seen=np.ones((10, 12), bool))
    else:
        (pred / "ep3.npz").unlink()
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exc:
        main(["-q", "evaluate", str(pred), "--episodes", str(ep_file), "--out", str(out), "--jobs", "2" if case == "nan" else "1"])
    assert exc.value.code == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("somgen: error: ")
    assert str(pred / "ep3.npz") in err[0] and "episode ep3" in err[0]
    assert {"shape": "shape (10, 11)", "nan": "NaN", "range": "outside [0, 1]", "missing": "--allow-missing"}[case] in err[0]
    assert not out.exists() or not any(out.iterdir())


def test_usage_errors(dataset, tmp_path, capsys):
    root, ep_file, agent, oracle = dataset
    with pytest.raises(SystemExit) as exc:
        main(["-q", "evaluate", "--episodes", str(ep_file), "--out", str(tmp_path), "--run", "nodir"])
    assert exc.value.code == 2
    with pytest.raises(SystemExit) as exc:
        main(["-q", "evaluate", "--episodes", str(ep_file), "--out", str(tmp_path)])
    assert exc.value.code == 1 and "no predictions" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["-q", "evaluate", str(tmp_path / "nope"), "--episodes", str(ep_file), "--out", str(tmp_path / "o")])
    assert exc.value.code == 1 and "prediction folder of run nope not found" in capsys.readouterr().err


def test_duplicate_episode_ids_are_an_error(dataset, tmp_path):
    root, ep_file, agent, oracle = dataset
    with gzip.open(ep_file, "rt") as f:
        eps = json.load(f)["episodes"]
    dup = root / "episodes" / "dup" / "dup.json.gz"
    dup.parent.mkdir(exist_ok=True)
    with gzip.open(dup, "wt") as f:
        json.dump({"episodes": eps + eps[:1]}, f)
    with pytest.raises(somgen.SomgenError, match="episode_id ep0 appears twice"):
        evaluate(oracle, dup, tmp_path, progress=False)


def test_outdated_map_from_diff_equals_full_read(dataset, tmp_path):
    root, ep_file, agent, oracle = dataset
    folder = root / "soms" / "house_a" / "floor_0"
    floor = floor_truth(str(folder / "som.h5"))
    som = read_som(folder / "som.h5")
    assert floor.window == (slice(1, 9), slice(1, 11))
    np.testing.assert_array_equal(floor.obstacles, som.obstacles()[floor.window])
    np.testing.assert_array_equal(window_obstacles(som, (slice(0, 10), slice(0, 12))), som.obstacles())
    for i in (0, 1):
        full = read_som(folder / f"variant_{i:02d}.h5").obstacles()[floor.window]
        np.testing.assert_array_equal(outdated_obstacles(str(folder / f"variant_{i:02d}.h5"), str(folder / "som.h5"), floor), full)
    # a variant whose stored diff disagrees with its data (stale) is refused, naming the file
    v = read_som(folder / "variant_00.h5")
    changed = int(np.count_nonzero(v.variant.diff))
    assert changed > 0
    v.variant.diff = np.zeros_like(v.variant.diff)
    write_som(tmp_path / "bad.h5", v)
    shutil.copy(folder / "som.h5", tmp_path / "som.h5")
    with pytest.raises(SomgenError, match=rf"bad.h5: its stored diff disagrees .* in {changed} cells \(stale diff\)"):
        outdated_obstacles(str(tmp_path / "bad.h5"), str(tmp_path / "som.h5"), floor)


def test_evaluate_refuses_a_stale_diff_in_one_line(dataset, tmp_path, capsys):
    root, ep_file, agent, oracle = dataset
    copy = tmp_path / "data"
    shutil.copytree(root, copy)
    root, ep_file, agent = copy, copy / ep_file.relative_to(root), copy / agent.relative_to(root)
    variant = root / "soms" / "house_a" / "floor_0" / "variant_00.h5"
    v = read_som(variant)
    v.variant.diff = np.zeros_like(v.variant.diff)
    write_som(variant, v)
    code, _, err = run_cli(capsys, "--quiet", "evaluate", agent, "--episodes", ep_file, "--out", tmp_path / "e")
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code != 0 and len(lines) == 1 and str(variant) in lines[0] and "stale diff" in lines[0]


def test_window_obstacles_threshold_matches_occupancy():
    rng = np.random.default_rng(5)
    probs = np.zeros((6, 9, len(PRESET)), np.float32)
    probs[..., :2] = rng.choice([0.0, 0.2, 0.25, 0.3, 0.498, 0.5, 0.502, 1.0], size=(6, 9, 2))  # sums near 0.5
    som = SOM.from_probabilities(probs, np.ones((6, 9)), np.ones((6, 9), bool), MapGrid(0, 0, 0.05, (6, 9)), PRESET)
    full = (slice(0, 6), slice(0, 9))
    np.testing.assert_array_equal(window_obstacles(som, full), som.obstacles())
    assert 0 < som.obstacles().sum() < som.obstacles().size


def test_an_evaluation_without_snapshots_removes_stale_curves(dataset, tmp_path):
    root, ep_file, agent, oracle = dataset
    evaluate(agent, ep_file, tmp_path, progress=False)
    assert (tmp_path / "curves.csv").is_file() and (tmp_path / "curves.png").is_file()
    summary = evaluate(oracle, ep_file, tmp_path, progress=False, overwrite=True)   # the oracle run has no snapshots
    assert summary["curves"] == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["per_episode.csv", "summary.json", "table.md"]


def test_window_obstacles_does_not_wrap_for_many_classes():
    from types import SimpleNamespace

    data = np.zeros((1, 2, 259), np.uint8)
    data[0, 0, :257] = 255
    data[0, 0, 257] = 1            # channel sum 65536: 0 in uint16
    fake = SimpleNamespace(data=data, num_classes=258)
    np.testing.assert_array_equal(window_obstacles(fake, (slice(0, 1), slice(0, 2))), [[True, False]])


def test_a_map_changed_since_the_episodes_were_written_is_refused(dataset, tmp_path):
    from somgen.hashing import file_digest

    root, ep_file, agent, oracle = dataset
    with gzip.open(ep_file, "rt") as f:
        eps = json.load(f)["episodes"]
    for ep in eps:
        ep["info"]["som_sha256"] = file_digest(root / ep["info"]["som_path"])
        ep["info"]["manipulated_map_sha256"] = file_digest(root / ep["info"]["manipulated_map_path"])
    good = tmp_path / "good" / "test.json.gz"
    good.parent.mkdir()
    with gzip.open(good, "wt") as f:
        json.dump({"episodes": eps}, f)
    assert evaluate(agent, good, tmp_path / "e1", data_root=root, progress=False)["num_episodes"] == 4
    eps[2]["info"]["manipulated_map_sha256"] = "0" * 64  # as if house_b's variant had been re-made since
    bad = tmp_path / "bad" / "test.json.gz"
    bad.parent.mkdir()
    with gzip.open(bad, "wt") as f:
        json.dump({"episodes": eps}, f)
    with pytest.raises(SomgenError, match=r"house_b/floor_0/variant_00.h5: its content differs from what episode ep2 "
                                          r"of .* recorded \(info.manipulated_map_sha256\)"):
        evaluate(agent, bad, tmp_path / "e2", data_root=root, progress=False)


def _nan_prediction(pred: Path, eid: str = "ep3") -> None:
    occ = np.zeros((10, 12), np.float32)
    occ[3, 3] = np.nan
    np.savez(pred / f"{eid}.npz", occupancy=occ, seen=np.ones((10, 12), bool))


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_keep_going_scores_the_others_and_lists_the_bad_at_the_end(dataset, tmp_path, capsys, caplog, jobs):
    root, ep_file, agent, oracle = dataset
    pred = tmp_path / "pred"
    shutil.copytree(oracle, pred)
    _nan_prediction(pred)
    out = tmp_path / "out"
    code, _, err = run_cli(capsys, "-q", "evaluate", pred, "--episodes", ep_file, "--out", out, "--keep-going",
                           "--jobs", jobs)
    lines = err.strip().splitlines()   # one line per failed prediction, then the count (as episodes and build-som)
    assert code == 1 and len(lines) == 2, err
    assert lines[0].startswith("somgen: error: run pred episode ep3: ") and "contains NaN" in lines[0]
    assert lines[1] == ("somgen: error: 1 of 4 predictions could not be scored (the others are in the report); "
                        "fix those files and run again")
    rows = _read_csv(out / "per_episode.csv")
    assert [r["episode_id"] for r in rows] == ["ep0", "ep1", "ep2"]
    assert all(float(r["acc"]) == pytest.approx(1.0) for r in rows)          # the oracle's maps
    summary = json.loads((out / "summary.json").read_text())
    assert [f["what"] for f in summary["failed"]] == ["run pred episode ep3"]
    # a report with failures is never kept: fixed, the re-run scores everything without --overwrite
    shutil.copy(oracle / "ep3.npz", pred / "ep3.npz")
    with caplog.at_level("INFO", logger="somgen"):
        code, _, err = run_cli(capsys, "evaluate", pred, "--episodes", ep_file, "--out", out)
    assert code == 0, err
    assert (f"{out / 'summary.json'}: incomplete (a keep-going run left out run pred episode ep3), "
            "building it again") in caplog.messages
    assert [r["episode_id"] for r in _read_csv(out / "per_episode.csv")] == ["ep0", "ep1", "ep2", "ep3"]
    assert "failed" not in json.loads((out / "summary.json").read_text())


def test_an_earlier_writers_report_with_failures_is_built_again(dataset, tmp_path, capsys, caplog):
    """Reports written before the fingerprint carried the incomplete mark listed their failures only in
    ``failed``: such a report is still never kept (fixed, the re-run scores everything without --overwrite)."""
    root, ep_file, agent, oracle = dataset
    pred = tmp_path / "pred"
    shutil.copytree(oracle, pred)
    _nan_prediction(pred)
    out = tmp_path / "out"
    run_cli(capsys, "-q", "evaluate", pred, "--episodes", ep_file, "--out", out, "--keep-going")
    summary = json.loads((out / "summary.json").read_text())
    settings = summary["fingerprint"]["settings"]
    del settings["incomplete"]                                # as the earlier writer recorded it
    (out / "summary.json").write_text(json.dumps(summary))
    shutil.copy(oracle / "ep3.npz", pred / "ep3.npz")
    with caplog.at_level("INFO", logger="somgen"):
        code, _, err = run_cli(capsys, "evaluate", pred, "--episodes", ep_file, "--out", out)
    assert code == 0, err
    assert any("incomplete (a keep-going run left out run pred episode ep3)" in m for m in caplog.messages)
    assert [r["episode_id"] for r in _read_csv(out / "per_episode.csv")] == ["ep0", "ep1", "ep2", "ep3"]


def test_without_keep_going_the_first_bad_prediction_stops_and_writes_nothing(dataset, tmp_path, capsys):
    root, ep_file, agent, oracle = dataset
    pred = tmp_path / "pred"
    shutil.copytree(oracle, pred)
    _nan_prediction(pred)
    code, _, err = run_cli(capsys, "-q", "evaluate", pred, "--episodes", ep_file, "--out", tmp_path / "out")
    assert code == 1 and "episode ep3" in err and "could not be scored" not in err
    assert not (tmp_path / "out" / "summary.json").exists()


def test_a_variant_made_stale_in_the_same_process_is_refused(dataset, tmp_path):
    """The decoded-map caches are keyed by content: a variant rewritten in place is read and checked again."""
    root, ep_file, agent, oracle = dataset
    copy = tmp_path / "data"
    shutil.copytree(root, copy)
    ep_file, oracle = copy / ep_file.relative_to(root), copy / oracle.relative_to(root)
    evaluate(oracle, ep_file, tmp_path / "e1", progress=False)              # caches the good variant
    variant = copy / "soms" / "house_a" / "floor_0" / "variant_00.h5"
    v = read_som(variant)
    v.variant.diff = np.zeros_like(v.variant.diff)
    write_som(variant, v)
    with pytest.raises(SomgenError, match="stale diff"):
        evaluate(oracle, ep_file, tmp_path / "e2", progress=False)


def test_hard_linked_maps_are_decoded_once_and_scored_alike(dataset, tmp_path, monkeypatch):
    root, ep_file, agent, oracle = dataset
    copy = tmp_path / "data"
    shutil.copytree(root, copy)
    ep_file, oracle = copy / ep_file.relative_to(root), copy / oracle.relative_to(root)
    twin = copy / "soms" / "house_c" / "floor_0"
    twin.mkdir(parents=True)
    for name in ("som.h5", "variant_00.h5"):
        os.link(copy / "soms" / "house_a" / "floor_0" / name, twin / name)
    with gzip.open(ep_file, "rt") as f:
        eps = json.load(f)
    extra = json.loads(json.dumps(eps["episodes"][0]).replace("house_a", "house_c"))
    extra["episode_id"] = "ep4"
    eps["episodes"].append(extra)
    with gzip.open(ep_file, "wt") as f:
        json.dump(eps, f)
    shutil.copy(oracle / "ep0.npz", oracle / "ep4.npz")
    import somgen.evaluation.truth as truth_mod

    truth_mod.clear_caches()
    reads: list = []
    real = truth_mod.read_window_obstacles
    monkeypatch.setattr(truth_mod, "read_window_obstacles", lambda p, w: reads.append(p) or real(p, w))
    evaluate(oracle, ep_file, tmp_path / "out", progress=False)
    rows = {r["episode_id"]: r for r in _read_csv(tmp_path / "out" / "per_episode.csv")}
    assert {k: v for k, v in rows["ep4"].items() if k not in ("episode_id", "scene_id")} == \
           {k: v for k, v in rows["ep0"].items() if k not in ("episode_id", "scene_id")}
    assert len(reads) == 3             # house_a's two variants and house_b's one; house_c's links are house_a's


def test_an_interrupted_write_leaves_no_report_that_a_rerun_trusts(dataset, tmp_path, monkeypatch):
    """summary.json goes first and comes back last: killed between, the folder holds no complete report, and
    the re-run (without --overwrite) writes the same files as an uninterrupted run."""
    root, ep_file, agent, oracle = dataset
    evaluate(agent, ep_file, tmp_path / "clean", progress=False)
    evaluate(oracle, ep_file, tmp_path / "out", progress=False, runs={"agent": agent})
    import somgen.evaluation.report as report_mod
    import somgen.evaluation.run as run_mod

    def killed(*args, **kwargs):
        raise KeyboardInterrupt("killed mid-write")

    monkeypatch.setattr(report_mod, "write_curves", killed)
    with pytest.raises(KeyboardInterrupt):
        evaluate(agent, ep_file, tmp_path / "out", progress=False, overwrite=True)
    monkeypatch.undo()
    assert not (tmp_path / "out" / "summary.json").exists() and run_mod._finished(tmp_path / "out") is None
    evaluate(agent, ep_file, tmp_path / "out", progress=False)
    for name in ("per_episode.csv", "table.md", "curves.csv"):
        assert (tmp_path / "out" / name).read_bytes() == (tmp_path / "clean" / name).read_bytes(), name
    clean, out = (json.loads((tmp_path / d / "summary.json").read_text()) for d in ("clean", "out"))
    assert clean["runs"] == out["runs"] and clean["fingerprint"] == out["fingerprint"]


def test_every_prediction_form_gives_byte_identical_reports(dataset, tmp_path):
    """The same maps written as the agents write them (bit-packed), as older somgen agents did (bool finals),
    as bool, uint8 or float32: the same per_episode.csv, curves.csv and table.md bytes, and the same summary
    but for where the predictions are and their content hashes."""
    from predhelpers import prediction_forms
    from somgen.agent.run import _save_npz

    root, ep_file, _, _ = dataset
    rng = np.random.default_rng(11)
    folders: dict[str, Path] = {}
    for eid, shape in {"ep0": (10, 12), "ep1": (10, 12), "ep2": (8, 8), "ep3": (10, 12)}.items():
        forms = prediction_forms(rng.random(shape).astype(np.float32), rng.random(shape) < 0.6, np.array([0, 50, 90]),
                                 rng.random((3, *shape)).astype(np.float32), rng.random((3, *shape)) < 0.6)
        for i, (form, arrays) in enumerate(forms.items()):
            folders[form] = tmp_path / f"form{i}" / "agent"
            folders[form].mkdir(parents=True, exist_ok=True)
            _save_npz(folders[form] / f"{eid}.npz", arrays)
    outputs = {}
    for form, folder in folders.items():
        evaluate(folder, ep_file, folder.parent / "report", progress=False)
        summary = json.loads((folder.parent / "report" / "summary.json").read_text())
        del summary["fingerprint"], summary["runs"]["agent"]["predictions"]
        outputs[form] = [(folder.parent / "report" / n).read_bytes() for n in ("per_episode.csv", "curves.csv", "table.md")]
        outputs[form].append(json.dumps(summary, sort_keys=True).encode())
    first = outputs.pop("agents")
    assert b"ep3" in first[0] and first[1].count(b"\n") == 4  # four rows and three steps scored
    for form, got in outputs.items():
        assert got == first, form


def test_the_evaluator_imports_only_the_agents_sensor_and_simulator():
    """Spawned workers import ``somgen.evaluation.run``: it must not pull in the whole agent (``agent.run``, the
    depth camera, the planners, scipy.ndimage), about half of a worker's start-up; ``somgen.agent`` still exports
    its public pieces on first use."""
    import subprocess
    import sys

    code = ("import sys, somgen.evaluation.run; print(sorted(m for m in sys.modules if m.startswith('somgen.agent')), "
            "'scipy.ndimage' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["['somgen.agent',", "'somgen.agent.sensor',", "'somgen.agent.sim']", "False"]
    import somgen.agent
    from somgen.agent.run import world_from_soms
    from somgen.agent.sim import Simulator

    assert somgen.agent.world_from_soms is world_from_soms and somgen.agent.Simulator is Simulator
    assert all(getattr(somgen.agent, name) is not None for name in somgen.agent.__all__)
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        somgen.agent.nothing  # noqa: B018
