"""``make_episodes``: the Spot the Difference episodes of a split, as a habitat PointNav-v1 dataset.

Plan (which floors, how many episodes each, which variants), then per scene: read each floor's
navigable layer, sample all its starts at once, format and compress the scene, write it. Scenes are
independent and may run in worker processes; each floor's randomness comes from (seed, scene, floor).
"""
from __future__ import annotations

import logging
import os
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Iterator

import numpy as np

from .. import defaults as D
from ..errors import SHOWN, SomgenError, first_of
from ..layout import DATASETS_ROOT as DATASETS_ROOT  # re-exported
from ..layout import FLOOR_DIR_RE, SOM_NAME, default_episodes_path, som_path
from ..manipulation.skip import read_skipped
from ..som.io import grid_from_attrs, read_attrs
from ..locks import output_lock
from ..stages import TasksFailed, iter_tasks
from ..validate import integer, number
from . import floor as floor_io
from .floormap import load_floor_map, som_floor
from .sample import floor_rng, heading_quaternions, sample_starts, start_mask
from .splits import MIN_PER_FLOOR, PAPER_MAP_SIZES, SPLIT_NAMES, check_episodes_per_floor, floor_counts, load_split
from .starts import floor_starts, read_starts
from ..fingerprint import Fingerprint, file_sha256, resume
from .write import FloorEpisodes, SplitWriter, check_layout, format_floor, read_fingerprint, scene_member

log = logging.getLogger("somgen")

#: Splits with more episodes than this use the ``content/<scene>.json.gz`` layout when ``content=None``.
CONTENT_THRESHOLD = 100_000
#: The paper's time budget T, in agent steps.
TIME_BUDGET = D.TIME_BUDGET


@dataclass(frozen=True)
class FloorJob:
    """One floor to sample: where its SOM and variants are and how many episodes it gets."""

    scene: str
    floor: int
    som: Path
    count: int
    #: starts taken from ``--starts-from`` (positions (n, 3), headings (n,)), used before any sampled one
    given: tuple[np.ndarray, np.ndarray] | None = None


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
    return first_of(items, SHOWN, ", ")


def _plan_paper(split_name: str, soms: Path, episodes_per_floor: int | None, allow_missing: bool,
                floor_map: dict[str, dict[int, int]] | None = None) -> Plan:
    split = load_split(split_name)
    scenes, missing = [], []
    for spec in split.scans:
        counts = ([episodes_per_floor] * len(spec.floors) if episodes_per_floor
                  else floor_counts(spec.episodes, len(spec.floors), split.floor_multiple))
        jobs = [FloorJob(spec.scan, f, som_path(soms, spec.scan, som_floor(floor_map, spec.scan, f)), n)
                for f, n in zip(spec.floors, counts)]
        present = [j for j in jobs if j.som.is_file()]
        if not present:
            missing.append(f"{spec.scan} (all {len(jobs)} floors)")
        else:
            missing += [f"{spec.scan}/floor_{j.floor}" for j in jobs if not j.som.is_file()]
            scenes.append((spec.scan, present))
    if missing:
        what = f"{len(missing)} of the {split.name} split's scans/floors have no som.h5: {_listing(missing)}"
        if not allow_missing:
            raise SomgenError(soms, what, "build them with 'somgen build-som' (<soms>/<scan>/floor_<k>/som.h5); "
                              "the paper numbers floors its own way, so map its floors to somgen's with `floor_map` "
                              "(docs/datasets.md, 'somgen splits show'), or pass allow_missing=True to skip them",
                              ("floor_map", "allow_missing"))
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


def _check_variants(plan: Plan, allow_missing: bool = False) -> Plan:
    """Every floor has its manipulated variants (they are what an episode hands the agent).

    Floors that ``manipulate`` skipped (``manipulate_skipped.json``: no movable objects) are left out
    with a warning on the custom split or with ``allow_missing``; on a paper split they are an error
    naming each one. Floors not manipulated yet are an error naming the command that makes them.
    """
    lacking = [j for _, jobs in plan.scenes for j in jobs if not floor_io.find_variants(j.som.parent)]
    if not lacking:
        return plan
    skipped = [j for j in lacking if read_skipped(j.som.parent) is not None]
    todo = [j for j in lacking if read_skipped(j.som.parent) is None]
    if todo:
        first = todo[0].som
        raise SomgenError(first.parent, f"{len(todo)} floor(s) have no variant_XX.h5: "
                          f"{_listing([f'{j.scene}/floor_{j.floor}' for j in todo])}",
                          f"make them with 'somgen manipulate {' '.join(str(j.som) for j in todo[:SHOWN])}'"
                          + (" (and the other listed floors)" if len(todo) > SHOWN else ""))
    names = _listing([f"{j.scene}/floor_{j.floor}" for j in skipped])
    if plan.dataset != "custom" and not allow_missing:
        raise SomgenError(skipped[0].som.parent, f"{len(skipped)} floor(s) of the {plan.folder} split were skipped by "
                          f"manipulate (too few movable objects, see manipulate_skipped.json): {names}",
                          "pass allow_missing=True to leave them out (the split is then not the paper's)", ("allow_missing",))
    log.warning("leaving out %d floor(s) that manipulate skipped (too few movable objects): %s", len(skipped), names)
    drop = {(j.scene, j.floor) for j in skipped}
    scenes = [(s, kept) for s, jobs in plan.scenes if (kept := [j for j in jobs if (j.scene, j.floor) not in drop])]
    if not scenes:
        raise SomgenError(skipped[0].som.parent, "every floor was skipped by manipulate (too few movable objects)",
                          "there is nothing to make episodes of: rebuild the SOMs with labels that name the "
                          "furniture (`labels`) or use other scenes", ("labels",))
    return Plan(plan.dataset, plan.folder, scenes)


def _kept(members, labels: list[str], failed: list) -> Iterator:
    """The runner's results; with ``keep_going`` the tasks that failed as a whole join ``failed`` at the end."""
    try:
        yield from members
    except TasksFailed as exc:
        failed += [(labels.index(name), name, err) for name, err in exc.failed]


def _floors_failed(failed: list[tuple[int, str, SomgenError]], plan: Plan, out: Path | None = None) -> TasksFailed:
    """The one error of a ``keep_going`` run: one line per bad floor (or scene), then the count."""
    floors = sum(len(j) for _, j in plan.scenes)
    todo = (f"the others are in {out}; fix them and run again (the file is rebuilt)" if out is not None
            else "nothing was written; fix them and run again")
    return TasksFailed(None, f"{len(failed)} of {floors} floors failed", todo, [],
                       [(label, exc) for _, label, exc in failed])


@dataclass(frozen=True)
class SceneTask:
    """One scene's work for a worker: its floors and the split's settings."""

    scene: str
    jobs: list[FloorJob]
    root: Path
    seed: int
    clearance: float
    time_budget: int
    content: bool
    pointnav_goal: bool
    #: content hashes of the SOMs and variants (relative path -> hash), computed once by the fingerprint
    digests: dict
    keep_going: bool


def _scene_task(task: SceneTask) -> tuple[str, int, bytes | None, list[tuple[str, SomgenError]]]:
    """Sample, format and compress one scene (runs in a worker process when jobs > 1).

    Returns ``(scene, episodes, member, failures)``. With ``keep_going`` a floor whose inputs are bad is left
    out and listed in ``failures`` (its label and error); ``member`` is None when no floor is left.
    """
    texts, count, failures = [], 0, []
    for job in task.jobs:
        try:
            texts.append(_floor_text(job, task.scene, task.root, task.seed, task.clearance, task.time_budget,
                                     task.pointnav_goal, task.digests))
            count += job.count
        except SomgenError as exc:
            if not task.keep_going:
                raise
            failures.append((_floor_label(task.scene, job), exc))
    member = scene_member(texts, task.content) if texts else None
    return task.scene, count, member, failures


def _floor_label(scene: str, job: FloorJob) -> str:
    return f"{scene} floor {job.floor}"


def _floor_text(job, scene: str, root: Path, seed: int, clearance: float, time_budget: int, pointnav_goal: bool,
                digests: dict) -> str:
    """The episodes of one floor as JSON text (:func:`somgen.episodes.write.format_floor`)."""
    fm = floor_io.read_floor(job.som)
    variants = floor_io.find_variants(job.som.parent)
    for k, v in enumerate(variants):
        floor_io.check_variant(v, k, fm.grid.shape)
    mask = start_mask(fm.navigable, fm.grid, clearance)
    if not mask.any():
        raise SomgenError(job.som, f"no navigable cell keeps {clearance} m clearance in the floor's largest "
                          "navigable area", "lower `clearance` or rebuild the SOM", ("clearance",))
    given_pos, given_head = job.given if job.given is not None else (np.zeros((0, 3)), np.zeros(0))
    given_pos, given_head = given_pos[:job.count], given_head[:job.count]
    starts = sample_starts(mask, fm.grid, fm.floor_height, job.count - len(given_head), floor_rng(seed, scene, job.floor))
    positions = np.concatenate([given_pos, starts.positions])
    headings = np.concatenate([given_head, starts.headings])
    ep = FloorEpisodes(scene, fm.scene_id or scene, job.floor, job.som.relative_to(root).as_posix(),
                       [v.relative_to(root).as_posix() for v in variants], positions, headings,
                       time_budget, fm.scene_dataset_config, pointnav_goal,
                       digests[job.som.relative_to(root).as_posix()],
                       tuple(digests[v.relative_to(root).as_posix()] for v in variants))
    return format_floor(ep, heading_quaternions(headings))


def default_out(dataset: str, folder: str) -> Path:
    """``data/datasets/spot_the_difference/<dataset>/v1/<split>/<split>.json.gz`` (relative to the cwd)."""
    return default_episodes_path(dataset, folder)


def plan_episodes(split: str, soms: str | os.PathLike, episodes_per_floor: int | None = None,
                  allow_missing: bool = False, floor_map: dict[str, dict[int, int]] | None = None) -> Plan:
    """Which floors of ``split`` are under ``soms`` and how many episodes each gets (nothing is read yet)."""
    soms = Path(soms)
    if split not in SPLIT_NAMES:
        raise SomgenError(None, f"unknown split {split!r}", f"choose one of {', '.join(SPLIT_NAMES)}")
    if not soms.is_dir():
        raise SomgenError(soms, "no such folder", "give the folder of SOMs (<scene>/floor_<k>/som.h5)")
    if episodes_per_floor is not None:
        episodes_per_floor = check_episodes_per_floor(integer(episodes_per_floor, "episodes_per_floor", MIN_PER_FLOOR, 10**6))
    if split == "custom":
        plan = _plan_custom(soms, episodes_per_floor)
    else:
        plan = _plan_paper(split, soms, episodes_per_floor, allow_missing, floor_map)
    return _check_variants(plan, allow_missing)


def episodes_fingerprint(plan: Plan, root: Path, **settings) -> Fingerprint:
    """The split file's fingerprint: its settings, the plan's counts and every SOM's and variant's content hash."""
    inputs = {}
    for _, jobs in plan.scenes:
        for job in jobs:
            for p in [job.som, *floor_io.find_variants(job.som.parent)]:
                inputs[p.relative_to(root).as_posix()] = file_sha256(p)
    counts = {f"{j.scene}/{j.floor}": j.count for _, jobs in plan.scenes for j in jobs}
    return Fingerprint("episodes", {**settings, "episodes_per_floor": counts}, inputs)


def check_map_sizes(split: str, plan: Plan) -> list[Path]:
    """SOMs of a paper split whose grid is not the paper's size; warns once with the fix."""
    size = PAPER_MAP_SIZES.get(split)
    if size is None:
        return []
    odd = [j.som for _, jobs in plan.scenes for j in jobs if tuple(read_attrs(j.som)["shape"][:2]) != (size, size)]
    if odd:
        log.warning("%d SOM(s) of the %s split are not the paper's %d x %d maps (first: %s); its results are only "
                    "comparable with the paper's when built with 'somgen build-som --map-size %s'", len(odd), split,
                    size, size, odd[0], "gibson" if split == "gibson-val" else "mp3d")
    return odd


def attach_starts(plan: Plan, starts_from: str | os.PathLike, fixed_count: bool) -> Plan:
    """The plan with each floor's starts from ``starts_from`` (:mod:`somgen.episodes.starts`).

    Floors keep their counts when ``fixed_count`` (the paper's tables, ``--episodes-per-floor``); otherwise
    (``custom``) a floor gets as many episodes as the file has starts on it (:data:`MIN_PER_FLOOR` if none).
    """
    starts = read_starts(starts_from)
    scenes, used = [], 0
    for scene, jobs in plan.scenes:
        new = []
        for job in jobs:
            attrs = read_attrs(job.som)
            pos, head = floor_starts(starts.get(scene), float(attrs["floor_height"]), grid_from_attrs(attrs))
            count = job.count if fixed_count or not len(head) else len(head)
            used += min(count, len(head))
            new.append(replace(job, count=count, given=(pos, head)))
        scenes.append((scene, new))
    if used == 0:
        raise SomgenError(starts_from, "none of its starts lies on a floor being written (scene names or floor "
                          "heights do not match)", "give the episode file of the same scans")
    log.info("%d start(s) taken from %s", used, starts_from)
    return replace(plan, scenes=scenes)



def make_episodes(split: str, soms_dir: str | os.PathLike, out: str | os.PathLike | None = None,
                  episodes_per_floor: int | None = None, seed: int = 0, allow_missing: bool = False,
                  clearance: float = 0.2, time_budget: int = TIME_BUDGET, content: bool | None = None,
                  progress: bool = True, jobs: int = 1, overwrite: bool = False, executor=None,
                  starts_from: str | os.PathLike | None = None, pointnav_goal: bool = False,
                  floor_map: str | os.PathLike | dict | None = None, keep_going: bool = False) -> Path:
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
        starts_from: a habitat episode file whose starts and headings are used first
            (:mod:`somgen.episodes.starts`); sampling fills the rest.
        pointnav_goal: give every episode one goal at its start, for stock PointNav configs.
        floor_map: the paper's floors -> somgen's floors, a dict or a JSON file
            (:mod:`somgen.episodes.floormap`); ``info.floor`` keeps the paper's number.
        keep_going: a floor whose inputs are bad is left out and the others are written; then
            :class:`somgen.stages.TasksFailed` lists the bad floors (one line each). The file records them
            as ``incomplete`` in its fingerprint, so the next run builds it again. Without it the first
            bad floor stops the run and nothing is written.

    A paper split whose SOMs are not the paper's map size (2001 x 2001 MP3D, 961 x 961 Gibson) is
    written with a warning that names the fix (``build-som --map-size mp3d|gibson``).
    """
    soms = Path(soms_dir)
    fmap = floor_map if isinstance(floor_map, dict) or floor_map is None else load_floor_map(floor_map)
    plan = plan_episodes(split, soms, episodes_per_floor, allow_missing, fmap)
    if starts_from is not None:
        plan = attach_starts(plan, starts_from, fixed_count=split != "custom" or episodes_per_floor is not None)
    out = Path(out) if out is not None else default_out(plan.dataset, plan.folder)
    seed = integer(seed, "seed", 0, 2**63 - 1)
    clearance = number(clearance, "clearance (metres)", 0.0, 10.0)
    time_budget = integer(time_budget, "time_budget (steps)", 1, 10**7)
    use_content = (split == "train" or plan.num_episodes > CONTENT_THRESHOLD) if content is None else bool(content)
    with output_lock(out.parent, [out.name, "content"]):
        fp = episodes_fingerprint(plan, soms, split=split, seed=int(seed), clearance=float(clearance),
                                  time_budget=int(time_budget), content=use_content, pointnav_goal=bool(pointnav_goal),
                                  starts_from=file_sha256(starts_from) if starts_from is not None else None,
                                  floor_map={s: {str(k): v for k, v in m.items()} for s, m in (fmap or {}).items()})
        exists, recorded = read_fingerprint(out)
        if resume(out, exists, recorded, fp, overwrite):
            log.info("%s is up to date, kept (use --overwrite to rewrite it)", out)
            return out
        check_layout(out, use_content)
        check_map_sizes(split, plan)
        # the content hashes the fingerprint just computed go into the episode records (each file read once)
        tasks = [SceneTask(scene, scene_jobs, soms, int(seed), float(clearance), int(time_budget), use_content,
                           bool(pointnav_goal), dict(fp.inputs), bool(keep_going))
                 for scene, scene_jobs in plan.scenes]
        labels = [f"scene {scene}" for scene, _ in plan.scenes]
        members = iter_tasks(_scene_task, tasks, jobs=int(jobs), executor=executor, desc=f"episodes {split}", unit="ep",
                             progress=progress, keep_going=keep_going, labels=labels,
                             weights=[sum(j.count for j in scene_jobs) for _, scene_jobs in plan.scenes])
        failed: list[tuple[int, str, SomgenError]] = []
        written = 0
        with SplitWriter(out, use_content, fp.to_dict()) as writer:
            for k, res in enumerate(_kept(members, labels, failed)):
                if res is None:
                    continue
                scene, count, member, floor_failures = res
                failed += [(k, label, exc) for label, exc in floor_failures]
                if member is None:
                    continue
                writer.add(scene, member)
                written += count
            if failed:
                failed.sort(key=lambda f: f[0])
                if not written:
                    raise _floors_failed(failed, plan)
                writer.restamp(fp.incomplete([f[1] for f in failed]))
        log.info("wrote %d episodes on %d floors of %d scenes to %s", written,
                 sum(len(j) for _, j in plan.scenes) - len(failed), len(plan.scenes), out)
        if failed:
            raise _floors_failed(failed, plan, out)
        return out
