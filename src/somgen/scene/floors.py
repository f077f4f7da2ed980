"""Floors (storeys) of a scene: from the source's levels, else from the heights of walkable surfaces.

A *walkable* triangle faces up: its normal (from its winding, as in Recast/Habitat) is within
``max_slope_deg`` of +Y. Without source levels, a floor is a height that carries a lot of walkable
area with room for the agent above it:

1. the walkable area is binned by height (1 cm) and smoothed over ``eps`` (0.25 m);
2. candidate heights are the peaks of that histogram, taken greedily (each suppresses its own
   ``eps / 2``); a candidate's surface is the walkable triangles within ``eps / 2``, its height their
   area-weighted median;
3. a candidate is kept if at least ``min_area_m2`` of its surface has ``agent_height`` of clearance
   above (rays cast up from points sampled on it, ignoring anything lower than ``max_climb``): its
   *clear area*; and, unless it is the lowest large walkable height of the scene, something stands on
   it (at least ``min_standing_m2`` of triangles in its body band [h + max_climb, h + agent_height]
   over its extent): this rejects roofs and the tops of ceiling slabs;
4. kept candidates become floors by decreasing clear area, each suppressing every other within
   ``agent_height`` (two storeys cannot be closer than a person is tall), so bed tops, table tops and
   stair steps, smaller than the floor they stand on, never become floors.
"""
from __future__ import annotations

import weakref
from dataclasses import dataclass, field

import numpy as np

from ..errors import SomgenError
from ..reduce import fold
from . import mesh_native
from .mesh import LabelledMesh


@dataclass
class Floor:
    """One storey: its floor height, the next storey's floor height (or +inf) and its walkable area."""

    index: int
    floor_y: float
    top_y: float
    area_m2: float
    label: str = ""


@dataclass
class FaceGeometry:
    """Per-triangle quantities of a mesh that floors and navigable area reuse."""

    ny: np.ndarray   # the unit normals' y (up) component, 0 for a zero-area triangle: all that is read of them
    areas: np.ndarray
    centroids: np.ndarray
    ymin: np.ndarray
    ymax: np.ndarray
    #: :func:`walkable_faces` by slope limit (made on first use).
    walkable: dict = field(default_factory=dict, repr=False)
    #: Whether the compiled mesh kernel made these, its face indexes checked once (the other kernels on this
    #: mesh rely on it; False: numpy made them, so numpy does the rest too).
    compiled: bool = False

    def kernel(self):
        """The compiled mesh kernel where it made these (the other kernels rely on its check of the face
        indexes), else None: the numpy code does the rest too."""
        return mesh_native.kernel() if self.compiled else None


_GEOMETRY: dict[int, tuple[np.ndarray, np.ndarray, FaceGeometry]] = {}


def face_geometry(mesh: LabelledMesh) -> FaceGeometry:
    """:class:`FaceGeometry` of ``mesh``, computed once per mesh object (and again if its arrays are replaced)."""
    key = id(mesh)
    hit = _GEOMETRY.get(key)
    if hit is not None and hit[0] is mesh.vertices and hit[1] is mesh.faces:
        return hit[2]
    lib = mesh_native.kernel()
    if lib is not None and mesh_native.indexes_ok(mesh.vertices, mesh.faces):
        geo = FaceGeometry(*mesh_native.face_geometry(lib, mesh.vertices, mesh.faces), compiled=True)
    else:
        geo = _face_geometry_numpy(mesh)
    if hit is None:
        weakref.finalize(mesh, _GEOMETRY.pop, key, None)
    _GEOMETRY[key] = (mesh.vertices, mesh.faces, geo)
    return geo


def _face_geometry_numpy(mesh: LabelledMesh) -> FaceGeometry:
    """:func:`face_geometry` in numpy (the reference the compiled kernel equals)."""
    tri = mesh.triangles
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(cross, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        ny = np.where(norm > 0, cross[:, 1] / norm, 0.0)
    areas = norm / 2.0
    ys = tri[:, :, 1]   # reductions over the corners by somgen.reduce.fold: the same values, faster
    return FaceGeometry(ny, areas, fold(np.add, tri, 1) / 3.0, fold(np.minimum, ys, 1), fold(np.maximum, ys, 1))


def walkable_faces(mesh: LabelledMesh, max_slope_deg: float = 45.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Indices, centroids ``(K, 3)`` and areas of the triangles facing up within ``max_slope_deg``."""
    geo = face_geometry(mesh)
    key = float(max_slope_deg)
    if key not in geo.walkable:   # floors, their checks and the navigable area ask several times
        idx = np.flatnonzero(geo.ny >= np.cos(np.radians(max_slope_deg)) - 1e-12)
        geo.walkable[key] = tuple(_frozen(a) for a in (idx, geo.centroids[idx], geo.areas[idx]))
    return geo.walkable[key]


def _frozen(a: np.ndarray) -> np.ndarray:
    """``a`` made read-only (cached arrays handed to every caller)."""
    a.flags.writeable = False
    return a


def _weighted_median(values: np.ndarray, weights: np.ndarray) -> float:
    order = np.argsort(values, kind="stable")
    cum = np.cumsum(weights[order])
    return float(values[order][np.searchsorted(cum, cum[-1] / 2.0)])


class _HeightHistogram:
    """Walkable area binned by height and smoothed over a window, for peak picking."""

    def __init__(self, heights: np.ndarray, areas: np.ndarray, window: float, bin_size: float = 0.01) -> None:
        self.bin = bin_size
        self.y0 = float(np.floor(heights.min() / bin_size) * bin_size) - window
        n = int(np.ceil((heights.max() - self.y0 + window) / bin_size)) + 1
        raw = np.bincount(((heights - self.y0) / bin_size).astype(np.int64), weights=areas, minlength=n)[:n]
        half = max(int(round(window / 2.0 / bin_size)), 0)
        cum = np.concatenate([[0.0], np.cumsum(raw)])
        lo, hi = np.clip(np.arange(n) - half, 0, n), np.clip(np.arange(n) + half + 1, 0, n)
        self.smooth = cum[hi] - cum[lo]

    def centre(self, b: int) -> float:
        return self.y0 + (b + 0.5) * self.bin

    def bins_within(self, y: float, dist: float) -> slice:
        lo = int(np.floor((y - dist - self.y0) / self.bin))
        hi = int(np.ceil((y + dist - self.y0) / self.bin)) + 1
        return slice(max(lo, 0), max(hi, 0))


class _HeightIndex:
    """The faces whose height lies within a distance of a peak, as ascending indices: the same faces, in the
    same order, as the mask ``abs(heights - peak) <= dist``, from one sort of the heights instead of a pass
    over every walkable face per candidate peak."""

    def __init__(self, heights: np.ndarray) -> None:
        self.heights = heights
        self.order = np.argsort(heights, kind="stable")
        self.sorted = heights[self.order]

    def __call__(self, peak: float, dist: float) -> np.ndarray:
        slack = 1e-9 * max(1.0, abs(peak))     # the sorted range may hold a few more; the mask's own test decides
        a = np.searchsorted(self.sorted, peak - dist - slack, side="left")
        b = np.searchsorted(self.sorted, peak + dist + slack, side="right")
        cand = np.sort(self.order[a:b])
        return cand[np.abs(self.heights[cand] - peak) <= dist]


def level_floor_height(mesh: LabelledMesh, ylo: float, yhi: float,
                       xz_box: tuple[float, float, float, float] | None = None, agent_height: float = 1.5,
                       max_climb: float = 0.2, max_slope_deg: float = 45.0, window: float = 0.2,
                       samples: int = 1000, max_peaks: int = 6) -> float | None:
    """Floor height of a source level: the walkable height in ``[ylo, yhi]`` (and over ``xz_box`` =
    (xmin, zmin, xmax, zmax)) with the most area that has ``agent_height`` of clearance above.

    Peaks of the walkable-area histogram (smoothed over ``window``) are tried largest first; the top
    of the slab under the level (the storey below's ceiling) has no clearance and loses to the floor
    just above it. None when the range holds no walkable surface with clearance.
    """
    idx, cen, areas = walkable_faces(mesh, max_slope_deg)
    keep = (cen[:, 1] >= ylo) & (cen[:, 1] <= yhi) & (areas > 0)
    if xz_box is not None:
        xmin, zmin, xmax, zmax = xz_box
        keep &= (cen[:, 0] >= xmin) & (cen[:, 0] <= xmax) & (cen[:, 2] >= zmin) & (cen[:, 2] <= zmax)
    if not keep.any():
        return None
    idx, cen, areas = idx[keep], cen[keep], areas[keep]
    hist = _HeightHistogram(cen[:, 1], areas, window)
    smooth = hist.smooth.copy()
    best, best_score = None, 0.0
    for _ in range(max_peaks):
        b = int(np.argmax(smooth))
        if smooth[b] <= 0:
            break
        peak = hist.centre(b)
        near = np.abs(cen[:, 1] - peak) <= window / 2.0
        smooth[hist.bins_within(peak, window / 2.0)] = -1.0
        score = areas[near].sum() * _clear_fraction(mesh, idx[near], areas[near], agent_height, max_climb, samples)
        if score > best_score:
            best, best_score = _weighted_median(cen[near, 1], areas[near]), score
    return best


def walkable_area(mesh: LabelledMesh, floor_y: float, max_climb: float = 0.2, max_slope_deg: float = 45.0) -> float:
    """Area of walkable triangles whose centroid lies within ``max_climb`` of ``floor_y``."""
    _, cen, areas = walkable_faces(mesh, max_slope_deg)
    return float(areas[np.abs(cen[:, 1] - floor_y) <= max_climb].sum())


def _sample_points(mesh: LabelledMesh, faces: np.ndarray, areas: np.ndarray, n: int,
                   rng: np.random.Generator) -> np.ndarray:
    """``n`` points uniformly distributed over the triangles ``faces`` (ids) of ``mesh`` (area-weighted); only
    the picked triangles' corners are gathered."""
    pick = rng.choice(len(faces), size=n, p=areas / areas.sum())
    u, v = rng.random(n), rng.random(n)
    flip = u + v > 1
    u, v = np.where(flip, 1 - u, u), np.where(flip, 1 - v, v)
    t = mesh.vertices[mesh.faces[faces[pick]]]
    return t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])


def _clear_fraction(mesh: LabelledMesh, faces: np.ndarray, areas: np.ndarray, agent_height: float,
                    max_climb: float, samples: int) -> float:
    """Fraction of a surface with ``agent_height`` of free space above (anything below ``max_climb`` ignored)."""
    from .navigable import mesh_caster

    pts = _sample_points(mesh, faces, areas, samples, np.random.default_rng(0))
    rays = np.zeros((len(pts), 6), dtype=np.float32)
    rays[:, :3] = pts + np.array([0.0, max_climb, 0.0])
    rays[:, 4] = 1.0
    t = mesh_caster(mesh).cast(rays)[0]
    return float(np.mean(t >= agent_height - max_climb))


def _standing_area(geo: FaceGeometry, box: tuple[float, float, float, float], lo: float, hi: float) -> float:
    """Area of triangles overlapping the height band (lo, hi) with their centroid over ``box``."""
    lib = geo.kernel()
    sel = (mesh_native.band_faces(lib, geo.ymin, geo.ymax, geo.centroids, lo, hi, box) if lib is not None
           else band_faces_numpy(geo, box, lo, hi))
    return float(geo.areas[sel].sum())


def band_faces_numpy(geo: FaceGeometry, box: tuple[float, float, float, float], lo: float, hi: float) -> np.ndarray:
    """Ascending ids of the faces overlapping ``(lo, hi)`` in y with their centroid over ``box``, in numpy
    (the reference :func:`somgen.scene.mesh_native.band_faces` equals)."""
    xmin, zmin, xmax, zmax = box
    cen = geo.centroids
    return np.flatnonzero((geo.ymax > lo) & (geo.ymin < hi) & (cen[:, 0] >= xmin) & (cen[:, 0] <= xmax)
                          & (cen[:, 2] >= zmin) & (cen[:, 2] <= zmax))


def _xz_box(mesh: LabelledMesh, faces: np.ndarray) -> tuple[float, float, float, float]:
    """``(xmin, zmin, xmax, zmax)`` of the triangles ``faces`` (ids) of ``mesh``."""
    tri = mesh.vertices[mesh.faces[faces]]
    x, z = tri[:, :, 0], tri[:, :, 2]
    return float(x.min()), float(z.min()), float(x.max()), float(z.max())


def _floors_from_levels(mesh: LabelledMesh, max_climb: float, max_slope_deg: float) -> list[Floor]:
    levels = sorted(mesh.levels, key=lambda lv: lv.floor_y)
    ys = [float(lv.floor_y) for lv in levels]
    return [Floor(index=k, floor_y=y, top_y=ys[k + 1] if k + 1 < len(ys) else float("inf"),
                  area_m2=walkable_area(mesh, y, max_climb, max_slope_deg), label=levels[k].label)
            for k, y in enumerate(ys)]


def find_floors(mesh: LabelledMesh, min_area_m2: float = 4.0, agent_height: float = 1.5, max_climb: float = 0.2,
                max_slope_deg: float = 45.0, eps: float = 0.25, min_standing_m2: float = 1.0,
                samples: int = 2000, use_levels: bool = True) -> list[Floor]:
    """Floors of ``mesh``, bottom to top (index 0 = lowest); see the module docstring.

    ``mesh.levels`` (from a ``.house`` or a ``.levels.json`` sidecar) win when present and
    ``use_levels``. ``top_y`` is the next floor's ``floor_y`` (+inf for the top floor). Raises
    SomgenError naming the scene when no floor is found.
    """
    if use_levels and mesh.levels:
        return _floors_from_levels(mesh, max_climb, max_slope_deg)
    path = mesh.report.get("path")
    idx, cen, areas = walkable_faces(mesh, max_slope_deg)
    keep = areas > 0
    idx, cen, areas = idx[keep], cen[keep], areas[keep]
    if areas.sum() < min_area_m2:
        raise SomgenError(path, f"no floor found: only {areas.sum():.2f} m2 of upward-facing surface "
                          f"(a floor needs {min_area_m2:g} m2)", "check the up axis (up='y' or up='z') and the face winding", ("up",))
    hist = _HeightHistogram(cen[:, 1], areas, eps)
    within = _HeightIndex(cen[:, 1])
    geo = face_geometry(mesh)
    big = np.flatnonzero(hist.smooth >= min_area_m2)
    lowest = hist.centre(int(big[0])) if len(big) else -np.inf
    smooth = hist.smooth.copy()
    candidates: list[tuple[float, float]] = []
    while True:
        b = int(np.argmax(smooth))
        if smooth[b] < min_area_m2:
            break
        peak = hist.centre(b)
        smooth[hist.bins_within(peak, eps / 2.0)] = -1.0
        near = within(peak, eps / 2.0)
        h = _weighted_median(cen[near, 1], areas[near])
        surf = idx[near]
        clear_area = float(areas[near].sum()) * _clear_fraction(mesh, surf, areas[near], agent_height, max_climb, samples)
        if clear_area < min_area_m2:
            continue
        if peak <= lowest + eps or _standing_area(geo, _xz_box(mesh, surf), h + max_climb, h + agent_height) >= min_standing_m2:
            candidates.append((clear_area, h))   # (the standing area is measured only where it decides)
    accepted: list[float] = []
    for _, h in sorted(candidates, key=lambda c: (-c[0], c[1])):
        if all(abs(h - a) >= agent_height for a in accepted):
            accepted.append(h)
    if not accepted:
        raise SomgenError(path, f"no floor found: no upward-facing surface of {min_area_m2:g} m2 with "
                          f"{agent_height:g} m of clearance above", "check the up axis (up='y' or up='z') and the face winding", ("up",))
    ys = sorted(accepted)
    return [Floor(index=k, floor_y=h, top_y=ys[k + 1] if k + 1 < len(ys) else float("inf"),
                  area_m2=walkable_area(mesh, h, max_climb, max_slope_deg)) for k, h in enumerate(ys)]
