"""``manipulate``: ten plausible outdated layouts (variants) per floor SOM.

A variant is the original SOM with some objects removed or moved (rules.py, placement.py); its
``VariantInfo`` records one op per object changed and ``diff = B(occ_original) - B(occ_variant)``.
The explorable channel and the ``navigable`` mask are the original's: navigable is where episodes may
start, and the real environment the agent moves in is the original scene.

Determinism: variant ``k`` of a floor draws its random numbers only from
``(seed, scene_id, floor_index, k, attempt)`` hashed with SHA-256 into a ``numpy.random.SeedSequence``.
``attempt`` starts at 0 and grows only when that variant makes no change or equals an earlier variant of
the floor, a check made in variant order after all are computed, so outputs do not depend on ``--jobs``.
"""
from __future__ import annotations

import hashlib
import json
import logging
import os
import dataclasses
import time
from collections import Counter, defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from .. import defaults as D
from ..atomic import write_text_atomic
from ..layout import MANIPULATE_SUMMARY_NAME, variant_path
from ..layout import variant_name as variant_name  # re-exported: callers import it from here
from ..errors import SomgenError
from ..locks import output_locks
from ..stages import RERUN_TODO, Failure, TasksFailed, run_tasks
from ..fingerprint import KEY as FINGERPRINT, Fingerprint, file_sha256, resume
from ..som.container import SOM, VariantInfo
from ..som.io import read_attrs, read_som, write_som
from .objects import CHANGEABLE_ACTIONS, SomObject, channel_masks, content_bbox, find_objects, tau_threshold
from .pieces import FreePieces
from .placement import (PlacementConfig, Placement, Workspace, disk, keepout_mask, load_placement, object_patch,
                        keepout_channels, room_labels, room_of, wall_channels)
from .rules import MOVABLE_ACTIONS, ChangeRates, dependents, load_rates, plan_changes
from .skip import MIN_OBJECTS, NoMovableObjects, clear_skipped, movable_count, skip_record

log = logging.getLogger("somgen")

SUMMARY_NAME = MANIPULATE_SUMMARY_NAME
MAX_ATTEMPTS = 16
#: Attempts after which keep_one_per_class is relaxed for a variant that could change nothing else.
RELAX_AFTER = MAX_ATTEMPTS // 2
#: The ``reason`` of a planned move that found no place and became a removal.
FELL_BACK = "sampled for a move but no valid place was found"
DEFAULT_MIN_AREA = D.MIN_AREA_CELLS


def variant_rng(seed: int, scene_id: str, floor_index: int, variant_index: int, attempt: int = 0) -> np.random.Generator:
    """The random stream of one variant attempt, a function of its identity alone."""
    key = json.dumps([int(seed), str(scene_id), int(floor_index), int(variant_index), int(attempt)])
    entropy = int.from_bytes(hashlib.sha256(key.encode("utf-8")).digest()[:16], "big")
    return np.random.default_rng(np.random.SeedSequence(entropy))


@dataclass
class FloorModel:
    """What every variant of a floor shares: the original, its objects, the crop, keep-out band and obstacles."""

    som: SOM
    objects: list[SomObject]
    crop: tuple[int, int, int, int]
    keepout: np.ndarray
    obstacle: np.ndarray
    tau: float
    min_area_cells: int
    placement: PlacementConfig
    rooms: np.ndarray | None = None
    walls: np.ndarray | None = None
    explorable: np.ndarray | None = None
    label_s: float = 0.0
    by_key: dict = field(default_factory=dict)

    _pieces: FreePieces | None = None
    _scratch: np.ndarray | None = None
    _touched: list = field(default_factory=list)
    _original_digest: str | None = None

    def __post_init__(self) -> None:
        self.by_key = {o.key: o for o in self.objects}

    def original_digest(self) -> str:
        """:func:`crop_digest` of the original on the crop (hashed once per floor; the base of every variant's)."""
        if self._original_digest is None:
            self._original_digest = crop_digest(self.som.data, self.crop)
        return self._original_digest

    def pieces(self) -> FreePieces:
        """The pieces of the original's eroded free space (labelled once per floor; variants copy them)."""
        if self._pieces is None:
            explorable = self.explorable
            free = explorable if explorable is not None else np.ones(self.obstacle.shape, bool)

            def original(r0: int, c0: int, r1: int, c1: int) -> np.ndarray:
                return free[r0:r1, c0:c1] & ~self.obstacle[r0:r1, c0:c1]

            self._pieces = FreePieces(original, self.obstacle.shape,
                                      disk(self.placement.agent_radius_m / self.som.grid.resolution))
        return self._pieces

    def scratch(self) -> np.ndarray:
        """A writable copy of the original's data, reused by every ``make_variant(reuse=True)``: the cells the
        previous variant edited are put back (time proportional to its edits, not to the map)."""
        if self._scratch is None:
            self._scratch = self.som.data.copy()
        else:
            r0, c0 = self.crop[:2]
            for a, b, c, d in self._touched:
                self._scratch[a + r0:c + r0, b + c0:d + c0] = self.som.data[a + r0:c + r0, b + c0:d + c0]
        self._touched = []
        return self._scratch

    @property
    def scene_id(self) -> str:
        """The SOM's ``scene_id`` attribute ("" if absent): part of every variant's random-stream identity."""
        return str(self.som.meta.get("scene_id", ""))

    @property
    def floor_index(self) -> int:
        """The SOM's ``floor_index`` attribute (0 if absent): part of every variant's random-stream identity."""
        return int(self.som.meta.get("floor_index", 0))

    def objects_per_class(self) -> dict[str, int]:
        """Number of objects per class name (for the floor summary)."""
        return dict(sorted(Counter(o.class_name for o in self.objects).items()))


def _check_variant_count(variants: int) -> None:
    if int(variants) < 1:
        raise SomgenError(None, f"variants must be at least 1, got {variants}", "ask for variants=1 or more", ("variants",))


def _check_objects_settings(tau: float, min_area_cells: int) -> None:
    if not 0.0 < float(tau) <= 1.0:
        raise SomgenError(None, f"tau must be in (0, 1], got {tau}", "use e.g. tau=0.5", ("tau",))
    if int(min_area_cells) < 1:
        raise SomgenError(None, f"the minimum object area must be at least 1 cell, got {min_area_cells}",
                          "use e.g. min_area_cells=16", ("min_area_cells",))


def _no_movable(source, tau: float, min_area_cells: int) -> NoMovableObjects:
    return NoMovableObjects(source, f"no movable objects (no Removal or Displacement component of at least "
                            f"{min_area_cells} cells with p >= {tau})",
                            "nothing to manipulate on this floor: check the preset's actions or lower min_area_cells")


def prepare_floor(som: SOM, tau: float = D.TAU, min_area_cells: int = DEFAULT_MIN_AREA,
                  placement: PlacementConfig | dict | None = None, source=None) -> FloorModel:
    """Label the floor's objects once; raises SomgenError (naming ``source``) if none can change."""
    t0 = time.perf_counter()
    _check_objects_settings(tau, min_area_cells)
    cfg = load_placement(placement)
    crop = content_bbox(som.data)
    if crop is None:
        raise _no_movable(source, tau, min_area_cells)
    r0, c0, r1, c1 = crop
    data = som.data[r0:r1, c0:c1]
    C, thr = som.num_classes, tau_threshold(tau)
    labelled = som.preset.channels_with_action(*CHANGEABLE_ACTIONS)
    doors = keepout_channels(som.preset, cfg)
    static = wall_channels(som.preset)
    singles = sorted(set(labelled) | set(doors))
    # one pass over the crop for every mask the floor model needs (docs/manipulate.md "Speed")
    masks = channel_masks(data, [((c,), thr) for c in singles]
                          + [(range(C), 128), ((C,), 128), (static, 128)])
    by_channel = dict(zip(singles, masks))
    obstacle, explorable, walls = masks[len(singles):]
    objects = find_objects(som, tau, min_area_cells, bbox=crop, masks=by_channel)
    if not any(o.action in MOVABLE_ACTIONS for o in objects):
        raise _no_movable(source, tau, min_area_cells)
    keepout = keepout_mask(data, som.preset, cfg, thr, som.grid.resolution, by_channel)
    walls_or_none = walls if static else None
    rooms = room_labels(data, som.preset, keepout, walls_or_none) if cfg.same_room else None
    model = FloorModel(som, objects, crop, keepout, obstacle, tau, min_area_cells, cfg, rooms=rooms,
                       walls=walls_or_none, explorable=explorable)
    model.label_s = time.perf_counter() - t0
    return model


def _op(obj: SomObject, model: FloorModel, action: str, reason: str, **extra) -> dict:
    """One ops record (JSON-ready): class, ids, action, reason, footprint boxes and centres."""
    grid = model.som.grid
    cr, cc = obj.centre()
    x, z = grid.cell_to_world(cr, cc)
    rec = {"class": obj.class_name, "class_index": obj.class_index, "instance_id": obj.instance_id,
           "action": action, "reason": reason, "area_cells": obj.area, "bbox_before": list(obj.bbox),
           "centre_before_xz": [round(float(x), 4), round(float(z), 4)], "bbox_after": None,
           "centre_after_xz": None, "rotation_k": None}
    rec.update(extra)
    return rec


def crop_digest(data: np.ndarray, crop: tuple[int, int, int, int]) -> str:
    """SHA-256 of ``data`` on ``crop`` in row-major order, hashed row by row (no copy of the crop)."""
    r0, c0, r1, c1 = crop
    h = hashlib.sha256()
    for row in data[r0:r1, c0:c1]:
        h.update(row.data if row.flags.c_contiguous else np.ascontiguousarray(row).data)
    return h.hexdigest()


def _edit_cells(boxes: list[tuple[int, int, int, int]], shape: tuple[int, int]) -> np.ndarray:
    """Sorted distinct row-major indices (on a crop of ``shape``) of the cells inside any of ``boxes``."""
    inside = np.zeros(shape, bool)
    for a, b, c, d in boxes:
        inside[a:c, b:d] = True
    return np.flatnonzero(inside)


def edits_digest(data: np.ndarray, original: np.ndarray, crop: tuple[int, int, int, int],
                 boxes: list[tuple[int, int, int, int]], base: str) -> str:
    """The variant's ``digest``: SHA-256 of ``base`` (the original's :func:`crop_digest`), then the row-major
    indices (int64 little-endian) of the crop cells where ``data`` differs from ``original``, then those
    cells' values.

    It names the variant's data on the crop as exactly as a hash of the whole crop would (equal data, equal
    digest; the index list's length fixes where the values start), but reads and hashes only the cells of the
    edited windows ``boxes`` (crop coordinates; every cell that differs lies in one); what still scales with the
    crop is one bool mask of it and its ``flatnonzero`` (on a 3001 x 3001 map, measured: 0.5 ms for the
    ``flatnonzero`` of a mostly-False mask, against 0.27 s to hash a whole 43-class crop).
    """
    r0, c0, r1, c1 = crop
    cells = _edit_cells(boxes, (r1 - r0, c1 - c0))
    rows, cols = np.divmod(cells, c1 - c0)
    new, old = data[rows + r0, cols + c0], original[rows + r0, cols + c0]
    differs = (new != old).any(axis=-1) if new.ndim > 1 else new != old
    h = hashlib.sha256(base.encode("ascii"))
    h.update(cells[differs].astype("<i8").tobytes())
    h.update(np.ascontiguousarray(new[differs]).tobytes())
    return h.hexdigest()


@dataclass
class VariantResult:
    """A computed variant plus what its summary line and the benchmark need."""

    som: SOM
    digest: str
    changed: bool
    place_s: float
    search_s: float = 0.0


def make_variant(model: FloorModel, variant_index: int, seed: int, attempt: int = 0,
                 rates: ChangeRates | dict | None = None, original: str = "som.h5", reuse: bool = False) -> VariantResult:
    """Build one variant of ``model``'s floor (in memory); see the module docstring for the rules.

    ``reuse``: the variant's data is the model's :meth:`FloorModel.scratch` buffer instead of a copy of the
    map: valid only until the next ``reuse`` call on this model (for a caller that writes it and moves on).
    """
    t0 = time.perf_counter()
    rates = load_rates(rates)
    if attempt >= RELAX_AFTER and rates.keep_one_per_class:
        # a floor where nothing else could change (one object per class, no room to move): the last object of a
        # class may go after RELAX_AFTER attempts rather than the floor failing
        rates = dataclasses.replace(rates, keep_one_per_class=False)
    som, C = model.som, model.som.num_classes
    rng = variant_rng(seed, model.scene_id, model.floor_index, variant_index, attempt)
    data = model.scratch() if reuse else som.data.copy()
    r0, c0, r1, c1 = model.crop
    ws = Workspace(data[r0:r1, c0:c1], C, model.keepout, model.placement, som.grid.resolution, model.obstacle,
                   model.walls, model.explorable, model.pieces())
    if reuse:
        model._touched = ws.touched
    offset = (r0, c0)
    gone: set = set()
    ops: list[dict] = []
    search_s = 0.0

    def lift(obj: SomObject) -> tuple[tuple[int, int, int, int], np.ndarray]:
        box, patch = object_patch(som.data[r0:r1, c0:c1], obj, offset)
        ws.clear(obj.class_index, box[0], box[1], obj.mask)
        gone.add(obj.key)
        return box, patch

    alive = Counter(o.class_name for o in model.objects)

    def last_of_class(obj: SomObject) -> bool:
        return rates.keep_one_per_class and obj.action in MOVABLE_ACTIONS and alive[obj.class_name] <= 1

    for change in plan_changes(model.objects, rates, rng):
        obj = model.by_key[change.key]
        if obj.key in gone or (change.kind == "remove" and last_of_class(obj)):
            continue
        deps = dependents(obj.key, model.by_key, gone)
        box, patch = lift(obj)
        lifted = [(dep, parent, lift(dep)) for dep, parent in deps]
        if change.kind == "remove":
            verb, main = "removed", _op(obj, model, "removed", f"sampled for removal (rate {rates.probability(obj):g})")
        else:
            t_search = time.perf_counter()
            room = 0 if model.rooms is None else room_of(model.rooms, box, obj.mask)
            found = ws.find_place(obj.class_index, box, obj.mask, patch, rng, rooms=model.rooms, room=room)
            search_s += time.perf_counter() - t_search
            if isinstance(found, Placement):
                verb = "moved"
                after = (found.row + r0, found.col + c0, found.row + r0 + found.mask.shape[0],
                         found.col + c0 + found.mask.shape[1])
                rr, cc = np.nonzero(found.mask)
                x, z = som.grid.cell_to_world(rr.mean() + after[0], cc.mean() + after[1])
                main = _op(obj, model, "moved", "sampled for a move", bbox_after=list(after),
                           centre_after_xz=[round(float(x), 4), round(float(z), 4)], rotation_k=found.rotation_k,
                           tries=found.tries, rejected=dict(sorted(found.rejected.items())))
            elif rates.on_no_place == "leave" or last_of_class(obj):
                ws.paste(obj.class_index, box[0], box[1], obj.mask, patch)
                for dep, _, (dbox, dpatch) in lifted:
                    ws.paste(dep.class_index, dbox[0], dbox[1], dep.mask, dpatch)
                    gone.discard(dep.key)
                gone.discard(obj.key)
                why = "the last of its class" if rates.on_no_place != "leave" else "no valid place was found"
                ops.append(_op(obj, model, "left", f"sampled for a move but {why}",
                               rejected=dict(sorted(found.items()))))
                continue
            else:
                verb, main = "removed", _op(obj, model, "removed", FELL_BACK,
                                            rejected=dict(sorted(found.items())))
        if verb == "removed":
            alive[obj.class_name] -= 1
        for dep, parent, _ in lifted:
            p = model.by_key[parent]
            how = verb if parent == obj.key else "removed"
            ops.append(_op(dep, model, "removed_with", f"overlaps {p.class_name} #{p.instance_id}, which was {how}",
                           **{"with": {"class": p.class_name, "class_index": p.class_index, "instance_id": p.instance_id}}))
        ops.append(main)

    diff = np.zeros(som.shape, dtype=np.int8)
    for a, b, c, d in ws.touched:   # the obstacles change only inside the edited windows
        diff[a + r0:c + r0, b + c0:d + c0] = model.obstacle[a:c, b:d].view(np.int8) - ws.obstacle[a:c, b:d].view(np.int8)
    digest = edits_digest(data, som.data, model.crop, ws.touched, model.original_digest())
    changed = any(op["action"] != "left" for op in ops)
    meta = {k: v for k, v in som.meta.items() if k != FINGERPRINT}   # the original's is not the variant's
    meta["manipulation"] = {"digest": digest, "attempt": attempt, "tau": model.tau,
                            "min_area_cells": model.min_area_cells, "rates": rates.to_dict(),
                            "placement": model.placement.to_dict()}
    variant = SOM(data, som.navigable.copy(), som.grid, som.preset, meta,
                  VariantInfo(variant_index, int(seed), original, ops, diff))
    return VariantResult(variant, digest, changed, time.perf_counter() - t0, search_s)


def variant_record(variant: SOM, file: str | None = None) -> dict:
    """The summary line of a variant, a function of its ops and diff."""
    assert variant.variant is not None  # (a variant's SOM)
    ops, diff = variant.variant.ops, variant.variant.diff
    counts = Counter(op["action"] for op in ops)
    rejected: Counter = Counter()
    for op in ops:
        rejected.update(op.get("rejected") or {})
    manip = variant.meta.get("manipulation") or {}
    return {"index": variant.variant.variant_index, "file": file, "attempt": manip.get("attempt"),
            "changes": sum(v for k, v in counts.items() if k != "left"),
            **{a: counts.get(a, 0) for a in ("removed", "moved", "removed_with", "left")},
            "cells_added": int((diff == 1).sum()), "cells_removed": int((diff == -1).sum()),
            "moves_planned": sum(1 for op in ops if op["action"] == "moved" or "for a move" in op["reason"]),
            "moves_fell_back": sum(1 for op in ops if op["action"] == "removed" and op["reason"] == FELL_BACK),
            "rejected_moves": dict(sorted(rejected.items()))}


# ---------------------------------------------------------------------------------------------- files
@dataclass(frozen=True)
class _Settings:
    variants: int
    seed: int
    tau: float
    min_area_cells: int
    rates: dict
    placement: dict


    def fingerprint(self, k: int | None, som_sha256: str) -> Fingerprint:
        """The fingerprint of variant ``k`` (None: the floor's summary) of a floor whose som.h5 hashes to ``som_sha256``."""
        which = {"variants": self.variants} if k is None else {"variant_index": int(k)}
        return Fingerprint("manipulate", {**which, "seed": self.seed, "tau": self.tau,
                                          "min_area_cells": self.min_area_cells, "rates": self.rates,
                                          "placement": self.placement},
                           {"som.h5": som_sha256})


@dataclass(frozen=True)
class _Floor:
    source: str
    out_dir: str
    original: str
    sha256: str = ""


_CACHE: dict = {}


def _freeze(model: FloorModel) -> FloorModel:
    """Make the arrays of a cached model read-only: a variant that wrote into them would leak into the next."""
    for a in (model.som.data, model.som.navigable, model.som.instances, model.keepout, model.obstacle, model.rooms,
              model.walls, model.explorable, *(o.mask for o in model.objects)):
        if a is not None:
            a.flags.writeable = False
    return model


def _model_for(floor: _Floor, s: _Settings) -> tuple[FloorModel, bool]:
    """The floor model of a SOM file, labelled once per process (one floor cached at a time), and whether it was new.

    Keyed by the file's content hash (``floor.sha256``), not its size and modification time: a SOM rebuilt
    in place within one clock tick with the same size was served from the old model (issue 15's flake).
    """
    key = (floor.sha256 or file_sha256(floor.source), s.tau, s.min_area_cells, json.dumps(s.placement, sort_keys=True))
    fresh = key not in _CACHE
    if fresh:
        _CACHE.clear()
        som = read_som(floor.source)
        _CACHE[key] = _freeze(prepare_floor(som, s.tau, s.min_area_cells, s.placement, source=floor.source))
    return _CACHE[key], fresh


def _movable_here(floor: _Floor, s: _Settings) -> tuple[int, float]:
    """Movable objects of a floor, counted on the floor model this process labels anyway (serial runs: the
    model is then cached for the variants, so the floor is labelled once, not twice), and the seconds
    spent labelling it here (0 when it was cached)."""
    try:
        model, fresh = _model_for(floor, s)
    except NoMovableObjects:
        return 0, 0.0
    return sum(o.action in MOVABLE_ACTIONS for o in model.objects), model.label_s if fresh else 0.0


def _task(floor: _Floor, k: int, attempt: int, s: _Settings, keep: bool, write: bool = True,
          avoid: frozenset = frozenset()) -> dict:
    """Compute one variant attempt and write it if it changed something and its digest is not in ``avoid``."""
    model, fresh = _model_for(floor, s)
    label_s = model.label_s if fresh else 0.0
    res = make_variant(model, k, s.seed, attempt, s.rates, floor.original, reuse=not keep)
    out = {"digest": res.digest, "changed": res.changed, "label_s": label_s, "place_s": res.place_s,
           "write_s": 0.0, "objects": model.objects_per_class()}
    if res.changed and write and res.digest not in avoid:
        t1 = time.perf_counter()
        path = variant_path(floor.out_dir, k)
        res.som.meta[FINGERPRINT] = s.fingerprint(k, floor.sha256).to_dict()
        write_som(path, res.som)
        out["write_s"] = time.perf_counter() - t1
        out["record"] = variant_record(res.som, path.name)
    if keep:
        out["som"] = res.som
    return out


def _variant_task(args: tuple) -> dict:
    return _task(*args)


def _existing(path: Path, fp: Fingerprint, overwrite: bool) -> dict | None:
    """Digest and summary line of a complete variant file of fingerprint ``fp`` already there, or None if it
    must be (re)made; a complete variant made differently is refused by the resume rule."""
    try:
        attrs = read_attrs(path) if path.exists() else None
    except SomgenError:
        attrs = None
    if not resume(path, attrs is not None, (attrs or {}).get(FINGERPRINT), fp, overwrite):
        return None
    som = read_som(path)
    manip = som.meta.get("manipulation") or {}
    return {"digest": manip.get("digest"), "changed": True, "record": variant_record(som, path.name), "skipped": True}


def _floors(paths: list, out_dir) -> list[_Floor]:
    """Validate the inputs and decide where each floor's variants go."""
    floors: list[_Floor] = []
    seen: dict[str, Path] = {}  # destination -> the SOM whose variants go there
    for p in paths:
        p = Path(p)
        attrs = read_attrs(p)
        if "variant_index" in attrs:
            raise SomgenError(p, f"is a manipulated variant (variant_index {attrs['variant_index']}), not a floor's SOM",
                              "give the floor's som.h5")
        dest = p.parent if out_dir is None else Path(out_dir) / p.resolve().parent.parent.name / p.resolve().parent.name
        key = os.path.abspath(dest)
        if key in seen:
            raise SomgenError(p, f"its variants would go to {dest}, like those of {seen[key]}",
                              "give SOMs in distinct <scene>/floor_<k> folders or run them separately")
        seen[key] = p
        original = os.path.relpath(os.path.abspath(p), os.path.abspath(dest))
        floors.append(_Floor(str(p), str(dest), Path(original).as_posix(), file_sha256(p)))
    return floors


def _gets_variants(f: _Floor, s: _Settings, min_objects: int, here: bool, skipped: list, timings: dict[str, float]) -> bool:
    """Whether floor ``f`` has enough movable objects for variants; if not, its skip is recorded (in ``skipped``
    and its folder). ``here``: count them on the floor model this process then makes the variants from
    (its labelling time goes into ``timings``)."""
    if here:
        count, label_s = _movable_here(f, s)
        timings["label_s"] += label_s
    else:
        count = movable_count(f.source, s.tau, s.min_area_cells)
    if count < min_objects:
        rec = {**skip_record(f.out_dir, f.original, count, min_objects, s.tau, s.min_area_cells), "path": f.source}
        log.warning("%s: skipped, no variants: %s", f.source, rec["reason"])
        skipped.append(rec)
        return False
    clear_skipped(f.out_dir)
    return True


def manipulate_files(paths: list, variants: int = 10, seed: int = 0, out_dir=None, tau: float = D.TAU,
                     min_area_cells: int = DEFAULT_MIN_AREA, rates: ChangeRates | dict | None = None,
                     placement: PlacementConfig | dict | None = None, overwrite: bool = False, jobs: int = 1,
                     progress: bool = True, keep: bool = False, keep_going: bool = False, executor=None,
                     min_objects: int = MIN_OBJECTS) -> dict:
    """Write ``variant_XX.h5`` files and a summary for each SOM file; the engine of the CLI and of ``manipulate``.

    Floors with fewer than ``min_objects`` movable objects are skipped with a warning and a
    ``manipulate_skipped.json`` record (:mod:`somgen.manipulation.skip`). Returns ``{"floors": [summary,
    ...], "timings": {...}, "variants": {(floor, k): SOM}, "paths": [[variant path, ...] per floor],
    "sources": [som path per floor], "skipped": [record per skipped floor]}`` (SOMs only with ``keep``
    and ``jobs == 1``); the lists other than ``skipped`` hold the floors that got variants. With
    ``keep_going`` the other floors are made when one fails, then :class:`somgen.stages.TasksFailed` lists
    the failures.

    A serial run takes one floor at a time, its skip decided just before its variants on the model they
    use (the model cache holds one floor, so each floor is labelled once); workers get every floor at once.
    """
    _check_variant_count(variants)
    _check_objects_settings(tau, min_area_cells)
    s = _Settings(int(variants), int(seed), float(tau), int(min_area_cells), load_rates(rates).to_dict(),
                  load_placement(placement).to_dict())
    serial = int(jobs) <= 1 and executor is None
    given = _floors(list(paths), out_dir)
    floors: list[_Floor] = []
    skipped: list[dict] = []
    results: dict = {}
    timings: defaultdict[str, float] = defaultdict(float)
    kept: dict = {}
    keep_here = keep and jobs <= 1
    summaries = []
    failed: list[Failure] = []          # keep_going: per batch, its unreadable floors' variants, then its failed tasks
    tasks = 0

    def absorb(fi: int, k: int, out: dict) -> None:
        for t in ("label_s", "place_s", "write_s"):
            timings[t] += out.get(t, 0.0)
        if "som" in out:
            kept[fi, k] = out.pop("som")
        results[fi, k] = out

    def run_serial(fi: int, k: int, attempt: int, avoid: frozenset = frozenset(), last: bool = False) -> dict:
        """One attempt in this process; written only if it is new (or the last attempt)."""
        out = _task(floors[fi], k, attempt, s, keep_here, avoid=frozenset() if last else avoid)
        out["attempt"] = attempt
        return out

    for n, batch in enumerate([[f] for f in given] if serial else [given]):
        first = len(floors)
        for f in batch:
            try:
                if _gets_variants(f, s, min_objects, serial, skipped, timings):
                    floors.append(f)
            except SomgenError as exc:    # e.g. an unreadable SOM: with keep_going, every variant of it fails
                if not keep_going:
                    raise
                tasks += variants
                failed.extend((f"{f.source} variant {k}", exc) for k in range(variants))
        new = range(first, len(floors))
        desc = f"manipulate {n + 1}/{len(given)}" if serial and len(given) > 1 else "manipulate"  # one bar a floor
        with output_locks([floors[fi].out_dir for fi in new], ["variant_*.h5", SUMMARY_NAME]):
            todo = []
            for fi in new:
                for k in range(variants):
                    done = _existing(variant_path(floors[fi].out_dir, k), s.fingerprint(k, floors[fi].sha256),
                                     overwrite)
                    if done is None:
                        todo.append((fi, k))
                    else:
                        results[fi, k] = done
            tasks += len(todo)
            try:
                outs = run_tasks(_variant_task, [(floors[fi], k, 0, s, keep_here) for fi, k in todo],
                                 jobs=int(jobs), executor=executor, desc=desc, unit="variant",
                                 progress=progress, keep_going=keep_going,
                                 labels=[f"{floors[fi].source} variant {k}" for fi, k in todo])
            except TasksFailed as exc:
                failed.extend(exc.failed)
                outs = exc.results
            bad_floors = {fi for (fi, _), out in zip(todo, outs) if out is None}
            for (fi, k), out in zip(todo, outs):
                if out is not None:
                    absorb(fi, k, {**out, "attempt": 0})

            for fi in new:
                if fi in bad_floors:
                    continue
                seen: dict = {}
                duplicates = []
                for k in range(variants):
                    out = results[fi, k]

                    def retry(attempt: int, fi=fi, k=k, seen=seen) -> dict:
                        out = run_serial(fi, k, attempt, frozenset(seen), last=attempt + 1 == MAX_ATTEMPTS)
                        absorb(fi, k, out)
                        return out

                    start = out.get("attempt") or out.get("record", {}).get("attempt") or 0
                    same_as = settle_variant(k, out, start, retry, seen, floors[fi].source, variants)[1]
                    if same_as is not None:
                        duplicates.append({"index": k, "same_as": same_as})
                summaries.append(_write_summary(fi, floors[fi], s, results, duplicates))
    if failed:      # one count over the batches (a serial run has one per floor), with the runner's hint
        raise TasksFailed(None, f"{len(failed)} of {tasks} variants failed", RERUN_TODO, failed=failed)
    return {"floors": summaries, "timings": dict(timings), "variants": kept, "paths": [
        [str(variant_path(f.out_dir, k)) for k in range(variants)] for f in floors],
        "sources": [f.source for f in floors], "skipped": skipped}


def settle_variant(k: int, out: dict, attempt: int, retry: Callable[[int], dict], seen: dict, source,
                   variants: int) -> tuple[dict, int | None]:
    """Retry variant ``k`` from ``attempt`` on until it changed something and its ``digest`` is not among
    the earlier variants' (``seen``: digest -> index), at most :data:`MAX_ATTEMPTS` attempts in all.

    ``retry(attempt)`` computes an attempt and returns its ``changed``/``digest``. The last attempt is
    kept even when it repeats an earlier variant (a floor with too few objects). Returns the kept
    attempt's result and the index it repeats, or None (and ``seen`` gains its digest). Nothing
    changed in every attempt is an error.
    """
    while (not out["changed"] or out["digest"] in seen) and attempt + 1 < MAX_ATTEMPTS:
        attempt += 1
        out = retry(attempt)
    if not out["changed"]:
        raise SomgenError(source, f"variant {k} changed nothing in {MAX_ATTEMPTS} attempts",
                          "raise the change rates, use on_no_place='remove' or keep_one_per_class: false")
    same_as = seen.get(out["digest"])
    if same_as is None:
        seen[out["digest"]] = k
    else:
        log.warning("%s: variant %d equals variant %d after %d attempts (too few objects for %d different variants)",
                    source or "SOM", k, same_as, MAX_ATTEMPTS, variants)
    return out, same_as


def _write_summary(fi: int, floor: _Floor, s: _Settings, results: dict, duplicates: list) -> dict:
    """Write the floor's manipulate_summary.json (deterministic content: no timings)."""
    objects = next((results[fi, k]["objects"] for k in range(s.variants) if "objects" in results[fi, k]), None)
    path = Path(floor.out_dir) / SUMMARY_NAME
    if objects is None:
        if path.exists():
            try:
                return json.loads(path.read_text())
            except ValueError:
                pass
        objects = _model_for(floor, s)[0].objects_per_class()
    records = [results[fi, k]["record"] for k in range(s.variants)]
    rejected: Counter = Counter()
    for r in records:
        rejected.update(r["rejected_moves"])
    summary = {"som": floor.original, "seed": s.seed, "variants": s.variants, "tau": s.tau,
               "min_area_cells": s.min_area_cells, "rates": s.rates, "placement": s.placement,
               "objects_per_class": objects, "per_variant": records,
               "changes_per_variant": [r["changes"] for r in records],
               "moves_fell_back_share": round(sum(r.get("moves_fell_back", 0) for r in records)
                                              / max(1, sum(r.get("moves_planned", 0) for r in records)), 4),
               "rejected_moves": dict(sorted(rejected.items())), "duplicates": duplicates,
               FINGERPRINT: s.fingerprint(None, floor.sha256).to_dict()}
    write_text_atomic(path, json.dumps(summary, indent=1, sort_keys=True) + "\n")
    return summary


def manipulate(som, variants: int = 10, seed: int = 0, out_dir=None, tau: float = D.TAU,
               min_area_cells: int = DEFAULT_MIN_AREA, rates: ChangeRates | dict | None = None,
               overwrite: bool = False, jobs: int = 1, progress: bool = True,
               placement: PlacementConfig | dict | None = None) -> list[SOM]:
    """Make ``variants`` outdated layouts of one floor and return them.

    Args:
        som: a floor's SOM, or the path of its ``som.h5``.
        variants, seed: how many, and the seed of their random streams.
        out_dir: for a path, variants go beside it by default, or under ``out_dir/<scene>/<floor>/``;
            for an in-memory SOM, nothing is written unless ``out_dir`` is given (variants go straight
            into it, and ``original`` is ``"som.h5"``).
        tau, min_area_cells: objects are components of ``p_c >= tau`` of at least this many cells.
        rates, placement: :class:`ChangeRates` / :class:`PlacementConfig` or mappings of their fields.
        overwrite: remake variant files that are already complete.
        jobs: worker processes (file inputs only).
    """
    if isinstance(som, (str, os.PathLike)):
        run = manipulate_files([som], variants, seed, out_dir, tau, min_area_cells, rates, placement,
                               overwrite, jobs, progress, keep=True)
        if run["skipped"]:
            raise NoMovableObjects(som, f"skipped: {run['skipped'][0]['reason']}",
                                   "nothing to manipulate on this floor: lower min_area_cells or leave the floor out")
        return [run["variants"].get((0, k)) or read_som(p) for k, p in enumerate(run["paths"][0])]
    if not isinstance(som, SOM):
        raise SomgenError(None, f"expected a SOM or a path to som.h5, got {type(som).__name__}", "pass read_som(path)")
    if som.variant is not None:
        raise SomgenError(None, f"the SOM is a manipulated variant (variant_index {som.variant.variant_index})",
                          "give the floor's som.h5")
    _check_variant_count(variants)
    model = prepare_floor(som, tau, min_area_cells, placement)
    settings = _Settings(int(variants), int(seed), float(tau), int(min_area_cells), load_rates(rates).to_dict(),
                         model.placement.to_dict())
    som_digest = hashlib.sha256(np.ascontiguousarray(som.data).data).hexdigest()
    out: list[SOM] = []
    seen: dict[str, int] = {}  # digest -> variant index
    for k in tqdm(range(variants), desc="manipulate", unit="variant", disable=not progress):
        def attempt_(attempt: int, k=k) -> dict:
            res = make_variant(model, k, seed, attempt, rates)
            return {"changed": res.changed, "digest": res.digest, "res": res}

        res = settle_variant(k, attempt_(0), 0, attempt_, seen, None, variants)[0]["res"]
        if out_dir is not None:
            path = variant_path(out_dir, k)
            fp = settings.fingerprint(k, som_digest)
            if _existing(path, fp, overwrite) is None:
                res.som.meta[FINGERPRINT] = fp.to_dict()
                write_som(path, res.som)
        out.append(res.som)
    return out
