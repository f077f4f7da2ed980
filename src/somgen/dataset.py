"""``somgen dataset``: the whole pipeline over a list of scenes, from import to episodes (agents and evaluation
optional), on this machine's processes or a Dask cluster.

``build_dataset(scenes, data_root)`` imports what needs importing (Sweet Home 3D homes, IFC models), builds
every scene's SOMs (one task per scene), manipulates every floor (one task per SOM), writes the custom split's
episodes and, if asked, runs agents and evaluates them. Each stage keeps what the same inputs and settings made
(the stages' fingerprints), so a re-run only does what is missing. A failed scene is reported at the end with
its reason; the others go on (``keep_going``). ``<data_root>/manifest.json`` lists what the dataset holds.

Layout under the data root: ``scenes/`` (imported GLBs), ``soms/<scene>/floor_<k>/{som.h5,variant_XX.h5}``,
``episodes/custom.json.gz``, ``predictions/<policy>/``, ``evaluation/``, ``manifest.json``.
"""
from __future__ import annotations

import glob
import json
import logging
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from .atomic import write_text_atomic
from .errors import SomgenError
from .executors import open_executor
from .fingerprint import file_sha256
from .stages import TasksFailed, run_tasks

log = logging.getLogger("somgen")

IMPORTERS = {".xml": "sweethome3d", ".sh3d": "sweethome3d", ".ifc": "ifc"}
MANIFEST_NAME = "manifest.json"


@dataclass(frozen=True)
class SceneSpec:
    """One scene of a dataset: its file and the loader settings build-som gets for it."""

    path: str
    semantics: str | None = None
    labels: str | None = None
    preset: str = "mp3d"
    floor: str = "all"
    up: str | None = None
    resources: str | None = None

    @property
    def importer(self) -> str | None:
        return IMPORTERS.get(Path(self.path).suffix.lower())

    @property
    def name(self) -> str:
        from .scene.load import scene_base

        return Path(self.path).stem if self.importer else scene_base(Path(self.path))


@dataclass(frozen=True)
class DatasetSettings:
    """Settings of every stage (the same for all scenes)."""

    variants: int = 10
    seed: int = 0
    episodes_per_floor: int = 10
    map_size: str = "auto"
    lattice_step: float = 0.5
    image_size: int = 128
    policies: tuple[str, ...] = ()
    steps: int | None = None


@dataclass
class SceneResult:
    """What happened to one scene: per stage ``built``, ``kept`` or the failure line."""

    scene: str
    source: str
    stages: dict[str, str] = field(default_factory=dict)
    soms: list[str] = field(default_factory=list)
    variants: list[str] = field(default_factory=list)


def read_manifest(path: str | os.PathLike) -> list[SceneSpec]:
    """Scenes of a manifest (YAML/JSON): ``{"scenes": [{"path": ..., "semantics", "labels", "preset", "floor",
    "up", "resources"}]}`` or a list of paths; relative paths are relative to the manifest's folder."""
    from .textfiles import read_yaml_or_json

    p = Path(path)
    data = read_yaml_or_json(p, "dataset manifest", 'write {"scenes": [{"path": "scene.glb"}, ...]}')
    items = data.get("scenes") if isinstance(data, dict) else data
    if not isinstance(items, list) or not items:
        raise SomgenError(p, "lists no scenes", 'write {"scenes": [{"path": "scene.glb"}, ...]}')
    specs = []
    known = set(SceneSpec.__dataclass_fields__)
    for k, item in enumerate(items):
        item = {"path": item} if isinstance(item, str) else item
        if not isinstance(item, dict) or not isinstance(item.get("path"), str):
            raise SomgenError(p, f"scene {k} has no path", 'give each scene as "path" or {"path": ...}')
        extra = set(item) - known
        if extra:
            raise SomgenError(p, f"scene {k}: unknown key(s) {', '.join(sorted(extra))}", f"use: {', '.join(sorted(known))}")
        spec: dict[str, Any] = {key: (str(v) if v is not None else None) for key, v in item.items()}
        for key in ("path", "semantics", "labels", "resources"):
            value = spec.get(key)
            if value:
                spec[key] = value if os.path.isabs(value) else str(p.parent / value)
        specs.append(SceneSpec(**spec))
    return specs


def expand_scenes(patterns: list[str]) -> list[SceneSpec]:
    """Scene specs for scene files and glob patterns (sorted; a pattern that matches nothing is an error)."""
    specs = []
    for pattern in patterns:
        matches = sorted(glob.glob(pattern, recursive=True)) if glob.has_magic(pattern) else [pattern]
        if not matches:
            raise SomgenError(pattern, "matches no scene file", "check the pattern (quote it so the shell leaves it)")
        specs += [SceneSpec(path=m) for m in matches]
    return specs


def _mtimes(paths: list[Path]) -> dict[Path, int]:
    return {p: p.stat().st_mtime_ns for p in paths if p.is_file()}


def _status(before: dict[Path, int], paths: list[Path]) -> str:
    return "kept" if paths and all(before.get(p) == p.stat().st_mtime_ns for p in paths) else "built"


def _import_task(task: tuple[SceneSpec, str]) -> tuple[str, str]:
    """Import one home/model into ``<root>/scenes/<name>/<name>.glb``; returns (glb path, built|kept)."""
    spec, root = task
    glb = Path(root) / "scenes" / spec.name / f"{spec.name}.glb"
    before = _mtimes([glb])
    if spec.importer == "ifc":
        from .scene.ifc import import_ifc

        import_ifc(spec.path, glb, preset=spec.preset, progress=False)
    else:
        from .scene.sweethome3d import import_sweethome3d

        import_sweethome3d(spec.path, glb, resources=spec.resources, progress=False)
    return str(glb), _status(before, [glb])


def _build_task(task: tuple[SceneSpec, str, str, DatasetSettings]) -> tuple[list[str], str]:
    """build-som of one scene (its floors in this worker); returns (som paths, built|kept)."""
    spec, scene_file, soms_dir, s = task
    from .som.build import build_som

    old = sorted((Path(soms_dir) / spec.name).glob("floor_*/som.h5"))
    before = _mtimes(old)
    built = build_som(scene_file, soms_dir, semantics=spec.semantics, preset=spec.preset, labels=spec.labels,
                      floor=spec.floor, up=spec.up, map_size=s.map_size, lattice_step=s.lattice_step,
                      width=s.image_size, height=s.image_size, progress=False)
    paths = [Path(p) for p in built.paths]
    return [str(p) for p in paths], _status(before, paths)


def _manipulate_task(task: tuple[str, DatasetSettings]) -> tuple[list[str], str]:
    """manipulate of one floor; returns (variant paths, built|kept|skipped: reason)."""
    som_path, s = task
    from .layout import variant_path
    from .manipulation.variants import manipulate

    expected = [variant_path(Path(som_path).parent, k) for k in range(s.variants)]
    before = _mtimes(expected)
    manipulate(som_path, variants=s.variants, seed=s.seed, progress=False)
    written = [p for p in expected if p.is_file()]
    if not written:
        return [], "skipped: no variants (a floor without movable objects)"
    return [str(p) for p in written], _status(before, written)


def _failure(exc: TasksFailed, k: int, labels: list[str]) -> str | None:
    return next((line for name, line in exc.failures if name == labels[k]), None)


def _run_stage(fn, tasks: list, labels: list[str], jobs: int, executor, desc: str, progress: bool) -> list:
    """Results of a stage's tasks (None where one failed, with the failure line as the second item)."""
    try:
        return run_tasks(fn, tasks, jobs=jobs, executor=executor, desc=desc, unit="task", progress=progress,
                         keep_going=True, labels=labels)
    except TasksFailed as exc:
        return [res if res is not None else (None, f"failed: {_failure(exc, k, labels)}")
                for k, res in enumerate(exc.results + [None] * (len(tasks) - len(exc.results)))]


def build_dataset(scenes: list[SceneSpec], data_root: str | os.PathLike, settings: DatasetSettings | None = None,
                  jobs: int = 1, executor: str = "local", scheduler: str | None = None,
                  progress: bool = True) -> dict[str, Any]:
    """Run the pipeline over ``scenes`` into ``data_root``; return the manifest (also written as manifest.json).

    Raises :class:`TasksFailed` at the end when any scene failed (the manifest is written first).
    """
    s = settings or DatasetSettings()
    if not scenes:
        raise SomgenError(None, "no scenes given", "name scene files, globs or manifest=FILE", ("manifest",))
    names = [spec.name for spec in scenes]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise SomgenError(None, f"two scenes are both named {dupes[0]!r}", "rename one (scenes are folders by name)")
    t0 = time.perf_counter()
    root = Path(data_root)
    soms_dir = root / "soms"
    results = {spec.name: SceneResult(spec.name, spec.path) for spec in scenes}
    scene_files = {spec.name: spec.path for spec in scenes}
    with open_executor(executor, jobs, scheduler) as pool:
        to_import = [spec for spec in scenes if spec.importer]
        for spec, res in zip(to_import, _run_stage(_import_task, [(sp, str(root)) for sp in to_import],
                                                    [sp.name for sp in to_import], jobs, pool, "import", progress)):
            glb, status = res
            results[spec.name].stages["import"] = status
            scene_files[spec.name] = glb
        ready = [spec for spec in scenes if scene_files[spec.name] is not None]
        build = _run_stage(_build_task, [(sp, scene_files[sp.name], str(soms_dir), s) for sp in ready],
                           [sp.name for sp in ready], jobs, pool, "build-som", progress)
        floors: list[tuple[str, str]] = []
        for spec, (paths, status) in zip(ready, build):
            results[spec.name].stages["build-som"] = status
            results[spec.name].soms = paths or []
            floors += [(spec.name, p) for p in paths or []]
        manip = _run_stage(_manipulate_task, [(p, s) for _, p in floors], [p for _, p in floors], jobs, pool,
                           "manipulate", progress)
        for (name, _), (paths, status) in zip(floors, manip):
            results[name].variants += paths or []
            results[name].stages.setdefault("manipulate", status)
            if status.startswith("failed"):
                results[name].stages["manipulate"] = status
    episodes = None
    if any(r.variants for r in results.values()):
        from .episodes.make import make_episodes

        episodes = make_episodes("custom", soms_dir, root / "episodes" / "custom.json.gz",
                                 episodes_per_floor=s.episodes_per_floor, seed=s.seed, allow_missing=True,
                                 progress=progress)
    runs: dict[str, str | os.PathLike] = {}
    if episodes is not None and s.policies:
        from .agent.run import run_agent
        from .evaluation.run import evaluate

        for policy in s.policies:
            runs[policy] = run_agent(episodes, policy, root / "predictions" / policy.replace("+", "_"), steps=s.steps,
                                     seed=s.seed, data_root=soms_dir, jobs=jobs, progress=progress)
        evaluate(None, episodes, root / "evaluation", data_root=soms_dir, runs=runs, jobs=jobs, progress=progress)
    manifest = _manifest(root, results, episodes, runs, s, time.perf_counter() - t0)
    write_text_atomic(root / MANIFEST_NAME, json.dumps(manifest, indent=1))
    failed = [(r.scene, st) for r in results.values() for st in r.stages.values() if st.startswith("failed")]
    if failed:
        raise TasksFailed(root / MANIFEST_NAME, f"{len(failed)} of {len(scenes)} scenes failed",
                          "see manifest.json; fix them and run again", failed=[(n, st[8:]) for n, st in failed])
    return manifest


def _size(paths: list[str]) -> int:
    return sum(os.path.getsize(p) for p in paths if os.path.isfile(p))


def _manifest(root: Path, results: dict[str, SceneResult], episodes: Path | None, runs: dict, s: DatasetSettings,
              seconds: float) -> dict[str, Any]:
    from .episodes.io import read_episodes

    n_episodes = len(read_episodes(episodes)) if episodes is not None else 0
    scenes = []
    for r in results.values():
        scenes.append({**asdict(r), "som_bytes": _size(r.soms), "variant_bytes": _size(r.variants),
                       "fingerprints": {os.path.relpath(p, root): file_sha256(p) for p in r.soms + r.variants}})
    counts = {"scenes": len(scenes), "floors": sum(len(r.soms) for r in results.values()),
              "variants": sum(len(r.variants) for r in results.values()), "episodes": n_episodes,
              "failed": sum(any(v.startswith("failed") for v in r.stages.values()) for r in results.values())}
    return {"format": "somgen-dataset", "format_version": 1, "settings": {**asdict(s), "policies": list(s.policies)},
            "counts": counts,
            "episodes": os.path.relpath(episodes, root) if episodes is not None else None,
            "predictions": {k: os.path.relpath(v, root) for k, v in runs.items()},
            "seconds": round(seconds, 2), "scenes": scenes}
