"""somgen: Semantic Occupancy Maps, outdated layouts, episodes and metrics for *Spot the Difference*.

The public API mirrors the command line: ``build_som``, ``manipulate``, ``make_episodes``,
``run_agent``, ``evaluate``, plus the building blocks ``MapGrid``, ``SOM``, ``read_som``, ``write_som``
and ``load_preset``.
"""
from __future__ import annotations

from typing import Any

__version__ = "0.1.0"

from .errors import SomgenError
from .grid import MapGrid
from .presets import Preset, ClassSpec, load_preset
from .labels import LabelMapper
from .som.container import SOM, VariantInfo
from .som.io import read_som, write_som

#: Pipeline functions, imported on first use so that ``import somgen`` stays light.
_LAZY = {
    "synth_house": "somgen.scene.synth",
    "load_scene": "somgen.scene.load",
    "import_sweethome3d": "somgen.scene.sweethome3d",
    "import_ifc": "somgen.scene.ifc",
    "build_som": "somgen.som.build",
    "manipulate": "somgen.manipulation.variants",
    "make_episodes": "somgen.episodes.make",
    "read_episodes": "somgen.episodes.io",
    "evaluate": "somgen.evaluation.run",
    "run_agent": "somgen.agent.run",
    "render_som": "somgen.render.som",
    "browse": "somgen.browse",
}

__all__ = [
    "__version__", "SomgenError", "MapGrid", "Preset", "ClassSpec", "load_preset", "LabelMapper",
    "SOM", "VariantInfo", "read_som", "write_som", *_LAZY,
]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'somgen' has no attribute {name!r}")

