"""Pictures of changes: an episode's prediction against the truth, and a contact sheet of a floor's variants.

- :func:`render_prediction`: for one episode, the cells that changed between the outdated map ``M0``
  and the real floor ``M*`` that the prediction got right (found, green) or wrong (missed, red), and
  the unchanged cells it predicted differently (false changes, orange), over the real layout, with the
  agent's seen cells tinted. The counts are the ones :mod:`somgen.evaluate` scores (explorable cells).
- :func:`contact_sheet`: every ``variant_XX.h5`` of a floor folder as a thumbnail of its diff over the
  real layout (removed red, moved-here green), titled with its changes.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from ..atomic import atomic_path
from ..episodes.record import Episode, read_records
from ..errors import SomgenError
from ..som.io import read_som
from .som import (
    ADDED_GREEN,
    CHANGED_RED,
    EXPLORABLE,
    OBSTACLE_GREY,
    UNEXPLORED,
    _font,
    crop_box,
    diff_image,
    upscale_factor,
    with_legend,
)

FOUND = (30, 170, 60)
MISSED = (220, 30, 30)
FALSE = (245, 150, 20)
SEEN = (205, 222, 245)


def _rgb(colour) -> tuple[int, int, int]:
    """An RGB colour (array or sequence) as a tuple of three ints."""
    r, g, b = (int(v) for v in colour)
    return r, g, b


def prediction_image(gt: np.ndarray, m0: np.ndarray, explorable: np.ndarray, pred: np.ndarray,
                     seen: np.ndarray | None = None) -> tuple[np.ndarray, dict]:
    """``(H, W, 3)`` uint8 picture and the counts ``{"found", "missed", "false"}`` (bool maps of one shape)."""
    changed = (gt != m0) & explorable
    found, missed = changed & (pred == gt), changed & (pred != gt)
    false = ~changed & explorable & (pred != gt)
    img = np.broadcast_to(UNEXPLORED, gt.shape + (3,)).copy()
    img[explorable] = EXPLORABLE
    if seen is not None:
        img[seen & explorable] = SEEN
    img[gt & m0] = OBSTACLE_GREY
    img[found], img[missed], img[false] = FOUND, MISSED, FALSE
    return img, {"found": int(found.sum()), "missed": int(missed.sum()), "false": int(false.sum())}


def _episode(episodes_file, episode_id: str) -> tuple[Episode, list[dict]]:
    """Episode ``episode_id`` of the file, validated as agent and evaluate validate it, and the file's episodes."""
    from ..episodes.io import read_episodes

    episodes = read_episodes(episodes_file)
    for record in read_records(episodes, episodes_file):
        if record.episode_id == str(episode_id):
            return record, episodes
    raise SomgenError(episodes_file, f"has no episode {episode_id!r}", "give an episode_id of that file")


def render_prediction(prediction, episode_id: str, episodes_file, out_png: str | os.PathLike,
                      data_root=None) -> tuple[Path, dict]:
    """Draw episode ``episode_id``'s prediction (a predictions folder or its ``<id>.npz``) against the truth."""
    from ..episodes.io import resolve_data_root
    from ..evaluation.predictions import prediction_path, read_prediction

    record, episodes = _episode(episodes_file, episode_id)
    root = resolve_data_root(episodes_file, episodes, data_root)
    real, outdated = (read_som(p) for p in record.maps(root))
    pred_file = Path(prediction)
    if pred_file.is_dir():
        pred_file = prediction_path(pred_file, str(episode_id))
    pred = read_prediction(pred_file, real.shape, str(episode_id))
    img, counts = prediction_image(real.obstacles(), outdated.obstacles(), real.explorable, pred.occupancy, pred.seen)
    rs, cs = crop_box(real.explorable)
    crop = img[rs, cs]
    scale = upscale_factor(crop.shape)
    panel = Image.fromarray(crop).resize((crop.shape[1] * scale, crop.shape[0] * scale), Image.Resampling.NEAREST)
    entries = [(f"found change ({counts['found']})", FOUND), (f"missed change ({counts['missed']})", MISSED),
               (f"false change ({counts['false']})", FALSE), ("seen by the agent", SEEN),
               ("unchanged obstacle", _rgb(OBSTACLE_GREY)),
               ("explorable (free)", _rgb(EXPLORABLE))]
    title = f"episode {episode_id}: {pred_file.parent.name}/{pred_file.name} on {record.variant_path}"
    image = with_legend([("", panel)], entries, scale / real.grid.resolution, title)
    out = Path(out_png)
    with atomic_path(out, suffix=".png.tmp") as tmp:
        image.save(tmp, format="PNG")
    return out, counts


def contact_sheet(floor_dir: str | os.PathLike, out_png: str | os.PathLike, columns: int = 5,
                  thumb: int = 300) -> Path:
    """A grid of the diff renders of every ``variant_*.h5`` in ``floor_dir`` (over its ``som.h5``)."""
    floor = Path(floor_dir)
    files = sorted(floor.glob("variant_*.h5"))
    if not files:
        raise SomgenError(floor, "holds no variant_*.h5 files", "run 'somgen manipulate' on its som.h5 first")
    variants = [read_som(f) for f in files]
    first = variants[0].variant
    assert first is not None
    original = read_som((floor / first.original).resolve())
    rs, cs = crop_box(original.explorable)
    h, w = original.explorable[rs, cs].shape
    scale = max(1, thumb // max(h, w))
    pad, head = 8, 20
    cells = []
    for v in variants:
        assert v.variant is not None
        counts = {a: sum(op["action"] == a for op in v.variant.ops) for a in ("removed", "moved", "removed_with")}
        label = f"variant {v.variant.variant_index}: {counts['removed']} removed, {counts['moved']} moved"
        if counts["removed_with"]:
            label += f", {counts['removed_with']} with"
        img = diff_image(v, original)[rs, cs]
        thumb_img = Image.fromarray(img).resize((img.shape[1] * scale, img.shape[0] * scale), Image.Resampling.NEAREST)
        cells.append((label, thumb_img))
    cw, chh = cells[0][1].width, cells[0][1].height
    rows = (len(cells) + columns - 1) // columns
    sheet = Image.new("RGB", (columns * (cw + pad) + pad, rows * (chh + head + pad) + pad), (255, 255, 255))
    draw = ImageDraw.Draw(sheet)
    for i, (label, im) in enumerate(cells):
        x, y = pad + (i % columns) * (cw + pad), pad + (i // columns) * (chh + head + pad)
        draw.text((x, y), label, fill=(0, 0, 0), font=_font(13))
        sheet.paste(im, (x, y + head))
    entries = [("removed / moved away", _rgb(CHANGED_RED)),
               ("moved here", _rgb(ADDED_GREEN)),
               ("unchanged obstacle", _rgb(OBSTACLE_GREY))]
    image = with_legend([("", sheet)], entries, scale / original.grid.resolution,
                        f"{floor.parent.name}/{floor.name}: {len(variants)} variants over the real layout")
    out = Path(out_png)
    with atomic_path(out, suffix=".png.tmp") as tmp:
        image.save(tmp, format="PNG")
    return out
