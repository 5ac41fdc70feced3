"""Shared pytest fixtures."""

from pathlib import Path

import pytest

from snakesense import Robot

REPO_ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def repo_root() -> Path:
    """The repository's root directory."""
    return REPO_ROOT


@pytest.fixture
def testdata_dir(repo_root: Path) -> Path:
    """repo/testdata, the shared test vectors."""
    return repo_root / "testdata"


@pytest.fixture
def robot_file(tmp_path: Path, request: pytest.FixtureRequest) -> Path:
    """The test module's ROBOT_TOML text written to tmp_path/robot.toml."""
    path = tmp_path / "robot.toml"
    path.write_text(request.module.ROBOT_TOML)
    return path


@pytest.fixture
def robot(robot_file: Path) -> Robot:
    """The robot of the test module's ROBOT_TOML."""
    return Robot.from_toml(robot_file)
