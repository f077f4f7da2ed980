"""somgen: Semantic Occupancy Maps, outdated layouts, episodes and metrics for *Spot the Difference*.

The public API mirrors the command line: ``build_som``, ``manipulate``, ``make_episodes``,
``run_agent``, ``evaluate``, plus the building blocks ``MapGrid``, ``SOM``, ``read_som``, ``write_som``
and ``load_preset``.
"""
from __future__ import annotations

__version__ = "0.1.0"

from .errors import SomgenError
from .grid import MapGrid
from .presets import Preset, ClassSpec, load_preset
from .labels import LabelMapper
from .som.container import SOM, VariantInfo
from .som.io import read_som, write_som

__all__ = [
    "__version__", "SomgenError", "MapGrid", "Preset", "ClassSpec", "load_preset", "LabelMapper",
    "SOM", "VariantInfo", "read_som", "write_som",
]
