"""The parts of a robot description: tools, sensors, joint orders, and the error of a bad file.

Conventions (frames, Euler order, joint orders, units) are in docs/conventions.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

JOINT_ORDERS = ("yx", "xy")
DEFAULT_JOINT_EFFORT_NM = 2.0        # URDF <limit effort>: about a hobby servo's stall torque
DEFAULT_JOINT_VELOCITY_DEG_S = 360.0  # URDF <limit velocity>: one turn a second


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


@dataclass(frozen=True)
class Geometry:
    """The bodies as the URDF draws them (``[geometry]`` in the robot file; docs/formats.md).

    Only the URDF's <visual>, <collision> and <inertial> use these; the kinematics (d1_mm,
    d2_mm, the tool) do not. Every value is > 0. Each platform is a disc of
    ``platform_radius_mm`` x ``platform_thickness_mm`` at its origin, each U-joint a cube of edge
    ``joint_block_mm`` at the joint centre, joined to the platforms by rods of ``link_radius_mm``;
    G is a sphere of ``g_radius_mm``. Masses: each moving platform (with its sensor and rods) as a
    uniform disc of ``platform_mass_kg``, each U-joint's cross-piece as a uniform cube of
    ``joint_mass_kg``.
    """

    platform_radius_mm: float = 20.0
    platform_thickness_mm: float = 4.0
    link_radius_mm: float = 3.0
    joint_block_mm: float = 12.0
    g_radius_mm: float = 5.0
    platform_mass_kg: float = 0.05
    joint_mass_kg: float = 0.01

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise ValueError(f"geometry {f.name} must be a finite number > 0, got {v!r}")
            object.__setattr__(self, f.name, float(v))
