"""IFC import: a two-storey house written in code with ifcopenshell's own API, in IFC4 and IFC2X3.

What must hold: no space or opening geometry in the scene, every doorway navigable, every furnishing element
labelled with its class, two floors from the two storeys, units handled, and the pipeline runs to evaluate.
"""
from __future__ import annotations

import json
import sys

import numpy as np
import pytest
import scipy.ndimage as ndi
import trimesh

import ifcopenshell  # noqa: E402,F401  (the extra somgen[ifc]; make test installs it)

from cli_helpers import run_cli  # noqa: E402
from somgen import build_som, make_episodes, manipulate, run_agent  # noqa: E402
from somgen.errors import SomgenError  # noqa: E402
from somgen.evaluation.run import evaluate  # noqa: E402
from somgen.labels import LabelMapper  # noqa: E402
from somgen.scene.ifc import import_ifc, rule_for, sidecar_paths  # noqa: E402
from somgen.scene.ifc.fixture import DOORS, HOUSE_TRUTH, ROOMS, write_ifc_house  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


@pytest.fixture(scope="module", params=["IFC4", "IFC2X3"])
def imported(request, tmp_path_factory):
    root = tmp_path_factory.mktemp(request.param.lower())
    model = write_ifc_house(root / "house.ifc", schema=request.param)
    glb = import_ifc(model, root / "scene" / "house.glb", progress=False)
    side = sidecar_paths(glb)
    report = json.loads(side["report"].read_text(encoding="utf-8"))
    return root, model, glb, report, side


@pytest.fixture(scope="module")
def soms(imported):
    root, _, glb, _, _ = imported
    return build_som(glb, root / "soms", progress=False, lattice_step=0.5, width=96, height=96)


def test_schema_and_units_are_read(imported):
    _, model, _, report, _ = imported
    assert report["schema"] in ("IFC4", "IFC2X3")
    assert report["unit_scale_m"] == pytest.approx(0.001)  # the fixture is in millimetres


def test_no_space_or_opening_geometry(imported):
    _, _, glb, report, _ = imported
    assert report["dropped"] == {"IfcOpeningElement": 7, "IfcSpace": 4}
    scene = trimesh.load(glb, force="scene")
    names = list(scene.graph.nodes_geometry)
    assert len(names) == report["counts"]["elements"] == 32
    assert not any(e["entity"] in ("IfcSpace", "IfcOpeningElement") for e in report["elements"])
    # the space boxes stood 0..2.5 m over each room: straight up from the living room's floor a ray meets only
    # the upper slab (2.8..3.0 m) and the roof (6.0..6.2 m), no space top at 2.5 m
    mesh = trimesh.util.concatenate([scene.geometry[g] for g in scene.geometry])
    hits = mesh.ray.intersects_location([[2.5, 0.5, -3.0]], [[0, 1, 0]])[0]
    assert sorted(np.round(hits[:, 1], 3)) == [2.8, 3.0, 6.0, 6.2]


def test_every_furnishing_element_labelled_with_its_class(imported):
    _, _, _, report, _ = imported
    by_name = {e["name"]: e for e in report["elements"]}
    for piece in HOUSE_TRUTH:
        assert by_name[piece.name]["class"] == piece.expected, piece
    assert report["labelled_share"] == 1.0 and report["unknown"] == []
    classes = {e["entity"]: e["class"] for e in report["elements"]}
    assert classes["IfcWall"] == "wall" and classes["IfcStair"] == "stairs"
    slabs = sorted(e["class"] for e in report["elements"] if e["entity"] == "IfcSlab")
    assert slabs == ["ceiling", "floor", "floor"]  # base slab + upper floor slab + the roof slab
    # the GLB's node names resolve to the same classes when build-som reads them back
    mapper = LabelMapper("mp3d")
    for e in report["elements"]:
        assert mapper.preset.names[mapper(e["node"])] == e["class"], e["node"]


def test_two_floors_from_the_two_storeys(imported, soms):
    _, _, _, _, side = imported
    levels = json.loads(side["levels"].read_text(encoding="utf-8"))["levels"]
    assert [lv["name"] for lv in levels] == ["Erdgeschoss", "Obergeschoss"]
    assert [lv["floor_y"] for lv in levels] == pytest.approx([0.0, 3.0])
    assert [int(s.meta["floor_index"]) for s in soms] == [0, 1]
    assert [float(s.meta["floor_height"]) for s in soms] == pytest.approx([0.0, 3.0], abs=0.02)


def test_rooms_sidecar_has_the_spaces(imported):
    _, _, _, _, side = imported
    rooms = json.loads(side["rooms"].read_text(encoding="utf-8"))["rooms"]
    assert sorted(r["name"] for r in rooms) == sorted(r[1] for r in ROOMS)
    for storey, name, x0, y0, x1, y1 in ROOMS:
        room = next(r for r in rooms if r["name"] == name)
        assert room["level"] == storey
        tri = np.asarray(room["triangles_xz"])
        area = 0.5 * np.abs(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])).sum()
        assert area == pytest.approx((x1 - x0) * (y1 - y0), rel=1e-6)


def test_every_interior_doorway_is_navigable(imported, soms):
    """Cells 0.4 m either side of each interior door lie in one navigable component (IFC y -> world -z)."""
    for storey, x, y, width in DOORS:
        if y == 0.0:
            continue  # the front door leads outside, where there is no floor
        som = soms[storey]
        labels, _ = ndi.label(som.navigable)
        a = som.grid.world_to_cell(x - 0.4, -y)
        b = som.grid.world_to_cell(x + 0.4, -y)
        la, lb = labels[int(a[0]), int(a[1])], labels[int(b[0]), int(b[1])]
        assert la != 0 and la == lb, (storey, x, y)


def test_furniture_appears_in_the_soms(imported, soms):
    for piece in HOUSE_TRUTH:
        if piece.h < 0.3 or piece.expected in ("toilet",):
            continue
        som = soms[piece.storey]
        inset = 0.1 if piece.h <= 1.5 else 0.0  # a piece taller than the band shows only its sides
        (r0, c0), (r1, c1) = (som.grid.world_to_cell(piece.x + inset, -(piece.y + piece.d - inset)),
                              som.grid.world_to_cell(piece.x + piece.w - inset, -(piece.y + inset)))
        box = som.channel(piece.expected)[int(min(r0, r1)):int(max(r0, r1)) + 1, int(min(c0, c1)):int(max(c0, c1)) + 1]
        assert (box >= 0.5).mean() >= (0.3 if inset else 0.05), piece


def test_metres_and_millimetres_give_the_same_scene(tmp_path):
    mm = import_ifc(write_ifc_house(tmp_path / "mm.ifc"), tmp_path / "mm.glb", progress=False)
    m = import_ifc(write_ifc_house(tmp_path / "m.ifc", unit="m"), tmp_path / "m.glb", progress=False)
    a = json.loads(sidecar_paths(mm)["report"].read_text())
    b = json.loads(sidecar_paths(m)["report"].read_text())
    assert b["unit_scale_m"] == 1.0
    assert [e["box_min"] for e in a["elements"]] == [e["box_min"] for e in b["elements"]]
    assert [e["box_max"] for e in a["elements"]] == [e["box_max"] for e in b["elements"]]


def test_rerun_skips_same_model_and_refuses_another(tmp_path):
    model = write_ifc_house(tmp_path / "a.ifc")
    glb = import_ifc(model, tmp_path / "a.glb", progress=False)
    stamp = glb.stat().st_mtime_ns
    assert import_ifc(model, glb, progress=False) == glb and glb.stat().st_mtime_ns == stamp
    other = write_ifc_house(tmp_path / "b.ifc", schema="IFC2X3")
    with pytest.raises(SomgenError, match="made from another model_sha256"):
        import_ifc(other, glb, progress=False)
    import_ifc(other, glb, progress=False, overwrite=True)
    assert json.loads(sidecar_paths(glb)["report"].read_text())["schema"] == "IFC2X3"


def test_entity_rules_prefer_the_most_specific_row():
    assert rule_for(["IfcSlab", "IfcBuildingElement"], "ROOF") == "ceiling"
    assert rule_for(["IfcSlab", "IfcBuildingElement"], None) == "floor"
    assert rule_for(["IfcWallStandardCase", "IfcWall"], None) == "wall"
    assert rule_for(["IfcSanitaryTerminal", "IfcFlowTerminal"], "BATH") == "bathtub"
    assert rule_for(["IfcFurniture", "IfcFurnishingElement"], None) == "name:furniture"
    assert rule_for(["IfcSpace"], None) == "drop"
    assert rule_for(["IfcNothingKnown"], None) is None


@pytest.mark.parametrize("name, cls", [("Doppelbett", "bed"), ("Kleiderschrank", "cabinet"), ("Esstisch", "table"),
                                       ("Bürostuhl", "chair"), ("Buerostuhl", "chair"), ("Canapé", "sofa"),
                                       ("letto matrimoniale", "bed"), ("Mesita de noche", "chest_of_drawers"),
                                       ("Boekenkast", "shelving"), ("Fußboden", "floor"), ("Nachttisch", "chest_of_drawers")])
def test_furniture_names_in_several_languages(name, cls):
    mapper = LabelMapper("mp3d")
    assert mapper.preset.names[mapper(name)] == cls


def test_cli_import_and_errors(tmp_path, capsys):
    model = write_ifc_house(tmp_path / "h.ifc")
    code, out, err = run_cli(capsys, "import-ifc", model, "--out", tmp_path / "h.glb")
    assert code == 0 and "32 elements" in out and "100.0 % labelled" in out and "2 storey" in out, (out, err)
    bad = tmp_path / "bad.ifc"
    bad.write_text("ISO-10303-21;\nthis is not a model\n")
    code, _, err = run_cli(capsys, "import-ifc", bad, "--out", tmp_path / "bad.glb")
    assert code == 1 and err.startswith("somgen: error: ") and "not a readable IFC file" in err
    assert len(err.strip().splitlines()) == 1
    code, _, err = run_cli(capsys, "import-ifc", tmp_path / "missing.ifc", "--out", tmp_path / "x.glb")
    assert code == 1 and "no such IFC file" in err


def test_missing_ifcopenshell_is_one_line(tmp_path, capsys, monkeypatch):
    model = write_ifc_house(tmp_path / "h.ifc")
    monkeypatch.setitem(sys.modules, "ifcopenshell", None)
    code, _, err = run_cli(capsys, "import-ifc", model, "--out", tmp_path / "h.glb")
    assert code == 1 and "pip install 'somgen[ifc]'" in err and len(err.strip().splitlines()) == 1


@pytest.mark.slow
def test_pipeline_build_som_to_evaluate(imported, soms):
    root = imported[0]
    for som_path in sorted((root / "soms").glob("*/floor_*/som.h5")):
        manipulate(som_path, variants=2, seed=0, progress=False)
    episodes = make_episodes("custom", root / "soms", root / "episodes.json.gz", episodes_per_floor=10, seed=0,
                             progress=False, time_budget=150)
    preds = run_agent(episodes, "frontier", root / "pred", progress=False)
    summary = evaluate(preds, episodes, root / "eval", progress=False)
    (run,) = summary["runs"].values()
    assert run["episodes"] == 20
    assert 0.0 < run["mean"]["seen"] <= 100.0
