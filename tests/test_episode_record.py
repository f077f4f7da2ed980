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


def test_render_agent_and_evaluate_refuse_a_malformed_episode_with_the_same_line(tmp_path, capsys):
    """render --episode reads episodes through Episode.from_json as agent and evaluate do: one message."""
    import gzip
    import json

    from cli_helpers import run_cli

    som = tmp_path / "data" / GOOD["info"]["som_path"]
    som.parent.mkdir(parents=True)
    som.write_bytes(b"")      # found as the data root; never read, the episode is refused first
    bad = {**GOOD, "info": {k: v for k, v in GOOD["info"].items() if k != "manipulated_map_path"}}
    episodes = tmp_path / "e.json.gz"
    episodes.write_bytes(gzip.compress(json.dumps({"episodes": [bad]}).encode()))
    preds = tmp_path / "preds"
    preds.mkdir()
    want = f"somgen: error: {episodes}: episode a_0_3 has no info.manipulated_map_path; write episodes with 'somgen episodes'\n"
    root = ["--data-root", tmp_path / "data"]
    for args in (["render", preds, "--episode", "a_0_3", "--episodes", episodes, "--out", tmp_path / "p.png", *root],
                 ["agent", "--episodes", episodes, "--policy", "frontier", "--out", preds, *root],
                 ["evaluate", preds, "--episodes", episodes, *root]):
        code, _, err = run_cli(capsys, *args)
        assert (code, err) == (1, want), args[0]
    assert not (tmp_path / "p.png").exists()


def test_the_info_keys_are_spelled_only_in_the_record_module():
    """The keys ``som_path`` / ``manipulated_map_path`` (a string that is the key, or holds it quoted as in a JSON
    template) only in somgen/episodes/record.py; prose such as help texts may name ``info.som_path``."""
    import ast
    import re
    from pathlib import Path

    import somgen

    root = Path(somgen.__file__).parent
    key = re.compile(r'^(som_path|manipulated_map_path)$|"(som_path|manipulated_map_path)"')
    found = []
    for path in sorted(root.rglob("*.py")):
        if path == root / "episodes" / "record.py":
            continue
        tree = ast.parse(path.read_text())
        found += [f"{path.relative_to(root)}:{n.lineno}" for n in ast.walk(tree)
                  if isinstance(n, ast.Constant) and isinstance(n.value, str) and key.search(n.value)]
    assert found == []
