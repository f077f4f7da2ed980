"""somgen.manipulate on synthetic SOMs whose objects are known: labelling, rules, placement, ops and diff."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy import ndimage

import somgen
from somgen import SOM, MapGrid, load_preset, write_som
from somgen.errors import SomgenError
from somgen.manipulation.objects import find_objects, label_channel, tau_threshold
from somgen.manipulation.placement import PlacementConfig, Workspace, disk, grown_footprint, keepout_mask
from somgen.som.container import obstacle_mask as obstacles
from somgen.manipulation.rules import ChangeRates, plan_changes
from somgen.manipulation.variants import make_variant, prepare_floor, variant_rng

PRESET = load_preset("mp3d")
C = len(PRESET)
CFG = PlacementConfig()
RES = 0.05


def ch(name: str) -> int:
    return PRESET.index(name)


def synthetic_home(h: int = 120, w: int = 160) -> SOM:
    """Two rooms split by a wall with a door; a sofa with a cushion, a table with objects, chairs, a plant,
    a bed, a tv, a cabinet, a window, a picture and a chair speck below the minimum area."""
    d = np.zeros((h, w, C + 1), np.uint8)
    d[4:116, 4:156, C] = 255
    wall = d[..., ch("wall")]
    wall[4:8, 4:156] = wall[112:116, 4:156] = 230
    wall[4:116, 4:8] = wall[4:116, 152:156] = 230
    wall[4:116, 78:82] = 230
    wall[50:70, 78:82] = 0                       # the door opening, rows 52..67 free
    d[50:52, 78:82, ch("door")] = 220          # jambs
    d[68:70, 78:82, ch("door")] = 220
    d[70:86, 82:84, ch("door")] = 200          # the open leaf against the wall, in room B
    wall[4:8, 30:50] = 0
    d[4:8, 30:50, ch("window")] = 240
    d[8:10, 100:110, ch("picture")] = 200
    sofa = d[..., ch("sofa")]
    sofa[12:28, 14:54] = 230
    sofa[16:24, 24:34] = 77                      # under the cushion: the sofa is hidden
    d[16:24, 24:34, ch("cushion")] = 178
    table = d[..., ch("table")]
    table[60:76, 30:50] = 220
    table[64:68, 36:40] = 90
    d[64:68, 36:40, ch("objects")] = 165
    for r, c in ((80, 20), (80, 40), (95, 60)):
        d[r:r + 8, c:c + 8, ch("chair")] = 210
    d[108:110, 70:72, ch("chair")] = 210         # 4 cells: below the minimum area
    d[100:106, 12:18, ch("plant")] = 190
    d[10:14, 100:120, ch("tv_monitor")] = 200
    d[30:62, 110:140, ch("bed")] = 235
    d[95:105, 130:148, ch("cabinet")] = 215
    grid = MapGrid(-4.0, -3.0, RES, (h, w))
    occ = obstacles(d, C)
    explorable = d[..., C] > 127
    nav = cv2.erode((explorable & ~occ).view(np.uint8), disk(2)).astype(bool)
    meta = {"scene_id": "synthetic/home.glb", "floor_index": 0, "floor_height": 0.0, "h_max": 1.5, "h_obstacle": 0.2}
    return SOM(d, nav, grid, PRESET, meta)


def piece_labels(som_data: np.ndarray, solids: list | None = None) -> tuple[int, np.ndarray]:
    """Pieces of the free explorable space eroded by the agent radius (the placement's connectivity measure);
    ``solids``: (row, col, mask) footprints of moved objects, counted with their holes filled."""
    free = (som_data[..., C] > 127) & ~obstacles(som_data, C)
    for r, c, m in solids or []:
        free[r:r + m.shape[0], c:c + m.shape[1]] &= ~ndimage.binary_fill_holes(m)
    free = free.view(np.uint8)
    return cv2.connectedComponents(cv2.erode(free, disk(2), borderType=cv2.BORDER_CONSTANT, borderValue=0), connectivity=8)


def pieces(som_data: np.ndarray, solids: list | None = None) -> int:
    return piece_labels(som_data, solids)[0]


def moved_solids(variant: SOM, objects: dict) -> list:
    return [(op["bbox_after"][0], op["bbox_after"][1],
             np.rot90(objects[op["class_index"], op["instance_id"]].mask, op["rotation_k"]))
            for op in variant.variant.ops if op["action"] == "moved"]


def split_pieces(original: SOM, variant: SOM, objects: dict) -> int:
    """How many pieces of the original's free space lie in more than one piece of the variant's.

    Removals only free cells (pieces grow, merge, or a freed nook becomes a new piece), so this, not the
    piece count, is what a move must never change.
    """
    _, before = piece_labels(original.data)
    _, after = piece_labels(variant.data, moved_solids(variant, objects))
    both = (before > 0) & (after > 0)
    pairs = np.unique(np.stack([before[both], after[both]]), axis=1)
    return int((np.bincount(pairs[0]) > 1).sum())


def replay(original: SOM, objects: dict, ops: list[dict]) -> tuple[np.ndarray, list[tuple[dict, np.ndarray]]]:
    """Apply ``ops`` to the original from scratch; returns the data and, per move, the state it landed in."""
    data = original.data.copy()
    states = []
    for op in ops:
        obj = objects[op["class_index"], op["instance_id"]]
        r0, c0, r1, c1 = op["bbox_before"]
        if op["action"] == "left":
            continue
        patch = np.where(obj.mask, original.data[r0:r1, c0:c1, obj.class_index], 0)
        data[r0:r1, c0:c1, obj.class_index][obj.mask] = 0
        if op["action"] == "moved":
            states.append((op, data.copy()))
            k = op["rotation_k"]
            m, p = np.rot90(obj.mask, k), np.rot90(patch, k)
            a0, b0, a1, b1 = op["bbox_after"]
            data[a0:a1, b0:b1, obj.class_index][m] = p[m]
    return data, states


def check_variant(som: SOM, v: SOM, objects: dict, band: np.ndarray, cl: int) -> int:
    """Assert the manipulation invariants of variant ``v`` of ``som``; returns its number of moves.

    No-Op and explorable channels unchanged; replaying the ops gives the data exactly; the diff is
    B(original) - B(variant); every moved footprint plus clearance landed on free explorable floor outside
    the keep-out band; cushions went with what they overlap; the free floor is not split.
    """
    C = som.num_classes
    no_op = som.preset.channels_with_action("no_op", "empty") + [C]
    assert np.array_equal(v.data[..., no_op], som.data[..., no_op])
    data, states = replay(som, objects, v.variant.ops)
    assert np.array_equal(data, v.data)
    assert np.array_equal(v.variant.diff, som.obstacles().astype(np.int8) - v.obstacles().astype(np.int8))
    for op, state in states:
        obj = objects[op["class_index"], op["instance_id"]]
        rows, cols = np.nonzero(grown_footprint(np.rot90(obj.mask, op["rotation_k"]), cl))
        rows, cols = rows + op["bbox_after"][0] - cl, cols + op["bbox_after"][1] - cl
        free = (state[..., C] > 127) & ~obstacles(state, C)
        assert free[rows, cols].all() and not band[rows, cols].any()
    for op in v.variant.ops:
        if op["action"] == "removed_with":
            w = op["with"]
            assert (w["class_index"], w["instance_id"]) in objects[op["class_index"], op["instance_id"]].overlaps
    assert split_pieces(som, v, objects) == 0
    return len(states)


@pytest.fixture(scope="module")
def home() -> SOM:
    return synthetic_home()


@pytest.fixture(scope="module")
def home_file(tmp_path_factory, home) -> Path:
    path = tmp_path_factory.mktemp("scene") / "floor_0" / "som.h5"
    path.parent.mkdir(parents=True)
    write_som(path, home)
    return path


@pytest.fixture(scope="module")
def variants(home_file) -> list[SOM]:
    return somgen.manipulate(home_file, variants=10, seed=3, progress=False,
                             rates={"per_class": {"sofa": 0.5, "table": 0.5}})


# ------------------------------------------------------------------------------------------ objects
def test_objects_of_the_synthetic_home(home):
    objs = find_objects(home, min_area_cells=16)
    counts = {}
    for o in objs:
        counts[o.class_name] = counts.get(o.class_name, 0) + 1
    assert counts == {"chair": 3, "table": 1, "cabinet": 1, "cushion": 1, "sofa": 1, "bed": 1, "plant": 1,
                      "tv_monitor": 1, "objects": 1}
    by = {(o.class_name, o.instance_id): o for o in objs}
    assert [by["chair", i].bbox for i in (1, 2, 3)] == [(80, 20, 88, 28), (80, 40, 88, 48), (95, 60, 103, 68)]
    assert by["sofa", 1].bbox == (12, 14, 28, 54) and by["sofa", 1].area == 16 * 40 - 8 * 10
    assert by["cushion", 1].overlaps == [by["sofa", 1].key]
    assert by["objects", 1].overlaps == [by["table", 1].key]
    assert by["sofa", 1].key in [k for k in by["cushion", 1].overlaps]
    assert by["bed", 1].overlaps == []
    # No-Op channels are not labelled at all; the 4-cell speck is below the minimum area.
    assert not any(o.action == "no_op" for o in objs)
    assert len(find_objects(home, min_area_cells=1)) == len(objs) + 1


def test_ids_follow_raster_order_not_the_algorithm():
    rng = np.random.default_rng(1)
    for _ in range(20):
        mask = (ndimage.uniform_filter(rng.random((60, 70)), 5) > 0.55).astype(np.uint8)
        ref, n = ndimage.label(mask, structure=np.ones((3, 3)))   # scipy numbers in raster order of first cell
        comps = label_channel(mask, 1)
        assert len(comps) == n
        for k, (box, m) in enumerate(comps, start=1):
            r0, c0, r1, c1 = box
            assert np.array_equal(ref[r0:r1, c0:c1] == k, m)
    # A component starting in an odd row before one starting later in the even row above it.
    mask = np.zeros((4, 10), np.uint8)
    mask[1, 0:2] = 1
    mask[0, 6:8] = 1
    (box1, _), (box2, _) = label_channel(mask, 1)
    assert box1[:2] == (0, 6) and box2[:2] == (1, 0)


def test_tau_threshold_matches_probabilities():
    assert tau_threshold(0.5) == 128 and tau_threshold(0.3) == 77
    for tau in np.linspace(0.001, 1.0, 997):
        t = tau_threshold(tau)          # the smallest quantised value whose probability reaches tau
        assert t / 255 >= tau - 1e-8 and (t - 1) / 255 < tau, tau


# ------------------------------------------------------------------------------------------ rules
def test_plan_changes_rates_and_minimum(home):
    objs = find_objects(home)
    nothing = ChangeRates(removal=0.0, displacement=0.0)
    for seed in range(5):
        plan = plan_changes(objs, nothing, np.random.default_rng(seed))
        assert len(plan) == 1                     # at least one change even at rate 0
    everything = ChangeRates(removal=1.0, displacement=1.0, move_fraction=1.0)
    plan = plan_changes(objs, everything, np.random.default_rng(0))
    movable = {o.key: o for o in objs if o.action in ("removal", "displacement")}
    assert sorted(c.key for c in plan) == sorted(movable)
    assert all((c.kind == "move") == (movable[c.key].action == "displacement") for c in plan)
    kinds = [c.kind for c in plan]
    assert kinds == sorted(kinds, key=lambda k: k != "remove")   # removals first
    capped = plan_changes(objs, ChangeRates(removal=1.0, displacement=1.0, max_changes=2), np.random.default_rng(0))
    assert len(capped) == 2


def test_variant_rng_depends_only_on_identity():
    a = variant_rng(0, "s", 0, 3).random(4)
    assert np.array_equal(a, variant_rng(0, "s", 0, 3).random(4))
    for other in (variant_rng(1, "s", 0, 3), variant_rng(0, "t", 0, 3), variant_rng(0, "s", 1, 3),
                  variant_rng(0, "s", 0, 4), variant_rng(0, "s", 0, 3, attempt=1)):
        assert not np.array_equal(a, other.random(4))


# ------------------------------------------------------------------------------------------ placement
def test_keepout_band_around_doors(home):
    band = keepout_mask(home.data, PRESET, CFG, 128, RES)
    door = home.data[..., ch("door")] >= 128
    dist = ndimage.distance_transform_edt(~door) * RES
    assert np.array_equal(band, dist <= CFG.keepout_m + 1e-9)
    assert band[60, 80] and not band[60, 40]


def test_rooms_without_a_wall_mask_read_the_walls_as_channel_masks_does(home):
    from somgen.manipulation.placement import room_labels, wall_channels

    band = keepout_mask(home.data, PRESET, CFG, 128, RES)
    walls = home.data[..., wall_channels(PRESET)].sum(axis=-1, dtype=np.uint32) >= 128
    rooms = room_labels(home.data, PRESET, band)
    assert np.array_equal(rooms, room_labels(home.data, PRESET, band, walls))
    assert rooms.max() == 2 and rooms[60, 40] == 1 and rooms[60, 120] == 2      # the wall and the door band split them
    assert rooms[60, 80] == 0 and not rooms[walls].any()
    assert np.array_equal(band, keepout_mask(home.data, PRESET, CFG, 128, RES,
                                             {c: home.data[..., c] >= 128 for c in range(C)}))


def test_grown_footprint_is_the_clearance_disk():
    m = np.zeros((3, 4), bool)
    m[1, 1:3] = True
    g = grown_footprint(m, 2)
    assert g.shape == (7, 8)
    expected = ndimage.binary_dilation(np.pad(m, 2), structure=disk(2).astype(bool))
    assert np.array_equal(g.astype(bool), expected)


def corridor_floor() -> tuple[np.ndarray, int]:
    """Two rooms joined by a 1 m corridor (no door), a 14 x 14 chair in the left room.

    With its 3-cell clearance the chair just fits the corridor, where the 3-cell gaps left on its sides
    vanish once eroded by the agent radius: such a place cuts the floor in two.
    """
    d = np.zeros((80, 150, C + 1), np.uint8)
    d[10:70, 10:60, C] = 255
    d[10:70, 90:140, C] = 255
    d[30:50, 60:90, C] = 255                     # the corridor, 20 cells wide
    d[20:34, 20:34, ch("chair")] = 220
    return d, ch("chair")


def test_a_placement_that_blocks_the_corridor_splits_the_floor():
    d, chair = corridor_floor()
    ws = Workspace(d.copy(), C, np.zeros(d.shape[:2], bool), CFG, RES)
    mask = np.ones((14, 14), bool)
    patch = np.full((14, 14), 220, np.uint8)
    before = ws.free_pieces()
    ws.paste(chair, 33, 70, mask, patch)         # in the middle of the corridor: 3 cells each side
    assert ws.splits(before, 33, 70, mask)
    ws.restore(chair, 33, 70, np.zeros((14, 14), np.uint8))
    ws.paste(chair, 33, 25, mask, patch)         # inside the left room
    assert not ws.splits(before, 33, 25, mask)
    assert ws.free_pieces()[0] == before[0]


def test_moves_never_block_the_corridor():
    d, chair = corridor_floor()
    som = SOM(d, np.zeros(d.shape[:2], bool), MapGrid(0, 0, RES, d.shape[:2]), PRESET, {"scene_id": "c"})
    cfg = {"max_move_m": 4.0, "min_move_m": 0.5}
    model = prepare_floor(som, placement=cfg)
    base = pieces(d)
    rates = {"displacement": 1.0, "move_fraction": 1.0}
    rows = []
    for k in range(30):
        v = make_variant(model, k, 0, rates=rates).som
        (op,) = v.variant.ops
        assert op["action"] == "moved"
        a0, b0, a1, b1 = op["bbox_after"]
        rows.append((a0, b0))
        assert pieces(v.data) <= base
        assert not (b1 > 60 and b0 < 90)            # never in the corridor
    assert len(set(rows)) > 10


# ------------------------------------------------------------------------------------------ variants
def test_no_op_channels_explorable_and_navigable_are_bit_identical(home, variants):
    no_op = PRESET.channels_with_action("no_op", "empty") + [C]
    for v in variants:
        assert np.array_equal(v.data[..., no_op], home.data[..., no_op])
        assert np.array_equal(v.navigable, home.navigable)
        assert v.variant.original == "som.h5"
        assert {k: v.meta[k] for k in home.meta} == home.meta


def test_ops_explain_the_data_and_the_diff_exactly(home, variants):
    objects = {o.key: o for o in find_objects(home)}
    occ0 = home.occupancy() > 0.5
    for v in variants:
        ops = v.variant.ops
        assert ops and any(op["action"] != "left" for op in ops)
        data, _ = replay(home, objects, ops)
        assert np.array_equal(data, v.data)          # nothing changed that no op explains
        diff = occ0.astype(np.int8) - (v.occupancy() > 0.5).astype(np.int8)
        assert np.array_equal(v.variant.diff, diff)
        was, now = np.zeros(home.shape, bool), np.zeros(home.shape, bool)
        for op in ops:                                # and every op changed what it says
            obj = objects[op["class_index"], op["instance_id"]]
            old = np.zeros(home.shape, bool)
            old[obj.slices] = obj.mask
            new = np.zeros(home.shape, bool)
            if op["action"] == "moved":
                a0, b0, a1, b1 = op["bbox_after"]
                new[a0:a1, b0:b1] = np.rot90(obj.mask, op["rotation_k"])
                assert (v.data[..., obj.class_index][new] > 127).all()
            assert op["action"] in ("removed", "removed_with", "moved")
            assert not v.data[..., obj.class_index][old & ~new].any()
            was |= old
            now |= new
        # Here no other class is >= 0.5 under an object: the diff is exactly the freed and the newly covered cells.
        expected = (was & ~now).astype(np.int8) - (now & ~was).astype(np.int8)
        assert np.array_equal(v.variant.diff, expected)
        speck = home.data[108:110, 70:72, ch("chair")]
        assert np.array_equal(v.data[108:110, 70:72, ch("chair")], speck)


def test_moved_objects_keep_their_patch_and_land_on_free_floor(home, variants):
    objects = {o.key: o for o in find_objects(home)}
    band = keepout_mask(home.data, PRESET, CFG, 128, RES)
    cl = round(CFG.clearance_m / RES)
    n_moves = 0
    for v in variants:
        _, states = replay(home, objects, v.variant.ops)
        for op, state in states:
            n_moves += 1
            obj = objects[op["class_index"], op["instance_id"]]
            k = op["rotation_k"]
            a0, b0, a1, b1 = op["bbox_after"]
            m = np.rot90(obj.mask, k)
            orig_patch = np.where(obj.mask, home.data[obj.slices + (obj.class_index,)], 0)
            assert np.array_equal(np.where(m, v.data[a0:a1, b0:b1, obj.class_index], 0), np.rot90(orig_patch, k))
            grown = grown_footprint(m, cl).astype(bool)
            rows, cols = np.nonzero(grown)
            rows, cols = rows + a0 - cl, cols + b0 - cl
            free = (state[..., C] > 127) & ~obstacles(state, C)
            assert free[rows, cols].all() and not band[rows, cols].any()
            old = np.zeros(home.shape, bool)
            old[obj.slices] = obj.mask
            new = np.zeros(home.shape, bool)
            new[a0:a1, b0:b1] = m
            assert (old & new).sum() / (old | new).sum() < 0.5
            (cr0, cc0), (cr1, cc1) = np.argwhere(old).mean(0), np.argwhere(new).mean(0)
            assert np.hypot(cr1 - cr0, cc1 - cc0) * RES >= CFG.min_move_m - 1e-9
    assert n_moves >= 5


def test_cushion_goes_with_its_sofa(home):
    model = prepare_floor(home)
    cushion = home.data[..., ch("cushion")] >= 128
    for move_fraction, verb in ((1.0, "moved"), (0.0, "removed")):
        rates = {"per_class": {"sofa": 1.0}, "removal": 0.0, "displacement": 0.0, "move_fraction": move_fraction,
                 "keep_one_per_class": False}
        for k in range(3):
            v = make_variant(model, k, 0, rates=rates).som
            acts = {(op["class"], op["action"]) for op in v.variant.ops}
            assert ("sofa", verb) in acts and ("cushion", "removed_with") in acts
            (rec,) = [op for op in v.variant.ops if op["class"] == "cushion"]
            assert rec["with"] == {"class": "sofa", "class_index": ch("sofa"), "instance_id": 1}
            assert not v.data[..., ch("cushion")][cushion].any()
            assert np.array_equal(v.data[..., ch("objects")], home.data[..., ch("objects")])


def test_connectivity_is_preserved(home, variants):
    objects = {o.key: o for o in find_objects(home)}
    base = pieces(home.data)
    for v in variants:
        assert split_pieces(home, v, objects) == 0
        assert pieces(v.data, moved_solids(v, objects)) <= base     # this home has no closed nook


def test_variants_differ_pairwise_and_change_at_least_once(variants):
    for i in range(len(variants)):
        for j in range(i):
            assert not np.array_equal(variants[i].data, variants[j].data)
    assert [v.variant.variant_index for v in variants] == list(range(10))


def test_in_memory_som_matches_the_file_run(home, variants):
    mem = somgen.manipulate(home, variants=3, seed=3, progress=False, rates={"per_class": {"sofa": 0.5, "table": 0.5}})
    for a, b in zip(mem, variants):
        assert np.array_equal(a.data, b.data) and a.variant.ops == b.variant.ops


def test_no_valid_place_removes_or_leaves(home):
    tight = {"min_move_m": 5.0, "max_move_m": 5.5}              # nothing fits that far inside this home
    model = prepare_floor(home, placement=tight)
    rates = {"per_class": {"bed": 1.0}, "removal": 0.0, "displacement": 0.0, "move_fraction": 1.0,
             "keep_one_per_class": False}
    v = make_variant(model, 0, 0, rates=rates).som
    (op,) = [o for o in v.variant.ops if o["class"] == "bed"]
    assert op["action"] == "removed" and "no valid place" in op["reason"] and op["rejected"]
    left = make_variant(model, 0, 0, rates={**rates, "on_no_place": "leave"})
    (op,) = left.som.variant.ops
    assert op["action"] == "left" and not left.changed
    assert np.array_equal(left.som.data, home.data)


def test_a_som_without_movable_objects_is_refused(home):
    bare = home.copy()
    bare.data[..., [c for c in range(C) if PRESET.classes[c].action != "no_op"]] = 0
    with pytest.raises(SomgenError, match="no movable objects"):
        somgen.manipulate(bare, variants=2, progress=False)


def random_floor(seed: int) -> SOM:
    """A 70 x 90 room with a door and 6-12 random rectangles of changeable classes, some carrying an object."""
    rng = np.random.default_rng(seed)
    d = np.zeros((70, 90, C + 1), np.uint8)
    d[2:68, 2:88, C] = 255
    wall = d[..., ch("wall")]
    wall[2:4, 2:88] = wall[66:68, 2:88] = wall[2:68, 2:4] = wall[2:68, 86:88] = 240
    wall[30:40, 86:88] = 0
    d[30:40, 86:88, ch("door")] = 230
    taken = np.zeros((70, 90), bool)
    names = ["chair", "table", "sofa", "bed", "plant", "cabinet", "tv_monitor", "stool", "toilet"]
    for _ in range(int(rng.integers(6, 13))):
        h, w = (int(v) for v in rng.integers(5, 15, 2))
        r, c = int(rng.integers(5, 64 - h)), int(rng.integers(5, 84 - w))
        if taken[r - 2:r + h + 2, c - 2:c + w + 2].any():
            continue
        taken[r:r + h, c:c + w] = True
        cls = ch(names[int(rng.integers(len(names)))])
        d[r:r + h, c:c + w, cls] = rng.integers(140, 250, (h, w), dtype=np.uint8)
        d[r - 1:r + h + 1, c - 1:c + w + 1, cls] |= 20                     # a faint fringe
        if h > 8 and w > 8 and rng.random() < 0.5:
            d[r + 2:r + 5, c + 2:c + 5, cls] = 60
            d[r + 2:r + 5, c + 2:c + 5, ch("objects")] = 190
    grid = MapGrid(0.0, 0.0, RES, (70, 90))
    return SOM(d, d[..., C] > 127, grid, PRESET, {"scene_id": f"random/{seed}.glb", "floor_index": 0})


@pytest.mark.parametrize("seed", range(6))
def test_random_floors_keep_every_invariant(seed):
    som = random_floor(seed)
    model = prepare_floor(som, min_area_cells=9)
    objects = model.by_key
    band = keepout_mask(som.data, PRESET, CFG, 128, RES)
    cl = round(CFG.clearance_m / RES)
    rates = {"removal": 0.3, "displacement": 0.5, "keep_one_per_class": False}
    seen = set()
    for k in range(4):
        v = make_variant(model, k, seed, rates=rates).som
        seen.update(op["action"] for op in v.variant.ops)
        check_variant(som, v, objects, band, cl)
    assert {"moved", "removed", "removed_with"} <= seen       # every kind of change was exercised


def test_moves_stay_in_their_room_unless_asked(home):
    rates = {"per_class": {"chair": 1.0}, "removal": 0.0, "displacement": 0.0, "move_fraction": 1.0}
    sides = {}
    for same_room in (True, False):
        model = prepare_floor(home, placement={"same_room": same_room, "max_move_m": 7.0, "other_room": 0.0})
        sides[same_room] = set()
        for k in range(12):
            for op in make_variant(model, k, 0, rates=rates).som.variant.ops:
                if op["action"] == "moved":
                    assert op["bbox_before"][3] <= 78              # the chairs are in the left room
                    sides[same_room].add(op["bbox_after"][1] >= 82)
    assert sides[True] == {False}                                # never past the wall with the door
    assert sides[False] == {False, True}


def test_rotate_false_keeps_every_move_unrotated(home):
    rates = {"per_class": {"chair": 1.0, "bed": 1.0}, "removal": 0.0, "displacement": 0.0, "move_fraction": 1.0}
    turns = {}
    for rotate in (True, False):
        model = prepare_floor(home, placement={"rotate": rotate})
        turns[rotate] = {op["rotation_k"] for k in range(8)
                         for op in make_variant(model, k, 0, rates=rates).som.variant.ops if op["action"] == "moved"}
    assert turns[False] == {0}
    assert turns[True] - {0}                                       # with rotation allowed, some move turns


def test_in_memory_som_needs_at_least_one_variant(home):
    with pytest.raises(SomgenError, match="at least 1"):
        somgen.manipulate(home, variants=0, progress=False)


@pytest.mark.parametrize("names", ["door", 5, ["door", 3]])
def test_keepout_classes_must_be_a_list_of_names(names):
    from somgen.manipulation.placement import load_placement

    with pytest.raises(SomgenError, match="keepout_classes must be a list"):
        load_placement({"keepout_classes": names})
    assert load_placement({"keepout_classes": ["door"]}).keepout_classes == ("door",)


def test_channel_masks_of_empty_groups_read_no_data(monkeypatch):
    """Groups without channels (a preset without wall classes) give all-False masks without a pass over the map."""
    from somgen.manipulation import objects

    data = np.full((70, 9, 4), 200, np.uint8)
    monkeypatch.setattr(objects.cv2, "transpose", lambda *a: pytest.fail("the map was read"))
    (mask,) = objects.channel_masks(data, [([], 128)])
    assert mask.shape == (70, 9) and not mask.any()
