"""Robot model: the description and the shape-sensing calls (robot files: snakesense.model.robotfile).

Conventions (frames, Euler order, joint orders, units) are in docs/conventions.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .. import _core
from . import robotfile
from .calibration import Calibration, load_calibration
from .parts import (DEFAULT_JOINT_EFFORT_NM, DEFAULT_JOINT_VELOCITY_DEG_S, JOINT_ORDERS, EstimatorSettings, Geometry,
                    RobotFileError, Sensor, Tool)
from .urdf import urdf_from_robot


def _view(index: int) -> property:
    """Shape's numpy view number `index` (0: the whole buffer), made on first use and kept."""

    def get(self: "Shape") -> np.ndarray:
        view = self._views[index]
        return self._make_view(index) if view is None else view

    return property(get)


class Shape:
    """Results of the pipeline for one frame or T frames, as numpy views of one buffer.

    Bodies are P1..Pn then G (n + 1 of them); poses are in P0's frame.
    For a single frame the leading T axis is absent.

    joint_deg      (T, n, 2)       theta_x, theta_y of joints 1..n, degrees
    twist_deg      (T, n)          residual twist per joint, degrees (0 for ``forward``)
    xyz_mm         (T, n+1, 3)     body positions, mm
    p0_from_body   (T, n+1, 3, 3)  body orientations as rotation matrices
    rpy_deg        (T, n+1, 3)     body orientations as ZYX Euler roll, pitch, yaw, degrees
    """

    __slots__ = ("_storage", "_views", "frames", "modules")

    def __init__(self, modules: int, frames: int | None = None):
        t = 1 if frames is None else int(frames)
        if t < 0:
            raise ValueError(f"frames must be >= 0, got {frames}")
        self.modules = modules
        self.frames = frames
        self._storage = _core.ShapeBuffer(modules, -1 if frames is None else t)
        # The numpy views are made on first use: one costs about half a 20-module frame in C,
        # so robot.shape(e) and empty_shape() leave them to their readers.
        self._views: list[np.ndarray | None] = [None] * 6

    def _make_view(self, index: int) -> np.ndarray:
        views = self._views
        if views[0] is None:
            views[0] = self._storage.array
        if index:
            n, b = self.modules, self.modules + 1
            t = 1 if self.frames is None else self.frames
            sizes = [2 * n, n, 3 * b, 9 * b, 3 * b]
            shapes = [(n, 2), (n,), (b, 3), (b, 3, 3), (b, 3)]
            start = t * sum(sizes[: index - 1])  # the sections before this one, T frames each
            lead = () if self.frames is None else (t,)
            views[index] = views[0][start : start + t * sizes[index - 1]].reshape(lead + shapes[index - 1])
        return views[index]

    buffer = _view(0)
    joint_deg = _view(1)
    twist_deg = _view(2)
    xyz_mm = _view(3)
    p0_from_body = _view(4)
    rpy_deg = _view(5)

    # Convenience views of platforms P1..Pn and of G.
    @property
    def platform_xyz_mm(self) -> np.ndarray:
        return self.xyz_mm[..., :-1, :]

    @property
    def platform_rpy_deg(self) -> np.ndarray:
        return self.rpy_deg[..., :-1, :]

    @property
    def g_xyz_mm(self) -> np.ndarray:
        return self.xyz_mm[..., -1, :]

    @property
    def g_rpy_deg(self) -> np.ndarray:
        return self.rpy_deg[..., -1, :]

    @property
    def p0_from_g(self) -> np.ndarray:
        return self.p0_from_body[..., -1, :, :]

    def __repr__(self) -> str:
        frames = "1 frame" if self.frames is None else f"{self.frames} frames"
        return f"<Shape of {self.modules} modules, {frames}>"


def _as_input(x: Any) -> np.ndarray:
    # Fast path for what a 100 Hz loop passes: a C-contiguous float64 array.
    if type(x) is np.ndarray and x.dtype == np.float64 and x.flags.c_contiguous:
        return x
    return np.ascontiguousarray(x, dtype=np.float64)


@dataclass(frozen=True)
class Robot:
    """A hyper-redundant robot of ``modules`` 2-DoF modules in series.

    d1_mm, d2_mm: one length for all modules or one per module (lower platform to
    U-joint centre, U-joint centre to upper platform). joint_order: "yx" means the
    joint rotation is Ry(theta_y) * Rx(theta_x), "xy" means Rx(theta_x) * Ry(theta_y).
    """

    modules: int
    d1_mm: Sequence[float] | float = 25.0
    d2_mm: Sequence[float] | float = 25.0
    joint_order: str = "yx"
    tool: Tool = field(default_factory=Tool)
    name: str = "robot"
    joint_limit_deg: float = 90.0
    sensors: tuple[Sensor, ...] = ()  # default: sensor i is CAN node i on platform Pi, mounted square
    joint_effort_nm: float = DEFAULT_JOINT_EFFORT_NM          # URDF only: <limit effort>
    joint_velocity_deg_s: float = DEFAULT_JOINT_VELOCITY_DEG_S  # URDF only: <limit velocity>
    geometry: Geometry = field(default_factory=Geometry)       # URDF only: visuals, collisions, inertias
    estimator: EstimatorSettings = field(default_factory=EstimatorSettings)  # the chain estimator's settings
    _kin: Any = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if isinstance(self.modules, bool) or not isinstance(self.modules, int) or not 1 <= self.modules <= _core.MAX_MODULES:
            raise ValueError(f"modules must be an integer in 1..{_core.MAX_MODULES}, got {self.modules!r}")
        if self.joint_order not in JOINT_ORDERS:
            raise ValueError(f'joint_order must be "yx" or "xy", got {self.joint_order!r}')
        for key in ("d1_mm", "d2_mm"):
            value = getattr(self, key)
            lengths = [float(value)] * self.modules if np.isscalar(value) else [float(v) for v in value]
            if len(lengths) != self.modules:
                raise ValueError(f"{key} must be one number or {self.modules} numbers, got {len(lengths)}")
            for j, v in enumerate(lengths, 1):
                if not math.isfinite(v) or v < 0:
                    raise ValueError(f"{key} of module {j} must be a finite length >= 0 mm, got {v}")
            object.__setattr__(self, key, tuple(lengths))
        tool = Tool(tuple(float(v) for v in self.tool.xyz_mm), tuple(float(v) for v in self.tool.rpy_deg))
        for key in ("xyz_mm", "rpy_deg"):
            v = getattr(tool, key)
            if len(v) != 3 or not all(math.isfinite(c) for c in v):
                raise ValueError(f"tool.{key} must be 3 finite numbers, got {v}")
        if not (math.isfinite(self.joint_limit_deg) and 0 < self.joint_limit_deg <= 180):
            raise ValueError(f"joint_limit_deg must be in (0, 180], got {self.joint_limit_deg}")
        for key in ("joint_effort_nm", "joint_velocity_deg_s"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise ValueError(f"{key} must be a finite number > 0, got {v!r}")
            object.__setattr__(self, key, float(v))
        if not isinstance(self.geometry, Geometry):
            raise ValueError(f"geometry must be a snakesense.model.parts.Geometry, got {type(self.geometry).__name__}")
        object.__setattr__(self, "tool", tool)
        sensors = tuple(self.sensors) or tuple(Sensor(i, node=i) for i in range(self.modules + 1))
        platforms = sorted(s.platform for s in sensors)
        if platforms != list(range(self.modules + 1)):
            raise ValueError(f"sensors must name each platform 0..{self.modules} once, got platforms {platforms}")
        sensors = tuple(sorted((replace(s, rpy_deg=tuple(float(v) for v in s.rpy_deg)) for s in sensors),
                               key=lambda s: s.platform))
        for s in sensors:
            if len(s.rpy_deg) != 3 or not all(math.isfinite(v) for v in s.rpy_deg):
                raise ValueError(f"sensor on platform {s.platform}: rpy_deg must be 3 finite numbers, got {s.rpy_deg}")
            for key in ("tilt_accuracy_deg", "heading_accuracy_deg"):
                v = getattr(s, key)
                if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or
                                      not (math.isfinite(v) and v > 0)):
                    raise ValueError(f"sensor on platform {s.platform}: {key} must be a finite number > 0, got {v!r}")
        if not isinstance(self.estimator, EstimatorSettings):
            raise ValueError(f"estimator must be a snakesense.model.parts.EstimatorSettings, got "
                             f"{type(self.estimator).__name__}")
        object.__setattr__(self, "sensors", sensors)
        kin = _core.Kinematics(self.modules, self.joint_order, list(self.d1_mm), list(self.d2_mm),
                               list(tool.xyz_mm), list(tool.rpy_deg))
        for s in sensors:
            kin.set_mounting(s.platform, list(s.rpy_deg))
        object.__setattr__(self, "_kin", kin)

    # ---- construction ----

    @classmethod
    def from_toml(cls, path: str | Path) -> "Robot":
        """Load a robot description (format: docs/formats.md). Errors name the file and key."""
        kwargs, source = robotfile.read_robot_file(path)
        return cls._from_file(kwargs, source)

    @classmethod
    def from_dict(cls, data: dict, source: str = "<dict>") -> "Robot":
        """A Robot from the parsed contents of a robot file; ``source`` names it in errors."""
        return cls._from_file(robotfile.robot_arguments(data, source), source)

    @classmethod
    def _from_file(cls, kwargs: dict, source: str) -> "Robot":
        try:
            return cls(**kwargs)
        except ValueError as e:  # what only the whole robot can check (e.g. a sensor's mounting)
            raise RobotFileError(f"{source}: {e}") from None

    def with_calibration(self, calibration: str | Path | Calibration) -> "Robot":
        """This robot with the sensor mountings of a calibration file (or Calibration) in place of
        the robot file's ``rpy_deg``. A file made for another robot (name, modules, joint order)
        is a CalibrationError (a ValueError) naming the file; docs/calibration.md."""
        return load_calibration(calibration).apply(self)

    @property
    def sensor_count(self) -> int:
        """Number of IMUs: one per platform P0..Pn."""
        return self.modules + 1

    # ---- the pipeline ----

    def empty_shape(self, frames: int | None = None) -> Shape:
        """A result buffer for one frame (``frames=None``) or ``frames`` frames, for ``out=``."""
        return Shape(self.modules, frames)

    def _run(self, method: Any, x: Any, frame_ndim: int, out: Shape | None, threads: int) -> Shape:
        # The 100 Hz path: a float64 C-contiguous array and a Shape from empty_shape();
        # the core checks both and raises ValueError naming the expected shape.
        if out is None:
            x = _as_input(x)
            out = Shape(self.modules, x.shape[0] if x.ndim == frame_ndim + 1 else None)
        elif not isinstance(out, Shape):
            raise TypeError(f"out must be a Shape from robot.empty_shape(), got {type(out).__name__}")
        try:
            method(x, out._storage, threads)
        except TypeError:
            if type(x) is np.ndarray and x.dtype == np.float64 and x.flags.c_contiguous:
                raise
            method(_as_input(x), out._storage, threads)
        return out

    def shape(self, euler_deg: Any, out: Shape | None = None, threads: int = 0) -> Shape:
        """Sensor Euler angles -> joint angles, twists and poses of P1..Pn and G.

        euler_deg: (n+1, 3) or (T, n+1, 3), WT901 roll, pitch, yaw of platforms P0..Pn, degrees.
        out: a buffer from ``empty_shape()`` to fill in place (no allocation).
        threads: worker threads for a batch (0: all cores; a single frame always runs on the caller's).
        """
        if out is not None:  # the 100 Hz path: straight into the core, which checks shapes
            try:
                self._kin.shape_euler(euler_deg, out._storage, threads)
                return out
            except (TypeError, AttributeError):
                pass  # not a float64 array or not a Shape: convert or explain below
        elif type(euler_deg) is np.ndarray and euler_deg.ndim == 2:  # one frame, allocating: as directly
            out = Shape(self.modules)
            try:
                self._kin.shape_euler(euler_deg, out._storage, threads)
                return out
            except TypeError:
                out = None  # not float64 or not contiguous: convert below
        return self._run(self._kin.shape_euler, euler_deg, 2, out, threads)

    def shape_from_quaternion(self, wxyz: Any, out: Shape | None = None, threads: int = 0) -> Shape:
        """As ``shape`` with unit quaternions (w, x, y, z) of shape (n+1, 4) or (T, n+1, 4)."""
        return self._run(self._kin.shape_quaternion, wxyz, 2, out, threads)

    def shape_from_matrix(self, world_from_platform: Any, out: Shape | None = None, threads: int = 0) -> Shape:
        """As ``shape`` with rotation matrices world_from_Pi of shape (n+1, 3, 3) or (T, n+1, 3, 3)."""
        return self._run(self._kin.shape_matrix, world_from_platform, 3, out, threads)

    def joint_angles(self, euler_deg: Any) -> np.ndarray:
        """Joint angles (n, 2) or (T, n, 2) [theta_x, theta_y] in degrees from sensor Euler angles."""
        return self.shape(euler_deg).joint_deg

    def forward(self, joint_deg: Any, out: Shape | None = None, threads: int = 0) -> Shape:
        """Forward kinematics: joint angles (n, 2) or (T, n, 2) [theta_x, theta_y] deg -> poses."""
        return self._run(self._kin.forward, joint_deg, 2, out, threads)

    def to_urdf(self) -> str:
        """The robot as URDF text (see snakesense.model.urdf)."""
        return urdf_from_robot(self)
