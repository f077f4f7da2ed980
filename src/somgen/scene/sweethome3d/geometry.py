"""Meshes for a Sweet Home 3D home's structure: walls with their openings, floors and ceilings.

All inputs are plan centimetres; outputs are world-frame vertices in centimetres ``(x, y_up, z)``
with ``z = plan y`` (the caller divides by 100). Walls are cut into boxes along their length around
every door and window (each opening removes only its own vertical span), which keeps every piece a
closed box and needs no boolean mesh library.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.spatial import ConvexHull, QhullError

from ..polygons import ear_clip
from .parse import Sh3dPiece, Sh3dWall

#: Largest angle (radians) of one straight chord approximating a round wall.
ARC_STEP = np.pi / 24


@dataclass
class Opening:
    """A door or window as seen by walls: its plan footprint corners and absolute vertical span (cm)."""

    corners: np.ndarray
    axis: np.ndarray
    y0: float
    y1: float


def footprint_points(piece: Sh3dPiece, uv: np.ndarray) -> np.ndarray:
    """Plan points (cm) of unit-square coordinates ``uv`` ``(N, 2)`` of a piece's footprint: u along its
    width, v along its depth, (0.5, 0.5) its centre, turned by its ``angle``."""
    uv = np.asarray(uv, float)
    c, s = np.cos(piece.angle), np.sin(piece.angle)
    along, across = (uv[:, 0] - 0.5) * piece.width, (uv[:, 1] - 0.5) * piece.depth
    return np.column_stack([piece.x + along * c - across * s, piece.y + along * s + across * c])


def opening_of(piece: Sh3dPiece, level_elevation: float) -> Opening:
    """The footprint rectangle and vertical span a door or window cuts out of walls."""
    corners = footprint_points(piece, np.array([[0, 0], [0, 1], [1, 0], [1, 1]], float))
    y0 = level_elevation + piece.elevation
    return Opening(corners, np.array([np.cos(piece.angle), np.sin(piece.angle)]), y0, y0 + piece.height)


UNIT_SQUARE = np.array([[0, 0], [0, 1], [1, 1], [1, 0]], float)
_SVG_TOKEN = re.compile(r"[MmLlHhVvZzCcSsQqTtAa]|[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")
_SVG_ARGS = {"M": 2, "L": 2, "H": 1, "V": 1, "Z": 0, "C": 6, "S": 4, "Q": 4, "T": 2, "A": 7}


def svg_path_points(path: str) -> np.ndarray:
    """The points of an SVG path ``(N, 2)``: end points of every segment, and the control points of
    curves (a convex hull of them contains the curve). Arcs give their end points."""
    tokens = _SVG_TOKEN.findall(path)
    pts: list[tuple[float, ...]] = []  # (x, y) pairs
    cur = np.zeros(2)
    start = np.zeros(2)
    cmd, i = "M", 0
    while i < len(tokens):
        if tokens[i].isalpha():
            cmd = tokens[i]
            i += 1
            if cmd in "Zz":
                cur = start.copy()
                continue
        n = _SVG_ARGS[cmd.upper()]
        if len(tokens[i:i + n]) < n or any(t.isalpha() for t in tokens[i:i + n]):
            break  # a truncated command: keep what came before
        args = [float(t) for t in tokens[i:i + n]]
        i += n
        rel = cmd.islower()
        up = cmd.upper()
        if up == "H":
            cur = np.array([args[0] + (cur[0] if rel else 0.0), cur[1]])
        elif up == "V":
            cur = np.array([cur[0], args[0] + (cur[1] if rel else 0.0)])
        elif up == "A":
            cur = np.array(args[5:7]) + (cur if rel else 0.0)
        else:
            xy = np.array(args).reshape(-1, 2) + (cur if rel else 0.0)
            pts.extend(map(tuple, xy[:-1]))  # control points
            cur = xy[-1]
        if up == "M":
            start = cur.copy()
            cmd = "l" if rel else "L"  # further pairs after a moveto are line-tos
        pts.append(tuple(cur))
    return np.array(pts, float).reshape(-1, 2)


def staircase_hole(piece: Sh3dPiece) -> np.ndarray | None:
    """Plan polygon (cm, counter-clockwise convex hull) of the hole a staircase cuts in the floors and
    ceilings it crosses: its ``staircaseCutOutShape`` mapped from the unit square onto its footprint
    (the whole footprint when the shape cannot be read)."""
    if not piece.staircase_cut_out:
        return None
    uv = svg_path_points(piece.staircase_cut_out)
    if len(uv) < 3:
        uv = UNIT_SQUARE
    if piece.mirrored:
        uv = np.column_stack([1.0 - uv[:, 0], uv[:, 1]])
    pts = footprint_points(piece, uv)
    try:
        return pts[ConvexHull(pts).vertices]  # counter-clockwise in 2-D
    except QhullError:  # the shape has no area: cut the whole footprint
        square = footprint_points(piece, UNIT_SQUARE)
        return square[ConvexHull(square).vertices]


def cut_hole(vertices: np.ndarray, faces: np.ndarray, hole: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The mesh minus its part inside the vertical prism over a convex plan polygon ``hole`` (ccw in
    plan (x, y) = world (x, z)): cut by each edge's plane in turn, keeping what lies outside it."""
    from trimesh.intersections import slice_faces_plane

    vertices, faces = np.asarray(vertices, float), np.asarray(faces, np.int64)
    lo, hi = hole.min(axis=0), hole.max(axis=0)
    if len(faces) == 0 or np.any(vertices[:, [0, 2]].max(axis=0) <= lo) or np.any(vertices[:, [0, 2]].min(axis=0) >= hi):
        return vertices, faces
    kept_v, kept_f, n = [], [], 0
    rest_v, rest_f = vertices, faces
    for a, b in zip(hole, np.roll(hole, -1, axis=0)):
        if len(rest_f) == 0:
            break
        d = b - a
        outward = np.array([d[1], 0.0, -d[0]])  # right of a ccw edge in (x, z)
        origin = np.array([a[0], 0.0, a[1]])
        out_v, out_f = slice_faces_plane(rest_v, rest_f, plane_normal=outward, plane_origin=origin)[:2]
        if len(out_f):
            kept_v.append(out_v)
            kept_f.append(out_f + n)
            n += len(out_v)
        rest_v, rest_f = slice_faces_plane(rest_v, rest_f, plane_normal=-outward, plane_origin=origin)[:2]
    if not kept_f:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    return np.concatenate(kept_v), np.concatenate(kept_f)


def prism(quad: np.ndarray, y_bottom: npt.ArrayLike, y_top: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """A closed six-sided solid over a convex plan quad ``(4, 2)`` with per-corner bottom and top heights."""
    quad = np.asarray(quad, float)
    yb = np.broadcast_to(np.asarray(y_bottom, float), (4,))
    yt = np.broadcast_to(np.asarray(y_top, float), (4,))
    if _signed_area(quad) > 0:
        quad, yb, yt = quad[::-1], yb[::-1], yt[::-1]
    # quad is now clockwise in (x, z): triangles (0, 1, 2) face up (+Y)
    v = np.concatenate([np.column_stack([quad[:, 0], yb, quad[:, 1]]), np.column_stack([quad[:, 0], yt, quad[:, 1]])])
    faces = [[4, 5, 6], [4, 6, 7], [0, 2, 1], [0, 3, 2]]
    for i in range(4):
        j = (i + 1) % 4
        faces += [[i, j, j + 4], [i, j + 4, i + 4]]
    return v, np.array(faces, np.int64)


def _signed_area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def wall_chords(wall: Sh3dWall) -> list[tuple[np.ndarray, np.ndarray, float, float]]:
    """The wall as straight chords ``(start, end, height at start, height at end)``; arcs are split.

    The arc's centre follows Sweet Home 3D's ``Wall.getArcCircleCenter``.
    """
    p0, p1 = np.array(wall.start, float), np.array(wall.end, float)
    h0 = wall.height
    h1 = wall.height_at_end if wall.height_at_end is not None else wall.height
    extent = wall.arc_extent
    chord = float(np.linalg.norm(p1 - p0))
    if extent is None or abs(extent) < 1e-4 or chord < 1e-6:
        return [(p0, p1, h0, h1)]
    half = -(np.pi + extent) / 2 if abs(extent) > np.pi else (np.pi - extent) / 2
    dist = -np.tan(half) * chord / 2
    ang = np.arctan2(p0[0] - p1[0], p1[1] - p0[1])
    centre = (p0 + p1) / 2 + dist * np.array([np.cos(ang), np.sin(ang)])
    radius = float(np.linalg.norm(p0 - centre))
    # Sweet Home 3D samples (cx + r cos a, cy - r sin a) for a from start_angle over arc_extent
    start_angle = np.arctan2(centre[1] - p0[1], centre[0] - p0[0]) + 2 * np.arctan2(p0[1] - p1[1], p1[0] - p0[0])
    n = max(2, int(np.ceil(abs(extent) / ARC_STEP)))
    t = np.linspace(0.0, 1.0, n + 1)
    a = start_angle + extent * t
    pts = centre + radius * np.column_stack([np.cos(a), -np.sin(a)])
    if np.linalg.norm(pts[0] - p0) > np.linalg.norm(pts[-1] - p0):
        pts = pts[::-1]
    pts[0], pts[-1] = p0, p1
    hs = h0 + (h1 - h0) * t
    return [(pts[i], pts[i + 1], hs[i], hs[i + 1]) for i in range(n)]


def _cut_intervals(lo: float, spans: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """Merge vertical spans above ``lo`` into sorted disjoint intervals."""
    merged: list[list[float]] = []
    for a, b in sorted(spans):
        a = max(a, lo)
        if b <= a:
            continue
        if merged and a <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], b)
        else:
            merged.append([a, b])
    return [(a, b) for a, b in merged]


def wall_mesh(wall: Sh3dWall, bottom: float, top_base: float, openings: list[Opening],
              parallel_cos: float = 0.7) -> tuple[np.ndarray, np.ndarray]:
    """Boxes of one wall (absolute cm): from ``bottom`` up to ``top_base + height``, minus openings.

    A wall joined to another at an end is lengthened there by half its thickness so corners close.
    An opening is cut from a chord when its footprint overlaps the chord's footprint and its width
    runs roughly along the chord (``|cos| >= parallel_cos``), over the opening's own vertical span.
    """
    chords = wall_chords(wall)
    half_t = wall.thickness / 2
    verts, faces, nv = [], [], 0
    for k, (p0, p1, h0, h1) in enumerate(chords):
        length = float(np.linalg.norm(p1 - p0))
        if length < 1e-6:
            continue
        axis = (p1 - p0) / length
        normal = np.array([-axis[1], axis[0]])
        u_lo = -half_t if (k == 0 and wall.joined_start) else 0.0
        u_hi = length + (half_t if (k == len(chords) - 1 and wall.joined_end) else 0.0)
        cuts = []
        for op in openings:
            if abs(float(np.dot(op.axis, axis))) < parallel_cos:
                continue
            rel = op.corners - p0
            u, v = rel @ axis, rel @ normal
            if v.max() <= -half_t or v.min() >= half_t or u.max() <= u_lo or u.min() >= u_hi:
                continue
            cuts.append((max(u.min(), u_lo), min(u.max(), u_hi), op.y0, op.y1))
        breaks = np.unique(np.clip([u_lo, u_hi, *[c[0] for c in cuts], *[c[1] for c in cuts]], u_lo, u_hi))
        for a, b in zip(breaks[:-1], breaks[1:]):
            if b - a < 1e-6:
                continue
            mid = (a + b) / 2
            spans = _cut_intervals(bottom, [(c[2], c[3]) for c in cuts if c[0] <= mid <= c[1]])
            top_a = top_base + h0 + (h1 - h0) * (a / length)
            top_b = top_base + h0 + (h1 - h0) * (b / length)
            quad = np.array([p0 + a * axis - half_t * normal, p0 + b * axis - half_t * normal,
                             p0 + b * axis + half_t * normal, p0 + a * axis + half_t * normal])
            lo = bottom
            for c0, c1 in spans:
                if c0 > lo + 1e-6:
                    hi = min(c0, min(top_a, top_b))
                    if hi > lo + 1e-6:
                        v, f = prism(quad, lo, hi)
                        verts.append(v)
                        faces.append(f + nv)
                        nv += len(v)
                lo = max(lo, c1)
            ta, tb = max(top_a, lo), max(top_b, lo)
            if max(ta, tb) > lo + 1e-6:
                v, f = prism(quad, lo, np.array([ta, tb, tb, ta]))
                verts.append(v)
                faces.append(f + nv)
                nv += len(v)
    if not verts:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    return np.concatenate(verts), np.concatenate(faces)


def _clean_polygon(poly: np.ndarray) -> np.ndarray:
    """Drop repeated and collinear vertices; make the ring counter-clockwise in (x, z)."""
    kept = [p for i, p in enumerate(poly) if np.linalg.norm(p - poly[i - 1]) > 1e-6]
    pts = np.array(kept) if kept else np.zeros((0, 2))
    while len(pts) > 3:
        prev, nxt = np.roll(pts, 1, axis=0), np.roll(pts, -1, axis=0)
        cross = (pts[:, 0] - prev[:, 0]) * (nxt[:, 1] - prev[:, 1]) - (pts[:, 1] - prev[:, 1]) * (nxt[:, 0] - prev[:, 0])
        flat = np.abs(cross) / (np.linalg.norm(nxt - prev, axis=1) ** 2 + 1e-12) < 1e-9
        if not flat.any() or (~flat).sum() < 3:
            break
        pts = pts[~flat]
    if len(pts) >= 3 and _signed_area(pts) < 0:
        pts = pts[::-1]
    return pts


def triangulate_polygon(poly: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ear-clipping triangulation of a simple polygon ``(N, 2)``: ``(points, (M, 3) ccw triangles)``.

    Falls back to a fan when no ear is found (self-intersecting input), so a room always gets a floor.
    """
    pts = _clean_polygon(np.asarray(poly, float))
    if len(pts) < 3:
        return pts, np.zeros((0, 3), np.int64)
    return pts, np.array(ear_clip(pts, strict=True), np.int64).reshape(-1, 3)


def floor_slab(poly: np.ndarray, y_top: float, thickness: float) -> tuple[np.ndarray, np.ndarray]:
    """A closed slab under a room polygon: top face (facing up) at ``y_top``, ``thickness`` deep."""
    pts, tris = triangulate_polygon(poly)
    n = len(pts)
    if len(tris) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    thickness = max(thickness, 0.1)
    top = np.column_stack([pts[:, 0], np.full(n, y_top), pts[:, 1]])
    bot = np.column_stack([pts[:, 0], np.full(n, y_top - thickness), pts[:, 1]])
    faces = [tris[:, ::-1], tris + n]  # ccw in (x, z) faces down, so the top is reversed
    ring = np.arange(n)
    nxt = np.roll(ring, -1)
    faces.append(np.column_stack([ring, ring + n, nxt + n]))
    faces.append(np.column_stack([ring, nxt + n, nxt]))
    return np.concatenate([top, bot]), np.concatenate(faces)


def ceiling_surface(poly: np.ndarray, y: float) -> tuple[np.ndarray, np.ndarray]:
    """A room's ceiling: the polygon's triangles at height ``y``, facing down."""
    pts, tris = triangulate_polygon(poly)
    return np.column_stack([pts[:, 0], np.full(len(pts), y), pts[:, 1]]), tris
