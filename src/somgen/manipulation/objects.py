"""Objects of a SOM: 8-connected groups of ``p_c >= tau`` in each channel, numbered in raster order.

Fragments of a channel at most ``gap`` cells apart (2 by default) are one object (distance grouping, a
departure from plain CCL documented in docs/choices.md).

Channels overlap (a cushion lies on a sofa), so every channel is labelled on its own with OpenCV's
``CCL_SPAGHETTI`` (the algorithm the paper cites). Component ids are renumbered so that they do not
depend on the labelling algorithm: within a channel, object ``1`` is the one whose first cell in
row-major order comes first, and so on. Components smaller than ``min_area_cells`` are not objects.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from ..som.container import SOM
from ..som.container import tau_threshold as tau_threshold  # re-exported: it lives beside quantise
from ..windows import nonzero_window

#: Actions whose objects are labelled: the ones a manipulation can change.
CHANGEABLE_ACTIONS = ("removal", "displacement", "overlap_removal")

#: Fragments of one class separated by at most this many empty cells are one object (a table top seen
#: with holes at p ~ 0.5 speckles into pieces 1-2 cells apart); docs/choices.md.
DEFAULT_GAP = 2


@dataclass
class SomObject:
    """One connected component of one channel.

    Attributes:
        class_index, class_name, action: the channel and its preset action.
        instance_id: 1-based raster-order id within the channel.
        bbox: ``(row0, col0, row1, col1)`` in map cells, ends exclusive.
        mask: ``(row1 - row0, col1 - col0)`` bool, the component's cells inside ``bbox``.
        overlaps: keys ``(class_index, instance_id)`` of the other channels' objects sharing or touching
            its cells (see :func:`_link_overlaps`).
    """

    class_index: int
    class_name: str
    action: str
    instance_id: int
    bbox: tuple[int, int, int, int]
    mask: np.ndarray
    overlaps: list[tuple[int, int]] = field(default_factory=list)

    @property
    def key(self) -> tuple[int, int]:
        """``(class_index, instance_id)``: unique on a floor."""
        return (self.class_index, self.instance_id)

    @property
    def area(self) -> int:
        """Number of cells."""
        return int(self.mask.sum())

    @property
    def slices(self) -> tuple[slice, slice]:
        """Map (rows, cols) slices of ``bbox``."""
        r0, c0, r1, c1 = self.bbox
        return slice(r0, r1), slice(c0, c1)

    def cells(self) -> tuple[np.ndarray, np.ndarray]:
        """Map (rows, cols) of the object's cells."""
        rr, cc = np.nonzero(self.mask)
        return rr + self.bbox[0], cc + self.bbox[1]

    def centre(self) -> tuple[float, float]:
        """Centroid (row, col) of the cells, in map cells."""
        rr, cc = np.nonzero(self.mask)
        return float(rr.mean() + self.bbox[0]), float(cc.mean() + self.bbox[1])


def content_bbox(data: np.ndarray) -> tuple[int, int, int, int] | None:
    """Bounding box ``(row0, col0, row1, col1)`` of the cells where any channel is non-zero, or None.

    Everything outside it is zero in every channel, so all manipulation work can run on this crop.
    """
    window = nonzero_window(data)
    return None if window is None else (window[0].start, window[1].start, window[0].stop, window[1].stop)


#: Rows of interleaved data transposed at a time by :func:`channel_masks` (a block stays in cache).
BLOCK_ROWS = 32


def channel_masks(data: np.ndarray, groups: Sequence[tuple[Sequence[int], int]]) -> list[np.ndarray]:
    """For each ``(channels, threshold)`` of ``groups``: the bool mask ``sum(data[..., channels]) >= threshold``.

    One pass over ``(h, w, K)`` uint8 data in blocks of rows, each transposed to channel planes in cache
    (``cv2.transpose``): reading a channel of interleaved data on its own touches every byte of the data,
    so thresholding many channels one by one reads the map that many times. Sums are exact (uint16/uint32).
    """
    h, w, k = data.shape
    out = [np.zeros((h, w), bool) for _ in groups]
    if not any(len(ch) for ch, _ in groups):
        return out   # no channel to read (a preset without wall classes): all-False masks, no pass over the data
    wide = [np.uint16 if len(ch) <= 257 else np.uint32 for ch, _ in groups]
    for r in range(0, h, BLOCK_ROWS):
        block = np.ascontiguousarray(data[r:r + BLOCK_ROWS]).reshape(-1, k)
        planes = (cv2.transpose(block) if k > 1 else block.T).reshape(k, -1, w)
        for (channels, thr), dest, dt in zip(groups, out, wide):
            channels = list(channels)
            if len(channels) == 1:
                np.greater_equal(planes[channels[0]], thr, out=dest[r:r + BLOCK_ROWS])
            elif channels:
                np.greater_equal(planes[channels].sum(axis=0, dtype=dt), thr, out=dest[r:r + BLOCK_ROWS])
    return out


def label_channel(mask: np.ndarray, min_area_cells: int, gap: int = 0, instances: np.ndarray | None = None,
                  channel: int | None = None,
                  num_classes: int | None = None) -> list[tuple[tuple[int, int, int, int], np.ndarray]]:
    """Components of a uint8 0/1 mask as ``(bbox, cropped bool mask)`` in raster order, small ones dropped.

    ``gap``: fragments separated by at most this many empty cells are one component (distance grouping:
    the labels of the mask dilated by ``ceil(gap / 2)`` cells, kept on the mask's own cells only).
    ``instances`` (same shape, 0 = unknown): the cells of one instance are one component wherever they
    lie, and never one with another instance's cells; cells of no instance are grouped as above. With
    ``channel`` and ``num_classes``, ``instances`` holds the codes of som/instances.py and only the codes
    of that class count (a monitor's id over the desk it stands on does not split the desk).
    One ``cv2.connectedComponentsWithAlgorithm`` pass, then work on the object cells only: the cells in
    row-major order, stably sorted by label, give each component's area, box and first cell at once.
    """
    grow = (int(gap) + 1) // 2
    grouped = cv2.dilate(mask, np.ones((2 * grow + 1, 2 * grow + 1), np.uint8)) if grow > 0 else mask
    n, labels = cv2.connectedComponentsWithAlgorithm(grouped, 8, cv2.CV_32S, cv2.CCL_SPAGHETTI)
    if n <= 1:
        return []
    xy = cv2.findNonZero(mask).reshape(-1, 2).astype(np.int64)   # row-major: a label's first cell comes first
    labs = labels[xy[:, 1], xy[:, 0]].astype(np.int64)
    if instances is not None:
        inst = instances[xy[:, 1], xy[:, 0]].astype(np.int64)
        if channel is not None:
            assert num_classes is not None, "channel needs num_classes"
            inst[inst % (num_classes + 1) != channel + 1] = 0
        inst = _fill_unknown(labs, inst, xy[:, 1], xy[:, 0])
        labs = np.where(inst > 0, inst + n, labs)
    uniq, labs = np.unique(labs, return_inverse=True)            # dense labels 0..k-1 of the mask's cells
    order = np.argsort(labs, kind="stable")
    starts = np.searchsorted(labs[order], np.arange(uniq.size))
    area = np.diff(np.append(starts, labs.size))
    rows, cols = xy[order, 1], xy[order, 0]
    cells = rows * mask.shape[1] + cols
    rmin, rmax = np.minimum.reduceat(rows, starts), np.maximum.reduceat(rows, starts)
    cmin, cmax = np.minimum.reduceat(cols, starts), np.maximum.reduceat(cols, starts)
    out = []
    for i in np.argsort(cells[starts], kind="stable"):
        if area[i] < max(1, min_area_cells):
            continue
        sl = slice(starts[i], starts[i] + area[i])
        r0, c0, r1, c1 = int(rmin[i]), int(cmin[i]), int(rmax[i]) + 1, int(cmax[i]) + 1
        m = np.zeros((r1 - r0, c1 - c0), dtype=bool)
        m[rows[sl] - r0, cols[sl] - c0] = True
        out.append(((r0, c0, r1, c1), m))
    return out


#: Cells of no instance take the instance found within this many cells (grey dilation), before the
#: most frequent one of their group.
FILL_STEPS = 6


def _fill_unknown(groups: np.ndarray, inst: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """Cells of no instance (0) take a nearby instance of the same mask, else their group's most frequent one."""
    from scipy import ndimage   # here, not at the top: build-som imports this module and need not load SciPy

    known = inst > 0
    if not known.any() or known.all():
        return inst
    m = FILL_STEPS
    r0, c0 = int(rows[~known].min()) - m, int(cols[~known].min()) - m
    h, w = int(rows[~known].max()) + m + 1 - r0, int(cols[~known].max()) + m + 1 - c0
    near = (rows >= r0) & (rows < r0 + h) & (cols >= c0) & (cols < c0 + w)
    img = np.zeros((h, w), np.int64)
    inside = np.zeros((h, w), bool)
    rr, cc = rows[near] - r0, cols[near] - c0
    img[rr, cc], inside[rr, cc] = inst[near], True
    for _ in range(m):
        hole = inside & (img == 0)
        if not hole.any():
            break
        img[hole] = ndimage.grey_dilation(img, size=(3, 3))[hole]
    inst = inst.copy()
    inst[near] = img[rr, cc]
    known = inst > 0
    if known.all():
        return inst
    pairs, counts = np.unique(np.stack([groups[known], inst[known]]), axis=1, return_counts=True)
    order = np.lexsort((-counts, pairs[0]))                      # by group, most cells first
    pairs = pairs[:, order]
    first = np.flatnonzero(np.diff(pairs[0], prepend=-1) != 0)
    best = np.zeros(int(groups.max()) + 1, np.int64)
    best[pairs[0, first]] = pairs[1, first]
    return np.where(known, inst, best[groups])


def _link_overlaps(objects: list[SomObject], touch: int = 1) -> None:
    """Fill ``overlaps`` for every pair of objects of different channels that share or touch cells.

    Two objects overlap when one's cells grown by ``touch`` cells (8-neighbourhood) meet the other's.
    The margin matters: a cell's channels sum to at most 1, so a cushion and the sofa under it are
    rarely both ``>= tau`` in one cell; the cushion's component lies in a hole or notch of the sofa's.
    """
    if len(objects) < 2:
        return
    boxes = np.array([o.bbox for o in objects], dtype=np.int64)
    grown = boxes + np.array([-touch, -touch, touch, touch])
    chans = np.array([o.class_index for o in objects])
    inter = ((grown[:, None, 0] < boxes[None, :, 2]) & (boxes[None, :, 0] < grown[:, None, 2])
             & (grown[:, None, 1] < boxes[None, :, 3]) & (boxes[None, :, 1] < grown[:, None, 3])
             & (chans[:, None] != chans[None, :]))
    kernel = np.ones((2 * touch + 1, 2 * touch + 1), np.uint8)
    for i, j in zip(*np.nonzero(np.triu(inter, 1))):
        a, b = objects[i], objects[j]
        ga = cv2.dilate(np.pad(a.mask.view(np.uint8), touch), kernel).astype(bool) if touch else a.mask
        ab = (a.bbox[0] - touch, a.bbox[1] - touch)
        r0, c0 = max(ab[0], b.bbox[0]), max(ab[1], b.bbox[1])
        r1, c1 = min(ab[0] + ga.shape[0], b.bbox[2]), min(ab[1] + ga.shape[1], b.bbox[3])
        if r1 <= r0 or c1 <= c0:
            continue
        ma = ga[r0 - ab[0]:r1 - ab[0], c0 - ab[1]:c1 - ab[1]]
        mb = b.mask[r0 - b.bbox[0]:r1 - b.bbox[0], c0 - b.bbox[1]:c1 - b.bbox[1]]
        if np.any(ma & mb):
            a.overlaps.append(b.key)
            b.overlaps.append(a.key)
    for o in objects:
        o.overlaps.sort()


def find_objects(som: SOM, tau: float = 0.5, min_area_cells: int = 16,
                 actions: tuple[str, ...] = CHANGEABLE_ACTIONS,
                 bbox: tuple[int, int, int, int] | None = None, touch: int = 1,
                 gap: int = DEFAULT_GAP, instances: bool = True,
                 masks: Mapping[int, np.ndarray] | None = None) -> list[SomObject]:
    """All objects of the channels whose action is in ``actions``, ordered by (channel, id).

    ``gap``: fragments of one channel at most this many cells apart are one object (:func:`label_channel`).
    ``instances``: split and join objects by the SOM's instance layer where it has one.

    ``bbox`` restricts the labelling to a crop known to hold every non-zero cell (see :func:`content_bbox`);
    bounding boxes in the result are always in full-map cells. ``touch``: see :func:`_link_overlaps`.
    ``masks``: channel -> bool ``p_c >= tau`` on that crop (:func:`channel_masks`), if the caller has them.
    """
    thr = tau_threshold(tau)
    if bbox is None:
        bbox = content_bbox(som.data)
        if bbox is None:
            return []
    r0, c0, r1, c1 = bbox
    crop = som.data[r0:r1, c0:c1]
    layer = som.instances[r0:r1, c0:c1] if instances and som.instances is not None else None
    objects: list[SomObject] = []
    for c in som.preset.channels_with_action(*actions):
        mask = (crop[..., c] >= thr if masks is None else masks[c]).view(np.uint8)
        if not mask.any():
            continue
        spec = som.preset.classes[c]
        for k, ((br0, bc0, br1, bc1), m) in enumerate(label_channel(mask, min_area_cells, gap, layer, c, som.num_classes), start=1):
            objects.append(SomObject(c, spec.name, spec.action, k, (br0 + r0, bc0 + c0, br1 + r0, bc1 + c0), m))
    _link_overlaps(objects, touch)
    return objects
