"""``somgen demo``: the whole pipeline on the bundled synthetic house, and a re-run that skips finished work."""
import json
from pathlib import Path

import pytest

from somgen import read_som
from somgen.episodes.io import read_episodes
from somgen.evaluation.predictions import read_prediction
from cli_helpers import run_cli


@pytest.mark.slow
def test_demo_runs_whole_pipeline_and_resumes(capsys, tmp_path):
    out = tmp_path / "demo"
    code, stdout, err = run_cli(capsys, "demo", "--out", out, "--steps", "100")
    assert code == 0, err
    som_path = out / "soms" / "demo_house" / "floor_0" / "som.h5"
    som = read_som(som_path)
    present = {som.preset.names[c] for c in range(som.num_classes) if (som.data[..., c] > 127).any()}
    assert {"wall", "sofa", "chair", "table", "bed", "toilet"} <= present
    variants = sorted(som_path.parent.glob("variant_*.h5"))
    assert [v.name for v in variants] == [f"variant_{k:02d}.h5" for k in range(10)]
    assert all((read_som(v).variant.diff != 0).any() for v in variants[:2])
    episodes = read_episodes(out / "episodes" / "custom.json.gz")
    assert len(episodes) == 10
    for policy in ("frontier", "prior"):
        preds = sorted((out / "predictions" / policy).glob("*.npz"))
        assert len(preds) == 10
        assert read_prediction(preds[0], som.shape, preds[0].stem).seen.any()
    table = (out / "evaluation" / "table.md").read_text()
    assert "| frontier |" in table and "| prior |" in table and table in stdout
    assert (out / "evaluation" / "curves.png").stat().st_size > 1000
    summary = json.loads((out / "demo_summary.json").read_text())
    assert len(summary["renders"]) >= 4 and all(Path(r).is_file() for r in summary["renders"])
    before = {p: p.stat().st_mtime_ns for p in [som_path, *variants]}
    code, _, err = run_cli(capsys, "demo", "--out", out, "--steps", "100")
    assert code == 0, err
    assert {p: p.stat().st_mtime_ns for p in before} == before  # finished SOMs and variants are not rewritten


def test_demo_refuses_bad_settings_before_doing_any_work(capsys, tmp_path):
    out = tmp_path / "demo"
    for args, what in ((["--episodes-per-floor", "15"], "episodes-per-floor 15"), (["--steps", "0"], "steps")):
        code, _, err = run_cli(capsys, "demo", "--out", out, *args)
        assert code == 1 and len(err.strip().splitlines()) == 1 and what in err
    from somgen import SomgenError
    from somgen.demo import demo

    for policies in (("frontier", "greedy"), ()):
        with pytest.raises(SomgenError, match="policy"):
            demo(out, policies=policies, progress=False)
    assert not out.exists()
