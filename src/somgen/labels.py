"""Map raw source labels (MP3D categories, HM3D names, node names, IFC classes) to a preset's classes.

Order of precedence: the user's ``pattern -> class`` rules, then the preset's own names and aliases,
then somgen's synonyms (``data/labels/synonyms.tsv``), then Matterport's ``category_mapping.tsv``
(raw category -> mpcat40). Multi-word names are tried whole first, then by word groups from the
right (English puts the head noun last: "kitchen cabinet", "office chair"). A name nothing matches
goes to the preset's unknown class (``unlabeled`` or ``void``) and is counted in :attr:`LabelMapper.unknown`.
"""
from __future__ import annotations

import csv
import os
import re
import unicodedata
from collections import Counter
from functools import lru_cache
from importlib import resources
from pathlib import Path

from .errors import SomgenError
from .presets import Preset, load_preset
from .textfiles import read_yaml_or_json

_CAMEL = re.compile(r"(?<=[a-z])(?=[A-Z])")
_WORD = re.compile(r"[a-z]+")
_NOISE = {"ikea", "mesh", "obj", "node", "geometry", "group", "model", "object", "instance", "ifc", "teks", "etekscom"}


_UMLAUTS = str.maketrans({"ä": "ae", "ö": "oe", "ü": "ue", "Ä": "Ae", "Ö": "Oe", "Ü": "Ue", "ß": "ss"})
#: Classes a material name alone may never give a node: a separate node named only by its material
#: ("DarkBrownWoodMat", "WoodFloorMat") is furniture far more often than structure.
STRUCTURAL = frozenset({"floor", "wall", "ceiling"})
_IFC = re.compile(r"^\s*(Ifc[A-Z][A-Za-z]*)(?::([A-Z_]+))?\s*(?:\|(.*))?$")


def fold(raw: str) -> str:
    """``raw`` with umlauts spelled out (ä -> ae) and other accents dropped (canapé -> canape)."""
    raw = str(raw)
    if raw.isascii():   # nothing to fold (NFKD leaves ASCII as it is): the label tables' thousands of names
        return raw
    text = unicodedata.normalize("NFKD", str(raw).translate(_UMLAUTS))
    return "".join(ch for ch in text if not unicodedata.combining(ch))


def normalise(raw: str) -> list[str]:
    """Lower-case words of a raw label: accents folded, camelCase split, digits and punctuation dropped,
    noise words removed."""
    text = _CAMEL.sub(" ", fold(raw)).lower()
    words = [w for w in _WORD.findall(text) if len(w) > 1]
    kept = [w for w in words if w not in _NOISE]
    return kept or words


def _phrases(words: list[str]) -> list[str]:
    """Candidate phrases: the whole, then contiguous groups, longest first, rightmost first."""
    n = len(words)
    out = []
    for length in range(n, 0, -1):
        for start in range(n - length, -1, -1):
            out.append(" ".join(words[start:start + length]))
    return out


def _key(text: str) -> str:
    return " ".join(normalise(text))


@lru_cache(maxsize=1)
def _category_table() -> dict[str, str]:
    """Normalised raw category (and its cleaned ``category``) -> mpcat40 name, from category_mapping.tsv."""
    table: dict[str, str] = {}
    text = resources.files("somgen").joinpath("data/labels/category_mapping.tsv").read_text(encoding="utf-8")
    for row in csv.DictReader(text.splitlines(), delimiter="\t"):
        target = (row.get("mpcat40") or "").strip()
        if not target:
            continue
        for col in ("raw_category", "category"):
            k = _key(row.get(col) or "")
            if k and k not in table:
                table[k] = target
    return table


#: A preset as every loader takes it: a name (``mp3d``, ``gibson``), a YAML/JSON file, or a Preset.
PresetArg = str | os.PathLike | Preset
#: Label rules as every loader takes them: ``[(pattern, class name)]``, a rules file, or None (none).
LabelRules = list[tuple[str, str]] | str | os.PathLike | None

#: Synonym files, read in this order (the first entry of a word wins).
SYNONYM_FILES = ("synonyms.tsv", "synonyms_multilingual.tsv")


@lru_cache(maxsize=1)
def _synonym_tables() -> tuple[dict[str, str], dict[str, str]]:
    """(whole words and phrases -> mpcat40, compound heads -> mpcat40) from :data:`SYNONYM_FILES`."""
    words: dict[str, str] = {}
    heads: dict[str, str] = {}
    for name in SYNONYM_FILES:
        text = resources.files("somgen").joinpath(f"data/labels/{name}").read_text(encoding="utf-8")
        for line in text.splitlines():
            if not line.strip() or line.startswith("#"):
                continue
            word, target = line.split("\t")
            table = heads if word.startswith("*") else words
            table.setdefault(_key(word.lstrip("*")), target.strip())
    return words, heads


def _synonyms() -> dict[str, str]:
    return _synonym_tables()[0]


def _compound_head(word: str) -> str | None:
    """mpcat40 class of a compound word by its longest known head (``couchtisch`` -> table), or None."""
    heads = _synonym_tables()[1]
    for start in range(1, len(word) - 2):
        if word[start:] in heads:
            return heads[word[start:]]
    return None


@lru_cache(maxsize=1)
def _ifc_table() -> list[tuple[str, str | None, bool, str]]:
    """Rows of ``data/labels/ifc_entities.tsv``: (entity lower-case, predefined type or None, prefix?, class)."""
    text = resources.files("somgen").joinpath("data/labels/ifc_entities.tsv").read_text(encoding="utf-8")
    rows = []
    for line in text.splitlines():
        if not line.strip() or line.startswith(("#", "entity\t")):
            continue
        entity, target = line.split("\t")[:2]
        entity, _, predefined = entity.partition(":")
        rows.append((entity.rstrip("*").lower(), predefined or None, entity.endswith("*"), target.strip()))
    return rows


def ifc_entity_class(raw: str) -> tuple[str, str] | None:
    """IFC-style name ``IfcEntity[:PREDEFINED][|name|id]`` -> ``(entity, class)``, or None for other names.

    ``class`` is an mpcat40 name, ``"drop"`` (not physical: IfcSpace, IfcOpeningElement, annotations,
    grids) or ``"name:CLASS"`` (decide by the element's own name, CLASS when that says nothing), from
    ``data/labels/ifc_entities.tsv``. An IFC entity the table lacks gives ``(entity, "name:misc")``.
    The lead's IFC importer can pass ``"IfcSlab:ROOF"`` style names straight in.
    """
    m = _IFC.match(str(raw))
    if m is None:
        return None
    entity = m.group(1)
    return entity, ifc_table_class(entity, m.group(2)) or "name:misc"


def ifc_table_class(entity: str, predefined: str | None = None) -> str | None:
    """The ``ifc_entities.tsv`` class of ``entity`` with ``predefined`` type (most specific row first), or None
    when the table has no row for the entity."""
    low = entity.lower()
    for name, pre, prefix, target in _ifc_table():
        if (low == name or (prefix and low.startswith(name))) and (pre is None or pre == predefined):
            return target
    return None


def is_non_physical(raw: str) -> bool:
    """True for IFC-style names of entities that are not physical (spaces, openings, annotations, grids)."""
    hit = ifc_entity_class(raw)
    return hit is not None and hit[1] == "drop"


def load_rules(path: str | os.PathLike) -> list[tuple[str, str]]:
    """Read a user rule file: lines ``pattern -> class`` (``#`` comments), or YAML/JSON ``{pattern: class}``.

    Patterns are case-insensitive regular expressions searched in the raw label.
    """
    p = Path(path)
    if not p.is_file():
        raise SomgenError(p, "no such label rule file", "give a file of 'pattern -> class' lines")
    text = p.read_text(encoding="utf-8")
    rules: list[tuple[str, str]] = []
    if p.suffix.lower() in (".json", ".yaml", ".yml"):
        data = read_yaml_or_json(p, "label rule file", "write a mapping pattern: class")
        items = data.items() if isinstance(data, dict) else data
        try:
            rules = [(str(a), str(b)) for a, b in items]
        except (TypeError, ValueError):
            raise SomgenError(p, "label rules must be a mapping pattern: class", "see docs/labels.md") from None
    else:
        for n, line in enumerate(text.splitlines(), 1):
            line = line.split("#", 1)[0].strip()
            if not line:
                continue
            if "->" not in line:
                raise SomgenError(p, f"line {n} is not 'pattern -> class'", "see docs/labels.md")
            a, b = line.rsplit("->", 1)
            rules.append((a.strip(), b.strip()))
    for pattern, _ in rules:
        try:
            re.compile(pattern)
        except re.error as exc:
            raise SomgenError(p, f"bad pattern {pattern!r}: {exc}", "write a regular expression") from None
    return rules


class LabelMapper:
    """Callable raw label -> class index of ``preset``, with counts of what fell through."""

    def __init__(self, preset: PresetArg = "mp3d", rules: LabelRules = None) -> None:
        self.preset = load_preset(preset)
        if rules is not None and not isinstance(rules, list):
            rules = load_rules(rules)
        self.rules: list[tuple[re.Pattern, int]] = []
        for pattern, cls in rules or []:
            idx = self.preset.get(cls)
            if idx is None:
                raise SomgenError(None, f"label rule {pattern!r} -> {cls!r}: no class {cls!r} in preset {self.preset.name}",
                                  f"use one of: {', '.join(self.preset.names)}")
            self.rules.append((re.compile(pattern, re.IGNORECASE), idx))
        self._own: dict[str, int] = {}
        for i, c in enumerate(self.preset.classes):
            for name in (c.name, c.title, *c.aliases):
                k = _key(name.replace("_", " "))
                if k:
                    self._own.setdefault(k, i)
        self._cache: dict[str, int] = {}
        self.unknown: Counter[str] = Counter()
        self.counts: Counter[str] = Counter()

    def _to_preset(self, mpcat: str) -> int | None:
        return self._own.get(_key(mpcat.replace("_", " ")))

    def resolve(self, raw: str) -> int | None:
        """Class index for ``raw``, or None when nothing matches (no counting)."""
        for pattern, idx in self.rules:
            if pattern.search(raw):
                return idx
        ifc = ifc_entity_class(raw)
        if ifc is not None:
            return self._resolve_ifc(raw, ifc[1])
        return self._resolve_words(normalise(raw))

    def _resolve_ifc(self, raw: str, target: str) -> int | None:
        """An IFC-style name: its entity's class, or its own name first for ``name:CLASS`` entities."""
        if target == "drop":
            return None
        if target.startswith("name:"):
            own = raw.split("|")[1] if "|" in raw else ""
            idx = self._resolve_words(normalise(own)) if own.strip() else None
            if idx is not None:
                return idx
            target = target[5:]
        return self._to_preset(target)

    def _resolve_words(self, words: list[str]) -> int | None:
        synonyms, table = _synonyms(), _category_table()
        for phrase in _phrases(words):
            for candidate in (phrase, phrase[:-1] if phrase.endswith("s") else None):
                if not candidate:
                    continue
                if candidate in self._own:
                    return self._own[candidate]
                for source in (synonyms, table):
                    if candidate in source:
                        idx = self._to_preset(source[candidate])
                        if idx is not None:
                            return idx
        for word in reversed(words):
            head = _compound_head(word)
            if head is not None and (idx := self._to_preset(head)) is not None:
                return idx
        return None

    def __call__(self, raw: str) -> int:
        """Class index for ``raw``; unknown labels go to the preset's unknown class and are counted."""
        if raw not in self._cache:
            idx = self.resolve(raw)
            if idx is None:
                self.unknown[raw] += 1
                idx = self.preset.unknown_index
            self._cache[raw] = idx
        idx = self._cache[raw]
        self.counts[self.preset.classes[idx].name] += 1
        return idx
