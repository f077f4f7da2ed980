"""Run the somgen CLI in-process and capture its exit status and output."""
from __future__ import annotations

import os

import pytest

from somgen.cli import PROCESS_ENV, main


def run_cli(capsys, *args: str) -> tuple[int, str, str]:
    """``somgen ARGS``: returns (exit status, stdout, stderr). The environment defaults the command sets for its
    own process (:data:`somgen.cli.PROCESS_ENV`) are taken back afterwards, so that later subprocesses of the
    test session see the environment they were given."""
    before = {key: os.environ.get(key) for key in PROCESS_ENV}
    try:
        with pytest.raises(SystemExit) as exc:
            main([str(a) for a in args])
    finally:
        for key, value in before.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
    out = capsys.readouterr()
    code = exc.value.code if isinstance(exc.value.code, int) else 1
    return code, out.out, out.err
