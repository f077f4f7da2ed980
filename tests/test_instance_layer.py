"""The instance layer equals an independent implementation of its rule (docs/format.md: the convex hull of
every corner of an instance's band faces, larger pieces first), on turned, overlapping furniture."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from boxscenes import boxes_mesh, room_boxes
from somgen import MapGrid
from somgen.manipulation.objects import CHANGEABLE_ACTIONS
from somgen.scene import mesh_native
from somgen.som.instances import SHIFT, instance_layer


def every_corner_layer(mesh, floor_y, grid, h_obstacle, h_max) -> np.ndarray:
    """The layer from the hull of all corners of each instance's band faces (duplicates included)."""
    changeable = np.isin(mesh.face_class, mesh.preset.channels_with_action(*CHANGEABLE_ACTIONS))
    tri = mesh.vertices[mesh.faces]
    band = (tri[:, :, 1].max(1) > floor_y + h_obstacle) & (tri[:, :, 1].min(1) < floor_y + h_max)
    sel = np.flatnonzero(changeable & band & (mesh.face_instance >= 0))
    modulus = len(mesh.preset) + 1
    shapes = []
    for inst in np.unique(mesh.face_instance[sel]):
        mine = sel[mesh.face_instance[sel] == inst]
        row, col = grid.world_to_continuous(tri[mine][..., 0], tri[mine][..., 2])
        pts = np.rint(np.stack([col - 0.5, row - 0.5], axis=-1) * (1 << SHIFT)).astype(np.int32).reshape(-1, 2)
        area = float(np.prod(np.maximum(pts.max(0) - pts.min(0), 1).astype(np.float64)))
        shapes.append((-area, int(inst), pts, int(np.bincount(mesh.face_class[mine]).argmax())))
    layer = np.zeros(grid.shape, np.int32)
    for _, inst, pts, major in sorted(shapes, key=lambda s: s[0]):
        cv2.fillConvexPoly(layer, cv2.convexHull(pts), inst * modulus + major + 1, lineType=cv2.LINE_8, shift=SHIFT)
    return layer.astype(np.uint32)


def furnished_floor():
    """A room of overlapping boxes of furniture, every piece turned about its own centre (hulls that are
    not axis-aligned; 8 corners each, so every corner counts)."""
    rng = np.random.default_rng(1)
    names = ("chair", "table", "sofa", "bed", "cabinet", "plant", "stool", "tv_monitor")
    boxes = room_boxes(x1=8.0, z1=6.0)
    for k in range(40):
        lo = rng.uniform([0.2, 0.0, 0.2], [7.0, 0.3, 5.0])
        boxes.append((names[k % len(names)], tuple(lo), tuple(lo + rng.uniform([0.2, 0.3, 0.2], [1.2, 1.8, 1.0]))))
    mesh = boxes_mesh(boxes)
    for inst in np.unique(mesh.face_instance)[len(boxes) - 40:]:
        v = np.unique(mesh.faces[mesh.face_instance == inst])
        a = rng.uniform(0, np.pi)
        xz = mesh.vertices[v][:, [0, 2]]
        c = xz.mean(0)
        rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        mesh.vertices[np.ix_(v, [0, 2])] = (xz - c) @ rot.T + c
    return mesh


@pytest.mark.parametrize("kernel", [True, False], ids=["mesh-kernel", "numpy"])
def test_instance_layer_equals_the_hull_of_every_corner(monkeypatch, kernel):
    """The compiled path (each distinct corner vertex once) and the numpy one (every corner) alike."""
    if not kernel:
        monkeypatch.setenv(mesh_native.DISABLE_ENV, "1")
    elif mesh_native.kernel() is None:
        pytest.skip("no C compiler for the mesh kernel")
    mesh = furnished_floor()
    grid = MapGrid.fit(-1.0, -1.0, 9.0, 7.0, 0.05)
    got = instance_layer(mesh, 0.0, grid, 0.2, 1.5)
    want = every_corner_layer(mesh, 0.0, grid, 0.2, 1.5)
    assert got is not None and len(np.unique(want)) > 10
    np.testing.assert_array_equal(got, want)


def test_instance_layer_does_not_depend_on_the_order_of_the_faces():
    """Faces listed instance by instance (as loaders do) or shuffled: the same layer."""
    mesh = furnished_floor()
    grid = MapGrid.fit(-1.0, -1.0, 9.0, 7.0, 0.05)
    want = instance_layer(mesh, 0.0, grid, 0.2, 1.5)
    perm = np.random.default_rng(2).permutation(len(mesh.faces))
    shuffled = type(mesh)(mesh.vertices, mesh.faces[perm], mesh.face_class[perm], mesh.face_instance[perm], mesh.preset)
    assert not np.all(np.diff(shuffled.face_instance) >= 0)
    np.testing.assert_array_equal(instance_layer(shuffled, 0.0, grid, 0.2, 1.5), want)
