"""NVIDIA Warp's BVH (``wp.Mesh`` + ``mesh_query_ray``) as a :class:`Caster`, on a CUDA GPU when present.

``auto`` takes it only when Warp sees a CUDA device; asked for by name on a machine without one, it
runs on Warp's CPU device (slow, but the same answers: that is how its tests check it everywhere).
Needs the ``somgen[gpu]`` extra (``warp-lang``).
"""
from __future__ import annotations

import numpy as np
import warp as wp

from . import NO_HIT, Caster

wp.config.quiet = True  # type: ignore[attr-defined]  # in warp>=1.5 (our floor); newer stubs dropped it
wp.set_module_options({"enable_backward": False})  # forward queries only
#: tfar given to rays without a far limit.
UNBOUNDED = 1.0e30


@wp.kernel
def _cast(mesh: wp.uint64,
          rays: wp.array2d(dtype=wp.float32),  # type: ignore[valid-type]  # Warp kernel DSL annotation
          far: wp.array(dtype=wp.float32),  # type: ignore[valid-type]  # Warp kernel DSL annotation
          t_out: wp.array(dtype=wp.float32),  # type: ignore[valid-type]  # Warp kernel DSL annotation
          f_out: wp.array(dtype=wp.uint32)):  # type: ignore[valid-type]  # Warp kernel DSL annotation
    i = wp.tid()
    o = wp.vec3(rays[i, 0], rays[i, 1], rays[i, 2])
    d = wp.vec3(rays[i, 3], rays[i, 4], rays[i, 5])
    t_out[i] = wp.inf
    f_out[i] = wp.uint32(0xFFFFFFFF)
    if far[i] >= 0.0:
        q = wp.mesh_query_ray(mesh, o, d, far[i])
        if q.result:  # type: ignore[attr-defined]  # Warp stubs omit MeshQueryRay's fields
            t_out[i] = q.t  # type: ignore[attr-defined]
            f_out[i] = wp.uint32(q.face)  # type: ignore[attr-defined]


class WarpCaster(Caster):
    name = "warp"
    far_limits = True

    @staticmethod
    def usable() -> bool:
        """Whether ``auto`` should take Warp: only with a CUDA device."""
        wp.init()
        return wp.get_cuda_device_count() > 0

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, threads: int | None = None,
                 device: str | None = None) -> None:
        wp.init()
        self.device = device or ("cuda:0" if wp.get_cuda_device_count() > 0 else "cpu")
        self._points = wp.array(np.asarray(vertices, dtype=np.float32), dtype=wp.vec3, device=self.device)
        self._indices = wp.array(np.asarray(faces, dtype=np.int32).ravel(), dtype=wp.int32, device=self.device)
        self.mesh = wp.Mesh(points=self._points, indices=self._indices)

    def cast(self, rays: np.ndarray, tfar: np.ndarray | None = None,
             threads: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        rays = np.ascontiguousarray(rays, dtype=np.float32)
        n = len(rays)
        far = np.full(n, UNBOUNDED, np.float32) if tfar is None else np.asarray(tfar, dtype=np.float32)
        r = wp.array(rays, dtype=wp.float32, device=self.device)
        f = wp.array(far, dtype=wp.float32, device=self.device)
        t = wp.empty(n, dtype=wp.float32, device=self.device)
        prim = wp.empty(n, dtype=wp.uint32, device=self.device)
        wp.launch(_cast, dim=n, inputs=[self.mesh.id, r, f, t, prim], device=self.device)
        out_t, out_p = t.numpy(), prim.numpy()
        out_p[~np.isfinite(out_t)] = NO_HIT
        return out_t, out_p
