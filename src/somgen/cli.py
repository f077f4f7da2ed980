"""The ``somgen`` command line: a thin click layer over the library functions of the same names.

Each command parses options, calls one library function and prints a short result. Bad input ends
with one line ``somgen: error: <file>: <what>; <what to do>`` and exit status 1 (2 for usage errors),
without a traceback unless ``--debug``.
"""
from __future__ import annotations

import logging
import os
import sys
from pathlib import Path

import click

from . import __version__
from . import defaults as D
from .options import (add_common_options, data_root_option, jobs_option, keep_going, keep_going_option, overwrite_option,
                      shard_option)
from .errors import SomgenError
from .translate import as_somgen_error, cli_lines
from .validate import ByteSize, FiniteFloat, memory_limit_scope, set_max_memory

log = logging.getLogger("somgen")
#: Environment defaults of a ``somgen`` process, set by :func:`main` before numpy loads (the user's own settings
#: win). numpy's OpenBLAS starts a pool of threads at import that costs about 0.15 CPU s per process and
#: competes for the cores with somgen's own threads and ``--jobs`` workers; no somgen stage gains from
#: BLAS threads (its matrix products are 3 x 3 and 4 x 4).
PROCESS_ENV = {"OPENBLAS_NUM_THREADS": "1"}


class Context:
    """Options shared by every command."""

    def __init__(self, debug: bool = False, quiet: bool = False) -> None:
        self.debug = debug
        self.quiet = quiet

    @property
    def progress(self) -> bool:
        return not self.quiet


pass_ctx = click.make_pass_decorator(Context, ensure=True)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="somgen")
@click.option("--debug", is_flag=True, help="Show full tracebacks on errors.")
@click.option("--quiet", "-q", is_flag=True, help="No progress bars or informational output.")
@click.option("--max-memory", type=ByteSize(), default=None,
              help="Refuse work whose arrays would need more than this (e.g. 4G) [default: a quarter of the RAM].")
@click.pass_context
def cli(ctx: click.Context, debug: bool, quiet: bool, max_memory: int | None) -> None:
    """somgen: Semantic Occupancy Maps and the Spot the Difference benchmark for any indoor 3D scene."""
    ctx.obj = Context(debug=debug, quiet=quiet)
    if max_memory is not None:
        set_max_memory(max_memory)
    logging.basicConfig(level=logging.WARNING if quiet else logging.INFO, format="somgen: %(message)s", stream=sys.stderr)
    logging.getLogger().setLevel(logging.WARNING if quiet else logging.INFO)   # also on a second in-process run


def echo(ctx: Context, message: str) -> None:
    """Informational output on stdout unless ``--quiet``."""
    if not ctx.quiet:
        click.echo(message)


@cli.command()
@click.argument("file", type=click.Path())
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
@pass_ctx
def info(ctx: Context, file: str, as_json: bool) -> None:
    """Summarise a SOM or variant file (a variant: its ops and change statistics), or the variants of a folder."""
    import json

    from .manipulation.stats import change_stats, folder_stats, format_ops
    from .som.io import read_som
    from .som.summary import summarise_som, format_summary

    if Path(file).is_dir():
        stats = folder_stats(file)
        click.echo(json.dumps(stats, indent=1) if as_json else "\n".join(
            [f"{file}: {stats['all']['variants']} variants"] + [f"  {k}: {v}" for k, v in stats["all"].items()]
            + [f"  out of range: {', '.join(stats['out_of_range']) or 'none'}"]))
        return
    summary = summarise_som(file)
    som = read_som(file) if summary["kind"] == "variant" else None
    if som is not None:
        summary["change_stats"] = change_stats(som)
    click.echo(json.dumps(summary, indent=1) if as_json else "\n".join(
        [format_summary(summary)] + (["  ops (object, op, from x, z, to x, z):", *format_ops(som)] if som else [])))


@cli.command()
@click.argument("file", type=click.Path())
@click.option("--out", "-o", required=True, type=click.Path(dir_okay=False), help="PNG to write.")
@click.option("--no-crop", is_flag=True, help="Draw the whole grid, not just the explorable area.")
@click.option("--navigable", is_flag=True, help="Shade the navigable floor.")
@click.option("--trajectory", type=click.Path(dir_okay=False), help="An agent trajectory .npz to draw over the map.")
@click.option("--episode", help="FILE is a predictions folder (or <id>.npz): draw this episode's found, missed and false changes.")
@click.option("--episodes", "episodes_file", type=click.Path(dir_okay=False), help="The episode file (with --episode).")
@click.option("--data-root", type=click.Path(file_okay=False), help="Folder that info.som_path is relative to (with --episode).")
@pass_ctx
def render(ctx: Context, file: str, out: str, no_crop: bool, navigable: bool, trajectory: str | None,
           episode: str | None, episodes_file: str | None, data_root: str | None) -> None:
    """Render a SOM or variant (its changes) to a PNG, a trajectory over it, a prediction, or a floor folder's
    variants as a contact sheet (FILE a folder)."""
    if episode is not None:
        if not episodes_file:
            raise click.UsageError("--episode needs --episodes EPISODES_FILE")
        from .render.changes import render_prediction

        counts = render_prediction(file, episode, episodes_file, out, data_root)[1]
        echo(ctx, f"wrote {out}: episode {episode}, {counts['found']} changed cells found, "
                  f"{counts['missed']} missed, {counts['false']} false")
        return
    if Path(file).is_dir():
        from .render.changes import contact_sheet

        contact_sheet(file, out)
        echo(ctx, f"wrote {out}: the variants of {file}")
        return
    if trajectory:
        if navigable:
            raise click.UsageError("--navigable shades a SOM render; it does not apply with --trajectory")
        from .render.trajectory import map_name, render_trajectory
        from .som.io import read_som

        render_trajectory(file, trajectory, out, crop=not no_crop)
        echo(ctx, f"wrote {out}: the trajectory over {map_name(read_som(file), file)}")
        return
    from .render.som import render_som

    render_som(file, out, crop=not no_crop, show_navigable=navigable)
    echo(ctx, f"wrote {out}")


@cli.command()
@click.option("--out", "-o", default="demo-out", show_default=True, type=click.Path(file_okay=False), help="Output folder.")
@click.option("--seed", default=0, show_default=True, type=click.IntRange(0, 2**63 - 1), help="Seed of the house, the variants, the episodes and the agents.")
@click.option("--episodes-per-floor", default=10, show_default=True, help="Episodes per floor (a multiple of 10).")
@click.option("--steps", type=int, default=None, help="Agent steps per episode [default: the episodes' time budget, 1000].")
@jobs_option()
@pass_ctx
def demo(ctx: Context, out: str, seed: int, episodes_per_floor: int, steps: int | None, jobs: int) -> None:
    """Run the whole pipeline on a synthetic house: SOMs, variants, episodes, agents, evaluation, renders."""
    from .demo import demo as run_demo

    summary = run_demo(out, seed=seed, episodes_per_floor=episodes_per_floor, steps=steps, jobs=jobs, progress=ctx.progress)
    table = Path(summary["evaluation"]) / "table.md"
    if table.is_file():
        echo(ctx, table.read_text())
    echo(ctx, f"demo written to {out}: SOMs in {out}/soms, renders in {out}/renders, results in {summary['evaluation']}")


@cli.command()
@click.argument("predictions", required=False, type=click.Path(file_okay=False))
@click.option("--episodes", "-e", type=click.Path(dir_okay=False), default=None,
              help="Episode file (.json.gz) [default: the one PREDICTIONS/run.json records].")
@click.option("--data-root", type=click.Path(file_okay=False), help="Folder that info.som_path is relative to.")
@click.option("--run", "run_specs", multiple=True, metavar="NAME=DIR", help="Another prediction folder to compare (repeatable).")
@click.option("--allow-missing", is_flag=True, help="Score missing predictions as empty maps instead of failing.")
@click.option("--out", "-o", type=click.Path(file_okay=False), default=None,
              help="Output folder for the report [default: <root>/evaluation/<run> for <root>/predictions/<run>, "
                   "else PREDICTIONS/evaluation; with --shard, a shard-I-of-N folder inside].")
@jobs_option()
@overwrite_option("Recompute the report even if it exists (of the same inputs, or of others: refused without it).")
@keep_going_option
@shard_option
@pass_ctx
def evaluate(ctx: Context, predictions: str | None, episodes: str | None, data_root: str | None,
             run_specs: tuple[str, ...], allow_missing: bool, out: str | None, jobs: int, overwrite: bool,
             keep_going: bool, shard: str | None) -> None:
    """Score agents' predicted maps: per-episode CSV, summary JSON, a table like the paper's and curves."""
    from pathlib import Path

    from .evaluation.run import evaluate as run_evaluate

    from .project import episodes_of_run, evaluation_dir
    from .shard import parse_shard

    runs = {}
    for spec in run_specs:
        name, sep, folder = spec.partition("=")
        if not sep or not name or not folder:
            raise click.BadParameter(f"{spec!r} is not NAME=DIR", param_hint="--run")
        runs[name] = folder
    part = parse_shard(shard)
    first = predictions or next(iter(runs.values()), None)
    if episodes is None:
        if first is None:
            raise click.UsageError("give a predictions folder or --episodes")
        episodes = str(episodes_of_run(first))
    if out is None:
        if first is None:
            raise click.UsageError("give --out (no predictions folder to write beside)")
        out = str(evaluation_dir(Path(first)) / (f"shard-{part[0]}-of-{part[1]}" if part else ""))
    summary = run_evaluate(predictions, episodes, out, data_root=data_root, runs=runs, allow_missing=allow_missing,
                           jobs=jobs, progress=ctx.progress, overwrite=overwrite, shard=part, keep_going=keep_going)
    echo(ctx, (Path(out) / "table.md").read_text().rstrip())
    echo(ctx, f"wrote {out}/per_episode.csv, summary.json, table.md" + (", curves.csv, curves.png" if summary["curves"] else ""))


@cli.command("import-sweethome3d")
@click.argument("home", type=click.Path(dir_okay=False))
@click.option("--resources", type=click.Path(file_okay=False), default=None,
              help="Folder the home's model paths are relative to (default: beside the home, then ../resources).")
@click.option("--out", "-o", required=True, type=click.Path(dir_okay=False), help="Output scene (.glb).")
@overwrite_option("Redo an import made from another home or resources folder (else refused; the same one is kept).")
@pass_ctx
def import_sweethome3d_cmd(ctx: Context, home: str, resources: str | None, out: str, overwrite: bool) -> None:
    """Turn a Sweet Home 3D home (Home.xml or .sh3d) into a labelled GLB scene for build-som."""
    import json

    from .scene.sweethome3d import import_sweethome3d, sidecar_paths

    path = import_sweethome3d(home, out, resources=resources, progress=ctx.progress, overwrite=overwrite)
    report = json.loads(sidecar_paths(path)[1].read_text(encoding="utf-8"))
    levels = sum(1 for lv in report["levels"] if lv["floor_index"] is not None)
    echo(ctx, f"{path}: {report['counts']['pieces']} pieces, {report['counts']['walls']} walls, {levels} level(s) "
              f"with rooms, {len(report['warnings'])} warning(s)")


@cli.command("import-ifc")
@click.argument("model", type=click.Path(dir_okay=False))
@click.option("--out", "-o", required=True, type=click.Path(dir_okay=False), help="Output scene (.glb).")
@click.option("--overwrite", is_flag=True, help="Redo an import whose outputs came from another model or settings.")
@click.option("--threads", type=click.IntRange(1, 64), default=1, show_default=True,
              help="Threads for ifcopenshell's geometry (the output does not depend on it).")
@pass_ctx
def import_ifc_cmd(ctx: Context, model: str, out: str, overwrite: bool, threads: int) -> None:
    """Turn an IFC building model (IFC2X3, IFC4) into a labelled GLB scene for build-som (needs somgen[ifc])."""
    import json

    from .scene.ifc import import_ifc, sidecar_paths

    path = import_ifc(model, out, progress=ctx.progress, overwrite=overwrite, threads=threads)
    report = json.loads(sidecar_paths(path)["report"].read_text(encoding="utf-8"))
    c = report["counts"]
    echo(ctx, f"{path}: {c['elements']} elements, {100 * report['labelled_share']:.1f} % labelled, {c['spaces']} spaces, "
              f"{c['levels']} storey(s) with elements, {len(report['unknown'])} unknown")


@cli.command()
@click.argument("scenes", nargs=-1)
@click.option("--manifest", "manifest_file", type=click.Path(dir_okay=False), default=None,
              help="A YAML/JSON list of scenes with their semantics, labels, preset, floor, up (see docs/dataset.md).")
@click.option("--data-root", default="somgen-data", show_default=True, type=click.Path(file_okay=False),
              help="Where scenes/, soms/, episodes/, predictions/, evaluation/ and manifest.json go.")
@click.option("--variants", type=click.IntRange(1, 100), default=10, show_default=True, help="Variants per floor.")
@click.option("--seed", type=click.IntRange(0), default=0, show_default=True, help="Seed of manipulate and episodes.")
@click.option("--episodes-per-floor", type=click.IntRange(10), default=10, show_default=True,
              help="Episodes per floor of the custom split (a multiple of 10).")
@click.option("--map-size", default="auto", show_default=True, help="auto, mp3d (2001), gibson (961) or cells.")
@click.option("--lattice-step", type=click.FloatRange(0.05, 10.0), default=0.5, show_default=True,
              help="Capture lattice step in metres.")
@click.option("--image-size", type=click.IntRange(8, 1024), default=128, show_default=True, help="Capture pixels a side.")
@click.option("--agents", default="", help="Comma-separated policies to run and evaluate (e.g. frontier,prior).")
@click.option("--steps", type=click.IntRange(1), default=None, help="Agent steps per episode (default: time budget).")
@jobs_option("Worker processes (local) or Dask workers (a LocalCluster).")
@click.option("--executor", type=click.Choice(["local", "dask"]), default="local", show_default=True,
              help="Run the tasks in local processes or on Dask (somgen[dask]).")
@click.option("--scheduler", default=None, help="A running Dask scheduler to use, e.g. tcp://host:8786 (implies dask).")
@pass_ctx
def dataset(ctx: Context, scenes: tuple[str, ...], manifest_file: str | None, data_root: str, variants: int, seed: int,
            episodes_per_floor: int, map_size: str, lattice_step: float, image_size: int, agents: str,
            steps: int | None, jobs: int, executor: str, scheduler: str | None) -> None:
    """Build a whole dataset: import, build-som, manipulate, episodes (and agents + evaluate) over many scenes."""
    from .dataset import DatasetSettings, build_dataset, expand_scenes, read_manifest

    specs = (read_manifest(manifest_file) if manifest_file else []) + expand_scenes(list(scenes))
    settings = DatasetSettings(variants=variants, seed=seed, episodes_per_floor=episodes_per_floor, map_size=map_size,
                               lattice_step=lattice_step, image_size=image_size,
                               policies=tuple(p for p in agents.split(",") if p), steps=steps)
    manifest = build_dataset(specs, data_root, settings, jobs=jobs, executor=executor, scheduler=scheduler,
                             progress=ctx.progress)
    c = manifest["counts"]
    echo(ctx, f"{Path(data_root) / 'manifest.json'}: {c['scenes']} scenes, {c['floors']} floors, {c['variants']} variants, "
              f"{c['episodes']} episodes in {manifest['seconds']:.1f} s")


@cli.command()
@click.argument("data_root", type=click.Path(file_okay=False))
@click.option("--out", "-o", required=True, type=click.Path(file_okay=False), help="Folder of the site (index.html).")
@click.option("--max-trajectories", type=click.IntRange(0, 1000), default=6, show_default=True,
              help="Trajectory pictures per agent run and floor.")
@pass_ctx
def browse(ctx: Context, data_root: str, out: str, max_trajectories: int) -> None:
    """Write a static HTML site of a dataset: SOMs, variants and their ops, episode starts, evaluations, trajectories."""
    from .browse import browse as browse_site

    echo(ctx, f"wrote {browse_site(data_root, out, max_trajectories=max_trajectories, progress=ctx.progress)}")


@cli.command()
@click.option("--split", required=True, type=click.Choice(["train", "val", "test", "gibson-val", "custom"]),
              help="A split of the paper's tables, or custom (every som.h5 under --soms).")
@click.option("--soms", type=click.Path(file_okay=False), default=None,
              help="SOM root: <scene>/floor_<k>/som.h5 with variant_XX.h5 beside each [default: <data root>/soms].")
@data_root_option
@click.option("--episodes-per-floor", type=click.IntRange(10, 10**6), default=None,
              help="Fixed episodes per floor (>= 10, a multiple of 10); default: the paper's tables (custom: 10).")
@click.option("--seed", type=click.IntRange(0, 2**63 - 1), default=0, show_default=True, help="Random seed.")
@click.option("--allow-missing", is_flag=True, help="Skip scans/floors of the split missing under --soms.")
@click.option("--clearance", type=FiniteFloat(0.0, 10.0), default=0.2, show_default=True, help="Metres of navigable floor around each start.")
@click.option("--time-budget", type=click.IntRange(1, 10**7), default=D.TIME_BUDGET, show_default=True, help="info.time_budget in agent steps.")
@click.option("--layout", type=click.Choice(["auto", "single", "content"]), default="auto", show_default=True,
              help="One file, or habitat's content/<scene>.json.gz per scene (auto: train or > 100k episodes).")
@jobs_option("Worker processes over scenes.")
@overwrite_option("Rewrite an episode file made from other SOMs, variants or settings (else refused).")
@keep_going("Go on past floors whose inputs are bad: write the others, list the bad ones at the end (one line "
            "each) and exit with status 1; the next run rebuilds the file.")
@click.option("--out", "-o", type=click.Path(dir_okay=False), default=None,
              help="Split file [default: <data root>/episodes/<split>.json.gz; with --soms, "
                   "data/datasets/spot_the_difference/<dataset>/v1/<split>/<split>.json.gz].")
@click.option("--starts-from", type=click.Path(dir_okay=False), default=None,
              help="Habitat episode file whose starts/headings are used first (the paper's exploration/PointGoal "
                   "episodes); sampling fills the rest.")
@click.option("--pointnav-goal", is_flag=True, help="Write one goal (at the start) per episode, for stock PointNav configs.")
@click.option("--floor-map", type=click.Path(dir_okay=False), default=None,
              help='JSON {"<scan>": {"<paper floor>": <somgen floor>}} for the paper\'s splits (docs/datasets.md).')
@pass_ctx
def episodes(ctx: Context, split: str, soms: str | None, project_root: str | None, episodes_per_floor: int | None,
             seed: int, allow_missing: bool, clearance: float, time_budget: int, layout: str, jobs: int, overwrite: bool,
             out: str | None, starts_from: str | None = None, pointnav_goal: bool = False,
             floor_map: str | None = None, keep_going: bool = False) -> None:
    """Write habitat PointNav-v1 episodes of a split (start, heading, variant per episode)."""
    from .episodes.make import make_episodes
    from .project import data_root, episodes_file, soms_dir

    if soms is None:
        root = data_root(project_root)
        soms = str(soms_dir(root))
        out = out or str(episodes_file(root, split))

    content = {"auto": None, "single": False, "content": True}[layout]
    path = make_episodes(split, soms, out, episodes_per_floor=episodes_per_floor, seed=seed, allow_missing=allow_missing,
                         clearance=clearance, time_budget=time_budget, content=content, progress=ctx.progress,
                         jobs=jobs, overwrite=overwrite, starts_from=starts_from, pointnav_goal=pointnav_goal,
                         floor_map=floor_map, keep_going=keep_going)
    echo(ctx, str(path))


@cli.group()
def splits() -> None:
    """The paper's splits: what each needs."""


@splits.command("show")
@click.argument("split", type=click.Choice(["train", "val", "test", "gibson-val"]))
@click.option("--scenes", type=click.Path(file_okay=False), default=None,
              help="habitat scenes folder (data/scene_datasets) to check for each scan's files.")
@click.option("--soms", type=click.Path(file_okay=False), default=None, help="SOM root to check for each floor's som.h5.")
@click.option("--floor-map", type=click.Path(dir_okay=False), default=None, help="Paper floor -> somgen floor JSON.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
def splits_show(split: str, scenes: str | None, soms: str | None, floor_map: str | None, as_json: bool) -> None:
    """Scans, floors, episodes and the files each scan needs (present or missing under --scenes/--soms)."""
    import json

    from .episodes.floormap import load_floor_map
    from .episodes.needs import format_needs, split_needs

    needs = split_needs(split, scenes, soms, load_floor_map(floor_map))
    click.echo(json.dumps(needs, indent=1) if as_json else format_needs(needs))


@splits.command("floor-map")
@click.argument("split", type=click.Choice(["train", "val", "test", "gibson-val"]))
@click.option("--starts-from", required=True, type=click.Path(dir_okay=False),
              help="The habitat episodes the paper took its starts from (MP3D exploration, Gibson PointGoal).")
@click.option("--soms", required=True, type=click.Path(file_okay=False), help="SOM root (<scan>/floor_<k>/som.h5).")
@click.option("--gap", type=float, default=0.5, show_default=True, help="Metres between start heights that open a new cluster.")
@click.option("--out", "-o", required=True, type=click.Path(dir_okay=False), help="Floor map JSON to write.")
@pass_ctx
def splits_floor_map(ctx: Context, split: str, starts_from: str, soms: str, gap: float, out: str) -> None:
    """Propose a --floor-map: height clusters of the episodes' starts (lowest = 0) matched to somgen's floors."""
    import json

    from .atomic import write_text_atomic
    from .episodes.floormap import floor_map_from_starts
    from .episodes.splits import load_split
    from .episodes.starts import read_starts

    spec = load_split(split)
    fmap = floor_map_from_starts(read_starts(starts_from), soms, [s.scan for s in spec.scans], gap)
    write_text_atomic(out, json.dumps({k: {str(c): f for c, f in v.items()} for k, v in fmap.items()}, indent=1) + "\n")
    unmapped = [f"{s.scan}/{f}" for s in spec.scans for f in s.floors if f not in fmap.get(s.scan, {})]
    echo(ctx, f"{out}: {len(fmap)} scans mapped; {len(unmapped)} table floor(s) without a cluster on a somgen floor"
              + (f" ({', '.join(unmapped[:5])}{' ...' if len(unmapped) > 5 else ''})" if unmapped else ""))
def sensor_options(command):
    """The agent's sensor options, defined once for ``somgen agent`` and ``somgen train``."""
    options = [
        click.option("--sensor-range", type=FiniteFloat(0.0, 100.0, lo_open=True), default=D.SENSOR_RANGE, show_default=True,
                     help="Range sensor reach in metres (with --sensor depth: the mapper's projection range, z-depth)."),
        click.option("--sensor", type=click.Choice(["range", "depth"]), default="range", show_default=True,
                     help="range: 2-D rays in the ground-truth SOM (fast); depth: a depth camera ray cast in the "
                          "scene's mesh, projected like build-som's captures."),
        click.option("--scene-root", type=click.Path(file_okay=False),
                     help="With --sensor depth: folder the episodes' scene_id is relative to [default: the scene "
                          "file recorded in the SOM's build_report.json]."),
        click.option("--depth-noise", type=click.Choice(["none", "gaussian", "kinect"]), default=D.DEPTH_NOISE,
                     show_default=True,
                     help="Depth noise model: gaussian d + N(0, (sigma d)^2), kinect d + N(0, (sigma d^2)^2)."),
        click.option("--depth-sigma", type=FiniteFloat(0.0, 1.0, lo_open=True), default=None,
                     help="Sigma of --depth-noise [default: 0.02 gaussian, 0.0075 kinect]."),
        click.option("--image-size", type=click.IntRange(8, 1024), default=D.DEPTH_IMAGE_SIZE, show_default=True,
                     help="Depth image width = height."),
    ]
    for option in reversed(options):
        command = option(command)
    return command


def _policy_spec(value: str) -> str:
    """A baseline name or a plug-in ``module:Name`` / ``learned:PATH``; anything else is a usage error."""
    baselines = ("random", "frontier", "prior", "frontier+prior")
    if value in baselines or ":" in value:
        return value
    raise click.BadParameter(f"{value!r} is not one of {', '.join(baselines)}, module:Class or learned:RUN/model.zip")


@cli.command()
@click.option("--episodes", "-e", required=True, type=click.Path(dir_okay=False), help="Episode file (.json.gz).")
@click.option("--policy", required=True, callback=lambda ctx, param, value: _policy_spec(value),
              help="random, frontier, prior, frontier+prior, a plug-in module:Class (or file.py:Class) with "
                   "act(observation), or learned:RUN/model.zip from 'somgen train' (docs/agents.md).")
@click.option("--pose", default="oracle", show_default=True, type=click.Choice(["oracle", "noisy"]),
              help="Localisation: exact, or Gaussian actuation noise with dead reckoning.")
@click.option("--steps", type=click.IntRange(1, 10**7), default=None, help="Steps per episode [default: each episode's info.time_budget].")
@click.option("--seed", type=click.IntRange(0, 2**63 - 1), default=0, show_default=True, help="Seed; each episode's streams come from (seed, episode_id).")
@sensor_options
@click.option("--pose-correction", type=click.Choice(["icp", "none"]), default="icp", show_default=True,
              help="With --pose noisy: align each observation with the outdated map (ICP), or none (dead reckoning).")

@click.option("--data-root", type=click.Path(file_okay=False), help="Folder that info.som_path is relative to.")
@jobs_option("Worker processes over episodes.")
@overwrite_option("Recompute finished episodes.")
@keep_going_option
@shard_option
@click.option("--out", "-o", required=True, type=click.Path(file_okay=False), help="Predictions folder.")
@pass_ctx
def agent(ctx: Context, episodes: str, policy: str, pose: str, steps: int | None, seed: int, sensor_range: float,
          sensor: str, scene_root: str | None, depth_noise: str, depth_sigma: float | None, image_size: int,
          pose_correction: str, data_root: str | None, jobs: int, overwrite: bool, keep_going: bool, shard: str | None,
          out: str) -> None:
    """Run a baseline or plug-in agent on every episode and write its predictions and trajectories."""
    from .agent.run import run_agent

    path = run_agent(episodes, policy, out, pose=pose, steps=steps, seed=seed, data_root=data_root, jobs=jobs,
                     sensor_range=sensor_range, overwrite=overwrite, progress=ctx.progress, keep_going=keep_going,
                     sensor=sensor, scene_root=scene_root, depth_noise=depth_noise, depth_sigma=depth_sigma,
                     image_size=image_size, correction=pose_correction, shard=shard)
    echo(ctx, f"wrote predictions to {path} (trajectories in {path / 'trajectories'})")


@cli.command()
@click.option("--episodes", "-e", required=True, type=click.Path(dir_okay=False), help="Training episode file (.json.gz).")
@click.option("--reward", default="cr+dr", show_default=True, type=click.Choice(["cr", "ar", "dr", "cr+dr", "ar+dr"],
              case_sensitive=False), help="beta1 * r_exp + beta2 * r_diff with the paper's betas.")
@click.option("--steps", type=click.IntRange(1), default=100_000, show_default=True,
              help="Environment steps (global goals in the global action mode).")
@click.option("--out", "-o", required=True, type=click.Path(file_okay=False), help="Run folder (model.zip, logs, checkpoints).")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of PPO and the environments.")
@click.option("--data-root", type=click.Path(file_okay=False), help="Folder that info.som_path is relative to.")
@click.option("--n-envs", type=click.IntRange(1), default=1, show_default=True, help="Parallel environments.")
@click.option("--subprocess", is_flag=True, help="Run the environments in processes (SubprocVecEnv).")
@click.option("--action-mode", default="global", show_default=True, type=click.Choice(["global", "low"]),
              help="global: a goal every N steps; low: forward/left/right.")
@click.option("--obs-size", type=click.IntRange(8), default=64, show_default=True, help="G: observation and goal grid side.")
@click.option("--local-scale", type=click.IntRange(1), default=4, show_default=True, help="Local crop: G x this cells.")
@click.option("--goal-every", type=click.IntRange(1), default=25, show_default=True, help="N: low-level steps per goal.")
@click.option("--max-steps", type=click.IntRange(1), default=None, help="Episode length [default: info.time_budget].")
@click.option("--pose", default="oracle", show_default=True, type=click.Choice(["oracle", "noisy"]), help="Localisation.")
@sensor_options
@click.option("--n-steps", type=click.IntRange(2), default=None, help="PPO rollout per environment [default: 20 goals].")
@click.option("--checkpoint-every", type=click.IntRange(1), default=10_000, show_default=True, help="Steps between checkpoints.")
@click.option("--overwrite", is_flag=True, help="Replace a model already in --out.")
@pass_ctx
def train(ctx: Context, episodes: str, reward: str, steps: int, out: str, seed: int, data_root: str | None, n_envs: int,
          subprocess: bool, action_mode: str, obs_size: int, local_scale: int, goal_every: int, max_steps: int | None,
          pose: str, sensor_range: float, sensor: str, scene_root: str | None, depth_noise: str,
          depth_sigma: float | None, image_size: int, n_steps: int | None, checkpoint_every: int,
          overwrite: bool) -> None:
    """Train a PPO agent (stable-baselines3, the 'learn' extra) on the episodes with the paper's rewards."""
    from .learn.train import train as train_ppo

    path = train_ppo(episodes, out, reward=reward, steps=steps, seed=seed, data_root=data_root, n_envs=n_envs,
                     action_mode=action_mode, obs_size=obs_size, local_scale=local_scale, goal_every=goal_every,
                     max_steps=max_steps, pose=pose, n_steps=n_steps, checkpoint_every=checkpoint_every,
                     subprocess=subprocess, overwrite=overwrite, sensor_range=sensor_range, sensor=sensor,
                     scene_root=scene_root, depth_noise=depth_noise, depth_sigma=depth_sigma, image_size=image_size)
    echo(ctx, f"wrote {path / 'model.zip'} (logs in {path / 'logs'}); run it with --policy learned:{path / 'model.zip'}")


@cli.command()
@click.argument("soms", nargs=-1, type=click.Path())
@data_root_option
@click.option("--variants", "-n", type=click.IntRange(1), default=10, show_default=True, help="Variants per floor.")
@click.option("--seed", type=click.IntRange(0, 2**63 - 1), default=0, show_default=True,
              help="Seed; each variant's stream comes from (seed, scene, floor, variant).")
@click.option("--out", "-o", type=click.Path(file_okay=False), default=None,
              help="Write under OUT/<scene>/<floor>/ instead of beside each som.h5.")
@click.option("--tau", type=float, default=D.TAU, show_default=True, help="Objects are components of p_c >= tau.")
@click.option("--min-area", type=int, default=D.MIN_AREA_CELLS, show_default=True, help="Smallest object, in cells.")
@click.option("--config", "config", type=click.Path(dir_okay=False),
              help="YAML/JSON with 'rates' and 'placement' settings (docs/manipulate.md).")
@jobs_option("Worker processes over floors and variants.")
@overwrite_option("Remake variants made from another SOM or other settings (else refused; matching ones are kept).")
@keep_going_option
@click.option("--min-objects", type=click.IntRange(1), default=1, show_default=True,
              help="Floors with fewer movable objects are skipped (recorded in manipulate_skipped.json).")
@pass_ctx
def manipulate(ctx: Context, soms: tuple[str, ...], project_root: str | None, variants: int, seed: int, out: str | None,
               tau: float, min_area: int, config: str | None, jobs: int, overwrite: bool, keep_going: bool,
               min_objects: int) -> None:
    """Write variant_00.h5 ... outdated layouts (objects removed or moved) of each floor's SOM.

    SOMS are som.h5 files or folders (every som.h5 below them); none: every SOM under <data root>/soms that
    has no variants yet."""
    import os

    from .manipulation.rules import load_config
    from .manipulation.variants import manipulate_files
    from .project import data_root, soms_below

    found = soms_below(list(soms), data_root(project_root))
    if not found:
        where = ", ".join(soms) if soms else f"{data_root(project_root) / 'soms'} (SOMs without variants)"
        raise SomgenError(None, f"no som.h5 found in {where}", "build SOMs first with 'somgen build-som SCENE'")
    soms = tuple(str(p) for p in found)

    rates, placement = load_config(config) if config else (None, None)
    run = manipulate_files(list(soms), variants=variants, seed=seed, out_dir=out, tau=tau, min_area_cells=min_area,
                           rates=rates, placement=placement, jobs=jobs, overwrite=overwrite, progress=ctx.progress,
                           keep_going=keep_going, min_objects=min_objects)
    for rec in run["skipped"]:
        echo(ctx, f"{rec['path']}: skipped ({rec['reason']})")
    for som, floor, paths in zip(run["sources"], run["floors"], run["paths"]):
        changes = floor["changes_per_variant"]
        echo(ctx, f"{som}: {len(paths)} variants in {os.path.dirname(paths[0]) or '.'} "
                  f"({min(changes)}-{max(changes)} changes each)")


@cli.command("build-som")
@click.argument("scenes", nargs=-1, required=True, type=click.Path())
@click.option("--semantics", type=click.Path(dir_okay=False), help="Semantic file (.house, _semantic.ply, .semantic.txt, Replica's info_semantic.json).")
@click.option("--preset", default="mp3d", show_default=True, help="Class preset: mp3d, gibson or a YAML/JSON file.")
@click.option("--labels", type=click.Path(dir_okay=False), help="User label rules (pattern -> class) that win over all.")
@click.option("--floor", "floor", default="all", show_default=True, help="'all' or the index of one floor (0 = lowest).")
@click.option("--up", type=click.Choice(["y", "z"]), default=None, help="Up axis of the scene file [default: by form].")
@click.option("--map-size", default="auto", show_default=True, help="auto, mp3d (2001), gibson (961) or a size in cells.")
@click.option("--resolution", type=FiniteFloat(0.001, 10.0), default=D.RESOLUTION, show_default=True, help="Cell size in metres.")
@click.option("--headings", default="0,30,60,90,120,150,180", show_default=True, help="Capture headings in degrees.")
@click.option("--camera-height", type=FiniteFloat(0.0, 20.0, lo_open=True), default=D.CAMERA_HEIGHT, show_default=True, help="Camera height above the floor (m).")
@click.option("--hfov", type=FiniteFloat(0.0, 180.0, lo_open=True, hi_open=True), default=D.HFOV, show_default=True, help="Horizontal field of view (degrees).")
@click.option("--image-size", default="128x128", show_default=True, help="Capture image WIDTHxHEIGHT in pixels.")
@click.option("--max-depth", type=FiniteFloat(0.0, 1000.0, lo_open=True), default=D.MAX_DEPTH, show_default=True, help="Depth range of the captures (m).")
@click.option("--agent-height", type=FiniteFloat(0.0, 20.0, lo_open=True), default=D.AGENT_HEIGHT, show_default=True, help="Agent height (m), also h_max.")
@click.option("--agent-radius", type=FiniteFloat(0.0, 5.0), default=D.AGENT_RADIUS, show_default=True, help="Agent radius (m).")
@click.option("--scene-root", type=click.Path(file_okay=False), help="Folder scene_id is relative to [default: the dataset's habitat convention, mp3d/<scan>/<scan>.glb, "
                   "hm3d/<split>/<folder>/<scan>.basis.glb, gibson/<scan>.glb].")
@jobs_option("Worker processes over floors.")
@overwrite_option("Rebuild floors whose som.h5 was made from other inputs or settings (else refused; matching ones are kept).")
@keep_going_option
@click.option("--outdoor", is_flag=True, help="Keep open ground: no indoor mask, no indoor/enclosure floor checks.")
@click.option("--paper-captures", is_flag=True, help="The paper's captures exactly: no coverage views, no tall-furniture fill.")
@click.option("--exclude", multiple=True, metavar="PATTERN", help="Drop nodes whose name matches (regex; repeatable).")
@click.option("--keep-non-physical", is_flag=True, help="Keep IFC spaces, openings, annotations and grids.")
@click.option("--strict-labels", is_flag=True, help="Fail when any triangle's label is unknown.")
@click.option("--engine", type=click.Choice(["auto", *D.RAY_ENGINES, *D.OPT_IN_ENGINES]),
              default="auto", show_default=True,
              help="Ray engine (auto: the fastest available whose maps do not depend on the CPU; embree-native: "
                   "faster on AVX-512, maps that differ from other CPUs' at ties; docs/build-som.md).")
@click.option("--threads", type=click.IntRange(1), default=None, help="Threads for every stage of the build: ray casting, voting, the mesh kernels [default: the cores, at most 8].")

@click.option("--out", "-o", type=click.Path(file_okay=False), default=None,
              help="Output folder [default: <data root>/soms].")
@data_root_option
@pass_ctx
def build_som_cmd(ctx: Context, scenes: tuple[str, ...], project_root: str | None, semantics, preset, labels, floor, up, map_size, resolution,
                  headings, camera_height, hfov, image_size, max_depth, agent_height, agent_radius, scene_root, jobs,
                  overwrite, keep_going, outdoor, paper_captures, exclude, keep_non_physical, strict_labels, engine,
                  threads, out) -> None:
    """Build one Semantic Occupancy Map per floor of each SCENE: OUT/<scene>/floor_<k>/som.h5."""
    from .project import data_root, soms_dir
    from .som.batch import build_scenes
    from .som.build import parse_cli_options
    from .stages import TasksFailed

    out = out or str(soms_dir(data_root(project_root)))

    if semantics and len(scenes) > 1:
        raise click.UsageError("--semantics applies to a single scene")
    opts = parse_cli_options(map_size, headings, image_size)
    failed: TasksFailed | None = None
    try:
        built = build_scenes(list(scenes), out, jobs=jobs, threads=threads, keep_going=keep_going, progress=ctx.progress,
                             semantics=semantics, preset=preset, labels=labels, floor=floor, up=up,
                             resolution=resolution, camera_height=camera_height, hfov=hfov, max_depth=max_depth,
                             h_max=agent_height, agent_height=agent_height, agent_radius=agent_radius,
                             scene_root=scene_root, overwrite=overwrite, outdoor=outdoor, paper_captures=paper_captures,
                             exclude=list(exclude), keep_non_physical=keep_non_physical, strict_labels=strict_labels,
                             engine=engine, **opts)
    except TasksFailed as exc:   # --keep-going: the scenes built are still listed
        failed, built = exc, exc.results
    for floors in built:
        for f in floors or []:
            echo(ctx, f"{f.path}: {f.shape[0]} x {f.shape[1]} cells, {f.explorable} explorable, {f.occupied} occupied")
    if failed is not None:
        raise failed


@cli.command()
@click.option("--seed", default=0, show_default=True, type=click.IntRange(0, 2**63 - 1), help="Seed of the house.")
@click.option("--storeys", default=1, show_default=True, type=click.IntRange(1, 2), help="Storeys (2 adds stairs).")
@click.option("--out", "-o", required=True, type=click.Path(dir_okay=False),
              help="Labelled GLB to write (DIR/NAME.glb); the truth and the MP3D/HM3D/Gibson forms go beside it.")
@pass_ctx
def synth(ctx: Context, seed: int, storeys: int, out: str) -> None:
    """Make a synthetic house with known truth, in the labelled-GLB, Matterport3D, HM3D and Gibson forms."""
    from .scene.synth import synth_house

    house = synth_house(seed=seed, storeys=storeys, out=out)
    rooms = sum(len(s.rooms) for s in house.storeys)
    classes = len({o.cls for o in house.objects})
    assert house.truth_path and house.mp3d_house and house.hm3d_txt and house.gibson_scn  # written (out given)
    echo(ctx, f"wrote {house.path}: {len(house.objects)} objects of {classes} classes, {rooms} rooms, "
              f"{storeys} storey(s); truth {house.truth_path.name}; {house.mp3d_house.parent.name}/, {house.hm3d_txt.parent.name}/, "
              f"{house.gibson_scn.parent.name}/")


add_common_options(cli)


def main(argv: list[str] | None = None) -> None:
    """Entry point: run the CLI, turning SomgenErrors, OS errors, MemoryErrors and library errors into one
    line and exit status 1 (:mod:`somgen.translate`); ``--debug`` keeps the traceback."""
    debug = "--debug" in (argv if argv is not None else sys.argv[1:])
    for key, value in PROCESS_ENV.items():
        os.environ.setdefault(key, value)
    try:
        with memory_limit_scope():
            cli.main(args=argv, prog_name="somgen", standalone_mode=False)
    except click.exceptions.Abort:
        click.echo("somgen: aborted", err=True)
        sys.exit(130)
    except click.exceptions.Exit as exc:
        sys.exit(exc.exit_code)
    except click.UsageError as exc:
        if debug:
            raise
        command = exc.ctx.command_path if exc.ctx is not None else "somgen"
        click.echo(f"somgen: error: {exc.format_message().rstrip('.')}; see '{command} --help'", err=True)
        sys.exit(exc.exit_code)
    except click.ClickException as exc:
        exc.show()
        sys.exit(exc.exit_code)
    except Exception as exc:  # every failure the user can cause ends in one line
        err = as_somgen_error(exc)
        if debug or err is None:
            raise
        for line in cli_lines(err):
            click.echo(f"somgen: error: {line}", err=True)
        sys.exit(1)
    sys.exit(0)


if __name__ == "__main__":
    main()
