"""SOM files (HDF5): validated reading and atomic, byte-reproducible writing.

Layout (docs/format.md): dataset ``som`` ``(H, W, C + 1)`` uint8, dataset ``navigable`` ``(H, W)`` bool,
the attributes of DESIGN.md, and for variants a JSON dataset ``ops`` and an int8 dataset ``diff``.
"""
from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path
from typing import Iterator, cast

import h5py
import numpy as np

from ..atomic import write_bytes_atomic
from ..errors import SomgenError
from ..grid import MapGrid
from ..presets import ClassSpec, Preset
from ..untrusted import check_hdf5, regular_file
from ..validate import check_bytes, number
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
_MEM_TODO = "give a SOM of a sensible size, or raise `max_memory` if it is genuine"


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
    of a 2001 x 2001 map is compressed in a fraction of the time. The file stays a function of the data
    (the dataset is closed here, :func:`_close`).
    """
    ds = f.create_dataset(name, shape=data.shape, dtype=data.dtype, chunks=chunks, compression="gzip",
                          compression_opts=4, shuffle=False, track_times=False, fillvalue=0)
    window = nonzero_window(data)
    if window is not None:
        ds[window] = data[window]
    _close(ds)


def _close(ds: h5py.Dataset) -> None:
    """Close ``ds`` now, whoever still holds its handle: HDF5 places a dataset's chunks and metadata in the file
    when it is closed, and a handle can outlive its last use (a sampling profiler such as Dask's worker profiler
    holds the frames it samples, with their locals), which gave the same data other bytes (docs/dataset.md)."""
    ds.id.close()


@contextlib.contextmanager
def _written_from_memory(path: Path) -> Iterator[list[bytes]]:
    """Collects the image of an HDF5 file built in memory (the same bytes as on disk) and writes it atomically."""
    images: list[bytes] = []
    yield images
    write_bytes_atomic(path, images[-1])


def write_som(path: str | os.PathLike, som: SOM) -> Path:
    """Write ``som`` to ``path`` atomically (temporary file + rename); returns the path.

    The content is a function of the data alone: no timestamps, attributes in a fixed order,
    so the same SOM written twice gives identical bytes.
    """
    from .. import __version__

    path = Path(path)
    h, w, c1 = som.data.shape
    with _written_from_memory(path) as images:  # a full disk then fails in a plain Python write, never in HDF5
        with h5py.File(path.name, "w", driver="core", backing_store=False, libver=("earliest", "v110"),
                       track_order=False) as f:
            _dataset(f, "som", som.data, (min(CHUNK, h), min(CHUNK, w), c1))
            _dataset(f, "navigable", som.navigable.astype(bool), (min(4 * CHUNK, h), min(4 * CHUNK, w)))
            if som.instances is not None:
                _dataset(f, "instances", som.instances.astype(np.uint32), (min(4 * CHUNK, h), min(4 * CHUNK, w)))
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
                _close(f.create_dataset("ops", data=json.dumps(v.ops, sort_keys=True, separators=(",", ":")),
                                        dtype=_STR, track_times=False))
                _dataset(f, "diff", v.diff.astype(np.int8), (min(4 * CHUNK, h), min(4 * CHUNK, w)))
            for key in attrs:
                f.attrs[key] = _attr_value(attrs[key])
            f.flush()
            images.append(f.id.get_file_image())
    return path


_TODO = "rebuild it with 'somgen build-som' (or 'somgen manipulate' for a variant)"
MAX_CELLS = 100_000  # a side of a map: 5 km at 5 cm


def _bad(path, what: str) -> SomgenError:
    return SomgenError(path, what, _TODO)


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


@contextlib.contextmanager
def _open(path) -> Iterator[h5py.File]:
    """The open file, refused unless regular and self-contained; HDF5 failures inside become SomgenErrors."""
    p = regular_file(path, "file", "check the path")
    try:
        f = h5py.File(p, "r")
    except (OSError, ValueError):
        raise _bad(p, "not a readable HDF5 SOM file (truncated or damaged?)") from None
    with f:
        check_hdf5(f, p)
        try:
            yield f
        except (OSError, KeyError, RuntimeError, TypeError) as exc:
            raise _bad(p, f"damaged HDF5 content ({exc.__class__.__name__}: {str(exc)[:120]})") from None


def _check_grid_attrs(attrs: dict, path) -> None:
    """Resolution, origin and class fields of the attributes: types, lengths, finite, in range."""
    number(attrs["resolution"] if not isinstance(attrs["resolution"], str) else None, "attribute resolution",
           0.0, 10.0, lo_open=True, path=path, todo=_TODO)
    origin = attrs["origin_xz"]
    if not isinstance(origin, np.ndarray) or origin.shape != (2,) or origin.dtype.kind not in "fiu":
        raise _bad(path, f"attribute origin_xz is {origin!r}, expected two numbers")
    for v in origin:
        number(v, "attribute origin_xz", -1e7, 1e7, path=path, todo=_TODO)
    for key in ("class_names", "class_actions"):
        value = attrs[key]
        if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
            raise _bad(path, f"attribute {key} is {str(value)[:60]!r}, expected a list of names")
    colors = attrs["class_colors"]
    if (not isinstance(colors, np.ndarray) or colors.dtype.kind not in "iu" or colors.ndim != 2
            or (colors.size and (colors.min() < 0 or colors.max() > 255))):
        raise _bad(path, f"attribute class_colors is {str(colors)[:60]!r}, expected (classes, 3) integers in [0, 255]")
    if not isinstance(attrs["preset"], str):
        raise _bad(path, "attribute preset is not a name")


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
    _check_grid_attrs(attrs, path)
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
    if min(attrs["shape"][:2]) < 1 or max(attrs["shape"][:2]) > MAX_CELLS:
        raise _bad(path, f"dataset 'som' is {attrs['shape'][0]} x {attrs['shape'][1]} cells, expected 1 to {MAX_CELLS} a side")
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
        check_bytes(f["diff"].size, f"dataset 'diff' {attrs['shape'][:2]}", path, _MEM_TODO)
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
    classes = tuple(ClassSpec(n, a, cast("tuple[int, int, int]", tuple(int(x) for x in col)), n)  # (C, 3) colours
                    for n, a, col in zip(attrs["class_names"], attrs["class_actions"], colors))
    return Preset(attrs["preset"], classes)


def read_som(path: str | os.PathLike) -> SOM:
    """Read and validate a SOM or variant file; raises :class:`SomgenError` naming the file if it is not one."""
    with _open(path) as f:
        attrs = _check(f, path)
        check_bytes(f["som"].size * 2.2, f"dataset 'som' {attrs['shape']}", path, _MEM_TODO)
        try:
            data = f["som"][()]
            navigable = f["navigable"][()]
            variant = None
            if "variant_index" in attrs:
                ops_raw = f["ops"][()]
                ops = json.loads(ops_raw.decode("utf-8") if isinstance(ops_raw, bytes) else ops_raw)
                if not isinstance(ops, list):
                    raise ValueError("ops is not a list")
                variant = VariantInfo(int(attrs["variant_index"]), int(attrs["seed"]), str(attrs["original"]),
                                      ops, f["diff"][()])
            instances = None
            if "instances" in f:
                ds = f["instances"]
                if not isinstance(ds, h5py.Dataset) or ds.shape != data.shape[:2] or ds.dtype.kind != "u":
                    raise _bad(path, f"dataset 'instances' is not unsigned {data.shape[:2]}")
                instances = ds[()]
        except (OSError, ValueError, TypeError, KeyError) as exc:
            raise _bad(path, f"cannot read its data ({exc.__class__.__name__}; truncated?)") from None
    grid = grid_from_attrs(attrs)
    skip = set(_CORE_ATTRS) | set(_VARIANT_ATTRS) | {"shape"}
    meta = {k: v for k, v in attrs.items() if k not in skip}
    bad_json = next((k for k in JSON_ATTRS if isinstance(meta.get(k), str)), None)
    if bad_json is not None:   # _decode leaves text that is not JSON as it is; a reader of the map refuses it
        raise _bad(path, f"attribute {bad_json} is not JSON")
    try:
        preset = _preset_from_attrs(attrs)
    except (ValueError, TypeError) as exc:
        raise _bad(path, f"class attributes do not form a preset ({exc})") from None
    return SOM(data, navigable, grid, preset, meta, variant, instances)
