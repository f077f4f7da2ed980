"""Content hashes of files: which bytes a later stage was made from (reusable by the stage fingerprints).

``file_digest(path)`` is the hex SHA-256 of a file's bytes. Episode files record the digests of their SOM
and outdated map (``info.som_sha256``, ``info.manipulated_map_sha256``) and ``somgen evaluate`` refuses
an episode whose maps no longer have them; :func:`cached_digest` spares re-reading a file that many
episodes share while its size and modification time stay the same (a hard link is the same file).
"""
from __future__ import annotations

import hashlib
import os

_CHUNK = 1 << 20


def file_digest(path: str | os.PathLike) -> str:
    """Hex SHA-256 of the file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(_CHUNK), b""):
            h.update(chunk)
    return h.hexdigest()


#: Digests by (device, inode, size, modification and change times): hard links (and the same file under two
#: paths) are one file, read once; any write or ``utime`` moves the change time, so a rewrite is never stale.
_DIGESTS: dict[tuple[int, int, int, int, int], str] = {}
_MAX_DIGESTS = 8192


def cached_digest(path: str | os.PathLike) -> str:
    """:func:`file_digest`, computed once per file (device and inode), size and modification time in this process."""
    st = os.stat(path)
    key = (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns)
    digest = _DIGESTS.get(key)
    if digest is None:
        if len(_DIGESTS) >= _MAX_DIGESTS:
            _DIGESTS.clear()
        digest = _DIGESTS[key] = file_digest(path)
    return digest
