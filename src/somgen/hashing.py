"""Content hashes of files: which bytes a later stage was made from (reusable by the stage fingerprints).

``file_digest(path)`` is the hex SHA-256 of a file's bytes. Episode files record the digests of their SOM
and outdated map (``info.som_sha256``, ``info.manipulated_map_sha256``) and ``somgen evaluate`` refuses
an episode whose maps no longer have them; :func:`cached_digest` spares re-reading a file that many
episodes share while its size and modification time stay the same.
"""
from __future__ import annotations

import hashlib
import os
from functools import lru_cache

_CHUNK = 1 << 20


def file_digest(path: str | os.PathLike) -> str:
    """Hex SHA-256 of the file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(_CHUNK), b""):
            h.update(chunk)
    return h.hexdigest()


@lru_cache(maxsize=1024)
def _digest(path: str, size: int, mtime_ns: int) -> str:
    return file_digest(path)


def cached_digest(path: str | os.PathLike) -> str:
    """:func:`file_digest`, computed once per (path, size, modification time) in this process."""
    st = os.stat(path)
    return _digest(os.fspath(path), st.st_size, st.st_mtime_ns)
