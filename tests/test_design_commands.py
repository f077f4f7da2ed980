"""The design's four commands, literally, in a fresh project folder (DESIGN.md's card):

    somgen build-som scene.glb
    somgen manipulate --variants 10
    somgen episodes --split test
    somgen evaluate predictions/

The paper's test split needs 14 Matterport3D scans; one is a synthetic house named like the scan and built
with the literal command, the other 13 scans' floors are small SOMs with known content written into the
project's data root (somgen-data/soms), as a user who built them earlier would have them.
"""
from __future__ import annotations

import gzip
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from somfactory import box_som
from somgen import write_som
from somgen.episodes.splits import load_split
from somgen.scene.synth import synth_house

SCENE = "2t7WUuJeko7"   # a test-split scan with one floor (0)


def somgen(cwd: Path, *args: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "SOMGEN_DATA_ROOT"}
    return subprocess.run([sys.executable, "-m", "somgen.cli", *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=900)


@pytest.mark.slow
def test_the_four_design_commands_as_written(tmp_path):
    synth_house(seed=3, out=tmp_path / f"{SCENE}.glb", name=SCENE)
    split = load_split("test")
    for spec in split.scans:
        if spec.scan == SCENE:
            continue
        for floor in spec.floors:
            som = box_som()
            som.meta.update(scene_id=f"mp3d/{spec.scan}/{spec.scan}.glb", floor_index=floor)
            write_som(tmp_path / "somgen-data" / "soms" / spec.scan / f"floor_{floor}" / "som.h5", som)

    r = somgen(tmp_path, "build-som", f"{SCENE}.glb")
    assert r.returncode == 0, r.stderr[-2000:]
    som = tmp_path / "somgen-data" / "soms" / SCENE / "floor_0" / "som.h5"
    assert som.is_file() and str(som.relative_to(tmp_path)) in r.stdout

    r = somgen(tmp_path, "manipulate", "--variants", "10")
    assert r.returncode == 0, r.stderr[-2000:]
    floors = sorted((tmp_path / "somgen-data" / "soms").glob("*/floor_*"))
    assert len(floors) == sum(len(s.floors) for s in split.scans)
    assert all(len(list(f.glob("variant_*.h5"))) == 10 for f in floors)

    r = somgen(tmp_path, "episodes", "--split", "test")
    assert r.returncode == 0, r.stderr[-2000:]
    episodes = tmp_path / "somgen-data" / "episodes" / "test.json.gz"
    data = json.loads(gzip.open(episodes).read())
    assert len(data["episodes"]) == split.num_episodes == 610

    r = somgen(tmp_path, "agent", "--episodes", str(episodes), "--policy", "random", "--steps", "5", "--jobs", "2",
               "--out", "predictions/")
    assert r.returncode == 0, r.stderr[-2000:]
    r = somgen(tmp_path, "evaluate", "predictions/")
    assert r.returncode == 0, r.stderr[-2000:]
    table = tmp_path / "predictions" / "evaluation" / "table.md"
    assert table.is_file() and "610 episodes" in table.read_text()
    # a second pass of the first command keeps what the same inputs made
    stamp = som.stat().st_mtime_ns
    r = somgen(tmp_path, "build-som", f"{SCENE}.glb")
    assert r.returncode == 0 and som.stat().st_mtime_ns == stamp, r.stderr[-2000:]


def test_defaults_are_printed_in_help(tmp_path):
    for command, default in (("build-som", "<data root>/soms"), ("manipulate", "./somgen-data"),
                             ("episodes", "<data root>/episodes/<split>.json.gz"), ("evaluate", "run.json records")):
        r = somgen(tmp_path, command, "--help")
        assert r.returncode == 0 and default in " ".join(r.stdout.split()), (command, r.stdout)


def test_manipulate_takes_folders_and_the_data_root(tmp_path):
    from somgen.project import soms_below

    root = tmp_path / "somgen-data"
    for scan in ("a", "b"):
        write_som(root / "soms" / scan / "floor_0" / "som.h5", box_som())
    (root / "soms" / "b" / "floor_0" / "variant_00.h5").write_bytes(b"")
    assert soms_below([], root) == [root / "soms" / "a" / "floor_0" / "som.h5"]
    assert soms_below([str(root / "soms")], root) == [root / "soms" / s / "floor_0" / "som.h5" for s in ("a", "b")]
    r = somgen(tmp_path / "somgen-data", "manipulate")
    assert r.returncode == 1 and "no som.h5 found" in r.stderr and len(r.stderr.strip().splitlines()) == 1
