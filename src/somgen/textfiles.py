"""Reading the small YAML/JSON files users write (presets, label rules, manipulation configs)."""
from __future__ import annotations

import json
import os
from dataclasses import fields
from pathlib import Path
from typing import Any, TypeVar, cast

from .errors import SomgenError

T = TypeVar("T")


def read_yaml_or_json(path: str | os.PathLike, what: str, todo: str) -> Any:
    """Parse ``path`` as YAML (``.yaml``/``.yml``) or JSON; any failure is a SomgenError naming the file."""
    p = Path(path)
    if not p.is_file():
        raise SomgenError(p, f"no such {what}", todo)
    try:
        text = p.read_text(encoding="utf-8")
        if p.suffix.lower() in (".yaml", ".yml"):
            import yaml

            return yaml.safe_load(text)
        return json.loads(text)
    except Exception as exc:  # noqa: BLE001 - any read or parse failure is the user's file
        detail = f"{exc.__class__.__name__}: {exc}".replace("\n", " ")
        raise SomgenError(p, f"cannot parse {what} ({detail})", todo) from None


def dataclass_from_mapping(cls: type[T], value: "T | dict | None", what: str, todo: str) -> T:
    """An instance of dataclass ``cls`` from None (defaults), an instance, or a mapping of its fields."""
    if value is None:
        return cls()
    if isinstance(value, cls):
        return value
    if not isinstance(value, dict):
        raise SomgenError(None, f"{what} must be a mapping of {cls.__name__} fields", todo)
    known = {f.name for f in fields(cast(Any, cls))}  # T is a dataclass (typing cannot say so)
    unknown = sorted(set(value) - known)
    if unknown:
        raise SomgenError(None, f"unknown {what} keys {', '.join(unknown)}", f"use {', '.join(sorted(known))}")
    try:
        return cls(**value)
    except (TypeError, ValueError) as exc:
        raise SomgenError(None, f"invalid {what} ({exc})", todo) from None
