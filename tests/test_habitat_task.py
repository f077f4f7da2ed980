"""somgen.habitat and the published datasets' layouts, with habitat-lab's own code (simulator stubbed).

Uses the habitat-lab install of test_episodes_habitat (``.pytest_cache`` or ``SOMGEN_HABITAT_SITE``).
"""
from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from somfactory import box_som
from test_episodes_habitat import REPO, STUBS, habitat_site  # noqa: F401  (fixture)

from somgen import build_som, evaluate, make_episodes, write_som
from somgen.episodes.io import read_episodes
from somgen.scene.synth import synth_house
from somgen.som.container import VariantInfo
from somgen.som.io import read_som

pytestmark = pytest.mark.habitat

FAST = {"lattice_step": 1.0, "headings": (0, 90, 180), "width": 32, "height": 32, "progress": False}


def run_in(site: Path, cwd: Path, script: str, *args: str) -> object:
    """Run ``script`` in ``cwd`` with habitat and somgen importable; it prints one JSON value."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO / "src"), str(site), str(STUBS)]),
               PYTHONWARNINGS="ignore")
    result = subprocess.run([sys.executable, "-c", script, *args], capture_output=True, text=True, env=env,
                            cwd=cwd, timeout=300, check=False)
    assert result.returncode == 0, result.stderr[-3000:]
    return json.loads(result.stdout.strip().splitlines()[-1])


def plain_variants(floor_dir: Path, n: int = 10) -> None:
    """Variant files that equal their SOM (enough for episode files)."""
    som = read_som(floor_dir / "som.h5")
    for k in range(n):
        v = som.copy()
        v.variant = VariantInfo(k, 0, "som.h5", [], np.zeros(som.shape, np.int8))
        write_som(floor_dir / f"variant_{k:02d}.h5", v)


@pytest.fixture(scope="module")
def published(tmp_path_factory) -> Path:
    """A synthetic house copied into habitat's data/scene_datasets layouts of MP3D, HM3D and Gibson."""
    tmp = tmp_path_factory.mktemp("published")
    house = synth_house(seed=3, out=tmp / "src" / "h.glb")
    root = tmp / "data" / "scene_datasets"
    places = {root / "mp3d" / "h": [house.mp3d_glb, house.mp3d_ply, house.mp3d_house],
              root / "hm3d" / "val" / "00007-h": [house.hm3d_basis, house.hm3d_glb, house.hm3d_txt],
              root / "gibson": [house.gibson_glb, house.gibson_ply, house.gibson_scn]}
    for folder, files in places.items():
        folder.mkdir(parents=True)
        for f in files:
            shutil.copy(f, folder / f.name)
    (root / "hm3d" / "hm3d_annotated_basis.scene_dataset_config.json").write_text("{}")
    return tmp


SCENES = {"mp3d": "mp3d/h/h.glb", "hm3d": "hm3d/val/00007-h/h.basis.glb", "gibson": "gibson/h.glb"}
INPUTS = {"mp3d": "mp3d/h/h.glb", "hm3d": "hm3d/val/00007-h/h.basis.glb", "gibson": "gibson/h_semantic.ply"}

LOAD = r"""
import json, os, sys
import habitat
import somgen.habitat
from habitat.config.default_structured_configs import DatasetConfig
from omegaconf import OmegaConf

out = []
for path in sys.argv[1:]:
    cfg = OmegaConf.structured(DatasetConfig(type="SpotTheDifference-v1", split="val", data_path=path,
                                             scenes_dir="data/scene_datasets"))
    dataset = habitat.make_dataset("SpotTheDifference-v1", config=cfg)
    out.append([[e.scene_id, e.scene_dataset_config, e.info["som_path"], [g.position for g in e.goals]]
                for e in dataset.episodes])
print(json.dumps(out))
"""


@pytest.mark.slow
def test_scene_id_resolves_under_data_scene_datasets(habitat_site, published, tmp_path):  # noqa: F811
    """MP3D, HM3D (basis + semantic files) and Gibson inputs in habitat's layout: habitat-lab's loader joins
    scene_id to data/scene_datasets and lands on the fixture mesh (HM3D also on its scene_dataset_config)."""
    files = {}
    for form, scene_id in SCENES.items():
        scene = published / "data" / "scene_datasets" / INPUTS[form]
        soms = tmp_path / form / "soms"
        built = build_som(scene, soms, **FAST)
        assert built[0].meta["scene_id"] == scene_id
        plain_variants(soms / "h" / "floor_0")
        files[form] = make_episodes("custom", soms, tmp_path / form / "val.json.gz", seed=1, progress=False,
                                    pointnav_goal=form == "mp3d")
    loaded = run_in(habitat_site, published, LOAD, *(str(files[f]) for f in SCENES))
    for form, episodes in zip(SCENES, loaded):
        assert len(episodes) == 10
        for scene_id, config, som_path, goals in episodes:
            assert scene_id == os.path.join("data/scene_datasets", SCENES[form])
            assert (published / scene_id).is_file()   # habitat's path is the fixture's mesh
            if form == "hm3d":
                assert config == "data/scene_datasets/hm3d/hm3d_annotated_basis.scene_dataset_config.json"
                assert (published / config).is_file()
            else:
                assert config == "default"
            assert os.path.samefile(som_path, tmp_path / form / "soms" / "h" / "floor_0" / "som.h5")
        goals = [g for *_, g in episodes]
        if form == "mp3d":  # the PointNav compatibility goal is the start, so goals[0] exists
            assert goals == [[e["start_position"]] for e in read_episodes(files[form])]
        else:
            assert all(g == [] for g in goals)


MEASURE = r"""
import json, sys
import numpy as np
import habitat
import somgen.habitat
from somgen.evaluation.predictions import read_prediction
from somgen.habitat.measures import MEASURES
from somgen.habitat.task import PredictionHolder
from habitat.core.registry import registry
from habitat.config.default_structured_configs import DatasetConfig
from omegaconf import OmegaConf

cfg = OmegaConf.structured(DatasetConfig(type="SpotTheDifference-v1", split="val", data_path=sys.argv[1]))
dataset = habitat.make_dataset("SpotTheDifference-v1", config=cfg)
out = {}
for ep in dataset.episodes:
    task = PredictionHolder()
    measures = [registry.get_measure(name)(sim=None, config=None, task=task) for name in MEASURES]
    for m in measures:
        m.reset_metric(episode=ep, task=task)
    before = [m.get_metric() for m in measures]
    pred = read_prediction(f"{sys.argv[2]}/{ep.episode_id}.npz", (int(sys.argv[3]), int(sys.argv[4])), ep.episode_id)
    task.set_prediction(pred.occupancy, pred.seen)
    for m in measures:
        m.update_metric(episode=ep, task=task)
    out[ep.episode_id] = {"before": before, **{m.uuid: m.get_metric() for m in measures}}
# the registered task forgets the previous episode's map on reset (NavigationTask.reset needs a simulator)
from habitat.tasks.nav.nav import NavigationTask
NavigationTask.reset = lambda self, episode: "navigation reset"
task = registry.get_task("SpotTheDifference-v0").__new__(registry.get_task("SpotTheDifference-v0"))
task.set_prediction(np.zeros((2, 2)), np.zeros((2, 2), bool))
print(json.dumps({"measures": out, "task": [task.reset(ep), task.prediction is None]}))
"""


@pytest.mark.slow
def test_measures_equal_the_evaluator(habitat_site, tmp_path):  # noqa: F811
    root = tmp_path / "soms"
    floor = root / "box" / "floor_0"
    floor.mkdir(parents=True)
    som = box_som()
    write_som(floor / "som.h5", som)
    rng = np.random.default_rng(0)
    obstacles = som.obstacles()
    for k in range(10):   # each variant drops a different random set of obstacle cells and adds some
        v = som.copy()
        drop = obstacles & (rng.random(som.shape) < 0.3)
        add = som.explorable & ~obstacles & (rng.random(som.shape) < 0.05)
        v.data[drop] = 0
        v.data[add, som.preset.index("chair")] = 255
        v.variant = VariantInfo(k, 0, "som.h5", [], (obstacles.astype(np.int8) - v.obstacles().astype(np.int8)))
        write_som(floor / f"variant_{k:02d}.h5", v)
    eps_file = make_episodes("custom", root, tmp_path / "ep" / "val.json.gz", seed=0, progress=False)
    preds = tmp_path / "preds"
    preds.mkdir()
    for ep in read_episodes(eps_file):
        np.savez(preds / f"{ep['episode_id']}.npz", occupancy=rng.random(som.shape).astype(np.float32),
                 seen=rng.random(som.shape) < 0.7)
    evaluate(preds, eps_file, tmp_path / "eval", data_root=root, progress=False)
    with open(tmp_path / "eval" / "per_episode.csv") as f:
        rows = {r["episode_id"]: r for r in csv.DictReader(f)}
    result = run_in(habitat_site, tmp_path, MEASURE, str(eps_file), str(preds), *(str(n) for n in som.shape))
    assert result["task"] == ["navigation reset", True]
    got = result["measures"]
    assert set(got) == set(rows) and len(got) == 10
    for eid, values in got.items():
        assert values.pop("before") == [0.0] * 9
        for uuid, value in values.items():
            assert value == pytest.approx(float(rows[eid][uuid.removeprefix("spot_")]), abs=6e-7), (eid, uuid)  # CSV keeps 6 decimals
    assert any(v["spot_iou"] > 0 for v in got.values())


CONFIG = r"""
import json, sys
import habitat
import somgen.habitat
from habitat.core.registry import registry

result = []
for config in sys.argv[2:]:
  cfg = habitat.get_config(config, overrides=[f"habitat.dataset.data_path={sys.argv[1]}",
                           "habitat.task.lab_sensors.outdated_map_sensor.height=60",
                           "habitat.task.lab_sensors.outdated_map_sensor.width=80"])
  task = cfg.habitat.task
  dataset = habitat.make_dataset(cfg.habitat.dataset.type, config=cfg.habitat.dataset)
  ep = dataset.episodes[0]
  sensor = registry.get_sensor(task.lab_sensors.outdated_map_sensor.type)(sim=None, config=task.lab_sensors.outdated_map_sensor)
  obs = sensor.get_observation(episode=ep)
  result.append({"task": task.type, "success": task.success_measure, "dataset": cfg.habitat.dataset.type,
                 "measures": {k: v.type for k, v in task.measurements.items()},
                 "registered": [registry.get_measure(v.type) is not None for v in task.measurements.values()],
                 "task_class": registry.get_task(task.type).__name__, "episodes": len(dataset.episodes),
                 "obs": [list(obs.shape), float(obs.sum())], "sensor_uuid": sensor.uuid})
print(json.dumps(result))
"""


@pytest.mark.slow
def test_yaml_config_names_the_task_and_loads(habitat_site, tmp_path):  # noqa: F811
    """The packaged example config and a user's own YAML naming the config nodes compose with
    habitat.get_config, name the registered task, dataset, measures and sensor, and the sensor reads M0."""
    root = tmp_path / "soms"
    floor = root / "box" / "floor_0"
    floor.mkdir(parents=True)
    som = box_som()
    write_som(floor / "som.h5", som)
    plain_variants(floor)
    eps_file = make_episodes("custom", root, tmp_path / "val.json.gz", seed=0, progress=False)
    packaged = REPO / "src" / "somgen" / "habitat" / "configs" / "spot_the_difference.yaml"
    user = tmp_path / "my_task.yaml"
    user.write_text("# @package _global_\ndefaults:\n  - /habitat: habitat_config_base\n"
                    "  - /habitat/task: spot_the_difference\n  - /habitat/dataset/spot_the_difference: mp3d\n"
                    "  - /habitat/simulator/sensor_setups@habitat.simulator.agents.main_agent: rgbd_agent\n"
                    "  - _self_\nhabitat:\n  task:\n    type: SpotTheDifference-v0\n")
    for got in run_in(habitat_site, tmp_path, CONFIG, str(eps_file), str(packaged), str(user)):
        assert got["task"] == "SpotTheDifference-v0" and got["task_class"] == "SpotTheDifferenceTask"
        assert got["dataset"] == "SpotTheDifference-v1" and got["episodes"] == 10
        assert got["success"] == "spot_iou" and all(got["registered"])
        assert got["measures"] == {"spot_seen": "SpotSeen", "spot_acc": "SpotAcc", "spot_iou_plus": "SpotIoUPlus",
                                   "spot_iou_minus": "SpotIoUMinus", "spot_iou": "SpotIoU", "spot_macc": "SpotMAcc",
                                   "spot_miou_plus": "SpotMIoUPlus", "spot_miou_minus": "SpotMIoUMinus",
                                   "spot_miou": "SpotMIoU"}
        assert got["sensor_uuid"] == "outdated_map"
        assert got["obs"] == [[60, 80], pytest.approx(float(som.occupancy().sum()), rel=1e-5)]
