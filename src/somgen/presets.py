"""Class presets: ordered lists of classes, each with a name, a manipulation action and a colour.

``mp3d`` is the 42 mpcat40 classes and ``gibson`` the paper's 20 Gibson classes, both with the actions of
the paper's supplementary tables. A custom preset is a YAML or JSON file of the same shape as the
bundled ``data/presets/*.json``.
"""
from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from .errors import SomgenError
from .textfiles import read_yaml_or_json

#: The four actions of the paper, plus ``empty`` (the paper's MP3D table lists Sink as "Empty";
#: somgen treats it like ``no_op``).
ACTIONS = ("no_op", "removal", "displacement", "overlap_removal", "empty")
BUILTIN_PRESETS = ("mp3d", "gibson")
_HEX = re.compile(r"^#?[0-9a-fA-F]{6}$")


@dataclass(frozen=True)
class ClassSpec:
    """One semantic class of a preset."""

    name: str
    action: str
    color: tuple[int, int, int]
    title: str = ""
    aliases: tuple[str, ...] = ()

    @property
    def movable(self) -> bool:
        """True for classes whose objects a manipulation may remove or move on their own."""
        return self.action in ("removal", "displacement")


@dataclass(frozen=True)
class Preset:
    """An ordered list of classes; the index of a class is its SOM channel."""

    name: str
    classes: tuple[ClassSpec, ...]
    _index: dict = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        self._index.update({c.name: i for i, c in enumerate(self.classes)})

    def __len__(self) -> int:
        return len(self.classes)

    @property
    def names(self) -> list[str]:
        return [c.name for c in self.classes]

    @property
    def actions(self) -> list[str]:
        return [c.action for c in self.classes]

    @property
    def colors(self) -> np.ndarray:
        """``(C, 3)`` uint8 RGB colours."""
        return np.array([c.color for c in self.classes], dtype=np.uint8)

    def index(self, name: str) -> int:
        """Channel of class ``name``; raises KeyError if absent."""
        return self._index[name]

    def get(self, name: str) -> int | None:
        return self._index.get(name)

    @property
    def unknown_index(self) -> int:
        """The class that unknown labels fall into: ``unlabeled`` if present, else ``void``, else the last."""
        for name in ("unlabeled", "void"):
            if name in self._index:
                return self._index[name]
        return len(self.classes) - 1

    def channels_with_action(self, *actions: str) -> list[int]:
        return [i for i, c in enumerate(self.classes) if c.action in actions]

    def to_dict(self) -> dict:
        return {"name": self.name, "classes": [
            {"name": c.name, "title": c.title, "action": c.action,
             "color": "#%02x%02x%02x" % c.color, **({"aliases": list(c.aliases)} if c.aliases else {})}
            for c in self.classes]}


def _parse_color(value, where: str) -> tuple[int, int, int]:
    if isinstance(value, str) and _HEX.match(value):
        v = value.lstrip("#")
        return int(v[0:2], 16), int(v[2:4], 16), int(v[4:6], 16)
    if isinstance(value, (list, tuple)) and len(value) == 3 and all(isinstance(x, int) and 0 <= x <= 255 for x in value):
        return tuple(value)  # type: ignore[return-value]
    raise ValueError(f"{where}: colour {value!r} is not '#rrggbb' or [r, g, b]")


def preset_from_dict(data: dict, source: str = "<preset>") -> Preset:
    """Validate a preset mapping and build a :class:`Preset`; raises SomgenError naming ``source``."""
    try:
        if not isinstance(data, dict) or not isinstance(data.get("classes"), list) or not data["classes"]:
            raise ValueError("expected a mapping with a non-empty 'classes' list")
        classes, seen = [], set()
        for k, item in enumerate(data["classes"]):
            where = f"class {k}"
            if not isinstance(item, dict) or not isinstance(item.get("name"), str) or not item["name"]:
                raise ValueError(f"{where}: needs a 'name'")
            name = item["name"]
            if name in seen:
                raise ValueError(f"{where}: duplicate class name {name!r}")
            seen.add(name)
            action = str(item.get("action", "no_op")).lower().replace(" ", "_")
            if action == "no_operation":
                action = "no_op"
            if action not in ACTIONS:
                raise ValueError(f"{where} ({name}): unknown action {item.get('action')!r}; expected one of {', '.join(ACTIONS)}")
            color = _parse_color(item.get("color", "#808080"), f"{where} ({name})")
            aliases = item.get("aliases", [])
            if not isinstance(aliases, list) or not all(isinstance(a, str) for a in aliases):
                raise ValueError(f"{where} ({name}): 'aliases' must be a list of strings")
            classes.append(ClassSpec(name, action, color, str(item.get("title", name)), tuple(aliases)))
    except ValueError as exc:
        raise SomgenError(source, f"invalid preset: {exc}", "see docs/presets.md for the preset file format") from None
    return Preset(str(data.get("name", Path(source).stem)), tuple(classes))


def load_preset(preset: "str | os.PathLike | Preset") -> Preset:
    """Return a preset by name (``mp3d``, ``gibson``) or from a YAML/JSON file."""
    if isinstance(preset, Preset):
        return preset
    key = os.fspath(preset)
    if key in BUILTIN_PRESETS:
        text = resources.files("somgen").joinpath(f"data/presets/{key}.json").read_text()
        return preset_from_dict(json.loads(text), key)
    if not Path(key).is_file():
        raise SomgenError(key, "no such preset", f"use one of {', '.join(BUILTIN_PRESETS)} or a YAML/JSON preset file")
    data = read_yaml_or_json(key, "preset file", "write it as YAML or JSON, see docs/presets.md")
    return preset_from_dict(data, key)
