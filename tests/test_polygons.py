"""triangulate_polygons: triangles kept, quads split inside, concave polygons ear-clipped, labels follow."""
from __future__ import annotations

import numpy as np
import pytest

from somgen.scene.polygons import triangulate_polygons


def _area(v: np.ndarray, tris: np.ndarray) -> np.ndarray:
    t = v[tris]
    return 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)


def test_door_frame_is_ear_clipped_not_fanned():
    """A door frame (a U round its opening) covers exactly its own area: no triangle over the doorway."""
    u = np.array([[0, 0], [1, 0], [1, 4], [2, 4], [2, 0], [3, 0], [3, 5], [0, 5]], float)  # 15 - 4 = 11 m2
    v = np.column_stack([u[:, 0], u[:, 1], np.zeros(len(u))])
    tris, source = triangulate_polygons(np.arange(8), [8], v)
    assert len(tris) == 6 and np.all(source == 0)
    assert _area(v, tris).sum() == pytest.approx(11.0)
    centres = v[tris].mean(axis=1)
    assert not np.any((centres[:, 0] > 1) & (centres[:, 0] < 2) & (centres[:, 1] < 4))  # nothing in the opening


def test_concave_quad_takes_the_inside_diagonal():
    v = np.array([[0, 0, 0], [2, 0, 0], [0.5, 0.5, 0], [0, 2, 0]], float)  # an arrowhead, concave at corner 2
    for start in range(4):
        quad = np.roll(np.arange(4), -start)
        tris, _ = triangulate_polygons(quad, [4], v)
        assert _area(v, tris).sum() == pytest.approx(1.0)  # 2 x 0.5 x (2 x 0.5): the arrowhead's own area


def test_mixed_faces_keep_their_polygon_index():
    v = np.random.default_rng(0).random((16, 3))
    flat = np.arange(16)
    sizes = np.array([3, 4, 2, 7])  # a triangle, a quad, a degenerate 2-gon and a heptagon
    tris, source = triangulate_polygons(flat, sizes, v)
    np.testing.assert_array_equal(source, [0, 1, 1] + [3] * 5)
    np.testing.assert_array_equal(tris[0], [0, 1, 2])
    assert set(tris[1:3].ravel()) == {3, 4, 5, 6}
    assert set(tris[3:].ravel()) == {9, 10, 11, 12, 13, 14, 15}
