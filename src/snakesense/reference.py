"""A vectorised numpy implementation of the shape-sensing pipeline.

Written independently of the C core from the equations in docs/conventions.md, using
numpy's own trigonometry; it is the cross-check behind testdata/ (testdata/generate.py),
the tests and the benchmark's numpy peer. It is slower than the core and allocates.
All arrays carry a leading frame axis T.
"""

from __future__ import annotations

import numpy as np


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


def _rot(axis: str, angle_rad: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    m = np.zeros(np.shape(angle_rad) + (3, 3))
    i, j = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}[axis]
    k = 3 - i - j
    m[..., k, k] = 1
    m[..., i, i] = c
    m[..., j, j] = c
    m[..., i, j] = -s
    m[..., j, i] = s
    return m


def joint_matrix(joint_deg: np.ndarray, joint_order: str) -> np.ndarray:
    """(..., 2) theta_x, theta_y degrees -> (..., 3, 3) Ry @ Rx ("yx") or Rx @ Ry ("xy")."""
    rx = _rot("x", np.radians(joint_deg[..., 0]))
    ry = _rot("y", np.radians(joint_deg[..., 1]))
    return ry @ rx if joint_order == "yx" else rx @ ry


def joint_from_matrix(rel: np.ndarray, joint_order: str) -> tuple[np.ndarray, np.ndarray]:
    """Nearest U-joint angles (..., 2) [theta_x, theta_y] deg and residual twist (...) deg.

    "yx": rel = Ry(ty) Rz(twist) Rx(tx); "xy": rel = Rx(tx) Rz(twist) Ry(ty).
    """
    if joint_order == "yx":
        ty = np.arctan2(-rel[..., 2, 0], rel[..., 0, 0])
        tx = np.arctan2(-rel[..., 1, 2], rel[..., 1, 1])
        tw = np.arctan2(rel[..., 1, 0], np.hypot(rel[..., 0, 0], rel[..., 2, 0]))
    else:
        ty = np.arctan2(rel[..., 0, 2], rel[..., 0, 0])
        tx = np.arctan2(rel[..., 2, 1], rel[..., 1, 1])
        tw = np.arctan2(-rel[..., 0, 1], np.hypot(rel[..., 0, 0], rel[..., 0, 2]))
    return np.degrees(np.stack([tx, ty], axis=-1)), np.degrees(tw)


def forward(joint_deg, d1_mm, d2_mm, joint_order="yx", tool_xyz_mm=(0, 0, 0), tool_rpy_deg=(0, 0, 0)) -> dict:
    """Joint angles (T, n, 2) -> dict of xyz_mm (T, n+1, 3), p0_from_body (T, n+1, 3, 3), rpy_deg (T, n+1, 3).

    Bodies are P1..Pn then G, in P0's frame: per module translate d1 along z, rotate by
    the joint, translate d2 along z; G = Pn * tool.
    """
    joint_deg = np.asarray(joint_deg, dtype=float)
    t, n = joint_deg.shape[:2]
    d1 = np.broadcast_to(np.asarray(d1_mm, dtype=float), (n,))
    d2 = np.broadcast_to(np.asarray(d2_mm, dtype=float), (n,))
    joints = joint_matrix(joint_deg, joint_order)  # (T, n, 3, 3)
    rot = np.broadcast_to(np.eye(3), (t, 3, 3)).copy()
    pos = np.zeros((t, 3))
    xyz = np.empty((t, n + 1, 3))
    mats = np.empty((t, n + 1, 3, 3))
    for j in range(n):
        pos = pos + d1[j] * rot[:, :, 2]
        rot = rot @ joints[:, j]
        pos = pos + d2[j] * rot[:, :, 2]
        xyz[:, j], mats[:, j] = pos, rot
    tool_rot = matrix_from_euler_deg(np.asarray(tool_rpy_deg, dtype=float))
    xyz[:, n] = pos + np.einsum("tij,j->ti", rot, np.asarray(tool_xyz_mm, dtype=float))
    mats[:, n] = rot @ tool_rot
    return {"xyz_mm": xyz, "p0_from_body": mats, "rpy_deg": euler_deg_from_matrix(mats)}


def shape_from_matrix(world_from_platform, d1_mm, d2_mm, joint_order="yx", tool_xyz_mm=(0, 0, 0),
                      tool_rpy_deg=(0, 0, 0)) -> dict:
    """Sensor orientations (T, n+1, 3, 3) -> dict with joint_deg, twist_deg and the poses of ``forward``."""
    r = np.asarray(world_from_platform, dtype=float)
    rel = np.swapaxes(r[:, :-1], -1, -2) @ r[:, 1:]  # P(j-1)_from_Pj = R_{j-1}^T R_j
    joint_deg, twist_deg = joint_from_matrix(rel, joint_order)
    out = forward(joint_deg, d1_mm, d2_mm, joint_order, tool_xyz_mm, tool_rpy_deg)
    out.update(joint_deg=joint_deg, twist_deg=twist_deg)
    return out


def shape_from_euler(euler_deg, *args, **kwargs) -> dict:
    """Sensor Euler angles (T, n+1, 3) WT901 roll, pitch, yaw degrees -> see ``shape_from_matrix``."""
    return shape_from_matrix(matrix_from_euler_deg(np.asarray(euler_deg, dtype=float)), *args, **kwargs)
