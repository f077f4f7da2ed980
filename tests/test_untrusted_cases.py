"""The table of bad inputs across every command: each one ends in one clean line, within bounded memory,
without opening a file outside its inputs (docs/untrusted-inputs.md).

Each case builds its inputs in its own folder from a small valid workspace (a box room built, manipulated,
given episodes, agents' predictions and a Sweet Home 3D home), runs ``somgen`` in-process with
``--max-memory 1G`` and checks: a non-zero exit, no traceback, a last line ``somgen: error: ...; ...`` that
names what is wrong, a traced peak (tracemalloc) under 300 MB, and (an audit hook) that no file outside
the case folder, the workspace and Python's own installation was opened. The tests run as root, where
``chmod`` stops nothing, so read-only and full disks are simulated by the audit hook failing writes with
EROFS / ENOSPC, by ``shutil.disk_usage`` reporting no space, and (in a subprocess) by ``RLIMIT_FSIZE``.
"""
from __future__ import annotations

import gzip
import json
import os
import shutil
import subprocess
import sys
import tracemalloc
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
import pytest
from boxscenes import room_boxes, write_glb
from hostile import (
    OpenAudit,
    external_link,
    external_storage,
    flip_bits,
    gzip_bomb,
    home_text,
    huge_som,
    npz_with_header,
    retyped,
    som_copy,
    som_rebuilt,
    virtual,
    write_gz_json,
    write_min_home,
    write_npz,
    zip_bomb,
)
from sh3d_helpers import MARKER_OBJ, WALLS

from somgen.cli import main

OPTS = ["-q", "--max-memory", "1G"]
SMALL = ("-q", "--max-memory", "64M")  # decompression limit 16 MB: small bombs suffice
PEAK_LIMIT = 300 << 20
AUDIT = OpenAudit()
RESULTS: list[dict] = []


def run(argv: list[str], capsys) -> tuple[int, str]:
    try:
        main([str(a) for a in argv])
        code = 0
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    return code, capsys.readouterr().err


def _ok(code: int, err: str) -> bool:
    return code == 0 and "Traceback" not in err


@pytest.fixture(scope="module")
def ws(tmp_path_factory):
    """The valid workspace every case starts from, and a secret file no case may read."""
    root = tmp_path_factory.mktemp("untrusted")
    w = root / "ws"
    (w / "scene").mkdir(parents=True)
    write_glb(w / "scene/room.glb", room_boxes(0, 0, 4, 3) + [("sofa", (1, 0, 1), (2, 0.8, 1.8)),
                                                              ("chair", (3, 0, 0.5), (3.5, 0.9, 1.0))])
    steps = [["build-som", w / "scene/room.glb", "--out", w / "soms", "--headings", "0,90", "--image-size", "32x32"],
             ["manipulate", w / "soms/room/floor_0/som.h5",  # one object per class: the last one may go
              "--config", Path(__file__).parent / "configs" / "any_removal.json"],
             ["episodes", "--split", "custom", "--soms", w / "soms", "--out", w / "ep/custom.json.gz"]]
    for argv in steps:
        with pytest.raises(SystemExit) as exc:
            main(["-q", *map(str, argv)])
        assert exc.value.code == 0, argv
    eps = json.loads(gzip.decompress((w / "ep/custom.json.gz").read_bytes()))
    write_gz_json(w / "ep/one.json.gz", {"episodes": eps["episodes"][:1]})
    with pytest.raises(SystemExit) as exc:
        main(["-q", "agent", "--episodes", str(w / "ep/one.json.gz"), "--policy", "frontier", "--steps", "10",
              "--out", str(w / "pred")])
    assert exc.value.code == 0
    write_min_home(w / "home")
    secret = root / "secret"
    secret.mkdir()
    (secret / "passwd").write_bytes(b"root:x:0:0:secret\n" * 4096)
    with h5py.File(secret / "secret.h5", "w") as f:
        f["x"] = np.ones(4)
    return {"w": w, "root": root, "secret": secret / "passwd", "secret_h5": secret / "secret.h5",
            "som": w / "soms/room/floor_0/som.h5", "variant": w / "soms/room/floor_0/variant_00.h5",
            "episodes": w / "ep/one.json.gz", "pred": w / "pred", "episode": eps["episodes"][0],
            "traj": next((w / "pred/trajectories").glob("*.npz")), "glb": w / "scene/room.glb", "home": w / "home/home.xml"}


@dataclass
class Case:
    name: str
    build: Callable[[Path, dict], list]
    match: str = ""
    readonly: str | None = None  # a folder (relative to the case folder) whose writes fail with EROFS
    full: str | None = None      # ... with ENOSPC
    opts: tuple[str, ...] = tuple(OPTS)
    ok: bool = False  # the right ending is success (e.g. an escaping model path reads as a missing model)


# ----------------------------------------------------------------------------------- case builders
def _som_file(d: Path, ws: dict, name="som.h5", variant=False, **attrs) -> Path:
    """A copy of the SOM (or variant, with its SOM beside it) with attributes replaced."""
    src = ws["variant"] if variant else ws["som"]
    if variant:
        shutil.copy(ws["som"], d / "som.h5")
    return som_copy(src, d / name, **attrs)


def _rebuilt(d: Path, ws: dict, replace=None, skip=(), variant=False) -> Path:
    if variant:
        shutil.copy(ws["som"], d / "som.h5")
    return som_rebuilt(ws["variant"] if variant else ws["som"], d / ("v.h5" if variant else "bad.h5"), replace, skip)


def _episode_file(d: Path, ws: dict, change: Callable[[dict], None] | None = None, raw: bytes | None = None) -> Path:
    """The one-episode file with its data root copied beside it, the episode changed by ``change``."""
    shutil.copytree(ws["w"] / "soms", d / "soms")
    ep = json.loads(json.dumps(ws["episode"]))
    if change:
        change(ep)
    return write_gz_json(d / "ep.json.gz", {"episodes": [ep]}, raw)


def _agent(d, ws, change=None, raw=None, extra=()):
    ep = _episode_file(d, ws, change, raw)
    return ["agent", "--episodes", ep, "--policy", "frontier", "--steps", "5", "--data-root", d / "soms",
            "--out", d / "pred", *extra]


def _evaluate(d, ws, change=None, raw=None, pred=None):
    ep = _episode_file(d, ws, change, raw)
    return ["evaluate", pred or ws["pred"], "--episodes", ep, "--data-root", d / "soms", "--out", d / "eval"]


def _prediction(d, ws, **arrays):
    shutil.copytree(ws["pred"], d / "pred")
    eid = ws["episode"]["episode_id"]
    if arrays.pop("_raw", None) is not None:
        (d / "pred" / f"{eid}.npz").write_bytes(b"PK\x03\x04 broken")
    else:
        write_npz(d / "pred" / f"{eid}.npz", **arrays)
    return _evaluate(d, ws, pred=d / "pred")


def _prediction_header(d, ws, key, shape, members=None):
    shutil.copytree(ws["pred"], d / "pred")
    eid = ws["episode"]["episode_id"]
    h, w = _shape(ws)
    base = {"occupancy": np.zeros((h, w), np.float32), "seen": np.zeros((h, w), bool)} if members is None else members
    npz_with_header(d / "pred" / f"{eid}.npz", {k: v for k, v in base.items() if k != key}, key, shape)
    return _evaluate(d, ws, pred=d / "pred")


def _shape(ws) -> tuple[int, int]:
    with h5py.File(ws["som"], "r") as f:
        return f["navigable"].shape


def _traj(d, ws, **arrays):
    path = write_npz(d / "t.npz", **arrays)
    return ["render", ws["som"], "--trajectory", path, "--out", d / "t.png"]


def _traj_arrays(ws) -> dict:
    with np.load(ws["traj"]) as z:
        return {k: z[k] for k in z.files}


def _home(d, ws, text=None, obj=MARKER_OBJ, extra=()):
    home = write_min_home(d / "home", text, obj)
    return ["import-sweethome3d", home, "--out", d / "out/home.glb", *extra]


def _scene(d, name: str, data: bytes | str):
    p = d / name
    p.write_bytes(data if isinstance(data, bytes) else data.encode())
    return ["build-som", p, "--out", d / "soms", "--headings", "0", "--image-size", "8x8"]


def _build(ws, d, *opts):
    return ["build-som", ws["glb"], "--out", d / "soms", "--headings", "0", "--image-size", "8x8", *opts]


def _put(path: Path, data: bytes | str) -> Path:
    """Write ``data`` to ``path`` and return the path."""
    path.write_bytes(data if isinstance(data, bytes) else data.encode())
    return path


def _fifo(d: Path) -> Path:
    p = d / "fifo"
    os.mkfifo(p)
    return p


def _bad_num(cmd: str, flag: str, value: str, match: str) -> Case:
    def build(d, ws):
        base = {
            "build-som": lambda: _build(ws, d),
            "episodes": lambda: ["episodes", "--split", "custom", "--soms", ws["w"] / "soms", "--out", d / "e.json.gz"],
            "agent": lambda: ["agent", "--episodes", ws["episodes"], "--policy", "frontier", "--out", d / "p"],
            "manipulate": lambda: ["manipulate", _som_file(d, ws), "--out", d / "m"],
            "synth": lambda: ["synth", "--out", d / "s/h.glb"],
            "demo": lambda: ["demo", "--out", d / "demo"],
        }[cmd]()
        return [*base, flag, value]
    return Case(f"{cmd} {flag} {value}", build, match)


NUMBERS = [
    ("build-som", "--resolution", v, m) for v, m in (("nan", "not finite"), ("inf", "not finite"), ("-0.05", "out of range"),
                                                     ("0", "out of range"), ("0.0005", "out of range"), ("abc", "not a number"))
] + [
    ("build-som", "--camera-height", v, m) for v, m in (("nan", "not finite"), ("inf", "not finite"), ("-1", "out of range"),
                                                        ("0", "out of range"), ("1e6", "out of range"))
] + [
    ("build-som", "--hfov", v, m) for v, m in (("nan", "not finite"), ("0", "out of range"), ("180", "out of range"), ("720", "out of range"))
] + [
    ("build-som", "--max-depth", v, m) for v, m in (("nan", "not finite"), ("-1", "out of range"), ("inf", "not finite"))
] + [
    ("build-som", "--agent-height", v, m) for v, m in (("nan", "not finite"), ("-1", "out of range"), ("0", "out of range"))
] + [
    ("build-som", "--agent-radius", v, m) for v, m in (("nan", "not finite"), ("-1", "out of range"), ("inf", "not finite"))
] + [
    ("build-som", "--map-size", v, m) for v, m in (("200000", "memory limit"), ("-5", "map-size"), ("abc", "map-size"), ("0", "map-size"))
] + [
    ("build-som", "--image-size", v, m) for v, m in (("50000x50000", "image width"), ("0x8", "image-size"), ("axb", "image-size"), ("8", "image-size"))
] + [
    ("build-som", "--headings", "x", "headings"), ("build-som", "--jobs", "0", "jobs"), ("build-som", "--floor", "x", "floor"),
] + [
    ("episodes", "--episodes-per-floor", v, m) for v, m in (("1000000000", "episodes-per-floor"), ("15", "paper's rule"),
                                                            ("5", "episodes-per-floor"), ("nan", "episodes-per-floor"))
] + [
    ("episodes", "--seed", v, "seed") for v in ("-1", str(2**64), "abc")
] + [
    ("episodes", "--clearance", v, m) for v, m in (("nan", "not finite"), ("-1", "out of range"), ("inf", "not finite"), ("1e6", "out of range"))
] + [
    ("episodes", "--time-budget", v, "time-budget") for v in ("-5", "0", "1000000000000", "nan")
] + [
    ("episodes", "--jobs", "0", "jobs"),
] + [
    ("agent", "--steps", v, "steps") for v in ("0", "-1", "1000000000000", "nan")
] + [
    ("agent", "--sensor-range", v, m) for v, m in (("1e6", "out of range"), ("nan", "not finite"), ("-1", "out of range"),
                                                   ("0", "out of range"), ("inf", "not finite"))
] + [
    ("agent", "--seed", "-1", "seed"), ("agent", "--jobs", "0", "jobs"), ("agent", "--pose", "drunk", "pose"),
] + [
    ("manipulate", "--variants", v, "variants") for v in ("0", "-1")
] + [
    ("manipulate", "--tau", v, "tau") for v in ("nan", "-1", "2", "0")
] + [
    ("manipulate", "--min-area", v, "area") for v in ("0", "-5")
] + [
    ("manipulate", "--seed", "-1", "seed"), ("synth", "--seed", "-1", "seed"), ("synth", "--storeys", "3", "storeys"),
    ("demo", "--episodes-per-floor", "15", "episodes-per-floor 15"), ("demo", "--jobs", "0", "jobs"),
    ("demo", "--seed", "-1", "seed"), ("demo", "--steps", "0", "steps"),
]


def _secret(ws):
    return ws["secret"]


def _dev(_d, _ws):
    return Path("/dev/zero")


SOM_FILES: list[tuple[str, Callable[[Path, dict], Path], str]] = [
    ("missing", lambda d, ws: d / "nope.h5", "no such file"),
    ("a folder", lambda d, ws: d, ""),
    ("a FIFO", lambda d, ws: _fifo(d), "FIFO"),
    ("a device", _dev, "device"),
    ("empty", lambda d, ws: _put(d / "e.h5", b""), "not a readable HDF5"),
    ("truncated", lambda d, ws: _put(d / "t.h5", ws["som"].read_bytes()[:3000]), "h5"),
    ("random bytes", lambda d, ws: _put(d / "r.h5", np.random.default_rng(0).bytes(5000)), "HDF5"),
    ("text", lambda d, ws: _put(d / "x.h5", "hello"), "HDF5"),
    ("bit flips", lambda d, ws: _put(d / "f.h5", flip_bits(ws["som"].read_bytes(), list(range(0, 20000, 997)))), "h5"),
    ("format attribute", lambda d, ws: _som_file(d, ws, format="other"), "not a somgen SOM"),
    ("format version 2", lambda d, ws: _som_file(d, ws, format_version=2), "version 2"),
    ("no resolution", lambda d, ws: _som_file(d, ws, resolution=None), "missing attributes resolution"),
    ("resolution NaN", lambda d, ws: _som_file(d, ws, resolution=float("nan")), "resolution nan is not finite"),
    ("resolution negative", lambda d, ws: _som_file(d, ws, resolution=-0.05), "resolution -0.05 is out of range"),
    ("resolution inf", lambda d, ws: _som_file(d, ws, resolution=float("inf")), "not finite"),
    ("resolution text", lambda d, ws: _som_file(d, ws, resolution="fine"), "resolution"),
    ("origin of length 1", lambda d, ws: _som_file(d, ws, origin_xz=np.array([1.0])), "origin_xz"),
    ("origin inf", lambda d, ws: _som_file(d, ws, origin_xz=np.array([np.inf, 0.0])), "origin_xz inf"),
    ("origin NaN", lambda d, ws: _som_file(d, ws, origin_xz=np.array([0.0, np.nan])), "origin_xz nan"),
    ("origin text", lambda d, ws: _som_file(d, ws, origin_xz="here"), "origin_xz"),
    ("class_names an int", lambda d, ws: _som_file(d, ws, class_names=7), "class_names"),
    ("class_names empty", lambda d, ws: _som_file(d, ws, class_names=np.array([], dtype=h5py.string_dtype())), "class_names"),
    ("class_colors 999", lambda d, ws: _som_file(d, ws, class_colors=999), "class_colors"),
    ("class_colors out of range", lambda d, ws: _som_file(d, ws, class_colors=np.full((42, 3), 999)), "class_colors"),
    ("class_actions an int", lambda d, ws: _som_file(d, ws, class_actions=3), "class_actions"),
    ("preset a number", lambda d, ws: _som_file(d, ws, preset=5), "preset"),
    ("som float", lambda d, ws: _rebuilt(d, ws, {"som": retyped(np.float32)}), "dataset 'som'"),
    ("som 2-D", lambda d, ws: _rebuilt(d, ws, {"som": retyped(np.uint8, (10, 10))}), "dataset 'som'"),
    ("navigable mis-shaped", lambda d, ws: _rebuilt(d, ws, {"navigable": retyped(bool, (3, 3))}), "navigable"),
    ("navigable missing", lambda d, ws: _rebuilt(d, ws, skip=("navigable",)), "missing dataset 'navigable'"),
    ("declares 200000 x 200000 x 43", lambda d, ws: huge_som(ws["som"], d / "huge.h5", 200000, 200000), "cells"),
    ("declares 9000 x 9000 x 43", lambda d, ws: huge_som(ws["som"], d / "big.h5", 9000, 9000), "memory limit"),
    ("external storage -> secret", lambda d, ws: _rebuilt(d, ws, {"som": external_storage(ws["secret"])}), "external storage"),
    ("external storage navigable", lambda d, ws: _rebuilt(d, ws, {"navigable": external_storage(ws["secret"])}), "external storage"),
    ("external link", lambda d, ws: _rebuilt(d, ws, {"navigable": external_link(d / "other.h5")}), "external link"),
    ("virtual dataset", lambda d, ws: _rebuilt(d, ws, {"som": virtual(d / "other.h5")}), "virtual dataset"),
    ("capture not JSON", lambda d, ws: _som_file(d, ws, capture="{broken"), "capture"),
]

VARIANT_FILES: list[tuple[str, Callable[[Path, dict], Path], str]] = [
    ("variant without diff", lambda d, ws: _rebuilt(d, ws, skip=("diff",), variant=True), "diff"),
    ("variant diff float", lambda d, ws: _rebuilt(d, ws, {"diff": retyped(np.float32)}, variant=True), "diff"),
    ("variant ops not JSON", lambda d, ws: _rebuilt(d, ws, {"ops": lambda f, ds: f.create_dataset("ops", data="{no")}, variant=True), "cannot read"),
    ("variant ops a number", lambda d, ws: _rebuilt(d, ws, {"ops": lambda f, ds: f.create_dataset("ops", data="5")}, variant=True), "cannot read"),
    ("variant diff external", lambda d, ws: _rebuilt(d, ws, {"diff": external_storage(ws["secret"])}, variant=True), "external storage"),
    ("variant declares 200000", lambda d, ws: (shutil.copy(ws["som"], d / "som.h5"), huge_som(ws["variant"], d / "v.h5", 200000, 200000))[1], "cells"),
]


def _som_cases() -> list[Case]:
    cases = []
    for label, make, match in SOM_FILES:
        cases.append(Case(f"info: SOM {label}", lambda d, ws, make=make: ["info", make(d, ws)], match))
        cases.append(Case(f"render: SOM {label}", lambda d, ws, make=make: ["render", make(d, ws), "--out", d / "o.png"], match))
    for label in ("resolution NaN", "external storage -> secret", "declares 9000 x 9000 x 43", "origin inf", "a FIFO"):
        make, match = next((m, mt) for lb, m, mt in SOM_FILES if lb == label)
        cases.append(Case(f"manipulate: SOM {label}", lambda d, ws, make=make: ["manipulate", make(d, ws), "--out", d / "m"], match))
    for label, make, match in VARIANT_FILES:
        cases.append(Case(f"render: {label}", lambda d, ws, make=make: ["render", make(d, ws), "--out", d / "o.png"], match))
        cases.append(Case(f"info: {label}", lambda d, ws, make=make: ["info", make(d, ws)], match))
    return cases


def _set(path: str, value):
    def change(ep):
        target, *keys = path.split(".")
        obj = ep
        for k in [target, *keys][:-1]:
            obj = obj[k]
        obj[[target, *keys][-1]] = value
    return change


EPISODES: list[tuple[str, dict, str]] = [
    ("som_path 123", {"change": _set("info.som_path", 123)}, "not a relative path"),
    ("som_path absolute", {"change": _set("info.som_path", "/etc/passwd")}, "not a relative path"),
    ("som_path escapes", {"change": _set("info.som_path", "../../../../etc/passwd")}, "not a relative path"),
    ("variant path escapes", {"change": _set("info.manipulated_map_path", "../secret/passwd")}, "not a relative path"),
    ("variant is the SOM", {"change": lambda ep: ep["info"].update(manipulated_map_path=ep["info"]["som_path"])}, "not a manipulated variant"),
    ("time_budget 1e12", {"change": _set("info.time_budget", 1e12)}, "time_budget"),
    ("time_budget negative", {"change": _set("info.time_budget", -5)}, "time_budget"),
    ("start inf", {"change": _set("start_position", [1e400, 0, 0])}, "Infinity"),
    ("start of length 2", {"change": _set("start_position", [0.0, 0.0])}, "start_position"),
    ("start text", {"change": _set("start_position", "here")}, "start_position"),
    ("rotation wrong", {"change": _set("start_rotation", [0, 1])}, "start_rotation"),
    ("episode id a path", {"change": _set("episode_id", "../x")}, "episode id"),
    ("info not a mapping", {"change": _set("info", 5)}, "info"),
    ("NaN literal", {"raw": b'{"episodes": [{"episode_id": "a", "start_position": [NaN, 0, 0], "info": {}}]}'}, "NaN"),
    ("not gzip", {"plain": b'{"episodes": []}'}, "not a gzip JSON"),
    ("gzip of text", {"raw": b"hello there"}, "not a gzip JSON"),
    ("no episodes list", {"raw": b'{"eps": []}'}, "no 'episodes' list"),
    ("episode a list", {"raw": b'{"episodes": [[1, 2]]}'}, "not a mapping"),
    ("empty list", {"raw": b'{"episodes": []}'}, "no episodes"),
    ("truncated gzip", {"truncate": True}, "not a gzip JSON"),
    ("gzip bomb", {"bomb": True}, "decompresses to more than"),
]


#: Fields only the agent reads (evaluate ignores the start and the budget, so they are no error there).
AGENT_ONLY = ("time_budget 1e12", "time_budget negative", "start of length 2", "start text", "rotation wrong")


def _episode_case(cmd: str, label: str, spec: dict, match: str) -> Case:
    def build(d, ws):
        raw = spec.get("raw")
        argv = (_agent if cmd == "agent" else _evaluate)(d, ws, spec.get("change"), raw)
        ep = argv[argv.index("--episodes") + 1]
        if "plain" in spec:
            ep.write_bytes(spec["plain"])
        if spec.get("truncate"):
            ep.write_bytes(ep.read_bytes()[:40])
        if spec.get("bomb"):
            gzip_bomb(ep, 20 << 20)
        return argv
    return Case(f"{cmd}: episodes {label}", build, match, opts=SMALL if spec.get("bomb") else tuple(OPTS))


def _episode_cases() -> list[Case]:
    cases = [_episode_case(cmd, label, spec, match) for label, spec, match in EPISODES for cmd in ("agent", "evaluate")
             if cmd == "agent" or label not in AGENT_ONLY]
    for cmd in ("agent", "evaluate"):
        cases.append(Case(f"{cmd}: episodes missing", lambda d, ws, cmd=cmd: [cmd, "--episodes", d / "no.json.gz", "--out", d / "o"]
                          + (["--policy", "random"] if cmd == "agent" else []), "no such episode file"))
        cases.append(Case(f"{cmd}: episodes a FIFO", lambda d, ws, cmd=cmd: [cmd, "--episodes", _fifo(d), "--out", d / "o"]
                          + (["--policy", "random"] if cmd == "agent" else []), "FIFO"))
    return cases


def _prediction_cases() -> list[Case]:
    def shape(ws):
        return _shape(ws)

    P = [
        ("missing keys", lambda d, ws: _prediction(d, ws, other=np.zeros(3)), "neither"),
        ("wrong shape", lambda d, ws: _prediction(d, ws, occupancy=np.zeros((3, 3)), seen=np.zeros((3, 3), bool)), "shape"),
        ("NaN", lambda d, ws: _prediction(d, ws, occupancy=np.full(shape(ws), np.nan, np.float32), seen=np.zeros(shape(ws), bool)), "NaN"),
        ("values above 1", lambda d, ws: _prediction(d, ws, occupancy=np.full(shape(ws), 7.0), seen=np.zeros(shape(ws), bool)), "outside [0, 1]"),
        ("text dtype", lambda d, ws: _prediction(d, ws, occupancy=np.full(shape(ws), "a"), seen=np.zeros(shape(ws), bool)), "dtype"),
        ("object dtype", lambda d, ws: _obj_pred(d, ws), "objects"),
        ("broken zip", lambda d, ws: _prediction(d, ws, _raw=True), "not a readable"),
        ("declares 100000 x 100000", lambda d, ws: _prediction_header(d, ws, "occupancy", (100000, 100000)), "memory limit"),
        ("header only", lambda d, ws: _prediction_header(d, ws, "occupancy", shape(ws)), "cannot be read"),
        ("unused 20 GB member", lambda d, ws: _prediction_header(
            d, ws, "junk", (100000, 50000), {"occupancy": np.zeros(shape(ws), np.float32), "seen": np.ones(shape(ws), bool)}), None),
        ("steps decreasing", lambda d, ws: _prediction(d, ws, occupancy=np.zeros(shape(ws)), seen=np.zeros(shape(ws), bool),
                                                         steps=np.array([5, 2]), occupancy_steps=np.zeros((2, *shape(ws))),
                                                         seen_steps=np.zeros((2, *shape(ws)), bool)), "strictly increasing"),
        ("steps float", lambda d, ws: _prediction(d, ws, occupancy=np.zeros(shape(ws)), seen=np.zeros(shape(ws), bool),
                                                    steps=np.array([0.5]), occupancy_steps=np.zeros((1, *shape(ws))),
                                                    seen_steps=np.zeros((1, *shape(ws)), bool)), "steps"),
    ]
    return [Case(f"evaluate: prediction {label}", make, match, ok=match is None) for label, make, match in P]


def _obj_pred(d, ws):
    shutil.copytree(ws["pred"], d / "pred")
    eid = ws["episode"]["episode_id"]
    np.savez(d / "pred" / f"{eid}.npz", occupancy=np.array([{"a": 1}], dtype=object), seen=np.zeros(3, bool))
    return _evaluate(d, ws, pred=d / "pred")


def _trajectory_cases() -> list[Case]:
    T = [
        ("not a zip", lambda d, ws: ["render", ws["som"], "--trajectory", _put(d / "t.npz", b"nope"), "--out", d / "t.png"], "not a readable"),
        ("no true_pose", lambda d, ws: _traj(d, ws, other=np.zeros(3)), "true_pose"),
        ("true_pose NaN", lambda d, ws: _traj(d, ws, true_pose=np.full((4, 3), np.nan)), "true_pose"),
        ("true_pose inf", lambda d, ws: _traj(d, ws, true_pose=np.array([[0, 0, 0], [np.inf, 0, 0]])), "true_pose"),
        ("true_pose 2-D wrong", lambda d, ws: _traj(d, ws, true_pose=np.zeros((4, 2))), "true_pose"),
        ("true_pose text", lambda d, ws: _traj(d, ws, true_pose=np.full((4, 3), "x")), "true_pose"),
        ("estimated_pose NaN", lambda d, ws: _traj(d, ws, **{**_traj_arrays(ws), "estimated_pose": np.full_like(_traj_arrays(ws)["true_pose"], np.nan)}), "estimated_pose"),
        ("declares a huge true_pose", lambda d, ws: (npz_with_header(d / "t.npz", {}, "true_pose", (10**10, 3)),
                                                     ["render", ws["som"], "--trajectory", d / "t.npz", "--out", d / "t.png"])[1], "memory limit"),
        ("a FIFO", lambda d, ws: ["render", ws["som"], "--trajectory", _fifo(d), "--out", d / "t.png"], "FIFO"),
    ]
    return [Case(f"render: trajectory {label}", make, match) for label, make, match in T]


LAUGHS = ("<?xml version='1.0'?>\n<!DOCTYPE home [<!ENTITY a 'aaaaaaaaaa'><!ENTITY b '&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;'>"
          "<!ENTITY c '&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;'><!ENTITY d '&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;'>]>\n"
          "<home name='&d;' wallHeight='250'/>")


def _sh3d(d: Path, ws: dict, members: dict[str, bytes]) -> list:
    import zipfile

    path = d / "h.sh3d"
    with zipfile.ZipFile(path, "w") as z:
        for name, data in members.items():
            z.writestr(name, data)
    return ["import-sweethome3d", path, "--out", d / "out/h.glb"]


def _symlinked_model(d, ws):
    argv = _home(d, ws, home_text("test/link.obj"))
    (d / "home/test/link.obj").symlink_to(ws["secret"])
    return argv


def _home_cases() -> list[Case]:
    H = [
        ("missing", lambda d, ws: ["import-sweethome3d", d / "no.xml", "--out", d / "o.glb"], "no such file"),
        ("a FIFO", lambda d, ws: ["import-sweethome3d", _fifo(d), "--out", d / "o.glb"], "FIFO"),
        ("not XML", lambda d, ws: _home(d, ws, "this is not xml <"), "XML error"),
        ("root not home", lambda d, ws: _home(d, ws, "<house/>"), "root element <house>"),
        ("billion laughs", lambda d, ws: _home(d, ws, LAUGHS), "refused XML"),
        ("external entity", lambda d, ws: _home(d, ws, f"<?xml version='1.0'?><!DOCTYPE home [<!ENTITY x SYSTEM 'file://{ws['secret']}'>]>"
                                                      "<home name='&x;'/>"), "refused XML"),
        ("model escapes with ..", lambda d, ws: _home(d, ws, home_text("../../../../../../../../" + str(ws["secret"]).lstrip("/"))), None),
        ("absolute model outside", lambda d, ws: _home(d, ws, home_text(str(ws["secret"]))), None),
        ("symlinked model outside", _symlinked_model, None),
        ("mtllib escapes", lambda d, ws: _home(d, ws, obj=f"mtllib ../../../../../../../..{ws['secret']}\n" + MARKER_OBJ), None),
        ("wall NaN", lambda d, ws: _home(d, ws, home_text(walls=WALLS.replace("xStart='400'", "xStart='NaN'"))), "not a finite number"),
        ("wall inf", lambda d, ws: _home(d, ws, home_text(walls=WALLS.replace("xStart='400'", "xStart='inf'"))), "not a finite number"),
        ("wall 1e300", lambda d, ws: _home(d, ws, home_text(walls=WALLS.replace("xStart='400'", "xStart='1e300'"))), "not a finite number"),
        ("wall text", lambda d, ws: _home(d, ws, home_text(walls=WALLS.replace("xStart='400'", "xStart='far'"))), "not a number"),
        (".sh3d without Home.xml", lambda d, ws: _sh3d(d, ws, {"Other.xml": b"<home/>"}), "without Home.xml"),
        (".sh3d damaged", lambda d, ws: ["import-sweethome3d", _put(d / "h.sh3d", b"PK\x03\x04" + b"\0" * 100), "--out", d / "o.glb"],
         "XML error"),
        (".sh3d zip bomb", lambda d, ws: (zip_bomb(d / "h.sh3d", "Home.xml", 20 << 20, b"<home>"),
                                          ["import-sweethome3d", d / "h.sh3d", "--out", d / "o.glb"])[1], "limit"),
        ("out is a folder", lambda d, ws: _home(d, ws)[:3] + [d], ""),
    ]
    return [Case(f"import-sweethome3d: {label}", make, match, ok=match is None, opts=SMALL if "bomb" in label else tuple(OPTS))
            for label, make, match in H]


def _scene_cases() -> list[Case]:
    S = [
        ("missing", lambda d, ws: ["build-som", d / "no.glb", "--out", d / "o"], "no such scene file"),
        ("a FIFO", lambda d, ws: ["build-som", (os.mkfifo(d / "f.glb"), d / "f.glb")[1], "--out", d / "o"], "FIFO"),
        ("empty GLB", lambda d, ws: _scene(d, "e.glb", b""), "cannot read the mesh"),
        ("truncated GLB", lambda d, ws: _scene(d, "t.glb", ws["glb"].read_bytes()[:500]), "cannot read the mesh"),
        ("bit-flipped GLB", lambda d, ws: _scene(d, "f.glb", flip_bits(ws["glb"].read_bytes(), list(range(0, 400, 7)))), ""),
        ("random PLY", lambda d, ws: _scene(d, "r.ply", np.random.default_rng(1).bytes(3000)), "PLY"),
        ("PLY huge vertex count", lambda d, ws: _scene(d, "h.ply", "ply\nformat ascii 1.0\nelement vertex 999999999999\n"
                                                       "property float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n"), ""),
        ("PLY NaN vertices", lambda d, ws: _scene(d, "n.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n"
                                                  "property float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\n"
                                                  "end_header\nnan 0 0\n1 0 0\n0 0 1\n3 0 1 2\n"), ""),
        ("OBJ garbage", lambda d, ws: _scene(d, "g.obj", "v a b c\nf 1 2 3\n"), ""),
        ("OBJ mtllib outside", lambda d, ws: _scene(d, "m.obj", f"mtllib ../../../../../../../..{ws['secret']}\n"
                                                    "o chair_0\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"), ""),
        ("OBJ inf vertex", lambda d, ws: _scene(d, "i.obj", "o chair_0\nv 1e400 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"), ""),
        ("unsupported extension", lambda d, ws: _scene(d, "x.stl2", b"solid"), "unsupported"),
        ("folder without a scene", lambda d, ws: ["build-som", (d / "empty").mkdir() or d / "empty", "--out", d / "o"], ""),
        ("20 km floor", lambda d, ws: (write_glb(d / "big.glb", room_boxes(0, 0, 20000, 3)),
                                       ["build-som", d / "big.glb", "--out", d / "o", "--headings", "0", "--image-size", "8x8"])[1],
         "memory limit"),
    ]
    return [Case(f"build-som: scene {label}", make, match) for label, make, match in S]


def _os_cases() -> list[Case]:
    """Read-only folders, full disks and paths that are files, for every command that writes."""
    writers = {
        "build-som": lambda d, ws, out: _build(ws, d)[:3] + [out] + _build(ws, d)[4:],
        "manipulate": lambda d, ws, out: ["manipulate", ws["som"], "--out", out],
        "episodes": lambda d, ws, out: ["episodes", "--split", "custom", "--soms", ws["w"] / "soms", "--out", out / "e.json.gz"],
        "agent": lambda d, ws, out: ["agent", "--episodes", ws["episodes"], "--policy", "random", "--steps", "3", "--out", out],
        "evaluate": lambda d, ws, out: ["evaluate", ws["pred"], "--episodes", ws["episodes"], "--out", out],
        "import-sweethome3d": lambda d, ws, out: ["import-sweethome3d", ws["home"], "--out", out / "h.glb"],
        "render": lambda d, ws, out: ["render", ws["som"], "--out", out / "r.png"],
        "synth": lambda d, ws, out: ["synth", "--out", out / "s.glb"],
    }
    cases = []
    for cmd, make in writers.items():
        cases.append(Case(f"{cmd}: read-only output folder", lambda d, ws, make=make: make(d, ws, d / "ro"), "read-only",
                          readonly="ro"))
        cases.append(Case(f"{cmd}: full disk", lambda d, ws, make=make: make(d, ws, d / "full"), "no space left", full="full"))
        cases.append(Case(f"{cmd}: output under a file", lambda d, ws, make=make: make(d, ws, _put(d / "f", "x") / "x"), ""))
    return cases


def all_cases() -> list[Case]:
    return ([_bad_num(*n) for n in NUMBERS] + _som_cases() + _episode_cases() + _prediction_cases()
            + _trajectory_cases() + _home_cases() + _scene_cases() + _os_cases()
            + [Case("--max-memory abc", lambda d, ws: ["info", ws["som"]], "max-memory", opts=("--max-memory", "abc")),
               Case("--max-memory 0", lambda d, ws: ["info", ws["som"]], "max-memory", opts=("--max-memory", "0")),
               Case("info: SOM above a 1K --max-memory", lambda d, ws: ["info", ws["som"]], "memory limit of 1.0 KB",
                    opts=("--max-memory", "1K"))])


CASES = all_cases()


def test_the_table_has_at_least_158_named_cases():
    names = [c.name for c in CASES]
    assert len(names) >= 158 and len(set(names)) == len(names)


def _allowed_roots(d: Path, ws: dict) -> list[str]:
    import site
    import sysconfig

    roots = {d, ws["w"], Path(sys.prefix), Path(sys.base_prefix), Path(sysconfig.get_paths()["purelib"]),
             Path(__file__).resolve().parents[1] / "src", Path.home() / ".cache", Path.home() / ".config",
             *map(Path, site.getsitepackages())}
    return [os.path.realpath(r) for r in roots] + ["/proc", "/sys", "/dev", "/usr/lib", "/usr/share", "/usr/local/lib",
                                                    "/etc/localtime", "/etc/mime.types"]


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_bad_input_ends_in_one_clean_line(case: Case, ws, tmp_path, capsys, monkeypatch):
    d = tmp_path / "case"
    d.mkdir()
    for sub in (case.readonly, case.full):
        if sub:
            (d / sub).mkdir()
    argv = [*case.opts, *case.build(d, ws)]
    capsys.readouterr()
    monkeypatch.chdir(d)
    tracemalloc.start()
    AUDIT.start(readonly=[d / case.readonly] if case.readonly else [], full=[d / case.full] if case.full else [])
    try:
        code, err = run(argv, capsys)
    finally:
        opened = AUDIT.stop()
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    roots = _allowed_roots(d, ws)
    outside = sorted({p for p in opened if not any(p == r or p.startswith(r + os.sep) for r in roots)})
    last = lines[-1] if lines else ""
    if case.ok:
        clean = code == 0 and "Traceback" not in err
    else:
        clean = code in (1, 2) and "Traceback" not in err and last.startswith("somgen: error: ") and ";" in last
    RESULTS.append({"case": case.name, "clean": clean, "peak": peak, "outside": outside})
    assert clean, f"rc {code}: {err[-2000:]}"
    assert case.ok or case.match.lower() in last.lower(), last
    assert not outside, outside
    assert os.path.realpath(ws["secret"]) not in opened
    assert peak < PEAK_LIMIT, f"{peak / 2**20:.0f} MB traced"


def test_a_model_symlinked_outside_reads_as_missing(ws, tmp_path, capsys):
    """The import succeeds with the piece as a box stand-in, and the file the symlink points at is never opened."""
    argv = _symlinked_model(tmp_path, ws)
    AUDIT.start()
    code, err = run(["-q", *argv], capsys)
    opened = AUDIT.stop()
    assert code == 0 and (tmp_path / "out/home.glb").is_file(), err
    assert os.path.realpath(ws["secret"]) not in opened and "cannot read model" not in err


def test_disk_usage_reporting_no_space_refuses_the_som_write(ws, tmp_path, capsys, monkeypatch):
    import shutil as sh
    from collections import namedtuple

    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(sh, "disk_usage", lambda p: usage(10**9, 10**9, 1000))
    code, err = run(["-q", "manipulate", ws["som"], "--out", tmp_path / "m", "--variants", "1"], capsys)
    assert code == 1 and err.strip().splitlines()[-1].startswith("somgen: error: ")
    assert "no space left" in err and not list((tmp_path / "m").rglob("*.h5"))


@pytest.mark.parametrize("cmd", [pytest.param("build-som", marks=pytest.mark.slow), "manipulate"])
def test_a_file_size_limit_gives_one_line_not_a_segfault(ws, tmp_path, cmd):
    """RLIMIT_FSIZE in a child makes writes fail with EFBIG, as a full disk does: one line, exit 1, no file left."""
    argv = (_build(ws, tmp_path) if cmd == "build-som" else ["manipulate", ws["som"], "--out", tmp_path / "m"])
    code = ("import resource, signal, sys; signal.signal(signal.SIGXFSZ, signal.SIG_IGN); "
            "resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096)); from somgen.cli import main; "
            f"main({['-q', *map(str, argv)]!r})")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(__file__).resolve().parents[1] / "src"),
                                                          os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, text=True, env=env, timeout=120)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 1, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr and lines[-1].startswith("somgen: error: ") and "too large" in lines[-1]
    assert not [p for p in tmp_path.rglob("*.h5")]


def test_debug_keeps_the_traceback(ws, tmp_path, capsys):
    path = _som_file(tmp_path, ws, resolution=float("nan"))
    with pytest.raises(Exception, match="resolution nan"):
        main(["--debug", "info", str(path)])
    (tmp_path / "ro").mkdir()
    AUDIT.start(readonly=[tmp_path / "ro"])
    try:
        with pytest.raises(OSError, match="Read-only"):
            main(["--debug", "-q", "render", str(ws["som"]), "--out", str(tmp_path / "ro" / "x.png")])
    finally:
        AUDIT.stop()
    AUDIT.start(readonly=[tmp_path / "ro"])
    try:
        code, err = run(["-q", "render", ws["som"], "--out", tmp_path / "ro" / "x.png"], capsys)
    finally:
        AUDIT.stop()
    assert code == 1 and err == f"somgen: error: {tmp_path / 'ro'}: read-only file system; write to a writable folder\n" or \
        (code == 1 and err.startswith("somgen: error: ") and "read-only file system" in err and len(err.splitlines()) == 1), err


def test_summary_of_the_table():
    """Printed with ``-s``: clean endings, the largest traced peak, files opened outside (of this worker's cases)."""
    if not RESULTS:
        pytest.skip("no case ran in this process")
    clean = sum(r["clean"] for r in RESULTS)
    worst = max(RESULTS, key=lambda r: r["peak"])
    print(f"\nuntrusted inputs: {clean}/{len(RESULTS)} clean endings; largest traced peak {worst['peak'] / 2**20:.1f} MB "
          f"({worst['case']}); files opened outside the inputs: {sum(len(r['outside']) for r in RESULTS)}")
    assert clean == len(RESULTS)
