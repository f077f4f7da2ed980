"""habitat-lab's own loaders read somgen's episode files: positions, rotations and info round-trip.

habitat-lab 0.3.320260507 pins ``numpy==1.26.4`` and pulls ``opencv-python``, which would break this
environment (numpy 2, opencv-python-headless 5), and importing it needs ``habitat_sim``, ``magnum`` and
``corrade``, which have no wheels. So habitat-lab and its pure dependencies are installed once with
``pip --no-deps --target`` into a cache folder (about 15 s; ``SOMGEN_HABITAT_SITE`` names a
pre-installed one), and habitat runs in a subprocess whose ``PYTHONPATH`` is that folder plus the
class-based stand-ins in ``tests/stubs/``. The loaders then run for real.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from somgen import make_episodes
from somgen.episodes.io import read_episodes

from test_episodes import floor_navigable, write_floor

pytestmark = [pytest.mark.habitat, pytest.mark.slow]

REPO = Path(__file__).resolve().parents[1]
STUBS = Path(__file__).resolve().parent / "stubs"
#: habitat-lab and the dependencies its import chain needs, pinned; numpy, scipy, attrs, tqdm and
#: imageio come from this environment. opencv 4 because habitat's maps module breaks on opencv 5.
HABITAT_REQUIREMENTS = [
    "habitat-lab==0.3.320260507", "gym==0.23.0", "gym-notices==0.1.0", "cloudpickle==3.1.3",
    "omegaconf==2.3.1", "hydra-core==1.3.8", "antlr4-python3-runtime==4.9.3", "numpy-quaternion==2024.0.13",
    "numba==0.68.1", "llvmlite==0.50.0", "opencv-python-headless==4.12.0.88",
]
SITE_NAME = f"habitat-site-py{sys.version_info[0]}{sys.version_info[1]}-0.3.320260507"


@pytest.fixture(scope="session")
def habitat_site() -> Path:
    """A folder with habitat-lab importable (installed on first use)."""
    if os.environ.get("SOMGEN_HABITAT_SITE"):
        site = Path(os.environ["SOMGEN_HABITAT_SITE"])
        if not (site / "habitat" / "__init__.py").is_file():
            pytest.fail(f"SOMGEN_HABITAT_SITE={site} holds no habitat package")
        return site
    site = REPO / ".pytest_cache" / SITE_NAME
    if (site / "habitat" / "__init__.py").is_file():
        return site
    site.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{SITE_NAME}.", dir=site.parent))
    result = subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--target", str(tmp),
                             *HABITAT_REQUIREMENTS], capture_output=True, text=True, timeout=600)
    if result.returncode != 0:
        shutil.rmtree(tmp, ignore_errors=True)
        pytest.fail(f"installing habitat-lab failed (needs PyPI; or set SOMGEN_HABITAT_SITE):\n{result.stderr[-2000:]}")
    try:
        os.replace(tmp, site)
    except OSError:  # another worker installed it first
        shutil.rmtree(tmp, ignore_errors=True)
    return site


def run_habitat(site: Path, script: str, *args: str) -> object:
    """Run ``script`` with habitat importable; it prints one JSON value, returned here."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(site), str(STUBS)]), PYTHONWARNINGS="ignore")
    result = subprocess.run([sys.executable, "-c", script, *args], capture_output=True, text=True, env=env,
                            timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    return json.loads(result.stdout.strip().splitlines()[-1])


FROM_JSON = r"""
import gzip, json, sys
import numpy as np
from habitat.datasets.pointnav.pointnav_dataset import PointNavDatasetV1
from habitat.tasks.nav.nav import NavigationEpisode
from habitat.utils.geometry_utils import quaternion_from_coeff, quaternion_rotate_vector

with gzip.open(sys.argv[1], "rt") as f:
    text = f.read()
dataset = PointNavDatasetV1()
dataset.from_json(text)
out = []
for ep in dataset.episodes:
    assert type(ep) is NavigationEpisode
    forward = quaternion_rotate_vector(quaternion_from_coeff(ep.start_rotation), np.array([0.0, 0.0, -1.0]))
    out.append({"episode_id": ep.episode_id, "scene_id": ep.scene_id, "start_position": ep.start_position,
                "start_rotation": ep.start_rotation, "goals": ep.goals, "info": ep.info,
                "forward": forward.tolist()})
print(json.dumps(out))
"""

FROM_CONFIG = r"""
import json, sys
import habitat
from habitat.config.default_structured_configs import DatasetConfig
from habitat.datasets.pointnav.pointnav_dataset import PointNavDatasetV1
from omegaconf import OmegaConf

data_path, scenes_dir, only = sys.argv[1], sys.argv[2], sys.argv[3]
result = {}
for key, scenes in (("all", ["*"]), ("only", [only])):
    cfg = OmegaConf.structured(DatasetConfig(type="PointNav-v1", split="val", data_path=data_path,
                                             scenes_dir=scenes_dir, content_scenes=scenes))
    dataset = habitat.make_dataset("PointNav-v1", config=cfg)
    result[key] = [[e.episode_id, e.scene_id, e.start_position, e.info["variant"]] for e in dataset.episodes]
result["scenes"] = PointNavDatasetV1.get_scenes_to_load(cfg)
print(json.dumps(result))
"""


@pytest.fixture(scope="module")
def soms(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("soms")
    write_floor(root, "alpha", 0, floor_navigable(seed=1))
    write_floor(root, "alpha", 1, floor_navigable(seed=2))
    write_floor(root, "beta", 0, floor_navigable(seed=3), height=-1.5)
    return root


def test_from_json_round_trip(habitat_site, soms, tmp_path):
    import numpy as np

    out = make_episodes("custom", soms, tmp_path / "val.json.gz", episodes_per_floor=20, seed=3, progress=False)
    ours = read_episodes(out)
    loaded = run_habitat(habitat_site, FROM_JSON, str(out))
    assert len(loaded) == len(ours) == 60
    for mine, theirs in zip(ours, loaded):
        forward = theirs.pop("forward")
        assert theirs == mine   # ids, scene, positions, rotations, goals and info unchanged
        t = mine["info"]["heading"]
        np.testing.assert_allclose(forward, [-np.sin(t), 0.0, -np.cos(t)], atol=1e-6)


def test_config_driven_loading_of_content_layout(habitat_site, soms, tmp_path):
    data = tmp_path / "data" / "datasets" / "spot_the_difference" / "custom" / "v1"
    out = make_episodes("custom", soms, data / "val" / "val.json.gz", episodes_per_floor=10, seed=1,
                        content=True, progress=False)
    ours = read_episodes(out)
    scenes_dir = tmp_path / "scene_datasets"
    scenes_dir.mkdir()
    template = str(data / "{split}" / "{split}.json.gz")
    loaded = run_habitat(habitat_site, FROM_CONFIG, template, str(scenes_dir), "beta")
    assert loaded["scenes"] == ["alpha", "beta"]
    episodes = loaded["all"]
    assert [e[0] for e in episodes] == [e["episode_id"] for e in ours]
    assert [e[1] for e in episodes] == [os.path.join(str(scenes_dir), e["scene_id"]) for e in ours]
    assert [e[2] for e in episodes] == [e["start_position"] for e in ours]
    assert [e[3] for e in episodes] == [e["info"]["variant"] for e in ours]
    # content_scenes picks per-scene files, as habitat's trainers do
    assert [e[0] for e in loaded["only"]] == [e["episode_id"] for e in ours if e["info"]["scene"] == "beta"]
