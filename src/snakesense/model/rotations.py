"""Rotation conversions in numpy, in the conventions of docs/conventions.md (WT901 Euler angles
R = Rz(yaw) Ry(pitch) Rx(roll), body to world, degrees; quaternions w, x, y, z).

Vectorised over any leading axes; independent of the C core (the numpy reference pipeline,
snakesense.estimators.reference, and the tests build on them).
"""

from __future__ import annotations

import numpy as np


def wrap_deg(d: np.ndarray) -> np.ndarray:
    """Angles or angle differences into (-180, 180] degrees; values already there come back exactly
    (a difference of 1e-14 deg stays 1e-14, not a multiple of 180's rounding step)."""
    d = np.asarray(d, dtype=np.float64)
    return d - 360.0 * np.ceil((d - 180.0) / 360.0)


def rotation_angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Geodesic angle between rotation matrices (..., 3, 3): the angle of the rotation a^T b, degrees,
    from the Frobenius distance |a - b| = 2 sqrt(2) sin(angle / 2) (accurate for small angles)."""
    frob = np.sqrt(np.sum((np.asarray(a) - np.asarray(b)) ** 2, axis=(-1, -2)))
    return np.degrees(2.0 * np.arcsin(np.minimum(1.0, frob / (2.0 * np.sqrt(2.0)))))


def matrix_from_euler_deg(rpy_deg: np.ndarray) -> np.ndarray:
    """(..., 3) roll, pitch, yaw degrees -> (..., 3, 3) Rz(yaw) @ Ry(pitch) @ Rx(roll)."""
    a, b, g = np.moveaxis(np.radians(rpy_deg), -1, 0)
    ca, sa, cb, sb, cg, sg = np.cos(a), np.sin(a), np.cos(b), np.sin(b), np.cos(g), np.sin(g)
    m = np.empty(np.shape(a) + (3, 3))
    m[..., 0, 0] = cg * cb
    m[..., 0, 1] = cg * sb * sa - sg * ca
    m[..., 0, 2] = cg * sb * ca + sg * sa
    m[..., 1, 0] = sg * cb
    m[..., 1, 1] = sg * sb * sa + cg * ca
    m[..., 1, 2] = sg * sb * ca - cg * sa
    m[..., 2, 0] = -sb
    m[..., 2, 1] = cb * sa
    m[..., 2, 2] = cb * ca
    return m


def euler_deg_from_matrix(m: np.ndarray, gimbal_epsilon: float = 1e-12) -> np.ndarray:
    """(..., 3, 3) -> (..., 3) ZYX roll, pitch, yaw degrees; roll = 0 at gimbal lock."""
    cos_pitch = np.hypot(m[..., 0, 0], m[..., 1, 0])
    locked = cos_pitch <= gimbal_epsilon
    roll = np.where(locked, 0.0, np.arctan2(m[..., 2, 1], m[..., 2, 2]))
    yaw = np.where(locked, np.arctan2(-m[..., 0, 1], m[..., 1, 1]), np.arctan2(m[..., 1, 0], m[..., 0, 0]))
    pitch = np.arctan2(-m[..., 2, 0], cos_pitch)
    rpy = np.degrees(np.stack([roll, pitch, yaw], axis=-1))
    rpy[..., [0, 2]] = np.where(rpy[..., [0, 2]] <= -180.0, rpy[..., [0, 2]] + 360.0, rpy[..., [0, 2]])
    return rpy  # roll, yaw in (-180, 180]


def quaternion_from_euler_deg(rpy_deg: np.ndarray) -> np.ndarray:
    """(..., 3) roll, pitch, yaw degrees -> (..., 4) w, x, y, z of Rz(yaw) @ Ry(pitch) @ Rx(roll) (w >= 0 not enforced)."""
    a, b, g = np.moveaxis(np.radians(rpy_deg) * 0.5, -1, 0)
    ca, sa, cb, sb, cg, sg = np.cos(a), np.sin(a), np.cos(b), np.sin(b), np.cos(g), np.sin(g)
    return np.stack([ca * cb * cg + sa * sb * sg, sa * cb * cg - ca * sb * sg,
                     ca * sb * cg + sa * cb * sg, ca * cb * sg - sa * sb * cg], axis=-1)


def quaternion_from_matrix(m: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices -> (..., 4) unit quaternions w, x, y, z with w >= 0 (Shepperd's
    method: from the largest of the diagonal and the trace, accurate for every rotation, 180 deg too)."""
    m = np.asarray(m, dtype=np.float64)
    q = np.empty(m.shape[:-2] + (4,))
    tr = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
    which = np.argmax(np.stack([m[..., 0, 0], m[..., 1, 1], m[..., 2, 2], tr], axis=-1), axis=-1)
    for k in range(4):
        sel = which == k
        if not sel.any():
            continue
        r = m[sel]
        v = np.empty((len(r), 4))
        if k == 3:
            s = np.sqrt(1.0 + tr[sel]) * 2
            v[:, 0] = 0.25 * s
            v[:, 1:] = np.stack([r[:, 2, 1] - r[:, 1, 2], r[:, 0, 2] - r[:, 2, 0], r[:, 1, 0] - r[:, 0, 1]], -1) / s[:, None]
        else:
            i, j, l = k, (k + 1) % 3, (k + 2) % 3
            s = np.sqrt(1.0 + r[:, i, i] - r[:, j, j] - r[:, l, l]) * 2
            v[:, 1 + i] = 0.25 * s
            v[:, 1 + j] = (r[:, j, i] + r[:, i, j]) / s
            v[:, 1 + l] = (r[:, l, i] + r[:, i, l]) / s
            v[:, 0] = (r[:, l, j] - r[:, j, l]) / s
        q[sel] = v
    q *= np.where(q[..., :1] < 0, -1.0, 1.0)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def slerp(q0: np.ndarray, q1: np.ndarray, u: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions, (...) fractions -> the rotation a fraction u of the way from q0 to q1
    along the shorter arc (u = 0: q0; u = 1: q1 or -q1), unit length."""
    q0, q1, u = np.asarray(q0, dtype=np.float64), np.asarray(q1, dtype=np.float64), np.asarray(u, dtype=np.float64)
    dot = np.sum(q0 * q1, axis=-1)
    q1 = np.where((dot < 0.0)[..., None], -q1, q1)
    dot = np.minimum(np.abs(dot), 1.0)
    theta = np.arccos(dot)
    sin_theta = np.sin(theta)
    small = sin_theta < 1e-9  # (nearly) the same rotation: the straight line is exact enough
    safe = np.where(small, 1.0, sin_theta)
    w0 = np.where(small, 1.0 - u, np.sin((1.0 - u) * theta) / safe)
    w1 = np.where(small, u, np.sin(u * theta) / safe)
    q = w0[..., None] * q0 + w1[..., None] * q1
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def matrix_from_quaternion(wxyz: np.ndarray) -> np.ndarray:
    """(..., 4) quaternions w, x, y, z (normalised here) -> (..., 3, 3)."""
    q = wxyz / np.linalg.norm(wxyz, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    m = np.empty(np.shape(w) + (3, 3))
    m[..., 0, 0] = 1 - 2 * (y * y + z * z)
    m[..., 0, 1] = 2 * (x * y - w * z)
    m[..., 0, 2] = 2 * (x * z + w * y)
    m[..., 1, 0] = 2 * (x * y + w * z)
    m[..., 1, 1] = 1 - 2 * (x * x + z * z)
    m[..., 1, 2] = 2 * (y * z - w * x)
    m[..., 2, 0] = 2 * (x * z - w * y)
    m[..., 2, 1] = 2 * (y * z + w * x)
    m[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return m
