"""The project conventions: the data root's order of precedence, its folders, and --shard."""
from __future__ import annotations

import pytest

from somgen.errors import SomgenError
from somgen.project import data_root, evaluation_dir
from somgen.shard import parse_shard, select_shard


def test_data_root_precedence(tmp_path, monkeypatch):
    monkeypatch.delenv("SOMGEN_DATA_ROOT", raising=False)
    assert data_root(cwd=tmp_path) == tmp_path / "somgen-data"
    (tmp_path / "somgen.toml").write_text('[somgen]\ndata_root = "data"\n')
    assert data_root(cwd=tmp_path) == tmp_path / "data"
    monkeypatch.setenv("SOMGEN_DATA_ROOT", "env-data")
    assert data_root(cwd=tmp_path) == tmp_path / "env-data"
    assert data_root("given", cwd=tmp_path) == tmp_path / "given"


def test_bad_config_is_one_line(tmp_path, monkeypatch):
    monkeypatch.delenv("SOMGEN_DATA_ROOT", raising=False)
    (tmp_path / "somgen.toml").write_text("data_root = [1, 2\n")
    with pytest.raises(SomgenError, match="somgen.toml: cannot read it"):
        data_root(cwd=tmp_path)
    (tmp_path / "somgen.toml").write_text("data_root = 5\n")
    with pytest.raises(SomgenError, match="data_root must be a folder name"):
        data_root(cwd=tmp_path)


def test_evaluation_dir_beside_predictions(tmp_path):
    assert evaluation_dir(tmp_path / "predictions" / "frontier") == tmp_path / "evaluation" / "frontier"
    assert evaluation_dir(tmp_path / "mypreds") == tmp_path / "mypreds" / "evaluation"


def test_shards_are_disjoint_and_cover_everything():
    items = list(range(23))
    shards = [select_shard(items, parse_shard(f"{i}/4")) for i in range(4)]
    assert sorted(sum(shards, [])) == items
    assert shards[1] == [1, 5, 9, 13, 17, 21]
    assert select_shard(items, None) == items


@pytest.mark.parametrize("bad", ["4/4", "-1/3", "a/b", "3", "1/0"])
def test_bad_shards_are_refused(bad):
    with pytest.raises(SomgenError):
        parse_shard(bad)
