"""Calibration files: each sensor's measured mounting on its platform (format: docs/formats.md).

A calibration file is written by ``snakesense calibrate`` (snakesense.calibration) and applied
with ``--calibration FILE`` or ``robot.with_calibration(path)``: every sensor it covers gets
the file's mounting rotation platform_from_sensor in place of the robot file's ``rpy_deg``
(the full rotation, not a correction of it). A file names the robot it was made for (name,
module count, joint order); applying it to another robot is a CalibrationError.

    format = "snakesense-calibration"
    version = 1
    robot = "python-n4"          # the robot file's name, modules and joint order
    modules = 4
    joint_order = "yx"
    method = "reference"         # "reference" (the reference pose) or "motion" (free motion)
    base = "sensor"              # what defines P0: "sensor", "level" or "joints" (see docs/calibration.md)
    created = "2025-06-01T12:00:00Z"
    input = "angles.csv"
    window_s = [0.0, 3.0]        # seconds from the input's first frame
    window_t_s = [0.01, 3.01]    # the same stretch on the input's clock (t_s)
    frames = 300
    reference_s = [1.0, 2.0]     # motion with --reference only
    assumptions = ["..."]        # what the data could not tell, and what was assumed instead
    [[sensor]]                   # one per sensor covered
    platform = 0
    rpy_deg = [0.0, 0.0, 0.0]    # platform_from_sensor, ZYX degrees (docs/conventions.md)
    change_deg = 0.0             # rotation angle from the robot file's mounting at calibration time
    uncertainty_deg = [0.0, 0.0, 0.1]   # predicted 1-sigma about the platform's x, y, z
    ...                          # per-method residuals (docs/formats.md)
    [[joint]]                    # one per joint 1..n
    joint = 1
    twist_rms_before_deg = 1.9
    twist_rms_after_deg = 1.4
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .parts import JOINT_ORDERS
from .tomlfile import read_toml

if TYPE_CHECKING:
    from .robot import Robot

FORMAT = "snakesense-calibration"
VERSION = 1
METHODS = ("reference", "motion")
BASES = ("sensor", "level", "joints")
# per-sensor and per-joint residual keys (all optional, numbers): docs/formats.md
SENSOR_RESIDUALS = ("tilt_spread_deg", "heading_spread_deg", "samples")
JOINT_RESIDUALS = ("twist_rms_before_deg", "twist_rms_after_deg", "twist_mean_before_deg", "twist_mean_after_deg",
                   "x_mean_before_deg", "y_mean_before_deg", "x_mean_after_deg", "y_mean_after_deg")
_TOP_KEYS = ("format", "version", "robot", "modules", "joint_order", "method", "base", "created", "input",
             "window_s", "window_t_s", "frames", "reference_s", "assumptions", "sensor", "joint")
_SENSOR_KEYS = ("platform", "rpy_deg", "change_deg", "uncertainty_deg") + SENSOR_RESIDUALS
_JOINT_KEYS = ("joint",) + JOINT_RESIDUALS
DECIMALS = 6  # every number is stored rounded to 6 decimals (1 µdeg), so a file reads back exactly


class CalibrationError(ValueError):
    """A calibration file cannot be read, or does not fit the robot; the message names the file."""


def _round(v: float) -> float:
    r = round(float(v), DECIMALS)
    return 0.0 if r == 0 else r


def _residuals(values: dict[str, float], known: tuple[str, ...], what: str) -> dict[str, float]:
    """Known residuals only, rounded, in the order of ``known``; non-finite ones left out."""
    unknown = set(values) - set(known)
    if unknown:
        raise ValueError(f"unknown {what} residuals {sorted(unknown)}; known: {', '.join(known)}")
    return {k: _round(values[k]) for k in known if k in values and math.isfinite(values[k])}


@dataclass(frozen=True)
class SensorCalibration:
    """One sensor's measured mounting.

    rpy_deg: platform_from_sensor as ZYX roll, pitch, yaw degrees (replaces the robot file's);
    change_deg: its rotation angle from the robot file's mounting when calibrated;
    uncertainty_deg: predicted 1-sigma of the estimate about the platform's x, y, z axes (None: not given);
    residuals: method-specific numbers (SENSOR_RESIDUALS), e.g. the stillness spreads.
    """

    platform: int
    rpy_deg: tuple[float, float, float]
    change_deg: float = 0.0
    uncertainty_deg: tuple[float, float, float] | None = None
    residuals: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "rpy_deg", tuple(_round(v) for v in self.rpy_deg))
        object.__setattr__(self, "change_deg", _round(self.change_deg))
        if self.uncertainty_deg is not None:
            object.__setattr__(self, "uncertainty_deg", tuple(_round(v) for v in self.uncertainty_deg))
        object.__setattr__(self, "residuals", _residuals(self.residuals, SENSOR_RESIDUALS, "sensor"))


@dataclass(frozen=True)
class JointResidual:
    """Residuals of joint j (1..n) before and after the calibration (JOINT_RESIDUALS, degrees)."""

    joint: int
    values: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "values", _residuals(self.values, JOINT_RESIDUALS, "joint"))


@dataclass(frozen=True)
class Calibration:
    """The contents of a calibration file (module docstring; docs/formats.md)."""

    robot: str
    modules: int
    joint_order: str
    method: str
    sensors: tuple[SensorCalibration, ...]
    base: str = "sensor"
    created: str = ""
    input: str = ""
    window_s: tuple[float, float] | None = None
    window_t_s: tuple[float, float] | None = None
    frames: int = 0
    reference_s: tuple[float, float] | None = None
    assumptions: tuple[str, ...] = ()
    joints: tuple[JointResidual, ...] = ()
    source: str = "<calibration>"  # where it was read from, for errors (not stored)

    def __post_init__(self) -> None:
        for key in ("window_s", "window_t_s", "reference_s"):
            value = getattr(self, key)
            if value is not None:
                object.__setattr__(self, key, tuple(_round(v) for v in value))
        object.__setattr__(self, "sensors", tuple(sorted(self.sensors, key=lambda s: s.platform)))
        object.__setattr__(self, "assumptions", tuple(self.assumptions))
        object.__setattr__(self, "joints", tuple(sorted(self.joints, key=lambda j: j.joint)))

    @property
    def platforms(self) -> list[int]:
        """The platforms whose sensors the file covers."""
        return [s.platform for s in self.sensors]

    def check_robot(self, robot: Robot, robot_source: str | None = None) -> None:
        """CalibrationError unless the file was made for ``robot`` (name, modules, joint order)."""
        theirs = f"robot '{self.robot}' ({self.modules} modules, joint_order \"{self.joint_order}\")"
        ours = f"robot '{robot.name}' ({robot.modules} modules, joint_order \"{robot.joint_order}\")"
        where = f" of {robot_source}" if robot_source else ""
        if (self.robot, self.modules, self.joint_order) != (robot.name, robot.modules, robot.joint_order):
            raise CalibrationError(f"{self.source}: made for {theirs}, not for {ours}{where}; calibrate this "
                                   "robot (snakesense calibrate) or use its own calibration file")
        bad = [p for p in self.platforms if p > robot.modules]
        if bad:
            raise CalibrationError(f"{self.source}: [[sensor]] platform {bad[0]} is beyond the robot's platforms "
                                   f"0..{robot.modules}")

    def apply(self, robot: Robot) -> Robot:
        """``robot`` with every covered sensor's mounting replaced by the measured one."""
        self.check_robot(robot)
        mounting = {s.platform: s.rpy_deg for s in self.sensors}
        sensors = tuple(dataclasses.replace(s, rpy_deg=mounting.get(s.platform, s.rpy_deg)) for s in robot.sensors)
        return dataclasses.replace(robot, sensors=sensors)

    def to_toml(self) -> str:
        """The file's text (read back by ``read_calibration`` to an equal Calibration)."""
        lines = ["# snakesense calibration: each sensor's mounting platform_from_sensor, measured (docs/formats.md)",
                 f"format = {_str(FORMAT)}", f"version = {VERSION}", f"robot = {_str(self.robot)}",
                 f"modules = {self.modules}", f"joint_order = {_str(self.joint_order)}",
                 f"method = {_str(self.method)}", f"base = {_str(self.base)}", f"created = {_str(self.created)}",
                 f"input = {_str(self.input)}"]
        for key in ("window_s", "window_t_s"):
            if getattr(self, key) is not None:
                lines.append(f"{key} = {_numbers(getattr(self, key))}")
        lines.append(f"frames = {int(self.frames)}")
        if self.reference_s is not None:
            lines.append(f"reference_s = {_numbers(self.reference_s)}")
        lines.append("assumptions = [" + ", ".join(_str(a) for a in self.assumptions) + "]")
        for s in self.sensors:
            lines += ["", "[[sensor]]", f"platform = {s.platform}", f"rpy_deg = {_numbers(s.rpy_deg)}",
                      f"change_deg = {_number(s.change_deg)}"]
            if s.uncertainty_deg is not None:
                lines.append(f"uncertainty_deg = {_numbers(s.uncertainty_deg)}")
            lines += [f"{k} = {_number(v)}" for k, v in s.residuals.items()]
        for j in self.joints:
            lines += ["", "[[joint]]", f"joint = {j.joint}"] + [f"{k} = {_number(v)}" for k, v in j.values.items()]
        return "\n".join(lines) + "\n"


def _str(text: str) -> str:
    return json.dumps(text)  # a JSON string is a TOML basic string


def _number(v: float) -> str:
    return repr(float(v))


def _numbers(values: Any) -> str:
    return "[" + ", ".join(_number(v) for v in values) + "]"


# ---- reading ----

def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


class _Reader:
    def __init__(self, source: str):
        self.source = source

    def error(self, where: str, message: str) -> CalibrationError:
        return CalibrationError(f"{self.source}: {where}{message}")

    def keys(self, table: dict, known: tuple[str, ...], where: str = "") -> None:
        for key in table:
            if key not in known:
                raise self.error(where, f"unknown key '{key}' (known: {', '.join(known)})")

    def required(self, table: dict, key: str, where: str = "") -> Any:
        if key not in table:
            raise self.error(where, f"missing key '{key}'")
        return table[key]

    def string(self, table: dict, key: str, where: str = "", choices: tuple[str, ...] | None = None) -> str:
        v = self.required(table, key, where)
        if not isinstance(v, str) or (choices is not None and v not in choices):
            want = " or ".join(f'"{c}"' for c in choices) if choices else "a string"
            raise self.error(where, f"key '{key}' must be {want}, got {v!r}")
        return v

    def integer(self, table: dict, key: str, lo: int, hi: int, where: str = "") -> int:
        v = self.required(table, key, where)
        if not isinstance(v, int) or isinstance(v, bool) or not lo <= v <= hi:
            raise self.error(where, f"key '{key}' must be an integer {lo}..{hi}, got {v!r}")
        return v

    def number(self, table: dict, key: str, where: str = "") -> float:
        v = self.required(table, key, where)
        if not _is_number(v) or not math.isfinite(v):
            raise self.error(where, f"key '{key}' must be a finite number, got {v!r}")
        return float(v)

    def numbers(self, table: dict, key: str, count: int, where: str = "") -> tuple[float, ...]:
        v = self.required(table, key, where)
        if not isinstance(v, list) or len(v) != count or not all(_is_number(c) and math.isfinite(c) for c in v):
            raise self.error(where, f"key '{key}' must be an array of {count} finite numbers, got {v!r}")
        return tuple(float(c) for c in v)


def calibration_from_dict(data: dict, source: str = "<dict>") -> Calibration:
    """A Calibration from the parsed contents of a calibration file; every key is checked."""
    r = _Reader(source)
    if not isinstance(data, dict):
        raise r.error("", "expected a table of keys")
    r.keys(data, _TOP_KEYS)
    if data.get("format") != FORMAT:
        raise r.error("", f"not a calibration file (key 'format' must be \"{FORMAT}\", got {data.get('format')!r})")
    version = r.integer(data, "version", 1, 1_000_000)
    if version != VERSION:
        raise r.error("", f"version {version} is not supported (this snakesense reads version {VERSION})")
    modules = r.integer(data, "modules", 1, 1_000_000)
    kwargs: dict[str, Any] = dict(robot=r.string(data, "robot"), modules=modules,
                                  joint_order=r.string(data, "joint_order", "", JOINT_ORDERS),
                                  method=r.string(data, "method", "", METHODS), source=source)
    kwargs["base"] = r.string(data, "base", "", BASES) if "base" in data else "sensor"
    for key in ("created", "input"):
        if key in data:
            kwargs[key] = r.string(data, key)
    for key in ("window_s", "window_t_s", "reference_s"):
        if key in data:
            kwargs[key] = r.numbers(data, key, 2)
    if "frames" in data:
        kwargs["frames"] = r.integer(data, "frames", 0, 2**62)
    assumptions = data.get("assumptions", [])
    if not isinstance(assumptions, list) or not all(isinstance(a, str) for a in assumptions):
        raise r.error("", "key 'assumptions' must be an array of strings")
    kwargs["assumptions"] = tuple(assumptions)

    tables = r.required(data, "sensor")
    if not isinstance(tables, list) or not tables or not all(isinstance(t, dict) for t in tables):
        raise r.error("", "key 'sensor' must be a non-empty array of tables, written [[sensor]]")
    sensors, seen = [], {}
    for k, table in enumerate(tables, 1):
        where = f"[[sensor]] {k}: "
        r.keys(table, _SENSOR_KEYS, where)
        platform = r.integer(table, "platform", 0, modules, where)
        if platform in seen:
            raise r.error(where, f"platform {platform} is already given by [[sensor]] {seen[platform]}")
        seen[platform] = k
        sensors.append(SensorCalibration(
            platform, r.numbers(table, "rpy_deg", 3, where),
            r.number(table, "change_deg", where) if "change_deg" in table else 0.0,
            r.numbers(table, "uncertainty_deg", 3, where) if "uncertainty_deg" in table else None,
            {key: r.number(table, key, where) for key in SENSOR_RESIDUALS if key in table}))
    joints = []
    joint_tables = data.get("joint", [])
    if not isinstance(joint_tables, list) or not all(isinstance(t, dict) for t in joint_tables):
        raise r.error("", "key 'joint' must be an array of tables, written [[joint]]")
    for k, table in enumerate(joint_tables, 1):
        where = f"[[joint]] {k}: "
        r.keys(table, _JOINT_KEYS, where)
        joints.append(JointResidual(r.integer(table, "joint", 1, modules, where),
                                    {key: r.number(table, key, where) for key in JOINT_RESIDUALS if key in table}))
    return Calibration(sensors=tuple(sensors), joints=tuple(joints), **kwargs)


def read_calibration(path: str | Path) -> Calibration:
    """Read and check a calibration file; every problem is a CalibrationError naming the file and key."""
    source = str(path)
    data = read_toml(path, "calibration file", CalibrationError)
    return calibration_from_dict(data, source)


def load_calibration(path: str | Path | Calibration, robot: Robot | None = None) -> Calibration:
    """A calibration file read (or a Calibration as it is) and, with ``robot``, checked against it."""
    calibration = path if isinstance(path, Calibration) else read_calibration(path)
    if robot is not None:
        calibration.check_robot(robot)
    return calibration


__all__ = ["BASES", "Calibration", "CalibrationError", "FORMAT", "JointResidual", "METHODS", "SensorCalibration",
           "VERSION", "calibration_from_dict", "load_calibration", "read_calibration"]
