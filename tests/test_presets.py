"""Presets: class by class against the paper's supplementary tables; custom preset files."""
import csv
import json

import pytest

from somgen import SomgenError, load_preset
from conftest import SHARED

# The paper's tables (supplementary, tab:semantic_classes_mp3d / _gibson), transcribed.
PAPER_MP3D = """Void:No Operation|Wall:No Operation|Floor:No Operation|Chair:Displacement|Door:No Operation|Table:Displacement|
Picture:No Operation|Cabinet:Removal|Cushion:Overlap Removal|Window:No Operation|Sofa:Displacement|Bed:Displacement|Curtain:No Operation|
Chest of Drawers:Displacement|Plant:Displacement|Sink:Empty|Stairs:No Operation|Ceiling:No Operation|Toilet:Removal|Stool:Displacement|
Towel:Overlap Removal|Mirror:No Operation|TV Monitor:Removal|Shower:Removal|Column:No Operation|Bathtub:Removal|Counter:Removal|
Fireplace:No Operation|Lighting:No Operation|Beam:No Operation|Railing:No Operation|Shelving:Removal|Blinds:No Operation|
Gym Equipment:Displacement|Seating:Removal|Board Panel:No Operation|Furniture:Displacement|Appliances:Removal|Clothes:Overlap Removal|
Objects:Overlap Removal|Misc:Overlap Removal|Unlabeled:No Operation"""
PAPER_GIBSON = """Chair:Displacement|Couch:Displacement|Potted Plant:Removal|Bed:Displacement|Toilet:Removal|TV:Removal|
Dining Table:Displacement|Oven:Removal|Sink:Removal|Refrigerator:Removal|Book:Overlap Removal|Clock:Removal|Vase:Removal|
Cup:Overlap Removal|Bottle:Overlap Removal|Bench:Removal|Appliances:Removal|Objects:Overlap Removal|Misc:Overlap Removal|Void:No Operation"""
ACTION = {"No Operation": "no_op", "Removal": "removal", "Displacement": "displacement",
          "Overlap Removal": "overlap_removal", "Empty": "empty"}


def _table(text):
    return [tuple(item.strip().split(":")) for item in text.replace("\n", "").split("|")]


@pytest.mark.parametrize("name,table", [("mp3d", PAPER_MP3D), ("gibson", PAPER_GIBSON)])
def test_presets_equal_paper_tables(name, table):
    preset = load_preset(name)
    rows = _table(table)
    assert len(preset) == len(rows) == {"mp3d": 42, "gibson": 20}[name]
    for spec, (title, action) in zip(preset.classes, rows):
        assert spec.title == title
        assert spec.action == ACTION[action]


def test_mp3d_names_and_colours_from_mpcat40():
    preset = load_preset("mp3d")
    with open(SHARED / "data/matterport/mpcat40.tsv") as f:
        rows = list(csv.DictReader(f, delimiter="\t"))
    for spec, row in zip(preset.classes, rows):
        assert spec.name == row["mpcat40"]
        assert "#%02x%02x%02x" % spec.color == row["hex"]


def test_unknown_index_and_action_queries():
    mp, gb = load_preset("mp3d"), load_preset("gibson")
    assert mp.names[mp.unknown_index] == "unlabeled" and gb.names[gb.unknown_index] == "void"
    assert mp.index("cushion") in mp.channels_with_action("overlap_removal")
    assert mp.classes[mp.index("chair")].movable and not mp.classes[mp.index("wall")].movable


def test_custom_preset_yaml_and_json(tmp_path):
    y = tmp_path / "p.yaml"
    y.write_text("name: tiny\nclasses:\n  - {name: wall, action: no_op, color: '#ff0000'}\n"
                 "  - {name: thing, action: Displacement, color: [0, 255, 0], aliases: [sofa]}\n")
    p = load_preset(y)
    assert p.name == "tiny" and p.names == ["wall", "thing"] and p.actions == ["no_op", "displacement"]
    assert p.classes[1].color == (0, 255, 0)
    j = tmp_path / "p.json"
    j.write_text(json.dumps(p.to_dict()))
    assert load_preset(j) == p


@pytest.mark.parametrize("text,match", [
    ("classes: []", "non-empty 'classes'"),
    ("classes:\n  - {name: a, action: fly}", "unknown action"),
    ("classes:\n  - {name: a}\n  - {name: a}", "duplicate class name"),
    ("classes:\n  - {name: a, color: '#zzzzzz'}", "colour"),
    ("classes: [", "cannot parse"),
])
def test_invalid_custom_presets(tmp_path, text, match):
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    with pytest.raises(SomgenError, match=match) as err:
        load_preset(f)
    assert str(f) in str(err.value)


def test_missing_preset_names_builtins():
    with pytest.raises(SomgenError, match="mp3d, gibson"):
        load_preset("nope")
