"""The baseline agents on a real Sweet Home 3D home (2BedroomApartment): imported, built and manipulated."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import SWEETHOME
from somgen import build_som, import_sweethome3d, manipulate, read_som
from somgen.agent.run import run_episode, world_from_soms
from somgen.agent.sim import Pose, Simulator


@pytest.fixture(scope="module")
def home(tmp_path_factory, shared_data):
    root = tmp_path_factory.mktemp("sh3d_agent")
    glb = import_sweethome3d(SWEETHOME / "examples" / "2BedroomApartment.xml", root / "scenes" / "home.glb",
                             progress=False)
    build_som(glb, root / "soms", progress=False)
    som_file = root / "soms" / "home" / "floor_0" / "som.h5"
    manipulate(som_file, variants=1, seed=0, progress=False)
    gt, m0 = read_som(som_file), read_som(som_file.parent / "variant_00.h5")
    world = world_from_soms(gt, m0)
    sim = Simulator(world.obstacles, world.explorable, gt.grid, navigable=world.navigable)
    # a start deep inside the navigable floor: the navigable cell farthest from any obstacle
    from scipy import ndimage

    free = gt.navigable & ~sim.blocked
    r, c = np.unravel_index(int(np.argmax(ndimage.distance_transform_edt(free))), free.shape)
    x, z = gt.grid.cell_to_world(r, c)
    return gt, m0, world, Pose(float(x), float(z), 0.0)


def test_frontier_sees_more_of_a_real_home_than_random(home):
    gt, _, world, start = home
    e = gt.explorable
    f, _ = run_episode(world, start, "frontier", "oracle", 300, seed=0)
    r, _ = run_episode(world, start, "random", "oracle", 300, seed=0)
    fs = (f["seen"] & e).sum() / e.sum()
    rs = (r["seen"] & e).sum() / e.sum()
    assert fs > rs + 0.1


def test_oracle_map_of_a_real_home_is_the_truth_where_seen(home):
    gt, m0, world, start = home
    pred, traj = run_episode(world, start, "frontier+prior", "oracle", 300, seed=0)
    seen = pred["seen"]
    assert seen.sum() > 1000
    np.testing.assert_array_equal((pred["occupancy"] > 0.5)[seen], gt.obstacles()[seen])
    np.testing.assert_array_equal(pred["occupancy"][~seen], m0.occupancy()[~seen])
    sim = Simulator(world.obstacles, world.explorable, gt.grid, navigable=world.navigable)
    assert sim.is_free(traj["true_pose"][:, 0], traj["true_pose"][:, 1]).all()
