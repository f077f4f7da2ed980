"""The one resume rule across stages: skip on a matching fingerprint, else one line naming the change."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from boxscenes import room_boxes, write_glb
from cli_helpers import run_cli
from somgen import read_som
from somgen.fingerprint import Fingerprint, changes, resume
from somgen.errors import SomgenError

ROOM = room_boxes(0, 0, 5, 4) + [("chair", (1.0, 0.0, 1.0), (1.6, 0.8, 1.6)), ("table", (3.0, 0.0, 2.0), (4.2, 0.75, 3.0)),
                                 ("sofa", (0.5, 0.0, 2.6), (2.5, 0.8, 3.4))]
ANY_REMOVAL = Path(__file__).parent / "configs" / "any_removal.json"   # the tiny house has one object per class
FAST = ["--headings", "0,90,180", "--image-size", "24x24"]


@pytest.fixture()
def scene(tmp_path):
    (tmp_path / "house").mkdir()
    glb = tmp_path / "house" / "house.glb"
    write_glb(glb, ROOM)
    return glb


def _err_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    return lines[0]


def test_fingerprint_changes_name_what_differs():
    a = Fingerprint("s", {"resolution": 0.05, "seed": 0}, {"x.glb": "a" * 64})
    b = Fingerprint("s", {"resolution": 0.1, "seed": 0}, {"x.glb": "b" * 64, "labels.json": "c" * 64})
    assert changes(a.to_dict(), a) == [] and a.digest == Fingerprint("s", {"seed": 0, "resolution": 0.05},
                                                                      {"x.glb": "a" * 64}).digest
    assert changes(a.to_dict(), b) == ["setting resolution: 0.05 -> 0.1", "new input labels.json",
                                       "input x.glb: content changed"]
    assert resume("p", False, None, a, False) is False                 # nothing there: build
    assert resume("p", True, json.dumps(a.to_dict()), a, False) is True  # same: skip
    assert resume("p", True, a.to_dict(), a, True) is False              # same, --overwrite: rebuild
    assert resume("p", True, a.to_dict(), b, True) is False
    with pytest.raises(SomgenError, match=r"^p: exists but was made differently: setting resolution.*overwrite=True"):
        resume("p", True, a.to_dict(), b, False)
    with pytest.raises(FileExistsError, match="no fingerprint"):        # an OutputExistsError is a FileExistsError
        resume("p", True, None, b, False)


def test_a_refusal_names_the_first_four_changes_and_counts_the_rest():
    old = Fingerprint("s", {f"k{i}": 0 for i in range(6)})
    with pytest.raises(SomgenError) as info:
        resume("p", True, old.to_dict(), Fingerprint("s", {f"k{i}": 1 for i in range(6)}), False)
    assert info.value.what == ("exists but was made differently: setting k0: 0 -> 1; setting k1: 0 -> 1; "
                               "setting k2: 0 -> 1; setting k3: 0 -> 1 and 2 more")


def test_an_output_marked_incomplete_is_never_kept(caplog):
    from somgen.fingerprint import left_out

    a = Fingerprint("s", {"seed": 0})
    marked = a.incomplete(["f0", "f1"])
    assert left_out(marked) == ["f0", "f1"]
    assert marked["settings"] == {"seed": 0, "incomplete": ["f0", "f1"]} and left_out(a.to_dict()) == []
    with caplog.at_level("INFO", logger="somgen"):
        assert resume("p", True, marked, a, False) is False                        # same settings: rebuilt
        assert resume("p", True, json.dumps(marked), Fingerprint("s", {"seed": 1}), False) is False  # others: not refused
    assert [r.getMessage() for r in caplog.records] == ["p: incomplete (a keep-going run left out f0, f1), building it again"] * 2
    assert resume("p", True, {"settings": {"incomplete": ["x"]}}, a, False) is False   # even without the rest


def test_build_som_reruns(scene, tmp_path, capsys):
    out = tmp_path / "out"
    som = out / "house" / "floor_0" / "som.h5"
    code, _, err = run_cli(capsys, "-q", "build-som", scene, *FAST, "--out", out)
    assert code == 0, err
    first, stamp = som.read_bytes(), som.stat().st_mtime_ns
    # same settings: skipped, nothing rewritten
    code, _, err = run_cli(capsys, "-q", "build-som", scene, *FAST, "--out", out)
    assert code == 0 and som.stat().st_mtime_ns == stamp
    report = (out / "house" / "build_report.json").read_text()
    assert json.loads(report)["floors"][0]["skipped"] is True
    # changed settings: one line naming the setting, the map and the report untouched
    code, _, err = run_cli(capsys, "build-som", scene, *FAST, "--resolution", "0.1", "--out", out)
    assert code == 1 and "setting resolution: 0.05 -> 0.1" in _err_line(err) and "--overwrite" in err
    code, _, err = run_cli(capsys, "build-som", scene, "--headings", "0,90,180", "--image-size", "32x32", "--hfov", "60",
                           "--out", out)
    line = _err_line(err)
    assert code == 1 and "setting capture.hfov: 90.0 -> 60.0" in line and "setting capture.width: 24 -> 32" in line
    assert som.read_bytes() == first and (out / "house" / "build_report.json").read_text() == report
    # a different scene of the same name: refused, not mixed with the old floor
    write_glb(scene, ROOM[:-1])
    code, _, err = run_cli(capsys, "build-som", scene, *FAST, "--out", out)
    assert code == 1 and "input house.glb: content changed" in _err_line(err)
    # --overwrite rebuilds exactly what a fresh run writes
    code, _, err = run_cli(capsys, "-q", "build-som", scene, *FAST, "--overwrite", "--out", out)
    assert code == 0, err
    code, _, err = run_cli(capsys, "-q", "build-som", scene, *FAST, "--out", tmp_path / "fresh")
    assert som.read_bytes() == (tmp_path / "fresh" / "house" / "floor_0" / "som.h5").read_bytes() != first
    assert read_som(som).meta["fingerprint"]["inputs"]["house.glb"] == read_som(som).meta["source_sha256"]


def test_rebuilt_som_refuses_its_old_variants(scene, tmp_path, capsys):
    out = tmp_path / "out"
    som = out / "house" / "floor_0" / "som.h5"
    assert run_cli(capsys, "-q", "build-som", scene, *FAST, "--out", out)[0] == 0
    code, _, err = run_cli(capsys, "-q", "manipulate", som, "--variants", "2", "--min-area", "4", "--config", ANY_REMOVAL)
    assert code == 0, err
    variant = som.parent / "variant_00.h5"
    stamp = variant.stat().st_mtime_ns
    assert run_cli(capsys, "-q", "manipulate", som, "--variants", "2", "--min-area", "4", "--config", ANY_REMOVAL)[0] == 0
    assert variant.stat().st_mtime_ns == stamp                                   # same settings: skipped
    code, _, err = run_cli(capsys, "manipulate", som, "--variants", "2", "--min-area", "5", "--tau", "0.6", "--config", ANY_REMOVAL)
    assert code == 1 and "setting min_area_cells: 4 -> 5" in _err_line(err) and "setting tau: 0.5 -> 0.6" in err
    assert run_cli(capsys, "-q", "build-som", scene, *FAST, "--resolution", "0.1", "--overwrite", "--out", out)[0] == 0
    code, _, err = run_cli(capsys, "manipulate", som, "--variants", "2", "--min-area", "4", "--config", ANY_REMOVAL)
    assert code == 1 and "input som.h5: content changed" in _err_line(err)
    assert run_cli(capsys, "-q", "manipulate", som, "--variants", "2", "--min-area", "4", "--config", ANY_REMOVAL, "--overwrite")[0] == 0
    v = read_som(variant)
    assert v.grid.resolution == 0.1 and v.meta["fingerprint"]["stage"] == "manipulate"
    assert isinstance(v.meta["manipulation"], dict) and v.meta["manipulation"]["min_area_cells"] == 4


def test_quiet_after_the_subcommand_and_keep_going_builds_the_good_scenes(scene, tmp_path, capsys):
    bad = tmp_path / "bad.glb"
    bad.write_bytes(b"not a mesh")
    out = tmp_path / "out"
    code, stdout, err = run_cli(capsys, "build-som", bad, scene, *FAST, "--out", out, "--keep-going", "-q")
    assert code == 1 and stdout == ""                          # -q after the subcommand: nothing on stdout
    lines = err.splitlines()        # one line per failed scene, then the count
    assert len(lines) == 2 and lines[0].startswith(f"somgen: error: {bad}: ") and "bad.glb" in lines[0]
    assert lines[1] == "somgen: error: 1 of 2 scenes failed; fix them and run again (finished outputs are kept)"
    assert (out / "house" / "floor_0" / "som.h5").is_file()   # the good scene after the bad one was built
    code, stdout, err = run_cli(capsys, "build-som", bad, scene, *FAST, "--out", tmp_path / "stop")
    assert code == 1 and "bad.glb" in _err_line(err) and not (tmp_path / "stop" / "house").exists()
    code, stdout, _ = run_cli(capsys, "build-som", scene, *FAST, "--out", out, "--quiet")
    assert code == 0 and stdout == ""
    code, stdout, _ = run_cli(capsys, "build-som", scene, *FAST, "--out", out)
    assert code == 0 and stdout.startswith(str(out / "house" / "floor_0" / "som.h5") + ": ")


def test_manipulate_jobs_2_shows_progress(scene, tmp_path, capsys):
    out = tmp_path / "out"
    assert run_cli(capsys, "-q", "build-som", scene, *FAST, "--out", out)[0] == 0
    code, _, err = run_cli(capsys, "manipulate", out / "house" / "floor_0" / "som.h5", "-n", "3", "--min-area", "4", "--config", ANY_REMOVAL,
                           "--jobs", "2")
    assert code == 0 and "manipulate: " in err and "variant" in err


def test_build_som_takes_capture_settings_and_the_keywords_still_work(scene, tmp_path):
    from somgen.capture.views import CaptureSettings
    from somgen.som.build import build_som

    a = build_som(scene, tmp_path / "a", headings=(0, 90, 180), width=24, height=24, progress=False)
    b = build_som(scene, tmp_path / "b", capture=CaptureSettings(headings=(0, 90, 180), width=24, height=24),
                  progress=False)
    assert a.paths[0].read_bytes() == b.paths[0].read_bytes()
    assert b.paths == [tmp_path / "b" / "house" / "floor_0" / "som.h5"] and b.report.name == "build_report.json"


@pytest.mark.parametrize("command", ["build-som x.glb --out o", "manipulate x.h5", "episodes --split custom --soms s",
                                     "agent -e e.json.gz --policy random --out o", "evaluate -e e.json.gz --out o",
                                     "demo"])
def test_every_jobs_option_refuses_less_than_one(command, capsys):
    code, _, err = run_cli(capsys, *command.split(), "--jobs", "-5")
    assert code == 2 and "'--jobs'" in err and "-5 is not in the range 1<=x<=1024" in err


def test_a_stage_whose_outputs_changed_bumps_its_own_format_version():
    """build-som's bumps (the coherent traversal, then Embree capped at AVX2) do not refuse the outputs of
    stages that did not change: a manipulate record of the shared version still matches, a build-som record of
    it or of build-som's previous version does not."""
    from somgen.fingerprint import FORMAT_VERSION, Fingerprint, changes

    assert Fingerprint("build-som").format_version == FORMAT_VERSION + 2
    previous = {"stage": "build-som", "format_version": FORMAT_VERSION + 1, "settings": {}, "inputs": {}}
    assert changes(previous, Fingerprint("build-som"))
    for stage in ("manipulate", "episodes", "evaluate"):
        assert Fingerprint(stage).format_version == FORMAT_VERSION
    old = {"stage": "manipulate", "format_version": FORMAT_VERSION, "settings": {}, "inputs": {}}
    assert changes(old, Fingerprint("manipulate")) == []
    assert changes({**old, "stage": "build-som"}, Fingerprint("build-som"))
    assert Fingerprint("build-som", format_version=1).format_version == 1
