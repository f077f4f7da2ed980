"""A light SOM reader for episode sampling: the ``navigable`` layer and the attributes, not the ``som`` stack.

An MP3D SOM's ``som`` dataset is 2001 x 2001 x 43 bytes; sampling starts needs only ``navigable``
(2001 x 2001 bool) and the grid, so this reads just those, after :func:`somgen.som.io.read_attrs`
has validated the file.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from ..errors import SomgenError
from ..layout import VARIANT_RE
from ..grid import MapGrid
from ..som.io import grid_from_attrs, read_attrs



@dataclass(frozen=True)
class FloorMap:
    """What episode sampling needs from one floor's SOM."""

    path: Path
    navigable: np.ndarray  # (H, W) bool
    grid: MapGrid
    floor_height: float
    scene_id: str | None
    floor_index: int | None


def read_floor(path: str | os.PathLike) -> FloorMap:
    """The navigable layer, grid, floor height and scene id of a SOM file."""
    path = Path(path)
    attrs = read_attrs(path)
    if "variant_index" in attrs:
        raise SomgenError(path, "is a manipulated variant, not a floor's SOM", "give the floor's som.h5")
    if attrs.get("floor_height") is None:
        raise SomgenError(path, "has no floor_height attribute", "rebuild it with 'somgen build-som'")
    try:
        with h5py.File(path, "r") as f:
            navigable = f["navigable"][()]
    except (OSError, ValueError) as exc:
        raise SomgenError(path, f"cannot read its navigable layer ({exc.__class__.__name__}; truncated?)",
                          "rebuild it with 'somgen build-som'") from None
    grid = grid_from_attrs(attrs)
    scene_id = attrs.get("scene_id") or None
    floor_index = attrs.get("floor_index")
    return FloorMap(path, navigable.astype(bool, copy=False), grid, float(attrs["floor_height"]),
                    None if scene_id is None else str(scene_id), None if floor_index is None else int(floor_index))


def find_variants(floor_dir: Path) -> list[Path]:
    """The variant files of a floor folder, ``variant_00.h5`` upward; they must be numbered without gaps."""
    found = {int(m.group(1)): p for p in floor_dir.glob("variant_*.h5") if (m := VARIANT_RE.search(p.name))}
    ordered = [found[k] for k in sorted(found)]
    if sorted(found) != list(range(len(found))):
        missing = sorted(set(range(max(found) + 1)) - set(found))
        raise SomgenError(floor_dir, f"variant files are not numbered 00..{len(found) - 1} (missing "
                          f"{', '.join(f'variant_{k:02d}.h5' for k in missing[:3])})",
                          f"re-run 'somgen manipulate {floor_dir / 'som.h5'}'")
    return ordered


def check_variant(path: Path, index: int, shape: tuple[int, int]) -> None:
    """A variant file is a valid variant of the expected index on the floor's grid."""
    attrs = read_attrs(path)
    if attrs.get("variant_index") != index:
        raise SomgenError(path, f"is not variant {index} of its floor (variant_index {attrs.get('variant_index')!r})",
                          f"re-run 'somgen manipulate {path.parent / 'som.h5'}'")
    if tuple(attrs["shape"][:2]) != tuple(shape):
        raise SomgenError(path, f"grid {attrs['shape'][:2]} differs from its SOM's {tuple(shape)}",
                          f"re-run 'somgen manipulate {path.parent / 'som.h5'}'")
