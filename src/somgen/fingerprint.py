"""Fingerprints of stage outputs and the one resume rule.

Every output records what made it: the stage, its settings, the content hashes of its inputs (scene
files, upstream SOMs, variants), and the somgen output-format version. A re-run computes the
fingerprint it would record and:

- skips the output when the recorded one is equal (the work is done);
- rebuilds it when there is none (no output, or a partial one of a killed run), or when the recorded one
  is marked :data:`INCOMPLETE` (a ``keep_going`` run left parts out: such an output is never kept);
- otherwise refuses with one line naming what changed, unless ``overwrite``.

So a finished output is never silently kept for other settings or inputs, nor mixed with new ones.
"""
from __future__ import annotations

import hashlib
import json
import logging
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Mapping

from .hashing import file_digest
from .errors import OutputExistsError, first_of

#: Version of the fingerprint record and of the outputs it vouches for, for every stage not in
#: :data:`FORMAT_VERSIONS`. 2: the one disk kernel (placement footprints, the indoor mask) and the
#: changed-cells variant digest, so outputs of version 1 are made again, not kept.
FORMAT_VERSION = 2
#: Stages whose outputs changed again for the same inputs and settings, bumped alone (a stage downstream
#: sees the change through its inputs' hashes). build-som 3: the packet engine's coherent traversal (a few
#: cells of a SOM differ where rays tie between coincident surfaces: docs/build-som.md). build-som 4: Embree
#: capped at AVX2 (on an AVX-512 CPU format 3's SOMs differ from these at such ties).
FORMAT_VERSIONS = {"build-som": 4}


def format_version(stage: str) -> int:
    """The format version of ``stage``'s outputs (:data:`FORMAT_VERSIONS`, else :data:`FORMAT_VERSION`)."""
    return FORMAT_VERSIONS.get(stage, FORMAT_VERSION)
#: Key of the record in JSON reports and SOM attributes.
KEY = "fingerprint"
#: The setting of a recorded fingerprint that lists what a ``keep_going`` run left out of the output.
INCOMPLETE = "incomplete"

log = logging.getLogger("somgen")


#: Hex SHA-256 of a file's bytes (one implementation: :func:`somgen.hashing.file_digest`).
file_sha256 = file_digest


def canonical(value: Any) -> Any:
    """``value`` as plain JSON types (tuples as lists, numpy scalars as numbers), for stable hashing."""
    return json.loads(json.dumps(value, sort_keys=True, default=_plain))


def _plain(value: Any) -> Any:
    if hasattr(value, "item"):
        return value.item()
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


@dataclass(frozen=True)
class Fingerprint:
    """What made one output: ``stage``, ``settings``, ``inputs`` (name -> content hash) and the format version."""

    stage: str
    settings: Mapping[str, Any] = field(default_factory=dict)
    inputs: Mapping[str, str] = field(default_factory=dict)
    format_version: int = -1   # -1: the stage's own, :func:`format_version`

    def __post_init__(self) -> None:
        if self.format_version == -1:
            object.__setattr__(self, "format_version", format_version(self.stage))

    def to_dict(self) -> dict:
        """The JSON-ready record (what outputs store)."""
        return canonical({"stage": self.stage, "format_version": self.format_version,
                          "settings": dict(self.settings), "inputs": dict(self.inputs)})

    def incomplete(self, left_out: Sequence[str]) -> dict:
        """The record of an output that a ``keep_going`` run wrote without ``left_out`` (the labels of the
        failed parts): :func:`resume` never keeps it, so the next run builds it again."""
        record = self.to_dict()
        return {**record, "settings": {**record["settings"], INCOMPLETE: list(left_out)}}

    @property
    def digest(self) -> str:
        """Hex SHA-256 of the record: equal digests mean the same work."""
        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True).encode("utf-8")).hexdigest()


def as_record(value: Any) -> dict | None:
    """A recorded fingerprint (dict or JSON text) as a dict, or None if absent or unreadable."""
    if isinstance(value, (str, bytes)):
        try:
            value = json.loads(value)
        except ValueError:
            return None
    return value if isinstance(value, dict) else None


def left_out(record: Mapping | None) -> list[str]:
    """What a recorded fingerprint says its output lacks (:data:`INCOMPLETE`); empty for a complete one."""
    settings = (record or {}).get("settings")
    missing = settings.get(INCOMPLETE) if isinstance(settings, Mapping) else None
    if not missing:
        return []
    return [str(m) for m in missing] if isinstance(missing, list) else [str(missing)]


def _short(value: Any) -> str:
    text = json.dumps(value, sort_keys=True) if not isinstance(value, str) else value
    if len(text) == 64 and all(c in "0123456789abcdef" for c in text):
        return text[:10]
    return text if len(text) <= 40 else text[:37] + "..."


def _flat(d: Mapping, prefix: str = "") -> dict:
    """Nested settings as ``{"capture.hfov": 90.0, ...}``, so a change names the leaf that differs."""
    out: dict = {}
    for k, v in d.items():
        if isinstance(v, Mapping) and v:
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def changes(recorded: Mapping | None, new: Fingerprint) -> list[str]:
    """What differs between a recorded fingerprint and ``new``, as short phrases (empty when equal)."""
    now = new.to_dict()
    if recorded is None:
        return ["it has no fingerprint (made by an older somgen or another tool)"]
    out = []
    if recorded.get("stage") != now["stage"]:
        out.append(f"it was made by {recorded.get('stage')!r}, not {now['stage']!r}")
    if recorded.get("format_version") != now["format_version"]:
        out.append(f"format version {recorded.get('format_version')} (now {now['format_version']})")
    for part, what in (("settings", "setting"), ("inputs", "input")):
        old, cur = _flat(recorded.get(part) or {}), _flat(now[part])
        for key in sorted(set(old) | set(cur)):
            if key not in cur:
                out.append(f"{what} {key} is gone")
            elif key not in old:
                out.append(f"new {what} {key}")
            elif old[key] != cur[key]:
                verb = "content changed" if part == "inputs" else f"{_short(old[key])} -> {_short(cur[key])}"
                out.append(f"{what} {key}: {verb}")
    return out


def resume(path: str | os.PathLike, exists: bool, recorded: Any, new: Fingerprint, overwrite: bool) -> bool:
    """The resume rule: True to skip ``path`` (done with the same fingerprint), False to (re)build it.

    ``exists`` says a complete output is there and ``recorded`` is its fingerprint (dict, JSON text or
    None). One marked incomplete (:meth:`Fingerprint.incomplete`) is built again, with one log line. A
    complete output with another fingerprint raises the one-line :class:`SomgenError` naming what changed,
    unless ``overwrite``.
    """
    if not exists:
        return False
    record = as_record(recorded)
    missing = left_out(record)
    if missing:
        log.info("%s: incomplete (a keep-going run left out %s), building it again", os.fspath(path),
                 first_of(missing, sep=", "))
        return False
    diff = changes(record, new)
    if not diff:
        return not overwrite
    if overwrite:
        return False
    raise OutputExistsError(path, f"exists but was made differently: {first_of(diff, 4)}",
                         "pass overwrite=True to rebuild it, or write elsewhere", ("overwrite",))
