"""Reference-pose calibration (the paper's rods, Section 3): with every platform held parallel
to P0 and the robot still, each sensor's mounting is its averaged orientation seen from P0.

    cal = reference_pose(robot, read_recording("still.csv", robot).window(0.5, 3.0))

1. Stillness: per sensor, the deviations of its orientations from their mean, as rotation
   vectors in the world frame, give a tilt spread (RMS of the horizontal part) and a heading
   spread (RMS about the vertical). Either above its limit (TILT_SPREAD_MAX_DEG,
   HEADING_SPREAD_MAX_DEG) is a StillnessError naming every sensor that moved.
2. Averaging on SO(3): each sensor's mean orientation R_i is the chordal L2 mean, the rotation
   nearest (Frobenius) to the arithmetic mean of its rotation matrices (SVD), never a mean of
   Euler angles.
3. Mountings: in the reference pose world_from_Pi = world_from_P0 =: W for every i, so
   platform_from_sensor_i = W^T R_i. W comes from the base sensor: W = R_0 M_0^T with M_0 the
   robot file's base mounting (base "sensor": the base sensor defines P0), or, with
   ``level_base`` (the paper's assumption, base "level"), W = Rz(heading of R_0 M_0^T): P0 level,
   its heading from the base sensor, and the base sensor's tilt in its mounting.

docs/calibration.md has the method, the thresholds and what they cost.
"""

from __future__ import annotations

import numpy as np

from ..model import Robot
from ..model.calibration import Calibration
from ..model.rotations import euler_deg_from_matrix
from . import so3
from .recording import Recording
from .residuals import joint_residuals, joint_stats, make_calibration, new_samples, robot_mountings, stale_check

# Stillness limits. The WT901 holds roll and pitch to 0.05 deg and heading to 1 deg (its
# datasheet, the paper's [33]): a still sensor's tilt spread is about 0.07 deg (two axes) and
# its heading spread about 1 deg. The limits are ten and three times that.
TILT_SPREAD_MAX_DEG = 0.5
HEADING_SPREAD_MAX_DEG = 3.0


class StillnessError(ValueError):
    """The robot moved during the window that should be still; the message names the sensors."""


def spreads(world_from_sensor: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(T, m, 3, 3) -> per sensor: the chordal mean (m, 3, 3), tilt spread (m,) and heading spread
    (m,) in degrees, and the covariance (m, 3, 3) of the deviations (world frame, rad^2)."""
    mean = so3.chordal_mean(world_from_sensor, axis=0)
    dev = so3.log3(world_from_sensor @ np.swapaxes(mean, -1, -2)[None])  # (T, m, 3), world frame
    tilt = np.degrees(np.sqrt(np.mean(dev[..., 0] ** 2 + dev[..., 1] ** 2, axis=0)))
    heading = np.degrees(np.sqrt(np.mean(dev[..., 2] ** 2, axis=0)))
    cov = np.einsum("tia,tib->iab", dev, dev) / len(dev)
    return mean, tilt, heading, cov


def check_still(rec: Recording, tilt_deg: np.ndarray, heading_deg: np.ndarray, max_tilt_spread_deg: float,
                max_heading_spread_deg: float, what: str = "still window") -> None:
    """StillnessError naming every sensor whose spread is above a limit (the worst first)."""
    bad = [(max(t / max_tilt_spread_deg, h / max_heading_spread_deg), p, t, h)
           for p, (t, h) in enumerate(zip(tilt_deg, heading_deg))
           if t > max_tilt_spread_deg or h > max_heading_spread_deg]
    if bad:
        start, end = rec.span_s()
        moved = "; ".join(f"P{p} tilt spread {t:.2f} deg, heading spread {h:.2f} deg" for _, p, t, h in sorted(bad)[::-1])
        raise StillnessError(
            f"{rec.source}: the robot was not still in the {what} {start:.2f}:{end:.2f} s: {moved} (limits: tilt "
            f"{max_tilt_spread_deg:g} deg, heading {max_heading_spread_deg:g} deg; docs/calibration.md); hold it "
            "still, or choose a still stretch with --window")


def reference_pose(robot: Robot, rec: Recording, *, level_base: bool = False,
                   max_tilt_spread_deg: float = TILT_SPREAD_MAX_DEG,
                   max_heading_spread_deg: float = HEADING_SPREAD_MAX_DEG, input_name: str | None = None) -> Calibration:
    """The reference-pose calibration of ``rec`` (every platform parallel to P0, still).

    Raises StillnessError when a sensor moved, ValueError when one was stale. The result's
    per-sensor residuals are the spreads and the samples used; its joints' the mean joint
    angles and twist over the window before (robot file) and after (calibrated).
    """
    if rec.sensor_count != robot.sensor_count:
        raise ValueError(f"{rec.source}: {rec.sensor_count} sensors, robot '{robot.name}' has {robot.sensor_count}")
    stale_check(rec, "still window")
    mean, tilt, heading, cov = spreads(rec.world_from_sensor)
    check_still(rec, tilt, heading, max_tilt_spread_deg, max_heading_spread_deg)
    nominal = robot_mountings(robot)
    world_from_p0 = mean[0] @ nominal[0].T  # the base platform as its sensor and the robot file see it
    if level_base:
        heading_deg = euler_deg_from_matrix(world_from_p0)[2]
        c, s = np.cos(np.radians(heading_deg)), np.sin(np.radians(heading_deg))
        world_from_p0 = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    mountings = world_from_p0.T[None] @ mean  # platform_from_sensor_i = W^T R_i
    if not level_base:
        mountings[0] = nominal[0]
    # predicted 1-sigma, seen in P0: a mean's deviation covariance / its samples. A mounting
    # relative to the base carries both sensors' errors; the base's own is fixed ("sensor") or
    # carries its tilt only ("level": its heading cancels).
    samples = new_samples(rec)
    var = np.diagonal(world_from_p0.T @ (cov / samples[:, None, None]) @ world_from_p0, axis1=-2, axis2=-1).copy()
    base = var[0].copy()
    if level_base:
        var[1:, 2] += base[2]
        var[0, 2] = 0.0
    else:
        var[1:] += base
        var[0] = 0.0
    sigma = np.degrees(np.sqrt(var))
    before = joint_stats(robot, rec, nominal)
    after = joint_stats(robot, rec, mountings)
    residuals = [{"tilt_spread_deg": float(tilt[p]), "heading_spread_deg": float(heading[p]),
                  "samples": float(samples[p])} for p in range(robot.sensor_count)]
    return make_calibration(robot, "reference", "level" if level_base else "sensor", mountings, rec, sigma,
                            residuals, joint_residuals(before, after, ("x_mean", "y_mean", "twist_mean", "twist_rms")),
                            input_name=input_name or rec.source)


__all__ = ["HEADING_SPREAD_MAX_DEG", "StillnessError", "TILT_SPREAD_MAX_DEG", "check_still", "reference_pose",
           "spreads"]
