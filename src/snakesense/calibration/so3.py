"""Rotations for the calibration, in numpy, vectorised over leading axes: the exponential and
logarithm of SO(3), the chordal L2 mean, and the relative rotations and twists of a robot's
joints for given sensor mountings (conventions: docs/conventions.md)."""

from __future__ import annotations

import numpy as np

from ..estimators.reference import joint_from_matrix


def hat(v: np.ndarray) -> np.ndarray:
    """(..., 3) -> (..., 3, 3) the cross-product matrix [v]x."""
    m = np.zeros(np.shape(v)[:-1] + (3, 3))
    m[..., 0, 1], m[..., 0, 2], m[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    m[..., 1, 0], m[..., 2, 0], m[..., 2, 1] = v[..., 2], -v[..., 1], v[..., 0]
    return m


def exp3(v: np.ndarray) -> np.ndarray:
    """(..., 3) rotation vectors (radians) -> (..., 3, 3) rotations (Rodrigues)."""
    v = np.asarray(v, dtype=float)
    theta = np.linalg.norm(v, axis=-1)[..., None, None]
    k = hat(v)
    small = theta < 1e-8
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta**2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    return np.eye(3) + a * k + b * (k @ k)


def log3(r: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations -> (..., 3) rotation vectors (radians), angle in [0, pi]."""
    r = np.asarray(r, dtype=float)
    cos = np.clip((np.trace(r, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    theta = np.arccos(cos)
    axis = np.stack([r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0], r[..., 1, 0] - r[..., 0, 1]], axis=-1)
    sin = np.sin(theta)
    near_pi = theta > np.pi - 1e-6
    scale = np.where(theta < 1e-8, 0.5 + theta**2 / 12.0, theta / (2.0 * np.where(sin == 0, 1.0, sin)))
    v = axis * scale[..., None]
    if np.any(near_pi):  # the antisymmetric part vanishes: the axis from the symmetric part
        sym = (r[near_pi] + np.swapaxes(r[near_pi], -1, -2)) / 2.0 - np.eye(3) * cos[near_pi][..., None, None]
        col = np.argmax(np.linalg.norm(sym, axis=-2), axis=-1)
        ax = np.take_along_axis(sym, col[..., None, None].repeat(3, -2), -1)[..., 0]
        ax /= np.linalg.norm(ax, axis=-1, keepdims=True)
        sign = np.where(np.sum(ax * axis[near_pi], axis=-1) < 0, -1.0, 1.0)
        v[near_pi] = ax * (sign * theta[near_pi])[..., None]
    return v


def angle_deg(r: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> (...) rotation angle in degrees."""
    cos = (np.trace(r, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def project(m: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> the nearest rotation in the Frobenius norm (SVD, determinant +1)."""
    u, _, vt = np.linalg.svd(m)
    d = np.sign(np.linalg.det(u @ vt))
    u = u.copy()
    u[..., :, 2] *= d[..., None]
    return u @ vt


def chordal_mean(r: np.ndarray, axis: int = 0) -> np.ndarray:
    """The chordal L2 mean of rotations along ``axis``: the rotation nearest to their arithmetic mean
    (it minimises the sum of squared Frobenius distances; for small spreads it equals the geodesic mean)."""
    return project(np.mean(r, axis=axis))


def relative(world_from_sensor: np.ndarray, platform_from_sensor: np.ndarray) -> np.ndarray:
    """(T, n+1, 3, 3) sensor orientations and (n+1, 3, 3) mountings -> (T, n, 3, 3) P(j-1)_from_Pj."""
    w = world_from_sensor @ np.ascontiguousarray(np.swapaxes(platform_from_sensor, -1, -2))
    return np.ascontiguousarray(np.swapaxes(w[:, :-1], -1, -2)) @ np.ascontiguousarray(w[:, 1:])  # contiguous: faster


def joints(world_from_sensor: np.ndarray, platform_from_sensor: np.ndarray,
           joint_order: str) -> tuple[np.ndarray, np.ndarray]:
    """Joint angles (T, n, 2) [theta_x, theta_y] and twists (T, n), degrees, for these mountings."""
    return joint_from_matrix(relative(world_from_sensor, platform_from_sensor), joint_order)


def rms(x: np.ndarray, axis: int | tuple[int, ...] | None = 0) -> np.ndarray:
    return np.sqrt(np.mean(np.square(x), axis=axis))


# The two axes of a U-joint in its own platforms' frames: joint_order -> (lower, upper); the
# lower axis turns with P(j-1), the upper with Pj ("yx": R = Ry(ty) Rx(tx): y first from below).
JOINT_AXES = {"yx": (1, 0), "xy": (0, 1)}
AXIS_NAMES = "xyz"
