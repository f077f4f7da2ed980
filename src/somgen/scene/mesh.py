"""`LabelledMesh`: triangles in the world frame with a class and an instance per face.

Every scene loader returns one; everything after loading (floors, navigable area, captures) reads only
this. World frame = Habitat's: metres, +Y up (DESIGN.md).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..presets import Preset

def z_up_to_y_up(vertices: np.ndarray) -> np.ndarray:
    """Bring Z-up coordinates into the world frame: ``(x, y, z) -> (x, z, -y)``, the rule Habitat applies to MP3D."""
    v = np.asarray(vertices, dtype=np.float64)
    return np.stack([v[:, 0], v[:, 2], -v[:, 1]], axis=1)


@dataclass
class Level:
    """A storey known from the source (e.g. a ``.house`` L record), in world Y."""

    index: int
    floor_y: float
    top_y: float | None = None
    label: str = ""


@dataclass
class LabelledMesh:
    """A scene ready for mapping.

    Attributes:
        vertices: ``(N, 3)`` float64, world frame (+Y up, metres).
        faces: ``(M, 3)`` int64 vertex indices.
        face_class: ``(M,)`` int32 preset class index per face.
        face_instance: ``(M,)`` int32 object instance per face (-1 for none), unique across the scene.
        preset: the class list the indices refer to.
        levels: storeys given by the source, if any (else floors are found from geometry).
        instance_names: instance id -> raw source label, for reports.
        report: loader facts for the build report (form detected, unknown labels, files read...).
    """

    vertices: np.ndarray
    faces: np.ndarray
    face_class: np.ndarray
    face_instance: np.ndarray
    preset: Preset
    levels: list[Level] = field(default_factory=list)
    instance_names: dict[int, str] = field(default_factory=dict)
    report: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.vertices = np.asarray(self.vertices, dtype=np.float64).reshape(-1, 3)
        self.faces = np.asarray(self.faces, dtype=np.int64).reshape(-1, 3)
        self.face_class = np.asarray(self.face_class, dtype=np.int32).reshape(-1)
        self.face_instance = np.asarray(self.face_instance, dtype=np.int32).reshape(-1)
        m = len(self.faces)
        if len(self.face_class) != m or len(self.face_instance) != m:
            raise ValueError(f"face_class/face_instance must have one entry per face ({m})")

    @property
    def triangles(self) -> np.ndarray:
        """``(M, 3, 3)`` triangle corner coordinates."""
        return self.vertices[self.faces]

    @property
    def bounds(self) -> np.ndarray:
        """``(2, 3)`` min and max corners."""
        return np.stack([self.vertices.min(axis=0), self.vertices.max(axis=0)])

    def face_counts(self) -> dict[str, int]:
        """Number of faces per class name (classes with at least one face)."""
        counts = np.bincount(self.face_class, minlength=len(self.preset))
        return {self.preset.names[i]: int(n) for i, n in enumerate(counts) if n}
