"""Every script in examples/ runs to completion (each writes only into the folder it is given)."""
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = sorted((Path(__file__).resolve().parents[1] / "examples").glob("*.py"))
#: Examples over ~10 s on a 2-core machine: run in the full suite, not in ``make test-fast``.
SLOW = {"build_som", "import_sweethome3d"}


@pytest.mark.parametrize("script", [pytest.param(p, marks=[pytest.mark.slow] if p.stem in SLOW else [])
                                    for p in EXAMPLES], ids=[p.stem for p in EXAMPLES])
def test_example_runs(script, tmp_path):
    result = subprocess.run([sys.executable, str(script), str(tmp_path / "out")], cwd=tmp_path,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    assert result.stdout.strip(), "an example should say what it did"
    assert any((tmp_path / "out").rglob("*")), "an example should write its results"
