"""PNG of an agent's episode: its path drawn over the floor's map (PIL).

The background is the SOM's map (obstacles dark grey, explorable space light grey, outside white); if
a prediction is given, the cells the agent saw are tinted blue. The true path is red, the agent's own
estimate (noisy localisation) blue, the start a green disc and the end a black one. Image rows follow
map rows (+Z down), columns map columns (+X right), like the other renders. :func:`render_trajectory`
adds a title naming the episode and the map drawn on (the real floor or an outdated variant), a legend
and a scale bar.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Mapping

import numpy as np
from PIL import Image, ImageDraw

from ..atomic import atomic_path
from ..episodes.record import SOM_PATH
from ..errors import SomgenError
from ..evaluation.metrics import binary
from ..evaluation.predictions import read_prediction
from ..som.container import SOM
from ..som.io import read_som
from ..untrusted import NpzReader
from .som import EXPLORABLE, OBSTACLE_GREY, UNEXPLORED, crop_box, with_legend

SEEN_TINT = np.array([170, 205, 245], dtype=np.uint8)
TRUE_PATH = (220, 30, 30)
ESTIMATED_PATH = (40, 90, 220)
START = (30, 160, 60)
END = (0, 0, 0)


def _load_npz(src, what: str, keys: tuple[str, ...], optional: tuple[str, ...] = ()) -> Mapping[str, np.ndarray]:
    if isinstance(src, Mapping):
        data = src
    else:
        with NpzReader(src, f"{what} file", "re-run 'somgen agent'") as z:  # only the keys used, each size-checked
            data = {k: z[k] for k in (*keys, *optional) if k in z}
    missing = [k for k in keys if k not in data]
    if missing:
        raise SomgenError(None if isinstance(src, Mapping) else src, f"{what} lacks {', '.join(missing)}",
                          "give a file written by 'somgen agent'")
    return data


def _seen(prediction, shape: tuple[int, int]) -> np.ndarray:
    """The ``seen`` mask of a prediction: its arrays (``seen`` as bool or probabilities), or a file in any form
    ``somgen evaluate`` reads (:func:`somgen.evaluation.predictions.read_prediction`, bit-packed included)."""
    if not isinstance(prediction, Mapping):
        return read_prediction(prediction, shape, Path(prediction).stem).seen
    seen = binary(_load_npz(prediction, "prediction", ("seen",))["seen"])
    if seen.shape != shape:
        raise SomgenError(None, f"prediction is {seen.shape}, the SOM grid is {shape}", "give the episode's own SOM")
    return seen


def trajectory_image(som: SOM, trajectory, prediction=None, scale: int = 2, crop: bool = True,
                     show_estimate: bool = True) -> Image.Image:
    """The render as a PIL image (see the module docstring)."""
    traj = _load_npz(trajectory, "trajectory", ("true_pose",), ("estimated_pose",))
    true_pose = np.asarray(traj["true_pose"])
    if (true_pose.ndim != 2 or true_pose.shape[1] != 3 or len(true_pose) == 0 or true_pose.dtype.kind not in "fiu"
            or not np.isfinite(true_pose).all()):
        raise SomgenError(None if isinstance(trajectory, Mapping) else trajectory,
                          f"true_pose is {true_pose.dtype} {true_pose.shape}, expected (T + 1, 3) numbers",
                          "give a file written by 'somgen agent'")
    img = np.broadcast_to(UNEXPLORED, som.shape + (3,)).copy()
    img[som.explorable] = EXPLORABLE
    if prediction is not None:
        img[_seen(prediction, som.shape)] = SEEN_TINT
    img[som.obstacles()] = OBSTACLE_GREY
    rows, cols = (crop_box(som.explorable) if crop else (slice(None), slice(None)))
    r0, c0 = rows.start or 0, cols.start or 0
    pil = Image.fromarray(img[rows, cols])
    if scale != 1:
        pil = pil.resize((pil.width * scale, pil.height * scale), Image.Resampling.NEAREST)
    draw = ImageDraw.Draw(pil)

    def pixels(poses: np.ndarray) -> list[tuple[float, float]]:
        r, c = som.grid.world_to_continuous(poses[:, 0], poses[:, 1])
        return list(zip(((c - c0) * scale).tolist(), ((r - r0) * scale).tolist()))

    true_pts = pixels(true_pose.astype(np.float64))
    width = max(scale, 1)
    if show_estimate and "estimated_pose" in traj:
        est = np.asarray(traj["estimated_pose"], dtype=np.float64)
        if est.shape != true_pose.shape or not np.isfinite(est).all():
            raise SomgenError(None if isinstance(trajectory, Mapping) else trajectory,
                              f"estimated_pose is {est.shape}, true_pose {true_pose.shape}", "give a file written by 'somgen agent'")
        if not np.allclose(est, true_pose):
            draw.line(pixels(est), fill=ESTIMATED_PATH, width=width)
    if len(true_pts) > 1:
        draw.line(true_pts, fill=TRUE_PATH, width=width)
    rad = 2 * width
    for (x, y), colour in ((true_pts[0], START), (true_pts[-1], END)):
        draw.ellipse((x - rad, y - rad, x + rad, y + rad), fill=colour)
    return pil


LEGEND = [("true path", TRUE_PATH), ("estimated path", ESTIMATED_PATH), ("start", START), ("end", END),
          ("seen by the agent", tuple(int(v) for v in SEEN_TINT)), ("obstacle", tuple(int(v) for v in OBSTACLE_GREY)),
          ("explorable (free)", tuple(int(v) for v in EXPLORABLE))]


def map_name(som: SOM, path=None) -> str:
    """What a render is drawn on: the SOM's file (or scene and floor), and whether it is an outdated variant."""
    where = ("/".join(Path(path).parts[-3:]) if path is not None
             else f"{som.meta.get('scene_id', 'SOM')} floor {som.meta.get('floor_index', 0)}")
    if som.variant is not None:
        return f"{where} (outdated map: variant {som.variant.variant_index})"
    return f"{where} (real floor)"


def _som_of_trajectory(trajectory, episodes, data_root) -> tuple[SOM, Path]:
    """The ground-truth SOM named by a trajectory's ``meta.som_path``, under ``data_root`` (or the root
    that :func:`somgen.episodes.io.resolve_data_root` finds for ``episodes``)."""
    import json

    from ..episodes.io import read_episodes, relative_path_ok, resolve_data_root

    traj = _load_npz(trajectory, "trajectory", ("meta",))
    where = None if isinstance(trajectory, Mapping) else trajectory
    try:
        rel = json.loads(str(traj["meta"]))[SOM_PATH]
        if not relative_path_ok(rel):
            raise ValueError(rel)
    except (ValueError, KeyError, TypeError):
        raise SomgenError(where, "its meta does not name the episode's som_path",
                          "pass the SOM, or give a trajectory written by 'somgen agent'") from None
    if data_root is None:
        if episodes is None:
            raise SomgenError(where, "no SOM given for the trajectory", "pass the SOM, or the episode file / data root")
        data_root = resolve_data_root(episodes, read_episodes(episodes))
    return read_som(Path(data_root) / rel), Path(data_root) / rel


def render_trajectory(som_or_path, trajectory, out_png: str | os.PathLike, prediction="auto", scale: int = 2,
                      crop: bool = True, show_estimate: bool = True, episodes=None, data_root=None,
                      legend: bool = True) -> Path:
    """Draw ``trajectory`` (a ``trajectories/<id>.npz`` path or its arrays) over the SOM and write ``out_png``.

    Args:
        som_or_path: the episode's ground-truth SOM (or its path); None: the SOM the trajectory's ``meta``
            names, under ``data_root`` or the data root of the ``episodes`` file.
        prediction: ``<id>.npz`` (path or arrays) whose ``seen`` cells are tinted; ``"auto"``: the
            prediction beside a ``PRED/trajectories/<id>.npz`` path if it exists; None: no tint.
        scale: pixels per map cell.
        crop: draw only the explorable area's box.
        show_estimate: also draw the agent's own pose estimate when it differs from the truth.
        legend: add the title (episode, map drawn on), the legend and a scale bar around the map.
    """
    path = None
    if isinstance(som_or_path, SOM):
        som = som_or_path
    elif som_or_path is None:
        som, path = _som_of_trajectory(trajectory, episodes, data_root)
    else:
        som, path = read_som(som_or_path), som_or_path
    if isinstance(prediction, str) and prediction == "auto":
        beside = None if isinstance(trajectory, Mapping) else Path(trajectory).parent.parent / Path(trajectory).name
        prediction = beside if beside is not None and beside.is_file() else None
    pil = trajectory_image(som, trajectory, prediction, scale, crop, show_estimate)
    if legend:
        name = "episode" if isinstance(trajectory, Mapping) else f"episode {Path(trajectory).stem}"
        pil = with_legend([("", pil)], LEGEND, scale / som.grid.resolution, f"{name} over {map_name(som, path)}")
    out = Path(out_png)
    with atomic_path(out, suffix=".png.tmp") as tmp:
        pil.save(tmp, format="PNG")
    return out
