"""The type check covers the whole package and stays so: no module is excused, ``make lint`` (and so ``make
test`` and ``.ci/run``) runs it as configured, and the one Python 3.10 gap it found (no ``tomllib``) stays fixed."""
from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _mypy_config() -> dict:
    return tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["mypy"]


def test_mypy_excuses_no_module_of_the_package():
    cfg = _mypy_config()
    assert cfg["files"] == ["src/somgen"] and "exclude" not in cfg
    assert cfg["python_version"] == "3.10"  # the oldest Python of requires-python
    assert cfg["check_untyped_defs"] is True
    assert "ignore_missing_imports" not in cfg  # only named third-party packages may be missing
    for override in cfg.get("overrides", []):
        assert not override.get("ignore_errors"), override["module"]
        assert set(override) <= {"module", "ignore_missing_imports"}, override
        for pattern in override["module"]:
            top = pattern.split(".")[0]
            assert top != "somgen" and top not in sys.stdlib_module_names, pattern


def test_lint_runs_mypy_over_everything():
    make = (REPO / "Makefile").read_text(encoding="utf-8")
    lint = re.search(r"^lint:.*\n((?:\t.*\n)+)", make, re.M)
    assert lint is not None
    assert "\t$(VENV)/bin/mypy\n" in lint.group(1)  # no paths or flags: pyproject's files and settings
    assert re.search(r"^test: .*\blint\b", make, re.M)
    assert "make test" in (REPO / ".ci" / "run").read_text(encoding="utf-8")


def test_somgen_toml_is_read_without_tomllib(tmp_path):
    """As on Python 3.10: no ``tomllib``, the ``tomli`` backport (here the same module under that name)."""
    code = (
        "import collections, sys, tomllib\n"
        "import somgen\n"
        "sys.modules['tomli'] = tomllib\n"
        "sys.modules['tomllib'] = None\n"
        "V = collections.namedtuple('V', 'major minor micro releaselevel serial')\n"
        "sys.version_info = V(3, 10, 13, 'final', 0)\n"
        "from somgen.project import data_root\n"
        "print(data_root(cwd=sys.argv[1]))\n"
    )
    (tmp_path / "somgen.toml").write_text('[somgen]\ndata_root = "data"\n')
    env = {"PATH": "/usr/bin:/bin", "PYTHONPATH": str(REPO / "src")}
    out = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True, text=True, env=env,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == str(tmp_path / "data")
