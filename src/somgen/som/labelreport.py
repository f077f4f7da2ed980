"""Loud labelling: one line per scene saying how much of it no label rule could name, and ``--strict-labels``.

The line (stderr: a warning when anything is unknown, else information that ``--quiet`` hides) gives the unknown share of triangles and of surface area and the most
frequent unknown raw names; the build report's ``labels`` holds the same figures, every unknown name,
the classes decided by material names alone and the material names refused (a structural class from
a material: see :mod:`somgen.scene.gltf`), and the nodes dropped by ``--exclude`` or as non-physical.
"""
from __future__ import annotations

import logging

from ..errors import SomgenError, first_of
from ..scene.floors import face_geometry
from ..scene.mesh import LabelledMesh

log = logging.getLogger("somgen")
TOP = 5


def label_figures(mesh: LabelledMesh) -> dict:
    """Unknown faces and area (counts and shares), unknown names by faces, and the loader's label notes."""
    unknown = mesh.face_class == mesh.preset.unknown_index
    areas = face_geometry(mesh).areas
    total = float(areas.sum())
    names = mesh.report.get("unknown_labels", {})
    return {
        "unknown_faces": int(unknown.sum()), "faces": int(len(unknown)),
        "unknown_face_share": round(float(unknown.mean()) if len(unknown) else 0.0, 4),
        "unknown_area_m2": round(float(areas[unknown].sum()), 3),
        "unknown_area_share": round(float(areas[unknown].sum()) / total if total > 0 else 0.0, 4),
        "unknown_names": dict(names),
        "material_labels": mesh.report.get("material_labels", {}),
        "material_refused": mesh.report.get("material_refused", {}),
        "excluded_nodes": mesh.report.get("excluded_nodes", {}),
    }


def summary_line(name: str, fig: dict) -> str:
    """The one-line label summary of a scene."""
    unknown = sorted(fig["unknown_names"].items(), key=lambda kv: (-kv[1], kv[0]))
    line = (f"{name}: labels: {fig['unknown_faces']} of {fig['faces']} triangles unknown "
            f"({100 * fig['unknown_face_share']:.1f}% of triangles, {100 * fig['unknown_area_share']:.1f}% of area)")
    if unknown:
        line += "; top unknown: " + first_of([f"{n!r} ({k})" for n, k in unknown], TOP, ", ")
    if fig["material_labels"]:
        line += f"; {len(fig['material_labels'])} node(s) labelled by material only"
    if fig["material_refused"]:
        line += f"; {len(fig['material_refused'])} material name(s) not trusted for floor/wall/ceiling"
    if fig["excluded_nodes"]:
        line += f"; {len(fig['excluded_nodes'])} node(s) excluded"
    return line


def report_labels(mesh: LabelledMesh, name: str, strict: bool = False) -> dict:
    """Log the summary line of ``mesh``; raise SomgenError under ``strict`` when any triangle is unknown."""
    fig = label_figures(mesh)
    line = summary_line(name, fig)
    if strict and fig["unknown_faces"]:
        top = ", ".join(list(fig["unknown_names"])[:TOP])
        raise SomgenError(mesh.report.get("path"), f"{fig['unknown_faces']} triangles have unknown labels ({top})",
                          "map them with `labels` rules (pattern -> class), drop them with `exclude`, "
                          "or leave out strict_labels=True", ("labels", "exclude", "strict_labels"))
    (log.warning if fig["unknown_faces"] else log.info)("%s", line)
    return fig
