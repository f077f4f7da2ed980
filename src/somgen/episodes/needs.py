"""What a paper split needs: its scans, floors and episodes, the files of each scan, which are present.

``split_needs`` backs ``somgen splits show``. Files are looked for in habitat's layout under a scenes
folder (``data/scene_datasets``): ``mp3d/<scan>/<scan>{.glb,_semantic.ply,.house,.navmesh}`` for MP3D
and ``gibson/<scan>{.glb,_semantic.ply,.scn,.navmesh}`` for Gibson (``build-som`` reads the semantic PLY
and the ``.house``/``.scn``; habitat renders the ``.glb`` and walks the ``.navmesh``). SOMs are looked
for as ``<soms>/<scan>/floor_<k>/som.h5`` with ``k`` the paper's floor through the floor map
(:mod:`somgen.episodes.floormap`).
"""
from __future__ import annotations

import os
from pathlib import Path

from .floormap import som_floor
from .splits import load_split

#: Per dataset: (file pattern under the scenes folder, which step needs it).
SCAN_FILES: dict[str, tuple[tuple[str, str], ...]] = {
    "mp3d": (("mp3d/{scan}/{scan}.glb", "habitat"), ("mp3d/{scan}/{scan}_semantic.ply", "build-som"),
             ("mp3d/{scan}/{scan}.house", "build-som"), ("mp3d/{scan}/{scan}.navmesh", "habitat")),
    "gibson": (("gibson/{scan}.glb", "habitat"), ("gibson/{scan}_semantic.ply", "build-som"),
               ("gibson/{scan}.scn", "build-som"), ("gibson/{scan}.navmesh", "habitat")),
}


def split_needs(split: str, scenes: str | os.PathLike | None = None, soms: str | os.PathLike | None = None,
                floor_map: dict[str, dict[int, int]] | None = None) -> dict:
    """The split's table with, per scan, the files it needs and (given folders) which are missing.

    Returns ``{"split", "dataset", "scans": [{"scan", "floors", "episodes", "files": [{"path", "for",
    "present"}], "soms": [{"floor", "som_floor", "path", "present"}]}], "totals", "missing_files",
    "missing_soms"}``; ``present`` is None where no folder was given.
    """
    spec = load_split(split)
    rows, missing_files, missing_soms = [], 0, 0
    for s in spec.scans:
        files = []
        for pattern, step in SCAN_FILES[spec.dataset]:
            rel = pattern.format(scan=s.scan)
            present = None if scenes is None else (Path(scenes) / rel).is_file()
            missing_files += present is False
            files.append({"path": rel, "for": step, "present": present})
        floors = []
        for f in s.floors:
            k = som_floor(floor_map, s.scan, f)
            rel = f"{s.scan}/floor_{k}/som.h5"
            present = None if soms is None else (Path(soms) / rel).is_file()
            missing_soms += present is False
            floors.append({"floor": f, "som_floor": k, "path": rel, "present": present})
        rows.append({"scan": s.scan, "floors": list(s.floors), "episodes": s.episodes, "files": files, "soms": floors})
    return {"split": spec.name, "dataset": spec.dataset, "scans": rows,
            "totals": {"scans": len(spec.scans), "floors": spec.num_floors, "episodes": spec.num_episodes},
            "missing_files": missing_files if scenes is not None else None,
            "missing_soms": missing_soms if soms is not None else None}


def format_needs(needs: dict) -> str:
    """``split_needs`` as text: one line per scan, then every missing file and SOM."""
    totals = needs["totals"]
    head = f"{needs['split']} ({needs['dataset']}): {totals['scans']} scans, {totals['floors']} floors, "
    lines = [head + f"{totals['episodes']} episodes"]
    width = max(len(r["scan"]) for r in needs["scans"])
    def mark(items: list[dict]) -> str:
        return "" if items[0]["present"] is None else f"{sum(1 for i in items if i['present'])}/{len(items)}"

    for r in needs["scans"]:
        files, soms = mark(r["files"]), mark(r["soms"])
        mapped = ["" if x["floor"] == x["som_floor"] else f"(->{x['som_floor']})" for x in r["soms"]]
        floors = ",".join(f"{x['floor']}{m}" for x, m in zip(r["soms"], mapped))
        lines.append(f"  {r['scan']:<{width}}  floors {floors:<14} episodes {r['episodes']:>6}"
                     + (f"  files {files}" if files else "") + (f"  soms {soms}" if soms else ""))
    for r in needs["scans"]:
        lines += [f"  missing file: {f['path']} (for {f['for']})" for f in r["files"] if f["present"] is False]
        lines += [f"  missing SOM: {x['path']} (paper floor {x['floor']})" for x in r["soms"] if x["present"] is False]
    if needs["missing_files"] is not None:
        lines.append(f"{needs['missing_files']} file(s) missing")
    if needs["missing_soms"] is not None:
        lines.append(f"{needs['missing_soms']} SOM(s) missing")
    return "\n".join(lines)
