"""``somgen.data.MapPairs`` and its torch adapter: the windows and channels read equal the SOM's arrays."""
from __future__ import annotations

import numpy as np
import pytest
from envhelpers import CHAIR, TABLE, one_room, rooms

from somgen import SomgenError, read_som
from somgen.data import MapPairs


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("pairs")
    return {"rooms": rooms(root), "room": one_room(root), "root": root}


def test_occupancy_windows_equal_the_som_arrays(data):
    pairs = MapPairs(data["rooms"], window=64)
    assert len(pairs) == 3
    item = pairs[1]
    gt = read_som(data["root"] / "h/floor_0/som.h5")
    m0 = read_som(data["root"] / "h/floor_0/variant_00.h5")
    r, c = (int(v) for v in gt.grid.world_to_cell(1.5, 1.5))  # episode 1 starts at (1.5, 1.5)
    assert item["origin"] == (r - 32, c - 32)
    rows, cols = slice(r - 32, r + 32), slice(c - 32, c + 32)
    assert item["current"].dtype == np.uint8 and item["current"].shape == (2, 64, 64)
    np.testing.assert_array_equal(item["current"][0], np.round(gt.occupancy()[rows, cols] * 255))
    np.testing.assert_array_equal(item["current"][1], gt.data[rows, cols, gt.num_classes])
    np.testing.assert_array_equal(item["outdated"][0], np.round(m0.occupancy()[rows, cols] * 255))
    np.testing.assert_array_equal(item["diff"], m0.variant.diff[rows, cols])
    assert item["channels"] == ["occupancy", "explorable"] and item["episode"]["episode_id"] == "1"


def test_windows_off_the_grid_are_zero_and_channels_are_chosen(data):
    pairs = MapPairs(data["room"], window=100, channels=["chair", "table", 42])
    item = pairs[0]  # the start is the room's centre (40, 40): the 100-cell window overhangs by 10
    assert item["origin"] == (-10, -10) and item["channels"] == ["chair", "table", "explorable"]
    chair, table, explorable = item["current"]
    assert chair[10 + CHAIR[0].start, 10 + CHAIR[1].start] == 255 and chair.sum() == 16 * 255
    assert table.sum() == 0 and item["outdated"][1].sum() == 9 * 255
    assert explorable[:10].sum() == 0 and (explorable[10:90, 10:90] == 255).all()
    assert item["diff"].sum() == 16 - 9 and item["diff"][10 + TABLE[0].start, 10 + TABLE[1].start] == -1
    full = MapPairs(data["room"], window=None, channels=None)[0]
    assert full["current"].shape == (43, 80, 80) and full["origin"] == (0, 0)
    with pytest.raises(SomgenError, match="has no channels"):
        MapPairs(data["room"], channels=["unicorn"])


def test_torch_adapter_keeps_uint8(data):
    import torch
    from torch.utils.data import DataLoader

    from somgen.learn.torch_data import TorchMapPairs

    batch = next(iter(DataLoader(TorchMapPairs(data["rooms"], window=32), batch_size=3)))
    assert batch["outdated"].dtype == torch.uint8 and batch["outdated"].shape == (3, 2, 32, 32)
    assert batch["diff"].dtype == torch.int8 and batch["episode_id"] == ["0", "1", "2"]
