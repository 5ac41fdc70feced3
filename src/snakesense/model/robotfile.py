"""Robot description files (TOML; format in docs/formats.md).

    name = "python-n4"       # optional, default: the file name without .toml
    modules = 4              # number of 2-DoF modules, 1..snakesense._core.MAX_MODULES
    d1_mm = 25.0             # lower platform to U-joint centre, mm
    d2_mm = 25.0             # U-joint centre to upper platform, mm
    joint_order = "yx"       # optional: "yx" (R = Ry Rx, default) or "xy" (R = Rx Ry)
    joint_limit_deg = 90.0   # optional, in (0, 180]: joint limits in the URDF
    joint_effort_nm = 2.0    # optional, > 0: URDF <limit effort>, N m
    joint_velocity_deg_s = 360.0  # optional, > 0: URDF <limit velocity>, deg/s
    [tool]                   # optional: pose of G relative to Pn
    xyz_mm = [0, 0, 40]
    rpy_deg = [0, 0, 0]      # ZYX roll, pitch, yaw like the sensors
    [[module]]               # optional, module 1, 2, ... in order: per-module lengths
    d1_mm = 30.0
    [[sensors]]              # optional: one table per platform 0..n, any order
    platform = 0             # required, 0..modules
    node = 0                 # snakesense CAN node id 0..63 (default: the platform, if <= 63)
    port = "/dev/ttyUSB0"    # serial port of a WT901 on USB (serial: sources)
    can_id = 0x50            # 11-bit CAN id of a WitMotion CAN sensor (not 0x100..0x1FF)
    rpy_deg = [0, 0, 0]      # mounting rotation platform_from_sensor, ZYX like the sensors
    heading_accuracy_deg = 5.0  # optional, > 0: this sensor's accuracies for the chain estimator
                                # (and tilt_accuracy_deg); default: [estimator]'s
    [estimator]              # optional: the chain estimator's settings (docs/estimators.md)
    heading = "all"          # "all", "base" or "none": which magnetometer headings it uses
    tilt_accuracy_deg = 0.05     # > 0, default: the sensor profile's (WT901 datasheet)
    heading_accuracy_deg = 1.0   # > 0, likewise
    skew_frames = 0.289      # 0..10: the sensors' sampling spread in frame periods (motion allowance;
                             # 1/sqrt(12): unsynchronised, 0: sampled together)
    loss = "cauchy"          # or "huber"; robust_threshold = 3.0 (> 0, heading sigmas),
                             # max_iterations = 10 (1..1000), unobservable_elevation_deg = 10.0 (0..90)
    [geometry]               # optional: the bodies as the URDF draws them (parts.Geometry)
    platform_radius_mm = 20.0  # and platform_thickness_mm, link_radius_mm, joint_block_mm,
                               # g_radius_mm, platform_mass_kg, joint_mass_kg (all > 0)

Without [[sensors]], sensor i is CAN node i on platform Pi, mounted square. With it,
every platform appears exactly once and node ids, ports and can_ids are unique.

Every problem raises RobotFileError (a ValueError) naming the file and the key.
"""

from __future__ import annotations

import difflib
import math
from pathlib import Path
from typing import Any

from .. import _core
from .parts import (DEFAULT_JOINT_EFFORT_NM, DEFAULT_JOINT_VELOCITY_DEG_S, HEADING_MODES, JOINT_ORDERS, LOSSES,
                    EstimatorSettings, Geometry, RobotFileError, Sensor, Tool)
from .tomlfile import read_toml

_TOP_KEYS = ("name", "modules", "d1_mm", "d2_mm", "joint_order", "joint_limit_deg", "joint_effort_nm",
             "joint_velocity_deg_s", "tool", "module", "sensors", "geometry", "estimator")
_GEOMETRY_KEYS = tuple(Geometry.__dataclass_fields__)  # each ends with its unit: _mm or _kg
_TOOL_KEYS = ("xyz_mm", "rpy_deg")
_MODULE_KEYS = ("d1_mm", "d2_mm")
_SENSOR_KEYS = ("platform", "node", "port", "can_id", "rpy_deg", "tilt_accuracy_deg", "heading_accuracy_deg")
_ESTIMATOR_KEYS = tuple(EstimatorSettings.__dataclass_fields__)
MAX_NODE = 63                           # snakesense CAN node ids 0..63 (docs/can.md)
MAX_CAN_ID = 0x7FF                      # standard 11-bit CAN ids
SNAKESENSE_CAN_IDS = range(0x100, 0x200)  # 0x100 + k .. 0x1C0 + k: the snakesense protocol's own ids
_REQUIRED = {
    "modules": f"number of 2-DoF modules, an integer 1..{_core.MAX_MODULES}",
    "d1_mm": "lower platform to U-joint centre, mm",
    "d2_mm": "U-joint centre to upper platform, mm",
}


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _type_name(v: Any) -> str:
    return {bool: "a boolean", str: "a string", list: "an array", dict: "a table"}.get(type(v), type(v).__name__)


class _Checker:
    def __init__(self, source: str):
        self.source = source

    def error(self, where: str, message: str) -> RobotFileError:
        return RobotFileError(f"{self.source}: {where}{message}")

    def unknown_keys(self, table: dict, known: tuple[str, ...], where: str = "") -> None:
        for key in table:
            if key not in known:
                close = difflib.get_close_matches(key, known, n=1)
                hint = f"; did you mean '{close[0]}'?" if close else ""
                raise self.error(where, f"unknown key '{key}' (known: {', '.join(known)}){hint}")

    def length(self, table: dict, key: str, where: str = "") -> float:
        v = table[key]
        if not _is_number(v) or not math.isfinite(v) or v < 0:
            got = repr(v) if _is_number(v) else f"{_type_name(v)} {v!r}"
            raise self.error(where, f"key '{key}' must be a number >= 0 mm, got {got}")
        return float(v)

    def positive(self, table: dict, key: str, unit: str, where: str = "") -> float:
        v = table[key]
        if not _is_number(v) or not math.isfinite(v) or v <= 0:
            got = repr(v) if _is_number(v) else f"{_type_name(v)} {v!r}"
            raise self.error(where, f"key '{key}' must be a number > 0 {unit}, got {got}")
        return float(v)

    def integer(self, table: dict, key: str, lo: int, hi: int, where: str, meaning: str) -> int:
        v = table[key]
        if not isinstance(v, int) or isinstance(v, bool) or not lo <= v <= hi:
            got = repr(v) if _is_number(v) else f"{_type_name(v)} {v!r}"
            raise self.error(where, f"key '{key}' must be an integer {lo}..{hi} ({meaning}), got {got}")
        return v

    def triple(self, table: dict, key: str, unit: str, where: str) -> tuple[float, float, float]:
        v = table[key]
        if not isinstance(v, list) or len(v) != 3 or not all(_is_number(c) and math.isfinite(c) for c in v):
            raise self.error(where, f"key '{key}' must be an array of 3 numbers ({unit}), got {v!r}")
        return (float(v[0]), float(v[1]), float(v[2]))


def robot_arguments(data: dict, source: str = "<dict>") -> dict[str, Any]:
    """The keyword arguments of ``Robot`` from the parsed contents of a robot file (checked key by
    key; ``source`` names the file in errors). ``Robot.from_dict`` builds the robot from them."""
    c = _Checker(source)
    if not isinstance(data, dict):
        raise c.error("", f"expected a table of keys, got {_type_name(data)}")
    c.unknown_keys(data, _TOP_KEYS)
    for key, meaning in _REQUIRED.items():
        if key not in data:
            raise c.error("", f"missing key '{key}' ({meaning})")

    modules = data["modules"]
    if not isinstance(modules, int) or isinstance(modules, bool) or not 1 <= modules <= _core.MAX_MODULES:
        got = repr(modules) if _is_number(modules) else f"{_type_name(modules)} {modules!r}"
        raise c.error("", f"key 'modules' must be an integer 1..{_core.MAX_MODULES}, got {got}")
    d1_mm = [c.length(data, "d1_mm")] * modules
    d2_mm = [c.length(data, "d2_mm")] * modules

    default_name = "robot" if source.startswith("<") else Path(source).stem
    name = data.get("name", default_name)
    if not isinstance(name, str) or not name.strip():
        raise c.error("", f"key 'name' must be a non-empty string, got {name!r}")

    joint_order = data.get("joint_order", "yx")
    if joint_order not in JOINT_ORDERS:
        raise c.error("", f"key 'joint_order' must be \"yx\" (R = Ry Rx) or \"xy\" (R = Rx Ry), got {joint_order!r}")

    joint_limit_deg = data.get("joint_limit_deg", 90.0)
    if not _is_number(joint_limit_deg) or not (math.isfinite(joint_limit_deg) and 0 < joint_limit_deg <= 180):
        raise c.error("", f"key 'joint_limit_deg' must be a number in (0, 180] degrees, got {joint_limit_deg!r}")

    effort = c.positive(data, "joint_effort_nm", "N m") if "joint_effort_nm" in data else DEFAULT_JOINT_EFFORT_NM
    velocity = (c.positive(data, "joint_velocity_deg_s", "deg/s") if "joint_velocity_deg_s" in data
                else DEFAULT_JOINT_VELOCITY_DEG_S)

    geometry_table = data.get("geometry", {})
    if not isinstance(geometry_table, dict):
        raise c.error("", f"key 'geometry' must be a table [geometry], got {_type_name(geometry_table)}")
    c.unknown_keys(geometry_table, _GEOMETRY_KEYS, "[geometry]: ")
    geometry = Geometry(**{key: c.positive(geometry_table, key, key.rsplit("_", 1)[1], "[geometry]: ")
                           for key in geometry_table})

    tool_table = data.get("tool", {})
    if not isinstance(tool_table, dict):
        raise c.error("", f"key 'tool' must be a table [tool], got {_type_name(tool_table)}")
    c.unknown_keys(tool_table, _TOOL_KEYS, "[tool]: ")
    tool = Tool(
        c.triple(tool_table, "xyz_mm", "mm", "[tool]: ") if "xyz_mm" in tool_table else (0.0, 0.0, 0.0),
        c.triple(tool_table, "rpy_deg", "degrees", "[tool]: ") if "rpy_deg" in tool_table else (0.0, 0.0, 0.0),
    )

    overrides = data.get("module", [])
    if not isinstance(overrides, list) or not all(isinstance(m, dict) for m in overrides):
        raise c.error("", "key 'module' must be an array of tables, written [[module]]")
    if len(overrides) > modules:
        raise c.error("", f"{len(overrides)} [[module]] tables but modules = {modules}")
    for j, table in enumerate(overrides, 1):
        where = f"[[module]] {j}: "
        c.unknown_keys(table, _MODULE_KEYS, where)
        if "d1_mm" in table:
            d1_mm[j - 1] = c.length(table, "d1_mm", where)
        if "d2_mm" in table:
            d2_mm[j - 1] = c.length(table, "d2_mm", where)

    sensors = _sensors(c, data.get("sensors"), modules) if "sensors" in data else ()
    estimator = _estimator(c, data["estimator"]) if "estimator" in data else EstimatorSettings()

    return dict(modules=modules, d1_mm=d1_mm, d2_mm=d2_mm, joint_order=joint_order, tool=tool, name=name,
                joint_limit_deg=float(joint_limit_deg), sensors=sensors, joint_effort_nm=effort,
                joint_velocity_deg_s=velocity, geometry=geometry, estimator=estimator)


def _estimator(c: _Checker, table: Any) -> EstimatorSettings:
    """The [estimator] table (the chain estimator's settings, docs/estimators.md)."""
    where = "[estimator]: "
    if not isinstance(table, dict):
        raise c.error("", f"key 'estimator' must be a table [estimator], got {_type_name(table)}")
    c.unknown_keys(table, _ESTIMATOR_KEYS, where)
    values: dict[str, Any] = {}
    for key in ("tilt_accuracy_deg", "heading_accuracy_deg"):
        if key in table:
            values[key] = c.positive(table, key, "degrees", where)
    if "robust_threshold" in table:
        values["robust_threshold"] = c.positive(table, "robust_threshold", "heading sigmas", where)
    for key, choices, meaning in (("heading", HEADING_MODES, "which magnetometer headings the chain uses"),
                                  ("loss", LOSSES, "the robust loss on the headings")):
        if key in table:
            if table[key] not in choices:
                listed = ", ".join(f'"{v}"' for v in choices)
                raise c.error(where, f"key '{key}' must be one of {listed} ({meaning}), got {table[key]!r}")
            values[key] = table[key]
    if "max_iterations" in table:
        values["max_iterations"] = c.integer(table, "max_iterations", 1, 1000, where, "linearisations per frame")
    if "unobservable_elevation_deg" in table:
        v = table["unobservable_elevation_deg"]
        if not _is_number(v) or not (math.isfinite(v) and 0 <= v <= 90):
            raise c.error(where, f"key 'unobservable_elevation_deg' must be a number in [0, 90] degrees, got {v!r}")
        values["unobservable_elevation_deg"] = float(v)
    if "skew_frames" in table:
        v = table["skew_frames"]
        if not _is_number(v) or not (math.isfinite(v) and 0 <= v <= 10):
            raise c.error(where, f"key 'skew_frames' must be a number in [0, 10] frame periods, got {v!r}")
        values["skew_frames"] = float(v)
    return EstimatorSettings(**values)


def _sensors(c: _Checker, tables: Any, modules: int) -> tuple[Sensor, ...]:
    """The [[sensors]] tables: each platform 0..modules once; node ids, ports and can_ids unique."""
    if not isinstance(tables, list) or not all(isinstance(t, dict) for t in tables):
        raise c.error("", "key 'sensors' must be an array of tables, written [[sensors]]")
    sensors: list[Sensor] = []
    owner: dict[tuple[str, Any], str] = {}  # (key, value) -> which table has it, for duplicate errors

    def claim(key: str, value: Any, shown: str, where: str, defaulted: bool = False) -> None:
        if (key, value) in owner:
            raise c.error(where, f"{key} {shown}{' (the default: the platform)' if defaulted else ''} is "
                                 f"already used by {owner[key, value]}; {key}s must be unique")
        owner[key, value] = where.rstrip(": ")

    for k, table in enumerate(tables, 1):
        where = f"[[sensors]] {k}: "
        c.unknown_keys(table, _SENSOR_KEYS, where)
        if "platform" not in table:
            raise c.error(where, f"missing key 'platform' (the platform 0..{modules} the sensor sits on)")
        platform = c.integer(table, "platform", 0, modules, where, f"modules = {modules}")
        if ("platform", platform) in owner:
            raise c.error(where, f"platform {platform} is already given by {owner['platform', platform]}; "
                                 "each platform has one sensor")
        owner["platform", platform] = f"[[sensors]] {k}"
        if "node" in table:
            node: int | None = c.integer(table, "node", 0, MAX_NODE, where, "snakesense CAN node id")
        else:
            node = platform if platform <= MAX_NODE else None
        port = table.get("port")
        if port is not None and (not isinstance(port, str) or not port.strip()):
            raise c.error(where, f"key 'port' must be a non-empty string (a serial port), got {port!r}")
        can_id = None
        if "can_id" in table:
            can_id = c.integer(table, "can_id", 0, MAX_CAN_ID, where, "11-bit CAN id of a WitMotion CAN sensor")
            if can_id in SNAKESENSE_CAN_IDS:
                raise c.error(where, f"key 'can_id' 0x{can_id:03X} is in 0x100..0x1FF, the snakesense "
                                     "protocol's own ids (docs/can.md); give the WitMotion sensor another id")
        rpy_deg = c.triple(table, "rpy_deg", "degrees", where) if "rpy_deg" in table else (0.0, 0.0, 0.0)
        accuracy = {key: c.positive(table, key, "degrees", where)
                    for key in ("tilt_accuracy_deg", "heading_accuracy_deg") if key in table}
        if node is not None:
            claim("node", node, str(node), f"[[sensors]] {k} (platform {platform}): ", "node" not in table)
        if port is not None:
            claim("port", port, repr(port), f"[[sensors]] {k} (platform {platform}): ")
        if can_id is not None:
            claim("can_id", can_id, f"0x{can_id:03X}", f"[[sensors]] {k} (platform {platform}): ")
        sensors.append(Sensor(platform, node, port, can_id, rpy_deg, **accuracy))
    missing = [p for p in range(modules + 1) if ("platform", p) not in owner]
    if missing:
        listed = ", ".join(map(str, missing))
        raise c.error("", f"[[sensors]]: no table for platform{'s' if len(missing) > 1 else ''} {listed}; "
                          f"with [[sensors]] every platform 0..{modules} needs exactly one")
    return tuple(sorted(sensors, key=lambda s: s.platform))


def read_robot_file(path: str | Path) -> tuple[dict[str, Any], str]:
    """Read a robot description file: (``Robot``'s keyword arguments, the name used in errors).
    Every problem is a RobotFileError naming the file and key; ``Robot.from_toml`` is the front."""
    source = str(path)
    data = read_toml(path, "robot file", RobotFileError)
    return robot_arguments(data, source), source
