"""The CLI shell: version, one-line errors, info and render."""
import json

import numpy as np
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
