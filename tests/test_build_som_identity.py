"""The SOMs of fixed scenes, to the bit: digests of every array and attribute that build-som writes, stored
from a build before the speed work of the whole process (issue 15), so a faster build is the same build.
The packet engine's coherent traversal (the default since) changes a few cells where rays tie between
coincident surfaces, so its digests are their own table; the incoherent traversal still gives the old ones.

A digest covers the map, the navigable layer, the instance layer, the grid and the metadata (quality,
capture settings, fingerprint with the format version the digests were recorded under; not ``somgen_version``). When a change is *meant* to alter maps, rerun
``python tests/test_build_som_identity.py`` and paste its output into :data:`DIGESTS`, saying why in the commit.
"""
from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
import realscenes  # noqa: E402

OPTS = {"width": 32, "height": 32, "progress": False, "engine": "embree-packet"}  # the engine the digests are of
SCENES = ("house_on_ground", "roof_house", "wardrobe_room", "house_without_ceiling")
#: The fingerprint format version written into the hashed fingerprint (fixed, so a format bump alone moves no digest).
RECORDED_FORMAT = 1
#: Built with the packet engine's coherent traversal (fingerprint format 3).
DIGESTS: dict[str, str] = {
    'house_ground/floor_0': 'c84ccaf1d46a39bb6047a434bdab69110d36c53dd347befd7cc14a3250eed061',
    'house_open/floor_0': '266a3e3768734dcf74380ca2460b0c1bee08f0c9d655eecfc10cf77b3388a607',
    'indoor-1/floor_0': '6ed41abf2e011aad33016f023368926158ae09b8baed16406c2c7dc8818df84a',
    'roof_house/floor_0': '819f95b3b338888cdd6d473e97786966b2883fb1f2dc9afc053570c22140f7ac',
    'synth/floor_0': 'bb9304876d9b8cab9b03adb028fe98d9cf88fe3ad80d409b82b7d7c4126e9858',
    'synth/floor_1': 'c8adb20ab6da39cb564efd2d64ee659daecbc69c79a00d38a6ac1dce4a56812c',
    'wardrobe/floor_0': '3cacb453cd1d515f0a5995df9ada6eb8fe85b50eb59d1083271bdb6d8c3ff493',
}
#: Built by somgen at e8eb8dc + the one disk kernel (issue 11), before issue 15's process work; the incoherent
#: traversal of today's packet engine must still give them, so nothing but the traversal moved the maps.
INCOHERENT_DIGESTS: dict[str, str] = {
    'house_ground/floor_0': 'f430dba2269cdc0fbddc52cdd7981f64cf4bd8d74c8cc295391d88ad365e4aee',
    'house_open/floor_0': 'c1745884da1491ba39235e4bcaf8ba1a1c5336e976fcf9246af5036831b1cf4b',
    'indoor-1/floor_0': '6ed41abf2e011aad33016f023368926158ae09b8baed16406c2c7dc8818df84a',
    'roof_house/floor_0': 'b0756f067ae8708c7e1ddc910b2ce76a5eeec36219df06e52ab4f0e091188eaa',
    'synth/floor_0': 'a2e23c6e82eab0410cc4eae541a6547622ea17e448ce222e145d17edd252ea88',
    'synth/floor_1': '4c3c69b0a59e173c9007d7108c13d3c0d9b4488980e3e4d93212a6f5ffea8014',
    'wardrobe/floor_0': '3cacb453cd1d515f0a5995df9ada6eb8fe85b50eb59d1083271bdb6d8c3ff493',
}


def som_digest(path: Path) -> str:
    """SHA-256 over a SOM file's arrays and attributes (``somgen_version`` left out, the fingerprint's
    ``format_version`` taken as :data:`RECORDED_FORMAT`)."""
    from somgen import read_som

    som = read_som(path)
    h = hashlib.sha256()
    for arr in (som.data, som.navigable, som.instances):
        if arr is not None:
            h.update(str((arr.dtype, arr.shape)).encode())
            h.update(np.ascontiguousarray(arr).tobytes())
    meta = {k: v for k, v in som.meta.items() if k != "somgen_version"}
    if isinstance(meta.get("fingerprint"), dict):   # its format version moves without the build moving
        meta["fingerprint"] = {**meta["fingerprint"], "format_version": RECORDED_FORMAT}
    grid = (som.grid.origin_x, som.grid.origin_z, som.grid.resolution, som.grid.shape)
    h.update(json.dumps([repr(grid), meta, som.preset.name], sort_keys=True, default=str).encode())
    return h.hexdigest()


def build_all(root: Path, morse: Path | None = None) -> dict[str, str]:
    """Build every fixed scene under ``root``; ``{scene/floor_k: digest}``."""
    from somgen.scene.synth import synth_house
    from somgen.som.build import build_som

    out = root / "out"
    for name in SCENES:
        d = root / name
        d.mkdir(parents=True)
        build_som(getattr(realscenes, name)(d), out, **OPTS)
    build_som(synth_house(0, storeys=2, out=root / "synth" / "synth.glb").path, out, **OPTS)
    if morse is not None:
        build_som(morse, out, up="z", outdoor=True, **OPTS)
    return {str(p.parent.relative_to(out)): som_digest(p) for p in sorted(out.rglob("som.h5"))}


@pytest.mark.slow
@pytest.mark.parametrize("coherent", [True, False], ids=["coherent", "incoherent"])
def test_soms_unchanged(tmp_path, shared_data, monkeypatch, coherent):
    from somgen.capture.engines import engine_class

    try:
        monkeypatch.setattr(engine_class("embree-packet"), "coherent", coherent)
    except (ImportError, OSError):
        pytest.skip("no packet engine here")
    morse = shared_data / "morse" / "indoor-1.glb"
    got = build_all(tmp_path, morse if morse.is_file() else None)
    table = DIGESTS if coherent else INCOHERENT_DIGESTS
    want = {k: v for k, v in table.items() if morse.is_file() or not k.startswith("indoor-1")}
    assert got == want


if __name__ == "__main__":
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        print(json.dumps(build_all(Path(tmp), Path(sys.argv[1]) if len(sys.argv) > 1 else None), indent=4))
