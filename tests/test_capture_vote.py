"""Voting views into the grid: the rules of DESIGN.md "what a cell means", on rays whose hits are known."""
import numpy as np
import pytest

from boxscenes import boxes_mesh, room_boxes
from somgen import SOM, MapGrid, load_preset
from somgen.capture.camera import PinholeCamera, RayBatch, ViewBlock
from somgen.capture.raycast import SceneCaster
from somgen.capture.vote import VoteAccumulator, majority

P = load_preset("mp3d")
CHAIR, TABLE, WALL, FLOOR = (P.index(n) for n in ("chair", "table", "wall", "floor"))
GRID = MapGrid(0.0, 0.0, 0.5, (4, 4))  # 0.5 m cells: A = (0, 0), B = (0, 1), C = (1, 1), D = (1, 0), E = (2, 2)
CENTRE = {k: GRID.cell_to_world(*rc) for k, rc in {"A": (0, 0), "B": (0, 1), "C": (1, 1), "D": (1, 0), "E": (2, 2)}.items()}


def _view(origin, hits):
    """Rays from ``origin`` reaching each ``(cell, h, class, depth)`` hit: depth 1 lands on the point."""
    rays, depth, cls = [], [], []
    for cell, h, c, d in hits:
        if cell is None:  # a miss
            rays.append([*origin, 0.0, 0.0, -1.0])
            depth.append(np.inf)
            cls.append(-1)
            continue
        x, z = CENTRE[cell]
        target = np.array([x + 0.05, h, z - 0.07])
        rays.append([*origin, *((target - origin) / d)])
        depth.append(d)
        cls.append(c)
    return rays, depth, cls


def _two_views():
    o0, o1 = np.array([1.0, 1.25, 1.0]), np.array([1.7, 1.25, 0.3])
    v0 = _view(o0, [("A", 0.5, CHAIR, 1), ("A", 0.6, CHAIR, 1), ("A", 0.4, TABLE, 1), ("B", 0.05, FLOOR, 1),
                    (None, 0, 0, 0), ("E", 0.5, WALL, 1)])
    v1 = _view(o1, [("A", 0.0, FLOOR, 1), ("B", 2.0, WALL, 1), ("C", -0.5, WALL, 1), ("D", 0.5, TABLE, 1),
                    ("D", 0.5, CHAIR, 1), ("E", 1.6, WALL, 1)])
    rays = np.array(v0[0] + v1[0], dtype=np.float32)
    return rays, np.array(v0[1] + v1[1], dtype=np.float32), np.array(v0[2] + v1[2])


def _acc(max_depth=10.0):
    return VoteAccumulator(GRID, len(P), floor_y=0.0, h_max=1.5, h_obstacle=0.2, max_depth=max_depth, max_views=2)


def _cell(acc, name):
    r, c = GRID.world_to_cell(*CENTRE[name])
    return int(GRID.flat_index(r, c))


def test_votes_follow_the_rules_exactly():
    rays, depth, cls = _two_views()
    acc = _acc()
    acc.add(RayBatch.from_rays(rays, 6), depth, cls)
    A, B, C, D, E = (_cell(acc, k) for k in "ABCDE")
    # A: view 0 sees chair, chair, table above 0.2 m -> chair; view 1 sees only floor -> free. p = 1/2.
    assert acc.n_obs[A] == 2 and acc.votes[A, CHAIR] == 1 and acc.votes[A].sum() == 1
    # B: view 0 sees a point at 0.05 m (a rug) -> free; view 1's point is above h_max -> not projected.
    assert acc.n_obs[B] == 1 and acc.votes[B].sum() == 0
    # C: below the floor band (h < -0.1) -> not observed. E: 0.5 m from view 0, 1.6 m (above h_max) from view 1.
    assert acc.n_obs[C] == 0 and acc.n_obs[E] == 1 and acc.votes[E, WALL] == 1
    # D: a chair/table tie -> the lowest class index (chair, 3 < table, 5).
    assert CHAIR < TABLE and acc.votes[D, CHAIR] == 1 and acc.votes[D, TABLE] == 0
    p = acc.probabilities()
    assert p[0, 0, CHAIR] == 0.5 and p[0, 0].sum() == 0.5
    assert p.sum(axis=-1).max() <= 1.0
    expl = acc.explorable
    assert expl[0, 0] and expl[0, 1] and not expl[1, 1] and expl[1, 0] and expl[2, 2]
    assert expl.sum() == 4


def test_max_depth_drops_far_hits():
    rays, depth, cls = _two_views()
    rays[5, 3:] /= 20.0  # view 0's wall point in E is now 20 m away along its ray
    depth[5] = 20.0
    acc = _acc(max_depth=10.0)
    acc.add(RayBatch.from_rays(rays, 6), depth, cls)
    assert acc.n_obs[_cell(acc, "E")] == 0


def test_batches_and_lookup_do_not_change_counts():
    rays, depth, cls = _two_views()
    one = _acc()
    one.add(RayBatch.from_rays(rays, 6), depth, cls)
    split = _acc()
    lookup = np.arange(len(P))[::-1].copy()
    inverse = np.argsort(lookup)
    faces = np.where(cls >= 0, inverse[np.maximum(cls, 0)], 0)
    for sl in (slice(0, 6), slice(6, 12)):
        split.add(RayBatch.from_rays(rays[sl], 6), depth[sl], faces[sl], lookup)
    np.testing.assert_array_equal(one.n_obs, split.n_obs)
    np.testing.assert_array_equal(one.votes, split.votes)


def test_quantised_equals_som_from_probabilities():
    rays, depth, cls = _two_views()
    acc = _acc()
    acc.add(RayBatch.from_rays(rays, 6), depth, cls)
    som = SOM.from_probabilities(acc.probabilities(), acc.explorable, np.zeros(GRID.shape, bool), GRID, P)
    np.testing.assert_array_equal(acc.quantised(), som.data)
    assert som.data[0, 0, CHAIR] == 128 and som.data[0, 0, len(P)] == 255


def test_quantised_in_blocks_equals_som_from_probabilities(monkeypatch):
    """Blocks of cells (the last one partial), random counts with every ratio: the same bytes as the whole map."""
    from somgen.capture import vote

    acc = _acc()
    rng = np.random.default_rng(5)
    acc.n_obs[:] = rng.integers(0, 40, acc.n_obs.shape)
    acc.votes[:] = np.minimum(rng.integers(0, 40, acc.votes.shape), acc.n_obs[:, None])
    monkeypatch.setattr(vote, "QUANTISE_CELLS", 7)
    som = SOM.from_probabilities(acc.probabilities(), acc.explorable, np.zeros(GRID.shape, bool), GRID, P)
    assert len(acc.n_obs) % 7 and (acc.n_obs == 0).any()
    np.testing.assert_array_equal(acc.quantised(), som.data)


def test_majority_matches_a_reference():
    rng = np.random.default_rng(3)
    groups = rng.integers(0, 50, 2000)
    classes = rng.integers(0, 6, 2000)
    keys = groups * 6 + classes
    g, c = majority(keys, 6)
    ref = {}
    for grp in np.unique(groups):
        counts = np.bincount(classes[groups == grp], minlength=6)
        ref[int(grp)] = int(np.argmax(counts))  # argmax: first (lowest) class among ties
    assert dict(zip(g.tolist(), c.tolist())) == ref


def test_band_bounds_match_heights():
    acc = VoteAccumulator(GRID, len(P), floor_y=0.0, h_max=1.5, h_obstacle=0.2, max_depth=10.0)
    dy = np.array([-0.5, -0.1, 0.0, 0.2, 1e-3])
    lo, hi = acc.band_bounds(dy, 1.25)
    # h = 1.25 + d dy in [-0.1, 1.5]: down-looking rays stop at the floor band, up-looking ones at h_max.
    np.testing.assert_allclose(lo, [0.0, 0.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(hi, [2.7, 10.0, 10.0, 1.25, 10.0], rtol=1e-6)


@pytest.fixture(scope="module")
def room_views():
    boxes = room_boxes(0, 0, 4, 3) + [("chair", (1, 0, 1), (1.5, 0.8, 1.5)), ("table", (2.2, 0, 1.2), (3.2, 0.75, 2))]
    mesh = boxes_mesh(boxes)
    cam = PinholeCamera(32, 24, 90.0)
    headings = (0.0, 90.0, 180.0)
    pos = np.repeat([[0.5, 1.25, 0.5], [2.0, 1.25, 2.5], [3.5, 1.25, 0.5]], 3, axis=0)
    caster = SceneCaster(mesh)
    return mesh, cam, headings, pos, caster


def test_batched_vote_matches_a_per_view_reference(room_views):
    """The vectorised vote over many views = a plain per-view computation from each depth image."""
    mesh, cam, headings, pos, caster = room_views
    grid = MapGrid(-0.5123, -0.5077, 0.05, (80, 100))  # cell edges off the box faces
    acc = VoteAccumulator(grid, len(P), 0.0, max_views=len(pos))
    block = ViewBlock(cam, headings, len(pos))
    batch = block.batch(pos)
    depth, faces = caster.cast(batch.rays)
    acc.add(batch, depth, faces, caster.face_class)
    n_obs = np.zeros(grid.shape, int)
    votes = np.zeros(grid.shape + (len(P),), int)
    dirs = cam.directions()
    for v in range(len(pos)):
        d, c = caster.render(cam, pos[v], headings[v % 3])
        d, c = d.T.ravel(), c.T.ravel()  # back to column-major pixel order
        t = np.radians(headings[v % 3])
        R = np.array([[np.cos(t), 0, np.sin(t)], [0, 1, 0], [-np.sin(t), 0, np.cos(t)]])
        pts = pos[v] + d[:, None] * (dirs @ R.T)
        ok = np.isfinite(d) & (d <= 10) & (pts[:, 1] >= -0.1) & (pts[:, 1] <= 1.5)
        r, col = grid.world_to_cell(pts[ok, 0], pts[ok, 2])
        inside = grid.contains(r, col)
        r, col, h, cls = r[inside], col[inside], pts[ok, 1][inside], c[ok][inside]
        seen = np.zeros(grid.shape, bool)
        seen[r, col] = True
        n_obs += seen
        ob = h > 0.2
        counts = np.zeros(grid.shape + (len(P),), int)
        np.add.at(counts, (r[ob], col[ob], cls[ob]), 1)
        has = counts.sum(-1) > 0
        win = counts.argmax(-1)
        votes[has, win[has]] += 1
    assert n_obs.sum() > 500 and votes.sum() > 100
    got_n = acc.n_obs.reshape(grid.shape)
    got_v = acc.votes.reshape(grid.shape + (len(P),))
    # Identical (the grid's cell edges avoid the box faces, so float32 rounding cannot move a point).
    np.testing.assert_array_equal(got_n, n_obs)
    np.testing.assert_array_equal(got_v, votes)
    assert ((got_v.sum(-1) > 0) & (got_v.sum(-1) < got_n)).any()  # some cells where views disagree


def test_threads_do_not_change_counts(room_views, monkeypatch):
    import somgen.capture.vote as vote

    mesh, cam, headings, pos, caster = room_views
    grid = MapGrid(-0.5123, -0.5077, 0.05, (80, 100))
    monkeypatch.setattr(vote, "MIN_RAYS_PER_THREAD", 100)  # split even this small batch
    out = []
    for threads in (1, 4):
        block = ViewBlock(cam, headings, len(pos), threads=threads)
        batch = block.batch(pos)
        depth, faces = caster.cast(batch.rays)
        acc = VoteAccumulator(grid, len(P), 0.0, max_views=len(pos), threads=threads)
        acc.add(batch, depth, faces, caster.face_class)
        out.append((batch.rays.copy(), acc.n_obs, acc.votes, acc.points_in_band))
    np.testing.assert_array_equal(out[0][0], out[1][0])
    np.testing.assert_array_equal(out[0][1], out[1][1])
    np.testing.assert_array_equal(out[0][2], out[1][2])
    assert out[0][3] == out[1][3] > 0


def test_block_constants_do_not_depend_on_the_first_batch(room_views):
    mesh, cam, headings, pos, caster = room_views
    grid = MapGrid(-0.5123, -0.5077, 0.05, (80, 100))
    out = []
    for order in ((3, 9), (9, 3)):  # a short batch first, or a full one first
        block = ViewBlock(cam, headings, len(pos))
        acc = VoteAccumulator(grid, len(P), 0.0, max_views=2 * len(pos))
        for k in order:
            batch = block.batch(pos[:k])
            depth, faces = caster.cast(batch.rays)
            acc.add(batch, depth, faces, caster.face_class)
        out.append((acc.n_obs.copy(), acc.votes.copy()))
    np.testing.assert_array_equal(out[0][0], out[1][0])
    np.testing.assert_array_equal(out[0][1], out[1][1])
    assert out[0][0].max() >= 2


@pytest.mark.parametrize("n", [0, 7, 5000])  # below and above the bincount threshold (len(target) / 8)
def test_add_counts_equals_bincount(n):
    from somgen.capture.vote import _add_counts

    rng = np.random.default_rng(n)
    index = rng.integers(0, 1000, n)
    target = rng.integers(0, 5, 1000).astype(np.uint16)
    expected = target + np.bincount(index, minlength=1000)
    _add_counts(target, index)
    np.testing.assert_array_equal(target, expected)


@pytest.mark.parametrize("fused", [None, False])
def test_one_view_with_constants_made_ahead_equals_add(fused):
    """add_view (the public seam of a one-image-per-step vote): the counts of add() on a batch of that one view,
    view after view on moved windows after reset(), with the compiled (where there is one) and the numpy vote."""
    from somgen.capture.vote_native import CONSTANTS

    rng = np.random.default_rng(3)
    grid, pixels = MapGrid(-4.0, -3.0, 0.05, (40, 50)), 96
    reused = VoteAccumulator(grid, 3, 0.1, max_views=1, threads=1, fused=fused)
    marked = 0
    for k in range(6):
        window = MapGrid(-1.0 + 0.05 * k, -0.7 - 0.05 * k, 0.05, (40, 50))
        origin = np.array([rng.uniform(-0.5, 1.0), 0.1 + rng.uniform(0.3, 1.6), rng.uniform(-0.5, 1.0)])
        dirs = rng.normal(size=(pixels, 3)).astype(np.float32)
        rays = np.concatenate([np.repeat(origin[None], pixels, 0), dirs], axis=1).astype(np.float32)
        depth = rng.uniform(0, 3, pixels).astype(np.float32)
        depth[rng.random(pixels) < 0.2] = np.inf
        if k % 2:   # class labels, or (as the depth sensor passes them) runs of uint32 triangle ids and a lookup
            labels, lookup = rng.integers(0, 3, pixels).astype(np.int8), None
        else:
            labels = np.repeat(rng.integers(0, 7, pixels // 8), 8).astype(np.uint32)
            lookup = rng.integers(0, 3, 7).astype(np.int8)
        fresh = VoteAccumulator(window, 3, 0.1, max_views=1, threads=1, fused=fused)
        fresh.add(RayBatch.from_rays(rays, pixels), depth, labels, lookup)
        batch = RayBatch.from_rays(rays, pixels)
        reused.reset(window)
        lo, hi = reused.band_bounds(batch.dy, float(batch.origins[0, 1] - 0.1))
        constants = np.stack([lo, hi, *reused.cell_steps(batch.dx, batch.dz), batch.dy])
        assert len(constants) == len(CONSTANTS)
        reused.add_view(batch.origins[0], constants.astype(np.float64), depth, labels, lookup)  # cast, not misread
        np.testing.assert_array_equal(reused.n_obs, fresh.n_obs)
        np.testing.assert_array_equal(reused.votes, fresh.votes)
        assert reused.points_in_band == fresh.points_in_band
        marked += int(fresh.votes.any())
    assert marked >= 3 and (reused.fused is None) == (fresh.fused is None)
    with pytest.raises(ValueError, match="keep the shape"):
        reused.reset(MapGrid(0.0, 0.0, 0.05, (41, 50)))
    with pytest.raises(ValueError, match="add_view needs constants"):   # a short depth would be read past its end
        reused.add_view(batch.origins[0], constants, depth[:-1], labels, lookup)
    with pytest.raises(ValueError, match="add_view needs constants"):
        reused.add_view(batch.origins[0], constants[:4], depth, labels, lookup)
