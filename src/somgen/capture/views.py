"""Capturing one floor: lattice poses -> batches of ray-cast views -> votes, with timings per stage.

Defaults follow the paper and Habitat: 0.5 m lattice, headings 0..180 step 30, camera 1.25 m above the
floor, HFOV 90, depth up to 10 m (Habitat's depth sensor range). Images are 128 x 128, the size of the
paper's agents' observations: with a camera every 0.5 m and seven headings, every floor cell 1.25-2.5 m
from a lattice point is hit by at least one pixel of that point's views (pixel footprint at 2.5 m is about
3 cm across and 6 cm along the ray on the floor), so the whole visible floor is covered, while each view
stays cheap; see docs/build-som.md for the measured footprint coverage.
"""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import numpy as np
from .. import defaults as D
from .. import stages

from ..grid import MapGrid
from .camera import PinholeCamera, ViewBlock
from .coverage import ALL_HEADINGS, MAX_EXTRA_POINTS, coverage_points
from .lattice import DEFAULT_HEADINGS, LATTICE_STEP, Captures, capture_poses
from .raycast import MAX_RAYS_PER_CALL, SceneCaster, iter_batches, views_per_batch
from .vote import H_MIN, VoteAccumulator


@dataclass(frozen=True)
class CaptureSettings:
    """Every setting of the capture procedure (recorded in each SOM's ``capture`` attribute)."""

    lattice_step: float = LATTICE_STEP
    headings: tuple[float, ...] = DEFAULT_HEADINGS
    camera_height: float = D.CAMERA_HEIGHT
    hfov: float = D.HFOV
    width: int = D.IMAGE_SIZE[0]
    height: int = D.IMAGE_SIZE[1]
    max_depth: float = D.MAX_DEPTH
    h_min: float = H_MIN
    h_max: float = D.H_MAX
    h_obstacle: float = D.H_OBSTACLE
    max_rays_per_call: int = MAX_RAYS_PER_CALL
    coverage: bool = True  # extra views where navigable floor went unobserved (off: the paper's procedure)
    fill_tall: bool = True  # fill unobserved holes inside tall furniture (off: the paper's procedure)
    agent: dict = field(default_factory=lambda: {"agent_height": D.AGENT_HEIGHT, "agent_radius": D.AGENT_RADIUS,
                                                 "max_climb": D.MAX_CLIMB, "max_slope_deg": D.MAX_SLOPE_DEG})

    def __post_init__(self) -> None:
        object.__setattr__(self, "headings", tuple(float(h) for h in self.headings))
        if not self.headings:
            raise ValueError("at least one heading is needed")
        if not self.max_depth > 0:
            raise ValueError(f"max_depth must be positive, got {self.max_depth}")
        if not self.lattice_step > 0:
            raise ValueError(f"lattice step must be positive, got {self.lattice_step}")
        if not self.h_min <= self.h_obstacle <= self.h_max:
            raise ValueError(f"need h_min <= h_obstacle <= h_max, got {self.h_min}, {self.h_obstacle}, {self.h_max}")

    @property
    def camera(self) -> PinholeCamera:
        return PinholeCamera(self.width, self.height, self.hfov)

    def to_dict(self) -> dict:
        """The settings that decide the map (not ``max_rays_per_call``: batching never changes a vote)."""
        d = asdict(self)
        del d["max_rays_per_call"]
        d["headings"] = list(self.headings)
        d["focal_px"] = self.camera.focal
        d["depth"] = "z-depth"
        return d


@dataclass
class FloorCapture:
    """The outcome of capturing one floor: the votes, the poses and what it cost."""

    votes: VoteAccumulator
    captures: Captures
    rays: int
    seconds: dict  # wall-clock seconds per stage
    cpu_seconds: dict  # process CPU seconds per stage (all threads): the work, whatever else runs
    coverage: dict = field(default_factory=dict)  # unobserved navigable cells before/after the extra views


def capture_floor(caster: SceneCaster, floor_y: float, grid: MapGrid, navigable: np.ndarray, window: MapGrid,
                  num_classes: int, settings: CaptureSettings = CaptureSettings(), progress: bool = False,
                  desc: str = "captures") -> FloorCapture:
    """Cast every view of the floor's lattice and vote it into ``window`` (a crop of ``grid``)."""
    t0 = time.perf_counter()
    caps = capture_poses(grid, navigable, floor_y, settings.camera_height, settings.headings, settings.lattice_step)
    camera = settings.camera
    p = camera.num_pixels
    per = views_per_batch(p, len(settings.headings), settings.max_rays_per_call)
    block = ViewBlock(camera, settings.headings, min(per, max(len(caps), len(settings.headings))))
    extra_views = MAX_EXTRA_POINTS * len(ALL_HEADINGS) if settings.coverage else 0
    acc = VoteAccumulator(window, num_classes, floor_y, settings.h_max, settings.h_obstacle, settings.h_min,
                          settings.max_depth, max_views=len(caps) + extra_views)
    seconds = {"lattice": time.perf_counter() - t0, "rays": 0.0, "raycast": 0.0, "vote": 0.0}
    cpu = {"rays": 0.0, "raycast": 0.0, "vote": 0.0}
    _cast(caster, block, acc, caps.positions, seconds, cpu, progress, desc)
    rays = len(caps) * p
    coverage: dict = {}
    if settings.coverage:
        rs, cs = _slices(grid, window)
        nav = np.asarray(navigable, dtype=bool)[rs, cs]
        before = int((nav & ~acc.explorable).sum())
        pts = coverage_points(window, nav, acc.explorable, len(caps.points))
        if len(pts):
            pos = np.empty((len(pts), 3))
            pos[:, 0], pos[:, 1], pos[:, 2] = pts[:, 0], floor_y + settings.camera_height, pts[:, 1]
            pos = np.repeat(pos, len(ALL_HEADINGS), axis=0)
            per = views_per_batch(p, len(ALL_HEADINGS), settings.max_rays_per_call)
            full = ViewBlock(camera, ALL_HEADINGS, min(per, len(pos)))
            _cast(caster, full, acc, pos, seconds, cpu, progress, desc + " (coverage)")
            rays += len(pos) * p
        coverage = {"navigable_cells": int(nav.sum()), "unobserved_lattice": before,
                    "unobserved": int((nav & ~acc.explorable).sum()), "extra_points": int(len(pts)),
                    "extra_views": int(len(pts) * len(ALL_HEADINGS))}
    return FloorCapture(acc, caps, rays, seconds, cpu, coverage)


def _slices(grid: MapGrid, window: MapGrid) -> tuple[slice, slice]:
    """Rows and columns of ``grid`` that the crop ``window`` covers."""
    r0, c0 = grid.world_to_cell(window.origin_x + window.resolution / 2, window.origin_z + window.resolution / 2)
    return slice(int(r0), int(r0) + window.shape[0]), slice(int(c0), int(c0) + window.shape[1])


def _cast(caster: SceneCaster, block: ViewBlock, acc: VoteAccumulator, positions: np.ndarray, seconds: dict,
          cpu: dict, progress: bool, desc: str) -> None:
    """Cast the views at ``positions`` (all of ``block``'s headings at each point, in order) and vote them."""
    with stages.bar(len(positions), desc, "view", disable=not progress) as bar:
        for batch in iter_batches(len(positions), block.views_per_batch):
            t1, c1 = time.perf_counter(), time.process_time()
            rays = block.batch(positions[batch], fill=not caster.makes_rays)
            t2, c2 = time.perf_counter(), time.process_time()
            depth, faces = caster.cast_batch(rays, acc.far_limits(rays) if caster.far_limits else None)
            t3, c3 = time.perf_counter(), time.process_time()
            acc.add(rays, depth, faces, caster.face_class)
            t4, c4 = time.perf_counter(), time.process_time()
            for key, (a, b, ca, cb) in (("rays", (t1, t2, c1, c2)), ("raycast", (t2, t3, c2, c3)),
                                        ("vote", (t3, t4, c3, c4))):
                seconds[key] += b - a
                cpu[key] += cb - ca
            bar.update(batch.stop - batch.start)
