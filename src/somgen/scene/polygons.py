"""Triangles of mesh polygons: triangles as they are, quads split along the diagonal inside them, larger
polygons ear-clipped in their own plane (a fan would cover the opening of a concave door frame).

Shared by the OBJ reader of Sweet Home 3D models and the PLY reader (Replica's semantic PLYs are quads).
"""
from __future__ import annotations

from typing import cast

import numpy as np


def triangulate_polygons(flat: np.ndarray, sizes: np.ndarray, vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Triangles ``(T, 3)`` of polygons given as concatenated corner indices ``flat`` and corner counts
    ``sizes``, and per triangle the index of its polygon (triangles in polygon order). Faces with fewer
    than three corners give none."""
    flat = np.asarray(flat, dtype=np.int64)
    sizes = np.asarray(sizes, dtype=np.int64)
    start = np.cumsum(sizes) - sizes
    tris, source = [np.zeros((0, 3), np.int64)], [np.zeros(0, np.int64)]
    for n in (3, 4):
        which = np.flatnonzero(sizes == n)
        if len(which):
            corners = flat[start[which][:, None] + np.arange(n)]
            tris.append(corners if n == 3 else quad_triangles(corners, vertices))
            source.append(which if n == 3 else np.concatenate([which, which]))
    for i in np.flatnonzero(sizes > 4):
        t = np.array(polygon_triangles(list(flat[start[i]:start[i] + sizes[i]]), vertices), dtype=np.int64).reshape(-1, 3)
        tris.append(t)
        source.append(np.full(len(t), i))
    all_tris, all_source = np.concatenate(tris), np.concatenate(source)
    order = np.argsort(all_source, kind="stable")
    return all_tris[order], all_source[order]


def ear_clip(p2: np.ndarray, strict: bool = False) -> list[tuple[int, int, int]]:
    """Ear-clip a simple polygon given by 2D points (any orientation); indices into ``p2``.

    ``strict``: a remaining vertex *on* a candidate ear's edge also rules the ear out (for room outlines,
    whose vertices may touch another edge), not only one strictly inside it.
    """
    n = len(p2)
    x, y = p2[:, 0], p2[:, 1]
    orient = 1.0 if float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y)) >= 0 else -1.0
    idx = list(range(n))
    removed: list[int] = []
    tris = []
    while len(idx) > 3:
        m = len(idx)
        for j in range(m):
            i0, i1, i2 = idx[j - 1], idx[j], idx[(j + 1) % m]
            a, b, c = p2[i0], p2[i1], p2[i2]
            if orient * ((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])) <= 1e-12:
                continue
            keep = np.ones(n, bool)
            keep[[i0, i1, i2]] = False
            keep[removed] = False
            rest = p2[keep]
            if len(rest):
                e = [orient * ((q[0] - p[0]) * (rest[:, 1] - p[1]) - (q[1] - p[1]) * (rest[:, 0] - p[0]))
                     for p, q in ((a, b), (b, c), (c, a))]
                inside = [v >= -1e-9 for v in e] if strict else [v > 1e-12 for v in e]
                if np.any(inside[0] & inside[1] & inside[2]):
                    continue
            tris.append((i0, i1, i2))
            removed.append(idx.pop(j))
            break
        else:  # no ear (degenerate or self-intersecting polygon): fan the rest
            tris += [(idx[0], idx[k], idx[k + 1]) for k in range(1, len(idx) - 1)]
            return tris
    tris.append(cast("tuple[int, int, int]", tuple(idx)))  # three left (ear_clip is given >= 3 points)
    return tris


def polygon_triangles(poly: list[int], verts: np.ndarray) -> list[tuple[int, int, int]]:
    """Triangles of one polygon face (vertex indices): a fan when convex, else ear-clipped in its plane."""
    p = verts[poly]
    normal = np.zeros(3)
    for i in range(len(p)):  # Newell's normal
        a, b = p[i], p[(i + 1) % len(p)]
        normal += [(a[1] - b[1]) * (a[2] + b[2]), (a[2] - b[2]) * (a[0] + b[0]), (a[0] - b[0]) * (a[1] + b[1])]
    drop = int(np.argmax(np.abs(normal)))
    p2 = np.delete(p, drop, axis=1)
    prev, nxt = np.roll(p2, 1, axis=0), np.roll(p2, -1, axis=0)
    turn = (p2[:, 0] - prev[:, 0]) * (nxt[:, 1] - p2[:, 1]) - (p2[:, 1] - prev[:, 1]) * (nxt[:, 0] - p2[:, 0])
    if np.all(turn >= -1e-12) or np.all(turn <= 1e-12):  # convex: a fan is right (and fast)
        return [(poly[0], poly[k], poly[k + 1]) for k in range(1, len(poly) - 1)]
    return [(poly[a], poly[b], poly[c]) for a, b, c in ear_clip(p2)]


def quad_triangles(quads: np.ndarray, verts: np.ndarray) -> np.ndarray:
    """Split quads along the diagonal that keeps both halves facing the same way (inside the quad)."""
    p = verts[quads]
    n1 = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    n2 = np.cross(p[:, 2] - p[:, 0], p[:, 3] - p[:, 0])
    use02 = np.einsum("ij,ij->i", n1, n2) >= 0
    a = np.where(use02[:, None], quads[:, [0, 1, 2]], quads[:, [0, 1, 3]])
    b = np.where(use02[:, None], quads[:, [0, 2, 3]], quads[:, [1, 2, 3]])
    return np.concatenate([a, b])
