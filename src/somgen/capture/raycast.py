"""Depth + semantic views by ray casting a :class:`LabelledMesh` with open3d's ``RaycastingScene``.

A view's depth is the ray parameter of the first hit along rays whose component along the optical axis
is 1 (:mod:`somgen.capture.camera`), i.e. z-depth as Habitat's depth sensor reports it; its semantic value
is the class of the triangle hit. Many views go through one ``cast_rays`` call (open3d spreads them over
all cores); :func:`views_per_batch` bounds the rays per call so memory stays bounded on any floor.
"""
from __future__ import annotations

from typing import Iterator

import numpy as np
import open3d as o3d

from ..scene.mesh import LabelledMesh
from ..scene.navigable import raycasting_scene
from .camera import PinholeCamera, view_rays

#: Class value of pixels whose ray hits nothing.
MISS = -1
#: Default bound on rays per ``cast_rays`` call (2^20 rays: ~25 MB of rays plus outputs).
MAX_RAYS_PER_CALL = 1 << 20


class SceneCaster:
    """A mesh ready for ray casting, with a lookup from hit triangle to class."""

    def __init__(self, mesh: LabelledMesh) -> None:
        # The same acceleration structure that floors and the navigable area already built for this mesh.
        self.scene = raycasting_scene(mesh)
        # One extra slot, read for a miss (any id >= the number of faces).
        # The narrowest integer type that holds every class: a small lookup table stays in cache.
        dtype = np.int8 if len(mesh.preset) <= 127 else np.int16 if len(mesh.preset) <= 32767 else np.int32
        self.face_class = np.append(mesh.face_class.astype(dtype), dtype(MISS))
        self.num_faces = len(mesh.faces)

    def cast_raw(self, rays: np.ndarray) -> dict:
        """open3d's own result for ``(N, 6)`` float32 rays (the baseline the benchmark times)."""
        return self.scene.cast_rays(o3d.core.Tensor.from_numpy(np.ascontiguousarray(rays, dtype=np.float32)))

    def cast(self, rays: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(depth, face)`` per ray: float32 ray parameter (inf on a miss) and uint32 hit triangle.

        A miss has triangle id ``2^32 - 1``; :attr:`face_class` maps it to :data:`MISS`.
        """
        out = self.cast_raw(rays)
        return out["t_hit"].numpy(), out["primitive_ids"].numpy()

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
