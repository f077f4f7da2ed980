"""``somgen evaluate``: score prediction folders against an episode file's ground truth.

For every episode, M* and E come from ``info.som_path`` and M0 from ``info.manipulated_map_path`` (both
relative to the data root); the prediction is ``PRED_DIR/<episode_id>.npz`` (other files and folders in
PRED_DIR are ignored). Episodes are processed grouped by the content of their (SOM, variant) pair, so
each worker decodes and verifies each map once (:mod:`.truth` caches by content hash).

Seen comes from the agent's true path when the run folder holds its trajectory and sensor model
(:mod:`.visibility`); rows scored with the agent's own mask are marked ``self-reported``. Episodes that
recorded their maps' content hashes (``info.som_sha256``, ``info.manipulated_map_sha256``) are refused
when a map no longer has them.

Resume (docs/stages.md): the report records a :class:`somgen.fingerprint.Fingerprint` of its inputs'
content (the episode file, every map, every run's predictions, trajectories and run.json) and settings.
A re-run with the same fingerprint keeps the report; a different one is refused in one line naming
what changed, unless ``overwrite``. ``summary.json`` is the report's commit record: it is removed before
the other files are rewritten and written last, so a reader never takes files of two runs for one report.
With ``keep_going`` an episode whose prediction (or maps) cannot be scored is listed at the end
(:class:`somgen.stages.TasksFailed`) and the others are scored; such a report is never kept by a re-run.
"""
from __future__ import annotations

import functools
import hashlib
import json
import logging
import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any
from pathlib import Path

import numpy as np

from ..atomic import write_text_atomic
from ..episodes.io import read_episodes, resolve_data_root
from ..episodes.record import read_records
from ..errors import SomgenError, failure_line
from ..fingerprint import Fingerprint, as_record, left_out, resume
from ..hashing import cached_digest
from ..locks import output_lock
from ..shard import parse_shard, select_shard
from ..stages import Failure, TasksFailed, run_tasks
from . import report
from .metrics import COUNTS, METRICS, ChangeTruth, metrics_from_counts
from ..grid import MapGrid
from .predictions import Prediction, StartFrame, empty_prediction, episode_start, prediction_path, read_prediction
from .truth import episode_truth, floor_truth
from .visibility import SELF_REPORTED, TRUE_PATH, path_visibility, read_true_path, sensor_model

log = logging.getLogger("somgen")


@dataclass(frozen=True)
class EpisodeRef:
    """What evaluation needs of one episode."""

    index: int
    episode_id: str
    scene_id: str
    floor: object
    variant: object
    som_path: str
    variant_path: str
    #: ``(start_position, heading)`` for OccAnt-style start-centred predictions (None: not known)
    start: tuple[list[float], float] | None = None
    som_sha256: str = ""
    variant_sha256: str = ""
    #: the maps' content hashes now (the cache keys of :mod:`.truth`; "" when a file is missing)
    som_content: str = ""
    variant_content: str = ""


def _content(path: str | os.PathLike) -> str:
    """The file's content hash, "" when it is missing or unreadable."""
    try:
        return cached_digest(path)
    except OSError:
        return ""


def _episode_refs(episodes_file: Path, episodes: list[dict], root: Path) -> list[EpisodeRef]:
    """The validated episodes (:func:`somgen.episodes.record.read_records`) as what evaluation needs."""
    refs = []
    for i, r in enumerate(read_records(episodes, episodes_file)):
        info = r.raw.get("info") or {}
        som, variant = (str(p) for p in r.maps(root))
        refs.append(EpisodeRef(i, r.episode_id, r.scene_id, r.floor, r.variant, som, variant,
                               episode_start(r.raw), str(info.get("som_sha256") or ""),
                               str(info.get("manipulated_map_sha256") or ""), _content(som), _content(variant)))
    return refs


def check_hashes(episodes_file: Path, refs: list[EpisodeRef]) -> None:
    """Refuse an episode whose SOM or outdated map changed since the episode file recorded its hash."""
    for ref in refs:
        for path, recorded, key in ((ref.som_path, ref.som_sha256, "som_sha256"),
                                    (ref.variant_path, ref.variant_sha256, "manipulated_map_sha256")):
            now = ref.som_content if key == "som_sha256" else ref.variant_content
            if recorded and now and now != recorded:
                raise SomgenError(path, f"its content differs from what episode {ref.episode_id} of {episodes_file} "
                                  f"recorded (info.{key})", "regenerate the episodes with 'somgen episodes' "
                                  "(and re-run the agents), or restore the map they were made from")


def _tasks(refs: list[EpisodeRef], jobs: int) -> list[list[EpisodeRef]]:
    """Episodes grouped by floor content, then variant content (first-appearance order), cut into tasks of at
    most ``limit`` for balance: a worker's tasks then mostly share maps it has already decoded."""
    def floor_key(r: EpisodeRef) -> str:
        return r.som_content or r.som_path

    def variant_key(r: EpisodeRef) -> str:
        return r.variant_content or r.variant_path

    floors = {k: i for i, k in enumerate(dict.fromkeys(floor_key(r) for r in refs))}
    variants = {k: i for i, k in enumerate(dict.fromkeys(variant_key(r) for r in refs))}
    ordered = sorted(refs, key=lambda r: (floors[floor_key(r)], variants[variant_key(r)], r.index))
    limit = max(8, -(-len(refs) // (4 * max(1, jobs))))
    tasks: list[list[EpisodeRef]] = []
    for r in ordered:
        if not tasks or len(tasks[-1]) >= limit or floor_key(tasks[-1][0]) != floor_key(r):
            tasks.append([])
        tasks[-1].append(r)
    return tasks


def score_prediction(truth: ChangeTruth, pred: Prediction) -> tuple[dict, tuple[np.ndarray, np.ndarray] | None]:
    """Counts and metrics of a final map, and ``(steps, (K, len(METRICS)) values)`` of its snapshots."""
    counts = truth.counts(pred.occupancy, pred.seen)
    row: dict[str, float] = {k: int(v) for k, v in counts.items()}
    row.update({k: float(v) for k, v in metrics_from_counts(counts).items()})
    curve: tuple[np.ndarray, np.ndarray] | None = None
    if pred.has_snapshots:
        assert pred.steps is not None and pred.occupancy_steps is not None  # snapshots come all together
        step_metrics = metrics_from_counts(truth.counts(pred.occupancy_steps, pred.seen_steps))
        curve = (pred.steps, np.stack([np.atleast_1d(step_metrics[m]) for m in METRICS], axis=1))
    return row, curve


def true_path_seen(ref: EpisodeRef, pred: Prediction, pred_dir: str, model: dict | None) -> str:
    """Replace the prediction's seen masks by what was visible from the true path, if the run has one.

    Returns the row's ``seen_source``: :data:`TRUE_PATH` or :data:`SELF_REPORTED`.
    """
    poses = None if model is None or pred.missing else \
        read_true_path(Path(pred_dir) / "trajectories" / f"{ref.episode_id}.npz", ref.episode_id)
    if poses is None or model is None:  # (no model: no poses read)
        return SELF_REPORTED
    floor = floor_truth(ref.som_path, ref.som_content or None)
    seen_w, steps_w = path_visibility(floor, poses, model, pred.steps)
    seen = np.zeros(floor.shape, dtype=bool)
    seen[floor.window] = seen_w
    pred.seen = seen
    if steps_w is not None:
        stack = np.zeros((len(steps_w), *floor.shape), dtype=bool)
        stack[(slice(None),) + floor.window] = steps_w  # (not *: mypy reads that as 3.11 syntax)
        pred.seen_steps = stack
    return TRUE_PATH


def _score_task(task: list[EpisodeRef], runs: list[tuple[str, str, dict | None]], data_root: str,
                allow_missing: bool, keep_going: bool = False) -> list:
    """Score every run's prediction of every episode in ``task`` (runs in a worker process).

    Items are ``(index, row, curve)``; with ``keep_going`` an episode that cannot be scored for a run gives
    ``(index, None, (run, error line))`` instead of stopping the task.
    """
    out: list = []
    for ref in task:
        try:
            truth = episode_truth(ref.som_path, ref.variant_path, data_root, ref.som_content or None,
                                  ref.variant_content or None)
        except SomgenError as exc:
            if not keep_going:
                raise
            out.extend((ref.index, None, (name, exc)) for name, _, _ in runs)
            continue
        for name, pred_dir, model in runs:
            try:
                out.append(_score_one(ref, truth, name, pred_dir, model, allow_missing))
            except SomgenError as exc:
                if not keep_going:
                    raise
                out.append((ref.index, None, (name, exc)))
    return out


def _som_grid(ref: EpisodeRef) -> MapGrid:
    """The grid of the episode's SOM, for start-centred predictions: the cached floor truth's (read once per
    floor with its maps), not another opening of the file."""
    grid = floor_truth(ref.som_path, ref.som_content or None).som_grid
    assert grid is not None  # (every FloorTruth read from a file has it)
    return grid


def _score_one(ref: EpisodeRef, truth: ChangeTruth, name: str, pred_dir: str, model: dict | None,
               allow_missing: bool) -> tuple:
    path = prediction_path(pred_dir, ref.episode_id)
    if allow_missing and not path.is_file():
        pred = empty_prediction(truth.shape)
    else:
        start = None if ref.start is None else \
            StartFrame(functools.partial(_som_grid, ref), ref.start[0], ref.start[1])
        pred = read_prediction(path, truth.shape, ref.episode_id, start)
    source = true_path_seen(ref, pred, pred_dir, model)
    row, curve = score_prediction(truth, pred)
    row.update(run=name, episode_id=ref.episode_id, scene_id=ref.scene_id, floor=ref.floor,
               variant=ref.variant, missing=pred.missing, snapshots=0 if curve is None else len(curve[0]),
               seen_source=source)
    return ref.index, row, curve


def _runs(predictions, runs) -> list[tuple[str, str]]:
    named: list[tuple[str, str]] = []
    if predictions is not None:
        named.append((Path(predictions).resolve().name or "predictions", str(predictions)))
    named.extend((str(k), str(v)) for k, v in (runs or {}).items())
    if not named:
        raise SomgenError(None, "no predictions to evaluate", "give `predictions` or `runs`", ("predictions", "runs"))
    names = [n for n, _ in named]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise SomgenError(None, f"run name {dup[0]} is used twice", "name each run differently in `runs`", ("runs",))
    for name, d in named:
        if not Path(d).is_dir():
            raise SomgenError(d, f"prediction folder of run {name} not found", "give the folder the agent wrote its .npz files to")
    return named


def _check_missing(refs: list[EpisodeRef], runs: list[tuple[str, str]], allow_missing: bool) -> dict[str, int]:
    """Count missing predictions per run; without ``allow_missing`` the first one is an error."""
    counts = {}
    for name, d in runs:
        present = {e.name[:-4] for e in os.scandir(d) if e.is_file() and e.name.endswith(".npz")}
        missing = [r for r in refs if r.episode_id not in present]
        counts[name] = len(missing)
        if missing and not allow_missing:
            more = f" ({len(missing) - 1} more episodes of run {name} lack one)" if len(missing) > 1 else ""
            raise SomgenError(prediction_path(d, missing[0].episode_id), f"episode {missing[0].episode_id}: no prediction file{more}",
                              "run the agent on these episodes, or pass allow_missing=True to score them as empty maps",
                              ("allow_missing",))
    return counts


def _digest_of(items: list) -> str:
    """One hash of a list of (name, content hash) pairs: a group of inputs in the fingerprint."""
    return hashlib.sha256(json.dumps(items, sort_keys=True).encode("utf-8")).hexdigest()


def evaluation_fingerprint(episodes_file: Path, root: Path, refs: list[EpisodeRef], runs: list[tuple[str, str]],
                           allow_missing: bool, shard: tuple[int, int] | None) -> Fingerprint:
    """What a report is made from: the content hashes of the episode file (and its ``content/``), of every
    map, and per run of its predictions, trajectories and run.json; the settings (docs/stages.md)."""
    content = episodes_file.parent / "content"
    episodes = [episodes_file] + (sorted(content.glob("*.json.gz")) if content.is_dir() else [])
    inputs = {"episodes": _digest_of([[p.name, cached_digest(p)] for p in episodes])}

    def rel(path: str) -> str:
        return os.path.relpath(path, root) if os.path.isabs(path) == root.is_absolute() else path

    maps = sorted({(rel(r.som_path), r.som_content) for r in refs} | {(rel(r.variant_path), r.variant_content) for r in refs})
    inputs["maps"] = _digest_of([list(m) for m in maps])
    for name, d in runs:
        folder = Path(d)
        inputs[f"run {name} predictions"] = _digest_of(
            [[r.episode_id, _content(prediction_path(folder, r.episode_id))] for r in refs])
        inputs[f"run {name} trajectories"] = _digest_of(
            [[r.episode_id, _content(folder / "trajectories" / f"{r.episode_id}.npz")] for r in refs])
        inputs[f"run {name} run.json"] = _content(folder / "run.json") or "none"
    settings = {"allow_missing": bool(allow_missing), "shard": list(shard) if shard else None,
                "runs": [name for name, _ in runs]}
    return Fingerprint("evaluate", settings, inputs)


def _finished(out_dir: Path) -> dict | None:
    """The summary of a whole report in ``out_dir`` (every file it names there), or None."""
    try:
        summary = json.loads((out_dir / "summary.json").read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(summary, dict):
        return None
    needed = list(report.OUTPUTS) + (list(report.CURVE_OUTPUTS) if summary.get("curves") else [])
    return summary if all((out_dir / n).is_file() for n in needed) else None


def evaluate(predictions: str | os.PathLike | None, episodes: str | os.PathLike, out_dir: str | os.PathLike,
             data_root: str | os.PathLike | None = None, runs: Mapping[str, str | os.PathLike] | None = None,
             allow_missing: bool = False, jobs: int = 1, progress: bool = True, overwrite: bool = False,
             executor=None, shard: str | tuple[int, int] | None = None, keep_going: bool = False) -> dict:
    """Score one or more prediction folders on an episode file and write the report to ``out_dir``.

    Args:
        predictions: a folder of ``<episode_id>.npz`` (its folder name names the run), or None.
        episodes: the episode file (``.json.gz``, with or without ``content/``).
        out_dir: where ``per_episode.csv``, ``summary.json``, ``table.md`` (and, with snapshots,
            ``curves.csv``, ``curves.png``) go.
        data_root: the folder ``info.som_path`` is relative to (found from the episode file if None).
        runs: more folders to compare, ``{name: folder}``, in one table and plot.
        allow_missing: score missing predictions as empty maps (occupancy 0, nothing seen) instead of failing.
        jobs: worker processes (results do not depend on it).
        progress: show a tqdm bar on stderr.
        overwrite: recompute even if ``out_dir`` already holds the report of the same inputs, or one made
            from other inputs (refused otherwise, naming what changed).
        shard: ``"i/n"`` or ``(i, n)``: score only episodes ``i, i + n, ...`` of the file (job arrays).
        keep_going: score the other episodes when some cannot be (a bad prediction file), write their
            report, then raise :class:`somgen.stages.TasksFailed` listing the bad ones.

    Returns:
        The content of ``summary.json``: per run, the mean metrics (fractions; x100 in the table),
        pooled metrics, counts of episodes, missing predictions and changed cells.
    """
    episodes_file, out_dir = Path(episodes), Path(out_dir)
    eps = read_episodes(episodes_file)
    root = resolve_data_root(episodes_file, eps, data_root)
    part = parse_shard(shard)
    refs = select_shard(_episode_refs(episodes_file, eps, root), part)
    named = _runs(predictions, runs)
    check_hashes(episodes_file, refs)
    missing = _check_missing(refs, named, allow_missing)
    scored = [(name, d, sensor_model(d)) for name, d in named]
    fingerprint = evaluation_fingerprint(episodes_file, root, refs, named, allow_missing, part)
    with output_lock(out_dir, [*report.OUTPUTS, *report.CURVE_OUTPUTS]):
        done = _finished(out_dir)
        recorded = as_record((done or {}).get("fingerprint"))
        if done and done.get("failed") and not left_out(recorded):   # the earlier writer recorded failures only there
            recorded = fingerprint.incomplete([str(f.get("what")) if isinstance(f, dict) else str(f)
                                               for f in done["failed"]])
        if resume(out_dir / "summary.json", done is not None, recorded, fingerprint, overwrite):
            log.info("evaluation in %s is up to date (use --overwrite to recompute)", out_dir)
            assert done is not None
            return done
        for name, n in missing.items():
            if n:
                log.warning("run %s: %d of %d predictions missing, scored as empty maps", name, n, len(refs))

        results: list = []
        failed: list[Failure] = []   # (what, the error): the CLI prints one line each
        by_index = {r.index: r for r in refs}
        tasks = _tasks(refs, jobs)
        score = functools.partial(_score_task, runs=scored, data_root=str(root), allow_missing=allow_missing,
                                  keep_going=keep_going)
        for part_results in run_tasks(score, tasks, jobs=jobs, executor=executor, desc="evaluate", unit="episode",
                                      progress=progress, weights=[len(t) for t in tasks]):
            for index, row, curve in part_results:
                if row is None:
                    failed.append((f"run {curve[0]} episode {by_index[index].episode_id}", curve[1]))
                else:
                    results.append((index, row, curve))

        order = {name: i for i, (name, _) in enumerate(named)}
        results.sort(key=lambda t: (order[t[1]["run"]], t[0]))
        rows = [row for _, row, _ in results]
        per_run_rows = {name: [r for r in rows if r["run"] == name] for name, _ in named}
        curve_data = report.curves({name: [(c[0], c[1]) for _, row, c in results if row["run"] == name and c is not None]
                                    for name, _ in named})

        summary: dict[str, Any] = {
            "format": "somgen-evaluation", "format_version": 1,
            "episodes_file": str(episodes_file), "data_root": str(root), "num_episodes": len(refs),
            "metrics": list(METRICS), "counts": list(COUNTS),
            "units": "metrics are fractions in [0, 1] (table.md shows x100); counts are cells",
            "runs": {name: {"predictions": d, **report.run_summary(per_run_rows[name])} for name, d in named},
            "curves": sorted(curve_data),
            # a keep_going run that could not score some episodes is recorded incomplete: never kept
            "fingerprint": fingerprint.incomplete([what for what, _ in failed]) if failed else fingerprint.to_dict(),
        }
        if failed:
            summary["failed"] = [{"what": what, "error": failure_line(error)} for what, error in failed]
        caption = (f"Spot the Difference on {episodes_file.name}: {len(refs)} episode{'s' * (len(refs) != 1)}, "
                   "metrics x100 averaged over episodes. Seen (navigable) is the share of the navigable area seen "
                   "(the paper's Seen), Seen (explorable) the share of the explorable space; both are replayed from "
                   "the agent's true path unless the run is marked self-reported (no trajectory: its own mask).")
        labels = {n: n + (" (Seen self-reported)" if any(r["seen_source"] == SELF_REPORTED for r in per_run_rows[n])
                          else "") for n in summary["runs"]}
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "summary.json").unlink(missing_ok=True)    # the commit record goes first, comes back last
        report.write_per_episode(out_dir / "per_episode.csv", rows)
        write_text_atomic(out_dir / "table.md", report.format_table({labels[n]: s["mean"] for n, s in summary["runs"].items()},
                                                                    caption))
        if curve_data:
            report.write_curves(out_dir, curve_data)
        else:
            report.remove_stale_curves(out_dir)
        report.write_summary(out_dir / "summary.json", summary)
    if failed:
        raise TasksFailed(out_dir / "summary.json", f"{len(failed)} of {len(refs) * len(named)} predictions could not "
                          "be scored (the others are in the report)", "fix those files and run again", failed=failed)
    return summary
