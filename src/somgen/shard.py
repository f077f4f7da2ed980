"""``--shard i/n``: every n-th item starting at i, for job arrays (Slurm) that split agent runs and evaluations."""
from __future__ import annotations

import re
from collections.abc import Sequence
from typing import TypeVar

from .errors import SomgenError

T = TypeVar("T")
_SHARD = re.compile(r"^\s*(\d+)\s*/\s*(\d+)\s*$")


def parse_shard(text: str | tuple[int, int] | None) -> tuple[int, int] | None:
    """``"i/n"`` (0 <= i < n) as ``(i, n)``; None stays None."""
    if text is None or isinstance(text, tuple):
        if text is not None and not (0 <= text[0] < text[1]):
            raise SomgenError(None, f"shard {text[0]}/{text[1]} is out of range", "give i/n with 0 <= i < n")
        return text
    m = _SHARD.match(str(text))
    if m is None:
        raise SomgenError(None, f"shard {text!r} is not i/n", "give e.g. shard='0/4' (the first of four shards)", ("shard",))
    i, n = int(m.group(1)), int(m.group(2))
    if not 0 <= i < n:
        raise SomgenError(None, f"shard {i}/{n} is out of range", "give i/n with 0 <= i < n")
    return i, n


def select_shard(items: Sequence[T], shard: tuple[int, int] | None) -> list[T]:
    """Items ``i, i + n, i + 2n, ...`` of ``items`` (all of them without a shard): the shards of one ``n`` are
    disjoint and together hold every item, whatever the order the shards run in."""
    if shard is None:
        return list(items)
    i, n = shard
    return list(items[i::n])
