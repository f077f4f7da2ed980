"""``somgen dataset``: the pipeline over several scenes, serial, in local processes and on a Dask LocalCluster,
with identical outputs; a bad scene is reported and the others are built; a killed Dask worker's task is retried."""
from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from cli_helpers import run_cli
from evidence import keep_evidence
from somgen.dataset import DatasetSettings, SceneSpec, build_dataset, read_manifest
from somgen.executors import open_executor
from somgen.scene.synth import synth_house
from somgen.stages import TasksFailed, run_tasks

SMALL = DatasetSettings(variants=2, seed=0, episodes_per_floor=10, lattice_step=1.0, image_size=40)


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    root = tmp_path_factory.mktemp("scenes")
    paths = [root / f"house{s}" / f"house{s}.glb" for s in (1, 2)]
    for seed, path in zip((1, 2), paths):
        synth_house(seed=seed, out=path)
    return [SceneSpec(path=str(p)) for p in paths]


def digests(root: Path) -> dict[str, str]:
    """sha256 of every SOM, variant and episode file under ``root``, by relative path."""
    files = sorted([*root.rglob("*.h5"), *root.rglob("*.json.gz")])
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() for p in files}


@pytest.fixture(scope="module")
def serial(scenes, tmp_path_factory):
    root = tmp_path_factory.mktemp("serial")
    manifest = build_dataset(scenes, root, SMALL, jobs=1, progress=False)
    return root, manifest


def test_serial_dataset_has_every_stage(serial):
    root, manifest = serial
    assert manifest["counts"]["scenes"] == 2 and manifest["counts"]["failed"] == 0
    floors = manifest["counts"]["floors"]
    assert floors == len(list((root / "soms").glob("*/floor_*/som.h5"))) >= 2
    assert manifest["counts"]["variants"] == 2 * floors
    assert manifest["counts"]["episodes"] == 10 * floors
    assert json.loads((root / "manifest.json").read_text()) == manifest
    for scene in manifest["scenes"]:
        assert scene["stages"] == {"build-som": "built", "manipulate": "built"}
        assert set(scene["fingerprints"]) == {os.path.relpath(p, root) for p in scene["soms"] + scene["variants"]}


def test_rerun_keeps_everything(serial, scenes):
    root, _ = serial
    before = digests(root)
    manifest = build_dataset(scenes, root, SMALL, jobs=1, progress=False)
    assert all(s["stages"] == {"build-som": "kept", "manipulate": "kept"} for s in manifest["scenes"])
    assert digests(root) == before


@pytest.fixture(scope="module")
def fresh_serial(scenes, tmp_path_factory):
    """The serial reference built in a new Python process (nothing left over from other tests in this one)."""
    root = tmp_path_factory.mktemp("fresh")
    code = ("import sys, json; from somgen.dataset import DatasetSettings, SceneSpec, build_dataset; "
            "build_dataset([SceneSpec(path=p) for p in json.loads(sys.argv[1])], sys.argv[2], "
            "DatasetSettings(**json.loads(sys.argv[3])), progress=False)")
    settings = {k: getattr(SMALL, k) for k in ("variants", "seed", "episodes_per_floor", "lattice_step", "image_size")}
    subprocess.run([sys.executable, "-c", code, json.dumps([s.path for s in scenes]), str(root), json.dumps(settings)],
                   check=True, capture_output=True, timeout=600)
    return root


def test_local_processes_give_identical_outputs(fresh_serial, scenes, tmp_path):
    build_dataset(scenes, tmp_path, SMALL, jobs=2, progress=False)
    assert digests(tmp_path) == digests(fresh_serial)


@pytest.mark.slow
def test_dask_local_cluster_gives_identical_outputs(fresh_serial, scenes, tmp_path):
    pytest.importorskip("distributed")
    build_dataset(scenes, tmp_path, SMALL, jobs=2, executor="dask", progress=False)
    if digests(tmp_path) != digests(fresh_serial):
        kept = keep_evidence(fresh_serial, tmp_path, "dask")
        pytest.fail(f"Dask outputs differ from the serial run: evidence in {kept} (diff.json)")


def _die_once(task: tuple[str, int]) -> int:
    """Kill this worker process the first time (a marker file remembers), then return the task's square."""
    marker, x = task
    if x == 3 and not os.path.exists(marker):
        Path(marker).write_text("died")
        os._exit(1)
    return x * x


@pytest.mark.slow
def test_a_killed_dask_worker_task_is_retried(tmp_path):
    pytest.importorskip("distributed")
    with open_executor("dask", jobs=2) as pool:
        out = run_tasks(_die_once, [(str(tmp_path / "marker"), x) for x in range(6)], executor=pool)
    assert out == [0, 1, 4, 9, 16, 25] and (tmp_path / "marker").read_text() == "died"


def test_a_bad_scene_is_reported_and_the_others_are_built(scenes, tmp_path):
    bad = tmp_path / "broken" / "broken.glb"
    bad.parent.mkdir()
    bad.write_bytes(b"glTF not really")
    with pytest.raises(TasksFailed, match="1 of 2 scenes failed: broken"):
        build_dataset([scenes[0], SceneSpec(path=str(bad))], tmp_path / "data", SMALL, progress=False)
    manifest = json.loads((tmp_path / "data" / "manifest.json").read_text())
    by_name = {s["scene"]: s for s in manifest["scenes"]}
    assert by_name["broken"]["stages"]["build-som"].startswith("failed: ")
    assert by_name["house1"]["stages"] == {"build-som": "built", "manipulate": "built"}
    assert manifest["counts"]["failed"] == 1 and manifest["counts"]["episodes"] > 0


def test_manifest_file_and_cli(scenes, tmp_path, capsys):
    spec = tmp_path / "scenes.yaml"
    spec.write_text("scenes:\n" + "".join(f"  - path: {s.path}\n    preset: mp3d\n" for s in scenes))
    assert [s.path for s in read_manifest(spec)] == [s.path for s in scenes]
    code, out, err = run_cli(capsys, "dataset", "--manifest", spec, "--data-root", tmp_path / "d", "--variants", "2",
                             "--lattice-step", "1.0", "--image-size", "40", "-q")
    assert code == 0, err
    assert (tmp_path / "d" / "manifest.json").is_file() and (tmp_path / "d" / "episodes" / "custom.json.gz").is_file()
    bad = tmp_path / "bad.yaml"
    bad.write_text("scenes:\n  - path: a.glb\n    colour: red\n")
    code, _, err = run_cli(capsys, "dataset", "--manifest", bad, "--data-root", tmp_path / "e")
    assert code == 1 and "unknown key(s) colour" in err and len(err.strip().splitlines()) == 1
    code, _, err = run_cli(capsys, "dataset", str(tmp_path / "nothing*.glb"), "--data-root", tmp_path / "f")
    assert code == 1 and "matches no scene file" in err
