"""Embree 4 packets (``rtcIntersect16``) through a small C kernel, ``embree_packet.c`` beside this file.

The kernel links against the Embree library inside the ``embreex`` wheel (so nothing but PyPI packages
and the system C compiler are needed). It is compiled once per machine into somgen's cache folder
by :func:`somgen.capture.native.build` (named by a hash of its source, its compiler flags and the
library), and loaded with ctypes, which releases the GIL during each call: :attr:`threads` Python threads
each cast a contiguous share of the rays. Embree's own threads (TBB) build the BVH.
"""
from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np

from .. import native
from ..threads import default_threads, pool
from . import Caster

SOURCE = Path(__file__).with_name("embree_packet.c")
FLAGS = native.PORTABLE
#: Rays per share below which a cast is not split over threads.
MIN_RAYS_PER_THREAD = 1 << 14
_LIB: ctypes.CDLL | None = None


def embree_library() -> Path:
    """The Embree 4 shared library that the embreex wheel ships."""
    import embreex

    libs = sorted((Path(embreex.__file__).parent.parent / "embreex.libs").glob("libembree4*.so*"))
    if not libs:
        raise OSError("the embreex wheel ships no libembree4 here")
    return libs[0]


def build_kernel() -> Path:
    """Path of the compiled kernel, compiling it first when it is not cached (OSError when it cannot)."""
    lib = embree_library()
    return native.build(SOURCE, FLAGS, (f"-L{lib.parent}", f"-l:{lib.name}", f"-Wl,-rpath,{lib.parent}"))


def kernel() -> ctypes.CDLL:
    """The loaded kernel with its argument types declared."""
    global _LIB
    if _LIB is None:
        lib = ctypes.CDLL(str(build_kernel()))
        vp, sz = ctypes.c_void_p, ctypes.c_size_t
        lib.somgen_device.restype = vp
        lib.somgen_error.argtypes = [vp]
        lib.somgen_scene.restype = vp
        lib.somgen_scene.argtypes = [vp, vp, sz, vp, sz, ctypes.c_int]
        lib.somgen_cast.argtypes = [vp, vp, vp, sz, vp, vp, ctypes.c_int]
        lib.somgen_release.argtypes = [vp, vp]
        _LIB = lib
    return _LIB


class PacketCaster(Caster):
    name = "embree-packet"
    far_limits = True

    @staticmethod
    def usable() -> bool:
        try:
            kernel()
            return True
        except OSError:
            return False

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, threads: int | None = None) -> None:
        self._lib = kernel()
        self._threads = threads
        v = np.ascontiguousarray(vertices, dtype=np.float32)
        f = np.ascontiguousarray(faces, dtype=np.uint32)
        self._device = self._lib.somgen_device()
        self._scene = self._lib.somgen_scene(self._device, v.ctypes.data, len(v), f.ctypes.data, len(f), 1)
        if not self._scene or self._lib.somgen_error(self._device):
            raise OSError(f"Embree could not build the scene (error {self._lib.somgen_error(self._device)})")

    @property
    def threads(self) -> int:
        """Threads per cast: as built, else :func:`default_threads` at the time of the cast."""
        return max(1, int(self._threads if self._threads is not None else default_threads()))

    def __del__(self) -> None:
        lib = getattr(self, "_lib", None)
        if lib is not None:
            lib.somgen_release(getattr(self, "_device", None), getattr(self, "_scene", None))

    def cast(self, rays: np.ndarray, tfar: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        rays = np.ascontiguousarray(rays, dtype=np.float32)
        n = len(rays)
        far = None if tfar is None else np.ascontiguousarray(tfar, dtype=np.float32)
        t = np.empty(n, dtype=np.float32)
        prim = np.empty(n, dtype=np.uint32)

        def part(a: int, b: int) -> None:
            self._lib.somgen_cast(self._scene, rays[a:b].ctypes.data, None if far is None else far[a:b].ctypes.data,
                                  b - a, t[a:b].ctypes.data, prim[a:b].ctypes.data, 1)

        parts = max(1, min(self.threads, n // MIN_RAYS_PER_THREAD))
        edges = [(n * i // parts) // 16 * 16 for i in range(parts)] + [n]
        jobs = [(a, b) for a, b in zip(edges[:-1], edges[1:]) if b > a]
        if len(jobs) == 1:
            part(*jobs[0])
        else:
            list(pool(len(jobs)).map(lambda j: part(*j), jobs))
        return t, prim
