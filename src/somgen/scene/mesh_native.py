"""The compiled mesh kernels (``mesh_kernel.c``) through ctypes: per-triangle geometry, band selection and
the obstacle rasterisation of the navigable area, each one pass over the triangles (the geometry and the
rasterisation split by ranges of triangles over the cores on large meshes: about 0.6 x the wall time on 2
cores at 4.4 M triangles, a one-off measurement; the same results).

Compiled and cached by :func:`somgen.capture.native.build`; where no C compiler is found :func:`kernel` is
None and the numpy code (the reference, equal to the bit: ``tests/test_mesh_native.py``) runs instead.
On the benchmark floor's 1.1 M triangles these take the floors, the label report and the navigable area
from about 2 CPU seconds to a few tenths (docs/build-som.md).
"""
from __future__ import annotations

import ctypes
import os
from pathlib import Path

import numpy as np

from ..capture import native
from ..capture.threads import default_threads, run, view_chunks

SOURCE = Path(__file__).with_name("mesh_kernel.c")
#: Set to 1 to use the numpy code even where the kernel compiles (tests compare the two).
DISABLE_ENV = "SOMGEN_NO_MESH_KERNEL"
_LIB: list = []  # [] not tried yet, [None] cannot be built here, [CDLL]
#: The fewest triangles a kernel thread takes (below it a call runs on one thread).
FACES_PER_THREAD = 1 << 17


def kernel() -> ctypes.CDLL | None:
    """The loaded kernel, or None where it cannot be compiled (or :data:`DISABLE_ENV` is set)."""
    if os.environ.get(DISABLE_ENV) == "1":
        return None
    return native.load_once(_LIB, _load)


def _load() -> ctypes.CDLL:
    lib = ctypes.CDLL(str(native.build(SOURCE, native.PORTABLE)))
    vp, sz, d, i64 = ctypes.c_void_p, ctypes.c_size_t, ctypes.c_double, ctypes.c_int64
    lib.somgen_face_geometry.argtypes = [vp, vp, sz, vp, vp, vp, vp, vp]
    lib.somgen_band_faces.restype = sz
    lib.somgen_band_faces.argtypes = [vp, vp, vp, sz, d, d, d, d, d, d, vp]
    lib.somgen_obstacle_cells.argtypes = [vp, vp, vp, vp, sz, d, d, d, d, d, d, i64, i64, d, vp]
    lib.somgen_instance_points.argtypes = [vp, vp, vp, vp, sz, d, d, d, d, vp, vp, vp]
    return lib


def _c(a: np.ndarray, dtype: type) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=dtype)


def indexes_ok(vertices: np.ndarray, faces: np.ndarray) -> bool:
    """Whether every face index names a vertex (the kernels do not check; numpy raises IndexError)."""
    return len(faces) == 0 or (int(faces.min()) >= 0 and int(faces.max()) < len(vertices))


def _chunks(n: int) -> list[tuple[int, int]]:
    """Face ranges for the kernels' threads: one per core (:func:`~somgen.capture.threads.default_threads`),
    each of at least :data:`FACES_PER_THREAD` faces. Each range writes its own part of the outputs, so the
    result does not depend on the split."""
    return view_chunks(n, max(1, min(default_threads(), n // FACES_PER_THREAD))) if n else [(0, 0)]


def face_geometry(lib: ctypes.CDLL, vertices: np.ndarray, faces: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(ny, areas, centroids (M, 3), ymin, ymax)`` of the triangles (float64; ny: the unit normals' y)."""
    v, f = _c(vertices, np.float64), _c(faces, np.int64)
    m = len(f)
    centroids = np.empty((m, 3))
    ny, areas, ymin, ymax = np.empty(m), np.empty(m), np.empty(m), np.empty(m)

    def part(a: int, b: int) -> None:
        lib.somgen_face_geometry(v.ctypes.data, f[a:].ctypes.data, b - a, ny[a:].ctypes.data, areas[a:].ctypes.data,
                                 centroids[a:].ctypes.data, ymin[a:].ctypes.data, ymax[a:].ctypes.data)

    run(_chunks(m), part)
    return ny, areas, centroids, ymin, ymax


def band_faces(lib: ctypes.CDLL, ymin: np.ndarray, ymax: np.ndarray, centroids: np.ndarray, lo: float, hi: float,
               box: tuple[float, float, float, float]) -> np.ndarray:
    """Ascending ids of the faces overlapping ``(lo, hi)`` in y with their centroid over ``box`` = (xmin, zmin, xmax, zmax)
    (one thread: split over two, it was no faster in a one-off measurement at 4.4 M triangles)."""
    out = np.empty(len(ymin), dtype=np.int64)
    k = lib.somgen_band_faces(_c(ymin, np.float64).ctypes.data, _c(ymax, np.float64).ctypes.data,
                              _c(centroids, np.float64).ctypes.data, len(ymin), lo, hi, *box, out.ctypes.data)
    return out[:k]


def obstacle_cells(lib: ctypes.CDLL, vertices: np.ndarray, faces: np.ndarray, ymin: np.ndarray, ymax: np.ndarray,
                   origin: tuple[float, float], resolution: float, shape: tuple[int, int], lo: float, hi: float,
                   height_tol: float, touch_tol: float) -> np.ndarray:
    """``(H, W)`` bool: :func:`somgen.scene.navigable.obstacle_cells` in one pass (a pass per thread over its
    share of the triangles, each into its own raster; the rasters are or-ed)."""
    v, f = _c(vertices, np.float64), _c(faces, np.int64)
    y0, y1 = _c(ymin, np.float64), _c(ymax, np.float64)

    def part(a: int, b: int) -> np.ndarray:
        out = np.zeros(shape, dtype=np.uint8)
        lib.somgen_obstacle_cells(v.ctypes.data, f[a:].ctypes.data, y0[a:].ctypes.data, y1[a:].ctypes.data, b - a,
                                  lo, hi, height_tol, origin[0], origin[1], resolution, shape[0], shape[1], touch_tol,
                                  out.ctypes.data)
        return out

    rasters = run(_chunks(len(f)), part)
    for other in rasters[1:]:
        np.bitwise_or(rasters[0], other, out=rasters[0])
    return rasters[0].view(bool)


def instance_points(lib: ctypes.CDLL, vertices: np.ndarray, faces: np.ndarray, sel: np.ndarray, starts: np.ndarray,
                    origin: tuple[float, float], resolution: float, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """Each group's distinct corner vertices as fixed-point cell coordinates: ``(points (K, 2) int32,
    bounds (groups + 1,))``, group g's points being ``points[bounds[g]:bounds[g + 1]]``.

    ``sel``: face ids sorted by group, group g starting at ``starts[g]``; a point is
    ``rint(((world - origin) / resolution - 0.5) * scale)`` in (column, row) order, as
    :func:`somgen.som.instances.instance_layer` computes it.
    """
    v, f = _c(vertices, np.float64), _c(faces, np.int64)
    sel, edges = _c(sel, np.int64), _c(np.append(starts, len(sel)), np.int64)
    stamp = np.full(len(v), -1, dtype=np.int64)
    out = np.empty((3 * len(sel), 2), dtype=np.int32)
    bounds = np.empty(len(edges), dtype=np.int64)
    lib.somgen_instance_points(v.ctypes.data, f.ctypes.data, sel.ctypes.data, edges.ctypes.data, len(edges) - 1,
                               origin[0], origin[1], resolution, scale, stamp.ctypes.data, out.ctypes.data,
                               bounds.ctypes.data)
    return out[: bounds[-1]], bounds
