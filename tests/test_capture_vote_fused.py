"""The compiled fused vote equals the numpy vote (the reference) count for count, on random batches, edge
cases and a real build (same SOM bytes), whatever the thread split."""
import ctypes
import mmap
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from somgen import MapGrid
from somgen.capture import vote_native
from somgen.capture.camera import PinholeCamera, RayBatch, ViewBlock
from somgen.capture.vote import VoteAccumulator
from somgen.errors import SomgenValueError

pytestmark = pytest.mark.skipif(vote_native.kernel() is None, reason="no C compiler for the fused vote")
GRID = MapGrid(-2.0, -2.0, 0.25, (16, 20))
C = 5


def _cpu_flags() -> set[str]:
    """The CPU's feature flags as Linux lists them (none elsewhere)."""
    if sys.platform != "linux":
        return set()
    with open("/proc/cpuinfo") as f:
        return set(" ".join(line for line in f if line.startswith("flags")).split())


CPU_FLAGS = _cpu_flags()


def _pair(threads=1, max_views=None, **kw):
    return [VoteAccumulator(GRID, C, 0.0, max_views=max_views, threads=threads, fused=f, **kw) for f in (False, True)]


def _took_run_path(acc) -> bool:
    """Whether the fused vote of ``acc`` voted on its run path (only it writes the owners of the cells)."""
    return any(s.owner.any() for s in acc.fused._scratch.values())


def _same(a, b):
    assert a.n_obs.dtype == b.n_obs.dtype
    np.testing.assert_array_equal(a.n_obs, b.n_obs)
    np.testing.assert_array_equal(a.votes, b.votes)
    assert a.points_in_band == b.points_in_band


def _random_views(rng, views, pixels, heights=None):
    """Rays from random origins (heights above the floor 0 .. 2 m) in random directions, hits at random depths
    (some misses), landing inside and outside the window."""
    origins = np.column_stack([rng.uniform(-3, 3.5, views), heights if heights is not None else
                               rng.uniform(0.0, 2.0, views), rng.uniform(-3, 3.5, views)])
    dirs = rng.normal(size=(views * pixels, 3))
    rays = np.empty((views * pixels, 6), np.float32)
    rays[:, :3] = np.repeat(origins, pixels, axis=0)
    rays[:, 3:] = dirs
    depth = rng.uniform(0, 4, views * pixels).astype(np.float32)
    depth[rng.random(len(depth)) < 0.2] = np.inf
    return RayBatch.from_rays(rays, pixels), depth


@pytest.mark.parametrize("seed", range(4))
def test_random_batches_give_the_same_counts(seed):
    rng = np.random.default_rng(seed)
    batch, depth = _random_views(rng, 30, 64)
    faces = rng.integers(0, 200, len(depth)).astype(np.uint32)
    lookup = rng.integers(0, C, 201).astype(np.int8)
    a, b = _pair(max_views=100)
    for acc in (a, b):
        acc.add(batch, depth, faces, lookup)
        acc.add(batch, depth[::-1].copy(), faces, lookup)  # a second batch into the same counts
    _same(a, b)
    assert _took_run_path(b)
    assert a.n_obs.sum() > 100 and a.votes.sum() > 50  # both free and obstacle observations
    c, d = _pair()  # labels without a lookup, int64, uint32 counts
    for acc in (c, d):
        acc.add(batch, depth, lookup[faces].astype(np.int64))
    _same(c, d)
    np.testing.assert_array_equal(a.n_obs[:0], c.n_obs[:0])


def test_blocks_and_thread_splits_give_the_same_counts(monkeypatch):
    """A reusable block (per-heading constants, heading-major order in C) split over 1 or 3 threads."""
    from somgen.capture import vote

    monkeypatch.setattr(vote, "MIN_RAYS_PER_THREAD", 16)
    rng = np.random.default_rng(7)
    cam = PinholeCamera(12, 10, 90.0)
    block = ViewBlock(cam, (0.0, 60.0, 120.0), 9, threads=1)
    pos = np.column_stack([rng.uniform(-1.5, 2.5, 8), np.full(8, 1.25), rng.uniform(-1.5, 2.5, 8)])
    batch = block.batch(pos)  # 8 views: two full heading cycles and a partial one
    depth = rng.uniform(0.2, 5, len(batch.dy)).astype(np.float32)
    labels = rng.integers(0, C, len(depth))
    faces = rng.integers(0, 40, len(depth)).astype(np.uint32)
    lookup = rng.integers(0, C, 40).astype(np.int8)
    for args in ((labels,), (faces, lookup)):   # the generic path, then the run path with atomic counts
        results = []
        for threads in (1, 3):
            a, b = _pair(threads=threads, max_views=10)
            for acc in (a, b):
                acc.add(batch, depth, *args)
            _same(a, b)
            assert _took_run_path(b) == (len(args) == 2)
            results.append(b)
        _same(*results)
        assert results[0].n_obs.sum() > 0


def _one_view(points, origin=(0.0, 1.25, 0.0)):
    """One view whose rays reach ``points`` (x, h, z) at depth 1."""
    o = np.asarray(origin, np.float64)
    rays = np.array([[*o, *(np.asarray(p) - o)] for p in points], np.float32)
    return RayBatch.from_rays(rays, len(rays)), np.ones(len(rays), np.float32)


def test_edge_cases_match():
    # points on cell borders (x, z on multiples of 0.25), outside the window, heights at the band's edges
    border = [(x, h, z) for x in (-2.0, -1.75, 0.0, 2.75, 3.0) for z in (-2.0, 0.25, 3.0) for h in
              (-0.1, 0.2, 1.5, 1.5000001, -0.1000001, 0.7)]
    batch, depth = _one_view(border)
    labels = np.arange(len(depth)) % C
    a, b = _pair()
    for acc in (a, b):
        acc.add(batch, depth, labels)
    _same(a, b)
    assert 0 < a.n_obs.sum() and a.points_in_band < len(depth)
    # all misses; an empty batch
    a, b = _pair()
    for acc in (a, b):
        acc.add(batch, np.full(len(depth), np.inf, np.float32), labels)
        acc.add(RayBatch.from_rays(np.zeros((0, 6), np.float32), 4), np.zeros(0, np.float32), np.zeros(0, int))
    _same(a, b)
    assert a.n_obs.sum() == 0 and a.points_in_band == 0


@pytest.mark.parametrize("order", [(1, 3, 3, 1), (3, 1, 1, 3), (2, 4, 4, 2, 0)])
def test_ties_go_to_the_lowest_class(order):
    """Two classes with as many points in one cell, in any ray order: the lower class gets the vote."""
    batch, depth = _one_view([(0.1, 0.8, 0.1)] * len(order))
    cell = GRID.flat_index(*GRID.world_to_cell(0.1, 0.1))
    lowest = 0 if 0 in order else min(order)
    want = lowest if order.count(lowest) == max(order.count(c) for c in set(order)) else None
    faces = np.arange(len(order), dtype=np.uint32)  # the run path: one triangle per ray, classes by lookup
    for labels, lookup in ((np.array(order), None), (faces, np.array(order, np.int8))):
        a, b = _pair()
        for acc in (a, b):
            acc.add(batch, depth, labels, lookup)
        _same(a, b)
        assert b.votes[cell].sum() == 1 and (want is None or b.votes[cell, want] == 1)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), views=st.integers(1, 6), pixels=st.integers(1, 40),
       same_height=st.booleans(), miss=st.floats(0, 1))
def test_any_batch_gives_the_same_counts(seed, views, pixels, same_height, miss):
    rng = np.random.default_rng(seed)
    batch, depth = _random_views(rng, views, pixels, np.full(views, 1.25) if same_height else None)
    depth[rng.random(len(depth)) < miss] = np.inf
    # depths that put points exactly on the band's edges and on cell borders
    edge = rng.random(len(depth)) < 0.3
    a0 = VoteAccumulator(GRID, C, 0.0)
    lo, hi = a0.band_bounds(batch.dy, np.repeat(batch.origins[:, 1], pixels))
    depth[edge] = np.where(rng.random(edge.sum()) < 0.5, lo[edge], hi[edge])
    labels = rng.integers(0, 2, len(depth))  # two classes: many ties
    a, b = _pair()
    for acc in (a, b):
        acc.add(batch, depth, labels)
    _same(a, b)
    faces = rng.integers(0, 6, len(depth)).astype(np.uint32)  # the run path: triangle ids, a class lookup
    lookup = np.array([0, 1, 1, 0, 1, 0], np.int8)
    c, d = _pair()
    for acc in (c, d):
        acc.add(batch, depth, faces, lookup)
    _same(c, d)


@pytest.mark.parametrize("path", ["-DSOMGEN_NO_AVX2", "-DSOMGEN_SCALAR"])
def test_sse2_and_scalar_builds_give_the_same_counts(path, monkeypatch):
    """The kernel as a CPU without AVX2 (SSE2, every x86-64) or any other machine (scalar) runs it."""
    monkeypatch.setattr(vote_native, "_LIB", [vote_native.load((*vote_native.FLAGS, path))])
    rng = np.random.default_rng(11)
    batch, depth = _random_views(rng, 12, 37)  # 37: every path's tail of odd rays
    labels = rng.integers(0, C, len(depth)).astype(np.int32)
    a, b = _pair()
    for acc in (a, b):
        acc.add(batch, depth, labels)
    _same(a, b)
    assert a.n_obs.sum() > 20


def test_float64_depths_are_voted_as_numpy_votes_them():
    """numpy computes cells in float64 for float64 depths; the fused vote leaves such batches to it."""
    rng = np.random.default_rng(5)
    batch, _ = _random_views(rng, 6, 50, np.full(6, 1.25))
    labels = rng.integers(0, C, 300)
    _, hi = VoteAccumulator(GRID, C, 0.0).band_bounds(batch.dy, 1.25)
    depth = hi.astype(np.float64) + 1e-9  # just past the band exit in float64; on it in float32
    a, b = _pair()
    for acc in (a, b):
        acc.add(batch, depth, labels)
    _same(a, b)
    b.add(batch, depth.astype(np.float32), labels)  # in float32 those points vote
    assert b.points_in_band > a.points_in_band


def test_bad_labels_are_one_line_errors():
    batch, depth = _one_view([(0.1, 0.8, 0.1)])
    acc = VoteAccumulator(GRID, C, 0.0, fused=True)
    with pytest.raises(SomgenValueError, match="outside the class lookup of 3 entries"):
        acc.add(batch, depth, np.array([7], np.uint32), np.zeros(3, np.int8))
    with pytest.raises(SomgenValueError, match="a class outside 0..4"):
        acc.add(batch, depth, np.array([C]))
    batch, depth = _one_view([(0.1, 0.8, 0.1)] * 3)  # a second class counted, then a bad one
    with pytest.raises(SomgenValueError, match="a class outside"):
        acc.add(batch, depth, np.array([0, 4, 99]))
    assert not any(s.counts.any() for s in acc.fused._scratch.values())  # the class counts left clean


def test_a_real_build_gives_the_same_som_bytes(shared_data, tmp_path, monkeypatch):
    """Sweet Home 3D's Studio example (a home drawn by people), imported and mapped with each vote."""
    from somgen import import_sweethome3d
    from somgen.som.build import build_som

    glb = import_sweethome3d(shared_data / "sweethome3d/examples/Studio.xml", tmp_path / "studio" / "studio.glb",
                             progress=False)
    opts = {"width": 64, "height": 64, "progress": False}
    build_som(glb, tmp_path / "fused", **opts)
    monkeypatch.setattr(vote_native, "_LIB", [None])  # as without a compiler: the numpy vote
    assert VoteAccumulator(GRID, C, 0.0).fused is None
    build_som(glb, tmp_path / "numpy", **opts)
    (f,) = (tmp_path / "fused").rglob("som.h5")
    (n,) = (tmp_path / "numpy").rglob("som.h5")
    assert f.read_bytes() == n.read_bytes()


BUILDS = {"": 16 if "avx512bw" in CPU_FLAGS and "avx512vl" in CPU_FLAGS and "avx512dq" in CPU_FLAGS
          else 8 if "avx2" in CPU_FLAGS else 1,
          "-DSOMGEN_NO_AVX512": 8 if "avx2" in CPU_FLAGS else 1, "-DSOMGEN_NO_AVX2": 1, "-DSOMGEN_SCALAR": 1}


@pytest.fixture(params=list(BUILDS), ids=["default", "no-avx512", "no-avx2", "scalar"])
def kernel_build(request, monkeypatch):
    """The kernel as this CPU runs it (the run path 16 rays at a time with AVX-512, 8 with AVX2) and built
    without AVX-512, without AVX2 and scalar: the same path one ray at a time."""
    if request.param:
        monkeypatch.setattr(vote_native, "_LIB", [vote_native.load((*vote_native.FLAGS, request.param))])
    return request.param


def test_each_build_takes_the_widest_run_path_this_cpu_has(kernel_build):
    """The run path's vector width: so that the tests above run the AVX-512 code where the CPU has it."""
    if not CPU_FLAGS:
        pytest.skip("the CPU's flags come from /proc/cpuinfo")
    lib = vote_native.kernel()
    assert lib is not None and lib.somgen_vote_width() == BUILDS[kernel_build]


@pytest.mark.parametrize("seed", range(3))
def test_runs_of_equal_rays_give_the_same_counts(seed, kernel_build):
    """Triangle ids and a class lookup take the run pass (AVX2): runs of equal rays of every length, across the
    8-ray blocks, with the same cell but another triangle or class, free space inside obstacle runs, misses."""
    rng = np.random.default_rng(seed)
    views, pixels = 9, 203                       # 203: runs cross the blocks and leave a tail
    lengths = rng.integers(1, 20, 4 * pixels)
    k = np.repeat(np.arange(len(lengths)), lengths)[: views * pixels]
    origins = np.column_stack([rng.uniform(-1, 2, views), rng.uniform(0.5, 1.8, views), rng.uniform(-1, 2, views)])
    dirs = rng.normal(size=(len(lengths), 3))[k]                     # a run: one direction, one depth, one triangle
    depth = rng.uniform(0.2, 3, len(lengths)).astype(np.float32)[k]
    depth[rng.random(len(depth)) < 0.1] = np.inf                       # a miss inside a run splits it
    rays = np.empty((views * pixels, 6), np.float32)
    rays[:, :3] = np.repeat(origins, pixels, axis=0)
    rays[:, 3:] = dirs
    batch = RayBatch.from_rays(rays, pixels)
    faces = (rng.integers(0, 40, len(lengths)).astype(np.uint32))[k]
    faces[rng.random(len(faces)) < 0.05] += 1                          # a different triangle inside a run
    for dtype in (np.int8, np.int16):
        lookup = rng.integers(0, C, 41).astype(dtype)
        a, b = _pair(max_views=50)
        for acc in (a, b):
            acc.add(batch, depth, faces, lookup)
        _same(a, b)
        assert a.votes.sum() > 30 and (a.votes > 0).sum(axis=1).max() > 1   # cells with several classes


def test_bad_labels_in_runs_are_one_line_errors_and_leave_the_scratch_clean(kernel_build):
    batch, depth = _one_view([(0.1, 0.8, 0.1)] * 11)
    acc = VoteAccumulator(GRID, C, 0.0, fused=True)
    lookup = np.array([0, 4, 99], np.int8)
    with pytest.raises(SomgenValueError, match="a class outside"):   # a second class counted, then a bad one
        acc.add(batch, depth, np.array([0] * 4 + [1] * 5 + [2, 2], np.uint32), lookup)
    with pytest.raises(SomgenValueError, match="outside the class lookup of 3 entries"):
        acc.add(batch, depth, np.array([0] * 9 + [1, 3], np.uint32), lookup)
    assert not any(s.dense.any() for s in acc.fused._scratch.values())   # the run path's class counts
    assert acc.n_obs.sum() == 0 and acc.votes.sum() == 0                 # nothing counted from a failed view


def test_a_threads_scratch_owns_its_arrays_and_their_addresses():
    """FusedVote.scratch: one Scratch per (thread, pixels), made once, holding the kernel's nine arrays and
    their addresses (taken once, in the kernel's order), which stay valid while it lives."""
    fused = VoteAccumulator(GRID, C, 0.0, threads=1, fused=True).fused
    assert fused is not None
    s = fused.scratch(0, 64)
    assert fused.scratch(0, 64) is s and fused.scratch(1, 64) is not s and fused.scratch(0, 32) is not s
    arrays = (s.mark, s.token, s.slot_of, s.records, s.counts, s.code, s.owner, s.runs, s.dense)
    assert s.addresses is s.addresses and s.addresses == tuple(a.ctypes.data for a in arrays)
    cells = GRID.shape[0] * GRID.shape[1]
    assert [(a.dtype, a.shape) for a in arrays] == [
        (np.uint32, (2 * cells,)), (np.uint32, (1,)), (np.int32, (5 * 64,)), (np.int32, (128,)),
        (np.uint32, (64 * C,)), (np.int32, (64,)), (np.uint32, (cells + 1,)), (np.int32, (3 * (64 + 17),)),
        (np.uint32, (65 * 16,))]


def test_runs_leave_their_class_counts_zero(kernel_build):
    """After every view the run path's class counts are zero again (the next view starts clean), with
    obstacle points, free space and rays out of the window."""
    rng = np.random.default_rng(3)
    batch, depth = _random_views(rng, 8, 50)
    faces = rng.integers(0, 30, len(depth)).astype(np.uint32)
    acc = VoteAccumulator(GRID, C, 0.0, fused=True, threads=1)
    acc.add(batch, depth, faces, rng.integers(0, C, 30).astype(np.int8))
    assert acc.votes.sum() > 10 and acc.n_obs.sum() > acc.votes.sum() and _took_run_path(acc)
    (s,) = acc.fused._scratch.values()
    assert not s.dense.any()


@pytest.fixture
def at_a_page_end():
    """``at_a_page_end(values)``: a copy of ``values`` ending where an unreadable page begins (a read past it
    faults), readable again after the test."""
    libc, pages = ctypes.CDLL(None), []

    def make(values: np.ndarray) -> np.ndarray:
        page = mmap.PAGESIZE
        buf = mmap.mmap(-1, 2 * page)
        address = ctypes.addressof(ctypes.c_char.from_buffer(buf))
        out = np.frombuffer(buf, values.dtype, count=len(values), offset=page - values.nbytes)
        out[:] = values
        assert libc.mprotect(ctypes.c_void_p(address + page), ctypes.c_size_t(page), 0) == 0  # PROT_NONE
        pages.append(address + page)
        return out

    yield make
    for address in pages:
        libc.mprotect(ctypes.c_void_p(address), ctypes.c_size_t(mmap.PAGESIZE), 3)


@pytest.mark.skipif(sys.platform != "linux", reason="mprotect through libc")
@pytest.mark.parametrize("dtype", [np.int8, np.int16])
def test_the_lookups_last_entries_are_read_within_it(dtype, kernel_build, at_a_page_end):
    """A 4-byte gather at the lookup's last entries would read past its end: a lookup that ends where an
    unreadable page begins is read there without a fault, and its last classes are counted."""
    n = 7
    lookup = at_a_page_end(np.array([0, 1, 2, 3, 4, 2, 3], dtype))
    points = [(0.1 + 0.25 * (k % 4), 0.8, 0.1 + 0.25 * (k // 4)) for k in range(32)]
    batch, depth = _one_view(points)
    faces = np.array([n - 1 - k % 3 for k in range(32)], np.uint32)  # only the last three entries
    a, b = _pair()
    for acc in (a, b):
        acc.add(batch, depth, faces, lookup)
    _same(a, b)
    assert _took_run_path(b)
    np.testing.assert_array_equal(b.votes.sum(axis=0), [0, 0, 11, 11, 10])  # entries 5, 6, 4: classes 2, 3, 4
    assert b.n_obs.sum() == 32


def test_many_classes_take_the_generic_path_with_the_same_counts():
    """Above 255 classes a class no longer fits the run path's majority key: such labels take the generic
    pass 2, with the same counts as numpy."""
    assert vote_native.takes_run_path(-4, 2, 255, 64) and not vote_native.takes_run_path(-4, 2, 256, 64)
    assert not vote_native.takes_run_path(8, 2, 5, 64) and not vote_native.takes_run_path(-4, 0, 5, 64)
    rng = np.random.default_rng(9)
    batch, depth = _random_views(rng, 6, 40)
    faces = rng.integers(0, 50, len(depth)).astype(np.uint32)
    lookup = rng.integers(0, 300, 50).astype(np.int16)
    a, b = (VoteAccumulator(GRID, 300, 0.0, fused=f) for f in (False, True))
    for acc in (a, b):
        acc.add(batch, depth, faces, lookup)
    _same(a, b)
    assert b.votes.sum() > 5 and not _took_run_path(b)
    lookup = rng.integers(120, 200, 50).astype(np.int16)   # 200 classes, many above int8's: the run path
    a, b = (VoteAccumulator(GRID, 200, 0.0, fused=f) for f in (False, True))
    for acc in (a, b):
        acc.add(batch, depth, faces, lookup)
    _same(a, b)
    assert b.votes.sum() > 5 and _took_run_path(b)


def test_a_class_off_the_preset_is_the_same_error_in_both_votes(kernel_build):
    """A negative or too large class in the lookup, or a label past it, is one SomgenValueError in the numpy
    vote too (it used to count such a class into a neighbouring cell's)."""
    batch, depth = _one_view([(0.1, 0.8, 0.1)] * 3)
    faces = np.array([0, 1, 2], np.uint32)
    for lookup, message in ((np.array([0, -1, 2], np.int8), "a class outside 0..4"),
                            (np.array([0, 1, 9], np.int16), "a class outside 0..4"),
                            (np.array([0, 1], np.int8), "outside the class lookup of 2 entries")):
        for acc in _pair():
            with pytest.raises(SomgenValueError, match=message):
                acc.add(batch, depth, faces, lookup)


@pytest.mark.skipif(sys.platform != "linux", reason="mprotect through libc")
def test_an_empty_lookup_is_never_read(kernel_build, at_a_page_end):
    """Free space only, with an empty lookup that ends where an unreadable page begins: counted as numpy counts
    it, on the generic path (the run path reads an entry per run)."""
    lookup = at_a_page_end(np.zeros(0, np.int8))
    batch, depth = _one_view([(0.1 + 0.25 * k, 0.05, 0.1) for k in range(20)])   # under h_obstacle: free
    a, b = _pair()
    for acc in (a, b):
        acc.add(batch, depth, np.zeros(20, np.uint32), lookup)
    _same(a, b)
    assert b.n_obs.sum() >= 10 and b.votes.sum() == 0 and not _took_run_path(b)


def test_a_view_without_rays_counts_nothing():
    """add_view with (5, 0) constants: nothing in the band (the kernel used to divide by zero)."""
    acc = VoteAccumulator(GRID, C, 0.0, fused=True)
    acc.add_view(np.array([0.0, 1.25, 0.0]), np.zeros((5, 0), np.float32), np.zeros(0, np.float32),
                 np.zeros(0, np.uint32), np.zeros(3, np.int8))
    assert acc.points_in_band == 0 and acc.n_obs.sum() == 0
