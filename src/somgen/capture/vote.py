"""Voting ray-cast views into a map grid: DESIGN.md "Semantic Occupancy Map (SOM): what a cell means".

Every hit ``d`` along a ray ``origin + d * direction`` (``d`` = z-depth, directions from ``K^-1``) is a world
point. For a view v and a cell x, the points of v in x whose height above the floor ``h = y - floor_y``
lies in ``[h_min, h_max]`` (``[-0.1, 1.5]`` m) decide v's vote: none -> v did not observe x; some with
``h > h_obstacle`` -> a vote for the most frequent class among those points (ties: the lowest class
index); otherwise a vote for free. Hits deeper than ``max_depth`` are dropped like a depth sensor's
out-of-range pixels. ``p_c(x) = votes_c(x) / n_obs(x)``, ``explorable = n_obs > 0``.

Two implementations give the same counts: the fused compiled vote (:mod:`.vote_native`, one pass per
view in C, the default where a C compiler is) and the numpy vote below (the fallback and the reference).

In numpy, everything is vectorised over the rays of many views at once: points outside the height band are
dropped first (only y is needed for that), the survivors get a cell id from :class:`MapGrid`, and the
per-(view, cell, class) counts come from one sort of combined integer keys. Pixels are column-major, so
consecutive points very often share a key (a wall column lands in one cell); runs of equal keys are
merged in O(n) before sorting, which keeps the vote well below the cost of ray casting.
"""
from __future__ import annotations

import numpy as np

from ..errors import SomgenOSError
from ..grid import MapGrid
from ..som.container import quantise
from . import vote_native
from .camera import RayBatch
from .threads import default_threads, run, view_chunks

#: Lowest height above the floor that still counts (points below are under the floor: holes, stairs down).
H_MIN = -0.1
#: A batch is split over threads only into parts of at least this many rays.
MIN_RAYS_PER_THREAD = 1 << 17


def _runs(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start indices and lengths of runs of equal consecutive values."""
    n = len(keys)
    if n == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    change = np.empty(n, dtype=bool)
    change[0] = True
    np.not_equal(keys[1:], keys[:-1], out=change[1:])
    starts = np.flatnonzero(change)
    return starts, np.diff(np.append(starts, n))


def _add_counts(target: np.ndarray, index: np.ndarray) -> None:
    """``target[i] += number of occurrences of i in index`` (no ufunc.at: slow for small integer dtypes).

    A bincount over the whole target when the index is not much smaller than it, else sorted runs.
    """
    if 8 * len(index) >= len(target):
        target += np.bincount(index, minlength=len(target)).astype(target.dtype)
        return
    s = np.sort(index)
    starts, lengths = _runs(s)
    target[s[starts]] += lengths.astype(target.dtype)


#: Cells per block of :meth:`VoteAccumulator.quantised` (a block's float copy stays within a few MB).
QUANTISE_CELLS = 1 << 14


def _far(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Far limits from band bounds: just beyond ``hi`` (float32 rounding), -1 where ``hi < lo``."""
    return np.where(hi >= lo, hi * np.float32(1 + 1e-5) + np.float32(1e-6), np.float32(-1.0))


def _pack(*rows: np.ndarray) -> np.ndarray:
    """Per-ray rows stacked, ``(len(rows), n)`` float32."""
    return np.stack([np.asarray(r, dtype=np.float32) for r in rows])


def _group_starts(sorted_keys: np.ndarray) -> np.ndarray:
    return _runs(sorted_keys)[0]


def majority(keys: np.ndarray, num_classes: int) -> tuple[np.ndarray, np.ndarray]:
    """Per group, the most frequent class: ``keys = group * num_classes + class`` -> ``(groups, classes)``.

    Ties go to the lowest class index. ``keys`` may come in any order; runs of equal consecutive keys
    are merged before sorting.
    """
    starts, lengths = _runs(keys)
    run_keys = keys[starts]
    order = np.argsort(run_keys)  # equal keys are summed: no need for a stable sort
    run_keys, lengths = run_keys[order], lengths[order]
    ustart = _group_starts(run_keys)
    ukeys = run_keys[ustart]
    counts = np.add.reduceat(lengths, ustart) if len(ustart) else lengths[:0]
    groups = ukeys // num_classes
    gstart = _group_starts(groups)
    gid = np.repeat(np.arange(len(gstart)), np.diff(np.append(gstart, len(groups))))
    best = np.maximum.reduceat(counts, gstart) if len(gstart) else counts[:0]
    is_best = np.flatnonzero(counts == best[gid])
    first = is_best[_group_starts(gid[is_best])]  # classes ascend within a group: lowest index wins
    return groups[first], ukeys[first] % num_classes


class VoteAccumulator:
    """Observation and class-vote counts over a window of the map grid.

    Attributes:
        window: the grid the counts cover (the floor's extent within the map grid).
        n_obs: ``(rows * cols,)`` number of views that observed each cell.
        votes: ``(rows * cols, C)`` number of views that voted each class in each cell.
        fused: the compiled vote (:mod:`.vote_native`), None for the numpy one. ``fused=None`` (default)
            takes it where a C compiler is, ``False`` the numpy vote; both give the same counts.
    """

    def __init__(self, window: MapGrid, num_classes: int, floor_y: float, h_max: float = 1.5,
                 h_obstacle: float = 0.2, h_min: float = H_MIN, max_depth: float = 10.0,
                 max_views: int | None = None, threads: int | None = None, fused: bool | None = None) -> None:
        if not h_min <= h_obstacle <= h_max:
            raise ValueError(f"need h_min <= h_obstacle <= h_max, got {h_min}, {h_obstacle}, {h_max}")
        self.window = window
        self.num_classes = int(num_classes)
        self.floor_y = float(floor_y)
        self.h_min, self.h_max, self.h_obstacle = float(h_min), float(h_max), float(h_obstacle)
        self.max_depth = float(max_depth)
        # A cell gets at most one count per view: uint16 suffices while there are fewer views than 65535.
        dtype = np.uint16 if max_views is not None and max_views < np.iinfo(np.uint16).max else np.uint32
        n = window.shape[0] * window.shape[1]
        self.n_obs = np.zeros(n, dtype=dtype)
        self.votes = np.zeros((n, self.num_classes), dtype=dtype)
        self.points_in_band = 0
        self.threads = max(1, int(threads if threads is not None else default_threads()))
        lib = vote_native.kernel() if fused is not False else None
        if fused and lib is None:
            raise SomgenOSError(None, "the fused vote cannot be compiled here (no C compiler)",
                                "install a C compiler (cc) or vote with fused=False")
        self.fused = None if lib is None else vote_native.FusedVote(lib, n, self.num_classes)

    @property
    def num_cells(self) -> int:
        return len(self.n_obs)

    def band_bounds(self, dy: np.ndarray, camera_height) -> tuple[np.ndarray, np.ndarray]:
        """Per ray, the depths ``[lo, hi]`` whose points lie in the height band (and within max_depth).

        A point at depth d has ``h = camera_height + d * dy`` (``camera_height`` above the floor, ``dy`` the
        ray's vertical direction), so ``h_min <= h <= h_max`` is an interval of d; testing depths against
        it drops every point outside the band in two comparisons, before anything else is computed.
        """
        dy = np.asarray(dy, dtype=np.float64)
        ch = np.asarray(camera_height, dtype=np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            t1, t2 = (self.h_min - ch) / dy, (self.h_max - ch) / dy
            lo = np.maximum(0.0, np.minimum(t1, t2))
            hi = np.minimum(self.max_depth, np.maximum(t1, t2))
        level = dy == 0
        in_band = (self.h_min <= ch) & (ch <= self.h_max)
        lo = np.where(level, 0.0, lo)
        hi = np.where(level, np.where(in_band, self.max_depth, -1.0), hi)
        return lo.astype(np.float32), hi.astype(np.float32)

    def cell_steps(self, dx: np.ndarray, dz: np.ndarray, out: np.ndarray | None = None,
                   scratch: np.ndarray | None = None) -> np.ndarray:
        """``(2, n)`` float32 rows ``(drow, dcol)``: how far a point moves on the window, in continuous
        (row, col), per unit of depth along directions ``(dx, dz)`` (``world_to_continuous`` of the
        direction minus that of the world origin, in float64, rounded once to float32).

        ``out`` ``(2, n)`` float32 and ``scratch`` ``(2, n)`` float64: buffers to reuse, so a one-image
        vote at every agent step allocates no per-ray array.
        """
        w = self.window
        r0, c0 = w.world_to_continuous(0.0, 0.0)
        s = np.empty((2, len(dx)), dtype=np.float64) if scratch is None else scratch
        s[0], s[1] = dz, dx
        np.subtract(s, np.array([[w.origin_z], [w.origin_x]]), out=s)
        np.divide(s, w.resolution, out=s)
        out = np.empty((2, len(dx)), dtype=np.float32) if out is None else out
        np.subtract(s, np.array([[r0], [c0]]), out=out, casting="same_kind")
        return out

    def _batch_constants(self, batch: RayBatch) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(lo, hi, height, drow, dcol)`` per ray: band bounds, camera height above the floor, cell steps."""
        heights = batch.origins[:, 1] - self.floor_y
        same = bool(np.all(heights == heights[0]))
        n = len(batch.dy)
        block = batch.block
        # Per-ray constants of a reusable block are made once, for all its rays (a batch is a prefix): from
        # one cycle of headings, tiled (they are element-wise in the directions, which repeat after a cycle).
        dx, dy, dz = block.cycle if block is not None else (batch.dx, batch.dy, batch.dz)
        reps = block.directions.shape[1] // block.cycle.shape[1] if block is not None else 1

        def tiled(*rows: np.ndarray) -> tuple[np.ndarray, ...]:
            return tuple(np.tile(r, reps) for r in rows) if reps > 1 else rows

        def make_steps():
            return tiled(*self.cell_steps(dx, dz))

        if same:
            height = float(heights[0])
            ch = np.float32(height)
            key = ("band", self.h_min, self.h_max, self.max_depth, height)
            lo, hi = (block.cached(key, lambda: tiled(*self.band_bounds(dy, height))) if block
                      else self.band_bounds(dy, height))
            lo, hi = lo[:n], hi[:n]
        else:
            ch = np.repeat(heights, batch.pixels_per_view).astype(np.float32)
            lo, hi = self.band_bounds(batch.dy, ch.astype(np.float64))
        if block is not None:
            drow, dcol = block.cached(("steps", self.window.origin_x, self.window.origin_z, self.window.resolution),
                                      make_steps)
            drow, dcol = drow[:n], dcol[:n]
        else:
            drow, dcol = make_steps()
        return lo, hi, ch, drow, dcol

    def far_limits(self, batch: RayBatch) -> np.ndarray:
        """Per ray, a depth past which no hit can vote: just beyond where the ray leaves the height band
        (or max_depth), -1 where it never enters the band. Casting with it as ``tfar`` changes no vote:
        a hit beyond it would be dropped by :meth:`add` anyway."""
        lo, hi = self._batch_constants(batch)[:2]
        block, heights = batch.block, batch.origins[:, 1] - self.floor_y
        if block is None or not bool(np.all(heights == heights[0])):
            return _far(lo, hi)
        key = ("band", self.h_min, self.h_max, self.max_depth, float(heights[0]))  # made by _batch_constants
        return block.cached(("far",) + key, lambda: _far(*block.cached(key, None)))[: len(lo)]

    def add(self, batch: RayBatch, depth: np.ndarray, labels: np.ndarray, lookup: np.ndarray | None = None) -> None:
        """Vote the views of one ray-cast batch.

        ``depth`` ``(V * P,)`` ray parameters (inf on a miss); ``labels`` ``(V * P,)`` the class of each hit,
        or, with ``lookup``, an index into it (e.g. the hit triangle and ``lookup`` the class per face), so
        that only the points that vote are looked up. Views are independent: a batch may hold any number.
        Large batches are split over :attr:`threads` threads by views (numpy and ctypes release the GIL);
        the counts are sums, so they do not depend on the split. float32 depths go to the fused vote
        when there is one, others to the numpy vote. A label outside ``lookup`` or a class outside the preset
        raises :class:`~somgen.errors.SomgenValueError`; the counts are then left partial (the fused vote may
        have counted other views of the batch, the numpy vote none), so make a new accumulator after it.
        """
        if batch.num_views == 0:
            return
        consts = self._batch_constants(batch)
        parts = max(1, min(self.threads, len(depth) // MIN_RAYS_PER_THREAD))
        if self.fused is not None and np.asarray(depth).dtype == np.float32:  # else numpy's float64 arithmetic
            self.points_in_band += self.fused.add(self.n_obs, self.votes, self.window.shape, self.h_obstacle,
                                                  self._packed(batch, consts), self._view_constants(batch, consts[2]),
                                                  batch.pixels_per_view, depth, labels, lookup, parts)
            return
        results = run(view_chunks(batch.num_views, parts),
                      lambda v0, v1: self._votes(batch.origins, batch.dy, batch.pixels_per_view, consts, depth,
                                                 labels, lookup, v0, v1))
        self._add_results(results)

    def _add_results(self, results: list) -> None:
        """Add the numpy vote's ``(observed, votes, in_band)`` of each part (:meth:`_votes`) to the counts."""
        self.points_in_band += sum(r[2] for r in results)
        _add_counts(self.n_obs, np.concatenate([r[0] for r in results]))
        _add_counts(self.votes.reshape(-1), np.concatenate([r[1] for r in results]))

    # ---------------------------------------------------------------- one view at a time, constants made ahead
    def reset(self, window: MapGrid | None = None) -> None:
        """Zero the counts in place (nothing is allocated), optionally moving them to ``window``, a grid of
        the same shape: one accumulator then votes image after image, each on its own window."""
        if window is not None:
            if window.shape != self.window.shape:
                raise ValueError(f"the window must keep the shape {self.window.shape}, got {window.shape}")
            self.window = window
        self.n_obs.fill(0)
        self.votes.fill(0)
        self.points_in_band = 0

    def add_view(self, origin: np.ndarray, constants: np.ndarray, depth: np.ndarray, labels: np.ndarray,
                 lookup: np.ndarray | None = None) -> None:
        """Vote one view from per-ray constants its caller made ahead: the counts of :meth:`add` on a batch
        of that one view, without the per-batch work (what a vote at every step of an agent would repeat).

        ``origin`` ``(x, y, z)`` the camera centre (the float64 values of :attr:`RayBatch.origins`);
        ``constants`` ``(5, P)`` float32, the rows :data:`vote_native.CONSTANTS` of the view's ``P`` rays:
        ``lo, hi`` of :meth:`band_bounds` at the camera height ``origin[1] - floor_y``, ``drow, dcol`` of
        :meth:`cell_steps` on this window, and ``dy`` (:class:`somgen.agent.depth.DepthSensor` keeps the
        band rows per camera height and refills the steps at each step). ``depth``, ``labels`` and
        ``lookup`` as for :meth:`add`.
        """
        x, y, z = (float(v) for v in np.asarray(origin).reshape(3))
        height = np.float32(y - self.floor_y)
        constants = np.ascontiguousarray(constants, dtype=np.float32)   # no copy for the sensor's own rows
        pixels = constants.shape[1] if constants.ndim == 2 else -1
        if constants.shape != (len(vote_native.CONSTANTS), pixels) or len(depth) != pixels or len(labels) != pixels:
            raise ValueError(f"add_view needs constants ({len(vote_native.CONSTANTS)}, P) and P depths and labels, got "
                             f"{constants.shape}, {len(depth)} and {len(labels)}")
        if self.fused is not None and np.asarray(depth).dtype == np.float32:
            w = self.window
            r0, c0 = w.world_to_continuous(x, z)   # as _view_constants makes them for a batch
            view = np.array([[r0, c0, height]], dtype=np.float32)
            self.points_in_band += self.fused.add(self.n_obs, self.votes, w.shape, self.h_obstacle, constants, view,
                                                  pixels, depth, labels, lookup, 1)
            return
        consts = (constants[0], constants[1], height, constants[2], constants[3])
        self._add_results([self._votes(np.array([[x, y, z]]), constants[4], pixels, consts, depth, labels, lookup,
                                       0, 1)])

    def _packed(self, batch: RayBatch, consts) -> np.ndarray:
        """The fused vote's per-ray constants ``(5, period)`` (:data:`vote_native.CONSTANTS`): one cycle of
        headings of a reusable block (made once per block), else every ray of the batch."""
        lo, hi, ch, drow, dcol = consts
        block = batch.block
        if block is not None and np.ndim(ch) == 0:
            period = len(block.headings) * batch.pixels_per_view
            height = float(batch.origins[0, 1] - self.floor_y)  # the float64 height that made lo, hi
            key = ("fused", self.h_min, self.h_max, self.max_depth, height, self.window.origin_x,
                   self.window.origin_z, self.window.resolution)
            if len(lo) >= period:
                return block.cached(key, lambda: _pack(lo[:period], hi[:period], drow[:period], dcol[:period],
                                                       block.directions[1, :period]))
        return _pack(lo, hi, drow, dcol, batch.dy)

    def _view_constants(self, batch: RayBatch, ch) -> np.ndarray:
        """``(V, 3)`` float32 per view: continuous row and column of the origin, camera height."""
        r0, c0 = self.window.world_to_continuous(batch.origins[:, 0], batch.origins[:, 2])
        out = np.empty((batch.num_views, 3), dtype=np.float32)
        out[:, 0], out[:, 1] = r0, c0
        out[:, 2] = ch if np.ndim(ch) == 0 else ch[:: batch.pixels_per_view]
        return out

    def _votes(self, origins: np.ndarray, dy: np.ndarray, p: int, consts, depth, labels, lookup, v0: int, v1: int):
        """Views ``v0:v1`` of a batch (its ``(V, 3)`` origins, per-ray ``dy``, ``p`` rays a view) -> (cell of
        every (view, cell) observation, flat cell * C + class of every class vote, points in the band)."""
        rs = slice(v0 * p, v1 * p)
        lo, hi, ch, drow, dcol = (c[rs] if np.ndim(c) else c for c in consts)
        depth, labels, dy = depth[rs], labels[rs], dy[rs]
        keep = depth >= lo
        keep &= depth <= hi
        idx = np.flatnonzero(keep)
        in_band = len(idx)
        view = idx // p
        d = depth[idx]
        r0, c0 = self.window.world_to_continuous(origins[v0:v1, 0], origins[v0:v1, 2])
        row = r0.astype(np.float32)[view] + d * drow[idx]
        col = c0.astype(np.float32)[view] + d * dcol[idx]
        rows, cols = self.window.shape
        inside = (row >= 0) & (row < rows) & (col >= 0) & (col < cols)
        sel = np.flatnonzero(inside)
        if len(sel) < len(idx):
            idx, view, d, row, col = idx[sel], view[sel], d[sel], row[sel], col[sel]
        n, c = self.num_cells, self.num_classes
        # Keys (view, cell, class) in int32 whenever they fit: faster to sort.
        kt = np.int32 if (v1 - v0) * n * c < 2**31 else np.int64
        # Continuous coordinates are >= 0 here, so truncation is the floor of MapGrid.world_to_cell, and
        # row * cols + col is MapGrid.flat_index (row-major).
        view_cell = view.astype(kt) * kt(n) + row.astype(kt) * kt(cols) + col.astype(kt)
        starts, _ = _runs(view_cell)
        pairs = np.sort(view_cell[starts])
        observed = pairs[_runs(pairs)[0]] % kt(n)
        h = (ch if np.ndim(ch) == 0 else ch[idx]) + d * dy[idx]
        obstacle = np.flatnonzero(h > self.h_obstacle)
        hit = labels[idx[obstacle]]
        if lookup is not None:
            if len(hit) and not -len(lookup) <= int(hit.min()) <= int(hit.max()) < len(lookup):
                raise vote_native.lookup_error(len(lookup))
            hit = lookup[hit]
        if len(hit) and not 0 <= int(hit.min()) <= int(hit.max()) < c:
            raise vote_native.class_error(c)   # as the fused vote: a class off the preset is an error
        cls = hit.astype(kt)
        groups, classes = majority(view_cell[obstacle] * kt(c) + cls, c)
        return observed, (groups % kt(n)) * kt(c) + classes, in_band

    # ---------------------------------------------------------------- results
    @property
    def explorable(self) -> np.ndarray:
        """``(rows, cols)`` bool: observed by at least one view."""
        return (self.n_obs > 0).reshape(self.window.shape)

    def probabilities(self) -> np.ndarray:
        """``(rows, cols, C)`` float32 ``p_c = votes_c / n_obs`` (0 where unobserved)."""
        n = np.maximum(self.n_obs, 1).astype(np.float32)
        return (self.votes / n[:, None]).astype(np.float32).reshape(self.window.shape + (self.num_classes,))

    def quantised(self) -> np.ndarray:
        """``(rows, cols, C + 1)`` uint8 SOM data (``round(255 p)``, explorable last).

        Equal to :meth:`SOM.from_probabilities` on :meth:`probabilities`, without a float copy of the whole
        map: blocks of :data:`QUANTISE_CELLS` cells, every channel at once (contiguous rows of the counts).
        """
        rows, cols = self.window.shape
        c = self.num_classes
        out = np.empty((rows, cols, c + 1), dtype=np.uint8)
        flat = out.reshape(-1, c + 1)
        n = np.maximum(self.n_obs, 1).astype(np.float32)
        for a in range(0, len(n), QUANTISE_CELLS):
            b = min(len(n), a + QUANTISE_CELLS)
            flat[a:b, :c] = quantise(self.votes[a:b] / n[a:b, None])
        flat[:, c] = self.explorable.reshape(-1) * np.uint8(255)   # explorable: round(255 * 1) where observed
        return out
