"""What both calibration methods report: the joints' readings before and after, the sensors'
mountings as rotation matrices, and the making of the Calibration record."""

from __future__ import annotations

import datetime as _dt
from typing import Sequence

import numpy as np

from ..model import Robot
from ..model.calibration import Calibration, JointResidual, SensorCalibration
from ..model.rotations import euler_deg_from_matrix, matrix_from_euler_deg
from . import so3
from .recording import Recording


def robot_mountings(robot: Robot) -> np.ndarray:
    """(n+1, 3, 3) platform_from_sensor of the robot file (``[[sensors]] rpy_deg``)."""
    return matrix_from_euler_deg(np.array([s.rpy_deg for s in robot.sensors], dtype=float))


def joint_stats(robot: Robot, rec: Recording, mountings: np.ndarray) -> dict[str, np.ndarray]:
    """Per joint (n,): the mean theta_x, theta_y and the mean and RMS twist over ``rec``, degrees."""
    joint_deg, twist_deg = so3.joints(rec.world_from_sensor, mountings, robot.joint_order)
    return {"x_mean": joint_deg[..., 0].mean(axis=0), "y_mean": joint_deg[..., 1].mean(axis=0),
            "twist_mean": twist_deg.mean(axis=0), "twist_rms": so3.rms(twist_deg)}


def joint_residuals(before: dict[str, np.ndarray], after: dict[str, np.ndarray],
                    keys: Sequence[str]) -> tuple[JointResidual, ...]:
    """[[joint]] tables: for each key, ``{key}_before_deg`` and ``{key}_after_deg``."""
    n = len(before["twist_rms"])
    return tuple(JointResidual(j + 1, {f"{k}_{when}_deg": float(d[k][j]) for k in keys
                                       for when, d in (("before", before), ("after", after))}) for j in range(n))


def now_iso() -> str:
    """The current time, UTC, ISO 8601 to the second."""
    return _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def make_calibration(robot: Robot, method: str, base: str, mountings: np.ndarray, rec: Recording,
                     uncertainty_deg: np.ndarray | None, sensor_residuals: list[dict[str, float]],
                     joints: tuple[JointResidual, ...], *, input_name: str,
                     reference: Recording | None = None, assumptions: Sequence[str] = ()) -> Calibration:
    """The Calibration record of a result: every sensor's mounting and residuals, the windows."""
    before = robot_mountings(robot)
    change = so3.angle_deg(np.swapaxes(before, -1, -2) @ mountings)
    rpy = euler_deg_from_matrix(mountings)
    sensors = tuple(SensorCalibration(p, tuple(rpy[p]), float(change[p]),
                                      None if uncertainty_deg is None else tuple(uncertainty_deg[p]),
                                      sensor_residuals[p]) for p in range(robot.sensor_count))
    return Calibration(robot=robot.name, modules=robot.modules, joint_order=robot.joint_order, method=method,
                       sensors=sensors, base=base, created=now_iso(), input=input_name, window_s=rec.span_s(),
                       window_t_s=(float(rec.t_s[0]), float(rec.t_s[-1])), frames=len(rec),
                       reference_s=None if reference is None else reference.span_s(),
                       assumptions=tuple(assumptions), joints=joints)


def new_samples(rec: Recording) -> np.ndarray:
    """(n+1,) frames in which each sensor's reading changed (a held sample is not a new one)."""
    if len(rec) < 2:
        return np.full(rec.sensor_count, len(rec))
    data = rec.euler_deg if rec.euler_deg is not None else rec.world_from_sensor.reshape(len(rec), rec.sensor_count, 9)
    changed = np.any(data[1:] != data[:-1], axis=-1)
    return 1 + changed.sum(axis=0)


def stale_check(rec: Recording, what: str, limit: float = 0.1) -> None:
    """ValueError when a sensor was stale in more than ``limit`` of the frames."""
    fraction = rec.stale.mean(axis=0)
    worst = int(np.argmax(fraction))
    if fraction[worst] > limit:
        raise ValueError(f"{rec.source}: sensor P{worst} was stale (no new orientation) in "
                         f"{100 * fraction[worst]:.0f} % of the {what}'s {len(rec)} frames; its readings cannot "
                         "be trusted (check its connection and rate: snakesense sensors)")
