"""The one disk kernel (somgen.kernels): one rule of what a radius in cells means, used by every caller."""
from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np
import pytest

import somgen
from somgen import kernels
from somgen.kernels import HALF_DIAGONAL, disk

#: Cells with centre within r of the middle cell's centre (Gauss's circle problem: integer points in a disk).
GAUSS = {0: 1, 1: 5, 2: 13, 3: 29, 4: 49, 5: 81, 10: 317}


@pytest.mark.parametrize("r", sorted(GAUSS))
def test_disk_counts_the_cells_whose_centre_lies_within_the_radius(r):
    k = disk(r)
    assert k.shape == (2 * r + 1, 2 * r + 1) and k.dtype == np.uint8
    assert int(k.sum()) == GAUSS[r]
    np.testing.assert_array_equal(k, k.T)
    np.testing.assert_array_equal(k, k[::-1])


def test_a_radius_in_metres_is_metres_over_resolution_without_rounding():
    assert int(disk(0.1 / 0.05).sum()) == 13           # the 0.1 m: 13 cells everywhere now
    assert int(disk(0.15 / 0.05).sum()) == 29          # 2.9999999999999996 counts as 3
    assert disk(1.5).shape == (5, 5) and int(disk(1.5).sum()) == 9
    assert disk(0).tolist() == [[1]] and disk(-1).tolist() == [[1]]


def test_every_former_kernel_is_the_one_disk():
    from somgen.agent import sim
    from somgen.episodes import sample
    from somgen.manipulation import placement
    from somgen.scene import indoor, navigable
    from somgen.scene.synth import furnish

    for module in (placement, navigable, indoor, furnish):
        assert module.disk is kernels.disk, module.__name__
    assert sim.disk_kernel is kernels.disk and sample.disc is kernels.disk


@pytest.mark.parametrize("metres", [0.05, 0.1, 0.15, 0.2, 0.3])
def test_the_callers_kernels_have_the_same_cells_for_a_radius(metres):
    """Before: 13, 13, 21, 21 and 17 cells for 0.1 m at 5 cm (episodes, agents, placement, navigable, synth)."""
    from somgen.agent.sim import inflate
    from somgen.manipulation.placement import PlacementConfig, Workspace, grown_footprint
    from somgen.scene.navigable import clearance_kernel

    res = 0.05
    r = metres / res
    want = int(disk(r).sum())
    n = int(round(r))
    one = np.zeros((2 * n + 3, 2 * n + 3), bool)
    one[n + 1, n + 1] = True
    assert int(inflate(one, r).sum()) == want                                   # agents' body
    assert int(grown_footprint(np.ones((1, 1), bool), n).sum()) == want          # placement clearance
    data = np.zeros((8, 8, 2), np.uint8)
    placer = Workspace(data, 1, np.zeros((8, 8), bool), PlacementConfig(agent_radius_m=metres), res)
    assert int(placer._agent.sum()) == want                                      # placement's agent
    # navigable: the same disk, grown by the half diagonal a geometry point may lie from its cell's centre
    np.testing.assert_array_equal(clearance_kernel(r), disk(r + HALF_DIAGONAL))


def test_indoor_margin_is_the_one_disk(monkeypatch):
    """The ceiling mask grows by INDOOR_MARGIN with the one disk (it was OpenCV's 17-cell ellipse at 0.1 m)."""
    from somgen.scene import indoor

    heights = np.full((80, 80), np.inf)
    heights[10:70, 10:70] = 2.5          # 9 m2 covered at 5 cm: the ceiling rule
    got = indoor.indoor_from(heights, np.zeros((80, 80), bool), 0.05)
    covered = np.isfinite(heights).astype(np.uint8)
    r = int(np.ceil(indoor.INDOOR_MARGIN / 0.05))
    np.testing.assert_array_equal(got, cv2.dilate(covered, disk(r)).astype(bool))
    assert int(got.sum()) == 60 * 60 + 4 * 60 * 2 + 4   # 2 cells out along the sides, 1 diagonal cell per corner
    calls: list[float] = []
    monkeypatch.setattr(indoor, "disk", lambda radius: calls.append(radius) or kernels.disk(radius))
    indoor.indoor_from(heights, np.zeros((80, 80), bool), 0.05)
    assert calls == [r]


def test_no_other_kernel_is_built_in_the_package():
    """Keeps it so: no OpenCV ellipse/structuring element and no hand-made disk outside kernels.py."""
    root = Path(somgen.__file__).parent
    pattern = re.compile(r"getStructuringElement|MORPH_ELLIPSE|mgrid\[-")
    found = [f"{p.relative_to(root)}:{i}" for p in root.rglob("*.py") if p.name != "kernels.py" or p.parent != root
             for i, line in enumerate(p.read_text().splitlines(), 1) if pattern.search(line)]
    assert found == []
