"""Shared pytest fixtures."""

from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def repo_root() -> Path:
    """The repository's root directory."""
    return REPO_ROOT


@pytest.fixture
def testdata_dir(repo_root: Path) -> Path:
    """repo/testdata, the shared test vectors."""
    return repo_root / "testdata"
