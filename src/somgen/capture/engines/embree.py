"""Embree 4 through ``embreex``'s ``EmbreeScene.run``: one ``rtcIntersect1`` per ray, per-ray ``tfar``.

Needs no compiler; runs on one core (embreex holds the GIL), so it is the choice only where the packet
kernel (:mod:`.packet`) cannot be built.
"""
from __future__ import annotations

import numpy as np

from . import NO_HIT, Caster


class EmbreeCaster(Caster):
    name = "embree"
    far_limits = True

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, threads: int | None = None) -> None:
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh

        self.scene = rtcore_scene.EmbreeScene()
        TriangleMesh(self.scene, np.asarray(vertices, dtype=np.float32),
                     np.asarray(faces, dtype=np.int32))

    def cast(self, rays: np.ndarray, tfar: np.ndarray | None = None,
             threads: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        rays = np.asarray(rays, dtype=np.float32)
        dists = None if tfar is None else np.maximum(np.asarray(tfar, dtype=np.float32), 0.0)
        out = self.scene.run(np.ascontiguousarray(rays[:, :3]), np.ascontiguousarray(rays[:, 3:]), dists=dists,
                             output=1)
        hit = out["geomID"] >= 0
        t = np.where(hit, out["tfar"], np.float32(np.inf)).astype(np.float32)
        prim = np.where(hit, out["primID"].view(np.uint32), NO_HIT)
        return t, prim
