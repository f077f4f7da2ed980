"""somgen: Semantic Occupancy Maps, outdated layouts, episodes and metrics for *Spot the Difference*.

The public API mirrors the command line: ``build_som``, ``manipulate``, ``make_episodes``,
``run_agent``, ``evaluate``, plus the building blocks ``MapGrid``, ``SOM``, ``read_som``, ``write_som``
and ``load_preset``.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

#: Every public name, imported on first use: ``import somgen`` (and so the ``somgen`` command's start) loads
#: no numpy, so that the command can choose numpy's BLAS threads before numpy starts them
#: (:func:`somgen.cli.main`).
_LAZY = {
    "SomgenError": "somgen.errors",
    "MapGrid": "somgen.grid",
    "Preset": "somgen.presets",
    "ClassSpec": "somgen.presets",
    "load_preset": "somgen.presets",
    "LabelMapper": "somgen.labels",
    "SOM": "somgen.som.container",
    "VariantInfo": "somgen.som.container",
    "read_som": "somgen.som.io",
    "write_som": "somgen.som.io",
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

if TYPE_CHECKING:  # the names as the type checker sees them (re-exported)
    from .errors import SomgenError as SomgenError
    from .grid import MapGrid as MapGrid
    from .labels import LabelMapper as LabelMapper
    from .presets import ClassSpec as ClassSpec, Preset as Preset, load_preset as load_preset
    from .som.container import SOM as SOM, VariantInfo as VariantInfo
    from .som.io import read_som as read_som, write_som as write_som
    from .scene.synth import synth_house as synth_house
    from .scene.load import load_scene as load_scene
    from .scene.sweethome3d import import_sweethome3d as import_sweethome3d
    from .scene.ifc import import_ifc as import_ifc
    from .som.build import build_som as build_som
    from .manipulation.variants import manipulate as manipulate
    from .episodes.make import make_episodes as make_episodes
    from .episodes.io import read_episodes as read_episodes
    from .evaluation.run import evaluate as evaluate
    from .agent.run import run_agent as run_agent
    from .render.som import render_som as render_som
    from .browse import browse as browse

__all__ = ["__version__", *_LAZY]


def __getattr__(name: str) -> Any:
    import importlib
    import importlib.util

    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value   # looked up once
        return value
    if not name.startswith("_") and importlib.util.find_spec(f"{__name__}.{name}") is not None:
        return importlib.import_module(f"{__name__}.{name}")   # a submodule (``somgen.errors``), as before
    raise AttributeError(f"module 'somgen' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})

