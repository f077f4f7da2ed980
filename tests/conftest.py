"""Shared fixtures: where the third-party test data lives (``../shared/data`` beside the clone)."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("SOMGEN_SHARED", REPO.parent / "shared"))
SHARED_DATA = SHARED / "data"
SWEETHOME = SHARED_DATA / "sweethome3d"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.fail(f"third-party test data not found at {SHARED_DATA}; set SOMGEN_SHARED")
    return SHARED_DATA
