"""``somgen info``: a human summary of a SOM or variant file."""
from __future__ import annotations

import json
import os

import cv2
import numpy as np

from ..manipulation.objects import tau_threshold
from .io import read_som
from .quality import format_quality


def summarise_som(path: str | os.PathLike, tau: float = 0.5) -> dict:
    """Grid, per-class object counts (8-connected components of ``p_c >= tau``) and areas, occupancy."""
    som = read_som(path)
    cell_area = som.grid.resolution ** 2
    explorable = som.explorable
    thr = tau_threshold(tau)
    classes = []
    for c, spec in enumerate(som.preset.classes):
        mask = (som.data[..., c] >= thr).astype(np.uint8)
        area = int(mask.sum())
        if area == 0:
            continue
        n, _ = cv2.connectedComponents(mask, connectivity=8)
        classes.append({"index": c, "name": spec.name, "action": spec.action, "objects": int(n - 1),
                        "area_m2": round(area * cell_area, 3)})
    out = {
        "file": os.fspath(path),
        "kind": "variant" if som.variant else "som",
        "preset": som.preset.name,
        "shape": list(som.grid.shape),
        "resolution": som.grid.resolution,
        "origin_xz": [som.grid.origin_x, som.grid.origin_z],
        "explorable_m2": round(float(explorable.sum()) * cell_area, 3),
        "navigable_m2": round(float(som.navigable.sum()) * cell_area, 3),
        "occupied_fraction_of_explorable": round(float((som.obstacles() & explorable).sum()) / max(1, int(explorable.sum())), 4),
        "classes": classes,
        **{k: som.meta[k] for k in ("scene_id", "floor_index", "floor_height") if k in som.meta},
    }
    quality = som.meta.get("quality")
    if quality is not None:
        out["quality"] = json.loads(quality) if isinstance(quality, str) else quality
    if som.variant:
        out.update(variant_index=som.variant.variant_index, seed=som.variant.seed, original=som.variant.original,
                   changes=len(som.variant.ops), diff_added=int((som.variant.diff == 1).sum()),
                   diff_removed=int((som.variant.diff == -1).sum()))
    return out


def format_summary(s: dict) -> str:
    """The summary as aligned text lines."""
    lines = [f"{s['file']}: {s['kind']} ({s['preset']}), {s['shape'][0]} x {s['shape'][1]} cells at {s['resolution']} m, "
             f"origin {s['origin_xz'][0]:.3f}, {s['origin_xz'][1]:.3f}"]
    for k in ("scene_id", "floor_index", "floor_height"):
        if k in s:
            lines.append(f"  {k}: {s[k]}")
    lines.append(f"  explorable {s['explorable_m2']:.2f} m2, navigable {s['navigable_m2']:.2f} m2, "
                 f"occupied {100 * s['occupied_fraction_of_explorable']:.1f}% of explorable")
    if s["kind"] == "variant":
        lines.append(f"  variant {s['variant_index']} (seed {s['seed']}) of {s['original']}: {s['changes']} changes, "
                     f"{s['diff_added']} cells added, {s['diff_removed']} removed")
    lines.append(f"  {'class':<18}{'action':<16}{'objects':>8}{'area m2':>10}")
    for c in s["classes"]:
        lines.append(f"  {c['name']:<18}{c['action']:<16}{c['objects']:>8}{c['area_m2']:>10.2f}")
    if "quality" in s:
        lines += format_quality(s["quality"])
    return "\n".join(lines)
