"""PNG renders of SOMs (class colours, legend, scale bar, explorable area shaded) and of variants (their diff
over the original: red where an object was removed or moved away, green where a moved object now stands,
dark grey for unchanged obstacles)."""
from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from ..atomic import atomic_path
from ..errors import SomgenError
from ..som.container import SOM, binarise
from ..som.io import read_som
from ..windows import nonzero_window

UNEXPLORED = np.array([255, 255, 255], dtype=np.uint8)
EXPLORABLE = np.array([232, 232, 232], dtype=np.uint8)
NAVIGABLE = np.array([214, 226, 240], dtype=np.uint8)
OBSTACLE_GREY = np.array([80, 80, 80], dtype=np.uint8)
CHANGED_RED = np.array([220, 30, 30], dtype=np.uint8)      # diff +1: removed (or moved away) in the variant
ADDED_GREEN = np.array([30, 170, 60], dtype=np.uint8)      # diff -1: a moved object's new place
_WHITE_LIKE = 245


def crop_box(mask: np.ndarray, margin: int = 10) -> tuple[slice, slice]:
    """Row/column slices of the bounding box of ``mask`` plus ``margin`` cells (the whole map if empty)."""
    return nonzero_window(mask, margin) or (slice(None), slice(None))


def dominant_class(som: SOM) -> np.ndarray:
    """``(H, W)`` index of the most probable class of each cell, -1 where the cell is not an obstacle."""
    probs = som.data[..., : som.num_classes]
    cls = probs.argmax(axis=-1).astype(np.int32)
    cls[~som.obstacles()] = -1
    return cls


def display_colors(som: SOM) -> np.ndarray:
    """``(C, 3)`` class colours as drawn: near-white ones (e.g. mpcat40 'void') turn grey to stay visible."""
    colors = som.preset.colors.copy()
    colors[colors.min(axis=1) >= _WHITE_LIKE] = (200, 200, 200)
    return colors


def class_image(som: SOM, show_navigable: bool = False) -> np.ndarray:
    """``(H, W, 3)`` uint8: obstacle cells in their class colour, explorable free space light grey."""
    colors = display_colors(som)
    img = np.broadcast_to(UNEXPLORED, som.shape + (3,)).copy()
    img[som.explorable] = EXPLORABLE
    if show_navigable:
        img[som.navigable] = NAVIGABLE
    cls = dominant_class(som)
    occ = cls >= 0
    img[occ] = colors[cls[occ]]
    return img


def diff_image(variant: SOM, original: SOM) -> np.ndarray:
    """``(H, W, 3)`` uint8: removed cells (diff +1) red, added ones (diff -1) green, unchanged obstacles dark grey."""
    diff = variant.variant.diff if variant.variant is not None else (
        binarise(original.occupancy()).astype(np.int8) - binarise(variant.occupancy()).astype(np.int8))
    img = np.broadcast_to(UNEXPLORED, variant.shape + (3,)).copy()
    img[original.explorable] = EXPLORABLE
    img[original.obstacles() & variant.obstacles()] = OBSTACLE_GREY
    img[diff == 1] = CHANGED_RED
    img[diff == -1] = ADDED_GREEN
    return img


def _font(size: int) -> ImageFont.FreeTypeFont | ImageFont.ImageFont:
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1
        return ImageFont.load_default()


def upscale_factor(shape: tuple[int, ...], min_side: int = 400, max_side: int = 2400) -> int:
    """Whole pixels per cell so that a render is at least ``min_side`` and at most ``max_side`` pixels."""
    h, w = shape[:2]
    return max(1, min(min_side // max(min(h, w), 1), max_side // max(h, w, 1)))


def _upscale(img: np.ndarray, min_side: int = 400, max_side: int = 2400) -> Image.Image:
    h, w = img.shape[:2]
    scale = upscale_factor(img.shape, min_side, max_side)
    pil = Image.fromarray(img)
    return pil.resize((w * scale, h * scale), Image.Resampling.NEAREST) if scale > 1 else pil


def scale_bar_metres(pixels_per_m: float, target_px: int = 120) -> float:
    """A round length (1, 2, 5 x 10^k m) drawn about ``target_px`` pixels long."""
    raw = target_px / pixels_per_m
    base = 10 ** np.floor(np.log10(raw))
    return float(max(m * base for m in (1, 2, 5) if m * base <= raw) if raw >= base else base)


def draw_scale_bar(draw: ImageDraw.ImageDraw, x: int, y: int, pixels_per_m: float) -> int:
    """A black bar with its length in metres at (x, y); returns its height in pixels."""
    metres = scale_bar_metres(pixels_per_m)
    length = int(round(metres * pixels_per_m))
    draw.rectangle([x, y + 4, x + length, y + 9], fill=(0, 0, 0))
    draw.text((x + length + 6, y), f"{metres:g} m", fill=(0, 0, 0), font=_font(14))
    return 16


def with_legend(panels: list[tuple[str, Image.Image]], entries: Sequence[tuple[str, tuple[int, ...]]],
                pixels_per_m: float | None = None, title: str | None = None) -> Image.Image:
    """Panels side by side with their titles, a legend of colour swatches, a scale bar and a title line."""
    font = _font(14)
    pad, sw, line = 8, 14, 18
    legend_w = 10 + max([sw + 8 + int(font.getlength(t)) for t, _ in entries] or [0]) + pad if entries else 0
    head = 22 if title else 0
    title_h = 22 + head
    bar_h = 24 if pixels_per_m else 0
    width = sum(p.width for _, p in panels) + pad * (len(panels) + 1) + legend_w
    if title:
        width = max(width, int(font.getlength(title)) + 2 * pad)
    height = max(max(p.height for _, p in panels) + title_h + 2 * pad + bar_h, len(entries) * line + 2 * pad + title_h)
    canvas = Image.new("RGB", (width, height), (255, 255, 255))
    draw = ImageDraw.Draw(canvas)
    if title:
        draw.text((pad, pad), title, fill=(0, 0, 0), font=font)
    x = pad
    if pixels_per_m:
        draw_scale_bar(draw, pad, pad + title_h + max(p.height for _, p in panels) + 6, pixels_per_m)
    for name, panel in panels:
        draw.text((x, pad + head), name, fill=(0, 0, 0), font=font)
        canvas.paste(panel, (x, pad + title_h))
        draw.rectangle([x - 1, pad + title_h - 1, x + panel.width, pad + title_h + panel.height], outline=(160, 160, 160))
        x += panel.width + pad
    y = pad + title_h
    for text, color in entries:
        draw.rectangle([x, y, x + sw, y + sw], fill=tuple(int(c) for c in color), outline=(60, 60, 60))
        draw.text((x + sw + 8, y), text, fill=(0, 0, 0), font=font)
        y += line
    return canvas


def _legend_entries(som: SOM) -> list[tuple[str, tuple[int, ...]]]:
    cls = dominant_class(som)
    present = np.unique(cls[cls >= 0])
    colors = display_colors(som)
    entries = [(som.preset.names[i], tuple(int(v) for v in colors[i])) for i in present]
    return entries + [("explorable (free)", tuple(EXPLORABLE)), ("unexplored", (255, 255, 255))]


def _original_of(variant: SOM, path: Path) -> SOM:
    assert variant.variant is not None  # (a variant's SOM)
    orig_path = (path.parent / variant.variant.original).resolve()
    if not orig_path.is_file():
        raise SomgenError(path, f"its original SOM {variant.variant.original} was not found", "keep variants beside (or mirroring) their som.h5")
    return read_som(orig_path)


def render_som(file: str | os.PathLike | SOM, out: str | os.PathLike, crop: bool = True, legend: bool = True,
               show_navigable: bool = False, original: SOM | None = None) -> Path:
    """Render a SOM (class colours) or a variant (class colours + its diff over the original) to a PNG.

    ``file`` is a path or an in-memory SOM; for an in-memory variant pass ``original``.
    """
    som = file if isinstance(file, SOM) else read_som(file)
    panels_src = [("semantic map", class_image(som, show_navigable))]
    if som.variant is not None:
        if original is None:
            if isinstance(file, SOM):
                raise SomgenError(None, "rendering an in-memory variant needs its original", "pass original=")
            original = _original_of(som, Path(file))
        panels_src = [("outdated map (variant %d)" % som.variant.variant_index, class_image(som, show_navigable)),
                      ("changes over the real layout", diff_image(som, original))]
    rs, cs = crop_box(som.explorable) if crop else (slice(None), slice(None))
    panels = [(title, _upscale(img[rs, cs])) for title, img in panels_src]
    entries = _legend_entries(som) if legend else []
    if som.variant is not None and legend:
        entries += [("removed / moved away", tuple(CHANGED_RED)), ("moved here", tuple(ADDED_GREEN)),
                    ("unchanged obstacle", tuple(OBSTACLE_GREY))]
    ppm = upscale_factor(panels_src[0][1][rs, cs].shape) / som.grid.resolution
    image = with_legend(panels, entries, ppm)
    out = Path(out)
    with atomic_path(out, suffix=".png") as tmp:
        image.save(tmp, format="PNG")
    return out
