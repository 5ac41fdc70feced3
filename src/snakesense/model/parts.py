"""The parts of a robot description: tools, sensors, joint orders, and the error of a bad file.

Conventions (frames, Euler order, joint orders, units) are in docs/conventions.md.
"""

from __future__ import annotations

from dataclasses import dataclass

JOINT_ORDERS = ("yx", "xy")


class RobotFileError(ValueError):
    """A robot description is invalid; the message names the file and the key."""


@dataclass(frozen=True)
class Tool:
    """Pose of the end-effector point G relative to platform Pn."""

    xyz_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)  # ZYX, like the sensors


@dataclass(frozen=True)
class Sensor:
    """One IMU: the platform it sits on, how it is reached, and how it is mounted.

    node: snakesense CAN node id (docs/can.md); port: serial port of a WT901 on USB;
    can_id: CAN id of a WitMotion CAN sensor; rpy_deg: platform_from_sensor, ZYX degrees
    (zeros: the sensor's axes are the platform's).
    """

    platform: int
    node: int | None = None
    port: str | None = None
    can_id: int | None = None
    rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
