"""Shared test fixtures."""

from __future__ import annotations

from pathlib import Path

import pytest

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The third-party RGB-D recordings in ``../shared/data`` (see its README); skip when absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip("../shared/data not found: third-party recordings are needed for this test")
    return SHARED_DATA
