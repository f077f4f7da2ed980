"""Embree 4 packets (``rtcIntersect8``) through a small C kernel,
``embree_packet.c`` beside this file, on a device capped at AVX2 (the same hits on every x86-64 CPU);
:class:`NativePacketCaster` (``embree-native``, opt-in) lets Embree use the CPU's widest vectors.

The kernel links against the Embree library inside the ``embreex`` wheel (so nothing but PyPI packages
and the system C compiler are needed). It is compiled once per machine into somgen's cache folder
by :func:`somgen.capture.native.build` (named by a hash of its source, its compiler flags and the
library), and loaded with ctypes, which releases the GIL during each call: :attr:`threads` Python threads
each cast a contiguous share of the rays. Embree's own threads (TBB) build the BVH.

Packets hold 8 rays on every machine (:data:`PACKET_WIDTH`: the maps must not depend on the CPU's vector
width; 16-ray packets under the AVX2 cap cost 1.3 x more on an AVX2 CPU and 2.7 x on an AVX-512 one, whose
Embree splits them, docs/build-som.md), and :meth:`PacketCaster.cast_views` makes the camera rays inside
C from each view's origin and a block's shared directions, so no ``(N, 6)`` ray array is filled. Packets
are traced with Embree's coherent traversal (``RTC_RAY_QUERY_FLAG_COHERENT``), 1.6-2 x faster on camera rays
than the incoherent one; the two pick different triangles only for rays that meet an edge two
triangles share (a few cells of a SOM, tested in ``tests/test_capture_engines.py``).
"""
from __future__ import annotations

import ctypes
import importlib
from pathlib import Path

import numpy as np

from .. import native
from ..threads import default_threads, run, view_chunks
from . import Caster

SOURCE = Path(__file__).with_name("embree_packet.c")
#: Rays per share below which a cast is not split over threads.
MIN_RAYS_PER_THREAD = 1 << 14
#: Embree's build quality of the BVH: 1 (medium). 2 (high) casts within noise of it for 3 x the build time.
QUALITY = 1
_LIBS: dict[tuple[int, bool], ctypes.CDLL] = {}  # (packet width, native ISA) -> its kernel, once loaded


#: Rays per packet, on every machine: Embree's traversal breaks ties between coincident surfaces differently
#: for 8- and 16-ray packets (16-ray packets on an AVX2 CPU are split into halves traced incoherently), so a
#: width chosen by the CPU would make the same scene's SOM differ by a few cells between machines. 8 is the
#: faster one under the AVX2 cap (16: 1.3 x slower on an AVX2 CPU, 2.7 x on the Zen 5 one of docs/build-som.md);
#: the other width is kept for the benchmarks and tests.
PACKET_WIDTH = 8


def packet_width() -> int:
    """Rays per packet of the default kernel: :data:`PACKET_WIDTH`, whatever the CPU's vectors."""
    return PACKET_WIDTH


def native_width() -> int:
    """Rays per packet of ``embree-native``: 16 where the CPU has AVX-512 (Embree traces them in one go), else 8
    (16-ray packets without AVX-512 are split into halves: 1.3 x slower on an AVX2 CPU)."""
    return 16 if vector_level() == "avx512" else 8


def vector_level() -> str:
    """The widest vectors this CPU gives Embree: ``avx512``, ``avx2`` or ``sse``."""
    cpu = _cpu_features()
    if cpu.get("AVX512F") and cpu.get("AVX512BW") and cpu.get("AVX512VL"):
        return "avx512"
    return "avx2" if cpu.get("AVX2") else "sse"


def _cpu_features() -> dict[str, bool]:
    """numpy's table of this CPU's features (``numpy._core`` in numpy 2, ``numpy.core`` before)."""
    for name in ("numpy._core._multiarray_umath", "numpy.core._multiarray_umath"):
        try:
            return dict(importlib.import_module(name).__cpu_features__)
        except (ImportError, AttributeError):
            continue
    return {}


def flags(width: int | None = None, native_isa: bool = False) -> tuple[str, ...]:
    """The kernel's compiler flags (portable optimisation, the packet width and whether Embree's ISA is left
    uncapped; part of the cache key)."""
    return (*native.PORTABLE, f"-DPACKET={width or packet_width()}", *(("-DSOMGEN_NATIVE_ISA",) if native_isa else ()))


def embree_library() -> Path:
    """The Embree 4 shared library that the embreex wheel ships."""
    import embreex

    libs = sorted((Path(embreex.__file__).parent.parent / "embreex.libs").glob("libembree4*.so*"))
    if not libs:
        raise OSError("the embreex wheel ships no libembree4 here")
    return libs[0]


def build_kernel(width: int | None = None, native_isa: bool = False) -> Path:
    """Path of the compiled kernel, compiling it first when it is not cached (OSError when it cannot)."""
    lib = embree_library()
    return native.build(SOURCE, flags(width, native_isa),
                        (f"-L{lib.parent}", f"-l:{lib.name}", f"-Wl,-rpath,{lib.parent}"))


def _load(path: Path) -> ctypes.CDLL:
    lib = ctypes.CDLL(str(path))
    vp, sz, i = ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int
    lib.somgen_device.restype = vp
    lib.somgen_error.argtypes = [vp]
    lib.somgen_scene.restype = vp
    lib.somgen_scene.argtypes = [vp, vp, sz, vp, sz, i, i]
    lib.somgen_cast.argtypes = [vp, vp, vp, sz, vp, vp, i]
    lib.somgen_cast_views.argtypes = [vp, sz, sz, sz, sz, vp, vp, vp, vp, vp, i]
    lib.somgen_release.argtypes = [vp, vp]
    return lib


def kernel(width: int | None = None, native_isa: bool = False) -> ctypes.CDLL:
    """The loaded kernel (packets of ``width`` rays, default :func:`packet_width`; another width is for the
    benchmarks and tests; ``native_isa``: Embree's ISA uncapped) with its argument types."""
    key = (width or packet_width(), bool(native_isa))
    if key not in _LIBS:
        _LIBS[key] = _load(build_kernel(*key))
    return _LIBS[key]


class PacketCaster(Caster):
    name = "embree-packet"
    far_limits = True
    makes_rays = True
    #: Packets traced with Embree's coherent traversal unless built with ``coherent=False``.
    coherent = True
    #: Whether Embree picks its own ISA (``embree-native``) instead of AVX2 at most.
    native_isa = False

    @classmethod
    def default_width(cls) -> int:
        """Rays per packet when none is given."""
        return packet_width()

    @classmethod
    def usable(cls) -> bool:
        try:
            kernel(cls.default_width(), cls.native_isa)
            return True
        except OSError:
            return False

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, threads: int | None = None,
                 width: int | None = None, quality: int = QUALITY, coherent: bool | None = None) -> None:
        """``coherent``: Embree's coherent packet traversal (default :attr:`coherent`); False for its
        incoherent one, kept to measure the two against each other (they differ only where a ray meets an
        edge two triangles share)."""
        self._lib = kernel(width or self.default_width(), self.native_isa)
        self._threads = threads
        self._coherent = int(bool(self.coherent if coherent is None else coherent))
        # a mesh's float64 / int64 arrays are converted by the kernel as it fills Embree's buffers (no copy)
        v, f = np.asarray(vertices), np.asarray(faces)
        wide = v.dtype == np.float64 and f.dtype == np.int64 and v.flags.c_contiguous and f.flags.c_contiguous
        if not wide:
            v, f = np.ascontiguousarray(v, dtype=np.float32), np.ascontiguousarray(f, dtype=np.uint32)
        self._device = self._lib.somgen_device()
        self._scene = self._lib.somgen_scene(self._device, v.ctypes.data, len(v), f.ctypes.data, len(f), int(quality),
                                             int(wide))
        if not self._scene or self._lib.somgen_error(self._device):
            raise OSError(f"Embree could not build the scene (error {self._lib.somgen_error(self._device)})")

    def __del__(self) -> None:
        lib = getattr(self, "_lib", None)
        if lib is not None:
            lib.somgen_release(getattr(self, "_device", None), getattr(self, "_scene", None))

    def _parts(self, threads: int | None, n: int) -> int:
        """Threads for a cast of ``n`` rays: ``threads``, else as built, else :func:`default_threads` at the
        time of the cast; fewer where there are few rays."""
        chosen = threads if threads is not None else self._threads
        return max(1, min(int(chosen if chosen is not None else default_threads()), n // MIN_RAYS_PER_THREAD))

    def cast(self, rays: np.ndarray, tfar: np.ndarray | None = None,
             threads: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        rays = np.ascontiguousarray(rays, dtype=np.float32)
        n = len(rays)
        far = None if tfar is None else np.ascontiguousarray(tfar, dtype=np.float32)
        t = np.empty(n, dtype=np.float32)
        prim = np.empty(n, dtype=np.uint32)
        if n == 0:
            return t, prim

        def part(a: int, b: int) -> None:
            self._lib.somgen_cast(self._scene, rays[a:b].ctypes.data, None if far is None else far[a:b].ctypes.data,
                                  b - a, t[a:b].ctypes.data, prim[a:b].ctypes.data, self._coherent)

        parts = self._parts(threads, n)
        edges = [(n * i // parts) // 16 * 16 for i in range(parts)] + [n]
        run([(a, b) for a, b in zip(edges[:-1], edges[1:]) if b > a], part)
        return t, prim

    def cast_views(self, origins: np.ndarray, directions: np.ndarray, pixels: int,
                   tfar: np.ndarray | None = None, threads: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The rays made in C: no ray array is read (see :meth:`Caster.cast_views`)."""
        org = np.ascontiguousarray(origins, dtype=np.float32).reshape(-1, 3)
        dirs = np.ascontiguousarray(directions, dtype=np.float32)
        period, v = dirs.shape[1], len(org)
        if period % pixels:
            raise ValueError(f"{period} directions are not whole views of {pixels} pixels")
        n = v * pixels
        far = None if tfar is None else np.ascontiguousarray(tfar, dtype=np.float32)
        t = np.empty(n, dtype=np.float32)
        prim = np.empty(n, dtype=np.uint32)
        if n == 0:
            return t, prim

        def part(v0: int, v1: int) -> None:
            a = v0 * pixels
            self._lib.somgen_cast_views(self._scene, v1 - v0, pixels, period, a, org[v0:].ctypes.data,
                                        dirs.ctypes.data, None if far is None else far[a:].ctypes.data,
                                        t[a:].ctypes.data, prim[a:].ctypes.data, self._coherent)

        run(view_chunks(v, self._parts(threads, n)), part)
        return t, prim


class NativePacketCaster(PacketCaster):
    """``embree-native``, opt-in: Embree at the CPU's widest ISA, 16-ray packets on AVX-512 (on a Zen 5 CPU
    29 M rays per core-second against 21-22 for the default, docs/build-som.md). Its hits, and so its maps,
    differ from other CPUs' at ties between triangles (a few rays in 10^4): ``auto`` never picks it."""

    name = "embree-native"
    native_isa = True

    @classmethod
    def default_width(cls) -> int:
        return native_width()

    @classmethod
    def identity(cls) -> str:
        """The name and the vector level Embree takes here (``embree-native/avx512``): its hits depend on it."""
        return f"{cls.name}/{vector_level()}"
