"""Depth-sensor episodes are byte-identical to those of the code before the speed work of issue 17
(stored digests of the prediction and the trajectory on a fixed seed): caching, preallocation and
skipped work must not change a single cell or pose. The packet engine's coherent traversal (issue 15)
moves a few cells where rays tie between coincident surfaces, so it has its own digests; the incoherent
traversal still gives the old ones."""
from __future__ import annotations

import hashlib

import numpy as np
import pytest

pytestmark = pytest.mark.slow


@pytest.fixture(autouse=True)
def _packets_are_auto():
    """The digests are of the packet engine, which the depth sensor gets through ``auto``: where ``auto`` picks
    another (a CUDA GPU, no C compiler) or none, skip. Asked when a test runs, not at collection."""
    from somgen.capture.engines import resolve
    from somgen.errors import SomgenError

    try:
        auto = resolve("auto")
    except SomgenError:
        auto = None
    if auto != "embree-packet":
        pytest.skip(f"auto is {auto} here, not the packet engine the digests are of")

#: (policy, pose, steps) -> (prediction digest, trajectory digest) with the packet engine's coherent traversal.
DIGESTS = {
    ("frontier", "oracle", 1000): ("cec1e642b5fbb1fc", "5b425bda41cc88f2"),
    ("frontier+prior", "oracle", 300): ("6f372c012fcc1eed", "0272631463f380dd"),
    ("frontier", "noisy", 300): ("fb0733bb7d9ffee7", "da16879cf23ad06f"),
}
#: The same, recorded before the speed work, which the incoherent traversal must still give.
INCOHERENT_DIGESTS = {
    ("frontier", "oracle", 1000): ("81fa4e6a925c394b", "5b425bda41cc88f2"),
    ("frontier+prior", "oracle", 300): ("292641d3857f81b3", "0272631463f380dd"),
    ("frontier", "noisy", 300): ("f8d97100f31639ef", "abcbfee159508606"),
}


def arrays_digest(arrays: dict) -> str:
    """sha256 of every array's name, dtype, shape and bytes, in name order (16 hex digits)."""
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}:{a.dtype.str}:{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()[:16]


def _house(root):
    """The synthetic house's world, depth sensor and a start in the middle of its navigable floor."""
    import somgen
    from somgen.agent.depth import depth_sensor
    from somgen.agent.run import _load_world
    from somgen.agent.sim import Pose

    mesh = somgen.synth_house(seed=0, out=root / "scenes" / "synth_0" / "synth_0.glb").path
    somgen.build_som(mesh, root / "soms", progress=False)
    som_path = root / "soms" / "synth_0" / "floor_0" / "som.h5"
    somgen.manipulate(som_path, variants=1, seed=0, progress=False)
    world = _load_world(str(som_path), str(som_path.parent / "variant_00.h5"))
    nav = np.argwhere(world.navigable & world.explorable)
    x, z = world.grid.cell_to_world(*nav[len(nav) // 2])
    return world, depth_sensor(mesh, som_path), Pose(float(x), float(z), 0.3)


@pytest.fixture(scope="module")
def house(tmp_path_factory):
    return _house(tmp_path_factory.mktemp("depth_identity"))


@pytest.mark.parametrize("policy, pose, steps", list(DIGESTS))
def test_depth_episode_is_byte_identical_to_the_recorded_one(house, policy, pose, steps):
    from somgen.agent.run import run_episode

    world, sensor, start = house
    prediction, trajectory = run_episode(world, start, policy, pose, steps, seed=0, depth=sensor)
    assert (arrays_digest(prediction), arrays_digest(trajectory)) == DIGESTS[(policy, pose, steps)]


@pytest.fixture(scope="module")
def incoherent_house(tmp_path_factory):
    """:func:`house` built and sensed with the packet engine's incoherent traversal (the sensor's caster
    keeps the traversal it was made with)."""
    from somgen.capture.engines import engine_class

    try:
        cls = engine_class("embree-packet")
    except (ImportError, OSError):
        pytest.skip("no packet engine here")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(cls, "coherent", False)
        return _house(tmp_path_factory.mktemp("depth_identity_incoherent"))


@pytest.mark.parametrize("policy, pose, steps", list(INCOHERENT_DIGESTS))
def test_the_incoherent_traversal_gives_the_episodes_of_before_the_speed_work(incoherent_house, policy, pose, steps):
    from somgen.agent.run import run_episode

    world, sensor, start = incoherent_house
    assert not sensor.caster.engine._coherent
    prediction, trajectory = run_episode(world, start, policy, pose, steps, seed=0, depth=sensor)
    assert (arrays_digest(prediction), arrays_digest(trajectory)) == INCOHERENT_DIGESTS[(policy, pose, steps)]
