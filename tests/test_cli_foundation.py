"""The CLI shell: version, one-line errors, info and render."""
import json

import numpy as np
import pytest
from PIL import Image

from somgen import __version__, write_som
from somgen.render.som import class_image, diff_image
from cli_helpers import run_cli
from somfactory import box_som, variant_of


def test_version(capsys):
    code, out, _ = run_cli(capsys, "--version")
    assert code == 0 and __version__ in out


def test_usage_error_exit_2(capsys):
    code, _, err = run_cli(capsys, "info")
    assert code == 2 and "Missing argument" in err


def test_bad_input_one_line_exit_1(capsys, tmp_path):
    bad = tmp_path / "x.h5"
    bad.write_text("not hdf5")
    code, out, err = run_cli(capsys, "info", bad)
    assert code == 1
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"somgen: error: {bad}: ") and "; " in lines[0]
    assert "Traceback" not in err


def test_debug_shows_traceback(capsys, tmp_path):
    import pytest

    from somgen import SomgenError
    from somgen.cli import main

    with pytest.raises(SomgenError):
        main(["--debug", "info", str(tmp_path / "missing.h5")])


def test_info_counts_objects(capsys, tmp_path):
    path = write_som(tmp_path / "som.h5", box_som())
    code, out, _ = run_cli(capsys, "info", "--json", path)
    assert code == 0
    s = json.loads(out)
    classes = {c["name"]: c for c in s["classes"]}
    assert classes["sofa"]["objects"] == 1 and classes["sofa"]["area_m2"] == round(200 * 0.0025, 3)
    assert classes["chair"]["objects"] == 1 and classes["wall"]["objects"] == 1
    assert s["explorable_m2"] == round(3500 * 0.0025, 3)
    code, out, _ = run_cli(capsys, "info", path)
    assert "sofa" in out and "displacement" in out


def test_render_som_and_variant(capsys, tmp_path):
    som = box_som()
    write_som(tmp_path / "som.h5", som)
    write_som(tmp_path / "variant_00.h5", variant_of(som))
    code, _, _ = run_cli(capsys, "render", tmp_path / "som.h5", "--out", tmp_path / "som.png")
    assert code == 0 and Image.open(tmp_path / "som.png").size[0] > 100
    code, _, _ = run_cli(capsys, "render", tmp_path / "variant_00.h5", "--out", tmp_path / "v.png")
    assert code == 0
    assert Image.open(tmp_path / "v.png").width > Image.open(tmp_path / "som.png").width  # two panels


def test_render_colours():
    som = box_som()
    img = class_image(som)
    sofa = som.preset.colors[som.preset.index("sofa")]
    assert np.array_equal(img[28, 30], sofa)  # sofa only
    assert np.array_equal(img[23, 25], sofa)  # sofa 0.9 beats cushion 0.6
    assert np.array_equal(img[0, 0], [255, 255, 255])  # unexplored
    var = variant_of(som)
    d = diff_image(var, som)
    assert np.array_equal(d[42, 52], [220, 30, 30])  # the removed chair is a change
    assert np.array_equal(d[28, 30], [80, 80, 80])  # the sofa is unchanged


def test_info_of_a_variant_reports_its_changes(capsys, tmp_path):
    som = box_som()
    write_som(tmp_path / "som.h5", som)
    write_som(tmp_path / "variant_00.h5", variant_of(som))
    code, out, _ = run_cli(capsys, "info", "--json", tmp_path / "variant_00.h5")
    assert code == 0
    s = json.loads(out)
    assert s["kind"] == "variant" and s["variant_index"] == 0 and s["seed"] == 7 and s["original"] == "som.h5"
    assert s["changes"] == 1 and s["diff_added"] == 16 and s["diff_removed"] == 0  # the 4 x 4 chair is gone
    assert "chair" not in {c["name"] for c in s["classes"]}
    code, out, _ = run_cli(capsys, "info", tmp_path / "variant_00.h5")
    assert "variant 0 (seed 7) of som.h5: 1 changes, 16 cells added, 0 removed" in out


def test_info_objects_are_components_of_p_at_least_tau(tmp_path):
    from somgen.som.summary import summarise_som

    path = write_som(tmp_path / "som.h5", box_som())
    names = lambda tau: {c["name"] for c in summarise_som(path, tau)["classes"]}  # noqa: E731
    assert "cushion" in names(0.6) and "cushion" not in names(0.61)  # its cells hold p = 0.6 exactly
    assert "sofa" in names(0.9) and "sofa" not in names(0.91)


def test_render_of_a_variant_without_its_original_is_one_line(capsys, tmp_path):
    write_som(tmp_path / "variant_00.h5", variant_of(box_som()))
    code, _, err = run_cli(capsys, "render", tmp_path / "variant_00.h5", "--out", tmp_path / "v.png")
    assert code == 1 and len(err.strip().splitlines()) == 1 and "original SOM som.h5 was not found" in err
    assert not (tmp_path / "v.png").exists()


def test_near_white_classes_are_drawn_grey_in_the_map_and_the_legend():
    from dataclasses import replace

    from somgen.presets import Preset
    from somgen.render.som import _legend_entries, display_colors

    som = box_som()
    wall = som.preset.index("wall")
    classes = list(som.preset.classes)
    classes[wall] = replace(classes[wall], color=(250, 250, 250))
    som = replace(som, preset=Preset(som.preset.name, tuple(classes)))
    assert tuple(display_colors(som)[wall]) == (200, 200, 200)
    assert tuple(class_image(som)[5, 10]) == (200, 200, 200)
    assert dict(_legend_entries(som))["wall"] == (200, 200, 200)


def test_render_an_in_memory_variant_needs_its_original(tmp_path):
    import pytest

    from somgen import SomgenError
    from somgen.render.som import render_som

    som = box_som()
    var = variant_of(som)
    with pytest.raises(SomgenError, match="needs its original"):
        render_som(var, tmp_path / "v.png")
    assert not (tmp_path / "v.png").exists()
    one = Image.open(render_som(som, tmp_path / "s.png"))
    two = Image.open(render_som(var, tmp_path / "v.png", original=som))
    assert two.width > one.width  # the diff panel beside the map
    red = (np.asarray(two.convert("RGB")) == (220, 30, 30)).all(axis=-1)
    assert red.any() and not (np.asarray(one.convert("RGB")) == (220, 30, 30)).all(axis=-1).any()


def test_import_somgen_loads_no_numpy():
    """``import somgen`` (and the CLI module) is light: numpy loads only when a name or command needs it, so
    that the command can set numpy's BLAS threads first."""
    import subprocess
    import sys

    code = ("import sys, somgen, somgen.cli; assert 'numpy' not in sys.modules; assert 'MapGrid' in dir(somgen); "
            "somgen.MapGrid; assert 'numpy' in sys.modules; assert 'MapGrid' in vars(somgen); "
            "assert somgen.errors.SomgenError is somgen.SomgenError")   # submodules still reachable as attributes
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


def test_cli_runs_blas_single_threaded_unless_the_user_says(capsys, monkeypatch):
    """The somgen process defaults OpenBLAS to one thread (its pool costs CPU and competes with somgen's threads);
    a user's own setting is kept."""
    import os
    import subprocess
    import sys

    from somgen import cli

    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "unset")   # recorded, so that teardown restores the absence too
    monkeypatch.delenv("OPENBLAS_NUM_THREADS")
    with pytest.raises(SystemExit):
        cli.main(["--version"])
    assert os.environ["OPENBLAS_NUM_THREADS"] == "1"
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "2")
    with pytest.raises(SystemExit):
        cli.main(["--version"])
    assert os.environ["OPENBLAS_NUM_THREADS"] == "2"
    monkeypatch.delenv("OPENBLAS_NUM_THREADS")                    # run_cli takes the command's default back
    assert run_cli(capsys, "--version")[0] == 0 and "OPENBLAS_NUM_THREADS" not in os.environ
    assert cli.PROCESS_ENV == {"OPENBLAS_NUM_THREADS": "1"}
    # in a fresh `somgen` process numpy's OpenBLAS then has one thread
    probe = ("import sys; from somgen import cli; sys.argv = ['somgen', '--version']\n"
             "try:\n    cli.main()\nexcept SystemExit:\n    pass\n"
             "import numpy, ctypes, pathlib\n"
             "libs = [p for p in pathlib.Path(numpy.__file__).parent.parent.glob('numpy.libs/*openblas*.so*')]\n"
             "if not libs:\n    print('none')\n    raise SystemExit\n"
             "lib = ctypes.CDLL(str(libs[0]))\n"
             "get = next(getattr(lib, n) for n in ('scipy_openblas_get_num_threads64_', 'openblas_get_num_threads64_', "
             "'openblas_get_num_threads') if hasattr(lib, n))\n"
             "print(get())\n")
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    out = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True, check=True).stdout
    if out.strip().splitlines()[-1] == "none":
        pytest.skip("this numpy bundles no OpenBLAS")
    assert out.strip().splitlines()[-1] == "1"
