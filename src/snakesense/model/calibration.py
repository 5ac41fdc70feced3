"""Calibration files: each sensor's mounting on its platform, measured (docs/formats.md)."""

from __future__ import annotations

from pathlib import Path
from typing import Any


class CalibrationError(ValueError):
    """A calibration file cannot be used."""


def load_calibration(path: str | Path) -> Any:
    """The calibration stage of the pipeline, from a calibration file.

    Calibration files come with a later issue; until then every file is refused.
    """
    raise CalibrationError(f"{path}: calibration files are not supported yet")
