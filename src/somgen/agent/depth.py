"""An egocentric depth camera in the scene's mesh, and the mapper's projection of its images.

``somgen agent --sensor depth`` renders, at every step, the paper's observation from the agent's *true*
pose: a pinhole depth image (and, optionally, the semantic class of every pixel) ray cast in the
scene's mesh with open3d, with build-som's camera model (:class:`somgen.capture.views.CaptureSettings`:
HFOV 90 degrees, 1.25 m above the floor, 0-10 m, 128 x 128 by default). The agent's mapper then
projects the image with its *estimated* pose exactly as build-som votes a capture
(:class:`somgen.capture.vote.VoteAccumulator`, one view, the SOM's height band): a cell with a point in
``[h_min, h_max]`` is observed, occupied if a point lies above ``h_obstacle``, free otherwise. Points
deeper than ``map_range`` (z-depth 2.5 m, the paper's local map) are not projected. So the agent makes a real agent's
mapping errors: floor closer than ~1.25 m is below the field of view, occluded cells stay unknown, thin
structures may fall between pixels, objects near the band's edges come and go.

Depth noise models (``--depth-noise``, applied to the rendered z-depth ``d`` before projection):

- ``none``: exact depth;
- ``gaussian``: ``d + N(0, (sigma * d)^2)``, i.e. a relative error of ``sigma`` (default 0.02);
- ``kinect``: ``d + N(0, (sigma * d^2)^2)``, an error growing with the square of depth like a structured-
  light sensor's (``sigma`` 0.0075 / m at 1 m, ~3 cm at 2 m); both drop no pixel (misses stay misses).

The scene's mesh is found from the episode (:func:`scene_mesh_path`).
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from .. import defaults as D
from ..capture.camera import PinholeCamera
from ..capture.views import CaptureSettings
from ..capture.vote import VoteAccumulator
from ..errors import SomgenError
from ..grid import MapGrid
from .mapper import Mapper
from .sim import Pose

SENSORS = ("range", "depth")
DEPTH_NOISES = ("none", "gaussian", "kinect")
DEFAULT_SIGMA = {"none": 0.0, "gaussian": 0.02, "kinect": 0.0075}
#: Headings whose rotated directions a :class:`DepthSensor` keeps: an agent's headings recur (it turns by
#: fixed steps), so most lookups hit.
HEADINGS_KEPT = 32


@dataclass(frozen=True)
class DepthSettings:
    """build-som's camera and height band (``capture``), the projection range and the noise model
    (recorded in ``run.json``)."""

    capture: CaptureSettings = CaptureSettings()
    map_range: float = D.SENSOR_RANGE
    noise: str = D.DEPTH_NOISE
    sigma: float | None = None

    def __post_init__(self) -> None:
        if self.noise not in DEPTH_NOISES:
            raise SomgenError(None, f"unknown depth noise {self.noise!r}", f"use one of {', '.join(DEPTH_NOISES)}")
        if not self.map_range > 0:
            raise SomgenError(None, f"the depth mapper's range {self.map_range} is not positive", "pass `map_range` > 0", ("map_range",))
        sigma = DEFAULT_SIGMA[self.noise] if self.sigma is None else float(self.sigma)
        object.__setattr__(self, "sigma", sigma)
        if not sigma >= 0:
            raise SomgenError(None, f"depth noise sigma {self.sigma} is negative", "pass sigma=0 or more", ("sigma",))

    @property
    def camera(self) -> PinholeCamera:
        return self.capture.camera

    @classmethod
    def from_som(cls, som_meta: dict, width: int | None = None, height: int | None = None, **overrides) -> "DepthSettings":
        """The camera and band of the SOM's own captures (its ``capture`` attribute), an image of
        ``width x height`` if given, and ``overrides`` (``map_range``, ``noise``, ``sigma``)."""
        recorded = som_meta.get("capture")
        cap: dict = recorded if isinstance(recorded, dict) else {}
        known = {k: v for k, v in cap.items() if k in CaptureSettings.__dataclass_fields__}
        size = {k: v for k, v in (("width", width), ("height", height)) if v is not None}
        try:
            capture = CaptureSettings(**{**known, **size})
        except (TypeError, ValueError) as exc:
            raise SomgenError(None, f"bad depth camera settings: {exc}", "see DepthSettings and CaptureSettings (docs/baselines.md)") from None
        return cls(capture, **{k: v for k, v in overrides.items() if v is not None})

    def to_dict(self) -> dict:
        return {"capture": self.capture.to_dict(), "map_range": self.map_range, "noise": self.noise, "sigma": self.sigma}


@dataclass(frozen=True)
class DepthOptions:
    """What a run chooses of the depth sensor (the rest of its :class:`DepthSettings` is the SOM's captures):
    the one record ``run_agent``, the environment and plug-in episodes pass on, converted at the edges
    (:meth:`keywords` is the spelling ``run_agent``, the environment and ``train`` take)."""

    noise: str = D.DEPTH_NOISE
    sigma: float | None = None          # None: the noise model's default (DEFAULT_SIGMA)
    image_size: int | None = D.DEPTH_IMAGE_SIZE   # None: the SOM's captures' image
    sensor_range: float = D.SENSOR_RANGE  # the range sensor's reach, and the depth mapper's projection range

    def __post_init__(self) -> None:
        # the one conversion for every caller: an int image side (None: the SOM's camera), a float range
        if self.image_size is not None:
            object.__setattr__(self, "image_size", int(self.image_size))
        object.__setattr__(self, "sensor_range", float(self.sensor_range))

    def settings(self, som_meta: dict | None = None) -> DepthSettings:
        """The sensor's settings on a SOM of ``som_meta`` (none: build-som's defaults); bad options raise here."""
        return DepthSettings.from_som(som_meta or {}, self.image_size, self.image_size, map_range=self.sensor_range,
                                      noise=self.noise, sigma=self.sigma)

    def keywords(self) -> dict[str, Any]:
        """``depth_noise``, ``depth_sigma``, ``image_size`` and ``sensor_range``."""
        return {"depth_noise": self.noise, "depth_sigma": self.sigma, "image_size": self.image_size,
                "sensor_range": self.sensor_range}


#: What ``None`` options mean wherever a depth sensor is made (:func:`depth_sensor`,
#: :func:`somgen.agent.plugins.run_plugin_episode`; the environment's ``image_size=None``): the SOM's own
#: camera (the image of its captures), no noise, the default range. ``somgen agent``, ``run_agent``, ``train``
#: and the environment's keywords default to a :data:`somgen.defaults.DEPTH_IMAGE_SIZE` image instead.
SOM_CAMERA = DepthOptions(image_size=None)


def options_or_som_camera(options: DepthOptions | None) -> DepthOptions:
    """``options``, or :data:`SOM_CAMERA` for None (the one place that gives None its meaning)."""
    return SOM_CAMERA if options is None else options


def add_noise(depth: np.ndarray, settings: DepthSettings, rng: np.random.Generator) -> np.ndarray:
    """``depth`` with the settings' noise model (misses, ``inf``, stay misses)."""
    if settings.noise == "none" or settings.sigma == 0:
        return depth
    hit = np.isfinite(depth)
    d = depth[hit].astype(np.float64)
    scale = settings.sigma * (d if settings.noise == "gaussian" else d * d)
    out = depth.copy()
    out[hit] = np.maximum(d + rng.normal(0.0, 1.0, d.shape) * scale, 0.0).astype(depth.dtype)
    return out


class DepthSensor:
    """Renders depth at the true pose in a :class:`~somgen.capture.raycast.SceneCaster` and projects it.

    Args:
        caster: the scene's mesh, ready for ray casting.
        floor_y: the floor's height in the world (the SOM's ``floor_height``).
        settings: camera, band and noise.
        rng: the noise stream.
    """

    def __init__(self, caster, floor_y: float, settings: DepthSettings = DepthSettings(),
                 rng: np.random.Generator | None = None) -> None:
        self.caster, self.floor_y, self.settings = caster, float(floor_y), settings
        self.camera = settings.camera
        self.directions = self.camera.directions()
        self._columns = tuple(np.ascontiguousarray(self.directions[:, i]) for i in range(3))
        self._last: tuple | None = None  # (pose key, rays) of the last pose
        self._headings: dict[float, np.ndarray] = {}  # heading -> (3, P) world directions
        self._constants: dict[float, np.ndarray] = {}  # per camera height: the vote's (5, P) constants
        self._votes: dict[tuple[int, int], VoteAccumulator] = {}  # per window shape: the reused accumulator
        self._scratch: np.ndarray | None = None  # (2, columns) float64 and float32 buffers of the cell steps
        self._steps = np.empty((2, 0), dtype=np.float32)
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.no_class = np.zeros(1, dtype=np.int8)  # the mapper votes occupancy only: every label is 0
        # every pixel: index 0 of no_class, as a triangle id (the fused vote's run pass: one run per cell)
        self._labels = np.zeros(self.camera.num_pixels, dtype=np.uint32)
        self._dy = self._columns[1].astype(np.float32)  # a yaw leaves it unchanged
        h = self.camera.height
        horizontal = [self._columns[i].reshape(-1, h) for i in (0, 2)]
        #: pixels per image column (a run in the column-major order) when all pixels of a column share their
        #: horizontal direction, as a pinhole's do: the yawed x, z and the vote's cell steps, elementwise
        #: functions of it, are then made once per column and repeated (the same values, 1/H of the work)
        self._run = h if all(np.array_equal(g, np.broadcast_to(g[:, :1], g.shape)) for g in horizontal) else None

    def rays(self, pose: Pose) -> np.ndarray:
        """``(P, 6)`` float32 rays of the camera at ``pose`` (pixels column-major, unit optical-axis component).

        The same rays as :func:`somgen.capture.camera.view_rays`; a yaw only mixes x and z, so they are
        made from the camera-frame columns without a matrix product, and the last pose's rays are kept
        (an oracle agent renders and projects from the same pose). An engine that makes its rays
        (:attr:`~somgen.capture.raycast.SceneCaster.makes_rays`) renders without them.
        """
        key = (pose.x, pose.z, pose.heading)
        if self._last is not None and self._last[0] == key:
            return self._last[1]
        dirs = self._yawed(pose.heading)
        rays = np.empty((len(self.directions), 6), dtype=np.float32)
        rays[:, :3] = self._origin(pose)
        rays[:, 3:] = dirs.T
        self._last = (key, rays)
        return rays

    def _origin(self, pose: Pose) -> np.ndarray:
        """``(1, 3)`` float32 camera centre at ``pose`` (the rays' origin, rounded as theirs are)."""
        return np.array([[pose.x, self.floor_y + self.settings.capture.camera_height, pose.z]], dtype=np.float32)

    def _yawed(self, heading: float) -> np.ndarray:
        """``(3, P)`` float32 world directions at ``heading`` (rows x, y, z), kept per heading: an agent turns
        by fixed steps, so its headings repeat (at most :data:`HEADINGS_KEPT` are kept)."""
        dirs = self._headings.get(heading)
        if dirs is None:
            c, s = math.cos(heading), math.sin(heading)
            dx, _, dz = (d[:: self._run] for d in self._columns) if self._run else self._columns
            wx, wz = (c * dx + s * dz).astype(np.float32), (c * dz - s * dx).astype(np.float32)
            dirs = np.empty((3, len(self.directions)), dtype=np.float32)
            dirs[0] = np.repeat(wx, self._run) if self._run else wx
            dirs[1] = self._dy
            dirs[2] = np.repeat(wz, self._run) if self._run else wz
            if len(self._headings) >= HEADINGS_KEPT:  # noisy headings never repeat: drop the oldest
                del self._headings[next(iter(self._headings))]
            self._headings[heading] = dirs
        return dirs

    def cast(self, pose: Pose) -> tuple[np.ndarray, np.ndarray]:
        """The camera's rays at ``pose`` cast: ``(depth, hit triangle)`` per pixel, before noise (the
        engine makes the rays where it can, :attr:`~somgen.capture.raycast.SceneCaster.makes_rays`:
        the same rays, no ray array)."""
        if getattr(self.caster, "makes_rays", False):
            return self.caster.cast_views(self._origin(pose), self._yawed(pose.heading), len(self.directions))
        return self.caster.cast(self.rays(pose))

    def render(self, pose: Pose, semantics: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
        """Flat z-depth ``(P,)`` float32 from ``pose`` (inf on a miss, noise applied), and the class of each
        pixel (:data:`~somgen.capture.raycast.MISS` on a miss) if ``semantics``; see
        :meth:`PinholeCamera.image` for the ``(H, W)`` layout."""
        depth, faces = self.cast(pose)
        depth = add_noise(depth, self.settings, self.rng)
        return depth, (self.caster.classes(faces) if semantics else None)

    def observe(self, pose: Pose) -> np.ndarray:
        """The depth image from the true ``pose`` (what :meth:`map_into`, :meth:`cells` and :meth:`points` take)."""
        return self.render(pose)[0]

    def points(self, depth: np.ndarray, pose: Pose) -> np.ndarray:
        """``(N, 2)`` world (x, z) of the image's obstacle points (in the band, above ``h_obstacle``, within
        ``map_range``), placed with ``pose``: what pose correction aligns with the map."""
        s, c = self.settings, self.settings.capture
        ox, oy, oz = (float(v) for v in self._origin(pose)[0])   # the rays' float32 origin and directions,
        dirs = self._yawed(pose.heading)                          # in float64 as before, without a ray array
        keep = np.flatnonzero(np.isfinite(depth) & (depth <= s.map_range))
        d = depth[keep].astype(np.float64)
        h = oy + d * dirs[1, keep] - self.floor_y
        obstacle = (h > c.h_obstacle) & (h <= c.h_max)
        d, keep = d[obstacle], keep[obstacle]
        return np.stack([ox + d * dirs[0, keep], oz + d * dirs[2, keep]], axis=1)

    def footprint(self, grid: MapGrid, pose: Pose) -> tuple[int, int, int, int]:
        """Half-open cell box ``(r0, r1, c0, c1)`` around ``pose`` holding every projected point, clipped to the grid."""
        r, c = grid.point_to_cell(pose.x, pose.z)
        reach = self.settings.map_range / math.cos(math.radians(self.settings.capture.hfov) / 2.0)  # z-depth -> distance
        k = int(math.ceil(reach / grid.resolution)) + 1
        h, w = grid.shape
        return max(r - k, 0), min(r + k + 1, h), max(c - k, 0), min(c + k + 1, w)

    def cells(self, depth: np.ndarray, grid: MapGrid, pose: Pose) -> tuple[tuple[int, int, int, int], np.ndarray,
                                                                         np.ndarray]:
        """``(box, observed, occupied)``: the image voted, placed with ``pose``, by build-som's
        :class:`VoteAccumulator` (one view) on the window ``box`` around ``pose`` (:meth:`footprint`);
        ``observed`` and ``occupied`` are bool masks of the window. The accumulator of the window's shape
        is reused (:meth:`VoteAccumulator.reset`) and votes with the per-pixel constants of
        :meth:`_constants_for` (:meth:`VoteAccumulator.add_view`), whose cell steps are refilled here.
        """
        box = self.footprint(grid, pose)
        r0, r1, c0, c1 = box
        shape = (max(r1 - r0, 0), max(c1 - c0, 0))
        if not (shape[0] and shape[1]):
            return box, np.zeros(shape, bool), np.zeros(shape, bool)
        acc = self._accumulator(shape)
        acc.reset(grid.crop(r0, c0, *shape))
        origin = self._origin(pose).astype(np.float64)
        constants = self._constants_for(acc, float(origin[0, 1] - self.floor_y))
        self._fill_steps(acc, self._yawed(pose.heading), constants[2:4])
        acc.add_view(origin[0], constants, depth, self._labels, self.no_class)
        return box, acc.explorable, (acc.votes[:, 0] > 0).reshape(shape)

    def _fill_steps(self, acc: VoteAccumulator, dirs: np.ndarray, out: np.ndarray) -> None:
        """The cell steps (:meth:`VoteAccumulator.cell_steps`) of the world directions ``dirs`` on the
        accumulator's window, into ``out`` ``(2, P)``: made once per image column when the columns share
        their horizontal direction (:attr:`_run`), into reused buffers."""
        dz, dx = (dirs[2][:: self._run], dirs[0][:: self._run]) if self._run else (dirs[2], dirs[0])
        if self._scratch is None or self._scratch.shape[1] != len(dz):
            self._scratch = np.empty((2, len(dz)), dtype=np.float64)
            self._steps = np.empty((2, len(dz)), dtype=np.float32)
        if not self._run:
            acc.cell_steps(dx, dz, out=out, scratch=self._scratch)
            return
        acc.cell_steps(dx, dz, out=self._steps, scratch=self._scratch)
        out.reshape(2, len(dz), self._run)[...] = self._steps[:, :, None]

    def _accumulator(self, shape: tuple[int, int]) -> VoteAccumulator:
        """The vote of a window of ``shape`` (made once per shape: only the grid's edges clip the window)."""
        acc = self._votes.get(shape)
        if acc is None:
            s, c = self.settings, self.settings.capture
            acc = VoteAccumulator(MapGrid(0.0, 0.0, 1.0, shape), 1, self.floor_y, c.h_max, c.h_obstacle, c.h_min,
                           min(s.map_range, c.max_depth), max_views=1, threads=1)
            self._votes[shape] = acc
        return acc

    def _constants_for(self, acc: VoteAccumulator, height: float) -> np.ndarray:
        """The vote's per-pixel constants ``(5, P)`` for a camera ``height`` above the floor: the height
        band's depth bounds and the vertical direction, made once (a yaw leaves them unchanged), and two
        rows for the cell steps that :meth:`_fill_steps` fills at each step (the rows of
        :data:`somgen.capture.vote_native.CONSTANTS`, what :meth:`VoteAccumulator.add_view` takes)."""
        if height not in self._constants:
            lo, hi = acc.band_bounds(self._dy, height)
            self._constants[height] = np.stack([lo, hi, np.zeros_like(lo), np.zeros_like(lo), self._dy])
        return self._constants[height]

    def map_into(self, mapper: Mapper, depth: np.ndarray, grid: MapGrid, pose: Pose) -> tuple[int, int, int, int]:
        """Write the image's cells (:meth:`cells`) into ``mapper``; returns the box written."""
        box, observed, occupied = self.cells(depth, grid, pose)
        mapper.update_window(box, observed, occupied)
        return box


def scene_mesh_path(scene_id: str, som_path: str | os.PathLike, scene_root: str | os.PathLike | None = None) -> Path:
    """The mesh of an episode: ``scene_root / scene_id`` with ``--scene-root``, else the scene file that
    build-som recorded in ``<soms>/<scene>/build_report.json`` (``scene``) beside the SOM's floor folder."""
    if scene_root is not None:
        path = Path(scene_root) / scene_id
        if not path.is_file():
            raise SomgenError(path, f"no scene mesh for scene_id {scene_id!r} under `scene_root`",
                              "pass the folder the scene_ids are relative to as `scene_root`", ("scene_root",))
        return path
    report = Path(som_path).parent.parent / "build_report.json"
    try:
        scene = json.loads(report.read_text()).get("scene")
    except (OSError, ValueError, AttributeError):
        scene = None
    if not scene or not Path(scene).is_file():
        raise SomgenError(som_path, f"the mesh of scene_id {scene_id!r} was not found "
                          f"({report.name} {'names no existing scene' if report.is_file() else 'is missing'})",
                          "pass `scene_root` (the folder scene_id is relative to) or use sensor='range'",
                          ("scene_root", "sensor"))
    return Path(scene)


@lru_cache(maxsize=1)
def load_caster(mesh_path: str, som_path: str):
    """The mesh at ``mesh_path`` loaded with the SOM's preset and up axis, ready for ray casting (cached:
    episodes of a floor share it)."""
    from ..capture.raycast import SceneCaster
    from ..scene.load import load_scene
    from ..som.io import _preset_from_attrs, read_attrs

    return SceneCaster(load_scene(mesh_path, preset=_preset_from_attrs(read_attrs(som_path)), up=report_up(som_path)))


def report_up(som_path: str | os.PathLike) -> str | None:
    """The up axis build-som recorded for the SOM's scene (None: the form's default)."""
    try:
        up = json.loads((Path(som_path).parent.parent / "build_report.json").read_text()).get("up")
    except (OSError, ValueError, AttributeError):
        return None
    return up if up in ("y", "z") else None


def depth_sensor(mesh_path: str | os.PathLike, som_path: str | os.PathLike,
                 options: DepthOptions | None = None) -> DepthSensor:
    """A :class:`DepthSensor` in the mesh at ``mesh_path`` on the floor of the SOM at ``som_path``, with the
    SOM's capture settings and the run's ``options`` (None: :data:`SOM_CAMERA`, the SOM's own camera, no noise)."""
    from ..som.io import read_attrs

    attrs = read_attrs(som_path)
    meta = dict(attrs)
    if isinstance(meta.get("capture"), str):
        meta["capture"] = json.loads(meta["capture"])
    floor_y = float(attrs.get("floor_height", 0.0))
    return DepthSensor(load_caster(os.fspath(mesh_path), os.fspath(som_path)), floor_y,
                       options_or_som_camera(options).settings(meta))
