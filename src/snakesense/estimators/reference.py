"""A vectorised numpy implementation of the shape-sensing pipeline.

Written independently of the C core from the equations in docs/conventions.md, using
numpy's own trigonometry; it is the cross-check behind testdata/ (testdata/generate.py),
the tests and the benchmark's numpy peer. It is slower than the core and allocates.
All arrays carry a leading frame axis T.
"""

from __future__ import annotations

import numpy as np

from ..model.rotations import euler_deg_from_matrix, matrix_from_euler_deg, matrix_from_quaternion

__all__ = ["euler_deg_from_matrix", "forward", "joint_from_matrix", "joint_matrix", "matrix_from_euler_deg",
           "matrix_from_quaternion", "shape_from_euler", "shape_from_matrix"]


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
