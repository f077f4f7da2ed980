"""``make_episodes``: the Spot the Difference episodes of a split, as a habitat PointNav-v1 dataset.

Plan (which floors, how many episodes each, which variants), then per scene: read each floor's
navigable layer, sample all its starts at once, format and compress the scene, write it. Scenes are
independent and may run in worker processes; each floor's randomness comes from (seed, scene, floor).
"""
from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path

from ..errors import SomgenError
from ..layout import DATASETS_ROOT as DATASETS_ROOT  # re-exported
from ..layout import FLOOR_DIR_RE, SOM_NAME, default_episodes_path, som_path
from ..som.io import read_attrs
from ..stages import iter_tasks
from . import floor as floor_io
from .sample import floor_rng, sample_starts, start_mask
from .splits import MIN_PER_FLOOR, SPLIT_NAMES, check_episodes_per_floor, floor_counts, load_split
from ..fingerprint import Fingerprint, file_sha256, resume
from .write import FloorEpisodes, SplitWriter, check_layout, format_floor, read_fingerprint, scene_member

log = logging.getLogger("somgen")

#: Splits with more episodes than this use the ``content/<scene>.json.gz`` layout when ``content=None``.
CONTENT_THRESHOLD = 100_000
#: The paper's time budget T, in agent steps.
TIME_BUDGET = 1000
_LIST = 5


@dataclass(frozen=True)
class FloorJob:
    """One floor to sample: where its SOM and variants are and how many episodes it gets."""

    scene: str
    floor: int
    som: Path
    count: int


@dataclass(frozen=True)
class Plan:
    """A split's work: its dataset and habitat folder names and, per scene, the floors to sample."""

    dataset: str
    folder: str
    scenes: list[tuple[str, list[FloorJob]]]

    @property
    def num_episodes(self) -> int:
        """Episodes the split file will hold."""
        return sum(j.count for _, jobs in self.scenes for j in jobs)


def _listing(items: list[str]) -> str:
    shown = ", ".join(items[:_LIST])
    return shown + (f" and {len(items) - _LIST} more" if len(items) > _LIST else "")


def _plan_paper(split_name: str, soms: Path, episodes_per_floor: int | None, allow_missing: bool) -> Plan:
    split = load_split(split_name)
    scenes, missing = [], []
    for spec in split.scans:
        counts = ([episodes_per_floor] * len(spec.floors) if episodes_per_floor
                  else floor_counts(spec.episodes, len(spec.floors), split.floor_multiple))
        jobs = [FloorJob(spec.scan, f, som_path(soms, spec.scan, f), n) for f, n in zip(spec.floors, counts)]
        present = [j for j in jobs if j.som.is_file()]
        if not present:
            missing.append(f"{spec.scan} (all {len(jobs)} floors)")
        else:
            missing += [f"{spec.scan}/floor_{j.floor}" for j in jobs if not j.som.is_file()]
            scenes.append((spec.scan, present))
    if missing:
        what = f"{len(missing)} of the {split.name} split's scans/floors have no som.h5: {_listing(missing)}"
        if not allow_missing:
            raise SomgenError(soms, what, "build them with 'somgen build-som' (<soms>/<scan>/floor_<k>/som.h5) "
                              "or pass --allow-missing to skip them")
        log.warning("skipping missing floors: %s", what)
    if not scenes:
        raise SomgenError(soms, f"none of the {split.name} split's scans is there", "build them with 'somgen build-som'")
    return Plan(split.dataset, split.folder, scenes)


def _custom_floor(som: Path) -> int:
    m = FLOOR_DIR_RE.match(som.parent.name)
    if m:
        return int(m.group(1))
    index = read_attrs(som).get("floor_index")
    if index is None:
        raise SomgenError(som, "its folder is not floor_<k> and it has no floor_index attribute",
                          "lay SOMs out as <scene>/floor_<k>/som.h5")
    return int(index)


def _plan_custom(soms: Path, episodes_per_floor: int | None) -> Plan:
    per_floor = episodes_per_floor or MIN_PER_FLOOR
    by_scene: dict[str, dict[int, Path]] = {}
    for som in sorted(soms.rglob(SOM_NAME)):
        parent = som.parent.parent
        scene = soms.resolve().name if parent == soms else parent.relative_to(soms).as_posix().replace("/", "__")
        floor = _custom_floor(som)
        floors = by_scene.setdefault(scene, {})
        if floor in floors:
            raise SomgenError(som, f"floor {floor} of scene {scene} is also {floors[floor]}", "keep one SOM per floor")
        floors[floor] = som
    if not by_scene:
        raise SomgenError(soms, "no som.h5 found", "build SOMs with 'somgen build-som' first")
    scenes = [(s, [FloorJob(s, f, p, per_floor) for f, p in sorted(fl.items())]) for s, fl in sorted(by_scene.items())]
    return Plan("custom", "custom", scenes)


def _check_variants(plan: Plan) -> None:
    """Every floor has its manipulated variants (they are what an episode hands the agent)."""
    lacking = [j for _, jobs in plan.scenes for j in jobs if not floor_io.find_variants(j.som.parent)]
    if lacking:
        first = lacking[0].som
        raise SomgenError(first.parent, f"{len(lacking)} floor(s) have no variant_XX.h5: "
                          f"{_listing([f'{j.scene}/floor_{j.floor}' for j in lacking])}",
                          f"make them with 'somgen manipulate {first}' (and likewise for each listed floor)")


def _scene_task(args: tuple) -> tuple[str, int, bytes]:
    """Sample, format and compress one scene (runs in a worker process when jobs > 1)."""
    scene, jobs, root, seed, clearance, time_budget, content, first = args
    texts = []
    for job in jobs:
        fm = floor_io.read_floor(job.som)
        variants = floor_io.find_variants(job.som.parent)
        for k, v in enumerate(variants):
            floor_io.check_variant(v, k, fm.grid.shape)
        mask = start_mask(fm.navigable, fm.grid, clearance)
        if not mask.any():
            raise SomgenError(job.som, f"no navigable cell keeps {clearance} m clearance in the floor's largest "
                              "navigable area", "lower --clearance or rebuild the SOM")
        starts = sample_starts(mask, fm.grid, fm.floor_height, job.count, floor_rng(seed, scene, job.floor))
        ep = FloorEpisodes(scene, fm.scene_id or scene, job.floor, job.som.relative_to(root).as_posix(),
                           [v.relative_to(root).as_posix() for v in variants], starts.positions, starts.headings,
                           time_budget)
        texts.append(format_floor(ep, starts.rotations))
    return scene, sum(job.count for job in jobs), scene_member(texts, content, first)


def default_out(dataset: str, folder: str) -> Path:
    """``data/datasets/spot_the_difference/<dataset>/v1/<split>/<split>.json.gz`` (relative to the cwd)."""
    return default_episodes_path(dataset, folder)


def plan_episodes(split: str, soms: str | os.PathLike, episodes_per_floor: int | None = None,
                  allow_missing: bool = False) -> Plan:
    """Which floors of ``split`` are under ``soms`` and how many episodes each gets (nothing is read yet)."""
    soms = Path(soms)
    if split not in SPLIT_NAMES:
        raise SomgenError(None, f"unknown split {split!r}", f"choose one of {', '.join(SPLIT_NAMES)}")
    if not soms.is_dir():
        raise SomgenError(soms, "no such folder", "give the folder of SOMs (<scene>/floor_<k>/som.h5)")
    if episodes_per_floor is not None:
        check_episodes_per_floor(int(episodes_per_floor))
    if split == "custom":
        plan = _plan_custom(soms, episodes_per_floor)
    else:
        plan = _plan_paper(split, soms, episodes_per_floor, allow_missing)
    _check_variants(plan)
    return plan


def episodes_fingerprint(plan: Plan, root: Path, **settings) -> Fingerprint:
    """The split file's fingerprint: its settings, the plan's counts and every SOM's and variant's content hash."""
    inputs = {}
    for _, jobs in plan.scenes:
        for job in jobs:
            for p in [job.som, *floor_io.find_variants(job.som.parent)]:
                inputs[p.relative_to(root).as_posix()] = file_sha256(p)
    counts = {f"{j.scene}/{j.floor}": j.count for _, jobs in plan.scenes for j in jobs}
    return Fingerprint("episodes", {**settings, "episodes_per_floor": counts}, inputs)


def make_episodes(split: str, soms_dir: str | os.PathLike, out: str | os.PathLike | None = None,
                  episodes_per_floor: int | None = None, seed: int = 0, allow_missing: bool = False,
                  clearance: float = 0.2, time_budget: int = TIME_BUDGET, content: bool | None = None,
                  progress: bool = True, jobs: int = 1, overwrite: bool = False, executor=None) -> Path:
    """Write the episodes of ``split`` for the SOMs under ``soms_dir``; returns the episode file.

    Args:
        split: ``train``, ``val``, ``test``, ``gibson-val`` (the paper's tables) or ``custom`` (every
            ``som.h5`` under ``soms_dir``).
        soms_dir: the data root: ``<scene>/floor_<k>/som.h5`` with ``variant_00.h5 ..`` beside each.
            Episode ``info`` paths are relative to it.
        out: the split file; default :func:`default_out` (relative to the cwd).
        episodes_per_floor: a fixed count per floor (at least 10, a multiple of 10) instead of the
            paper's per-scan totals; ``custom`` defaults to 10.
        seed: the floors' random streams come from (seed, scene, floor).
        allow_missing: skip (with a warning) scans/floors of the split that are not under ``soms_dir``.
        clearance: metres of navigable floor every start keeps around it.
        time_budget: ``info.time_budget`` in agent steps (the paper's T = 1000).
        content: habitat's ``content/<scene>.json.gz`` layout; ``None`` picks it for train or more than
            100 000 episodes.
        jobs: worker processes over scenes (or ``executor``; the output does not depend on it).
        overwrite: rewrite an existing output made from other inputs or settings (else refused; one of the
            same fingerprint is kept).
    """
    soms = Path(soms_dir)
    plan = plan_episodes(split, soms, episodes_per_floor, allow_missing)
    out = Path(out) if out is not None else default_out(plan.dataset, plan.folder)
    if int(seed) < 0:
        raise SomgenError(None, f"seed {seed} is negative", "give a seed >= 0")
    use_content = (split == "train" or plan.num_episodes > CONTENT_THRESHOLD) if content is None else bool(content)
    fp = episodes_fingerprint(plan, soms, split=split, seed=int(seed), clearance=float(clearance),
                              time_budget=int(time_budget), content=use_content)
    if resume(out, *read_fingerprint(out), fp, overwrite):
        log.info("%s is up to date, kept (use --overwrite to rewrite it)", out)
        return out
    check_layout(out, use_content)
    tasks = [(scene, scene_jobs, soms, int(seed), float(clearance), int(time_budget), use_content, i == 0)
             for i, (scene, scene_jobs) in enumerate(plan.scenes)]
    members = iter_tasks(_scene_task, tasks, jobs=int(jobs), executor=executor, desc=f"episodes {split}", unit="ep",
                         progress=progress, labels=[f"scene {scene}" for scene, _ in plan.scenes],
                         weights=[sum(j.count for j in scene_jobs) for _, scene_jobs in plan.scenes])
    with SplitWriter(out, use_content, fp.to_dict()) as writer:
        for scene, _, member in members:
            writer.add(scene, member)
    log.info("wrote %d episodes on %d floors of %d scenes to %s", plan.num_episodes,
             sum(len(j) for _, j in plan.scenes), len(plan.scenes), out)
    return out
