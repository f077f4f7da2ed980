"""Property-based fuzzing of every reader of untrusted files (hypothesis, derandomized, bounded examples).

Valid SOM, variant, episode, prediction, trajectory, PLY, OBJ, GLB and Home.xml files are mutated
(truncation, bit flips, numbers replaced by NaN/inf/huge counts/wrong types) and read by the library
function the commands use. Each read must succeed or fail with an error the CLI prints as one line
(:func:`somgen.translate.as_somgen_error` is not None: what ``main`` relies on), and trace under 200 MB.
"""
from __future__ import annotations

import gzip
import io
import json
import re
import tempfile
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from boxscenes import room_boxes, write_glb
from hostile import home_text
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sh3d_helpers import MARKER_OBJ
from somfactory import box_som, variant_of

from somgen import write_som
from somgen.errors import SomgenError
from somgen.translate import as_somgen_error
from somgen.validate import set_max_memory

FUZZ = settings(max_examples=30, derandomize=True, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
PEAK = 200 << 20
BAD_NUMBERS = ["nan", "NaN", "inf", "-inf", "1e308", "-1", "0", "999999999999", "abc", "", "1e-320", "[]"]
SHAPE = (60, 80)


def _seed_files() -> dict[str, bytes]:
    """The valid file of each kind, as bytes."""
    tmp = Path(tempfile.mkdtemp(prefix="somgen-fuzz-"))
    som = box_som()
    write_som(tmp / "som.h5", som)
    write_som(tmp / "variant_00.h5", variant_of(som))
    ep = {"episode_id": "0", "scene_id": "box/box.glb", "start_position": [0.5, 0.0, 0.5],
          "start_rotation": [0.0, 0.0, 0.0, 1.0], "goals": [],
          "info": {"floor": 0, "variant": 0, "som_path": "som.h5", "manipulated_map_path": "variant_00.h5", "time_budget": 1000}}
    buf = io.BytesIO()
    np.savez(buf, occupancy=np.zeros(SHAPE, np.float32), seen=np.ones(SHAPE, bool), steps=np.array([0, 5]),
             occupancy_steps=np.zeros((2, *SHAPE), np.float32), seen_steps=np.zeros((2, *SHAPE), bool))
    pred = buf.getvalue()
    buf = io.BytesIO()
    np.savez(buf, true_pose=np.array([[0.0, 0.0, 0.0], [0.25, 0.0, 0.0]]), estimated_pose=np.zeros((2, 3)),
             meta=np.array(json.dumps({"som_path": "som.h5"})))
    traj = buf.getvalue()
    write_glb(tmp / "room.glb", room_boxes(0, 0, 3, 3) + [("chair", (1, 0, 1), (1.5, 0.9, 1.5))])
    ply = ("ply\nformat ascii 1.0\ncomment label 0 chair\nelement vertex 4\nproperty float x\nproperty float y\n"
           "property float z\nelement face 2\nproperty list uchar int vertex_indices\nproperty int label\nend_header\n"
           "0 0 0\n1 0 0\n1 0 1\n0 0 1\n3 0 1 2 0\n3 0 2 3 0\n")
    obj = "o chair_0\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3\nf 1 3 4\no floor_1\nv 0 0 0\nv 3 0 0\nv 3 0 3\nf 5 6 7\n"
    return {"som": (tmp / "som.h5").read_bytes(), "variant": (tmp / "variant_00.h5").read_bytes(),
            "episodes": json.dumps({"episodes": [ep, {**ep, "episode_id": "1"}]}).encode(), "prediction": pred,
            "trajectory": traj, "ply": ply.encode(), "obj": obj.encode(), "glb": (tmp / "room.glb").read_bytes(),
            "home": home_text().encode(), "_dir": str(tmp).encode()}


SEEDS = _seed_files()
WORK = Path(SEEDS["_dir"].decode())


def _read(kind: str, path: Path):
    """The library reader a command uses for ``kind``."""
    if kind in ("som", "variant"):
        from somgen import read_som

        return read_som(path)
    if kind == "episodes":
        from somgen.episodes.io import read_episodes

        return read_episodes(path)
    if kind == "prediction":
        from somgen.evaluation.predictions import read_prediction

        return read_prediction(path, SHAPE, "0")
    if kind == "trajectory":
        from somgen.render.trajectory import trajectory_image

        return trajectory_image(box_som(), path)
    if kind in ("ply", "obj", "glb"):
        from somgen.scene.load import load_scene

        return load_scene(path)
    from somgen.scene.sweethome3d.models import ModelLibrary
    from somgen.scene.sweethome3d.parse import read_home

    home = read_home(path)
    lib = ModelLibrary(home)
    try:
        return [lib.parts(p.model) for p in home.pieces]
    finally:
        lib.close()


def _name(kind: str) -> str:
    return {"som": "som.h5", "variant": "variant_00.h5", "episodes": "ep.json.gz", "prediction": "0.npz",
            "trajectory": "t.npz", "ply": "s.ply", "obj": "s.obj", "glb": "s.glb", "home": "Home.xml"}[kind]


def check(kind: str, data: bytes) -> str:
    """Read ``data`` as a ``kind`` file: 'ok' or 'error' (a one-line error); anything else fails the test."""
    folder = Path(tempfile.mkdtemp(dir=WORK))
    if kind == "episodes":
        data = gzip.compress(data, mtime=0)
    if kind == "home":
        (folder / "test").mkdir()
        (folder / "test/marker.obj").write_text(MARKER_OBJ)
    if kind == "variant":
        (folder / "som.h5").write_bytes(SEEDS["som"])
    path = folder / _name(kind)
    path.write_bytes(data)
    set_max_memory("256M")
    tracemalloc.start()
    try:
        result = _read(kind, path)
        outcome = "ok"
    except Exception as exc:
        if not isinstance(exc, SomgenError) and as_somgen_error(exc) is None:
            raise
        line = as_somgen_error(exc).line()
        assert "\n" not in line
        outcome = "error"
    finally:
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        set_max_memory(None)
    assert peak < PEAK, f"{kind}: {peak / 2**20:.0f} MB traced"
    if outcome == "ok":
        valid(kind, result)
    return outcome


def valid(kind: str, result) -> None:
    """What a successful read promises: finite numbers, paths that stay inside, arrays of the right form."""
    if kind in ("som", "variant"):
        g = result.grid
        assert np.isfinite([g.resolution, g.origin_x, g.origin_z]).all() and g.resolution > 0
        assert result.data.dtype == np.uint8 and result.data.shape[:2] == result.navigable.shape
    elif kind == "episodes":
        json.dumps(result, allow_nan=False)  # no NaN or inf got through
        from somgen.episodes.io import relative_path_ok

        assert all(relative_path_ok(ep["info"][k]) for ep in result for k in ("som_path", "manipulated_map_path")
                   if isinstance(ep.get("info"), dict) and k in ep["info"])
    elif kind == "prediction":
        assert result.occupancy.shape == SHAPE and result.occupancy.dtype == np.bool_ and result.seen.dtype == np.bool_
    elif kind in ("ply", "obj", "glb"):
        assert np.isfinite(result.vertices).all() and (len(result.faces) == 0 or result.faces.max() < len(result.vertices))
    elif kind == "home":
        for parts in result:
            assert parts is None or all(np.isfinite(p.vertices).all() for p in parts)


KINDS = ["som", "variant", "episodes", "prediction", "trajectory", "ply", "obj", "glb", "home"]
TEXT_KINDS = ["episodes", "ply", "obj", "home"]
_NUMBER = re.compile(rb"-?\d+(\.\d+)?(e-?\d+)?")


@pytest.mark.parametrize("kind", KINDS)
def test_the_seed_files_are_valid(kind):
    assert check(kind, SEEDS[kind]) == "ok"


@pytest.mark.parametrize("kind", KINDS)
@FUZZ
@given(data=st.data())
def test_truncated_files_end_cleanly(kind, data):
    seed = SEEDS[kind]
    n = data.draw(st.integers(0, len(seed) - 1))
    check(kind, seed[:n])


@pytest.mark.parametrize("kind", KINDS)
@FUZZ
@given(data=st.data())
def test_bit_flipped_files_end_cleanly(kind, data):
    seed = bytearray(SEEDS[kind])
    for bit in data.draw(st.lists(st.integers(0, 8 * len(seed) - 1), min_size=1, max_size=12)):
        seed[bit // 8] ^= 1 << (bit % 8)
    check(kind, bytes(seed))


@pytest.mark.parametrize("kind", TEXT_KINDS)
@FUZZ
@given(data=st.data())
def test_numbers_replaced_by_nan_inf_huge_or_wrong_types_end_cleanly(kind, data):
    seed = SEEDS[kind]
    spans = [m.span() for m in _NUMBER.finditer(seed)]
    picks = data.draw(st.lists(st.sampled_from(range(len(spans))), min_size=1, max_size=4, unique=True))
    out = bytearray(seed)
    for i in sorted(picks, reverse=True):
        a, b = spans[i]
        out[a:b] = data.draw(st.sampled_from(BAD_NUMBERS)).encode()
    check(kind, bytes(out))


_VALUES = st.one_of(st.none(), st.booleans(), st.integers(-2**70, 2**70), st.floats(allow_nan=True, allow_infinity=True),
                    st.text(max_size=12), st.lists(st.integers(), max_size=3), st.dictionaries(st.text(max_size=3), st.integers(), max_size=2))


@FUZZ
@given(key=st.sampled_from(["episode_id", "start_position", "start_rotation", "info", "info.som_path",
                            "info.manipulated_map_path", "info.time_budget", "episodes"]), value=_VALUES)
def test_episode_fields_of_the_wrong_type_end_cleanly(key, value):
    doc = json.loads(SEEDS["episodes"])
    if key == "episodes":
        doc["episodes"] = value
    elif key.startswith("info."):
        doc["episodes"][0]["info"][key[5:]] = value
    else:
        doc["episodes"][0][key] = value
    check("episodes", json.dumps(doc).encode())


@FUZZ
@given(key=st.sampled_from(["occupancy", "seen", "steps", "occupancy_steps"]),
       shape=st.lists(st.integers(0, 90), min_size=0, max_size=4).map(tuple),
       dtype=st.sampled_from(["f4", "f8", "u1", "i8", "?", "U2", "c8"]), fill=st.sampled_from([0.0, 1.0, np.nan, np.inf, -3.0]))
def test_prediction_arrays_of_any_shape_dtype_and_value_end_cleanly(key, shape, dtype, fill):
    with np.load(io.BytesIO(SEEDS["prediction"])) as z:
        arrays = {k: z[k] for k in z.files}
    with np.errstate(invalid="ignore"):  # NaN cast to integers on purpose
        arrays[key] = np.full(shape, fill).astype(dtype) if dtype != "U2" else np.full(shape, "a", dtype)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    check("prediction", buf.getvalue())
