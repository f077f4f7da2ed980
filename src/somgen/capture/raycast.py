"""Depth + semantic views by ray casting a :class:`LabelledMesh` with one of the :mod:`.engines`.

A view's depth is the ray parameter of the first hit along rays whose component along the optical axis
is 1 (:mod:`somgen.capture.camera`), i.e. z-depth as Habitat's depth sensor reports it; its semantic value
is the class of the triangle hit. Many views go through one engine call (spread over the cores);
:func:`views_per_batch` bounds the rays per call so memory stays bounded on any floor.
"""
from __future__ import annotations

from typing import Iterator

import numpy as np

from ..scene.mesh import LabelledMesh
from .camera import PinholeCamera, RayBatch, view_rays
from .engines import Caster

#: Class value of pixels whose ray hits nothing.
MISS = -1
#: Default bound on rays per ``cast_rays`` call (2^20 rays: ~25 MB of rays plus outputs).
MAX_RAYS_PER_CALL = 1 << 20


class SceneCaster:
    """A mesh ready for ray casting by ``engine`` (``auto``: the fastest here), with a lookup from hit
    triangle to class. ``threads`` bounds the threads of each of its casts (default: the cores at the time
    of the cast); the engine, and so the BVH, is the mesh's one (:func:`somgen.scene.navigable.mesh_caster`),
    shared with every other caster of the same engine on the same mesh."""

    def __init__(self, mesh: LabelledMesh, engine: str = "auto", threads: int | None = None) -> None:
        from ..scene.navigable import mesh_caster

        # the BVH that floors and the navigable area already built, where they used this engine; this
        # caster's threads go with each cast (the engine is shared)
        self.engine: Caster = mesh_caster(mesh, engine)
        self.threads = threads
        # One extra slot, read for a miss (any id >= the number of faces).
        # The narrowest integer type that holds every class: a small lookup table stays in cache.
        dtype = np.int8 if len(mesh.preset) <= 127 else np.int16 if len(mesh.preset) <= 32767 else np.int32
        self.face_class = np.append(mesh.face_class.astype(dtype), dtype(MISS))
        self.num_faces = len(mesh.faces)

    @property
    def far_limits(self) -> bool:
        """Whether :meth:`cast` honours per-ray far limits."""
        return self.engine.far_limits

    def cast(self, rays: np.ndarray, tfar: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(depth, face)`` per ray: float32 ray parameter (inf on a miss) and uint32 hit triangle.

        A miss has triangle id ``2^32 - 1``; :attr:`face_class` maps it to :data:`MISS`. With ``tfar``
        (and an engine with :attr:`far_limits`), hits beyond ``tfar`` are misses.
        """
        return self.engine.cast(rays, tfar if self.far_limits else None, self.threads)

    @property
    def makes_rays(self) -> bool:
        """Whether the engine makes a block's camera rays itself (:meth:`cast_batch` needs no ray array)."""
        return self.engine.makes_rays

    def cast_batch(self, batch: RayBatch, tfar: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`cast` of a batch of views: from its block's origins and directions where the engine makes
        rays (the batch may then come from ``ViewBlock.batch(..., fill=False)``), else from ``batch.rays``."""
        far = tfar if self.far_limits else None
        if batch.block is not None and self.makes_rays:
            return self.engine.cast_views(batch.origins, batch.block.cycle, batch.pixels_per_view, far, self.threads)
        return self.engine.cast(batch.rays, far, self.threads)

    def cast_views(self, origins: np.ndarray, directions: np.ndarray, pixels: int,
                   tfar: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The engine's :meth:`~somgen.capture.engines.Caster.cast_views` (only where it :attr:`makes_rays`)."""
        return self.engine.cast_views(origins, directions, pixels, tfar if self.far_limits else None, self.threads)

    def classes(self, faces: np.ndarray) -> np.ndarray:
        """Class of each hit triangle id (:data:`MISS` for a miss)."""
        return self.face_class[np.minimum(faces, self.num_faces)]

    def render(self, camera: PinholeCamera, position, heading_deg: float) -> tuple[np.ndarray, np.ndarray]:
        """One view as images: ``(H, W)`` z-depth (inf where nothing is hit) and ``(H, W)`` class."""
        rays = view_rays(camera, np.asarray(position, dtype=np.float64)[None], np.array([heading_deg]))
        depth, faces = self.cast(rays)
        return camera.image(depth), camera.image(self.classes(faces))


def views_per_batch(pixels_per_view: int, num_headings: int, max_rays: int = MAX_RAYS_PER_CALL) -> int:
    """Views per ``cast_rays`` call: whole fans of headings, at most ``max_rays`` rays (at least one fan)."""
    fans = max(1, int(max_rays) // max(1, pixels_per_view * num_headings))
    return fans * num_headings


def iter_batches(num_views: int, per_batch: int) -> Iterator[slice]:
    """Consecutive slices of ``per_batch`` view indices covering ``num_views``."""
    for start in range(0, num_views, per_batch):
        yield slice(start, min(num_views, start + per_batch))
