"""Synthetic houses whose truth is known exactly: `synth_house` and the ground-truth helpers.

A house is drawn from its seed alone: an outline of 60-130 m2, 4-7 rooms per storey made by binary
partition, walls with door gaps and windows, floor and ceiling slabs, optionally a second storey
reached by stairs through a hole in its floor, and furniture of many mpcat40 classes placed without
overlaps and with a connected free floor. It is written as a labelled Y-up GLB, a ground-truth JSON,
and the same geometry in the Matterport3D/Habitat and HM3D forms (docs/synthetic.md).
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, cast

import numpy as np

from ... import __version__
from ...atomic import write_bytes_atomic
from ...errors import SomgenError
from ...grid import MapGrid
from ...presets import load_preset
from .export import export_forms, hm3d_color, hm3d_id
from .furnish import Unfurnishable, furnish_storey
from .layout import (ObjectSink, StoreyPlan, add_ceiling, build_stairs, build_structure, choose_stairs,
                           make_storey, snap)
from .model import SynthObject, SynthRoom, SynthStorey, fill_polygons

if TYPE_CHECKING:
    from ...labels import PresetArg
    from ..mesh import LabelledMesh

TRUTH_FORMAT = "somgen-synth-truth"
TRUTH_VERSION = 1
#: DESIGN.md's obstacle band: an object is an obstacle where it occupies heights in (0.2, 1.5) m above its floor.
H_OBSTACLE, H_MAX = 0.2, 1.5
#: Classes every house holds (a draw that misses one is redrawn).
REQUIRED_CLASSES = ("wall", "floor", "ceiling", "door", "window", "picture", "lighting", "sofa", "cushion",
                    "table", "chair", "tv_monitor", "bed", "cabinet", "counter", "sink", "stool", "toilet",
                    "bathtub", "plant")
MAX_ATTEMPTS = 200


@dataclass
class SynthHouse:
    """A synthetic house and where its files went (paths are None when nothing was written).

    Attributes:
        name, seed: the house's name (the output stem) and seed.
        objects: every object, ``objects[i].instance_id == i``.
        storeys: floor/ceiling heights, rooms, door openings and stair holes per storey.
        path: the labelled Y-up GLB; truth_path: the ground-truth JSON;
        mp3d_glb, mp3d_ply, mp3d_house: the Matterport3D form; hm3d_glb, hm3d_txt, hm3d_basis: the HM3D
        form; gibson_glb, gibson_ply, gibson_scn: habitat's Gibson form.
        truth: the ground truth as a dict, exactly what ``NAME.truth.json`` holds.
    """

    name: str
    seed: int
    objects: list[SynthObject]
    storeys: list[SynthStorey]
    path: Path | None = None
    truth_path: Path | None = None
    mp3d_glb: Path | None = None
    mp3d_ply: Path | None = None
    mp3d_house: Path | None = None
    hm3d_glb: Path | None = None
    hm3d_txt: Path | None = None
    hm3d_basis: Path | None = None
    gibson_glb: Path | None = None
    gibson_ply: Path | None = None
    gibson_scn: Path | None = None
    truth: dict = field(default_factory=dict)

    @property
    def files(self) -> dict[str, Path | None]:
        """Every written file by form key (``glb``, ``truth``, ``mp3d_ply``...), None where nothing was written."""
        return {"glb": self.path, "truth": self.truth_path, "mp3d_glb": self.mp3d_glb, "mp3d_ply": self.mp3d_ply,
                "mp3d_house": self.mp3d_house, "hm3d_glb": self.hm3d_glb, "hm3d_txt": self.hm3d_txt,
                "hm3d_basis": self.hm3d_basis, "gibson_glb": self.gibson_glb, "gibson_ply": self.gibson_ply,
                "gibson_scn": self.gibson_scn}

    def by_class(self, cls: str) -> list[SynthObject]:
        """The house's objects of mpcat40 class ``cls``."""
        return [o for o in self.objects if o.cls == cls]

    def to_labelled_mesh(self, preset: PresetArg = "mp3d") -> LabelledMesh:
        """The house as a :class:`~somgen.scene.mesh.LabelledMesh` (world frame, classes of ``preset``)."""
        from ...labels import LabelMapper
        from ..mesh import LabelledMesh, Level

        mapper = LabelMapper(preset)
        verts, faces, fcls, finst, base = [], [], [], [], 0
        for obj in self.objects:
            v, f = obj.mesh()
            verts.append(v)
            faces.append(f + base)
            fcls.append(np.full(len(f), mapper(obj.name), np.int32))
            finst.append(np.full(len(f), obj.instance_id, np.int32))
            base += len(v)
        levels = [Level(s.index, s.floor_y, s.ceiling_y, f"storey {s.index}") for s in self.storeys]
        return LabelledMesh(np.concatenate(verts), np.concatenate(faces), np.concatenate(fcls), np.concatenate(finst),
                            mapper.preset, levels, {o.instance_id: o.name for o in self.objects},
                            {"source": "synth", "seed": self.seed, "name": self.name})


# ---------------------------------------------------------------------------------------------- drawing

def _draw(seed: int, storeys: int, attempt: int) -> tuple[list[SynthObject], list[StoreyPlan], float] | None:
    """One try at a house; None when this draw fails (the caller moves to the next attempt)."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), int(storeys), int(attempt)]))
    W, D = snap(rng.uniform(8.5, 12.5)), snap(rng.uniform(7.0, 10.5))
    t = round(float(rng.uniform(0.1, 0.2)), 2)
    stairs = choose_stairs(rng, W, D, t) if storeys == 2 else None
    if storeys == 2 and stairs is None:
        return None
    plans, region = [], 0
    for k in range(storeys):
        plan = make_storey(rng, k, W, D, t, int(rng.integers(4, 8)), stairs, region)
        if plan is None:
            return None
        plans.append(plan)
        region += len(plan.rooms)
    sink = ObjectSink()
    for k, plan in enumerate(plans):
        build_structure(sink, plan, W, D, t)
        add_ceiling(sink, plan, W, D, t, stairs.rect if (stairs is not None and k + 1 < storeys) else None)
    if stairs is not None:
        build_stairs(sink, stairs, plans[0], plans[1])
    try:
        for plan in plans:
            furnish_storey(rng, sink, plan, t, stairs, storeys)
    except Unfurnishable:
        return None
    present = {o.cls for o in sink.objects}
    if any(c not in present for c in REQUIRED_CLASSES):
        return None
    if not all(any(o.storey == k and o.cls not in _NOT_FURNITURE for o in sink.objects) for k in range(storeys)):
        return None
    return sink.objects, plans, t


_NOT_FURNITURE = {"wall", "floor", "ceiling", "window", "door", "stairs", "railing", "picture", "mirror", "towel", "lighting"}


def _storeys(plans: list[StoreyPlan], t: float) -> list[SynthStorey]:
    out = []
    for plan in plans:
        rooms = [SynthRoom(r.index, plan.index, r.code, cast("tuple[float, float, float, float]",
                                                              tuple(round(v, 4) for v in r.interior))) for r in plan.rooms]
        openings = [tuple(round(v, 4) for v in d.gap_rect(t)) for d in plan.doors]
        holes = [plan.hole] if plan.hole is not None else []
        out.append(SynthStorey(plan.index, plan.floor_y, plan.ceiling_y, rooms, openings, holes))  # type: ignore[arg-type]
    return out


def _rl(values, nd: int = 6) -> list[float]:
    return [round(float(v), nd) + 0.0 for v in values]


def is_obstacle(bbox_min, bbox_max, floor_y: float, h_obstacle: float = H_OBSTACLE, h_max: float = H_MAX) -> bool:
    """True when an object occupies some height in ``(floor + h_obstacle, floor + h_max)`` (DESIGN.md's band)."""
    return bbox_max[1] > floor_y + h_obstacle + 1e-9 and bbox_min[1] < floor_y + h_max - 1e-9


#: Door passages in the free-space description reach this far into the rooms on both sides, so the
#: union of rooms and passages has no seam where a cell centre falls exactly on a wall face.
PASSAGE_OVERLAP = 0.05


def _passage(gap: tuple[float, float, float, float]) -> list[list[float]]:
    x0, z0, x1, z1 = gap
    if x1 - x0 < z1 - z0:
        x0, x1 = x0 - PASSAGE_OVERLAP, x1 + PASSAGE_OVERLAP
    else:
        z0, z1 = z0 - PASSAGE_OVERLAP, z1 + PASSAGE_OVERLAP
    return [_rl(p) for p in ([x0, z0], [x1, z0], [x1, z1], [x0, z1])]


def _truth(name: str, seed: int, objects: list[SynthObject], storeys: list[SynthStorey], files: dict[str, str]) -> dict:
    preset = load_preset("mp3d")
    objs = []
    for o in objects:
        lo, hi = o.bbox()
        r, g, b = hm3d_color(o)
        objs.append({
            "instance_id": o.instance_id, "name": o.name, "class": o.cls, "class_index": preset.index(o.cls),
            "raw_name": o.raw, "kind": o.kind, "storey": o.storey, "region": o.region,
            "bbox_min": _rl(lo), "bbox_max": _rl(hi), "footprint": [_rl(p) for p in o.footprint()],
            "yaw": round(float(o.yaw), 6) + 0.0, "support": o.support, "faces": o.n_faces,
            "hm3d_id": hm3d_id(o), "hm3d_color": f"{r:02X}{g:02X}{b:02X}",
        })
    st = []
    for s in storeys:
        obstacles = [d["instance_id"] for d in objs
                     if d["storey"] == s.index and is_obstacle(d["bbox_min"], d["bbox_max"], s.floor_y)]
        st.append({
            "index": s.index, "floor_y": s.floor_y, "ceiling_y": s.ceiling_y,
            "rooms": [{"region": r.region, "code": r.code, "type": r.type, "polygon": r.polygon()} for r in s.rooms],
            "doors": [{"gap": [[a, b], [c, b], [c, d], [a, d]], "width": round(max(c - a, d - b), 4)}
                      for a, b, c, d in s.openings],
            "free_space": {
                "rule": "inside (rooms + openings - holes) and not under the footprint of any obstacle; "
                        "openings are the door gaps reaching 5 cm into the rooms on both sides",
                "rooms": [r.polygon() for r in s.rooms],
                "openings": [_passage(r) for r in s.openings],
                "holes": [[[a, b], [c, b], [c, d], [a, d]] for a, b, c, d in s.holes],
                "obstacles": obstacles,
                "h_obstacle": H_OBSTACLE, "h_max": H_MAX,
            },
        })
    return {"format": TRUTH_FORMAT, "version": TRUTH_VERSION, "somgen_version": __version__, "name": name,
            "seed": int(seed), "storey_count": len(storeys),
            "frame": "world: metres, +Y up, Habitat's frame; footprints and polygons are (x, z) corners",
            "files": files, "storeys": st, "objects": objs}


def _output_paths(out: str | os.PathLike) -> Path:
    """Check ``out`` (a .glb path, not a folder) and create its folder."""
    path = Path(out)
    if path.suffix.lower() != ".glb":
        raise SomgenError(path, "the output must be a .glb file", "give out=DIR/NAME.glb", ("out",))
    if path.is_dir():
        raise SomgenError(path, "is a folder", "give out=DIR/NAME.glb", ("out",))
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError) as exc:
        raise SomgenError(path, f"cannot create the folder {path.parent} ({exc.strerror or exc})",
                          "give an `out` path inside a folder (a parent is a file)", ("out",)) from None
    except OSError as exc:
        raise SomgenError(path, f"cannot create the folder {path.parent} ({exc.strerror or exc})",
                          "give an `out` path inside a writable folder", ("out",)) from None
    return path


def synth_house(seed: int = 0, storeys: int = 1, out: str | os.PathLike | None = None,
                name: str | None = None) -> SynthHouse:
    """Draw the house of ``seed`` and, if ``out`` (``DIR/NAME.glb``) is given, write all its forms.

    Files (docs/synthetic.md): ``DIR/NAME.glb``, ``DIR/NAME.truth.json``, ``DIR/NAME_mp3d/NAME.{glb,house}``
    and ``NAME_semantic.ply``, ``DIR/NAME_hm3d/NAME.{semantic.glb,semantic.txt,basis.glb}``, ``DIR/NAME_gibson/NAME{.glb,_semantic.ply,.scn}``. ``name`` overrides NAME in the
    files' contents and names (default: the stem of ``out``, or ``synth_<seed>``). The same seed gives
    byte-identical files.
    """
    if storeys not in (1, 2):
        raise SomgenError(None, f"storeys must be 1 or 2, got {storeys}", "use storeys=1 or storeys=2", ("storeys",))
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise SomgenError(None, f"seed must be a non-negative integer, got {seed!r}", "use seed=0, 1, 2...", ("seed",))
    name = name or (Path(out).stem if out is not None else f"synth_{seed}")
    if not name or any(ch.isspace() for ch in name) or "/" in name:
        raise SomgenError(out, f"the house name {name!r} has spaces or slashes", "name the output without spaces, e.g. house_1.glb")
    path = _output_paths(out) if out is not None else None
    for attempt in range(MAX_ATTEMPTS):
        drawn = _draw(int(seed), storeys, attempt)
        if drawn is not None:
            break
    else:  # pragma: no cover - the generator succeeds within a few attempts for every seed tried
        raise SomgenError(None, f"no valid house for seed {seed} in {MAX_ATTEMPTS} draws", "try another seed")
    objects, plans, t = drawn
    st = _storeys(plans, t)
    rel = {"glb": f"{name}.glb", "truth": f"{name}.truth.json", "mp3d_glb": f"{name}_mp3d/{name}.glb",
           "mp3d_ply": f"{name}_mp3d/{name}_semantic.ply", "mp3d_house": f"{name}_mp3d/{name}.house",
           "hm3d_glb": f"{name}_hm3d/{name}.semantic.glb", "hm3d_txt": f"{name}_hm3d/{name}.semantic.txt",
           "hm3d_basis": f"{name}_hm3d/{name}.basis.glb", "gibson_glb": f"{name}_gibson/{name}.glb",
           "gibson_ply": f"{name}_gibson/{name}_semantic.ply", "gibson_scn": f"{name}_gibson/{name}.scn"}
    truth = _truth(name, int(seed), objects, st, rel)
    house = SynthHouse(name, int(seed), objects, st, truth=truth)
    if path is None:
        return house
    folder = path.parent
    blobs = export_forms(name, objects, st, load_preset("mp3d"))
    blobs[rel["truth"]] = (json.dumps(truth, indent=1) + "\n").encode("utf-8")
    if f"{name}.glb" != path.name:
        blobs[path.name] = blobs.pop(f"{name}.glb")
        rel["glb"] = path.name
    for relpath, data in blobs.items():
        write_bytes_atomic(folder / relpath, data)
    house.path = folder / rel["glb"]
    house.truth_path = folder / rel["truth"]
    house.mp3d_glb, house.mp3d_ply, house.mp3d_house = (folder / rel[k] for k in ("mp3d_glb", "mp3d_ply", "mp3d_house"))
    house.hm3d_glb, house.hm3d_txt = folder / rel["hm3d_glb"], folder / rel["hm3d_txt"]
    house.hm3d_basis = folder / rel["hm3d_basis"]
    house.gibson_glb, house.gibson_ply, house.gibson_scn = (folder / rel[k] for k in ("gibson_glb", "gibson_ply", "gibson_scn"))
    return house


# ---------------------------------------------------------------------------------------------- truth use

def read_truth(path: str | os.PathLike) -> dict:
    """Load and check a ``NAME.truth.json``."""
    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise SomgenError(p, f"cannot read the truth file ({exc})".replace("\n", " "), "give a NAME.truth.json from somgen synth") from None
    if not isinstance(data, dict) or data.get("format") != TRUTH_FORMAT:
        raise SomgenError(p, f"not a {TRUTH_FORMAT} file", "give a NAME.truth.json from somgen synth")
    if data.get("version") != TRUTH_VERSION:
        raise SomgenError(p, f"truth version {data.get('version')} is not {TRUTH_VERSION}", "regenerate it with this somgen")
    return data


def _fill(grid: MapGrid, polygons: list) -> np.ndarray:
    """Cells whose centres lie inside any of the (x, z) polygons (corners converted by MapGrid at once)."""
    if not polygons:
        return np.zeros(grid.shape, bool)
    sizes = [len(p) for p in polygons]
    corners = np.concatenate([np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in polygons])
    row, col = grid.world_to_continuous(corners[:, 0], corners[:, 1])
    pts = np.stack([col - 0.5, row - 0.5], axis=1)
    return fill_polygons(grid.shape, np.split(pts, np.cumsum(sizes)[:-1])).astype(bool)


def truth_masks(house_or_truth: "SynthHouse | dict | str | os.PathLike", grid: MapGrid, storey: int = 0,
                h_obstacle: float = H_OBSTACLE, h_max: float = H_MAX) -> dict:
    """Rasterise a storey's truth on ``grid``.

    Returns ``{"classes": {class: mask}, "wall": mask, "obstacle": mask, "inside": mask, "free": mask}``
    (bool ``grid.shape`` arrays): per-class footprints of the storey's obstacles (objects occupying heights
    in ``(floor + h_obstacle, floor + h_max)``), their union, the floor inside the house (rooms and door
    openings, minus stair holes) and the known free space (inside and not under an obstacle).
    """
    if isinstance(house_or_truth, SynthHouse):
        truth = house_or_truth.truth
    elif isinstance(house_or_truth, dict):
        truth = house_or_truth
    else:
        truth = read_truth(house_or_truth)
    levels = {s["index"]: s for s in truth["storeys"]}
    if storey not in levels:
        raise SomgenError(None, f"the house has no storey {storey}", f"use one of {sorted(levels)}")
    level = levels[storey]
    fy = level["floor_y"]
    by_class: dict[str, list] = {}
    for o in truth["objects"]:
        if o["storey"] == storey and is_obstacle(o["bbox_min"], o["bbox_max"], fy, h_obstacle, h_max):
            by_class.setdefault(o["class"], []).append(o["footprint"])
    classes = {c: _fill(grid, polys) for c, polys in sorted(by_class.items())}
    obstacle = np.zeros(grid.shape, bool)
    for m in classes.values():
        obstacle |= m
    fs = level["free_space"]
    inside = _fill(grid, fs["rooms"] + fs["openings"]) & ~_fill(grid, fs["holes"])
    return {"classes": classes, "wall": classes.get("wall", np.zeros(grid.shape, bool)), "obstacle": obstacle,
            "inside": inside, "free": inside & ~obstacle}


def house_grid(house_or_truth: "SynthHouse | dict", resolution: float = 0.05, margin: float = 0.5) -> MapGrid:
    """A MapGrid covering the house's rooms plus ``margin`` (handy for :func:`truth_masks`)."""
    truth = house_or_truth.truth if isinstance(house_or_truth, SynthHouse) else house_or_truth
    pts = np.array([p for s in truth["storeys"] for r in s["rooms"] for p in r["polygon"]], float)
    return MapGrid.fit(pts[:, 0].min(), pts[:, 1].min(), pts[:, 0].max(), pts[:, 1].max(), resolution, margin)
