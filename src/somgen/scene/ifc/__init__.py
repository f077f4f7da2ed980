"""Import an IFC building model (IFC2X3, IFC4) as a labelled scene: a Y-up GLB with one named node per element.

``import_ifc(model, out)`` reads ``model`` with **ifcopenshell** (the optional extra ``somgen[ifc]``) and
writes, as the Sweet Home 3D importer does, so that ``build-som`` needs nothing new:

- ``out`` (``.glb``): one node per physical element (``<name> | <class> | <k>``, a name that
  :class:`somgen.labels.LabelMapper` resolves to the element's class), in metres, Z-up turned into Y-up;
- ``<stem>.levels.json``: one level per ``IfcBuildingStorey`` that holds elements, at its floor height, so
  ``build-som`` makes one floor per storey;
- ``<stem>.rooms.json``: every ``IfcSpace`` with its name, storey and footprint triangles (world x, z);
- ``<stem>.import.json``: the report (elements per entity and class, the labelled share, every element
  whose class came from no name, dropped non-physical elements, storeys, timings).

Classes come from ``data/labels/ifc_entities.tsv`` (shared with the labelling of IFC-style node names:
entity and predefined type; furniture and other name-typed elements by their ``Name``, ``ObjectType`` and type-object name, matched in several languages).
Spaces, opening elements, annotations and grids never become geometry; openings are cut out of their
walls by ifcopenshell; doors (and windows that reach the floor) become thin open leaves so doorways stay
passable. See ``docs/ifc.md``.
"""
from __future__ import annotations

import json
import logging
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from ...atomic import write_text_atomic
from ...errors import SomgenError
from ...fingerprint import file_sha256
from ...labels import LabelMapper, ifc_table_class
from ...untrusted import regular_file
from ..mesh import z_up_to_y_up
from ..sweethome3d import _Node, _write_glb

log = logging.getLogger("somgen")

#: Door leaves are this thick (m) once opened; windows whose sill is at most WALK_THROUGH_SILL above the
#: storey floor and that are at least WALK_THROUGH_HEIGHT tall are walked through too (French windows).
LEAF_THICKNESS = 0.04
WALK_THROUGH_SILL = 0.2
WALK_THROUGH_HEIGHT = 1.5
#: Predefined types that say nothing.
_VAGUE = {None, "", "NOTDEFINED", "USERDEFINED"}
FORMAT_VERSION = 1


def rule_for(entities: list[str], predefined: str | None) -> str | None:
    """The ``data/labels/ifc_entities.tsv`` class (``drop``, ``name:CLASS`` or a class) of an element whose class
    chain (most specific first) is ``entities``: the first entity of the chain the table knows decides."""
    for entity in entities:
        target = ifc_table_class(entity, predefined)
        if target is not None:
            return target
    return None


def _require_ifcopenshell():
    try:
        import ifcopenshell
        import ifcopenshell.geom  # noqa: F401
        import ifcopenshell.util.element  # noqa: F401
        import ifcopenshell.util.placement  # noqa: F401
        import ifcopenshell.util.shape  # noqa: F401
        import ifcopenshell.util.unit  # noqa: F401
    except ImportError:
        raise SomgenError(None, "IFC import needs ifcopenshell, which is not installed",
                          "pip install 'somgen[ifc]'") from None
    return ifcopenshell


def _class_chain(element, schema) -> list[str]:
    """The element's entity and its supertypes, most specific first, with the entity its type object names
    (``IfcSanitaryTerminalType`` -> ``IfcSanitaryTerminal``: how IFC2X3 types flow terminals) in front."""
    import ifcopenshell.util.element as ue

    chain = []
    decl = schema.declaration_by_name(element.is_a())
    while decl is not None:
        chain.append(decl.name())
        decl = decl.supertype()
    rtype = ue.get_type(element)
    if rtype is not None and rtype.is_a().endswith("Type"):
        chain.insert(0, rtype.is_a()[:-4])
    return chain


def _names(element) -> list[str]:
    import ifcopenshell.util.element as ue

    out = [getattr(element, "Name", None), getattr(element, "ObjectType", None)]
    rtype = ue.get_type(element)
    if rtype is not None:
        out.append(rtype.Name)
    return [str(n) for n in out if n]


def classify(element, schema, mapper: LabelMapper) -> tuple[str | None, str]:
    """``(mpcat40 class or None, how)`` for an element; how is ``entity``, ``name``, ``fallback``, ``drop`` or
    ``unknown``."""
    import ifcopenshell.util.element as ue

    predefined = ue.get_predefined_type(element)
    target = rule_for(_class_chain(element, schema), None if predefined in _VAGUE else predefined)
    if target is None:
        return None, "unknown"
    if target == "drop":
        return None, "drop"
    if not target.startswith("name:"):
        return target, "entity"
    for name in _names(element):
        idx = mapper.resolve(name)
        if idx is not None and idx != mapper.preset.unknown_index:
            return mapper.preset.classes[idx].name, "name"
    return target[5:], "fallback"


def sidecar_paths(out: str | os.PathLike) -> dict[str, Path]:
    """``levels``, ``rooms`` and ``report`` sidecars beside the GLB ``out``."""
    out = Path(out)
    stem = out.with_suffix("")
    return {k: stem.with_name(f"{stem.name}.{k if k != 'report' else 'import'}.json") for k in ("levels", "rooms", "report")}


def _open(model: Path):
    ifcopenshell = _require_ifcopenshell()
    if not model.is_file():
        raise SomgenError(model, "no such IFC file" if not model.exists() else "not a file", "give the path of an .ifc file")
    try:
        return ifcopenshell.open(str(model))
    except Exception as exc:  # ifcopenshell raises plain Exception/RuntimeError subclasses for unreadable files
        raise SomgenError(model, f"not a readable IFC file ({str(exc).splitlines()[0][:120] or type(exc).__name__})",
                          "export the model again as IFC2X3 or IFC4 (STEP, .ifc)") from None


def _storey_of(element, storeys: dict[int, int]) -> int | None:
    """Index of the storey containing ``element`` (through containment or aggregation), or None."""
    import ifcopenshell.util.element as ue

    seen = 0
    node = element
    while node is not None and seen < 16:
        if node.id() in storeys:
            return storeys[node.id()]
        parent = ue.get_container(node) or ue.get_aggregate(node)
        if parent is None and node.is_a("IfcOpeningElement"):
            parent = next((r.RelatingBuildingElement for r in node.VoidsElements or []), None)
        node = parent
        seen += 1
    return None


def _storeys(f, scale: float) -> list[dict[str, Any]]:
    """Building storeys by elevation (m): ``{"id", "name", "elevation"}``; the placement's height wins over the
    ``Elevation`` attribute (they disagree in some exports)."""
    import ifcopenshell.util.placement as up

    out = []
    for s in f.by_type("IfcBuildingStorey"):
        z = None
        if s.ObjectPlacement is not None:
            z = float(up.get_local_placement(s.ObjectPlacement)[2, 3]) * scale
        if z is None or (abs(z) < 1e-9 and s.Elevation):
            z = float(s.Elevation or 0.0) * scale
        out.append({"id": s.id(), "guid": s.GlobalId, "name": s.Name or s.LongName or "", "elevation": z})
    return sorted(out, key=lambda s: (s["elevation"], s["id"]))


def _open_leaf(local: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A door or window opened by 90 degrees: a thin leaf hinged at one jamb, standing across the wall's normal,
    from the element's local vertices (its local horizontal axis with the larger extent runs along the wall)."""
    lo, hi = local.min(axis=0), local.max(axis=0)
    a = 0 if hi[0] - lo[0] >= hi[1] - lo[1] else 1  # along the wall
    n = 1 - a
    width = hi[a] - lo[a]
    box_lo, box_hi = lo.copy(), hi.copy()
    box_hi[a] = lo[a] + LEAF_THICKNESS
    box_lo[n], box_hi[n] = hi[n], hi[n] + width
    corners = np.array([[box_hi[i] if (k >> i) & 1 else box_lo[i] for i in range(3)] for k in range(8)])
    faces = np.array([[0, 2, 1], [1, 2, 3], [4, 5, 6], [5, 7, 6], [0, 1, 4], [1, 5, 4],
                      [2, 6, 3], [3, 6, 7], [0, 4, 2], [2, 4, 6], [1, 3, 5], [3, 7, 5]], np.int64)
    return corners, faces


def _space_triangles(world: np.ndarray, faces: np.ndarray) -> list[list[list[float]]]:
    """Footprint of a space: its downward-facing triangles projected on the floor plane (world x, z)."""
    tri = world[faces]
    normal_y = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])[:, 1]
    low = tri[:, :, 1].max(axis=1) <= world[:, 1].min() + 1e-3
    keep = (normal_y < 0) & low
    return np.round(tri[keep][:, :, [0, 2]], 4).tolist()


def _shapes(f, elements: list, threads: int, progress: bool, label: str):
    """``(element, local vertices (N, 3), faces (M, 3), 4x4 placement)`` for elements with body geometry."""
    import ifcopenshell.geom
    import ifcopenshell.util.shape as us

    if not elements:
        return
    settings = ifcopenshell.geom.settings()
    it = ifcopenshell.geom.iterator(settings, f, max(1, threads), include=elements)
    if not it.initialize():
        return
    with tqdm(total=len(elements), desc=label, unit="element", disable=not progress, leave=False) as bar:
        while True:
            shape = it.get()
            verts = np.asarray(us.get_vertices(shape.geometry), np.float64).reshape(-1, 3)
            faces = np.asarray(us.get_faces(shape.geometry), np.int64).reshape(-1, 3)
            yield f.by_id(shape.id), verts, faces, np.asarray(us.get_shape_matrix(shape), np.float64)
            bar.update(1)
            if not it.next():
                break


def import_ifc(model: str | os.PathLike, out: str | os.PathLike, preset: str = "mp3d", progress: bool = True,
               overwrite: bool = False, threads: int = 1) -> Path:
    """Turn an IFC model into a labelled GLB scene (+ levels, rooms and report sidecars); return the GLB path.

    Outputs made from the same model bytes and settings are kept; outputs of another model or settings are
    refused unless ``overwrite``.
    """
    t0 = time.perf_counter()
    model, out = Path(model), Path(out)
    if out.suffix.lower() != ".glb":
        raise SomgenError(out, "the output scene must be a .glb file", "name the output <scene>.glb")
    side = sidecar_paths(out)
    if model.exists():
        model = regular_file(model, "IFC file", "give the path of an .ifc file")  # before reading: no FIFO
    fingerprint = {"format": FORMAT_VERSION, "model_sha256": file_sha256(model) if model.is_file() else None,
                   "preset": preset}
    if out.is_file() and side["report"].is_file() and not overwrite:
        try:
            old = json.loads(side["report"].read_text(encoding="utf-8")).get("fingerprint")
        except (OSError, ValueError):
            old = None
        if old == fingerprint:
            log.info("%s was made from the same model and settings; skipped", out)
            return out
        changed = sorted(k for k in fingerprint if not isinstance(old, dict) or old.get(k) != fingerprint[k])
        raise SomgenError(out, f"exists, made from another {' and '.join(changed) or 'import'}",
                          "pass overwrite=True to import again", ("overwrite",))
    f = _open(model)
    import ifcopenshell.util.unit as uu

    scale = float(uu.calculate_unit_scale(f))
    mapper = LabelMapper(preset)
    schema = str(f.schema)
    import ifcopenshell.ifcopenshell_wrapper as wrapper

    decl_schema = wrapper.schema_by_name(schema)
    storeys = _storeys(f, scale)
    storey_index = {s["id"]: k for k, s in enumerate(storeys)}
    kept: list = []
    dropped: dict[str, int] = {}
    unknown: list[dict[str, Any]] = []
    per_entity: dict[str, int] = {}
    how_counts: dict[str, int] = {}
    classes: dict[int, tuple[str, str]] = {}
    for el in f.by_type("IfcProduct"):
        if el.is_a("IfcSpatialStructureElement") and not el.is_a("IfcSpace"):
            continue
        if el.Representation is None:
            continue
        cls, how = classify(el, decl_schema, mapper)
        if how == "drop":
            dropped[el.is_a()] = dropped.get(el.is_a(), 0) + 1
            continue
        per_entity[el.is_a()] = per_entity.get(el.is_a(), 0) + 1
        how_counts[how] = how_counts.get(how, 0) + 1
        if cls is None:
            unknown.append({"id": el.GlobalId, "entity": el.is_a(), "names": _names(el)})
            cls = "unlabeled"
        classes[el.id()] = (cls, how)
        kept.append(el)
    spaces = f.by_type("IfcSpace")
    nodes: list[_Node] = []
    pieces: list[dict[str, Any]] = []
    floor_tops: dict[int, list[float]] = {}
    for el, local, faces, matrix in _shapes(f, kept, threads, progress, f"import {model.name}"):
        cls, how = classes[el.id()]
        storey = _storey_of(el, storey_index)
        world_z = local @ matrix[:3, :3].T + matrix[:3, 3]
        bottom = float(world_z[:, 2].min()) if len(world_z) else 0.0
        floor_z = storeys[storey]["elevation"] if storey is not None else 0.0
        opened = cls == "door" or (cls == "window" and bottom - floor_z <= WALK_THROUGH_SILL
                                   and float(np.ptp(world_z[:, 2])) >= WALK_THROUGH_HEIGHT)
        if opened and len(local):
            leaf, faces = _open_leaf(local)
            world_z = leaf @ matrix[:3, :3].T + matrix[:3, 3]
        if cls == "floor" and storey is not None and len(world_z):
            floor_tops.setdefault(storey, []).append(float(world_z[:, 2].max()))
        world = z_up_to_y_up(world_z)
        name = (el.Name or "").replace("|", "/").strip()
        node = f"{name} | {cls} | {len(nodes)}" if name else f"{cls} | {len(nodes)}"
        if cls != "unlabeled" and mapper.resolve(node) != mapper.resolve(cls.replace("_", " ")):
            node = f"{cls} | {len(nodes)}"
        colour = np.array([200, 200, 200, 255], np.uint8)
        nodes.append(_Node(node, world, faces, np.broadcast_to(colour, (len(world), 4))))
        lo, hi = (world.min(axis=0), world.max(axis=0)) if len(world) else (np.zeros(3), np.zeros(3))
        pieces.append({"node": node, "guid": el.GlobalId, "entity": el.is_a(), "name": el.Name, "class": cls,
                       "how": how, "storey": storey, "open": bool(opened),
                       "box_min": np.round(lo, 3).tolist(), "box_max": np.round(hi, 3).tolist()})
    if not nodes:
        raise SomgenError(model, "the model has no physical elements with body geometry",
                          "export the model with its 3D body representations")
    rooms = []
    for sp, local, faces, matrix in _shapes(f, spaces, threads, False, "spaces"):
        world = z_up_to_y_up(local @ matrix[:3, :3].T + matrix[:3, 3])
        rooms.append({"name": sp.LongName or sp.Name or "", "number": sp.Name or "", "guid": sp.GlobalId,
                      "storey": _storey_of(sp, storey_index), "triangles_xz": _space_triangles(world, faces)})
    used = sorted({p["storey"] for p in pieces if p["storey"] is not None})
    levels: list[dict[str, Any]] = []
    for k in used:
        tops = [t for t in floor_tops.get(k, []) if abs(t - storeys[k]["elevation"]) <= 0.5]
        floor_y = float(np.median(tops)) if tops else storeys[k]["elevation"]
        levels.append({"index": len(levels), "name": storeys[k]["name"], "id": storeys[k]["guid"],
                       "floor_y": round(floor_y, 4)})
    for a, b in zip(levels, levels[1:]):
        a["top_y"] = b["floor_y"]
    if levels:  # the top storey reaches up to its highest element (its roof)
        tops = [p["box_max"][1] for p in pieces if p["storey"] == used[-1]]
        levels[-1]["top_y"] = round(max([levels[-1]["floor_y"] + 1.0, *tops]), 4)
    for r in rooms:
        r["level"] = next((lv["index"] for lv, k in zip(levels, used) if k == r["storey"]), None)
    per_class: dict[str, int] = {}
    for p in pieces:
        per_class[p["class"]] = per_class.get(p["class"], 0) + 1
    labelled = sum(1 for p in pieces if p["class"] != "unlabeled")
    report = {
        "source": str(model), "schema": schema, "glb": out.name, "fingerprint": fingerprint,
        "unit_scale_m": scale, "counts": {"elements": len(pieces), "labelled": labelled, "spaces": len(rooms),
                                          "storeys": len(storeys), "levels": len(levels)},
        "labelled_share": round(labelled / len(pieces), 4), "how": dict(sorted(how_counts.items())),
        "per_entity": dict(sorted(per_entity.items())), "per_class": dict(sorted(per_class.items())),
        "dropped": dict(sorted(dropped.items())), "unknown": unknown,
        "storeys": [{k: v for k, v in s.items() if k != "id"} for s in storeys], "elements": pieces,
    }
    if unknown:
        log.warning("%s: %d of %d elements have no class (%s); see %s", model, len(unknown), len(pieces),
                    ", ".join(sorted({u['entity'] for u in unknown})[:5]), side["report"].name)
    _write_glb(nodes, out)
    write_text_atomic(side["levels"], json.dumps({"levels": levels}, indent=1))
    write_text_atomic(side["rooms"], json.dumps({"rooms": rooms}, indent=1))
    report["seconds"] = round(time.perf_counter() - t0, 3)
    write_text_atomic(side["report"], json.dumps(report, indent=1))
    return out
