"""The navigable area of a floor on a :class:`~somgen.grid.MapGrid`.

A cell is navigable when (defaults = Habitat's NavMeshSettings: agent height 1.5 m, radius 0.1 m,
max climb 0.2 m, max slope 45 deg):

1. *walkable*: a ray cast straight down from ``floor_y + max_climb`` at the cell centre first hits an
   upward-facing triangle (normal within ``max_slope_deg`` of +Y, from its winding) no lower than
   ``floor_y - max_climb``; all cells in one call of the mesh's ray engine (:func:`mesh_caster`);
2. *unobstructed*: no geometry lies in the body band ``(floor_y + max_climb, floor_y + agent_height)``
   within ``agent_radius`` of the cell. Every triangle overlapping the band is clipped to it, projected
   on the floor plane and rasterised conservatively (every cell its projection touches; vertical walls
   included, a border touch counts), and every cell whose centre lies within ``agent_radius``
   of a touched cell is blocked (:func:`clearance_kernel`). As the geometry lies somewhere in the
   touched cells, a navigable cell's centre is guaranteed to be at least ``agent_radius`` from all
   of it; the price is at most about one cell of extra margin;
3. *connected*: it belongs to the largest 8-connected component of walkable, unobstructed cells.

The band is measured from the floor height, like the SOM's obstacle band (DESIGN.md), so a cell on
a step up to ``max_climb`` is walkable and an obstacle counts the same wherever the agent stands.
"""
from __future__ import annotations

import weakref

import numpy as np

from ..errors import SomgenError
from ..grid import MapGrid
from ..kernels import HALF_DIAGONAL, disk
from ..reduce import fold
from . import mesh_native
from .floors import Floor, walkable_faces
from .mesh import LabelledMesh

#: Geometry within this many cells of a cell boundary touches the cells on both sides, so that float
#: noise (float32 files, frame conversions) never moves an obstacle from one cell to its neighbour.
TOUCH_TOL = 1e-4
#: Triangles reaching less than this (metres) into the body band do not count as in it, for the same reason.
HEIGHT_TOL = 1e-5

#: Triangles rasterised at a time by :func:`obstacle_cells` (bounds its memory, not its result).
TRIANGLES_PER_CHUNK = 1 << 18

_CASTERS: dict[int, tuple[np.ndarray, np.ndarray, str, object]] = {}


def mesh_caster(mesh: LabelledMesh, engine: str | None = None):
    """The ray engine built on ``mesh``'s triangles, once per mesh object: floors, the navigable area and the
    captures share its one BVH.

    ``engine`` None: the engine the mesh already has (built again if its arrays were replaced), else
    ``auto``'s (:func:`somgen.capture.engines.make_caster`). A named engine replaces another one the mesh
    had (the old BVH is let go before the new one is built), so a build with ``--engine E`` builds one BVH,
    E's, made before its floors are found: floors, navigable area and captures are all cast by E. Threads
    are not the caster's: each cast may give its own (:class:`somgen.capture.raycast.SceneCaster`).
    """
    from ..capture.engines import make_caster, resolve

    key = id(mesh)
    hit = _CASTERS.pop(key, None)
    name = None if engine is None else resolve(engine)
    if hit is not None and hit[0] is mesh.vertices and hit[1] is mesh.faces and name in (None, hit[2]):
        _CASTERS[key] = hit
        return hit[3]
    if hit is None:
        weakref.finalize(mesh, _CASTERS.pop, key, None)
    name = name or (hit[2] if hit is not None else resolve("auto"))
    hit = None   # (the old caster's last reference here: freed before the new BVH is built)
    caster = make_caster(mesh.vertices, mesh.faces, name)
    _CASTERS[key] = (mesh.vertices, mesh.faces, name, caster)
    return caster


def face_normal_y(mesh: LabelledMesh, faces: np.ndarray) -> np.ndarray:
    """Y component of the unit normal (from the winding) of each triangle id in ``faces`` (0 for a miss and
    for a zero-area triangle): the per-triangle normals :func:`~somgen.scene.floors.face_geometry` made."""
    from .floors import face_geometry

    ok = faces < len(mesh.faces)
    out = np.zeros(len(faces), dtype=np.float64)
    out[ok] = face_geometry(mesh).ny[faces[ok]]
    return out


def floor_extent(mesh: LabelledMesh, floor: Floor, max_climb: float = 0.2, max_slope_deg: float = 45.0
                 ) -> tuple[float, float, float, float]:
    """World box ``(xmin, zmin, xmax, zmax)`` of the walkable triangles within ``max_climb`` of the floor."""
    idx, cen, areas = walkable_faces(mesh, max_slope_deg)
    sel = idx[(np.abs(cen[:, 1] - floor.floor_y) <= max_climb) & (areas > 0)]
    if len(sel) == 0:
        raise SomgenError(mesh.report.get("path"), f"no walkable surface at the height of floor {floor.index} "
                          f"(y = {floor.floor_y:.2f} m)", "check the floor heights (`floor`) and the up axis (`up`)", ("floor", "up"))
    pts = mesh.vertices[mesh.faces[sel].ravel()]
    return (float(pts[:, 0].min()), float(pts[:, 2].min()), float(pts[:, 0].max()), float(pts[:, 2].max()))


def walkable_cells(mesh: LabelledMesh, floor: Floor, grid: MapGrid, max_climb: float = 0.2,
                   max_slope_deg: float = 45.0) -> np.ndarray:
    """(H, W) bool: the first surface below ``floor_y + max_climb`` at each cell centre is walkable and at floor height.

    Rays are cast only over the cells of the floor's walkable extent (all of them in one call).
    """
    out = np.zeros(grid.shape, dtype=bool)
    try:
        xmin, zmin, xmax, zmax = floor_extent(mesh, floor, max_climb, max_slope_deg)
    except SomgenError:
        return out
    (r0, r1), (c0, c1) = grid.world_to_cell(np.array([xmin, xmax]), np.array([zmin, zmax]))
    r0, c0 = max(int(r0), 0), max(int(c0), 0)
    r1, c1 = min(int(r1), grid.shape[0] - 1), min(int(c1), grid.shape[1] - 1)
    if r0 > r1 or c0 > c1:
        return out
    sub = grid.crop(r0, c0, r1 - r0 + 1, c1 - c0 + 1)
    x, z = sub.cell_centres()
    top = floor.floor_y + max_climb + 1e-4
    rays = np.zeros(sub.shape + (6,), dtype=np.float32)
    rays[..., 0], rays[..., 1], rays[..., 2], rays[..., 4] = x, top, z, -1.0
    t, faces = mesh_caster(mesh).cast(rays.reshape(-1, 6))
    t = t.reshape(sub.shape)
    ny = face_normal_y(mesh, faces).reshape(sub.shape)
    with np.errstate(invalid="ignore"):
        out[r0:r1 + 1, c0:c1 + 1] = (np.isfinite(t) & (top - t >= floor.floor_y - max_climb)
                                     & (ny >= np.cos(np.radians(max_slope_deg)) - 1e-6))
    return out


def _clip_points(tri: np.ndarray, lo: float, hi: float) -> tuple[np.ndarray, np.ndarray]:
    """Floor-plane points spanning each triangle's part inside ``lo <= y <= hi``.

    Returns ``(T, 9, 2)`` (x, z) candidates (3 corners, 6 edge/plane crossings) and a ``(T, 9)``
    validity mask; the clipped polygon is the convex hull of the valid ones.
    """
    y = tri[:, :, 1]
    pts = [tri[:, :, [0, 2]]]
    valid = [(y >= lo) & (y <= hi)]
    a, b = tri, tri[:, [1, 2, 0]]
    ya, yb = a[:, :, 1], b[:, :, 1]
    for c in (lo, hi):
        with np.errstate(invalid="ignore", divide="ignore"):
            s = (c - ya) / (yb - ya)
        ok = (ya != yb) & (s >= 0) & (s <= 1)
        s = np.where(ok, s, 0.0)
        pts.append((a + s[..., None] * (b - a))[:, :, [0, 2]])
        valid.append(ok)
    return np.concatenate(pts, axis=1), np.concatenate(valid, axis=1)


def obstacle_cells(mesh: LabelledMesh, grid: MapGrid, lo: float, hi: float, max_pairs: int = 2_000_000) -> np.ndarray:
    """(H, W) bool: cells touched by the floor-plane projection of the geometry inside ``lo < y < hi``.

    Exact conservative rasterisation: each triangle is clipped to the band (triangles wholly inside
    keep their corners), and tested against each cell of its bounding box by the separating-axis
    test, vectorised over (triangle, cell) pairs in chunks; touching a cell's border (within
    :data:`TOUCH_TOL`) counts. A bounding box one cell wide or high needs no test: a convex shape
    spanning it touches every cell of it.
    """
    from .floors import face_geometry

    geo = face_geometry(mesh)
    lib = geo.kernel()
    if lib is not None:
        return mesh_native.obstacle_cells(lib, mesh.vertices, mesh.faces, geo.ymin, geo.ymax,
                                          (grid.origin_x, grid.origin_z), grid.resolution, grid.shape, lo, hi,
                                          HEIGHT_TOL, TOUCH_TOL)
    out = np.zeros(grid.shape, dtype=bool)
    gx0, gz0, gx1, gz1 = grid.extent
    sel = np.flatnonzero((geo.ymax > lo + HEIGHT_TOL) & (geo.ymin < hi - HEIGHT_TOL))
    if len(sel) == 0:
        return out
    tri = mesh.vertices[mesh.faces[sel]]
    tx, tz = tri[:, :, 0], tri[:, :, 2]
    sel = sel[(fold(np.maximum, tx, 1) >= gx0) & (fold(np.minimum, tx, 1) <= gx1)
              & (fold(np.maximum, tz, 1) >= gz0) & (fold(np.minimum, tz, 1) <= gz1)]
    inside = (geo.ymin[sel] >= lo) & (geo.ymax[sel] <= hi)
    # Triangles go in chunks: the cells touched are a union, and memory stays bounded on any mesh.
    chunks = [(sub, clip) for part, clip in ((sel[inside], False), (sel[~inside], True))
              for sub in np.array_split(part, max(1, -(-len(part) // TRIANGLES_PER_CHUNK)))]
    for part, clip in chunks:
        if len(part):
            tri = mesh.vertices[mesh.faces[part]]
            if clip:
                pts, valid = _clip_points(tri, lo, hi)
            else:
                pts, valid = tri[:, :, [0, 2]], np.ones(tri.shape[:2], dtype=bool)
            _rasterise(out, grid, tri, pts, valid, max_pairs)
    return out


def _rasterise(out: np.ndarray, grid: MapGrid, tri: np.ndarray, pts: np.ndarray, valid: np.ndarray,
               max_pairs: int) -> None:
    """Mark in ``out`` the cells touched by the convex hulls of the valid (x, z) points of each triangle."""
    row, col = grid.world_to_continuous(pts[..., 0], pts[..., 1])
    uv = np.stack([col, row], axis=-1)  # cell units: cell (r, c) spans [c, c+1] x [r, r+1]
    lo_uv = fold(np.minimum, np.where(valid[..., None], uv, np.inf), 1)
    hi_uv = fold(np.maximum, np.where(valid[..., None], uv, -np.inf), 1)
    keep = fold(np.logical_or, valid, 1)
    rows, cols = grid.shape
    c0 = np.maximum(np.floor(lo_uv[:, 0] - TOUCH_TOL), 0)
    r0 = np.maximum(np.floor(lo_uv[:, 1] - TOUCH_TOL), 0)
    c1 = np.minimum(np.floor(hi_uv[:, 0] + TOUCH_TOL), cols - 1)
    r1 = np.minimum(np.floor(hi_uv[:, 1] + TOUCH_TOL), rows - 1)
    keep &= (c0 <= c1) & (r0 <= r1)
    tri, uv, valid = tri[keep], uv[keep], valid[keep]
    c0, r0, c1, r1 = (a[keep].astype(np.int64) for a in (c0, r0, c1, r1))
    w, h = c1 - c0 + 1, r1 - r0 + 1
    thin = (w == 1) | (h == 1)
    one = thin & (w * h == 1)
    out[r0[one], c0[one]] = True
    line = thin & ~one
    if line.any():
        n = (w * h)[line]
        k = np.repeat(np.arange(int(line.sum())), n)
        local = np.arange(len(k)) - np.repeat(np.cumsum(n) - n, n)
        ww = w[line][k]
        out[r0[line][k] + local // ww, c0[line][k] + local % ww] = True
    full = ~thin
    if not full.any():
        return
    tri, uv, valid, c0, r0, w, h = (a[full] for a in (tri, uv, valid, c0, r0, w, h))
    # Separating axes: normals of the 3 projected edges and of the band-plane crossings (iso-height lines).
    trow, tcol = grid.world_to_continuous(tri[..., 0], tri[..., 2])
    tuv = np.stack([tcol, trow], axis=-1)
    edges = tuv[:, [1, 2, 0]] - tuv
    axes = np.concatenate([np.stack([-edges[..., 1], edges[..., 0]], axis=-1),
                           _iso_normal(tri)[:, None, :]], axis=1)  # (T, 4, 2)
    proj = np.einsum("tpk,tak->tap", uv, axes)  # (T, 4, P)
    pmin = fold(np.minimum, np.where(valid[:, None, :], proj, np.inf), 2)
    pmax = fold(np.maximum, np.where(valid[:, None, :], proj, -np.inf), 2)
    radius = 0.5 * fold(np.add, np.abs(axes), 2) + TOUCH_TOL * np.linalg.norm(axes, axis=2)  # cell half-extent + tolerance
    n = w * h
    bounds = np.concatenate([[0], np.cumsum(n)])
    start = 0
    while start < len(n):
        stop = max(int(np.searchsorted(bounds, bounds[start] + max_pairs, side="right")) - 1, start + 1)
        sl = slice(start, stop)
        k = np.repeat(np.arange(start, stop), n[sl])
        local = np.arange(len(k)) - np.repeat(bounds[sl] - bounds[start], n[sl])
        cc, rr = c0[k] + local % w[k], r0[k] + local // w[k]
        centre = np.stack([cc + 0.5, rr + 0.5], axis=-1)
        cproj = np.einsum("nk,nak->na", centre, axes[k])
        overlap = fold(np.logical_and, (pmax[k] >= cproj - radius[k]) & (pmin[k] <= cproj + radius[k]), 1)
        out[rr[overlap], cc[overlap]] = True
        start = stop


def _iso_normal(tri: np.ndarray) -> np.ndarray:
    """Floor-plane normal ``(nx, nz)`` of each triangle's iso-height lines (zero for horizontal triangles)."""
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    return np.stack([n[:, 0], n[:, 2]], axis=-1)


def clearance_kernel(radius_cells: float) -> np.ndarray:
    """The blocking kernel of a touched cell: the one disk (:func:`somgen.kernels.disk`) of the radius
    grown by :data:`~somgen.kernels.HALF_DIAGONAL`.

    The geometry lies somewhere in a touched cell, at most half a diagonal from its centre, so every
    cell whose centre may lie within ``radius_cells`` of it is within the grown radius of the centre.
    """
    return disk(radius_cells + HALF_DIAGONAL)


def navigable_mask(mesh: LabelledMesh, floor: Floor, grid: MapGrid, agent_height: float = 1.5,
                   agent_radius: float = 0.1, max_climb: float = 0.2, max_slope_deg: float = 45.0,
                   connected: bool = True, allowed=None, layers: dict | None = None) -> np.ndarray:
    """(H, W) bool navigable cells of ``floor`` on ``grid`` (see the module docstring).

    ``connected=False`` skips step 3 (all walkable, unobstructed cells). ``allowed`` limits the cells
    before step 3 (the indoor mask): an (H, W) bool mask, or a function of the touched-cell mask that
    returns one. ``layers``, when given, receives the ``walkable``, ``blocked`` (obstructed) and
    ``allowed`` masks. Raises SomgenError naming the scene when no cell is navigable.
    """
    import cv2

    walk = walkable_cells(mesh, floor, grid, max_climb, max_slope_deg)
    obstacles = obstacle_cells(mesh, grid, floor.floor_y + max_climb, floor.floor_y + agent_height)
    if callable(allowed):
        allowed = allowed(obstacles)
    if agent_radius > 0:
        kernel = clearance_kernel(agent_radius / grid.resolution)
        obstacles = cv2.dilate(obstacles.astype(np.uint8), kernel).astype(bool)
    free = walk & ~obstacles
    if layers is not None:
        layers.update(walkable=walk, blocked=obstacles, allowed=allowed)
    if allowed is not None:
        free &= allowed
    if connected and free.any():
        count, labels, stats, _ = cv2.connectedComponentsWithStats(free.astype(np.uint8), connectivity=8)
        largest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        free = labels == largest
    if not free.any():
        raise SomgenError(mesh.report.get("path"), f"no navigable area on floor {floor.index} (y = {floor.floor_y:.2f} m): "
                          f"no walkable cell with {agent_height:g} m of clearance and {agent_radius:g} m of room",
                          "check the floor height, the up axis (`up`) and the agent size", ("up",))
    return free
