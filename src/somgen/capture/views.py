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
from .. import stages

from ..grid import MapGrid
from .camera import PinholeCamera, ViewBlock
from .lattice import DEFAULT_HEADINGS, LATTICE_STEP, Captures, capture_poses
from .raycast import MAX_RAYS_PER_CALL, SceneCaster, iter_batches, views_per_batch
from .vote import H_MIN, VoteAccumulator


@dataclass(frozen=True)
class CaptureSettings:
    """Every setting of the capture procedure (recorded in each SOM's ``capture`` attribute)."""

    lattice_step: float = LATTICE_STEP
    headings: tuple[float, ...] = DEFAULT_HEADINGS
    camera_height: float = 1.25
    hfov: float = 90.0
    width: int = 128
    height: int = 128
    max_depth: float = 10.0
    h_min: float = H_MIN
    h_max: float = 1.5
    h_obstacle: float = 0.2
    max_rays_per_call: int = MAX_RAYS_PER_CALL
    agent: dict = field(default_factory=lambda: {"agent_height": 1.5, "agent_radius": 0.1, "max_climb": 0.2,
                                                 "max_slope_deg": 45.0})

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
    acc = VoteAccumulator(window, num_classes, floor_y, settings.h_max, settings.h_obstacle, settings.h_min,
                          settings.max_depth, max_views=len(caps))
    seconds = {"lattice": time.perf_counter() - t0, "rays": 0.0, "raycast": 0.0, "vote": 0.0}
    cpu = {"rays": 0.0, "raycast": 0.0, "vote": 0.0}
    with stages.bar(len(caps), desc, "view", disable=not progress) as bar:
        for batch in iter_batches(len(caps), block.views_per_batch):
            t1, c1 = time.perf_counter(), time.process_time()
            rays = block.batch(caps.positions[batch])
            t2, c2 = time.perf_counter(), time.process_time()
            depth, faces = caster.cast(rays.rays)
            t3, c3 = time.perf_counter(), time.process_time()
            acc.add(rays, depth, faces, caster.face_class)
            t4, c4 = time.perf_counter(), time.process_time()
            for key, (a, b, ca, cb) in (("rays", (t1, t2, c1, c2)), ("raycast", (t2, t3, c2, c3)),
                                        ("vote", (t3, t4, c3, c4))):
                seconds[key] += b - a
                cpu[key] += cb - ca
            bar.update(batch.stop - batch.start)
    return FloorCapture(acc, caps, len(caps) * p, seconds, cpu)
