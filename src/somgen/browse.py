"""``somgen browse``: a static HTML site of a dataset, to look at rather than read.

``browse(data_root, out_dir)`` finds every floor's SOM under ``data_root`` (``<scene>/floor_<k>/som.h5``), its
variants, the episode files whose starts lie on it, agent runs (folders with ``run.json``) and evaluation
reports (``summary.json``), and writes ``out_dir/index.html`` with one page per floor: the SOM render, the
variants with their operations, the episodes' starts over the map, and, where present, the evaluation
tables and each episode's trajectory picture. No server and no script: open ``index.html``.
"""
from __future__ import annotations

import html
import json
import logging
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw
from tqdm import tqdm

from .atomic import write_text_atomic
from .episodes.record import SOM_PATH
from .errors import SomgenError

log = logging.getLogger("somgen")

CSS = """
body { font: 15px/1.45 system-ui, sans-serif; margin: 1.5em auto; max-width: 1200px; color: #222; padding: 0 1em; }
h1, h2, h3 { font-weight: 600; } a { color: #1a5fb4; }
table { border-collapse: collapse; margin: .5em 0 1em; } td, th { border: 1px solid #ccc; padding: .2em .6em; }
th { background: #f3f3f3; } td.n { text-align: right; font-variant-numeric: tabular-nums; }
.grid { display: flex; flex-wrap: wrap; gap: 1em; } .card { border: 1px solid #ddd; padding: .5em; width: 360px; }
.card img, img.wide { max-width: 100%; height: auto; } .muted { color: #777; }
"""


@dataclass
class FloorEntry:
    """One floor found under the data root and what belongs to it."""

    scene: str
    floor: str
    som: Path
    variants: list[Path] = field(default_factory=list)
    starts: list[tuple[str, list[float]]] = field(default_factory=list)
    trajectories: list[tuple[str, Path, Path]] = field(default_factory=list)

    @property
    def slug(self) -> str:
        return f"{self.scene}__{self.floor}"


def _esc(value: object) -> str:
    return html.escape(str(value), quote=True)


def _page(title: str, body: str, up: bool = True) -> str:
    nav = '<p><a href="index.html">&larr; all floors</a></p>' if up else ""
    return (f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>{_esc(title)}</title>'
            f'<link rel="icon" href="data:,"><style>{CSS}</style></head><body>{nav}<h1>{_esc(title)}</h1>\n{body}\n'
            "</body></html>\n")


def _table(header: list[str], rows: list[list[object]]) -> str:
    head = "".join(f"<th>{_esc(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f'<td class="n">{_esc(c)}</td>' if isinstance(c, (int, float)) else f"<td>{_esc(c)}</td>"
                                    for c in row) + "</tr>" for row in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def _skip(path: Path, out_dir: Path) -> bool:
    return out_dir in path.parents or any(part.startswith(".") for part in path.parts)


def find_floors(data_root: Path, out_dir: Path) -> list[FloorEntry]:
    """Every ``<scene>/floor_<k>/som.h5`` under ``data_root`` with its variants, in path order."""
    floors = []
    for som in sorted(data_root.rglob("som.h5")):
        if _skip(som, out_dir) or not som.is_file():
            continue
        floors.append(FloorEntry(som.parent.parent.name, som.parent.name, som,
                                 sorted(p for p in som.parent.glob("variant_*.h5") if p.is_file())))
    return floors


def _episode_files(data_root: Path, out_dir: Path) -> list[Path]:
    return [p for p in sorted(data_root.rglob("*.json.gz")) if not _skip(p, out_dir) and "content" not in p.parts]


def _attach_episodes(floors: list[FloorEntry], files: list[Path]) -> dict[str, Path]:
    """Add each episode's start to its floor; return ``episode_id -> episode file``."""
    from .episodes.io import read_episodes, resolve_data_root

    by_som = {f.som.resolve(): f for f in floors}
    owner: dict[str, Path] = {}
    for path in files:
        try:
            episodes = read_episodes(path)
            root = resolve_data_root(path, episodes, None)
        except SomgenError as exc:
            log.info("browse: %s is not a somgen episode file (%s)", path, exc.what)
            continue
        for ep in episodes:
            info = ep.get("info") or {}
            som = (Path(root) / str(info.get(SOM_PATH, ""))).resolve()
            if som in by_som:
                by_som[som].starts.append((str(ep["episode_id"]), list(ep["start_position"])))
                owner[str(ep["episode_id"])] = path
    return owner


def _run_folders(data_root: Path, out_dir: Path) -> list[Path]:
    return [p.parent for p in sorted(data_root.rglob("run.json")) if not _skip(p, out_dir)]


def _evaluations(data_root: Path, out_dir: Path) -> list[tuple[Path, dict]]:
    out = []
    for p in sorted(data_root.rglob("summary.json")):
        if _skip(p, out_dir):
            continue
        try:
            summary = json.loads(p.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
        if isinstance(summary, dict) and summary.get("format") == "somgen-evaluation":
            out.append((p.parent, summary))
    return out


def starts_image(som_path: Path, starts: list[tuple[str, list[float]]], out: Path) -> Path:
    """The floor's class map with each episode start as a red dot, cropped to the explorable area."""
    from .render.som import class_image, crop_box
    from .som.io import read_som

    som = read_som(som_path)
    img = class_image(som, show_navigable=True)
    rows, cols = crop_box(som.explorable)
    scale = max(1, 400 // max(1, img[rows, cols].shape[0]))
    pic = Image.fromarray(np.ascontiguousarray(img[rows, cols])).resize(
        (img[rows, cols].shape[1] * scale, img[rows, cols].shape[0] * scale), Image.Resampling.NEAREST)
    draw = ImageDraw.Draw(pic)
    r0, c0 = rows.start or 0, cols.start or 0
    for _, pos in starts:
        r, c = som.grid.world_to_cell(float(pos[0]), float(pos[2]))
        y, x = (float(r) - r0 + 0.5) * scale, (float(c) - c0 + 0.5) * scale
        draw.ellipse([x - 4, y - 4, x + 4, y + 4], fill=(220, 30, 30), outline=(0, 0, 0))
    out.parent.mkdir(parents=True, exist_ok=True)
    pic.save(out)
    return out


def _xz(point) -> str:
    return "" if point is None else f"{float(point[0]):.2f}, {float(point[1]):.2f}"


def _variant_ops(path: Path) -> list[dict]:
    from .som.io import read_som

    variant = read_som(path).variant
    return list(variant.ops) if variant is not None else []


def _floor_page(entry: FloorEntry, img: Path, out_dir: Path, progress_bar) -> str:
    from .render.som import render_som
    from .som.summary import summarise_som

    rel = lambda p: os.path.relpath(p, out_dir)  # noqa: E731
    summary = summarise_som(entry.som)
    som_png = render_som(entry.som, img / "som.png")
    parts = [f'<p class="muted">{_esc(entry.som)}</p>', f'<img class="wide" src="{_esc(rel(som_png))}" alt="SOM">']
    classes = [[c["name"], c["action"], c["objects"], round(float(c["area_m2"]), 2)] for c in summary["classes"]]
    if classes:
        parts.append("<h2>Classes</h2>" + _table(["class", "action", "objects", "area m2"], classes))
    if entry.variants:
        parts.append(f"<h2>{len(entry.variants)} variants</h2><div class=\"grid\">")
        for v in entry.variants:
            png = render_som(v, img / f"{v.stem}.png")
            ops = _variant_ops(v)
            rows = [[op.get("action", ""), op.get("class", ""), _xz(op.get("centre_before_xz")), _xz(op.get("centre_after_xz"))]
                    for op in ops]
            parts.append(f'<div class="card"><h3>{_esc(v.stem)}</h3><img src="{_esc(rel(png))}" alt="{_esc(v.stem)}">'
                         + (_table(["op", "class", "from (x, z)", "to (x, z)"], rows) if rows
                            else '<p class="muted">no change</p>')
                         + "</div>")
            progress_bar.update(1)
        parts.append("</div>")
    if entry.starts:
        png = starts_image(entry.som, entry.starts, img / "starts.png")
        parts.append(f"<h2>{len(entry.starts)} episode starts</h2><img class=\"wide\" src=\"{_esc(rel(png))}\" alt=\"starts\">")
    if entry.trajectories:
        parts.append("<h2>Agent trajectories</h2><div class=\"grid\">")
        for run, traj, png in entry.trajectories:
            parts.append(f'<div class="card"><h3>{_esc(run)}: {_esc(traj.stem)}</h3><img src="{_esc(rel(png))}" '
                         f'alt="{_esc(traj.stem)}"></div>')
        parts.append("</div>")
    return _page(f"{entry.scene} / {entry.floor}", "\n".join(parts))


def _evaluation_html(evaluations: list[tuple[Path, dict]], out_dir: Path, img: Path) -> str:
    parts = []
    for k, (folder, summary) in enumerate(evaluations):
        metrics = list(summary.get("metrics", []))
        rows = [[name, *[round(100 * float(run.get("mean", {}).get(m, float("nan"))), 1) for m in metrics]]
                for name, run in summary.get("runs", {}).items()]
        parts.append(f"<h3>{_esc(folder.name)} <span class=\"muted\">({_esc(summary.get('num_episodes', '?'))} "
                     f"episodes, x100)</span></h3>" + _table(["run", *metrics], rows))
        curves = folder / "curves.png"
        if curves.is_file():
            dst = img / f"curves_{k}.png"
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(curves, dst)
            parts.append(f'<img class="wide" src="{_esc(os.path.relpath(dst, out_dir))}" alt="curves">')
    return "\n".join(parts)


def browse(data_root: str | os.PathLike, out_dir: str | os.PathLike, max_trajectories: int = 6,
           progress: bool = True) -> Path:
    """Write the static site of everything under ``data_root`` into ``out_dir``; return ``index.html``.

    ``max_trajectories`` bounds the trajectory pictures per agent run and floor.
    """
    from .render.trajectory import render_trajectory

    root, out = Path(data_root), Path(out_dir)
    if not root.is_dir():
        raise SomgenError(root, "no such data folder", "give the folder that holds soms/ (or <scene>/floor_<k>/som.h5)")
    out = out.resolve()
    floors = find_floors(root.resolve(), out)
    if not floors:
        raise SomgenError(root, "no SOM found (looked for <scene>/floor_<k>/som.h5 below it)",
                          "build some with somgen build-som first")
    owner = _attach_episodes(floors, _episode_files(root.resolve(), out))
    img = out / "img"
    floor_of = {episode_id: f for f in floors for episode_id, _ in f.starts}
    for run in _run_folders(root.resolve(), out):
        count: dict[str, int] = {}
        for traj in sorted((run / "trajectories").glob("*.npz")):
            entry = floor_of.get(traj.stem)
            if entry is None or count.get(entry.slug, 0) >= max_trajectories:
                continue
            try:
                png = render_trajectory(None, traj, img / "runs" / run.name / f"{traj.stem}.png", episodes=owner[traj.stem])
            except SomgenError as exc:
                log.warning("browse: %s: %s", traj, exc.what)
                continue
            count[entry.slug] = count.get(entry.slug, 0) + 1
            entry.trajectories.append((run.name, traj, png))
    evaluations = _evaluations(root.resolve(), out)
    total = sum(len(f.variants) for f in floors)
    rows = []
    with tqdm(total=total, desc="browse", unit="variant", disable=not progress) as bar:
        for entry in floors:
            page = out / f"{entry.slug}.html"
            write_text_atomic(page, _floor_page(entry, img / entry.scene / entry.floor, out, bar))
            thumb = os.path.relpath(img / entry.scene / entry.floor / "som.png", out)
            rows.append(f'<div class="card"><h3><a href="{_esc(page.name)}">{_esc(entry.scene)} / {_esc(entry.floor)}</a></h3>'
                        f'<a href="{_esc(page.name)}"><img src="{_esc(thumb)}" alt="{_esc(entry.slug)}"></a>'
                        f"<p>{len(entry.variants)} variants, {len(entry.starts)} episodes, "
                        f"{len(entry.trajectories)} trajectories</p></div>")
    body = (f"<p>{len(floors)} floors of {len({f.scene for f in floors})} scenes under <code>{_esc(root)}</code>.</p>"
            + ("<h2>Evaluation</h2>" + _evaluation_html(evaluations, out, img) if evaluations else "")
            + "<h2>Floors</h2><div class=\"grid\">" + "".join(rows) + "</div>")
    index = out / "index.html"
    write_text_atomic(index, _page("somgen dataset", body, up=False))
    return index
