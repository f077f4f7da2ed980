"""Changes a person would believe: dependents on top, one object per piece, moves within reach, free pieces."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from somgen import SOM, MapGrid, load_preset
from somgen.manipulation.objects import find_objects, label_channel
from somgen.manipulation.pieces import FreePieces
from somgen.manipulation.placement import PlacementConfig, disk
from somgen.manipulation.rules import on_top
from somgen.manipulation.variants import make_variant, prepare_floor

PRESET = load_preset("mp3d")
C = len(PRESET)
RES = 0.05


def ch(name: str) -> int:
    return PRESET.index(name)


def room(h: int = 120, w: int = 160) -> np.ndarray:
    """An empty walled room, explorable inside."""
    d = np.zeros((h, w, C + 1), np.uint8)
    d[2:h - 2, 2:w - 2, C] = 255
    wall = d[..., ch("wall")]
    wall[2:6, 2:w - 2] = wall[h - 6:h - 2, 2:w - 2] = wall[2:h - 2, 2:6] = wall[2:h - 2, w - 6:w - 2] = 230
    return d


def som_of(d: np.ndarray, name: str = "t") -> SOM:
    return SOM(d, d[..., C] > 127, MapGrid(0.0, 0.0, RES, d.shape[:2]), PRESET, {"scene_id": f"{name}.glb"})


def test_cushion_on_the_sofa_goes_a_partition_touching_a_monitor_stays():
    d = room()
    d[20:40, 20:60, ch("sofa")] = 230
    d[24:30, 30:40, ch("sofa")] = 60
    d[24:30, 30:40, ch("cushion")] = 200              # on the sofa
    d[60:70, 60:76, ch("tv_monitor")] = 220           # a monitor on a desk...
    d[70:74, 20:110, ch("objects")] = 200             # ...and a 4.5 m partition touching it
    som = som_of(d)
    by = {(o.class_name, o.instance_id): o for o in find_objects(som)}
    assert on_top(by["cushion", 1], by["sofa", 1])
    assert by["tv_monitor", 1].key in by["objects", 1].overlaps
    assert not on_top(by["objects", 1], by["tv_monitor", 1])
    model = prepare_floor(som)
    rates = {"per_class": {"tv_monitor": 1.0, "sofa": 1.0}, "removal": 0.0, "displacement": 0.0,
             "move_fraction": 0.0, "keep_one_per_class": False}
    for k in range(3):
        v = make_variant(model, k, 0, rates=rates).som
        acts = {(op["class"], op["action"]) for op in v.variant.ops}
        assert acts == {("tv_monitor", "removed"), ("sofa", "removed"), ("cushion", "removed_with")}
        assert np.array_equal(v.data[..., ch("objects")], d[..., ch("objects")])


def test_a_small_object_mostly_beside_the_sofa_stays():
    d = room()
    d[20:40, 20:60, ch("sofa")] = 230
    d[30:36, 58:70, ch("objects")] = 200              # 2 of its 12 columns over the sofa's edge
    som = som_of(d)
    by = {(o.class_name, o.instance_id): o for o in find_objects(som)}
    assert by["sofa", 1].key in by["objects", 1].overlaps
    assert not on_top(by["objects", 1], by["sofa", 1])


def speckled(d: np.ndarray, r: int, c: int, h: int, w: int, rng: np.random.Generator) -> None:
    """A table top seen at p ~ 0.5: strips 3 cells wide split by gaps of 1 or 2 empty columns, holes inside."""
    x = c
    while x < c + w:
        width = min(3, c + w - x)
        d[r:r + h, x:x + width, ch("table")] = rng.integers(130, 200, (h, width), dtype=np.uint8)
        x += width + int(rng.integers(1, 3))
    holes = rng.random((h, w)) < 0.1
    d[r:r + h, c:c + w, ch("table")][holes] = 0


def test_a_speckled_table_is_one_object_and_two_tables_stay_two():
    rng = np.random.default_rng(0)
    d = room()
    speckled(d, 20, 20, 16, 40, rng)
    speckled(d, 60, 20, 16, 40, rng)                  # 24 cells below: another table
    mask = (d[..., ch("table")] >= 128).view(np.uint8)
    assert len(label_channel(mask, 16, gap=0)) >= 8   # plain CCL: the strips
    tables = [o for o in find_objects(som_of(d)) if o.class_name == "table"]
    assert [o.bbox[0::2] for o in tables] == [(20, 36), (60, 76)]
    assert [o.area for o in tables] == [int(mask[20:36].sum()), int(mask[60:76].sum())]


def test_fragments_three_cells_apart_are_two_objects():
    mask = np.zeros((20, 40), np.uint8)
    mask[5:15, 5:15] = 1
    mask[5:15, 18:28] = 1                             # 3 empty columns between
    assert len(label_channel(mask, 1, gap=2)) == 2
    mask[5:15, 15] = 0
    mask[5:15, 16:18] = 1                             # now 1 empty column
    assert len(label_channel(mask, 1, gap=2)) == 1


def partition(labels: np.ndarray) -> np.ndarray:
    """Canonical labels: pieces numbered 1, 2... by their first cell in raster order (0 stays 0)."""
    flat = labels.ravel()
    uniq, first = np.unique(flat, return_index=True)
    keep = uniq != 0
    rank = np.zeros(int(flat.max()) + 1, np.int64)
    rank[uniq[keep][np.argsort(first[keep])]] = np.arange(1, int(keep.sum()) + 1)
    return rank[flat].reshape(labels.shape)


@pytest.mark.parametrize("seed", range(4))
def test_free_pieces_kept_incrementally_equal_a_fresh_labelling(seed):
    rng = np.random.default_rng(seed)
    h, w = 60, 80
    free = np.ones((h, w), bool)
    free[:, 38:42] = False
    free[20:30, 38:42] = True                         # two halves joined by a doorway
    agent = disk(2)

    def fresh(f: np.ndarray) -> np.ndarray:
        return cv2.connectedComponents(cv2.erode(f.view(np.uint8), agent, borderType=cv2.BORDER_CONSTANT,
                                                 borderValue=0), connectivity=8)[1]

    pieces = FreePieces(lambda r0, c0, r1, c1: free[r0:r1, c0:c1], (h, w), agent)
    splits = 0
    for _ in range(60):
        r, c = int(rng.integers(0, h - 8)), int(rng.integers(0, w - 8))
        m = rng.random((8, 8)) < 0.8
        if rng.random() < 0.6:
            trial = free.copy()
            trial[r:r + 8, c:c + 8] &= ~m
            before = fresh(free)
            after = fresh(trial)
            split = any(np.unique(after[(before == lab) & (after > 0)]).size > 1 for lab in np.unique(before) if lab)
            assert pieces.blocks_split(r, c, m) == split
            splits += split
            if not split:
                free[:] = trial
        else:
            free[r:r + 8, c:c + 8] |= m
            pieces.freed(r, c, 8, 8)
        assert np.array_equal(partition(pieces.root[pieces.labels]), partition(fresh(free)))
    assert splits > 0


def big_room_with_chairs() -> SOM:
    d = room(200, 240)
    for r in range(40, 160, 40):
        for c in range(40, 200, 50):
            d[r:r + 10, c:c + 10, ch("chair")] = 220
    return som_of(d, "chairs")


def test_moves_follow_the_stated_distance_distribution():
    som = big_room_with_chairs()
    cfg = PlacementConfig()
    model = prepare_floor(som)
    rates = {"displacement": 0.5, "move_fraction": 1.0}
    dist = []
    for k in range(30):
        for op in make_variant(model, k, 0, rates=rates).som.variant.ops:
            if op["action"] == "moved":
                dist.append(float(np.hypot(*np.subtract(op["centre_after_xz"], op["centre_before_xz"]))))
    dist = np.array(dist)
    assert dist.size > 100
    assert dist.min() >= cfg.min_move_m - 1e-6 and dist.max() <= cfg.max_move_m + 1e-6
    # exp(-(d - 0.75) / 1.0) truncated at 6 m: median 1.44 m, 5 % beyond 3.75 m (times what is free)
    assert 1.1 < np.median(dist) < 1.9
    assert np.mean(dist > 3.75) < 0.12


def test_a_class_never_loses_its_last_object_unless_asked():
    d = room()
    d[30:60, 40:80, ch("bed")] = 230
    model = prepare_floor(som_of(d))
    rates = {"per_class": {"bed": 1.0}, "removal": 0.0, "displacement": 0.0, "move_fraction": 0.0}
    for k in range(3):
        assert make_variant(model, k, 0, rates=rates).som.variant.ops == []
        ops = make_variant(model, k, 0, rates={**rates, "keep_one_per_class": False}).som.variant.ops
        assert [(op["class"], op["action"]) for op in ops] == [("bed", "removed")]


def test_a_piece_against_a_wall_is_placed_against_a_wall():
    d = room(160, 200)
    d[9:19, 60:100, ch("chest_of_drawers")] = 220      # 3 cells from the wall (the clearance)
    d[70:80, 90:100, ch("chair")] = 220                # a chair in the middle of the room
    model = prepare_floor(som_of(d, "wall"))
    r0, c0 = model.crop[:2]
    cl = round(PlacementConfig().clearance_m / RES)
    moved = {"chest_of_drawers": 0, "chair": 0}
    at_wall = {"chest_of_drawers": 0, "chair": 0}
    for k in range(12):
        rates = {"removal": 0.0, "displacement": 1.0, "move_fraction": 1.0}
        for op in make_variant(model, k, 0, rates=rates).som.variant.ops:
            assert op["action"] == "moved"
            a0, b0, a1, b1 = op["bbox_after"]
            near = model.walls[max(0, a0 - r0 - cl - 1):a1 - r0 + cl + 1, max(0, b0 - c0 - cl - 1):b1 - c0 + cl + 1]
            moved[op["class"]] += 1
            at_wall[op["class"]] += bool(near.any())
    assert moved["chest_of_drawers"] == 12 and at_wall["chest_of_drawers"] == 12
    assert at_wall["chair"] < moved["chair"]           # a piece in the open may land in the open


def test_four_touching_desks_with_instance_ids_are_four_objects(tmp_path):
    from somgen import read_som, write_som

    d = room()
    d[20:40, 20:100, ch("table")] = 220               # four 1 m desks in a row, touching
    layer = np.zeros(d.shape[:2], np.uint32)

    def code(i: int, cls: str = "table") -> int:                 # som/instances.py: id * (C + 1) + class + 1
        return i * (C + 1) + ch(cls) + 1

    for i in range(4):
        layer[20:40, 20 + 20 * i:40 + 20 * i] = code(11 + i)
    layer[25:30, 25:30] = code(40, "tv_monitor")     # a monitor's id over a desk: not a table piece
    d[60:70, 20:30, ch("table")] = 220                # one more desk seen as two pieces 1 m apart
    d[60:70, 50:60, ch("table")] = 220
    layer[60:70, 20:30] = layer[60:70, 50:60] = code(30)
    som = SOM(d, d[..., C] > 127, MapGrid(0.0, 0.0, RES, d.shape[:2]), PRESET, {"scene_id": "desks.glb"},
              instances=layer)
    path = write_som(tmp_path / "som.h5", som)
    back = read_som(path)
    assert np.array_equal(back.instances, layer)
    tables = [o for o in find_objects(back) if o.class_name == "table"]
    assert [(o.bbox, o.area) for o in tables] == [((20, 20 + 20 * i, 40, 40 + 20 * i), 400) for i in range(4)] + [
        ((60, 20, 70, 60), 200)]
    no_layer = [o for o in find_objects(back, instances=False) if o.class_name == "table"]
    assert len(no_layer) == 3


@pytest.mark.slow
def test_build_som_writes_the_instance_layer_of_a_synthetic_house(tmp_path):
    import json

    from somgen.scene.synth import synth_house
    from somgen.som.build import build_som

    synth_house(seed=0, out=tmp_path / "h" / "h.glb")
    (som,) = build_som(tmp_path / "h" / "h.glb", tmp_path / "soms", progress=False)
    assert som.instances is not None
    truth = json.loads((tmp_path / "h" / "h.truth.json").read_text())
    movable = {som.preset.classes[c].name for c in som.preset.channels_with_action("removal", "displacement")}
    pieces = [o for o in truth["objects"] if o["class"] in movable]
    objects = [o for o in find_objects(som) if o.action in ("removal", "displacement")]
    assert abs(len(objects) - len(pieces)) <= 0.1 * len(pieces)
