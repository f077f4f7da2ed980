"""``TorchMapPairs``: :class:`somgen.data.MapPairs` as a ``torch.utils.data.Dataset`` (uint8 kept)."""
from __future__ import annotations

from .deps import require

require()

import torch  # noqa: E402  (after the one-line check that the extra is installed)
from torch.utils.data import Dataset  # noqa: E402

from ..data import MapPairs  # noqa: E402


class TorchMapPairs(Dataset):
    """Items of :class:`MapPairs` with ``outdated``/``current`` as uint8 tensors ``(K, h, w)`` and ``diff`` as an
    int8 tensor; ``episode_id`` replaces the episode dict (default collation cannot stack dicts of lists)."""

    def __init__(self, *args, **kwargs) -> None:
        self.pairs = args[0] if args and isinstance(args[0], MapPairs) else MapPairs(*args, **kwargs)

    def __len__(self) -> int:
        return len(self.pairs)

    def __getitem__(self, i: int) -> dict:
        item = self.pairs[i]
        return {"outdated": torch.from_numpy(item["outdated"]), "current": torch.from_numpy(item["current"]),
                "diff": torch.from_numpy(item["diff"]), "origin": torch.tensor(item["origin"]),
                "episode_id": str(item["episode"]["episode_id"])}
