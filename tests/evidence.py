"""Keep the evidence of an output-identity failure: both trees copied aside and a structural diff of the files
that differ (which HDF5 datasets and attributes, which variant ops, which episodes), so an intermittent
failure can be studied after the run instead of only being seen."""
from __future__ import annotations

import gzip
import hashlib
import json
import os
import shutil
import time
from pathlib import Path
from typing import Any

import h5py
import numpy as np

#: Where failing runs leave their evidence (``$SOMGEN_EVIDENCE`` overrides).
EVIDENCE_ROOT = Path(os.environ.get("SOMGEN_EVIDENCE", "/tmp/dask_evidence"))


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _value(v: Any) -> Any:
    """An attribute or scalar dataset as plain JSON-ready data (JSON text decoded)."""
    if isinstance(v, bytes):
        v = v.decode("utf-8")
    if isinstance(v, np.ndarray):
        return [_value(x) for x in v.tolist()] if v.dtype.kind in "OSU" else v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, str) and v[:1] in "{[":
        try:
            return json.loads(v)
        except ValueError:
            return v
    return v


def _json_diff(a: Any, b: Any, where: str = "") -> list[str]:
    """Paths (``a.b[3].c``) where two JSON values differ, with both values when they are leaves."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                out.append(f"{where}.{k}: only in {'reference' if k in a else 'run'}")
            else:
                out += _json_diff(a[k], b[k], f"{where}.{k}")
        return out
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{where}: {len(a)} vs {len(b)} items"] + _json_diff(a[:min(len(a), len(b))], b[:min(len(a), len(b))], where)
        return [line for k, (x, y) in enumerate(zip(a, b)) for line in _json_diff(x, y, f"{where}[{k}]")]
    return [] if a == b else [f"{where}: {json.dumps(a)[:200]} vs {json.dumps(b)[:200]}"]


def _array_diff(a: np.ndarray, b: np.ndarray) -> dict:
    """Shape/dtype, or the number of differing elements and the box of the differing cells."""
    if a.shape != b.shape or a.dtype != b.dtype:
        return {"reference": [list(a.shape), str(a.dtype)], "run": [list(b.shape), str(b.dtype)]}
    ne = a != b
    if a.ndim == 3:
        cells, channels = ne.any(axis=2), np.flatnonzero(ne.any(axis=(0, 1))).tolist()
    else:
        cells, channels = ne, []
    rows, cols = np.nonzero(cells) if cells.ndim == 2 else (np.nonzero(cells)[0], np.zeros(0, int))
    box = [int(rows.min()), int(cols.min()) if cols.size else 0, int(rows.max()) + 1,
           int(cols.max()) + 1 if cols.size else 0] if rows.size else None
    return {"elements": int(ne.sum()), "cells": int(cells.sum()), "box": box, "channels": channels}


def h5_diff(ref: Path, run: Path) -> dict:
    """Which datasets and attributes of two HDF5 files differ, and how (ops and JSON attributes item by item)."""
    out: dict = {"datasets": {}, "attrs": {}}
    with h5py.File(ref, "r") as fa, h5py.File(run, "r") as fb:
        for key in sorted(set(fa.attrs) | set(fb.attrs)):
            if key not in fa.attrs or key not in fb.attrs:
                out["attrs"][key] = [f"{key}: only in {'reference' if key in fa.attrs else 'run'}"]
            elif _value(fa.attrs[key]) != _value(fb.attrs[key]):
                out["attrs"][key] = _json_diff(_value(fa.attrs[key]), _value(fb.attrs[key]), key)
        for key in sorted(set(fa) | set(fb)):
            if key not in fa or key not in fb:
                out["datasets"][key] = f"only in {'reference' if key in fa else 'run'}"
                continue
            a, b = fa[key][()], fb[key][()]
            if isinstance(a, np.ndarray) and a.dtype.kind not in "OSU" and a.ndim:
                d = _array_diff(a, b)
                if d.get("elements", 1):
                    out["datasets"][key] = d
            elif _value(a) != _value(b):
                out["datasets"][key] = _json_diff(_value(a), _value(b), key)
    return out


def episodes_diff(ref: Path, run: Path) -> list[str]:
    """The episode ids whose records differ between two episode files (and how, for the first few)."""
    a = {e["episode_id"]: e for e in json.loads(gzip.decompress(ref.read_bytes()))["episodes"]}
    b = {e["episode_id"]: e for e in json.loads(gzip.decompress(run.read_bytes()))["episodes"]}
    ids = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
    return [f"{len(ids)} differing episodes: {ids[:10]}"] + [line for k in ids[:3]
                                                             for line in _json_diff(a.get(k), b.get(k), str(k))[:5]]


def keep_evidence(reference: Path, run: Path, name: str) -> Path:
    """Copy both trees to ``EVIDENCE_ROOT/<timestamp>-<name>/`` with ``diff.json`` of the files that differ."""
    dest = EVIDENCE_ROOT / f"{time.strftime('%Y%m%dT%H%M%S')}-{os.getpid()}-{name}"
    shutil.copytree(reference, dest / "reference")
    shutil.copytree(run, dest / "run")
    files = sorted({p.relative_to(root) for root in (reference, run) for p in root.rglob("*") if p.is_file()})
    report: dict = {}
    for rel in map(str, files):
        a, b = reference / rel, run / rel
        if not a.is_file() or not b.is_file():
            report[rel] = f"only in {'reference' if a.is_file() else 'run'}"
        elif _sha(a) != _sha(b):
            entry: dict = {"sha256": [_sha(a), _sha(b)]}
            try:
                if rel.endswith(".h5"):
                    entry.update(h5_diff(a, b))
                    entry["same_content"] = not entry["attrs"] and not entry["datasets"]  # bytes/layout only
                elif rel.endswith(".json.gz"):
                    entry["episodes"] = episodes_diff(a, b)
            except (OSError, ValueError, KeyError) as exc:
                entry["error"] = f"{type(exc).__name__}: {exc}"
            report[rel] = entry
    (dest / "diff.json").write_text(json.dumps(report, indent=1, sort_keys=True) + "\n")
    return dest
