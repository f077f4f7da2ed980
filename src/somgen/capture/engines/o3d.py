"""open3d's ``RaycastingScene`` as a :class:`Caster` (spreads each call over all cores; no far limits)."""
from __future__ import annotations

import numpy as np

from . import Caster


class Open3DCaster(Caster):
    name = "open3d"
    far_limits = False

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, threads: int | None = None, scene=None) -> None:
        import open3d as o3d

        self._o3d = o3d
        if scene is None:
            scene = o3d.t.geometry.RaycastingScene()
            # open3d's stubs list Tensor(ndarray) overloads for a few dtypes only; it accepts these at runtime
            scene.add_triangles(o3d.core.Tensor(np.asarray(vertices, dtype=np.float32)),  # type: ignore[call-overload]
                                o3d.core.Tensor(np.asarray(faces, dtype=np.uint32)))  # type: ignore[call-overload]
        self.scene = scene

    def cast(self, rays: np.ndarray, tfar: np.ndarray | None = None,
             threads: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        out = self.scene.cast_rays(self._o3d.core.Tensor.from_numpy(np.ascontiguousarray(rays, dtype=np.float32)))
        return out["t_hit"].numpy(), out["primitive_ids"].numpy()
