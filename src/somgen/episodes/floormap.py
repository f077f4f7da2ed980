"""The paper's floor numbers -> somgen's floors (``--floor-map``), and how the paper numbered floors.

somgen numbers a scan's floors 0, 1, 2... from the lowest (:func:`somgen.scene.floors.find_floors`).
The paper's tables use other numbers: MP3D train lists floors up to 12 (``SN83YJsR3w2``: 0, 1, 2, 3, 7,
8, 10, 12; ``gTV8FGcVJC9``: 0, 1, 2, 3, 4, 6, 10, 11), more than the levels of any ``.house`` file, so
they are not house levels; they look like indices of height clusters of navigable points (landings and
split levels make clusters, and the paper dropped clusters with few objects or not fully navigable, which
leaves gaps). The clustering rule was never published (docs/datasets.md), so the mapping cannot be
derived exactly: it is given explicitly, as a JSON file ``{"<scan>": {"<paper floor>": <somgen floor>}}``.
Floors a file does not map keep their number. :func:`floor_map_from_starts` proposes such a file from
the exploration episodes the paper took its starts from (height clusters of their starts, numbered
from the lowest, matched to somgen's floors by height): ``somgen splits floor-map``.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from ..errors import SomgenError


def load_floor_map(path: str | os.PathLike | None) -> dict[str, dict[int, int]] | None:
    """Read a floor map file (None: no map, every floor keeps its number)."""
    if path is None:
        return None
    p = Path(path)
    try:
        raw = json.loads(p.read_text(encoding="utf-8"))
        out = {str(scan): {int(k): int(v) for k, v in floors.items()} for scan, floors in raw.items()}
    except (OSError, ValueError, AttributeError, TypeError) as exc:
        raise SomgenError(p, f"not a floor map ({exc.__class__.__name__}: {exc})".replace("\n", " ")[:300],
                          'write {"<scan>": {"<paper floor>": <somgen floor>}}') from None
    if any(v < 0 for floors in out.values() for v in floors.values()):
        raise SomgenError(p, "a somgen floor index is negative", "give floor indices >= 0")
    return out


def som_floor(floor_map: dict[str, dict[int, int]] | None, scan: str, paper_floor: int) -> int:
    """The somgen floor that holds the paper's ``paper_floor`` of ``scan``."""
    return (floor_map or {}).get(scan, {}).get(int(paper_floor), int(paper_floor))


#: Metres between consecutive sorted start heights that open a new height cluster.
CLUSTER_GAP = 0.5


def height_clusters(heights: np.ndarray, gap: float = CLUSTER_GAP) -> tuple[np.ndarray, np.ndarray]:
    """Cluster heights: sorted, a new cluster wherever consecutive heights differ by more than ``gap``.

    Returns ``(label per height, mean height per cluster)``; clusters are numbered from the lowest, the
    numbering the paper's floor indices are consistent with (see the module docstring).
    """
    h = np.asarray(heights, dtype=np.float64)
    if h.size == 0:
        return np.zeros(0, np.int64), np.zeros(0)
    order = np.argsort(h, kind="stable")
    starts = np.concatenate([[0], np.diff(h[order]) > gap]).cumsum()
    labels = np.empty(h.size, np.int64)
    labels[order] = starts
    means = np.bincount(labels, weights=h) / np.bincount(labels)
    return labels, means


def floor_map_from_starts(starts: dict[str, tuple[np.ndarray, np.ndarray]], soms: str | os.PathLike,
                          scans: list[str], gap: float = CLUSTER_GAP, tolerance: float = 0.5) -> dict[str, dict[int, int]]:
    """``{scan: {cluster index: somgen floor}}``: each scan's start heights clustered (:func:`height_clusters`)
    and every cluster matched to the somgen floor (``<soms>/<scan>/floor_<k>/som.h5``) whose ``floor_height``
    is nearest, within ``tolerance`` metres; clusters with no such floor are left out."""
    from ..som.io import read_attrs

    out: dict[str, dict[int, int]] = {}
    for scan in scans:
        if scan not in starts:
            continue
        _, means = height_clusters(starts[scan][0][:, 1], gap)
        floors = {}
        for som in sorted(Path(soms, scan).glob("floor_*/som.h5")):
            floors[int(som.parent.name.split("_")[1])] = float(read_attrs(som)["floor_height"])
        if not floors:
            continue
        ks, ys = np.array(list(floors)), np.array(list(floors.values()))
        mapping = {}
        for c, y in enumerate(means):
            best = int(np.argmin(np.abs(ys - y)))
            if abs(ys[best] - y) <= tolerance:
                mapping[c] = int(ks[best])
        out[scan] = mapping
    return out
