"""The parts of a robot description: tools, sensors, joint orders, and the error of a bad file.

Conventions (frames, Euler order, joint orders, units) are in docs/conventions.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

JOINT_ORDERS = ("yx", "xy")
HEADING_MODES = ("all", "base", "none")  # the chain estimator's use of the magnetometers (docs/estimators.md)
LOSSES = ("cauchy", "huber")             # its robust loss on the heading residuals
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
    (zeros: the sensor's axes are the platform's). tilt_accuracy_deg, heading_accuracy_deg:
    this sensor's 1-sigma accuracies for the chain estimator, None: ``EstimatorSettings``'.
    """

    platform: int
    node: int | None = None
    port: str | None = None
    can_id: int | None = None
    rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    tilt_accuracy_deg: float | None = None
    heading_accuracy_deg: float | None = None


@dataclass(frozen=True)
class EstimatorSettings:
    """The robot file's ``[estimator]`` table: the chain estimator's settings (docs/estimators.md;
    ``direct`` has none). tilt_accuracy_deg, heading_accuracy_deg: every sensor's 1-sigma
    accuracies, None: the sensor profile's (src/snakesense/data/wt901_profile.toml, the WT901
    datasheet: 0.05 and 1 deg). heading: which magnetometer headings the fit uses, "all",
    "base" (the base sensor's only) or "none" (magnetometer-free). skew_frames: the motion
    allowance, the spread of the sensors' sampling instants about the frame's in frame periods
    (1/sqrt(12): unsynchronised sensors at the frame rate; 0: sampled together). loss,
    robust_threshold (in heading sigmas), max_iterations, unobservable_elevation_deg: as in ss_chain.h.
    """

    tilt_accuracy_deg: float | None = None
    heading_accuracy_deg: float | None = None
    heading: str = "all"
    loss: str = "cauchy"
    robust_threshold: float = 3.0
    max_iterations: int = 10
    unobservable_elevation_deg: float = 10.0
    skew_frames: float = 1.0 / math.sqrt(12.0)

    def __post_init__(self) -> None:
        for key in ("tilt_accuracy_deg", "heading_accuracy_deg", "robust_threshold"):
            v = getattr(self, key)
            if v is None and key != "robust_threshold":
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise ValueError(f"estimator {key} must be a finite number > 0, got {v!r}")
            object.__setattr__(self, key, float(v))
        if self.heading not in HEADING_MODES:
            raise ValueError(f"estimator heading must be one of {', '.join(map(repr, HEADING_MODES))}, got {self.heading!r}")
        if self.loss not in LOSSES:
            raise ValueError(f"estimator loss must be one of {', '.join(map(repr, LOSSES))}, got {self.loss!r}")
        m = self.max_iterations
        if isinstance(m, bool) or not isinstance(m, int) or not 1 <= m <= 1000:
            raise ValueError(f"estimator max_iterations must be an integer 1..1000, got {m!r}")
        e = self.unobservable_elevation_deg
        if isinstance(e, bool) or not isinstance(e, (int, float)) or not (math.isfinite(e) and 0 <= e <= 90):
            raise ValueError(f"estimator unobservable_elevation_deg must be a number in [0, 90], got {e!r}")
        object.__setattr__(self, "unobservable_elevation_deg", float(e))
        k = self.skew_frames
        if isinstance(k, bool) or not isinstance(k, (int, float)) or not (math.isfinite(k) and 0 <= k <= 10):
            raise ValueError(f"estimator skew_frames must be a number in [0, 10] frame periods, got {k!r}")
        object.__setattr__(self, "skew_frames", float(k))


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
