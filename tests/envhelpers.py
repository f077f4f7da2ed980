"""Fixtures for the learning tests: a one-room floor whose changes are known cell by cell, and episode files."""
from __future__ import annotations

import gzip
import json
import math
from pathlib import Path

import numpy as np

from somgen import MapGrid, write_som
from somgen.agent.gridworld import outdated_variant, rooms_som
from somgen.presets import load_preset
from somgen.som.container import SOM, VariantInfo

#: the one-room floor: a chair (4 x 4 cells) the outdated map lacks behind the agent, a table (3 x 3) that
#: is only in the outdated map on its right; both out of the first view, both within range
CHAIR = (slice(52, 56), slice(38, 42))
TABLE = (slice(38, 41), slice(54, 57))


def episode(eid: str, x: float, z: float, heading: float, som: str = "h/floor_0/som.h5",
            variant: str = "h/floor_0/variant_00.h5", budget: int = 1000) -> dict:
    """An episode dict of the Habitat schema that somgen writes."""
    return {"episode_id": eid, "scene_id": "gridworld/rooms.glb", "start_position": [x, 0.0, z],
            "start_rotation": [0.0, math.sin(heading / 2), 0.0, math.cos(heading / 2)], "goals": [],
            "info": {"floor": 0, "variant": 0, "som_path": som, "manipulated_map_path": variant,
                     "time_budget": budget}}


def write_episodes(path: Path, episodes: list[dict]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with gzip.open(path, "wt", encoding="utf-8") as f:
        json.dump({"episodes": episodes}, f)
    return path


def one_room(root: Path) -> Path:
    """A 4 m room (80 x 80 cells, walls 2 cells thick) with CHAIR in M* only and TABLE in M0 only."""
    preset = load_preset("mp3d")
    n = 80
    probs = np.zeros((n, n, len(preset)), np.float32)
    wall = np.zeros((n, n), bool)
    wall[:2], wall[-2:], wall[:, :2], wall[:, -2:] = True, True, True, True
    probs[wall, preset.index("wall")] = 1.0
    gt_probs, m0_probs = probs.copy(), probs.copy()
    gt_probs[(*CHAIR, preset.index("chair"))] = 1.0
    m0_probs[(*TABLE, preset.index("table"))] = 1.0
    grid = MapGrid.centred(0.0, 0.0, (n, n), 0.05)
    explorable = np.ones((n, n), bool)
    meta = {"floor_index": 0, "floor_height": 0.0, "scene_id": "gridworld/room.glb", "h_max": 1.5,
            "h_obstacle": 0.2, "source_sha256": "0" * 64}
    gt = SOM.from_probabilities(gt_probs, explorable, ~(gt_probs.sum(-1) > 0.5), grid, preset, meta)
    m0 = SOM.from_probabilities(m0_probs, explorable, ~(m0_probs.sum(-1) > 0.5), grid, preset, meta)
    m0.variant = VariantInfo(0, 0, "som.h5", [], gt.obstacles().astype(np.int8) - m0.obstacles().astype(np.int8))
    write_som(root / "room/floor_0/som.h5", gt)
    write_som(root / "room/floor_0/variant_00.h5", m0)
    return write_episodes(root / "room.json.gz", [episode("room", 0.0, 0.0, 0.0, "room/floor_0/som.h5",
                                                          "room/floor_0/variant_00.h5")])


def rooms(root: Path) -> Path:
    """Four 3 m rooms with furniture and an outdated variant (three changes); three episodes."""
    gt = rooms_som((140, 140), rooms=(2, 2), room_size=3.0, seed=4)
    write_som(root / "h/floor_0/som.h5", gt)
    write_som(root / "h/floor_0/variant_00.h5", outdated_variant(gt, seed=1))
    return write_episodes(root / "episodes.json.gz", [episode("0", -1.5, -1.5, 0.0), episode("1", 1.5, 1.5, 1.0),
                                                      episode("2", 1.4, -1.2, -2.0)])


def small_house(root: Path) -> Path:
    """A synthetic house with its mesh, SOM (coarse captures), one variant and its custom episodes: what the
    depth sensor needs."""
    from somgen import build_som, make_episodes, manipulate
    from somgen.scene.synth import synth_house

    synth_house(seed=3, out=root / "scene" / "house.glb")
    soms = build_som(root / "scene" / "house.glb", root / "soms", progress=False, lattice_step=1.0, width=48, height=48)
    manipulate(soms.paths[0], variants=1, seed=0, progress=False)
    return make_episodes("custom", root / "soms", root / "episodes.json.gz", progress=False)
