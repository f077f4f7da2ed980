"""The paper's floor numbers -> somgen's floors (``--floor-map``), and how the paper numbered floors.

somgen numbers a scan's floors 0, 1, 2... from the lowest (:func:`somgen.scene.floors.find_floors`).
The paper's tables use other numbers: MP3D train lists floors up to 12 (``SN83YJsR3w2``: 0, 1, 2, 3, 7,
8, 10, 12; ``gTV8FGcVJC9``: 0, 1, 2, 3, 4, 6, 10, 11), more than the levels of any ``.house`` file, so
they are not house levels; they look like indices of height clusters of navigable points (landings and
split levels make clusters, and the paper dropped clusters with few objects or not fully navigable, which
leaves gaps). The clustering rule was never published (docs/datasets.md), so the mapping cannot be
derived exactly: it is given explicitly, as a JSON file ``{"<scan>": {"<paper floor>": <somgen floor>}}``.
Floors a file does not map keep their number.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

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
