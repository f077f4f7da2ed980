"""Label mapping: category_mapping.tsv, synonyms, user rules that win, unknowns counted."""
import csv

import pytest

from somgen import LabelMapper, SomgenError
from somgen.labels import normalise
from conftest import SHARED


@pytest.mark.parametrize("raw,expected", [
    ("IKEA_chair_PELLO", "chair"), ("Sofa.003", "sofa"), ("IfcFurniture|Armchair", "chair"),
    ("eTeks#bed140x190", "bed"), ("eTeks#door", "door"), ("Kitchen cabinet", "cabinet"), ("office chair", "chair"),
    ("coffeeTable", "table"), ("cushion_2", "cushion"), ("Bookcase", "shelving"), ("toilet", "toilet"),
    ("wall_12", "wall"), ("tv_monitor_3", "tv_monitor"), ("chest_of_drawers_1", "chest_of_drawers"),
])
def test_mp3d_mapping(raw, expected):
    m = LabelMapper("mp3d")
    assert m.preset.names[m(raw)] == expected


def test_every_raw_category_of_matterport_maps_to_its_mpcat40():
    m = LabelMapper("mp3d")
    with open(SHARED / "data/matterport/category_mapping.tsv") as f:
        rows = [r for r in csv.DictReader(f, delimiter="\t") if r["mpcat40"]]
    agree = sum(m.preset.names[m(r["raw_category"])] == r["mpcat40"] for r in rows)
    # The few that differ are names whose words mean another class on their own (e.g. synonyms overriding).
    assert agree / len(rows) > 0.97


def test_gibson_mapping_through_aliases():
    g = LabelMapper("gibson")
    assert [g.preset.names[g(s)] for s in ("Sofa.003", "fridge", "potted plant", "Dining table", "wall")] == [
        "couch", "refrigerator", "potted_plant", "dining_table", "void"]


def test_unknown_counted_not_dropped():
    m = LabelMapper("mp3d")
    idx = [m("blorbnik"), m("blorbnik"), m("chair")]
    assert idx[0] == m.preset.index("unlabeled")
    assert m.unknown == {"blorbnik": 1}
    assert m.counts["unlabeled"] == 2 and m.counts["chair"] == 1


def test_user_rules_win(tmp_path):
    rules = tmp_path / "rules.txt"
    rules.write_text("# comment\n^sofa -> bed\nblorb.* -> plant\n")
    m = LabelMapper("mp3d", rules)
    assert m.preset.names[m("Sofa.003")] == "bed"
    assert m.preset.names[m("blorbnik")] == "plant"
    assert m.preset.names[m("chair")] == "chair"
    y = tmp_path / "rules.yaml"
    y.write_text("'chair': sofa\n")
    assert LabelMapper("mp3d", y).preset.names[LabelMapper("mp3d", y)("office chair")] == "sofa"


@pytest.mark.parametrize("text,match", [("chair sofa\n", "not 'pattern -> class'"), ("( -> sofa\n", "bad pattern")])
def test_bad_rule_files(tmp_path, text, match):
    f = tmp_path / "r.txt"
    f.write_text(text)
    with pytest.raises(SomgenError, match=match):
        LabelMapper("mp3d", f)


def test_rule_to_unknown_class():
    with pytest.raises(SomgenError, match="no class 'spaceship'"):
        LabelMapper("mp3d", [("x", "spaceship")])


def test_normalise():
    assert normalise("IKEA_chair_PELLO") == ["chair", "pello"]
    assert normalise("coffeeTable.001") == ["coffee", "table"]


def test_the_label_summary_lists_the_top_unknown_names_with_first_of():
    from somgen.som.labelreport import summary_line

    fig = {"unknown_names": {f"u{k}": 10 - k for k in range(7)}, "unknown_faces": 49, "faces": 100,
           "unknown_face_share": 0.49, "unknown_area_share": 0.25, "material_labels": [], "material_refused": {},
           "excluded_nodes": {}}
    assert summary_line("s", fig) == ("s: labels: 49 of 100 triangles unknown (49.0% of triangles, 25.0% of area); "
                                      "top unknown: 'u0' (10), 'u1' (9), 'u2' (8), 'u3' (7), 'u4' (6) and 2 more")
