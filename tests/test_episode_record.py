"""somgen.episodes.record: one validation of episodes for agent, evaluate and render."""
from __future__ import annotations

import pytest

from somgen.episodes.record import DEFAULT_TIME_BUDGET, Episode, read_records
from somgen.errors import SomgenError

GOOD = {"episode_id": "a_0_3", "scene_id": "a/a.glb", "start_position": [1.0, 0.0, 2.0],
        "start_rotation": [0.0, 0.5, 0.0, 0.8660254], "goals": [],
        "info": {"floor": 0, "variant": 3, "som_path": "a/floor_0/som.h5",
                 "manipulated_map_path": "a/floor_0/variant_03.h5"}}


def test_from_json_reads_the_fields(tmp_path):
    ep = Episode.from_json(GOOD)
    assert (ep.episode_id, ep.floor, ep.variant, ep.time_budget) == ("a_0_3", 0, 3, DEFAULT_TIME_BUDGET)
    assert ep.maps(tmp_path) == (tmp_path / "a/floor_0/som.h5", tmp_path / "a/floor_0/variant_03.h5")


@pytest.mark.parametrize("change,what", [
    ({"episode_id": "../x"}, "not a plain string"),
    ({"info": None}, "has no info"),
    ({"info": {**GOOD["info"], "manipulated_map_path": ""}}, "no info.manipulated_map_path"),
    ({"start_position": [1.0, 2.0]}, "no valid start_position"),
    ({"start_rotation": [0, 0, 0, float("nan")]}, "no valid start_rotation"),
    ({"info": {**GOOD["info"], "time_budget": 0}}, "time_budget 0"),
])
def test_bad_episodes_are_one_line_value_errors(change, what):
    with pytest.raises(ValueError, match=what) as info:
        Episode.from_json({**GOOD, **change}, "e.json.gz")
    assert isinstance(info.value, SomgenError) and info.value.path == "e.json.gz"


def test_evaluate_and_agent_use_the_same_rule():
    from somgen.evaluation.run import _episode_refs

    with pytest.raises(SomgenError, match="no valid start_position"):     # evaluate used to accept it
        _episode_refs("e.json.gz", [{**GOOD, "start_position": None}], "/data")
    with pytest.raises(SomgenError, match="appears twice"):
        read_records([GOOD, GOOD], "e.json.gz")
