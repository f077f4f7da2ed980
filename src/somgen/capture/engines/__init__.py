"""Ray engines behind one :class:`Caster` interface: first hit (ray parameter, triangle) of many rays.

Engines, fastest first (``auto`` takes the first that works here; docs/build-som.md has the measurements):

- ``embree-packet``: Embree 4 (the library the ``embreex`` wheel ships) traced 8 coherent rays at a time
  by a small C kernel (:mod:`.packet`), compiled once with the system C compiler and cached, Embree's ISA
  capped at AVX2 so that hits do not depend on the CPU; threads share the rays (the call releases the GIL).
- ``embree-native`` (opt-in, never ``auto``): the same kernel with Embree's widest ISA and 16-ray packets on
  AVX-512 CPUs: faster there, but its maps differ from other CPUs' at ties between triangles.
- ``embree``: the same Embree through ``embreex``'s own one-ray-at-a-time loop (no compiler needed).
- ``open3d``: open3d's ``RaycastingScene`` (the original engine, kept as the fallback; no far limits).
- ``warp``: NVIDIA Warp's BVH on a CUDA GPU (:mod:`.gpu`), taken by ``auto`` only when one is present.

Every engine returns the same thing for the same rays up to the last bits of the hit parameter: float32
``t`` (inf on a miss) and uint32 triangle ids (``2^32 - 1`` on a miss). An engine with
:attr:`Caster.far_limits` honours a per-ray ``tfar``: a hit beyond it is a miss, which is how the
captures stop paying for geometry past the point where a ray leaves the height band.
"""
from __future__ import annotations

import numpy as np

from ... import defaults as D
from ...errors import SomgenError

#: Triangle id of a miss.
NO_HIT = np.uint32(0xFFFFFFFF)
#: Engine names, in the order ``auto`` tries them.
ENGINES = D.RAY_ENGINES
#: Engines only taken when named: their maps depend on the CPU.
OPT_IN = D.OPT_IN_ENGINES


class Caster:
    """First hits of rays against one triangle mesh, built once (the BVH) and cast many times."""

    name = "?"
    #: Whether :meth:`cast` honours ``tfar``.
    far_limits = False

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, threads: int | None = None) -> None:
        raise NotImplementedError

    @classmethod
    def identity(cls) -> str:
        """What decides this engine's hits, for output fingerprints: its name (an engine whose hits depend on
        the CPU adds what of the CPU they depend on)."""
        return cls.name

    def cast(self, rays: np.ndarray, tfar: np.ndarray | None = None,
             threads: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(t, triangle)`` of ``(N, 6)`` float32 rays ``[origin, direction]``; ``tfar`` ``(N,)`` bounds t.
        ``threads``: this call's threads, for an engine that splits rays over threads (else as built); one
        BVH then serves callers that want different thread counts. The hits do not depend on it."""
        raise NotImplementedError

    #: Whether the engine implements :meth:`cast_views` (makes a batch's camera rays itself); the others
    #: are given the filled ray array of a :class:`~somgen.capture.camera.ViewBlock` (``SceneCaster.cast_batch``).
    makes_rays = False

    def cast_views(self, origins: np.ndarray, directions: np.ndarray, pixels: int,
                   tfar: np.ndarray | None = None, threads: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`cast` of the camera rays of ``V = len(origins)`` views of ``pixels`` rays each: view v's ray
        r starts at ``origins[v]`` along ``directions[:, (v * pixels + r) % period]`` (``directions``
        ``(3, period)``, e.g. a :class:`~somgen.capture.camera.ViewBlock`'s cycle of headings).

        Only an engine with :attr:`makes_rays` has it (no ray array is read or written)."""
        raise NotImplementedError(f"the {self.name} engine does not make rays; cast a ViewBlock's filled rays")


def engine_class(name: str) -> type[Caster]:
    """The class of engine ``name`` (ImportError/OSError when it cannot run here)."""
    if name == "open3d":
        from .o3d import Open3DCaster
        return Open3DCaster
    if name == "embree":
        from .embree import EmbreeCaster
        return EmbreeCaster
    if name == "embree-packet":
        from .packet import PacketCaster
        return PacketCaster
    if name == "embree-native":
        from .packet import NativePacketCaster
        return NativePacketCaster
    if name == "warp":
        from .gpu import WarpCaster
        return WarpCaster
    raise SomgenError(None, f"unknown ray engine {name!r}", f"give one of auto, {', '.join(ENGINES + OPT_IN)}")


def cuda_driver() -> bool:
    """Whether a CUDA driver library loads here (checked before importing Warp, which warns without one)."""
    import ctypes

    try:
        ctypes.CDLL("libcuda.so.1")
        return True
    except OSError:
        return False


def available(name: str) -> bool:
    """Whether engine ``name`` can run on this machine (``warp``: only with a CUDA GPU)."""
    if name == "warp" and not cuda_driver():
        return False
    try:
        cls = engine_class(name)
    except (ImportError, OSError, RuntimeError):
        return False
    return bool(getattr(cls, "usable", lambda: True)())


def resolve(engine: str = "auto") -> str:
    """The engine ``auto`` stands for here (the first of :data:`ENGINES` available), or ``engine`` itself."""
    if engine != "auto":
        try:
            cls = engine_class(engine)  # unknown names fail here
            usable = engine == "warp" or getattr(cls, "usable", lambda: True)()  # warp runs on its CPU device too
        except (ImportError, OSError, RuntimeError) as exc:
            usable, why = False, f"{exc.__class__.__name__}: {exc}"
        else:
            why = "it cannot be built here"
        if not usable:
            raise SomgenError(None, f"the ray engine {engine!r} cannot run here ({why})",
                              "give engine='auto' (warp needs the somgen[gpu] extra, embree-packet and embree-native a C compiler)",
                              ("engine",))
        return engine
    for name in ENGINES:
        if available(name):
            return name
    raise SomgenError(None, "no ray engine can run here", "install open3d or embreex")


def engine_identity(name: str) -> str:
    """:meth:`Caster.identity` of engine ``name`` (one :func:`resolve` accepted): e.g. ``embree-native/avx512``."""
    return engine_class(name).identity()


def make_caster(vertices: np.ndarray, faces: np.ndarray, engine: str = "auto", threads: int | None = None) -> Caster:
    """Engine ``engine`` (``auto``: the fastest available) built on the mesh's triangles."""
    return engine_class(resolve(engine))(vertices, faces, threads)
