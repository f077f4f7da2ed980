"""Every path convention of somgen's outputs, in one place (the pipeline, read top to bottom)::

    <out>/<scene>/build_report.json               build-som: what was read, found, cast, timed
    <out>/<scene>/floor_<k>/som.h5                build-som: one SOM per floor
    <floor>/variant_<XX>.h5                       manipulate: outdated variants beside (or under --out)
    <floor>/manipulate_summary.json               manipulate: the floor's changes
    data/datasets/spot_the_difference/<dataset>/v1/<split>/<split>.json.gz   episodes (habitat layout)
        ... /<split>/content/<scene>.json.gz                              (content layout)
    <pred>/run.json                               agent: the settings of a predictions folder
    <pred>/<episode_id>.npz                       agent: one predicted map per episode
    <pred>/trajectories/<episode_id>.npz          agent: the poses and actions of an episode
    <report>/per_episode.csv, summary.json, table.md [, curves.csv, curves.png]   evaluate

Stages build their paths with these functions and return what they wrote, so the CLI prints real paths.
"""
from __future__ import annotations

import os
import re
from pathlib import Path

SOM_NAME = "som.h5"
BUILD_REPORT_NAME = "build_report.json"
MANIPULATE_SUMMARY_NAME = "manipulate_summary.json"
RUN_NAME = "run.json"
TRAJECTORIES_DIR = "trajectories"
CONTENT_DIR = "content"
#: Default root of written datasets, habitat style: ``<root>/<dataset>/v1/<split>/<split>.json.gz``.
DATASETS_ROOT = Path("data/datasets/spot_the_difference")
FLOOR_DIR_RE = re.compile(r"^floor_(\d+)$")
VARIANT_RE = re.compile(r"variant_(\d{2,})\.h5$")


def scene_dir(out_dir: str | os.PathLike, scene: str) -> Path:
    """``<out>/<scene>``: the folder of one scene's floors and build report."""
    return Path(out_dir) / scene


def floor_dir(out_dir: str | os.PathLike, scene: str, floor_index: int) -> Path:
    """``<out>/<scene>/floor_<k>``."""
    return scene_dir(out_dir, scene) / f"floor_{int(floor_index)}"


def som_path(out_dir: str | os.PathLike, scene: str, floor_index: int) -> Path:
    """``<out>/<scene>/floor_<k>/som.h5``: where build-som writes the SOM of one floor."""
    return floor_dir(out_dir, scene, floor_index) / SOM_NAME


def build_report_path(out_dir: str | os.PathLike, scene: str) -> Path:
    """``<out>/<scene>/build_report.json``."""
    return scene_dir(out_dir, scene) / BUILD_REPORT_NAME


def variant_name(k: int) -> str:
    """File name of variant ``k`` of a floor: ``variant_00.h5`` ..."""
    return f"variant_{int(k):02d}.h5"


def variant_path(floor_folder: str | os.PathLike, k: int) -> Path:
    """``<floor>/variant_<XX>.h5``."""
    return Path(floor_folder) / variant_name(k)


def manipulate_summary_path(floor_folder: str | os.PathLike) -> Path:
    """``<floor>/manipulate_summary.json``."""
    return Path(floor_folder) / MANIPULATE_SUMMARY_NAME


def default_episodes_path(dataset: str, folder: str) -> Path:
    """``data/datasets/spot_the_difference/<dataset>/v1/<split>/<split>.json.gz`` (relative to the cwd)."""
    return DATASETS_ROOT / dataset / "v1" / folder / f"{folder}.json.gz"


def content_dir(episodes_file: str | os.PathLike) -> Path:
    """The ``content/`` folder of a split file's content layout."""
    return Path(episodes_file).parent / CONTENT_DIR


def prediction_path(pred_dir: str | os.PathLike, episode_id: str) -> Path:
    """``<pred>/<episode_id>.npz``: the predicted map of one episode."""
    return Path(pred_dir) / f"{episode_id}.npz"


def trajectory_path(pred_dir: str | os.PathLike, episode_id: str) -> Path:
    """``<pred>/trajectories/<episode_id>.npz``."""
    return Path(pred_dir) / TRAJECTORIES_DIR / f"{episode_id}.npz"


def run_settings_path(pred_dir: str | os.PathLike) -> Path:
    """``<pred>/run.json``."""
    return Path(pred_dir) / RUN_NAME
