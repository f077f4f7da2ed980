"""Habitat's Gibson semantics: ``<scan>_semantic.ply`` (per-face ``object_id``) + ``<scan>.scn`` (3DSceneGraph JSON).

Follows habitat-sim's own reader and writer of this form:
- ``src/esp/scene/GibsonSemanticScene.cpp`` (``SemanticScene::loadGibsonHouse``) reads the ``.scn`` JSON's
  ``objects`` list; each object's ``id`` (int, at most 10000) is its instance index and ``class_`` its
  category name (categories are numbered in order of first appearance). ``location``/``size`` give a box
  that somgen does not need.
- ``tools/gen_gibson_semantics.sh`` makes the ``.scn`` with ``tools/npz2scn.py`` (``{"objects": [...],
  "rooms": [...]}`` from the 3DSceneGraph ``.npz``) and the semantic mesh with ``datatool
  create_gibson_semantic_mesh`` (``src/utils/datatool/Datatool.cpp``): a binary PLY whose vertices are the
  Gibson ``mesh.obj``'s rotated to Z-up (the frame of the ``.glb``) and whose *faces* carry a ``ushort
  object_id`` from ``object_inst_segmentation`` (``tools/npz2ids.py``).

A face's class is its object's ``class_`` through the :class:`~somgen.labels.LabelMapper`; id 0 and ids
with no object in the ``.scn`` (3DSceneGraph annotates objects only: walls, floors and ceilings carry 0)
get no label and are counted under ``(no label)``. Both files are Z-up, brought to the world frame by
``(x, y, z) -> (x, z, -y)`` like MP3D.
"""
from __future__ import annotations

import json
import os
from typing import TYPE_CHECKING

from ..errors import SomgenError
from .assemble import require_file
from .mesh import LabelledMesh
from .mp3d import object_id_mesh

if TYPE_CHECKING:
    from ..labels import LabelRules, PresetArg

#: habitat-sim's ``kMaxIds``: objects with a larger id are skipped (logged as an error there).
MAX_IDS = 10000


def parse_scn(path: str | os.PathLike) -> dict[int, str]:
    """``object id -> class_`` of a 3DSceneGraph ``.scn`` (habitat-sim's ``loadGibsonHouse``)."""
    p = require_file(path, "Gibson .scn file")
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
        objects = data["objects"]
        out = {int(o["id"]): str(o["class_"]) for o in objects if int(o["id"]) <= MAX_IDS}
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise SomgenError(p, f"not a 3DSceneGraph .scn ({exc.__class__.__name__}: {exc})".replace("\n", " ")[:300],
                          'give the scan\'s .scn: {"objects": [{"id": 1, "class_": "chair", ...}]}') from None
    return out


def load_gibson(ply: str | os.PathLike, scn: str | os.PathLike, preset: PresetArg = "gibson", labels: LabelRules = None,
                up: str | None = None) -> LabelledMesh:
    """Load a Gibson scan from its habitat semantic PLY and ``.scn`` (see the module docstring)."""
    up = up or "z"
    return object_id_mesh(ply, scn, "gibson", parse_scn(scn), None, preset, labels, up,
                          "give habitat's Gibson <scan>_semantic.ply (tools/gen_gibson_semantics.sh)")
