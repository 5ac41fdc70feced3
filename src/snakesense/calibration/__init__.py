"""Calibration and commissioning: each sensor's mounting measured from data, and a check of a
new robot's wiring and conventions (docs/calibration.md). The stage between the frame assembler
and the estimator: its result is a calibration file (snakesense.model.calibration) that the
estimators apply through the robot (``robot.with_calibration``).

    rec = read_recording("run.csv", robot)                        # or record_source(SRC, robot, 3)
    cal = reference_pose(robot, rec.window(0.5, 3.0))             # the paper's rods: all parallel to P0
    cal, report = free_motion(robot, rec.window(3, None), reference=rec.window(1, 2))
    write_calibration(cal, "calibration.toml")
    findings = check(robot, rec)                                  # swapped sensors, 90 deg mounts, ...

    reference   reference-pose calibration: stillness check, SO(3) means, mountings
    motion      calibration from free motion: the U-joint (no twist) constraint, least squares
    check       the commissioning check
    live        the reference-pose calibration of a running pipeline (the viewer's Calibrate button)
    recording   the input: frames from a file or a live source
"""

from __future__ import annotations

from pathlib import Path

from ..io.atomic import atomic_output
from ..model.calibration import Calibration
from .motion import ExcitationError, MotionReport, free_motion
from .recording import Recording, parse_span, read_recording, record_source
from .reference import HEADING_SPREAD_MAX_DEG, TILT_SPREAD_MAX_DEG, StillnessError, reference_pose


def write_calibration(calibration: Calibration, path: str | Path) -> None:
    """Write a calibration file (docs/formats.md) atomically: whole or not at all."""
    with atomic_output(path, "w") as f:
        f.write(calibration.to_toml())


__all__ = ["ExcitationError", "HEADING_SPREAD_MAX_DEG", "MotionReport", "Recording", "StillnessError",
           "TILT_SPREAD_MAX_DEG", "free_motion", "parse_span", "read_recording", "record_source", "reference_pose",
           "write_calibration"]
