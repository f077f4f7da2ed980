"""SOM files (HDF5): validated reading and atomic, byte-reproducible writing.

Layout (docs/format.md): dataset ``som`` ``(H, W, C + 1)`` uint8, dataset ``navigable`` ``(H, W)`` bool,
the attributes of DESIGN.md, and for variants a JSON dataset ``ops`` and an int8 dataset ``diff``.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import h5py
import numpy as np

from ..atomic import atomic_path
from ..errors import SomgenError
from ..grid import MapGrid
from ..presets import ClassSpec, Preset
from ..windows import nonzero_window
from .container import SOM, VariantInfo

FORMAT = "somgen-som"
FORMAT_VERSION = 1
CHUNK = 128
_CORE_ATTRS = ("format", "format_version", "preset", "class_names", "class_actions", "class_colors",
               "resolution", "origin_xz", "somgen_version")
_VARIANT_ATTRS = ("variant_index", "seed", "original")
_STR = h5py.string_dtype("utf-8")
#: Attributes stored as JSON text (dicts) and decoded back to dicts by every reader (docs/format.md).
JSON_ATTRS = ("capture", "manipulation", "fingerprint")


def _attr_value(value):
    """Attribute values as deterministic HDF5 types (dicts and lists of dicts as JSON text)."""
    if isinstance(value, dict):
        return json.dumps(value, sort_keys=True)
    if isinstance(value, (list, tuple)) and value and all(isinstance(v, str) for v in value):
        return np.array(value, dtype=_STR)
    if isinstance(value, bool):
        return np.bool_(value)
    return value


def _dataset(f: h5py.File, name: str, data: np.ndarray, chunks) -> None:
    """A compressed chunked dataset of fill value 0 where only the box of non-zero cells is written.

    Chunks outside that box are never allocated (they read back as 0), so a floor that fills a small part
    of a 2001 x 2001 map is compressed in a fraction of the time. The file stays a function of the data.
    """
    ds = f.create_dataset(name, shape=data.shape, dtype=data.dtype, chunks=chunks, compression="gzip",
                          compression_opts=4, shuffle=False, track_times=False, fillvalue=0)
    window = nonzero_window(data)
    if window is not None:
        ds[window] = data[window]


def write_som(path: str | os.PathLike, som: SOM) -> Path:
    """Write ``som`` to ``path`` atomically (temporary file + rename); returns the path.

    The content is a function of the data alone: no timestamps, attributes in a fixed order,
    so the same SOM written twice gives identical bytes.
    """
    from .. import __version__

    path = Path(path)
    h, w, c1 = som.data.shape
    with atomic_path(path, suffix=".h5.tmp") as tmp:
        with h5py.File(tmp, "w", libver=("earliest", "v110"), track_order=False) as f:
            _dataset(f, "som", som.data, (min(CHUNK, h), min(CHUNK, w), c1))
            _dataset(f, "navigable", som.navigable.astype(bool), (min(4 * CHUNK, h), min(4 * CHUNK, w)))
            attrs = {
                "format": FORMAT,
                "format_version": np.int64(FORMAT_VERSION),
                "preset": som.preset.name,
                "class_names": som.preset.names,
                "class_actions": som.preset.actions,
                "class_colors": som.preset.colors,
                "resolution": np.float64(som.grid.resolution),
                "origin_xz": np.array([som.grid.origin_x, som.grid.origin_z], dtype=np.float64),
                "somgen_version": __version__,
            }
            for key in sorted(som.meta):
                if key not in attrs and som.meta[key] is not None:
                    attrs[key] = som.meta[key]
            if som.variant is not None:
                v = som.variant
                attrs.update(variant_index=np.int64(v.variant_index), seed=np.int64(v.seed), original=v.original)
                f.create_dataset("ops", data=json.dumps(v.ops, sort_keys=True, separators=(",", ":")), dtype=_STR,
                                 track_times=False)
                _dataset(f, "diff", v.diff.astype(np.int8), (min(4 * CHUNK, h), min(4 * CHUNK, w)))
            for key in attrs:
                f.attrs[key] = _attr_value(attrs[key])
    return path


def _bad(path, what: str) -> SomgenError:
    return SomgenError(path, what, "rebuild it with 'somgen build-som' (or 'somgen manipulate' for a variant)")


def _decode(value, key: str = ""):
    if key in JSON_ATTRS and isinstance(value, (str, bytes)):
        try:
            return json.loads(value)
        except ValueError:
            return value
    if isinstance(value, bytes):
        return value.decode("utf-8")
    if isinstance(value, np.ndarray) and value.dtype.kind in "OS":
        return [v.decode("utf-8") if isinstance(v, bytes) else str(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def read_attrs(path: str | os.PathLike) -> dict:
    """The validated attributes of a SOM file, without reading its arrays."""
    with _open(path) as f:
        return _check(f, path)


def _open(path) -> h5py.File:
    p = Path(path)
    if not p.exists():
        raise SomgenError(p, "no such file", "check the path")
    try:
        return h5py.File(p, "r")
    except OSError:
        raise _bad(p, "not a readable HDF5 SOM file (truncated or damaged?)") from None


def _check(f: h5py.File, path) -> dict:
    attrs = {k: _decode(v, k) for k, v in f.attrs.items()}
    if attrs.get("format") != FORMAT:
        raise SomgenError(path, f"not a somgen SOM file (format attribute is {attrs.get('format')!r})",
                          "give a som.h5 or variant_XX.h5 written by somgen")
    version = attrs.get("format_version")
    if version != FORMAT_VERSION:
        raise SomgenError(path, f"SOM format version {version} is not supported (this somgen reads version {FORMAT_VERSION})",
                          "rebuild the file with this somgen or use a matching somgen version")
    missing = [k for k in _CORE_ATTRS if k not in attrs]
    if missing:
        raise _bad(path, f"missing attributes {', '.join(missing)}")
    for name in ("som", "navigable"):
        if name not in f or not isinstance(f[name], h5py.Dataset):
            raise _bad(path, f"missing dataset '{name}'")
    som_ds, nav_ds = f["som"], f["navigable"]
    c = len(attrs["class_names"])
    if som_ds.ndim != 3 or som_ds.dtype != np.uint8 or som_ds.shape[2] != c + 1:
        raise _bad(path, f"dataset 'som' is {som_ds.dtype} {som_ds.shape}, expected uint8 (H, W, {c + 1})")
    if nav_ds.shape != som_ds.shape[:2] or nav_ds.dtype != np.bool_:
        raise _bad(path, f"dataset 'navigable' is {nav_ds.dtype} {nav_ds.shape}, expected bool {som_ds.shape[:2]}")
    if len(attrs["class_actions"]) != c or np.shape(attrs["class_colors"]) != (c, 3):
        raise _bad(path, "class_actions/class_colors do not match class_names")
    if "variant_index" in attrs:
        missing = [k for k in _VARIANT_ATTRS if k not in attrs] + [d for d in ("ops", "diff") if d not in f]
        if missing:
            raise _bad(path, f"variant file lacks {', '.join(missing)}")
        if f["diff"].shape != som_ds.shape[:2] or f["diff"].dtype != np.int8:
            raise _bad(path, f"dataset 'diff' is {f['diff'].dtype} {f['diff'].shape}, expected int8 {som_ds.shape[:2]}")
    attrs["shape"] = tuple(int(v) for v in som_ds.shape)
    return attrs


def read_variant_diff(path: str | os.PathLike) -> tuple[dict, np.ndarray]:
    """The validated attributes and the ``diff`` dataset of a variant file, without its ``som`` data.

    ``diff = B(occ_original) - B(occ_variant)`` (DESIGN.md), so with the original's occupancy it gives the
    variant's binarised occupancy at a fraction of the cost of :func:`read_som` (used by evaluation).
    """
    with _open(path) as f:
        attrs = _check(f, path)
        if "variant_index" not in attrs:
            raise SomgenError(path, "is a SOM, not a manipulated variant", "give a variant_XX.h5 written by 'somgen manipulate'")
        try:
            diff = f["diff"][()]
        except (OSError, ValueError) as exc:
            raise _bad(path, f"cannot read its data ({exc.__class__.__name__}; truncated?)") from None
    return attrs, diff


def grid_from_attrs(attrs: dict) -> MapGrid:
    """The :class:`MapGrid` of a SOM file from its validated attributes (:func:`read_attrs`)."""
    h, w = attrs["shape"][:2]
    origin = np.asarray(attrs["origin_xz"], dtype=np.float64)
    return MapGrid(float(origin[0]), float(origin[1]), float(attrs["resolution"]), (h, w))


def _preset_from_attrs(attrs: dict) -> Preset:
    colors = np.asarray(attrs["class_colors"], dtype=np.int64)
    classes = tuple(ClassSpec(n, a, tuple(int(x) for x in col), n)
                    for n, a, col in zip(attrs["class_names"], attrs["class_actions"], colors))
    return Preset(attrs["preset"], classes)


def read_som(path: str | os.PathLike) -> SOM:
    """Read and validate a SOM or variant file; raises :class:`SomgenError` naming the file if it is not one."""
    with _open(path) as f:
        attrs = _check(f, path)
        try:
            data = f["som"][()]
            navigable = f["navigable"][()]
            variant = None
            if "variant_index" in attrs:
                ops_raw = f["ops"][()]
                ops = json.loads(ops_raw.decode("utf-8") if isinstance(ops_raw, bytes) else ops_raw)
                variant = VariantInfo(int(attrs["variant_index"]), int(attrs["seed"]), str(attrs["original"]),
                                      ops, f["diff"][()])
        except (OSError, ValueError) as exc:
            raise _bad(path, f"cannot read its data ({exc.__class__.__name__}; truncated?)") from None
    grid = grid_from_attrs(attrs)
    skip = set(_CORE_ATTRS) | set(_VARIANT_ATTRS) | {"shape"}
    meta = {k: v for k, v in attrs.items() if k not in skip}
    return SOM(data, navigable, grid, _preset_from_attrs(attrs), meta, variant)
