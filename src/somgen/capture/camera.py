"""The pinhole camera of the captures: intrinsics ``K`` and the ray of every pixel, in Habitat's frames.

Habitat's sensors are pinholes with square pixels: ``fx = fy = (width / 2) / tan(hfov / 2)``, principal
point at the image centre. A pixel ``(row, col)`` is sampled at its centre ``(u, v) = (col + 0.5, row + 0.5)``
and lifted with ``K^-1 [u, v, 1]`` (OpenCV axes: x right, y down, z forward), then expressed in Habitat's
camera frame (x right, y up, forward = -z). A camera with heading ``theta`` is yawed by ``theta`` about
world +Y, so heading 0 looks along -Z and ``forward = (-sin theta, 0, -cos theta)`` (DESIGN.md).

Every ray direction has a unit component along the optical axis, so the ray parameter of a hit is the
hit's *z-depth* ``d`` (what Habitat's depth sensor returns) and the hit point is ``origin + d * direction``,
i.e. ``d * K^-1 [u, v, 1]`` moved to the world.

Pixels are listed **column-major** (flat index ``col * height + row``): pixels of one image column that see
a wall fall into the same map cell, so consecutive pixels often share a cell and the vote can merge them
cheaply (:mod:`somgen.capture.vote`). :meth:`PinholeCamera.image` turns such a flat array into ``(H, W)``.
"""
from __future__ import annotations

from collections.abc import Callable, Hashable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from .threads import default_threads, run, view_chunks


@dataclass(frozen=True)
class PinholeCamera:
    """A pinhole camera with horizontal field of view ``hfov_deg`` and an image of ``width x height``."""

    width: int = 128
    height: int = 128
    hfov_deg: float = 90.0

    def __post_init__(self) -> None:
        if int(self.width) <= 0 or int(self.height) <= 0:
            raise ValueError(f"image size must be positive, got {self.width} x {self.height}")
        if not 0.0 < float(self.hfov_deg) < 180.0:
            raise ValueError(f"hfov must lie in (0, 180) degrees, got {self.hfov_deg}")
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))
        object.__setattr__(self, "hfov_deg", float(self.hfov_deg))

    @property
    def num_pixels(self) -> int:
        return self.width * self.height

    @property
    def focal(self) -> float:
        """Focal length in pixels (square pixels, from the horizontal field of view)."""
        return (self.width / 2.0) / np.tan(np.deg2rad(self.hfov_deg) / 2.0)

    @property
    def K(self) -> np.ndarray:
        """``(3, 3)`` intrinsics in OpenCV convention (x right, y down), principal point at the centre."""
        f = self.focal
        return np.array([[f, 0.0, self.width / 2.0], [0.0, f, self.height / 2.0], [0.0, 0.0, 1.0]])

    def pixel_coordinates(self) -> tuple[np.ndarray, np.ndarray]:
        """``(row, col)`` integer coordinates of every pixel, column-major (``col * height + row``)."""
        col, row = np.divmod(np.arange(self.num_pixels, dtype=np.int64), self.height)
        return row, col

    def directions(self) -> np.ndarray:
        """``(P, 3)`` float64 ray directions in Habitat's camera frame (x right, y up, forward -z).

        ``directions()[p] = (a, -b, -1)`` with ``(a, b, 1) = K^-1 [u, v, 1]`` at pixel p's centre.
        """
        row, col = self.pixel_coordinates()
        uv1 = np.stack([col + 0.5, row + 0.5, np.ones(self.num_pixels)], axis=0)
        cam = np.linalg.solve(self.K, uv1).T  # OpenCV axes, z component 1
        return np.stack([cam[:, 0], -cam[:, 1], -cam[:, 2]], axis=1)

    def image(self, flat: np.ndarray) -> np.ndarray:
        """A column-major per-pixel array ``(P, ...)`` as an image ``(H, W, ...)``."""
        flat = np.asarray(flat)
        return np.swapaxes(flat.reshape((self.width, self.height) + flat.shape[1:]), 0, 1)

    def to_dict(self) -> dict:
        return {"width": self.width, "height": self.height, "hfov_deg": self.hfov_deg, "focal_px": self.focal}


def yaw_rotations(headings_deg: npt.ArrayLike) -> np.ndarray:
    """``(V, 3, 3)`` rotations camera -> world for yaws ``theta`` about +Y (heading 0 looks along -Z)."""
    t = np.deg2rad(np.asarray(headings_deg, dtype=np.float64))
    c, s = np.cos(t), np.sin(t)
    z, o = np.zeros_like(t), np.ones_like(t)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], axis=-2)


def forward(heading_deg: float) -> np.ndarray:
    """World forward vector of a camera with heading ``heading_deg``: ``(-sin t, 0, -cos t)``."""
    t = np.deg2rad(heading_deg)
    return np.array([-np.sin(t), 0.0, -np.cos(t)])


def view_rays(camera: PinholeCamera, positions: np.ndarray, headings_deg: np.ndarray,
              directions: np.ndarray | None = None) -> np.ndarray:
    """``(V * P, 6)`` float32 rays ``[origin, direction]`` for V views (view-major, pixels column-major).

    ``positions`` is ``(V, 3)`` camera centres in the world, ``headings_deg`` ``(V,)``. Directions keep a
    unit component along each view's optical axis (ray parameter = z-depth).
    """
    positions = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    dirs = camera.directions() if directions is None else directions
    rot = yaw_rotations(headings_deg)
    v, p = len(positions), len(dirs)
    rays = np.empty((v, p, 6), dtype=np.float32)
    rays[:, :, :3] = positions[:, None, :]
    rays[:, :, 3:] = np.einsum("vij,pj->vpi", rot, dirs)
    return rays.reshape(v * p, 6)


@dataclass
class RayBatch:
    """The rays of ``num_views`` views cast together, with their per-ray directions as contiguous columns.

    ``rays`` ``(V * P, 6)`` float32 is what open3d casts; ``origins`` ``(V, 3)`` are the camera centres;
    ``dx, dy, dz`` ``(V * P,)`` float32 the world directions (unit component along each optical axis).
    """

    rays: np.ndarray
    origins: np.ndarray
    dx: np.ndarray
    dy: np.ndarray
    dz: np.ndarray
    pixels_per_view: int
    block: "ViewBlock | None" = None

    @property
    def num_views(self) -> int:
        return len(self.origins)

    @classmethod
    def from_rays(cls, rays: np.ndarray, pixels_per_view: int) -> "RayBatch":
        """Wrap any ``(V * P, 6)`` rays whose views each start a new block of ``P`` rays."""
        rays = np.ascontiguousarray(rays, dtype=np.float32)
        origins = rays[::pixels_per_view, :3].astype(np.float64)
        d = np.ascontiguousarray(rays[:, 3:].T)
        return cls(rays, origins, d[0], d[1], d[2], int(pixels_per_view))


@dataclass
class ViewBlock:
    """A reusable ray buffer for batches of views whose headings cycle through ``headings``.

    Views are listed point by point, all headings at each point, so every full batch of
    ``views_per_batch`` views (a multiple of the number of headings) has the same directions: they are
    computed once and only the origins change from batch to batch.
    """

    camera: PinholeCamera
    headings: tuple[float, ...]
    views_per_batch: int
    threads: int = field(default_factory=default_threads)
    directions: np.ndarray = field(init=False, repr=False)
    _cache: dict = field(default_factory=dict, init=False, repr=False)
    _rays: np.ndarray | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        nh = len(self.headings)
        if self.views_per_batch <= 0 or self.views_per_batch % nh:
            raise ValueError(f"views_per_batch ({self.views_per_batch}) must be a positive multiple of {nh} headings")
        p = self.camera.num_pixels
        per_heading = np.einsum("hij,pj->hpi", yaw_rotations(self.headings), self.camera.directions()).astype(np.float32)
        cycle = per_heading.reshape(nh * p, 3)
        self.directions = np.ascontiguousarray(np.tile(cycle, (self.views_per_batch // nh, 1)).T)

    @property
    def rays(self) -> np.ndarray:
        """The ``(views_per_batch * P, 6)`` float32 ray buffer, directions filled (made on first use: an
        engine that makes its rays from the directions never needs it)."""
        if self._rays is None:
            self._rays = np.empty((self.directions.shape[1], 6), dtype=np.float32)
            self._rays[:, 3:] = self.directions.T
        return self._rays

    def batch(self, positions: np.ndarray, fill: bool = True) -> RayBatch:
        """The rays of views at ``positions`` ``(V, 3)`` (V <= views_per_batch, starting at the first heading).

        ``fill=False`` leaves the ray array out (``rays`` is then ``(0, 6)``): for an engine that makes the
        rays itself from the origins and :attr:`directions` (:meth:`Caster.cast_views`).
        """
        positions = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
        k, p = len(positions), self.camera.num_pixels
        if k > self.views_per_batch:
            raise ValueError(f"{k} views exceed the block's {self.views_per_batch}")
        n = k * p
        if not fill:
            return RayBatch(np.empty((0, 6), np.float32), positions, self.directions[0, :n], self.directions[1, :n],
                            self.directions[2, :n], p, self)
        rays = self.rays[: k * p]
        per_view = rays.reshape(k, p, 6)

        def copy(v0: int, v1: int) -> None:
            for axis in range(3):  # one long strided copy per coordinate: ~3x faster than a (k, p, 3) broadcast
                per_view[v0:v1, :, axis] = positions[v0:v1, axis, None]

        run(view_chunks(k, self.threads), copy)
        return RayBatch(rays, positions, self.directions[0, :n], self.directions[1, :n], self.directions[2, :n], p, self)

    @property
    def cycle(self) -> np.ndarray:
        """``(3, headings * pixels)`` float32 directions of one cycle of headings (they repeat after it)."""
        return self.cached("cycle", lambda: np.ascontiguousarray(
            self.directions[:, : len(self.headings) * self.camera.num_pixels]))  # engines read it contiguous

    def cached(self, key: Hashable, make: Callable[[], Any] | None) -> Any:
        """Per-ray constants derived from the directions (e.g. depth bounds of the height band), made once
        (``make`` None: one known made already)."""
        if key not in self._cache:
            assert make is not None, key
            self._cache[key] = make()
        return self._cache[key]
