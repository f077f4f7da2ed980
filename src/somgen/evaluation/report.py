"""Evaluation outputs: ``per_episode.csv``, ``summary.json``, ``table.md`` and ``curves.csv``/``curves.png``.

Machine-readable files hold fractions in [0, 1]; ``table.md`` and the plot show x100 with one
decimal, like the paper's Tables I-II. Every file is written atomically.

Curves: each run's snapshot steps are the union of its episodes' ``steps``. At a step s an episode
counts with its latest snapshot at or before s (carried forward); before its first snapshot it is
still at M0 with nothing seen, which scores 0 on every metric. Episodes without snapshots are left out
of the curves (``with_snapshots`` in the summary says how many took part).
"""
from __future__ import annotations

import csv
import io
import json
import os
from pathlib import Path

import numpy as np

from ..atomic import atomic_path, write_text_atomic
from .metrics import COUNTS, METRIC_LABELS, METRICS, metrics_from_counts

EPISODE_FIELDS: tuple[str, ...] = ("run", "episode_id", "scene_id", "floor", "variant", "missing", "snapshots",
                                   "seen_source")
OUTPUTS = ("per_episode.csv", "summary.json", "table.md")
CURVE_OUTPUTS = ("curves.csv", "curves.png")


def _fmt(value) -> str:
    if isinstance(value, (float, np.floating)):
        return f"{float(value):.6f}"
    if isinstance(value, (bool, np.bool_)):
        return str(int(value))
    return str(value)


def write_per_episode(path: Path, rows: list[dict]) -> None:
    """One line per (run, episode): identifiers, the metrics (fractions) and the raw counts."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    fields = [*EPISODE_FIELDS, *METRICS, *COUNTS]
    writer.writerow(fields)
    for row in rows:
        writer.writerow([_fmt(row[f]) for f in fields])
    write_text_atomic(path, buf.getvalue())


def run_summary(rows: list[dict]) -> dict:
    """Means over episodes (the paper's numbers), pooled metrics of the summed counts, and counts."""
    n = len(rows)
    totals = {k: int(sum(int(r[k]) for r in rows)) for k in COUNTS}
    changes = [int(r["added_gt"]) + int(r["removed_gt"]) for r in rows]
    return {
        "episodes": n,
        "missing": sum(bool(r["missing"]) for r in rows),
        "with_snapshots": sum(int(r["snapshots"]) > 0 for r in rows),
        "seen_self_reported": sum(r.get("seen_source") == "self-reported" for r in rows),
        "episodes_with_changes": sum(c > 0 for c in changes),
        "changed_cells": int(sum(changes)),
        "added_cells": totals["added_gt"],
        "removed_cells": totals["removed_gt"],
        "mean": {m: (float(np.mean([r[m] for r in rows])) if n else 0.0) for m in METRICS},
        "pooled": {m: float(v) for m, v in metrics_from_counts(totals).items()},
        "counts": totals,
    }


def write_summary(path: Path, summary: dict) -> None:
    """``summary.json`` (atomic; keys in insertion order)."""
    write_text_atomic(path, json.dumps(summary, indent=1, sort_keys=False) + "\n")


def format_table(means: dict[str, dict[str, float]], caption: str) -> str:
    """A markdown table like the paper's Table I: one row per run, metrics x100 with one decimal.

    With several runs the best value of each column is bold, as in the paper.
    """
    labels = [METRIC_LABELS[m] for m in METRICS]
    cells = {run: {m: f"{100.0 * v[m]:.1f}" for m in METRICS} for run, v in means.items()}
    if len(cells) > 1:
        for m in METRICS:
            best = max(float(c[m]) for c in cells.values())
            for c in cells.values():
                if float(c[m]) == best:
                    c[m] = f"**{c[m]}**"
    lines = [caption, "", "| Run | " + " | ".join(labels) + " |", "|:---|" + "---:|" * len(labels)]
    for run, c in cells.items():
        lines.append(f"| {run} | " + " | ".join(c[m] for m in METRICS) + " |")
    return "\n".join(lines) + "\n"


def curves(per_run: dict[str, list[tuple[np.ndarray, np.ndarray]]]) -> dict[str, dict]:
    """Mean metrics at every step of each run's step union, snapshots carried forward.

    ``per_run[name]`` lists ``(steps (K,), values (K, len(METRICS)))`` per episode with snapshots.
    Returns ``{name: {"steps": (S,), "episodes": int, "values": (S, len(METRICS))}}`` for runs with any.
    """
    out = {}
    for name, series in per_run.items():
        series = [(s, v) for s, v in series if len(s)]
        if not series:
            continue
        steps = np.unique(np.concatenate([s for s, _ in series]))
        total = np.zeros((steps.size, len(METRICS)), dtype=np.float64)
        for s, v in series:
            idx = np.searchsorted(s, steps, side="right") - 1
            padded = np.vstack([np.zeros((1, len(METRICS))), v])  # row 0: before the first snapshot
            total += padded[idx + 1]
        out[name] = {"steps": steps, "episodes": len(series), "values": total / len(series)}
    return out


def write_curves(out_dir: Path, curve_data: dict[str, dict]) -> None:
    """``curves.csv`` (fractions) and ``curves.png`` (Acc. and IoU x100 against the time-step)."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["run", "step", "episodes", *METRICS])
    for name, c in curve_data.items():
        for step, row in zip(c["steps"], c["values"]):
            writer.writerow([name, int(step), c["episodes"], *(f"{v:.6f}" for v in row)])
    write_text_atomic(out_dir / "curves.csv", buf.getvalue())

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 4), dpi=100)
    FigureCanvasAgg(fig)
    for i, metric in enumerate(("acc", "iou")):
        ax = fig.add_subplot(1, 2, i + 1)
        col = METRICS.index(metric)
        for name, c in curve_data.items():
            ax.plot(c["steps"], 100.0 * c["values"][:, col], label=name, linewidth=1.5, drawstyle="steps-post")
        ax.set_xlabel("time-step")
        ax.set_ylabel(f"{METRIC_LABELS[metric]} (x100)")
        ax.set_title(f"Cumulative {METRIC_LABELS[metric]}")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="lower right", fontsize="small")
    fig.tight_layout()
    with atomic_path(out_dir / "curves.png", suffix=".png.tmp") as tmp:
        fig.savefig(tmp, format="png", metadata={"Software": None})


def remove_stale_curves(out_dir: Path) -> None:
    """Drop curve files of an earlier evaluation when this one has no snapshots."""
    for name in CURVE_OUTPUTS:
        try:
            os.remove(out_dir / name)
        except FileNotFoundError:
            pass
