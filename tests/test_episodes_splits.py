"""The paper's split tables as shipped: totals against the paper, rows, and the per-floor rule."""
from __future__ import annotations

import pytest

from somgen.episodes.splits import SPLIT_FILES, check_episodes_per_floor, floor_counts, load_split
from somgen.errors import SomgenError

# Totals printed in the paper: supplementary tables (scans, floors, episodes) and tab:dataset_detail
# (generated SOMs = floors x 10 variants).
PAPER = {
    "train": (58, 207, 4581881, 2070, "mp3d"),
    "val": (9, 16, 320, 160, "mp3d"),
    "test": (14, 26, 610, 260, "mp3d"),
    "gibson-val": (5, 13, 450, 130, "gibson"),
}


@pytest.mark.parametrize("name", list(SPLIT_FILES))
def test_split_totals_match_the_paper(name):
    split = load_split(name)
    scans, floors, episodes, soms, dataset = PAPER[name]
    assert (len(split.scans), split.num_floors, split.num_episodes) == (scans, floors, episodes)
    assert split.totals == {"scans": scans, "floors": floors, "episodes": episodes}
    assert split.num_floors * 10 == soms
    assert split.dataset == dataset
    assert len({s.scan for s in split.scans}) == scans
    assert all(list(s.floors) == sorted(set(s.floors)) for s in split.scans)


def test_rows_copied_from_the_tables():
    train = {s.scan: s for s in load_split("train").scans}
    assert train["gTV8FGcVJC9"].floors == (0, 1, 2, 3, 4, 6, 10, 11) and train["gTV8FGcVJC9"].episodes == 77186
    assert train["uNb9QFRL6hY"].floors == (1, 4, 5, 6) and train["uNb9QFRL6hY"].episodes == 59613
    assert train["17DRP5sb8fy"].floors == (0,) and train["17DRP5sb8fy"].episodes == 81967
    val = {s.scan: s for s in load_split("val").scans}
    assert val["QUCTc6BB5sX"].floors == (1,) and val["QUCTc6BB5sX"].episodes == 20
    test = {s.scan: s for s in load_split("test").scans}
    assert test["YFuZgdQ5vWj"].floors == (1,) and test["YFuZgdQ5vWj"].episodes == 10
    gibson = {s.scan: s for s in load_split("gibson-val").scans}
    assert gibson["Corozal"].floors == (0, 2, 4) and gibson["Darden"].episodes == 100
    # MP3D splits are disjoint
    names = [{s.scan for s in load_split(n).scans} for n in ("train", "val", "test")]
    assert not (names[0] & names[1]) and not (names[0] & names[2]) and not (names[1] & names[2])


@pytest.mark.parametrize("name", ["val", "test", "gibson-val"])
def test_resampled_splits_get_multiples_of_ten_per_floor(name):
    split = load_split(name)
    assert split.floor_multiple == 10
    for spec in split.scans:
        counts = floor_counts(spec.episodes, len(spec.floors), split.floor_multiple)
        assert sum(counts) == spec.episodes
        assert all(c >= 10 and c % 10 == 0 for c in counts)
        assert max(counts) - min(counts) <= 10
        assert counts == sorted(counts, reverse=True)


def test_train_keeps_the_tables_totals():
    split = load_split("train")
    assert split.floor_multiple == 1
    total = 0
    for spec in split.scans:
        counts = floor_counts(spec.episodes, len(spec.floors), 1)
        assert sum(counts) == spec.episodes and max(counts) - min(counts) <= 1
        total += sum(counts)
    assert total == 4581881


def test_floor_counts_examples_and_bad_input():
    assert floor_counts(50, 4) == [20, 10, 10, 10]
    assert floor_counts(100, 3) == [40, 30, 30]
    assert floor_counts(7, 3, 1) == [3, 2, 2]
    with pytest.raises(ValueError):
        floor_counts(20, 3)      # fewer than 10 per floor
    with pytest.raises(ValueError):
        floor_counts(45, 2)      # not a multiple of 10


@pytest.mark.parametrize("n", [0, 5, 15, -10])
def test_episodes_per_floor_rule(n):
    with pytest.raises(SomgenError, match="multiple of 10"):
        check_episodes_per_floor(n)


def test_unknown_split():
    with pytest.raises(SomgenError, match="unknown split"):
        load_split("minival")
