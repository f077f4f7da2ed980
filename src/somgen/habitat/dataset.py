"""``SpotTheDifference-v1``: habitat's PointNav-v1 reader on somgen episode files, info paths made absolute.

Episodes keep every key; ``info.som_path`` and ``info.manipulated_map_path`` (relative to the data
root given to ``somgen episodes --soms``) are joined to that root, found as ``somgen evaluate`` finds it
(:func:`somgen.episodes.io.resolve_data_root`: above or beside the episode file, or the current folder).
"""
from __future__ import annotations

import os

from habitat.core.registry import registry
from habitat.datasets.pointnav.pointnav_dataset import PointNavDatasetV1

from ..episodes.io import resolve_data_root
from ..episodes.record import SOM_PATH, VARIANT_PATH


@registry.register_dataset(name="SpotTheDifference-v1")
class SpotTheDifferenceDatasetV1(PointNavDatasetV1):
    """Spot the Difference episodes (PointNav-v1 schema) with absolute map paths in ``info``."""

    def __init__(self, config=None) -> None:
        super().__init__(config)
        if config is None or not self.episodes:
            return
        data_file = config.data_path.format(split=config.split)
        root = resolve_data_root(data_file, [{"info": dict(self.episodes[0].info or {})}])
        for ep in self.episodes:
            for key in (SOM_PATH, VARIANT_PATH):
                ep.info[key] = os.path.join(os.fspath(root), ep.info[key])
