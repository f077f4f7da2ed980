"""Fast, streaming writing of habitat episode files: JSON text per floor, gzip members per scene.

Episodes are formatted from numpy arrays with one ``%`` template per floor (strings escaped once by
``json.dumps``). A scene's text is compressed on its own into a gzip *member* (``mtime=0``, so bytes
depend on content alone); habitat and :mod:`gzip` read concatenated members as one stream. So a split
is written scene by scene in bounded memory, with the work done wherever the scene was sampled.

Layouts (FORMATS.md "Habitat episodes"):
- single file: ``<split>.json.gz`` = ``{"episodes":[`` + scene members (the writer puts a ``,`` member
  between two) + ``]}``;
- content: ``<split>.json.gz`` = ``{"episodes": []}`` and one ``content/<scene>.json.gz`` per scene.
Both are written to temporaries and moved into place when complete.
"""
from __future__ import annotations

import contextlib
import gzip
import json
import os
import shutil
import tempfile
import zlib
from types import TracebackType
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..atomic import atomic_path, write_bytes_atomic
from ..errors import SomgenError
from .record import SOM_PATH, VARIANT_PATH

HEAD = '{"episodes":['
TAIL = "]}"
#: What goes between two scenes' members in the single file (the writer adds it before all but the first).
SEPARATOR = ","
#: Top-level key of the split file's fingerprint (habitat readers ignore other keys than ``episodes``).
FINGERPRINT_KEY = "fingerprint"
#: gzip level: 1 keeps writing train (about 1.6 GB of JSON) well inside the time budget.
COMPRESSLEVEL = 1


@dataclass(frozen=True)
class FloorEpisodes:
    """The sampled episodes of one floor, ready to format."""

    scene: str          # folder name under --soms (also the content file name)
    scene_id: str       # habitat scene_id (the SOM's attribute)
    floor: int
    som_path: str       # relative to the data root
    variant_paths: list[str]
    positions: np.ndarray   # (n, 3)
    headings: np.ndarray    # (n,)
    time_budget: int
    scene_dataset_config: str | None = None   # HM3D's config; None: habitat's "default" (key not written)
    pointnav_goal: bool = False               # write one goal at the start (stock PointNav measures need goals[0])
    som_sha256: str = ""    # content hashes (somgen.hashing.file_digest); empty: not recorded
    variant_sha256s: tuple[str, ...] = ()


def _lit(value: str) -> str:
    """A JSON string literal, safe inside a ``%`` template."""
    return json.dumps(value).replace("%", "%%")


def format_floor(ep: FloorEpisodes, rotations: np.ndarray) -> str:
    """The floor's episodes as comma-separated compact JSON objects, exactly the NavigationEpisode keys
    at the top level. Positions keep 4 decimals (0.1 mm), headings 6 and quaternion components 7.

    One ``%`` template repeated n times is filled from a flat, interleaved list of values in a single
    call: about three times faster than formatting episode by episode. With ``pointnav_goal`` the one
    goal is the start itself (radius null), so PointGoalSensor, DistanceToGoal, Success and SPL have a
    ``goals[0]`` to read; Spot the Difference ignores goals.
    """
    n = len(ep.headings)
    if n == 0:
        return ""
    config = "" if not ep.scene_dataset_config else ',"scene_dataset_config":' + _lit(ep.scene_dataset_config)
    goals = '[{"position":[%.4f,%.4f,%.4f],"radius":null}]' if ep.pointnav_goal else "[]"
    template = ('{"episode_id":' + _lit(f"{ep.scene}_{ep.floor}_")[:-1] + '%d","scene_id":' + _lit(ep.scene_id) +
                config + ',"start_position":[%.4f,%.4f,%.4f],"start_rotation":[0.0,%.7f,0.0,%.7f],"goals":' + goals +
                ',"info":{"floor":' + str(int(ep.floor)) + ',"variant":%d,' + _lit(SOM_PATH) + ':' + _lit(ep.som_path) +
                (',"som_sha256":' + _lit(ep.som_sha256) if ep.som_sha256 else '') +
                ',' + _lit(VARIANT_PATH) + ':%s,"time_budget":' + str(int(ep.time_budget)) +
                ',"scene":' + _lit(ep.scene) + ',"heading":%.6f}},')
    nv = len(ep.variant_paths)
    repeat = n // nv + 1
    xyz = ep.positions.T.tolist()
    columns: list = [range(n), *xyz, rotations[:, 1].tolist(), rotations[:, 3].tolist()]
    if ep.pointnav_goal:
        columns += xyz
    hashes = ep.variant_sha256s or ("",) * nv
    variant_texts = [json.dumps(p) + (',"manipulated_map_sha256":' + json.dumps(h) if h else "")
                     for p, h in zip(ep.variant_paths, hashes)]
    columns += [(list(range(nv)) * repeat)[:n], (variant_texts * repeat)[:n], ep.headings.tolist()]
    stride = len(columns)
    values: list = [None] * (stride * n)
    for k, column in enumerate(columns):
        values[k::stride] = column
    return ((template * n) % tuple(values))[:-1]


def compress(text: str, level: int = COMPRESSLEVEL) -> bytes:
    """A deterministic gzip member of ``text``."""
    return gzip.compress(text.encode("utf-8"), compresslevel=level, mtime=0)


_SEPARATOR_MEMBER = compress(SEPARATOR)


def _content_files_only(folder: Path) -> bool:
    return all(p.is_file() and p.name.endswith(".json.gz") for p in folder.iterdir())


def check_layout(out: Path, content: bool) -> None:
    """Refuse outputs whose ``content/`` folder holds something we must not replace or would mix in."""
    folder = out.parent / "content"
    if not folder.exists():
        return
    if not content:
        raise SomgenError(folder, "a content/ folder beside the output would be read as part of this split",
                          "remove it or choose another `out`", ("out",))
    if not folder.is_dir() or not _content_files_only(folder):
        raise SomgenError(folder, "holds files other than <scene>.json.gz episode files",
                          "remove it or choose another `out`", ("out",))


class SplitWriter:
    """Writes a split scene by scene: ``add(scene, member)`` with members from :func:`scene_member`."""

    def __init__(self, out: Path, content: bool, fingerprint: dict | None = None) -> None:
        self.out, self.content = Path(out), content
        self._head = HEAD if fingerprint is None else head_with(fingerprint)
        self._written_head: bytes | None = None
        self._members = 0
        self._stack = contextlib.ExitStack()
        if content:
            self.out.parent.mkdir(parents=True, exist_ok=True)
            self._tmpdir = Path(tempfile.mkdtemp(prefix=".content.", dir=self.out.parent))
            self._stack.callback(shutil.rmtree, self._tmpdir, True)
        else:
            self._tmp = self._stack.enter_context(atomic_path(self.out, suffix=".json.gz.tmp"))
            self._file = self._stack.enter_context(open(self._tmp, "wb"))
            self._written_head = compress(self._head)
            self._file.write(self._written_head)

    def add(self, scene: str, member: bytes) -> None:
        """Add one scene's gzip member (see :func:`scene_member`); in the single file, after a separator
        member unless it is the first, so a member is the same whichever scene opens the list."""
        if self.content:
            (self._tmpdir / f"{scene}.json.gz").write_bytes(member)
        else:
            if self._members:
                self._file.write(_SEPARATOR_MEMBER)
            self._file.write(member)
        self._members += 1

    def restamp(self, fingerprint: dict) -> None:
        """Record ``fingerprint`` instead of the one given at the start (a split that left floors out)."""
        self._head = head_with(fingerprint)

    def __enter__(self) -> "SplitWriter":
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        if exc_type is not None:
            self._stack.__exit__(exc_type, exc, tb)
            return
        if self.content:
            self._commit_content()
        else:
            self._file.write(compress(TAIL))
            self._file.close()
            head = compress(self._head)
            if self._written_head is not None and head != self._written_head:
                self._replace_head(head, len(self._written_head))
        self._stack.close()

    def _replace_head(self, head: bytes, old_length: int) -> None:
        """Swap the temporary file's first gzip member (the fingerprint) for ``head``, streaming the rest."""
        fresh = self._tmp.with_name(self._tmp.name + ".head")
        with open(self._tmp, "rb") as src, open(fresh, "wb") as dst:
            dst.write(head)
            src.seek(old_length)
            shutil.copyfileobj(src, dst, 1 << 20)
        os.replace(fresh, self._tmp)

    def _commit_content(self) -> None:
        folder = self.out.parent / "content"
        with contextlib.suppress(FileNotFoundError):
            self.out.unlink()
        old = None
        if folder.exists():
            old = Path(tempfile.mkdtemp(prefix=".content.old.", dir=self.out.parent))
            os.replace(folder, old / "content")
        os.replace(self._tmpdir, folder)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        write_bytes_atomic(self.out, compress(self._head + TAIL))


def head_with(fingerprint: dict) -> str:
    """The split file's first gzip member with the fingerprint ahead of the episode list."""
    return '{"' + FINGERPRINT_KEY + '":' + json.dumps(fingerprint, sort_keys=True, separators=(",", ":")) + ',"episodes":['


def read_fingerprint(out: Path) -> tuple[bool, dict | None]:
    """Whether ``out`` is a split file, and the fingerprint in its first gzip member (None if none).

    Only the first member is decompressed, so this costs the same for a split of any size.
    """
    try:
        with open(out, "rb") as f:
            d = zlib.decompressobj(wbits=31)
            text = b""
            while not d.eof and len(text) < (1 << 24):
                chunk = f.read(1 << 16)
                if not chunk:
                    break
                text += d.decompress(chunk)
    except (OSError, zlib.error):
        return False, None
    head = text.decode("utf-8", "replace")
    prefix = '{"' + FINGERPRINT_KEY + '":'
    if not head.startswith(prefix):
        return head.startswith("{"), None
    try:
        record, _ = json.JSONDecoder().raw_decode(head, len(prefix))
    except ValueError:
        return False, None
    return True, record if isinstance(record, dict) else None


def scene_member(floors_text: list[str], content: bool) -> bytes:
    """A scene's gzip member: a whole ``{"episodes": [...]}`` file for the content layout, else a slice
    of the single file's list (:class:`SplitWriter` puts the separator between two)."""
    body = SEPARATOR.join(t for t in floors_text if t)
    return compress(HEAD + body + TAIL if content else body)
