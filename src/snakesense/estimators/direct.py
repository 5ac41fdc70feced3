"""The direct estimator: each joint from its two sensors' orientations, the paper's method
corrected (docs/conventions.md), computed by the C core (robot.shape)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ..model import Robot, Shape

if TYPE_CHECKING:  # annotations only: estimators take frames, they do not depend on the sources
    from ..sources import Frame


class DirectEstimator:
    """Sensor orientations -> shape with the robot's kinematics (robot.shape), no filtering.

    A missing sensor (NaN angles: never heard) makes NaN the joints next to it and the poses
    from its platform up; the rest is computed as usual.
    """

    name = "direct"
    health = None  # no per-frame health figures (the twist in the Shape is this estimator's health signal)

    def __init__(self, robot: Robot):
        self.robot = robot
        self._euler = np.zeros((robot.sensor_count, 3))  # scratch for frames with a missing sensor

    def estimate(self, frame: Frame, out: Shape) -> Shape:
        euler = frame.euler_deg
        try:
            return self.robot.shape(euler, out=out)
        except ValueError:
            if np.isfinite(euler).all():
                raise
        missing = ~np.isfinite(euler).all(axis=1)
        scratch = self._euler
        np.copyto(scratch, euler)
        scratch[missing] = 0.0  # any finite value: what depends on it is masked below
        self.robot.shape(scratch, out=out)
        joint_missing = missing[:-1] | missing[1:]  # joint j links sensors j-1 and j
        out.joint_deg[joint_missing] = np.nan
        out.twist_deg[joint_missing] = np.nan
        first = int(np.argmax(missing))  # platform P_first and everything above it
        body = max(first - 1, 0)  # body index of P_first (bodies: P1..Pn, G)
        out.xyz_mm[body:] = np.nan
        out.p0_from_body[body:] = np.nan
        out.rpy_deg[body:] = np.nan
        return out

    def estimate_batch(self, angles: Any, kind: str = "euler", threads: int = 0,
                       out: Shape | None = None) -> tuple[Shape, None]:
        """Frames (T, n+1, 3) Euler angles (kind "euler") or (T, n+1, 4) quaternions -> (Shape, None);
        frames are independent, so a batch is split over ``threads`` (0: all cores)."""
        if kind == "euler":
            return self.robot.shape(angles, out=out, threads=threads), None
        if kind == "quaternion":
            return self.robot.shape_from_quaternion(angles, out=out, threads=threads), None
        raise ValueError(f'kind must be "euler" or "quaternion", got {kind!r}')
