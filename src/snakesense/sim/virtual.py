"""The virtual robot: an independent model of the robot built with Pinocchio from its URDF.

It plays the part of the paper's Simscape model on dSPACE (Section 4): the same sensor
data go through it and through snakesense's algorithm, and the two must agree. Nothing
here uses snakesense's kinematics (the C core or ``snakesense.estimators.reference``):

- the model is ``pin.buildModelFromXML(robot.to_urdf())``; forward kinematics is
  Pinocchio's ``forwardKinematics`` + ``updateFramePlacements`` on frames p1..pN and g;
- platform orientations for many frames at once (the sensor simulator's truth) compose the
  Pinocchio model's own joint placements and axes in numpy (checked against Pinocchio's
  forward kinematics in tests/test_sim.py);
- reading joint angles from sensor orientations projects each relative rotation onto the
  U-joint's reachable set numerically: a Newton minimisation of the geodesic
  distance |log3(U(theta)^T R_rel)| (its own vectorised log3 and Jlog3, cross-checked
  against Pinocchio's ``pin.log3`` / ``pin.Jlog3`` in the tests), not the closed-form
  extraction of docs/conventions.md.

Conventions (frames, Euler angles, joint orders): docs/conventions.md.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..model import Robot
from ..model.urdf import urdf_joint_names

PROJECTION_TOLERANCE_RAD = 1e-12   # the projection stops when every Newton step is below this
PROJECTION_MAX_ITERATIONS = 50


def _pinocchio() -> Any:
    try:
        import pinocchio
    except ImportError as e:  # pragma: no cover - pin is a dependency of the simulator
        raise ImportError("the virtual robot needs Pinocchio: pip install pin") from e
    return pinocchio


# ---- rotations (own, vectorised) ----

_AXES = {"x": 0, "y": 1, "z": 2}


def axis_rotation(axis: str, angle_rad: Any) -> np.ndarray:
    """(..., 3, 3) rotations about the x, y or z axis by ``angle_rad`` (...)."""
    a = np.asarray(angle_rad, dtype=float)
    c, s = np.cos(a), np.sin(a)
    k = _AXES[axis]
    i, j = (k + 1) % 3, (k + 2) % 3
    m = np.zeros(a.shape + (3, 3))
    m[..., k, k] = 1.0
    m[..., i, i] = c
    m[..., j, j] = c
    m[..., i, j] = -s
    m[..., j, i] = s
    return m


def rotation_from_rpy_deg(rpy_deg: Any) -> np.ndarray:
    """(..., 3) roll, pitch, yaw degrees -> (..., 3, 3) Rz(yaw) Ry(pitch) Rx(roll) (WT901, URDF)."""
    r = np.radians(np.asarray(rpy_deg, dtype=float))
    return axis_rotation("z", r[..., 2]) @ axis_rotation("y", r[..., 1]) @ axis_rotation("x", r[..., 0])


def rpy_deg_from_rotation(m: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> (..., 3) ZYX roll, pitch, yaw degrees; roll, yaw in (-180, 180]; roll = 0
    at gimbal lock (cos pitch <= 1e-12), as docs/conventions.md says."""
    m = np.asarray(m, dtype=float)
    cos_pitch = np.hypot(m[..., 0, 0], m[..., 1, 0])
    locked = cos_pitch <= 1e-12
    roll = np.where(locked, 0.0, np.arctan2(m[..., 2, 1], m[..., 2, 2]))
    yaw = np.where(locked, np.arctan2(-m[..., 0, 1], m[..., 1, 1]), np.arctan2(m[..., 1, 0], m[..., 0, 0]))
    rpy = np.degrees(np.stack([roll, np.arctan2(-m[..., 2, 0], cos_pitch), yaw], axis=-1))
    rpy[..., 0::2] = np.where(rpy[..., 0::2] <= -180.0, rpy[..., 0::2] + 360.0, rpy[..., 0::2])
    return rpy


def quaternion_from_rotation(m: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> (..., 4) unit quaternions w, x, y, z with w >= 0 (Shepperd's method)."""
    m = np.asarray(m, dtype=float)
    tr = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
    diag = np.stack([tr, m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]], axis=-1)
    best = np.argmax(diag, axis=-1)
    q = np.empty(m.shape[:-2] + (4,))
    # each branch divides by its largest component, so none loses precision
    w = 0.5 * np.sqrt(np.maximum(1.0 + tr, 0.0))
    x = 0.5 * np.sqrt(np.maximum(1.0 + m[..., 0, 0] - m[..., 1, 1] - m[..., 2, 2], 0.0))
    y = 0.5 * np.sqrt(np.maximum(1.0 - m[..., 0, 0] + m[..., 1, 1] - m[..., 2, 2], 0.0))
    z = 0.5 * np.sqrt(np.maximum(1.0 - m[..., 0, 0] - m[..., 1, 1] + m[..., 2, 2], 0.0))
    d21, d02, d10 = m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]
    s21, s02, s10 = m[..., 2, 1] + m[..., 1, 2], m[..., 0, 2] + m[..., 2, 0], m[..., 1, 0] + m[..., 0, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        branches = [
            np.stack([w, d21 / (4 * w), d02 / (4 * w), d10 / (4 * w)], axis=-1),
            np.stack([d21 / (4 * x), x, s10 / (4 * x), s02 / (4 * x)], axis=-1),
            np.stack([d02 / (4 * y), s10 / (4 * y), y, s21 / (4 * y)], axis=-1),
            np.stack([d10 / (4 * z), s02 / (4 * z), s21 / (4 * z), z], axis=-1),
        ]
    for k, b in enumerate(branches):
        sel = best == k
        q[sel] = b[sel]
    q *= np.where(q[..., :1] < 0, -1.0, 1.0)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def rotation_from_quaternion(wxyz: Any) -> np.ndarray:
    """(..., 4) quaternions w, x, y, z (normalised here) -> (..., 3, 3)."""
    q = np.asarray(wxyz, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, v = q[..., 0], q[..., 1:]
    vx = _hat(v)
    eye = np.broadcast_to(np.eye(3), vx.shape)
    return eye + 2.0 * w[..., None, None] * vx + 2.0 * vx @ vx


def _hat(v: np.ndarray) -> np.ndarray:
    """(..., 3) -> (..., 3, 3) skew-symmetric [v]x."""
    m = np.zeros(v.shape[:-1] + (3, 3))
    m[..., 0, 1], m[..., 0, 2] = -v[..., 2], v[..., 1]
    m[..., 1, 0], m[..., 1, 2] = v[..., 2], -v[..., 0]
    m[..., 2, 0], m[..., 2, 1] = -v[..., 1], v[..., 0]
    return m


def log3(m: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations -> (..., 3) rotation vectors (axis * angle, angle in [0, pi])."""
    m = np.asarray(m, dtype=float)
    v = 0.5 * np.stack([m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], -1)
    s = np.linalg.norm(v, axis=-1)                                  # sin(angle)
    c = 0.5 * (m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2] - 1.0)    # cos(angle)
    angle = np.arctan2(s, c)
    with np.errstate(divide="ignore", invalid="ignore"):
        factor = np.where(s > 1e-8, angle / s, 1.0 + angle * angle / 6.0)
    out = v * factor[..., None]
    obtuse = c < 0  # v / sin(angle) loses precision towards pi: the axis from the symmetric part,
    if obtuse.any():  # (R + R^T) / 2 - cos(angle) I = (1 - cos(angle)) a a^T, and its sign from v
        mo, co = m[obtuse], c[obtuse]
        b = 0.5 * (mo + np.swapaxes(mo, -1, -2)) - co[:, None, None] * np.eye(3)
        k = np.argmax(np.diagonal(b, axis1=-2, axis2=-1), axis=-1)
        col = np.take_along_axis(b, k[:, None, None], axis=-1)[..., 0]
        axis = col / np.linalg.norm(col, axis=-1, keepdims=True)
        sign = np.where(np.einsum("ki,ki->k", axis, v[obtuse]) < 0, -1.0, 1.0)
        out[obtuse] = axis * (sign * angle[obtuse])[:, None]
    return out


def jlog3(m: np.ndarray, w: np.ndarray | None = None) -> np.ndarray:
    """(..., 3, 3) Jacobian of log3 for a right perturbation: log3(m exp(d)) = log3(m) + J d + O(d^2)
    (Pinocchio's Jlog3, the inverse of SO(3)'s right Jacobian). ``w``: log3(m) if known."""
    w = log3(m) if w is None else w
    t = np.linalg.norm(w, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        coef = np.where(t > 1e-4, 1.0 / (t * t) - (1.0 + np.cos(t)) / (2.0 * t * np.sin(t)), 1.0 / 12.0 + t * t / 720.0)
    wx = _hat(w)
    return np.eye(3) + 0.5 * wx + coef[..., None, None] * (wx @ wx)


# ---- the nearest U-joint rotation, numerically ----

def ujoint_rotation(joint_deg: Any, joint_order: str) -> np.ndarray:
    """(..., 2) [theta_x, theta_y] deg -> (..., 3, 3) Ry(ty) Rx(tx) ("yx") or Rx(tx) Ry(ty) ("xy")."""
    j = np.radians(np.asarray(joint_deg, dtype=float))
    rx, ry = axis_rotation("x", j[..., 0]), axis_rotation("y", j[..., 1])
    return ry @ rx if joint_order == "yx" else rx @ ry


def _residual(theta: np.ndarray, r: np.ndarray, joint_order: str, jacobian: bool = True):
    """r(theta) = log3(U(theta)^T R) (k, 3), its Jacobian (k, 3, 2) and U's second factor (k, 3, 3)."""
    rx, ry = axis_rotation("x", theta[:, 0]), axis_rotation("y", theta[:, 1])
    u, second = (ry @ rx, rx) if joint_order == "yx" else (rx @ ry, ry)
    e = np.swapaxes(u, -1, -2) @ r          # E = U^T R
    res = log3(e)
    if not jacobian:
        return res, None, second
    k = len(theta)
    ex, ey = np.broadcast_to([1.0, 0.0, 0.0], (k, 3)), np.broadcast_to([0.0, 1.0, 0.0], (k, 3))
    # body-frame rates of U: "yx" U = Ry Rx: dU/dtx = U [e_x]x, dU/dty = U [Rx^T e_y]x
    #                        "xy" U = Rx Ry: dU/dtx = U [Ry^T e_x]x, dU/dty = U [e_y]x
    if joint_order == "yx":
        omega = np.stack([ex, np.einsum("kji,kj->ki", second, ey)], axis=-1)
    else:
        omega = np.stack([np.einsum("kji,kj->ki", second, ex), ey], axis=-1)
    # U -> U exp([w] d) gives E -> exp(-[w] d) E = E exp(-[E^T w] d), so dr/dtheta = -Jlog3(E) E^T w
    jac = -jlog3(e, res) @ np.swapaxes(e, -1, -2) @ omega
    return res, jac, second


def _gradient(theta: np.ndarray, r: np.ndarray, joint_order: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    res, jac, _ = _residual(theta, r, joint_order)
    return np.einsum("kji,kj->ki", jac, res), jac, res


def _cost(theta: np.ndarray, r: np.ndarray, joint_order: str) -> np.ndarray:
    res = _residual(theta, r, joint_order, jacobian=False)[0]
    return np.einsum("ki,ki->k", res, res)


def _solve2(h: np.ndarray, g: np.ndarray) -> np.ndarray:
    det = h[:, 0, 0] * h[:, 1, 1] - h[:, 0, 1] * h[:, 1, 0]
    return np.stack([h[:, 1, 1] * g[:, 0] - h[:, 0, 1] * g[:, 1],
                     h[:, 0, 0] * g[:, 1] - h[:, 1, 0] * g[:, 0]], axis=-1) / det[:, None]


def nearest_ujoint(rel: Any, joint_order: str) -> tuple[np.ndarray, np.ndarray]:
    """Nearest U-joint rotation to each relative rotation R_rel = P(j-1)_from_Pj, found numerically.

    rel: (..., 3, 3). Returns joint_deg (..., 2) [theta_x, theta_y] and twist_deg (...): the
    residual rotation's angle about the cross-piece normal, i.e. the signed geodesic distance
    from R_rel to the nearest U-joint rotation (at the optimum the residual is all twist).

    Minimises f(theta) = |r(theta)|^2 / 2, r = log3(U(theta)^T R_rel), by Newton's method with
    the analytic gradient J^T r and a forward-difference Hessian of it (the Gauss-Newton
    matrix J^T J where that is not positive definite, and halved Gauss-Newton steps where a
    Newton step would increase f), from the angles that point U's z axis along R_rel's, until
    every step is below PROJECTION_TOLERANCE_RAD (1e-12 rad). Plain Gauss-Newton
    converges only linearly once the residual (the twist) is large; Newton stays quadratic.
    """
    if joint_order not in ("yx", "xy"):
        raise ValueError(f'joint_order must be "yx" or "xy", got {joint_order!r}')
    rel = np.asarray(rel, dtype=float)
    if rel.shape[-2:] != (3, 3):
        raise ValueError(f"rel must be (..., 3, 3), got shape {rel.shape}")
    lead = rel.shape[:-2]
    r = rel.reshape(-1, 3, 3)
    if joint_order == "yx":  # Ry Rx e_z = (sy cx, -sx, cy cx)
        tx = -np.arcsin(np.clip(r[:, 1, 2], -1.0, 1.0))
        ty = np.arctan2(r[:, 0, 2], r[:, 2, 2])
    else:                    # Rx Ry e_z = (sy, -sx cy, cx cy)
        ty = np.arcsin(np.clip(r[:, 0, 2], -1.0, 1.0))
        tx = np.arctan2(-r[:, 1, 2], r[:, 2, 2])
    theta = np.stack([tx, ty], axis=-1)  # radians
    active = np.arange(len(r))
    fd = 1e-7  # rad, the Hessian's forward-difference step
    for _ in range(PROJECTION_MAX_ITERATIONS):
        if active.size == 0:
            break
        th, ra = theta[active], r[active]
        g, jac, res = _gradient(th, ra, joint_order)
        hess = np.empty((len(th), 2, 2))
        for c in range(2):
            d = np.zeros(2)
            d[c] = fd
            hess[:, :, c] = (_gradient(th + d, ra, joint_order)[0] - g) / fd
        hess = 0.5 * (hess + np.swapaxes(hess, -1, -2))
        det = hess[:, 0, 0] * hess[:, 1, 1] - hess[:, 0, 1] * hess[:, 1, 0]
        bad = ~((hess[:, 0, 0] > 0) & (det > 1e-12 * (hess[:, 0, 0] + hess[:, 1, 1]) ** 2))
        if bad.any():  # not convex here: the Gauss-Newton matrix, slightly damped
            hess[bad] = np.swapaxes(jac[bad], -1, -2) @ jac[bad] + 1e-12 * np.eye(2)
        step = -_solve2(hess, g)
        # keep only steps that do not increase the cost (beyond rounding); else Gauss-Newton, halved
        cost = np.einsum("ki,ki->k", res, res)
        uphill = _cost(th + step, ra, joint_order) > cost + 1e-14 * (1.0 + cost)
        if uphill.any():
            k = np.flatnonzero(uphill)
            gn = np.swapaxes(jac[k], -1, -2) @ jac[k] + 1e-12 * np.eye(2)
            trial = -_solve2(gn, g[k])
            for _ in range(60):
                worse = _cost(th[k] + trial, ra[k], joint_order) > cost[k] + 1e-14 * (1.0 + cost[k])
                if not worse.any():
                    break
                trial[worse] *= 0.5
            step[k] = trial
        theta[active] = th + step
        # done: a small Newton step that did not go uphill (a halved step says nothing of convergence)
        active = active[(np.abs(step).max(axis=-1) >= PROJECTION_TOLERANCE_RAD) | uphill]
    if active.size:
        raise RuntimeError(f"nearest U-joint: Newton did not converge for {active.size} of {len(r)} rotations "
                           f"(a relative rotation at 90 degrees of twist has no unique nearest U-joint rotation)")
    res, _, second = _residual(theta, r, joint_order, jacobian=False)
    twist = np.einsum("ki,ki->k", res, second[:, 2, :])  # the residual along the cross-piece normal second^T e_z
    theta = (theta + np.pi) % (2 * np.pi) - np.pi
    return np.degrees(theta).reshape(lead + (2,)), np.degrees(twist).reshape(lead)


# ---- the virtual robot ----

class VirtualRobot:
    """The robot as an independent Pinocchio model (module docstring).

    joint_deg arrays are (T, n, 2) or (n, 2) [theta_x, theta_y] in degrees; results have the
    same leading axes. Bodies are P1..Pn then G (frames "p1".."pN", "g"), positions in mm, in
    P0's frame.
    """

    def __init__(self, robot: Robot):
        pin = _pinocchio()
        self.robot = robot
        self.n = robot.modules
        self.model = pin.buildModelFromXML(robot.to_urdf())
        self.data = self.model.createData()
        model = self.model
        names = urdf_joint_names(robot)
        model_names = [model.names[i] for i in range(1, model.njoints)]
        if model_names != names:
            raise RuntimeError(f"Pinocchio's joints {model_names} are not the URDF's chain {names}")
        # q index of theta_x and theta_y of each module
        self._q_index = np.array([[model.joints[model.getJointId(f"j{j}_{a}")].idx_q for a in "xy"]
                                  for j in range(1, self.n + 1)])
        self.frame_ids = [model.getFrameId(f"p{i}") for i in range(self.n + 1)] + [model.getFrameId("g")]
        # the model's structure for the vectorised platform rotations
        kinds = {"JointModelRX": "x", "JointModelRY": "y", "JointModelRZ": "z"}
        self._chain = []
        for i in range(1, model.njoints):
            kind = model.joints[i].shortname()
            if kind not in kinds:
                raise RuntimeError(f"joint {model.names[i]}: {kind} is not a revolute joint about x, y or z")
            self._chain.append((model.parents[i], np.array(model.jointPlacements[i].rotation), kinds[kind],
                                model.joints[i].idx_q))
        self._frame_rot = [(model.frames[f].parentJoint, np.array(model.frames[f].placement.rotation))
                           for f in self.frame_ids]
        self._platform_from_sensor = np.stack([np.array(pin.rpy.rpyToMatrix(*np.radians(s.rpy_deg)))
                                               for s in robot.sensors])

    def _joints(self, joint_deg: Any) -> tuple[np.ndarray, bool]:
        j = np.asarray(joint_deg, dtype=float)
        single = j.ndim == 2
        if single:
            j = j[None]
        if j.ndim != 3 or j.shape[1:] != (self.n, 2):
            raise ValueError(f"joint_deg must be (T, {self.n}, 2) or ({self.n}, 2), got shape {np.shape(joint_deg)}")
        return j, single

    def q(self, joint_deg: Any) -> np.ndarray:
        """(T, n, 2) joint angles deg -> (T, nq) Pinocchio configurations in radians."""
        j, single = self._joints(joint_deg)
        q = np.empty((len(j), self.model.nq))
        q[:, self._q_index.ravel()] = np.radians(j.reshape(len(j), 2 * self.n))
        return q[0] if single else q

    def forward(self, joint_deg: Any) -> dict[str, np.ndarray]:
        """Pinocchio forward kinematics: dict xyz_mm (T, n+1, 3), p0_from_body (T, n+1, 3, 3) and
        rpy_deg (T, n+1, 3) (ZYX of p0_from_body) of the bodies P1..Pn, G."""
        pin = _pinocchio()
        j, single = self._joints(joint_deg)
        qs = self.q(j)
        t, b = len(j), self.n + 1
        xyz = np.empty((t, b, 3))
        rot = np.empty((t, b, 3, 3))
        model, data, fids = self.model, self.data, self.frame_ids[1:]
        for k in range(t):
            pin.forwardKinematics(model, data, qs[k])
            pin.updateFramePlacements(model, data)
            placements = data.oMf
            for i, f in enumerate(fids):
                m = placements[f]
                xyz[k, i] = m.translation
                rot[k, i] = m.rotation
        xyz *= 1000.0
        out = {"xyz_mm": xyz, "p0_from_body": rot, "rpy_deg": rpy_deg_from_rotation(rot)}
        return {k: v[0] for k, v in out.items()} if single else out

    def platform_rotations(self, joint_deg: Any) -> np.ndarray:
        """(T, n+1, 3, 3) p0_from_Pi for i = 0..n (identity for P0), vectorised over T from the
        Pinocchio model's joint placements and axes."""
        j, single = self._joints(joint_deg)
        q = self.q(j)
        t = len(q)
        joint_rot = [np.broadcast_to(np.eye(3), (t, 3, 3))]  # universe
        for parent, placement, axis, iq in self._chain:
            joint_rot.append(joint_rot[parent] @ placement @ axis_rotation(axis, q[:, iq]))
        out = np.stack([joint_rot[parent] @ placement for parent, placement in self._frame_rot[:-1]], axis=1)
        return out[0] if single else out

    def platform_rotation(self, joint_deg: Any, platform: int) -> np.ndarray:
        """(T, 3, 3) p0_from_P``platform`` only (the part of ``platform_rotations`` it needs)."""
        j, single = self._joints(joint_deg)
        if not 0 <= platform <= self.n:
            raise ValueError(f"platform must be in 0..{self.n}, got {platform}")
        q = self.q(j)
        parent, placement = self._frame_rot[platform]
        chain = []
        while parent > 0:  # from the frame's joint down to the universe
            chain.append(parent)
            parent = self._chain[parent - 1][0]
        rot = np.broadcast_to(np.eye(3), (len(q), 3, 3))
        for i in reversed(chain):
            _, joint_placement, axis, iq = self._chain[i - 1]
            rot = rot @ joint_placement @ axis_rotation(axis, q[:, iq])
        rot = rot @ placement
        return rot[0] if single else rot

    def platforms_from_sensors(self, world_from_sensor: Any) -> np.ndarray:
        """(T, n+1, 3, 3) world_from_sensor -> world_from_platform, undoing the robot file's
        sensor mounting (robot.sensors rpy_deg): world_from_sensor . platform_from_sensor^T."""
        w = np.asarray(world_from_sensor, dtype=float)
        if w.shape[-3:] != (self.n + 1, 3, 3):
            raise ValueError(f"world_from_sensor must be (T, {self.n + 1}, 3, 3), got shape {w.shape}")
        return w @ np.swapaxes(self._platform_from_sensor, -1, -2)

    def joint_angles_from_sensors(self, world_from_sensor: Any, return_twist: bool = False) -> Any:
        """The virtual model's reading of the sensors: (T, n+1, 3, 3) world_from_sensor ->
        joint_deg (T, n, 2) [theta_x, theta_y] (and twist_deg (T, n) with ``return_twist``).

        Each relative rotation P(j-1)_from_Pj = R_(j-1)^T R_j (after undoing the sensor mounting)
        is projected numerically onto the nearest U-joint rotation (``nearest_ujoint``).
        """
        w = self.platforms_from_sensors(world_from_sensor)
        rel = np.swapaxes(w[..., :-1, :, :], -1, -2) @ w[..., 1:, :, :]
        joint_deg, twist_deg = nearest_ujoint(rel, self.robot.joint_order)
        return (joint_deg, twist_deg) if return_twist else joint_deg

    def shape_from_sensors(self, world_from_sensor: Any) -> dict[str, np.ndarray]:
        """Sensor orientations (T, n+1, 3, 3) -> dict joint_deg, twist_deg and the poses of ``forward``."""
        joint_deg, twist_deg = self.joint_angles_from_sensors(world_from_sensor, return_twist=True)
        out = self.forward(joint_deg)
        out.update(joint_deg=joint_deg, twist_deg=twist_deg)
        return out

    def shape_from_euler(self, euler_deg: Any) -> dict[str, np.ndarray]:
        """As ``shape_from_sensors`` for WT901 Euler angles (T, n+1, 3) roll, pitch, yaw deg."""
        return self.shape_from_sensors(rotation_from_rpy_deg(euler_deg))

    def shape_from_quaternion(self, wxyz: Any) -> dict[str, np.ndarray]:
        """As ``shape_from_sensors`` for unit quaternions (T, n+1, 4) w, x, y, z."""
        return self.shape_from_sensors(rotation_from_quaternion(wxyz))

    def __repr__(self) -> str:
        return f"<VirtualRobot {self.robot.name!r}: {self.n} modules, Pinocchio nq={self.model.nq}>"
