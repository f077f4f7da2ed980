"""``pip install somgen[habitat]`` keeps habitat-lab importable whichever is installed first (fresh venvs).

Downloads about 1.5 GB per venv (open3d, numba, OpenCV...), so it runs only with ``SOMGEN_INSTALL_TEST=1``.
Each order ends with the check the issue reported failing: ``import habitat.tasks.nav.nav`` (its maps
module broke with OpenCV 5 / numpy 2), ``import somgen`` and a cv2 whose version is the pinned one.
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
STUBS = Path(__file__).resolve().parent / "stubs"
HABITAT = "habitat-lab==0.3.320260507"
CHECK = ("import cv2, numpy, habitat.tasks.nav.nav, somgen, somgen.habitat; "
         "print(cv2.__version__, numpy.__version__)")

pytestmark = [pytest.mark.slow, pytest.mark.habitat,
              pytest.mark.skipif(os.environ.get("SOMGEN_INSTALL_TEST") != "1",
                                 reason="set SOMGEN_INSTALL_TEST=1 (downloads about 1.5 GB per venv)")]


def pip(venv: Path, *args: str) -> None:
    result = subprocess.run([str(venv / "bin" / "python"), "-m", "pip", "install", "--quiet", *args],
                            capture_output=True, text=True, timeout=3000, check=False)
    assert result.returncode == 0, result.stderr[-3000:]


@pytest.mark.parametrize("order", ["habitat-first", "somgen-first"])
def test_install_order(tmp_path, order):
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=300)
    steps = [[HABITAT], [f"{REPO}[habitat]"]]
    for step in steps if order == "habitat-first" else steps[::-1]:
        pip(venv, *step)
    env = dict(os.environ, PYTHONPATH=str(STUBS), PYTHONWARNINGS="ignore")
    result = subprocess.run([str(venv / "bin" / "python"), "-c", CHECK], capture_output=True, text=True,
                            env=env, cwd=tmp_path, timeout=600, check=False)
    assert result.returncode == 0, result.stderr[-3000:]
    assert result.stdout.split()[-2:] == ["4.11.0", "1.26.4"]
