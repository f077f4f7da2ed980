"""Run the somgen CLI in-process and capture its exit status and output."""
from __future__ import annotations

import pytest

from somgen.cli import main


def run_cli(capsys, *args: str) -> tuple[int, str, str]:
    """``somgen ARGS``: returns (exit status, stdout, stderr)."""
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in args])
    out = capsys.readouterr()
    code = exc.value.code if isinstance(exc.value.code, int) else 1
    return code, out.out, out.err
