"""Where a project's data lives when the command line does not say: the data root and its folders.

The data root is, in order: ``--data-root``, the ``SOMGEN_DATA_ROOT`` environment variable, ``data_root`` in a
``somgen.toml`` in the working folder (``[somgen]`` table or top level), else ``./somgen-data``. Inside it the
stages read and write ``soms/``, ``episodes/``, ``predictions/`` and ``evaluation/``, so that the design's four
commands work as written in a project folder::

    somgen build-som scene.glb            # -> somgen-data/soms/<scene>/floor_<k>/som.h5
    somgen manipulate --variants 10       # every SOM under somgen-data/soms without variants
    somgen episodes --split test          # SOMs under somgen-data/soms -> somgen-data/episodes/test.json.gz
    somgen evaluate somgen-data/predictions/frontier   # episodes from its run.json -> .../evaluation/frontier
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10: the tomli backport (a dependency there), the same API
    import tomli as tomllib

from .errors import SomgenError

ENV_VAR = "SOMGEN_DATA_ROOT"
CONFIG_NAME = "somgen.toml"
DEFAULT_ROOT = "somgen-data"
SOMS, EPISODES, PREDICTIONS, EVALUATION = "soms", "episodes", "predictions", "evaluation"


def data_root(given: str | os.PathLike | None = None, cwd: str | os.PathLike | None = None) -> Path:
    """The data root (see the module docstring); relative paths are relative to ``cwd`` (default: the working folder)."""
    here = Path(cwd) if cwd is not None else Path.cwd()
    if given is not None:
        return here / given
    if os.environ.get(ENV_VAR):
        return here / os.environ[ENV_VAR]
    config = here / CONFIG_NAME
    if config.is_file():
        try:
            data = tomllib.loads(config.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
            raise SomgenError(config, f"cannot read it ({exc})", 'write e.g. [somgen]\ndata_root = "data"') from None
        table = data.get("somgen", data)
        root = table.get("data_root") if isinstance(table, dict) else None
        if root is not None:
            if not isinstance(root, str) or not root:
                raise SomgenError(config, "data_root must be a folder name", 'write data_root = "data"')
            return here / root
    return here / DEFAULT_ROOT


def soms_dir(root: Path) -> Path:
    """``<root>/soms``."""
    return root / SOMS


def episodes_file(root: Path, split: str) -> Path:
    """``<root>/episodes/<split>.json.gz``."""
    return root / EPISODES / f"{split}.json.gz"


def evaluation_dir(predictions: Path) -> Path:
    """Where ``evaluate PRED`` writes by default: ``<root>/evaluation/<run>`` for ``<root>/predictions/<run>``,
    else ``<PRED>/evaluation``."""
    predictions = Path(predictions)
    if predictions.parent.name == PREDICTIONS:
        return predictions.parent.parent / EVALUATION / predictions.name
    return predictions / EVALUATION


def soms_below(paths: list[str], root: Path) -> list[Path]:
    """The SOM files ``manipulate`` works on: each file given; every ``som.h5`` below each folder given; with
    nothing given, every ``som.h5`` under ``<root>/soms`` that has no variant yet."""
    from .layout import SOM_NAME

    if not paths:
        below = sorted(soms_dir(root).rglob(SOM_NAME)) if soms_dir(root).is_dir() else []
        return [p for p in below if not any(p.parent.glob("variant_*.h5"))]
    out: list[Path] = []
    for given in map(Path, paths):
        out += sorted(given.rglob(SOM_NAME)) if given.is_dir() else [given]
    return out


def episodes_of_run(predictions: str | os.PathLike) -> Path:
    """The episode file a predictions folder was made from (``run.json``'s ``episodes_file``)."""
    import json

    from .layout import run_settings_path

    run = run_settings_path(predictions)
    try:
        recorded = json.loads(run.read_text(encoding="utf-8")).get("episodes_file")
    except (OSError, ValueError, AttributeError):
        recorded = None
    if not isinstance(recorded, str) or not recorded:
        raise SomgenError(run, "does not name the episode file the predictions were made from",
                          "pass episodes=FILE (or run the agent again, which records it)", ("episodes",))
    return Path(recorded)
