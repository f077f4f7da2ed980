"""Writers of tiny scenes in every form somgen reads (named-node GLB, MP3D, HM3D, label PLY), for the scene tests."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

# A room 6 x 4 m (x 0..6, z 0..4) with 0.1 m walls 2.5 m high, a floor slab, a table and a bed:
# (label, mpcat40 name, lo corner, hi corner), world frame (+Y up).
ROOM = [
    ("floor_0", "floor", (0.0, -0.1, 0.0), (6.0, 0.0, 4.0)),
    ("wall_1", "wall", (-0.1, 0.0, -0.1), (6.1, 2.5, 0.0)),
    ("wall_2", "wall", (-0.1, 0.0, 4.0), (6.1, 2.5, 4.1)),
    ("wall_3", "wall", (-0.1, 0.0, 0.0), (0.0, 2.5, 4.0)),
    ("wall_4", "wall", (6.0, 0.0, 0.0), (6.1, 2.5, 4.0)),
    ("table_5", "table", (2.0, 0.0, 1.0), (3.0, 0.75, 2.0)),
    ("bed_6", "bed", (4.0, 0.0, 2.0), (5.6, 0.5, 3.9)),
]


def box(lo, hi) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and outward-facing triangles of an axis-aligned box."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    b = trimesh.creation.box(extents=hi - lo)
    b.apply_translation((lo + hi) / 2)
    return np.asarray(b.vertices), np.asarray(b.faces)


def merged(boxes) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One mesh of all boxes: vertices, faces and the box index of each face."""
    vs, fs, ids, off = [], [], [], 0
    for k, (_, _, lo, hi) in enumerate(boxes):
        v, f = box(lo, hi)
        vs.append(v), fs.append(f + off), ids.append(np.full(len(f), k))
        off += len(v)
    return np.concatenate(vs), np.concatenate(fs), np.concatenate(ids)


def y_to_z(v: np.ndarray) -> np.ndarray:
    """World (+Y up) -> Z-up file frame, the inverse of Habitat's (x, y, z) -> (x, z, -y)."""
    return np.stack([v[:, 0], -v[:, 2], v[:, 1]], axis=1)


def named_glb(path: Path, boxes, transform_offset=(0.0, 0.0, 0.0), materials: dict | None = None) -> Path:
    """A Y-up GLB with one node per box named by its label; boxes are built at the origin and placed by the node transform."""
    scene = trimesh.Scene()
    for name, _, lo, hi in boxes:
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        b = trimesh.creation.box(extents=hi - lo)
        if materials and name in materials:
            b.visual = trimesh.visual.TextureVisuals(material=trimesh.visual.material.PBRMaterial(name=materials[name]))
        t = trimesh.transformations.translation_matrix((lo + hi) / 2 + np.asarray(transform_offset))
        scene.add_geometry(b, node_name=name, geom_name=f"mesh_{name}", transform=t)
    scene.export(path)
    return path


def write_ply(path: Path, vertices: np.ndarray, faces: np.ndarray, face_props: dict, comments=(), ascii=False) -> Path:
    """A triangle PLY with int per-face properties (binary little-endian or ASCII) and header comments."""
    vertices = np.asarray(vertices, "<f4")
    faces = np.asarray(faces, "<i4")
    head = ["ply", f"format {'ascii' if ascii else 'binary_little_endian'} 1.0"]
    head += [f"comment {c}" for c in comments]
    head += [f"element vertex {len(vertices)}", "property float x", "property float y", "property float z",
             f"element face {len(faces)}", "property list uchar int vertex_indices"]
    head += [f"property int {k}" for k in face_props]
    head.append("end_header")
    if ascii:
        lines = [" ".join(f"{x:.6f}" for x in v) for v in vertices]
        props = np.stack([np.asarray(v) for v in face_props.values()], axis=1) if face_props else np.zeros((len(faces), 0), int)
        lines += [" ".join(["3", *map(str, f), *map(str, p)]) for f, p in zip(faces, props)]
        path.write_text("\n".join(head + lines) + "\n")
        return path
    fdt = np.dtype([("n", "u1"), ("v", "<i4", (3,))] + [(k, "<i4") for k in face_props])
    f = np.empty(len(faces), fdt)
    f["n"], f["v"] = 3, faces
    for k, v in face_props.items():
        f[k] = v
    path.write_bytes(("\n".join(head) + "\n").encode() + vertices.tobytes() + f.tobytes())
    return path


def box_quads(lo, hi) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and the six outward-facing quads ``(6, 4)`` of an axis-aligned box."""
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    v = np.array([[x, y, z] for x in (x0, x1) for y in (y0, y1) for z in (z0, z1)], float)  # index 4x + 2y + z
    q = np.array([[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]])
    return v, q


def write_polygon_ply(path: Path, vertices: np.ndarray, polygons, face_props: dict, ascii=False) -> Path:
    """A PLY of polygons of any corner counts (ragged list) with int per-face properties."""
    vertices = np.asarray(vertices, "<f4")
    head = ["ply", f"format {'ascii' if ascii else 'binary_little_endian'} 1.0",
            f"element vertex {len(vertices)}", "property float x", "property float y", "property float z",
            f"element face {len(polygons)}", "property list uchar int vertex_indices"]
    head += [f"property int {k}" for k in face_props] + ["end_header"]
    props = [[int(v[i]) for v in face_props.values()] for i in range(len(polygons))]
    if ascii:
        lines = [" ".join(f"{x:.6f}" for x in v) for v in vertices]
        lines += [" ".join(map(str, [len(f), *f, *pr])) for f, pr in zip(polygons, props)]
        path.write_text("\n".join(head + lines) + "\n")
        return path
    body = b"".join(np.array([len(f)], "u1").tobytes() + np.asarray(f, "<i4").tobytes() + np.asarray(pr, "<i4").tobytes()
                    for f, pr in zip(polygons, props))
    path.write_bytes(("\n".join(head) + "\n").encode() + vertices.tobytes() + body)
    return path


def write_house(path: Path, categories, objects, levels=(), segments=()) -> Path:
    """A minimal ``.house``: C (raw, mpcat40 index, mpcat40 name), O (object -> category), L (Z-up boxes), E (segment id -> object)."""
    lines = ["ASCII 1.1", "H name label 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0"]
    for k, (lo, hi) in enumerate(levels):
        lines.append(f"L {k} 1 level 0 0 0 {lo[0]} {lo[1]} {lo[2]} {hi[0]} {hi[1]} {hi[2]} 0 0 0 0 0")
    for k, (raw, idx, name) in enumerate(categories):
        lines.append(f"C {k} {k + 1} {raw.replace(' ', '#')} {idx} {name} 0 0 0 0 0")
    for oid, cat in objects:
        lines.append(f"O {oid} 0 {cat} 0 0 0 1 0 0 0 1 0 1 1 1 0 0 0 0 0 0 0 0")
    for k, (seg_id, oid) in enumerate(segments):
        lines.append(f"E {k} {oid} {seg_id} 1.0 0 0 0 0 0 0 1 1 1 0 0 0 0 0")
    path.write_text("\n".join(lines) + "\n")
    return path


def hm3d_glb(path: Path, vertices: np.ndarray, faces: np.ndarray, vertex_rgb: np.ndarray) -> Path:
    """A single-mesh GLB whose vertices carry the given RGB colours."""
    rgba = np.concatenate([vertex_rgb, np.full((len(vertex_rgb), 1), 255)], axis=1).astype(np.uint8)
    mesh = trimesh.Trimesh(vertices, faces, vertex_colors=rgba, process=False)
    trimesh.Scene(mesh).export(path)
    return path


def write_all_forms(folder: Path, boxes, name="room") -> dict[str, Path]:
    """The same boxes as a named-node GLB, an MP3D scan (Z-up) and an HM3D scene (Z-up)."""
    folder.mkdir(parents=True, exist_ok=True)
    glb = named_glb(folder / f"{name}.glb", boxes)
    v, f, ids = merged(boxes)
    cats = sorted({c for _, c, _, _ in boxes})
    mp = folder / "mp3d"
    mp.mkdir(exist_ok=True)
    from somgen.scene.plylabels import mpcat40_names

    idx = {n: i for i, n in enumerate(mpcat40_names())}
    write_ply(mp / f"{name}_semantic.ply", y_to_z(v), f, {"object_id": ids})
    write_house(mp / f"{name}.house", [(c, idx[c], c) for c in cats],
                [(k, cats.index(c)) for k, (_, c, _, _) in enumerate(boxes)])
    hm = folder / "hm3d"
    hm.mkdir(exist_ok=True)
    colours = np.array([[(k * 37) % 256, (k * 91 + 7) % 256, 200] for k in range(len(boxes))])
    vid = np.zeros(len(v), int)
    vid[f.ravel()] = np.repeat(ids, 3)
    hm3d_glb(hm / f"{name}.semantic.glb", y_to_z(v), f, colours[vid])
    lines = ["HM3D Semantic Annotations"] + [f'{k + 1},{"%02X%02X%02X" % tuple(colours[k])},"{c}",0'
                                             for k, (_, c, _, _) in enumerate(boxes)]
    (hm / f"{name}.semantic.txt").write_text("\n".join(lines) + "\n")
    return {"glb": glb, "mp3d": mp / f"{name}_semantic.ply", "hm3d": hm / f"{name}.semantic.glb"}


def labelled(boxes, path: str = "scene.glb"):
    """A LabelledMesh of (label, mpcat40 class, lo, hi) boxes, one instance each, as a loader would return it."""
    from somgen import load_preset
    from somgen.scene.mesh import LabelledMesh

    preset = load_preset("mp3d")
    v, f, ids = merged(boxes)
    classes = np.array([preset.index(c or "unlabeled") for _, c, _, _ in boxes])[ids]
    mesh = LabelledMesh(v, f, classes, ids, preset)
    mesh.report = {"path": path, "form": "test"}
    return mesh
