"""Where a moved object may land: free explorable floor with clearance, away from doors, not splitting the floor.

All work happens on the crop of the map that holds every non-zero cell (the floor), through a
:class:`Workspace` that edits a variant's data in place and keeps its obstacle mask ``B(occupancy)`` up to
date. Candidate places for a footprint are found all at once: the free mask is correlated with the
footprint grown by the clearance (``cv2.filter2D``, which uses the DFT for large kernels), and a place is
valid where the whole grown footprint covers free cells. Places are then sampled and checked for
perceptibility (footprint IoU with the old place, distance moved) and connectivity: the free space
eroded by the agent radius must not be split into more pieces.
"""
from __future__ import annotations

from collections import Counter
from dataclasses import asdict, dataclass

import cv2
import numpy as np

from ..errors import SomgenError
from ..holes import fill_holes
from ..kernels import disk
from ..textfiles import dataclass_from_mapping
from ..presets import Preset
from ..som.container import binarise, obstacle_mask
from .objects import SomObject, channel_masks
from .pieces import FreePieces

#: Rejection reasons counted in ops records and the floor summary.
NO_FREE_PLACE = "no_free_place"
NOT_PERCEPTIBLE = "iou_too_high"
SPLITS_FLOOR = "splits_free_space"


@dataclass(frozen=True)
class PlacementConfig:
    """Rules for moves (lengths in metres).

    Attributes:
        clearance_m: free margin required around the moved footprint.
        keepout_m: no footprint cell within this distance of a keep-out class cell (doors, stairs).
        keepout_classes: class names whose cells repel moved objects (those absent from the preset are ignored).
        agent_radius_m: free space is eroded by this radius before its pieces are counted.
        min_move_m, max_move_m: range of the distance between the footprint centroids before and after.
        iou_max: a move is perceptible only if the footprint IoU with the old place is below this.
        rotate: allow rotations by k x 90 degrees.
        max_tries: sampled places checked per move (IoU and connectivity) before giving up.
        same_room: keep a moved object in its room, the piece of free floor (walls and other No-Op classes
            being the only obstacles) that the keep-out bands of the doors cut the floor into.
        move_scale_m: the distance moved follows ``exp(-(d - min_move_m) / move_scale_m)`` on
            ``[min_move_m, max_move_m]``, times what is free (docs/manipulate.md).
        other_room: share of the moves allowed into another room within reach (the next room).
        against_wall: a piece that stood against a wall is placed against a wall (if a place is free).
    """

    clearance_m: float = 0.15
    keepout_m: float = 0.5
    keepout_classes: tuple[str, ...] = ("door", "doorway", "stairs", "stair")
    agent_radius_m: float = 0.1
    min_move_m: float = 0.75
    max_move_m: float = 6.0
    iou_max: float = 0.5
    rotate: bool = True
    max_tries: int = 12
    same_room: bool = True
    move_scale_m: float = 1.0
    other_room: float = 0.1
    against_wall: bool = True

    def __post_init__(self) -> None:
        for name in ("clearance_m", "keepout_m", "agent_radius_m", "min_move_m", "max_move_m", "move_scale_m"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0")
        if self.max_move_m <= self.min_move_m:
            raise ValueError("max_move_m must exceed min_move_m")
        if not 0 < self.iou_max <= 1:
            raise ValueError("iou_max must be in (0, 1]")
        if self.move_scale_m <= 0:
            raise ValueError("move_scale_m must be > 0")
        if not 0 <= self.other_room <= 1:
            raise ValueError("other_room must be in [0, 1]")
        if self.max_tries < 1:
            raise ValueError("max_tries must be at least 1")

    def to_dict(self) -> dict:
        """JSON-ready fields (recorded in every variant and the floor summary)."""
        d = asdict(self)
        d["keepout_classes"] = list(self.keepout_classes)
        return d


def load_placement(cfg: "PlacementConfig | dict | None") -> PlacementConfig:
    """A :class:`PlacementConfig` from None (defaults), an instance or a mapping of its fields."""
    if isinstance(cfg, dict) and "keepout_classes" in cfg:
        names = cfg["keepout_classes"]
        if not isinstance(names, (list, tuple)) or not all(isinstance(n, str) for n in names):
            raise SomgenError(None, f"placement keepout_classes must be a list of class names, got {names!r}",
                              "write e.g. keepout_classes: [door, stairs] (see docs/manipulate.md)")
        cfg = {**cfg, "keepout_classes": tuple(names)}
    return dataclass_from_mapping(PlacementConfig, cfg, "placement", "see docs/manipulate.md")


def grown_footprint(mask: np.ndarray, clearance: int) -> np.ndarray:
    """The footprint dilated by a disk of ``clearance`` cells, padded so it fits: ``(h + 2cl, w + 2cl)`` uint8."""
    padded = np.pad(mask.astype(np.uint8), clearance)
    return cv2.dilate(padded, disk(clearance)) if clearance > 0 else padded


def keepout_channels(preset: Preset, cfg: PlacementConfig) -> list[int]:
    """The channels of the keep-out classes the preset has."""
    return [preset.index(n) for n in cfg.keepout_classes if preset.get(n) is not None]


def keepout_mask(crop: np.ndarray, preset: Preset, cfg: PlacementConfig, thr: int, resolution: float,
                 masks: dict[int, np.ndarray] | None = None) -> np.ndarray:
    """Bool mask of the cells within ``keepout_m`` of a keep-out class cell (doors, stairs).

    ``masks``: channel -> ``crop[..., c] >= thr`` for those channels, if known (same result).
    """
    chans = keepout_channels(preset, cfg)
    h, w = crop.shape[:2]
    if not chans:
        return np.zeros((h, w), dtype=bool)
    if masks is None:
        masks = dict(zip(chans, channel_masks(crop, [((c,), thr) for c in chans])))
    doors = np.zeros((h, w), dtype=bool)
    for c in chans:
        doors |= masks[c]
    if not doors.any():
        return doors
    dist = cv2.distanceTransform((~doors).view(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    return dist <= cfg.keepout_m / resolution


def wall_channels(preset: Preset) -> list[int]:
    """The channels of the No-Op obstacles (walls...): classes nothing moves."""
    return preset.channels_with_action("no_op", "empty")


def room_labels(crop: np.ndarray, preset: Preset, keepout: np.ndarray, walls: np.ndarray | None = None) -> np.ndarray:
    """int32 labels of the rooms: pieces of explorable floor free of No-Op obstacles (walls...) and of keep-out bands.

    ``walls``: the No-Op obstacles' mask (their channels sum to 128 or more) if known, else made here with
    :func:`somgen.manipulation.objects.channel_masks`; a preset without such classes has none.
    """
    if walls is None:   # (no wall channels: an all-False mask)
        walls = channel_masks(crop, [(wall_channels(preset), 128)])[0]
    free = binarise(crop[..., len(preset)]) & ~walls & ~keepout
    return cv2.connectedComponents(free.view(np.uint8), connectivity=8, ltype=cv2.CV_32S)[1]


def room_of(rooms: np.ndarray, box: tuple[int, int, int, int], mask: np.ndarray) -> int:
    """The room most of an object's cells lie in (crop ``box``), 0 if none."""
    labels = rooms[box[0]:box[2], box[1]:box[3]][mask]
    labels = labels[labels > 0]
    return int(np.bincount(labels).argmax()) if labels.size else 0


def box_overlap_iou(a_box, a_mask: np.ndarray, b_box, b_mask: np.ndarray) -> float:
    """IoU of two footprints given as (row0, col0, ...) boxes with cropped masks."""
    r0, c0 = max(a_box[0], b_box[0]), max(a_box[1], b_box[1])
    r1 = min(a_box[0] + a_mask.shape[0], b_box[0] + b_mask.shape[0])
    c1 = min(a_box[1] + a_mask.shape[1], b_box[1] + b_mask.shape[1])
    inter = 0
    if r1 > r0 and c1 > c0:
        ma = a_mask[r0 - a_box[0]:r1 - a_box[0], c0 - a_box[1]:c1 - a_box[1]]
        mb = b_mask[r0 - b_box[0]:r1 - b_box[0], c0 - b_box[1]:c1 - b_box[1]]
        inter = int(np.count_nonzero(ma & mb))
    union = int(a_mask.sum()) + int(b_mask.sum()) - inter
    return inter / union if union else 0.0


@dataclass
class Placement:
    """An accepted place: rotation and top-left cell (crop coordinates) of the rotated footprint."""

    rotation_k: int
    row: int
    col: int
    mask: np.ndarray
    tries: int
    rejected: Counter


class Workspace:
    """A variant's data cropped to the floor, edited in place, with its obstacle mask kept up to date.

    Args:
        data: ``(h, w, C + 1)`` uint8 view of the variant's data on the crop (writes go to the variant).
        num_classes: ``C``.
        keepout: bool mask of cells where no moved footprint may lie.
        cfg, resolution: placement rules and cell size.
        obstacle: the obstacle mask of ``data`` if known (copied).
        walls: bool mask of the No-Op obstacles (walls...), for placing pieces that stood against a wall.
        explorable: ``binarise`` of the explorable channel if known (never edited, so it may be shared).
        pieces: the :class:`FreePieces` of ``data`` as it is now, if known (copied): the first move then
            needs no labelling of the whole floor, and every lift updates them locally.

    Every edit's window (crop rows and columns) is appended to ``touched``, so a caller can undo a variant
    on a reused buffer in time proportional to its edits.
    """

    def __init__(self, data: np.ndarray, num_classes: int, keepout: np.ndarray, cfg: PlacementConfig,
                 resolution: float, obstacle: np.ndarray | None = None, walls: np.ndarray | None = None,
                 explorable: np.ndarray | None = None, pieces: FreePieces | None = None) -> None:
        self.data = data
        self.C = num_classes
        self.explorable = binarise(data[..., num_classes]) if explorable is None else explorable
        self.keepout = keepout
        self.cfg = cfg
        self.res = resolution
        self.obstacle = obstacle_mask(data, num_classes) if obstacle is None else obstacle.copy()
        self.clearance = int(round(cfg.clearance_m / resolution))
        self._agent = disk(cfg.agent_radius_m / resolution)
        self.walls = walls
        self.touched: list[tuple[int, int, int, int]] = []
        self._pieces: FreePieces | None = None if pieces is None else pieces.copy(self._free)

    # ------------------------------------------------------------ editing
    def _free(self, r0: int, c0: int, r1: int, c1: int) -> np.ndarray:
        return self.explorable[r0:r1, c0:c1] & ~self.obstacle[r0:r1, c0:c1]

    def _refresh(self, r0: int, c0: int, r1: int, c1: int) -> None:
        self.touched.append((r0, c0, r1, c1))
        self.obstacle[r0:r1, c0:c1] = obstacle_mask(self.data[r0:r1, c0:c1], self.C)

    def clear(self, channel: int, row: int, col: int, mask: np.ndarray) -> None:
        """Set ``channel`` to 0 on the cells of ``mask`` placed with its top-left at (row, col)."""
        h, w = mask.shape
        self.data[row:row + h, col:col + w, channel][mask] = 0
        self._refresh(row, col, row + h, col + w)
        self.lifted(row, col, mask)

    def paste(self, channel: int, row: int, col: int, mask: np.ndarray, patch: np.ndarray,
              check: bool = True) -> np.ndarray:
        """Write ``patch`` into ``channel`` on the cells of ``mask`` at (row, col); returns the old values.

        ``check=False``: the caller keeps the free pieces up to date itself (:meth:`find_place`); otherwise
        they are labelled again on next use.
        """
        h, w = mask.shape
        view = self.data[row:row + h, col:col + w, channel]
        old = view.copy()
        view[mask] = patch[mask]
        self._refresh(row, col, row + h, col + w)
        if check:
            self._pieces = None
        return old

    def restore(self, channel: int, row: int, col: int, old: np.ndarray, check: bool = True) -> None:
        """Undo a :meth:`paste`: put back the values it returned."""
        h, w = old.shape
        self.data[row:row + h, col:col + w, channel] = old
        self._refresh(row, col, row + h, col + w)
        if check:
            self._pieces = None

    # ------------------------------------------------------------ queries
    def placeable(self) -> np.ndarray:
        """Cells a moved footprint (with its clearance) may cover: explorable, free, outside the keep-out band."""
        return self.explorable & ~self.obstacle & ~self.keepout

    def free_pieces(self, solid: tuple[int, int, np.ndarray] | None = None,
                    stats: bool = True) -> tuple[int, np.ndarray, np.ndarray | None]:
        """Pieces of the free explorable space eroded by the agent radius: (count incl. background, labels, stats).

        ``solid = (row, col, mask)`` marks extra cells as blocked (a placed footprint with its holes filled);
        ``stats=False`` skips the per-piece boxes (None).
        """
        free = self.explorable & ~self.obstacle
        if solid is not None:
            r, c, m = solid
            free[r:r + m.shape[0], c:c + m.shape[1]] &= ~m
        free = free.view(np.uint8)
        eroded = cv2.erode(free, self._agent, borderType=cv2.BORDER_CONSTANT, borderValue=0)
        if not stats:
            return (*cv2.connectedComponentsWithAlgorithm(eroded, 8, cv2.CV_32S, cv2.CCL_SPAGHETTI), None)
        n, labels, boxes, _ = cv2.connectedComponentsWithStatsWithAlgorithm(eroded, 8, cv2.CV_32S, cv2.CCL_SPAGHETTI)
        return n, labels, boxes

    def splits(self, before: tuple[int, np.ndarray, np.ndarray], row: int, col: int, mask: np.ndarray) -> bool:
        """True if the footprint ``mask`` placed at (row, col) splits a piece of ``before`` into several.

        The footprint counts with its holes filled (the free cells a cushion left inside a sofa are no way
        through). Adding obstacles only shrinks pieces, so the pieces are not split exactly when the new
        count equals the old count minus the pieces that vanished (all of which touch the footprint).
        """
        n0, labels0, stats0 = before
        n1, labels1, _ = self.free_pieces((row, col, fill_holes(mask)), stats=False)
        pad = int(self._agent.shape[0])
        r0, c0 = max(0, row - pad), max(0, col - pad)
        r1, c1 = row + mask.shape[0] + pad, col + mask.shape[1] + pad
        touched = np.unique(labels0[r0:r1, c0:c1])
        vanished = 0
        for lab in touched[touched > 0]:
            x, y, w, h = (int(v) for v in stats0[lab, :4])
            if not np.any((labels0[y:y + h, x:x + w] == lab) & (labels1[y:y + h, x:x + w] > 0)):
                vanished += 1
        return n1 - 1 > (n0 - 1) - vanished

    def pieces(self) -> FreePieces:
        """The incrementally kept pieces of the eroded free space (labelled on first use in this variant)."""
        if self._pieces is None:
            self._pieces = FreePieces(self._free, self.obstacle.shape, self._agent)
        return self._pieces

    def lifted(self, row: int, col: int, mask: np.ndarray) -> None:
        """Tell the pieces that the cells of ``mask`` at (row, col) may have become free."""
        if self._pieces is not None:
            self._pieces.freed(row, col, *mask.shape)

    def find_place(self, channel: int, bbox: tuple[int, int, int, int], mask: np.ndarray, patch: np.ndarray,
                   rng: np.random.Generator, region: np.ndarray | None = None, rooms: np.ndarray | None = None,
                   room: int = 0) -> Placement | Counter:
        """Sample a valid place for a lifted object (crop ``bbox``, ``mask``, ``patch``); a Counter of rejections if none.

        The object must already be cleared from its old place. On success the patch is pasted there.
        ``region`` (bool, crop-sized) restricts the place; ``rooms``/``room`` keep it in that room (label) but
        for ``other_room`` of the moves, and (if ``other_room > 0``) a move that finds no place in its room is
        retried in any room within reach. A piece that stood against a wall goes against a wall if it can.
        """
        cfg = self.cfg
        rejected: Counter = Counter()
        oc = np.array(np.nonzero(mask), dtype=np.float64).mean(axis=1) + (bbox[0], bbox[1])
        at_wall = cfg.against_wall and self.walls is not None and self._near_wall((bbox[0], bbox[1]), mask)
        in_room = rooms is not None and room > 0 and rng.random() >= cfg.other_room
        stages = [(in_room, at_wall), (in_room, False)]
        if cfg.other_room > 0 or rooms is None or room == 0:
            stages += [(False, at_wall), (False, False)]
        tries = 0
        for stage in dict.fromkeys(stages):
            found = self._search(channel, bbox, mask, patch, rng, oc, region, rooms if stage[0] else None, room,
                                 stage[1], rejected, tries)
            if isinstance(found, Placement):
                return found
            tries = found
        return rejected

    def _near_wall(self, at: tuple[int, int], mask: np.ndarray) -> bool:
        """True if the footprint at ``at`` lies within the clearance + 1 cell of a wall (No-Op) cell."""
        assert self.walls is not None  # (asked only when there are walls)
        m = self.clearance + 1
        r0, c0 = max(0, at[0] - m), max(0, at[1] - m)
        win = self.walls[r0:at[0] + mask.shape[0] + m, c0:at[1] + mask.shape[1] + m]
        grown = cv2.dilate(np.pad(mask.view(np.uint8), m), disk(m))
        grown = grown[r0 - (at[0] - m):, c0 - (at[1] - m):][:win.shape[0], :win.shape[1]]
        return bool(np.any(win & (grown > 0)))

    @staticmethod
    def _fits(window: np.ndarray, kernel: np.ndarray, exact: bool) -> np.ndarray:
        """Where the kernel (top-left anchor) covers only True cells of ``window``.

        ``exact=False``: the kernel's bounding box must (a separable box erosion, O(cells)), a sufficient
        test that finds most places; ``exact=True``: the correlation with the kernel (``cv2.filter2D``).
        """
        kh, kw = kernel.shape
        if not exact:
            return cv2.erode(window.view(np.uint8), np.ones((kh, kw), np.uint8), anchor=(0, 0),
                             borderType=cv2.BORDER_CONSTANT, borderValue=0) > 0
        score = cv2.filter2D(window.astype(np.float32), cv2.CV_32F, kernel.astype(np.float32), anchor=(0, 0),
                             borderType=cv2.BORDER_CONSTANT)
        return score >= float(kernel.sum()) - 0.5

    def _search(self, channel: int, bbox, mask: np.ndarray, patch: np.ndarray, rng: np.random.Generator,
                oc: np.ndarray, region: np.ndarray | None, rooms: np.ndarray | None, room: int, at_wall: bool,
                rejected: Counter, tries: int) -> Placement | int:
        """One search stage: candidates on a window of ``max_move_m`` around the object; the tries used if none."""
        cfg, cl = self.cfg, self.clearance
        reach = int(np.ceil(cfg.max_move_m / self.res))
        budget = tries + cfg.max_tries
        pieces = self.pieces()
        for k in (rng.permutation(4) if cfg.rotate else np.zeros(1, dtype=np.int64)):
            k = int(k)
            mk, pk = np.rot90(mask, k), np.rot90(patch, k)
            kernel = grown_footprint(mk, cl)
            kh, kw = kernel.shape
            w0r, w0c = max(0, int(oc[0]) - reach - kh), max(0, int(oc[1]) - reach - kw)
            w1r = min(self.obstacle.shape[0], int(oc[0]) + reach + kh)
            w1c = min(self.obstacle.shape[1], int(oc[1]) + reach + kw)
            win = (slice(w0r, w1r), slice(w0c, w1c))
            window = self.explorable[win] & ~self.obstacle[win] & ~self.keepout[win]
            if region is not None:
                window &= region[win]
            if rooms is not None:
                window &= rooms[win] == room
            near = None
            if at_wall:
                assert self.walls is not None  # (a stage at a wall needs walls)
                # any wall cell in the box of the footprint grown by the clearance + 1 (its top-left one cell
                # above-left of the kernel's): a box dilation, O(cells) whatever the footprint's size
                touch = cv2.dilate(self.walls[win].view(np.uint8), np.ones((kh + 2, kw + 2), np.uint8),
                                   anchor=(0, 0), borderType=cv2.BORDER_CONSTANT, borderValue=0)
                near = np.zeros(window.shape, bool)
                near[1:, 1:] = touch[:-1, :-1] > 0
            centre = np.array(np.nonzero(mk), dtype=np.float64).mean(axis=1)
            for exact in (False, True):               # the box test first; the exact one only if it finds none
                if exact and kernel.all():
                    break
                ok = self._fits(window, kernel, exact)
                if near is not None:
                    ok &= near
                rr, cc = np.nonzero(ok)
                top, left = rr + w0r + cl, cc + w0c + cl
                dist = np.hypot(top + centre[0] - oc[0], left + centre[1] - oc[1]) * self.res
                inside = (dist >= cfg.min_move_m) & (dist <= cfg.max_move_m)
                top, left, dist = top[inside], left[inside], dist[inside]
                if top.size:
                    break
            if top.size == 0:
                rejected[NO_FREE_PLACE] += 1
                continue
            # Efraimidis-Spirakis weighted order: a candidate at distance d weighs exp(-d / scale) / d, so
            # the distances drawn follow exp(-d / scale) on [min_move_m, max_move_m] (times what is free).
            weight = np.exp(-(dist - cfg.min_move_m) / cfg.move_scale_m) / np.maximum(dist, self.res)
            keys = -np.log(rng.random(top.size)) / weight          # the smallest keys come first
            m = budget - tries
            first = np.argpartition(keys, m)[:m] if keys.size > m else np.arange(keys.size)
            for i in first[np.argsort(keys[first], kind="stable")]:
                tries += 1
                r, c = int(top[i]), int(left[i])
                under = window[r - cl - w0r:r - cl - w0r + kh, c - cl - w0c:c - cl - w0c + kw]
                if under.shape != kernel.shape or np.any((kernel > 0) & ~under):
                    rejected[NO_FREE_PLACE] += 1
                    continue
                if box_overlap_iou((bbox[0], bbox[1]), mask, (r, c), mk) >= cfg.iou_max:
                    rejected[NOT_PERCEPTIBLE] += 1
                    continue
                old = self.paste(channel, r, c, mk, pk, check=False)
                if pieces.blocks_split(r, c, fill_holes(mk)):
                    self.restore(channel, r, c, old, check=False)
                    rejected[SPLITS_FLOOR] += 1
                    continue
                return Placement(k, r, c, mk, tries, rejected)
            if tries >= budget:
                break
        return tries


def object_patch(data: np.ndarray, obj: SomObject, offset: tuple[int, int]) -> tuple[tuple[int, int, int, int], np.ndarray]:
    """The object's crop bbox and its own probability patch (its channel's values on its cells, 0 elsewhere)."""
    r0, c0, r1, c1 = obj.bbox
    b = (r0 - offset[0], c0 - offset[1], r1 - offset[0], c1 - offset[1])
    patch = np.where(obj.mask, data[b[0]:b[2], b[1]:b[3], obj.class_index], 0).astype(np.uint8)
    return b, patch
