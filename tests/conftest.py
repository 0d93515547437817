"""Shared fixtures."""

from __future__ import annotations

from pathlib import Path

import pytest

REALWORLD = Path(__file__).resolve().parents[1].parent / "shared" / "realworld"


@pytest.fixture
def realworld() -> Path:
    """The third-party logs in ../shared/realworld (skipped when absent)."""
    if not REALWORLD.is_dir():
        pytest.skip(f"third-party logs not present at {REALWORLD}")
    return REALWORLD
