"""scripts/setup.sh finds the system libraries open3d needs, and names the Debian packages of missing ones."""
import os
import subprocess
from pathlib import Path

SETUP = Path(__file__).resolve().parents[1] / "scripts" / "setup.sh"


def _check(env_path: str | None = None) -> str:
    env = dict(os.environ)
    if env_path is not None:
        env["PATH"] = env_path
    return subprocess.run(["bash", str(SETUP), "--check"], capture_output=True, text=True, env=env, check=True).stdout


def test_present_libraries_are_not_reinstalled():
    # This machine runs open3d (the suite imports it), so nothing is missing; a SIGPIPE from a short-circuiting
    # grep under pipefail used to report libraries as missing at random.
    assert [_check() for _ in range(20)] == ["missing: none\n"] * 20


def test_missing_libraries_are_named_by_package(tmp_path):
    fake = tmp_path / "bin"
    fake.mkdir()
    (fake / "ldconfig").write_text("#!/bin/sh\necho '0 libs found in cache'\n")
    (fake / "ldconfig").chmod(0o755)
    out = _check(f"{fake}:/usr/bin:/bin")
    assert out == "missing: libusb-1.0-0 libgomp1 libgl1 libegl1\n"
