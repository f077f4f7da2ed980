"""manipulate on a real home: the Sweet Home 3D "Studio" example, imported and mapped with coarse captures."""
from __future__ import annotations

import numpy as np
import pytest

import somgen
from conftest import SWEETHOME
from somgen.manipulate.objects import find_objects
from somgen.manipulate.placement import PlacementConfig, grown_footprint, keepout_mask
from somgen.som.container import obstacle_mask as obstacles
from test_manipulate import replay, split_pieces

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
    C = som.num_classes
    objects = {o.key: o for o in find_objects(som)}
    movable = [o for o in objects.values() if o.action in ("removal", "displacement")]
    assert len(movable) >= 10
    no_op = som.preset.channels_with_action("no_op", "empty") + [C]
    band = keepout_mask(som.data, som.preset, CFG, 128, som.grid.resolution)
    cl = round(CFG.clearance_m / som.grid.resolution)
    occ0 = som.occupancy() > 0.5
    moves = 0
    for i, v in enumerate(variants):
        assert np.array_equal(v.data[..., no_op], som.data[..., no_op])
        assert np.array_equal(v.navigable, som.navigable)
        data, states = replay(som, objects, v.variant.ops)
        assert np.array_equal(data, v.data)
        assert np.array_equal(v.variant.diff, occ0.astype(np.int8) - (v.occupancy() > 0.5).astype(np.int8))
        assert v.variant.diff.any()
        for op, state in states:
            moves += 1
            obj = objects[op["class_index"], op["instance_id"]]
            m = np.rot90(obj.mask, op["rotation_k"])
            rows, cols = np.nonzero(grown_footprint(m, cl))
            rows, cols = rows + op["bbox_after"][0] - cl, cols + op["bbox_after"][1] - cl
            free = (state[..., C] > 127) & ~obstacles(state, C)
            assert free[rows, cols].all() and not band[rows, cols].any()
        assert split_pieces(som, v, objects) == 0
        for w in variants[:i]:
            assert not np.array_equal(v.data, w.data)
    assert moves >= 3
