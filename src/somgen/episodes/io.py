"""Reading episode files (habitat's gzip JSON, with or without ``content/<scene>.json.gz``) and
resolving the paths their ``info`` carries.

``info.som_path`` and ``info.manipulated_map_path`` are relative to a *data root*: the folder given to
``somgen episodes --soms``. Tools that read episodes take ``--data-root``; when it is omitted the root is
found by looking in each folder above the episode file and in its direct subfolders (so ``work/episodes/``
beside ``work/soms/`` works), then the same from the current directory, until the first episode's ``som_path``
exists.
"""
from __future__ import annotations

import json
import os
import zlib
from pathlib import Path
from typing import Iterator

from ..errors import SomgenError
from .record import SOM_PATH, VARIANT_PATH
from ..untrusted import read_gzip, regular_file


def _load_json_gz(path: Path) -> dict:
    try:
        data = json.loads(read_gzip(path, what="episode file").decode("utf-8"), parse_constant=_no_constant)
    except (OSError, EOFError, ValueError, UnicodeDecodeError, zlib.error) as exc:
        raise SomgenError(path, f"not a gzip JSON episode file ({exc.__class__.__name__}: {str(exc)[:80]})",
                          "give a .json.gz written by 'somgen episodes'") from None
    if not isinstance(data, dict) or not isinstance(data.get("episodes"), list):
        raise SomgenError(path, "has no 'episodes' list", "give a .json.gz written by 'somgen episodes'")
    bad = next((i for i, ep in enumerate(data["episodes"])
                if not isinstance(ep, dict) or not isinstance(ep.get("info") or {}, dict)), None)
    if bad is not None:
        raise SomgenError(path, f"episode {bad} is not a mapping with an 'info' mapping",
                          "give a .json.gz written by 'somgen episodes'")
    bad = next((i for i, ep in enumerate(data["episodes"]) if not _paths_ok(ep.get("info") or {})), None)
    if bad is not None:
        raise SomgenError(path, f"episode {bad}: info.{SOM_PATH}/{VARIANT_PATH} is not a relative path",
                          "give a .json.gz written by 'somgen episodes'")
    return data


def _no_constant(name: str):
    raise ValueError(f"{name} is not a JSON number")


def relative_path_ok(value: object) -> bool:
    """A path joined to the data root: a non-empty string, relative, without ``..`` or NUL."""
    return (isinstance(value, str) and bool(value) and not os.path.isabs(value) and ".." not in Path(value).parts
            and "\x00" not in value)


def _paths_ok(info: dict) -> bool:
    """``info`` paths (if present) pass :func:`relative_path_ok`."""
    return all(info.get(k) is None or relative_path_ok(info[k]) for k in (SOM_PATH, VARIANT_PATH))


def iter_episodes(path: str | os.PathLike) -> Iterator[dict]:
    """Episodes of a split file; if a ``content/`` folder sits beside it, those per-scene files follow."""
    path = regular_file(path, "episode file", "run 'somgen episodes' first")
    yield from _load_json_gz(path)["episodes"]
    content = path.parent / "content"
    if content.is_dir():
        for scene_file in sorted(content.glob("*.json.gz")):
            yield from _load_json_gz(scene_file)["episodes"]


def read_episodes(path: str | os.PathLike) -> list[dict]:
    """All episodes of a split file as a list (see :func:`iter_episodes`)."""
    return list(iter_episodes(path))


def resolve_data_root(episodes_file: str | os.PathLike, episodes: list[dict],
                      data_root: str | os.PathLike | None = None) -> Path:
    """The folder that ``info.som_path`` is relative to (checked on the first episode)."""
    if not episodes:
        raise SomgenError(episodes_file, "contains no episodes", "write episodes with 'somgen episodes'")
    rel = (episodes[0].get("info") or {}).get(SOM_PATH)
    if not rel:
        raise SomgenError(episodes_file, f"episode has no info.{SOM_PATH}", "write episodes with 'somgen episodes'")
    if data_root is not None:
        root = Path(data_root)
        if not (root / rel).is_file():
            raise SomgenError(root / rel, "SOM of the first episode not found under `data_root`",
                              "pass the folder the episodes' SOMs came from", ("data_root",))
        return root
    for root in _candidate_roots(Path(episodes_file)):
        if (root / rel).is_file():
            return root
    raise SomgenError(episodes_file, f"cannot find {rel} above or beside the episode file",
                      "pass `data_root` (the folder the episodes' SOMs came from)", ("data_root",))


def _candidate_roots(episodes_file: Path) -> Iterator[Path]:
    """Where a data root may be without ``--data-root``: each folder above the episode file, then its direct
    subfolders in name order (``work/episodes/x.json.gz`` beside ``work/soms/``), then the same for the
    current directory."""
    for start in (episodes_file.resolve().parent, Path.cwd()):
        for folder in (start, *start.parents):
            yield folder
            try:
                yield from sorted(p for p in folder.iterdir() if p.is_dir())
            except OSError:
                continue
