"""manipulate on a real home: the Sweet Home 3D "Studio" example, imported and mapped with coarse captures."""
from __future__ import annotations

import numpy as np
import pytest

import somgen
from conftest import SWEETHOME
from somgen.manipulation.objects import find_objects
from somgen.manipulation.placement import PlacementConfig, keepout_mask
from test_manipulate import check_variant

CFG = PlacementConfig()


@pytest.fixture(scope="module")
def studio(tmp_path_factory, shared_data):
    from somgen.scene.sweethome3d import import_sweethome3d
    from somgen.som.build import build_som

    root = tmp_path_factory.mktemp("studio")
    glb = import_sweethome3d(SWEETHOME / "examples" / "Studio.xml", root / "scenes" / "Studio.glb",
                             resources=SWEETHOME / "resources", progress=False)
    (som,) = build_som(glb, root / "soms", lattice_step=1.0, width=64, height=64, progress=False)
    path = next((root / "soms").glob("*/floor_0/som.h5"))
    return som, somgen.manipulate(path, variants=10, seed=0, progress=False)


def test_real_home_variants_keep_every_invariant(studio):
    som, variants = studio
    objects = {o.key: o for o in find_objects(som)}
    movable = [o for o in objects.values() if o.action in ("removal", "displacement")]
    assert len(movable) >= 10
    band = keepout_mask(som.data, som.preset, CFG, 128, som.grid.resolution)
    cl = round(CFG.clearance_m / som.grid.resolution)
    moves = 0
    for i, v in enumerate(variants):
        assert np.array_equal(v.navigable, som.navigable)
        assert v.variant.diff.any()
        moves += check_variant(som, v, objects, band, cl)
        for w in variants[:i]:
            assert not np.array_equal(v.data, w.data)
    assert moves >= 3
