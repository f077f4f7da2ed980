"""Objects of a synthetic house: labelled groups of boxes with a pose, and the box-mesh arithmetic.

An object is a set of axis-aligned boxes in its own frame (metres, +Y up, bottom at y = 0, the front
facing local +Z, the back at local -Z) placed in the world frame by an origin and a yaw about +Y.
A yaw ``t`` maps a local point ``(x, y, z)`` to ``(x cos t + z sin t, y, -x sin t + z cos t)`` (the
right-handed rotation about +Y used by Habitat headings), then adds the origin.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

#: Corners of the unit box centred at 0 and its 12 outward-facing triangles (same as trimesh.creation.box).
_UNIT_V = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)], dtype=np.float64)
_UNIT_F = np.array([[1, 3, 0], [4, 1, 0], [0, 3, 2], [2, 4, 0], [1, 7, 3], [5, 1, 4],
                    [5, 7, 1], [3, 7, 2], [6, 4, 2], [2, 7, 6], [6, 5, 4], [7, 5, 6]], dtype=np.int64)


def draw_uniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    """``rng.uniform(lo, hi)`` that tolerates a range closed to a point by rounding (``hi`` a hair below ``lo``)."""
    return float(rng.uniform(lo, max(lo, hi)))


def rotation_y(yaw: float) -> np.ndarray:
    """3 x 3 matrix of the rotation by ``yaw`` about +Y (acts on column vectors)."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def box_mesh(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vertices ``(8K, 3)`` and faces ``(12K, 3)`` of K boxes given by their min and max corners ``(K, 3)``."""
    lo, hi = np.atleast_2d(lo).astype(np.float64), np.atleast_2d(hi).astype(np.float64)
    centre, size = (lo + hi) / 2.0, hi - lo
    verts = centre[:, None, :] + _UNIT_V[None, :, :] * size[:, None, :]
    faces = _UNIT_F[None, :, :] + 8 * np.arange(len(lo))[:, None, None]
    return verts.reshape(-1, 3), faces.reshape(-1, 3)


@dataclass(eq=False)
class SynthObject:
    """One labelled object: boxes in its own frame, a pose, and what the ground truth says about it.

    Attributes:
        instance_id: unique id in the house, 0-based, in creation order (also the MP3D object index).
        cls: mpcat40 class name (``sofa``, ``wall``...).
        raw: the raw category name written in the MP3D ``.house`` and HM3D ``.semantic.txt``
            (a ``raw_category`` of Matterport's ``category_mapping.tsv``, e.g. ``kitchen cabinet``).
        storey: index of the storey it stands on.
        region: index of the room (MP3D region) it belongs to, -1 for storey-wide objects.
        lo, hi: ``(K, 3)`` min and max corners of its boxes in its own frame.
        origin: world position of its frame's origin.
        yaw: rotation about +Y in radians.
        support: instance id of the object it stands on (a cushion's sofa, a sink's counter), or None.
        kind: what the generator made (``dining_chair``, ``lintel``...), for people reading the truth.
    """

    instance_id: int
    cls: str
    raw: str
    storey: int
    region: int
    lo: np.ndarray
    hi: np.ndarray
    origin: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw: float = 0.0
    support: int | None = None
    kind: str = ""

    def __post_init__(self) -> None:
        self.lo = np.atleast_2d(np.asarray(self.lo, dtype=np.float64))
        self.hi = np.atleast_2d(np.asarray(self.hi, dtype=np.float64))
        self.origin = np.asarray(self.origin, dtype=np.float64).reshape(3)

    @property
    def name(self) -> str:
        """The node name in the GLB: ``<class>_<instance_id>``."""
        return f"{self.cls}_{self.instance_id}"

    def to_world(self, points: np.ndarray) -> np.ndarray:
        """Local points ``(N, 3)`` in world coordinates."""
        return np.asarray(points, dtype=np.float64) @ rotation_y(self.yaw).T + self.origin

    def mesh(self) -> tuple[np.ndarray, np.ndarray]:
        """World vertices and faces of all its boxes."""
        verts, faces = box_mesh(self.lo, self.hi)
        return self.to_world(verts), faces

    @property
    def n_faces(self) -> int:
        return 12 * len(self.lo)

    @property
    def local_box(self) -> tuple[np.ndarray, np.ndarray]:
        """Min and max corner of the union of its boxes in its own frame."""
        return self.lo.min(axis=0), self.hi.max(axis=0)

    def footprint(self) -> np.ndarray:
        """``(4, 2)`` world (x, z) corners of its oriented bounding rectangle, in order around it."""
        lo, hi = self.local_box
        corners = np.array([[lo[0], 0.0, lo[2]], [hi[0], 0.0, lo[2]], [hi[0], 0.0, hi[2]], [lo[0], 0.0, hi[2]]])
        return self.to_world(corners)[:, [0, 2]]

    def bbox(self) -> tuple[np.ndarray, np.ndarray]:
        """World axis-aligned bounding box (min, max)."""
        verts, _ = self.mesh()
        return verts.min(axis=0), verts.max(axis=0)

    def obb(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Oriented box in the world: centre ``(3,)``, axes ``(3, 3)`` (rows: local x, y, z) and half sizes ``(3,)``."""
        lo, hi = self.local_box
        centre = self.to_world(((lo + hi) / 2.0)[None])[0]
        return centre, rotation_y(self.yaw).T.copy(), (hi - lo) / 2.0

    def area(self) -> float:
        """Surface area of its boxes (sum over boxes, overlaps counted twice)."""
        s = self.hi - self.lo
        return float(2.0 * np.sum(s[:, 0] * s[:, 1] + s[:, 1] * s[:, 2] + s[:, 0] * s[:, 2]))


def rects_overlap(a: np.ndarray, b: np.ndarray, tol: float = 1e-6) -> bool:
    """True if two convex polygons ``(N, 2)`` overlap by more than ``tol`` (separating-axis test)."""
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        normals = np.stack([-edges[:, 1], edges[:, 0]], axis=1)
        norms = np.linalg.norm(normals, axis=1, keepdims=True)
        normals = normals / np.where(norms > 0, norms, 1.0)
        pa, pb = a @ normals.T, b @ normals.T
        if np.any((pa.max(axis=0) <= pb.min(axis=0) + tol) | (pb.max(axis=0) <= pa.min(axis=0) + tol)):
            return False
    return True


def polygon_inside(inner: np.ndarray, outer: np.ndarray, tol: float = 1e-6) -> bool:
    """True if every corner of ``inner`` lies inside the convex polygon ``outer`` (either orientation)."""
    edges = np.roll(outer, -1, axis=0) - outer
    rel = inner[:, None, :] - outer[None, :, :]
    cross = edges[None, :, 0] * rel[:, :, 1] - edges[None, :, 1] * rel[:, :, 0]
    return bool(np.all(cross >= -tol) or np.all(cross <= tol))


#: Matterport region label codes used for rooms, and their names (habitat-sim Mp3dSemanticScene).
REGION_NAMES = {"l": "living room", "k": "kitchen", "b": "bedroom", "a": "bathroom", "o": "office",
                "d": "dining room", "h": "hallway", "z": "other room"}


@dataclass
class SynthRoom:
    """A room: its MP3D region index, label code and interior rectangle ``(x0, z0, x1, z1)`` (inside the walls)."""

    region: int
    storey: int
    code: str
    rect: tuple[float, float, float, float]

    @property
    def type(self) -> str:
        return REGION_NAMES.get(self.code, "other room")

    def polygon(self) -> list[list[float]]:
        x0, z0, x1, z1 = self.rect
        return [[x0, z0], [x1, z0], [x1, z1], [x0, z1]]


@dataclass
class SynthStorey:
    """A storey: its floor and ceiling heights, rooms, door openings and the stair hole in its floor.

    ``openings`` are door gaps (rectangles through the wall thickness, floor you can walk on) and ``holes``
    are parts of the floor that are missing (the stair well of an upper storey).
    """

    index: int
    floor_y: float
    ceiling_y: float
    rooms: list[SynthRoom]
    openings: list[tuple[float, float, float, float]]
    holes: list[tuple[float, float, float, float]]


def _shrunk(poly: np.ndarray, by: float = 0.5) -> np.ndarray:
    """A convex polygon (pixel units) with every edge moved inwards by ``by`` (at most just under half its width)."""
    edges = np.roll(poly, -1, axis=0) - poly
    lengths = np.linalg.norm(edges, axis=1)
    if np.any(lengths < 1e-12):
        return poly
    area2 = np.sum(poly[:, 0] * np.roll(poly[:, 1], -1) - np.roll(poly[:, 0], -1) * poly[:, 1])
    sign = 1.0 if area2 > 0 else -1.0
    normals = sign * np.stack([-edges[:, 1], edges[:, 0]], axis=1) / lengths[:, None]   # inward
    width = np.min(np.abs((poly[None, :, :] - poly[:, None, :]) @ normals.T).max(axis=0))
    d = min(by, 0.5 * width - 1e-3) if width > 2e-3 else 0.0
    n_next, n_prev = normals, np.roll(normals, 1, axis=0)
    denom = 1.0 + np.sum(n_next * n_prev, axis=1, keepdims=True)
    return poly + d * (n_next + n_prev) / np.where(denom > 1e-9, denom, 1.0)


def fill_polygons(shape: tuple[int, int], polygons: list[np.ndarray], value: int = 1,
                  out: np.ndarray | None = None) -> np.ndarray:
    """Rasterise convex polygons given in pixel coordinates (cell centres at integers) into a uint8 mask.

    A cell is marked when its centre lies inside a polygon. ``cv2.fillPoly`` marks every pixel within
    half a pixel of the polygon, so each polygon is first shrunk by half a pixel; one thinner than a cell
    still marks the cells along it. Each polygon gets its own call, because one call with several
    polygons fills by the even-odd rule and would cancel where they overlap.
    """
    mask = np.zeros(shape, np.uint8) if out is None else out
    for poly in polygons:
        pts = np.round(_shrunk(np.asarray(poly, dtype=np.float64)) * 256.0).astype(np.int32)
        cv2.fillPoly(mask, [pts], value, lineType=cv2.LINE_8, shift=8)
    return mask
