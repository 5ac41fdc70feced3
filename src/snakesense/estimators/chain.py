"""The chain estimator: all 2n joint angles of a frame at once from all n+1 sensors, by weighted
nonlinear least squares in the C core (ss_chain.h); the model, weights and health: docs/estimators.md.

    robot = Robot.from_toml("robot.toml")
    chain = ChainEstimator(robot)                 # settings: the robot file's [estimator], then these
    shape = robot.empty_shape()
    for frame in frames(source, FrameAssembler(robot)):
        chain.estimate(frame, shape)              # in time order: each frame starts from the last
        chain.health.distrusted                   # (n+1,) the sensors whose heading it does not believe
    shape, health = ChainEstimator(robot).estimate_batch(euler_deg)   # (T, n+1, 3), frames in order

Settings, each from the first place that gives it: the keyword arguments, the robot file's
``[estimator]`` table (``robot.estimator``), the sensor profile for the accuracies
(src/snakesense/data/wt901_profile.toml: ``tilt_noise_deg``, ``heading_noise_deg``, the WT901
datasheet's 0.05 and 1 deg), the core's defaults; a sensor's own ``tilt_accuracy_deg`` /
``heading_accuracy_deg`` in ``[[sensors]]`` win for that sensor. Joint limits: the robot's
``joint_limit_deg``.

Missing and stale sensors (live frames): a sensor whose state is not "ok" is dropped from the fit
(its residuals weighted 0), and the chain spans the gap with its neighbours and the U-joint model;
what only that sensor saw is held at the last estimate. A missing sensor (never heard) makes NaN the
joints next to it and the poses from its platform up, as with ``direct``, because there is no last
estimate to hold; the rest of the chain is estimated from the other sensors. The twist columns are
the measured twist of the sensors' data (the direct pipeline's, the same health signal as there):
the fit itself is an exact U-joint chain.
"""

from __future__ import annotations

import math
import tomllib
from functools import cache
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import _core
from ..model import Robot, Shape
from ..model.parts import HEADING_MODES, LOSSES
from .direct import DirectEstimator

if TYPE_CHECKING:  # annotations only: estimators take frames, they do not depend on the sources
    from ..sources import Frame

PROFILE_KEYS = {"tilt_accuracy_deg": "tilt_noise_deg", "heading_accuracy_deg": "heading_noise_deg"}


@cache
def profile_accuracies() -> dict[str, float]:
    """The default accuracies from the shipped sensor profile (wt901_profile.toml): tilt, heading in deg."""
    from importlib.resources import files

    data = tomllib.loads((files("snakesense") / "data" / "wt901_profile.toml").read_text(encoding="utf-8"))
    return {key: float(data[profile_key]) for key, profile_key in PROFILE_KEYS.items()}


class ChainHealth:
    """What the chain estimator says about one frame (``frames=None``) or T frames, as numpy views of one
    buffer (docs/estimators.md, "Health"); scalars of a single frame are 0-d arrays.

    iterations (T,) int, converged (T,) bool, cost (T,) dimensionless, at_limit_count (T,) int,
    distrusted (T, n+1) bool, dropped (T, n+1) bool (left out: missing or stale), unobservable (T, n)
    bool, heading_residual_deg (T, n+1) measured minus fitted heading (NaN for a dropped sensor),
    tilt_residual_deg (T, n+1) (NaN likewise), tilt_sigma_deg, heading_sigma_deg (T, n+1) the
    accuracies used (the sensor's own and the motion allowance; NaN likewise), normal_elevation_deg
    (T, n), world_from_p0 (T, 3, 3).
    """

    FIELDS = ("iterations", "converged", "cost", "at_limit_count", "distrusted", "dropped", "unobservable",
              "heading_residual_deg", "tilt_residual_deg", "tilt_sigma_deg", "heading_sigma_deg",
              "normal_elevation_deg", "world_from_p0")

    def __init__(self, modules: int, frames: int | None = None):
        self.modules = modules
        self.frames = frames
        self._buffer = _core.ChainHealthBuffer(modules, -1 if frames is None else int(frames))
        for name in self.FIELDS:
            setattr(self, name, getattr(self._buffer, name))

    def invalidate(self) -> None:
        """No estimate (a frame without any usable sensor): NaN figures, no flags, 0 iterations."""
        for name in ("cost", "heading_residual_deg", "tilt_residual_deg", "tilt_sigma_deg", "heading_sigma_deg",
                     "normal_elevation_deg", "world_from_p0"):
            getattr(self, name)[...] = np.nan
        for name in ("iterations", "at_limit_count", "converged", "distrusted", "unobservable"):
            getattr(self, name)[...] = 0
        self.dropped[...] = True

    def mark_dropped(self) -> None:
        """NaN residuals for the dropped sensors (the core reports 0 for them)."""
        dropped = self.dropped
        if dropped.any():
            for name in ("heading_residual_deg", "tilt_residual_deg", "tilt_sigma_deg", "heading_sigma_deg"):
                getattr(self, name)[dropped] = np.nan

    def __repr__(self) -> str:
        frames = "1 frame" if self.frames is None else f"{self.frames} frames"
        return f"<ChainHealth of {self.modules} modules, {frames}>"


class ChainEstimator:
    """Sensor orientations -> shape by fitting the whole chain to all sensors (module docstring).

    Stateful: ``estimate`` and ``estimate_batch`` take frames in time order, each warm-started from
    the previous one's result; ``reset`` forgets it (the next frame starts from the direct solution).
    Keyword arguments (None: the robot file's ``[estimator]``, the profile, the core's default):
    tilt_accuracy_deg, heading_accuracy_deg (> 0), heading ("all", "base", "none"), skew_frames (the
    motion allowance), loss ("cauchy", "huber"), robust_threshold (heading sigmas), max_iterations,
    unobservable_elevation_deg, joint_limit_deg (default the robot's).
    """

    name = "chain"

    def __init__(self, robot: Robot, *, tilt_accuracy_deg: float | None = None,
                 heading_accuracy_deg: float | None = None, heading: str | None = None, loss: str | None = None,
                 robust_threshold: float | None = None, max_iterations: int | None = None,
                 unobservable_elevation_deg: float | None = None, joint_limit_deg: float | None = None,
                 skew_frames: float | None = None):
        self.robot = robot
        given = robot.estimator
        profile = profile_accuracies()

        def pick(value: Any, key: str) -> Any:
            if value is not None:
                return value
            from_file = getattr(given, key)
            return from_file if from_file is not None else profile[key]

        self.settings = {
            "tilt_accuracy_deg": float(pick(tilt_accuracy_deg, "tilt_accuracy_deg")),
            "heading_accuracy_deg": float(pick(heading_accuracy_deg, "heading_accuracy_deg")),
            "heading": heading if heading is not None else given.heading,
            "loss": loss if loss is not None else given.loss,
            "robust_threshold": float(robust_threshold if robust_threshold is not None else given.robust_threshold),
            "joint_limit_deg": float(joint_limit_deg if joint_limit_deg is not None else robot.joint_limit_deg),
            "max_iterations": int(max_iterations if max_iterations is not None else given.max_iterations),
            "unobservable_elevation_deg": float(unobservable_elevation_deg if unobservable_elevation_deg is not None
                                                else given.unobservable_elevation_deg),
            "skew_frames": float(skew_frames if skew_frames is not None else given.skew_frames),
        }
        s = self.settings
        if s["heading"] not in HEADING_MODES:
            raise ValueError(f"heading must be one of {', '.join(map(repr, HEADING_MODES))}, got {s['heading']!r}")
        if s["loss"] not in LOSSES:
            raise ValueError(f"loss must be one of {', '.join(map(repr, LOSSES))}, got {s['loss']!r}")
        for key in ("tilt_accuracy_deg", "heading_accuracy_deg"):
            if not (math.isfinite(s[key]) and s[key] > 0):
                raise ValueError(f"{key} must be a finite number > 0, got {s[key]!r}")
        self._core = _core.ChainEstimator(robot._kin, **s)
        tilt = np.full(robot.sensor_count, s["tilt_accuracy_deg"])
        heading_acc = np.full(robot.sensor_count, s["heading_accuracy_deg"])
        for sensor in robot.sensors:
            if sensor.tilt_accuracy_deg is not None:
                tilt[sensor.platform] = sensor.tilt_accuracy_deg
            if sensor.heading_accuracy_deg is not None:
                heading_acc[sensor.platform] = sensor.heading_accuracy_deg
            if sensor.tilt_accuracy_deg is not None or sensor.heading_accuracy_deg is not None:
                self._core.set_sensor_accuracy(sensor.platform, float(tilt[sensor.platform]),
                                               float(heading_acc[sensor.platform]))
        self.tilt_accuracy_deg = tilt           # per sensor P0..Pn, as used
        self.heading_accuracy_deg = heading_acc
        self.health = ChainHealth(robot.modules)  # the last frame of ``estimate``; reused: copy what you keep
        self._direct = DirectEstimator(robot)     # the measured twist, and the masks of a missing sensor
        self._scratch = robot.empty_shape()
        self._all = np.ones(robot.sensor_count, dtype=bool)
        self._used = self._all.copy()           # what the core has now
        self._last: np.ndarray | None = None    # the mask of the last frame (one of _masks' values)
        self._seen = np.zeros(robot.sensor_count, dtype=bool)  # used since the last reset
        self._masks: dict[tuple[str, ...], np.ndarray] = {}    # sensor states -> the sensors to use

    # ---- state ----

    def reset(self) -> None:
        """Forget the warm start: the next frame starts from the direct solution."""
        self._core.reset()
        self._seen[:] = False
        self._last = None

    @property
    def started(self) -> bool:
        """Whether the next frame is warm-started from a previous one."""
        return bool(self._core.started)

    def _use(self, used: np.ndarray) -> None:
        if used is self._last:  # the same sensor states as the last frame: nothing to do
            return
        self._last = used
        if not np.array_equal(used, self._used):
            self._core.set_sensors_used(used)
            self._used = used.copy()
        new = used & ~self._seen
        if new.any():
            if self._seen.any():  # a sensor heard for the first time: what the fit held for it is a guess
                self._core.reset()
            self._seen |= used

    # ---- one frame (live) ----

    def estimate(self, frame: Frame, out: Shape) -> Shape:
        """The shape of one Frame into ``out`` (``self.health`` gets its health); frames in time order.

        Sensors whose state is not "ok" are left out (module docstring); when none is ok, the stale
        ones are used; a frame with no sensor heard at all gives NaN.
        """
        direct = self._direct.estimate(frame, self._scratch)  # twist, and NaN where a sensor is missing
        used = self._masks.get(frame.state)
        if used is None:
            ok = np.array([s == "ok" for s in frame.state])
            heard = np.array([s != "missing" for s in frame.state])
            used = self._masks[frame.state] = ok if ok.any() else heard
        health = self.health
        if not used.any():  # nothing heard yet
            np.copyto(out.buffer, direct.buffer)  # all NaN
            health.invalidate()
            return out
        self._use(used)
        self._core.estimate(frame.euler_deg, out._storage, health._buffer)
        health.mark_dropped()
        out.twist_deg[...] = direct.twist_deg
        if not used.all() and "missing" in frame.state:  # as direct: nothing to hold for a never-heard sensor
            missing = np.isnan(direct.joint_deg[:, 0])
            out.joint_deg[missing] = np.nan
            gone = np.isnan(direct.xyz_mm[:, 0])
            out.xyz_mm[gone] = np.nan
            out.p0_from_body[gone] = np.nan
            out.rpy_deg[gone] = np.nan
        return out

    # ---- whole recordings ----

    def estimate_batch(self, angles: Any, kind: str = "euler", threads: int = 0,
                       out: Shape | None = None, health: ChainHealth | None = None) -> tuple[Shape, ChainHealth]:
        """Frames (T, n+1, 3) Euler angles (kind "euler") or (T, n+1, 4) quaternions, in time order, each
        warm-started from the one before (and the first from the last call's last frame: a file can
        come in chunks). Every sensor is used. Returns the Shape and the ChainHealth of the T frames.
        ``threads`` is for the twist (the direct pipeline); the fit itself runs frame after frame.
        """
        angles = np.ascontiguousarray(angles, dtype=np.float64)
        if kind not in ("euler", "quaternion"):
            raise ValueError(f'kind must be "euler" or "quaternion", got {kind!r}')
        frames = len(angles) if angles.ndim == 3 else None
        out = out if out is not None else self.robot.empty_shape(frames)
        health = health if health is not None else ChainHealth(self.robot.modules, frames)
        self._use(self._all)
        if kind == "euler":
            twist = self.robot.shape(angles, threads=threads).twist_deg
            self._core.estimate(angles, out._storage, health._buffer)
        else:
            twist = self.robot.shape_from_quaternion(angles, threads=threads).twist_deg
            self._core.estimate_quaternion(angles, out._storage, health._buffer)
        out.twist_deg[...] = twist
        return out, health
