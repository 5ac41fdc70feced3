"""Kinematics of every implementation on the same data (in the style of dlaidig/vqf's tests).

Implementations:
  "core"       snakesense.Robot (the C core through the extension)
  "reference"  snakesense.estimators.reference (vectorised numpy, written independently)
  "pinocchio"  Pinocchio on robot.to_urdf() (forward kinematics only)

Synthetic sensor data is built here from elementary rotations and quaternion products,
not with either implementation. Conventions: docs/conventions.md.
"""

from __future__ import annotations

import csv
import math
import tomllib
import zlib
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from snakesense import Robot, Tool, _core
from snakesense.estimators import reference as ref
from snakesense.model.urdf import urdf_joint_names

TOL_MM = 1e-9
TOL_DEG = 1e-9
MAX_MODULES = _core.MAX_MODULES
CASES_DIR = Path(__file__).resolve().parents[1] / "testdata" / "cases"


# ---------------------------------------------------------------------------
# Independent helpers: elementary rotations, Euler angles, quaternions, distances
# ---------------------------------------------------------------------------


def rot(axis: str, angle_deg) -> np.ndarray:
    """(..., 3, 3) rotation about x, y or z by angle_deg (array-like)."""
    a = np.radians(np.asarray(angle_deg, dtype=float))
    c, s = np.cos(a), np.sin(a)
    m = np.zeros(a.shape + (3, 3))
    i, j = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}[axis]
    k = 3 - i - j
    m[..., k, k] = 1.0
    m[..., i, i] = c
    m[..., j, j] = c
    m[..., i, j] = -s
    m[..., j, i] = s
    return m


def matrix_from_rpy(rpy_deg) -> np.ndarray:
    rpy_deg = np.asarray(rpy_deg, dtype=float)
    return rot("z", rpy_deg[..., 2]) @ rot("y", rpy_deg[..., 1]) @ rot("x", rpy_deg[..., 0])


def rpy_from_matrix(m: np.ndarray) -> np.ndarray:
    """ZYX roll, pitch, yaw in degrees (docs/conventions.md), gimbal lock -> roll 0."""
    cp = np.hypot(m[..., 0, 0], m[..., 1, 0])
    locked = cp <= 1e-12
    roll = np.where(locked, 0.0, np.arctan2(m[..., 2, 1], m[..., 2, 2]))
    yaw = np.where(locked, np.arctan2(-m[..., 0, 1], m[..., 1, 1]), np.arctan2(m[..., 1, 0], m[..., 0, 0]))
    return np.degrees(np.stack([roll, np.arctan2(-m[..., 2, 0], cp), yaw], axis=-1))


def ujoint(joint_deg, order: str, twist_deg=None) -> np.ndarray:
    """U-joint rotation of [theta_x, theta_y] (..., 2); with twist_deg, Rz(twist) between the two."""
    joint_deg = np.asarray(joint_deg, dtype=float)
    rx, ry = rot("x", joint_deg[..., 0]), rot("y", joint_deg[..., 1])
    mid = np.broadcast_to(np.eye(3), rx.shape) if twist_deg is None else rot("z", twist_deg)
    return ry @ mid @ rx if order == "yx" else rx @ mid @ ry


def chain(world_from_p0: np.ndarray, p_from_next: np.ndarray) -> np.ndarray:
    """(T, 3, 3) base and (T, n, 3, 3) relative rotations -> (T, n+1, 3, 3) world_from_Pi."""
    t, n = p_from_next.shape[:2]
    out = np.empty((t, n + 1, 3, 3))
    out[:, 0] = world_from_p0
    for j in range(n):
        out[:, j + 1] = out[:, j] @ p_from_next[:, j]
    return out


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def quat_axis(axis: str, angle_deg) -> np.ndarray:
    h = np.radians(np.asarray(angle_deg, dtype=float)) / 2
    q = np.zeros(h.shape + (4,))
    q[..., 0] = np.cos(h)
    q[..., 1 + "xyz".index(axis)] = np.sin(h)
    return q


def sensor_quaternions(base_rpy_deg: np.ndarray, joint_deg: np.ndarray, order: str) -> np.ndarray:
    """World orientation quaternions (T, n+1, 4) of P0..Pn built from quaternion products only."""
    q = quat_mul(quat_mul(quat_axis("z", base_rpy_deg[:, 2]), quat_axis("y", base_rpy_deg[:, 1])),
                 quat_axis("x", base_rpy_deg[:, 0]))
    t, n = joint_deg.shape[:2]
    out = np.empty((t, n + 1, 4))
    out[:, 0] = q
    for j in range(n):
        qx, qy = quat_axis("x", joint_deg[:, j, 0]), quat_axis("y", joint_deg[:, j, 1])
        q = quat_mul(q, quat_mul(qy, qx) if order == "yx" else quat_mul(qx, qy))
        out[:, j + 1] = q
    return out


def geodesic_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle of a^T b in degrees, accurate for small and large angles."""
    m = np.swapaxes(a, -1, -2) @ b
    c = (np.trace(m, axis1=-2, axis2=-1) - 1) / 2
    v = np.stack([m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], -1)
    return np.degrees(np.arctan2(np.linalg.norm(v, axis=-1) / 2, c))


def wrap_deg(x):
    return (np.asarray(x) + 180.0) % 360.0 - 180.0


def assert_angles(got, want, what: str, tol=TOL_DEG) -> None:
    err = np.max(np.abs(wrap_deg(np.asarray(got) - np.asarray(want))), initial=0.0)
    assert err <= tol, f"{what}: max error {err:.3g} deg > {tol:g}"


def assert_poses(got: dict, want: dict, what: str = "") -> None:
    """Positions to TOL_MM, rotation matrices to TOL_DEG (geodesic) and ZYX angles to TOL_DEG."""
    err_mm = np.max(np.abs(got["xyz_mm"] - want["xyz_mm"]), initial=0.0)
    assert err_mm <= TOL_MM, f"{what} xyz_mm: max error {err_mm:.3g} mm"
    # |A - B|_F = 2 sqrt(2) sin(angle / 2): an accurate small-angle distance.
    diff = np.linalg.norm(got["p0_from_body"] - want["p0_from_body"], axis=(-2, -1))
    err_deg = np.degrees(2 * np.arcsin(np.minimum(diff / (2 * math.sqrt(2)), 1.0))).max(initial=0.0)
    assert err_deg <= TOL_DEG, f"{what} p0_from_body: max error {err_deg:.3g} deg"
    assert_angles(got["rpy_deg"], want["rpy_deg"], f"{what} rpy_deg")


def random_robot(rng: np.random.Generator, n: int, order: str) -> Robot:
    """Per-module lengths and a translated, rotated tool."""
    return Robot(modules=n, joint_order=order,
                 d1_mm=rng.uniform(5.0, 40.0, n).tolist(), d2_mm=rng.uniform(5.0, 40.0, n).tolist(),
                 tool=Tool(xyz_mm=tuple(rng.uniform(-20.0, 20.0, 3) + [0, 0, 40]),
                           rpy_deg=(rng.uniform(-180, 180), rng.uniform(-80, 80), rng.uniform(-180, 180))))


def random_base(rng: np.random.Generator, t: int) -> np.ndarray:
    """(T, 3) yawed and tilted base orientations [roll, pitch, yaw] degrees, far from identity."""
    return np.stack([rng.uniform(-60, 60, t), rng.uniform(-60, 60, t), rng.uniform(-180, 180, t)], axis=-1)


def seed(*parts) -> np.random.Generator:
    """A generator seeded from the test's name and parameters (the same on every run)."""
    return np.random.default_rng(zlib.crc32(repr(parts).encode()))


# ---------------------------------------------------------------------------
# The implementations, behind one interface. Shapes carry a leading frame axis T.
# ---------------------------------------------------------------------------


def _shape_dict(s) -> dict:
    return {k: getattr(s, k) for k in ("joint_deg", "twist_deg", "xyz_mm", "p0_from_body", "rpy_deg")}


class CoreImpl:
    name = "core"

    def forward(self, robot, joint_deg):
        return _shape_dict(robot.forward(joint_deg))

    def shape_from_euler(self, robot, euler_deg):
        return _shape_dict(robot.shape(euler_deg))

    def shape_from_quaternion(self, robot, wxyz):
        return _shape_dict(robot.shape_from_quaternion(wxyz))

    def shape_from_matrix(self, robot, world_from_platform):
        return _shape_dict(robot.shape_from_matrix(world_from_platform))


class ReferenceImpl:
    name = "reference"

    @staticmethod
    def _geometry(robot):
        return robot.d1_mm, robot.d2_mm, robot.joint_order, robot.tool.xyz_mm, robot.tool.rpy_deg

    def forward(self, robot, joint_deg):
        return ref.forward(joint_deg, *self._geometry(robot))

    def shape_from_euler(self, robot, euler_deg):
        return ref.shape_from_euler(euler_deg, *self._geometry(robot))

    def shape_from_quaternion(self, robot, wxyz):
        return ref.shape_from_matrix(ref.matrix_from_quaternion(wxyz), *self._geometry(robot))

    def shape_from_matrix(self, robot, world_from_platform):
        return ref.shape_from_matrix(world_from_platform, *self._geometry(robot))


class PinocchioImpl:
    """Pinocchio forwardKinematics + updateFramePlacements on the exported URDF; metres -> mm."""

    name = "pinocchio"

    def forward(self, robot, joint_deg):
        model = pin.buildModelFromXML(robot.to_urdf())
        data = model.createData()
        n = robot.modules
        frames = [model.getFrameId(f"p{j}") for j in range(1, n + 1)] + [model.getFrameId("g")]
        # q index of each URDF joint, and which of [theta_x, theta_y] of which module it carries.
        slots = [(model.idx_qs[model.getJointId(name)], int(name[1:].split("_")[0]) - 1, "xy".index(name[-1]))
                 for name in urdf_joint_names(robot)]
        t = joint_deg.shape[0]
        xyz, mats = np.empty((t, n + 1, 3)), np.empty((t, n + 1, 3, 3))
        rpy = np.empty((t, n + 1, 3))
        q = np.zeros(model.nq)
        for f in range(t):
            for iq, module, k in slots:
                q[iq] = math.radians(joint_deg[f, module, k])
            pin.forwardKinematics(model, data, q)
            pin.updateFramePlacements(model, data)
            for b, fid in enumerate(frames):
                placement = data.oMf[fid]
                xyz[f, b] = placement.translation * 1000.0
                mats[f, b] = placement.rotation
                rpy[f, b] = np.degrees(pin.rpy.matrixToRpy(placement.rotation))
        return {"xyz_mm": xyz, "p0_from_body": mats, "rpy_deg": rpy}


FORWARD_IMPLS = {impl.name: impl for impl in (CoreImpl(), ReferenceImpl(), PinocchioImpl())}
SHAPE_IMPLS = {impl.name: impl for impl in (CoreImpl(), ReferenceImpl())}


@pytest.fixture(params=list(FORWARD_IMPLS))
def forward_impl(request):
    return FORWARD_IMPLS[request.param]


@pytest.fixture(params=list(SHAPE_IMPLS))
def shape_impl(request):
    return SHAPE_IMPLS[request.param]


# ---------------------------------------------------------------------------
# Forward kinematics
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("order", ["yx", "xy"])
def test_forward_hand_computed(forward_impl, order):
    """One module, d1 = 10, d2 = 20, worked out on paper; tool 40 mm along z of P1, then yawed 90."""
    robot = Robot(modules=1, d1_mm=10.0, d2_mm=20.0, joint_order=order, tool=Tool((0, 0, 40), (0, 0, 90)))
    joint = np.array([[[0.0, 0.0]], [[0.0, 90.0]], [[90.0, 0.0]], [[90.0, 90.0]]])
    got = forward_impl.forward(robot, joint)
    # Ry(90) z = +x; Rx(90) z = -y; Ry(90)Rx(90) z = Ry(90)(-y) = -y; Rx(90)Ry(90) z = Rx(90)x = +x.
    z_of_p1 = [(0, 0, 1), (1, 0, 0), (0, -1, 0), (0, -1, 0) if order == "yx" else (1, 0, 0)]
    want_p1 = np.array([(0, 0, 10)]) + 20.0 * np.array(z_of_p1)
    np.testing.assert_allclose(got["xyz_mm"][:, 0], want_p1, rtol=0, atol=TOL_MM)
    np.testing.assert_allclose(got["xyz_mm"][:, 1], want_p1 + 40.0 * np.array(z_of_p1), rtol=0, atol=TOL_MM)
    np.testing.assert_allclose(got["p0_from_body"][1, 0], [[0, 0, 1], [0, 1, 0], [-1, 0, 0]], rtol=0, atol=1e-15)
    # G = P1 * Rz(90): G's x axis is P1's y axis.
    np.testing.assert_allclose(got["p0_from_body"][:, 1, :, 0], got["p0_from_body"][:, 0, :, 1], rtol=0, atol=1e-15)
    assert_angles(got["rpy_deg"][0], [[0, 0, 0], [0, 0, 90]], "straight robot")


@pytest.mark.parametrize("order", ["yx", "xy"])
@pytest.mark.parametrize("n", [1, 4, 10, 20, 50])
@pytest.mark.parametrize("pair", [("core", "reference"), ("core", "pinocchio"), ("reference", "pinocchio")],
                         ids=lambda p: "-".join(p))
def test_forward_implementations_agree(pair, n, order):
    rng = seed("forward", n, order)
    robot = random_robot(rng, n, order)
    frames = 20 if n <= 20 else 8
    joint = rng.uniform(-90, 90, (frames, n, 2))
    a, b = (FORWARD_IMPLS[name].forward(robot, joint) for name in pair)
    assert_poses(a, b, f"{pair[0]} vs {pair[1]}, n={n} {order}")


def test_pinocchio_q_order_is_urdf_joint_names():
    """urdf_joint_names is the q order Pinocchio builds: per module (theta_y, theta_x) for "yx"."""
    for order in ("yx", "xy"):
        robot = Robot(modules=5, joint_order=order)
        model = pin.buildModelFromXML(robot.to_urdf())
        names = urdf_joint_names(robot)
        assert [model.idx_qs[model.getJointId(name)] for name in names] == list(range(model.nq))
        assert names[:2] == (["j1_y", "j1_x"] if order == "yx" else ["j1_x", "j1_y"])


# ---------------------------------------------------------------------------
# Round trip: joint angles -> synthetic sensors on a yawed, tilted base -> shape
# ---------------------------------------------------------------------------


def synthetic_sensors(rng, robot, frames, limit_deg=85.0):
    n, order = robot.modules, robot.joint_order
    joint = rng.uniform(-limit_deg, limit_deg, (frames, n, 2))
    base_rpy = random_base(rng, frames)
    world = chain(matrix_from_rpy(base_rpy), ujoint(joint, order))
    assert np.all(geodesic_deg(world[:, 0], np.eye(3)) > 1.0)  # the base is not at identity
    return joint, base_rpy, world


@pytest.mark.parametrize("source", ["euler", "quaternion", "matrix"])
@pytest.mark.parametrize("order", ["yx", "xy"])
@pytest.mark.parametrize("n", [1, 4, 20, 50, MAX_MODULES])
def test_round_trip(shape_impl, n, order, source):
    rng = seed("round trip", n, order, source)
    robot = random_robot(rng, n, order)
    joint, base_rpy, world = synthetic_sensors(rng, robot, frames=40)
    if source == "euler":
        got = shape_impl.shape_from_euler(robot, rpy_from_matrix(world))
    elif source == "quaternion":
        q = sensor_quaternions(base_rpy, joint, order)
        q *= rng.choice([-1.0, 1.0], size=q.shape[:2])[..., None]  # q and -q are the same rotation
        got = shape_impl.shape_from_quaternion(robot, q)
    else:
        got = shape_impl.shape_from_matrix(robot, world)
    assert_angles(got["joint_deg"], joint, "joint_deg")
    assert np.max(np.abs(got["twist_deg"])) <= TOL_DEG
    assert_poses(got, ReferenceImpl().forward(robot, joint), f"{shape_impl.name} poses")


def literal_paper_joint_angles(world_from_platform: np.ndarray) -> np.ndarray:
    """The paper's Eq. 3 as printed (R_Pj * R_Pj-1^T) with its Eq. 4 extraction -> [theta_x, theta_y] deg."""
    r = world_from_platform
    rr = r[:, 1:] @ np.swapaxes(r[:, :-1], -1, -2)
    ty = np.arctan2(-rr[..., 2, 0], np.hypot(rr[..., 0, 0], rr[..., 1, 0]))
    tx = np.arctan2(rr[..., 2, 1] / np.cos(ty), rr[..., 2, 2] / np.cos(ty))
    return np.degrees(np.stack([tx, ty], axis=-1))


def test_paper_eq3_pitfall(shape_impl):
    """With a yawed base the literal Eq. 3 gives wrong joint angles; R_Pj-1^T R_Pj gives the right ones."""
    rng = seed("eq3")
    robot = Robot(modules=4, joint_order="yx")  # the paper's Eq. 4 is order yx
    joint = rng.uniform(-40, 40, (30, 4, 2))
    # Sanity of the literal formula: level, unyawed base and one module -> it is right.
    level = chain(np.broadcast_to(np.eye(3), (30, 3, 3)), ujoint(joint[:, :1], "yx"))
    assert_angles(literal_paper_joint_angles(level), joint[:, :1], "literal Eq. 3 on a level base")
    base_rpy = np.tile([15.0, -20.0, 120.0], (30, 1))
    world = chain(matrix_from_rpy(base_rpy), ujoint(joint, "yx"))
    literal_err = np.max(np.abs(wrap_deg(literal_paper_joint_angles(world) - joint)))
    assert literal_err > 20.0, f"literal Eq. 3 should be far off with a yawed base, error {literal_err}"
    got = shape_impl.shape_from_euler(robot, rpy_from_matrix(world))
    assert_angles(got["joint_deg"], joint, "ours with a yawed base")


# ---------------------------------------------------------------------------
# Nearest U-joint rotation and residual twist
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("order", ["yx", "xy"])
def test_twist_leaves_angles_and_is_reported(shape_impl, order):
    rng = seed("twist", order)
    robot = random_robot(rng, 6, order)
    frames = 50
    joint = rng.uniform(-80, 80, (frames, 6, 2))
    twist = rng.uniform(-80, 80, (frames, 6))
    world = chain(matrix_from_rpy(random_base(rng, frames)), ujoint(joint, order, twist))
    got = shape_impl.shape_from_matrix(robot, world)
    assert_angles(got["joint_deg"], joint, "joint_deg with twist")
    assert_angles(got["twist_deg"], twist, "twist_deg")
    assert_poses(got, ReferenceImpl().forward(robot, joint), "poses chain the U-joint part only")
    got_euler = shape_impl.shape_from_euler(robot, rpy_from_matrix(world))
    assert_angles(got_euler["twist_deg"], twist, "twist_deg from Euler input")


def _ujoint_grid(step_deg: float, centre=(0.0, 0.0), half_width_deg=180.0):
    a = np.arange(-half_width_deg, half_width_deg + step_deg / 2, step_deg)
    gx, gy = np.meshgrid(centre[0] + a, centre[1] + a, indexing="ij")
    return np.stack([gx.ravel(), gy.ravel()], axis=-1)


@pytest.mark.parametrize("order", ["yx", "xy"])
@pytest.mark.parametrize("twist_deg", [-70.0, -12.0, 0.3, 35.0, 85.0])
def test_nearest_ujoint_brute_force(shape_impl, order, twist_deg):
    """No U-joint rotation is geodesically closer to the measured rotation than the reported one."""
    rng = seed("brute", order, twist_deg)
    joint_true = rng.uniform(-70, 70, 2)
    rel = ujoint(joint_true, order, twist_deg)
    base = matrix_from_rpy([20.0, -35.0, 160.0])
    world = np.stack([base, base @ rel])[None]
    got = shape_impl.shape_from_matrix(Robot(modules=1, joint_order=order), world)
    found = got["joint_deg"][0, 0]
    d_found = geodesic_deg(ujoint(found, order), rel)
    assert abs(d_found - abs(twist_deg)) <= 1e-9, "geodesic distance of the nearest U-joint is |twist|"
    assert abs(got["twist_deg"][0, 0] - twist_deg) <= TOL_DEG
    for grid in (_ujoint_grid(1.0), _ujoint_grid(0.01, found, 1.0), _ujoint_grid(1e-5, found, 1e-3)):
        d = geodesic_deg(ujoint(grid, order), rel)
        assert d.min() >= d_found - 1e-10, f"closer U-joint at {grid[d.argmin()]}: {d.min()} < {d_found}"


# ---------------------------------------------------------------------------
# Edge cases
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("base", ["level", "tilted"])
@pytest.mark.parametrize("sign", [1.0, -1.0])
@pytest.mark.parametrize("order", ["yx", "xy"])
def test_gimbal_lock(shape_impl, order, sign, base):
    """P2 at pitch +-90 in P0: finite output, roll 0, pitch +-90, rebuilt matrix == p0_from_body."""
    robot = Robot(modules=3, joint_order=order, tool=Tool((0, 0, 30)))
    tx2 = 30.0 if order == "yx" else 0.0  # for "xy", Rx(tx) on the left would tilt the pitch axis
    joint = np.array([[[0.0, 40.0 * sign], [tx2, 50.0 * sign], [10.0, -20.0]]])
    base_rpy = np.array([[0.0, 0.0, 0.0]]) if base == "level" else np.array([[25.0, -30.0, 150.0]])
    world = chain(matrix_from_rpy(base_rpy), ujoint(joint, order))
    for got in (shape_impl.forward(robot, joint), shape_impl.shape_from_euler(robot, rpy_from_matrix(world))):
        for key, value in got.items():
            assert np.all(np.isfinite(value)), key
        rpy_p2 = got["rpy_deg"][0, 1]
        assert rpy_p2[0] == 0.0
        assert abs(rpy_p2[1] - 90.0 * sign) <= TOL_DEG
        rebuilt = matrix_from_rpy(got["rpy_deg"])
        assert np.max(geodesic_deg(rebuilt, got["p0_from_body"])) <= TOL_DEG
        assert_poses(got, ReferenceImpl().forward(robot, joint), "gimbal-locked poses")


def test_yaw_wrapping(shape_impl):
    """Sensor yaws jumping from +179.9 to -179.9 give continuous joint angles."""
    robot = Robot(modules=5, joint_order="yx")
    frames = 3601  # the base turns a full circle and a bit, 0.1 deg a frame
    joint = np.tile([[10.0, -20.0], [5.0, 15.0], [-30.0, 2.0], [0.0, 0.0], [12.0, 12.0]], (frames, 1, 1))
    base_rpy = np.stack([np.full(frames, 3.0), np.full(frames, -4.0), np.linspace(-0.05, 360.05, frames)], -1)
    euler = rpy_from_matrix(chain(matrix_from_rpy(base_rpy), ujoint(joint, "yx")))
    jumps = np.abs(np.diff(euler[..., 2], axis=0))
    assert jumps.max() > 359.0 and np.all(np.any(jumps > 359.0, axis=0)), "every sensor's yaw wraps"
    got = shape_impl.shape_from_euler(robot, euler)
    assert_angles(got["joint_deg"], joint, "joint_deg across the yaw wrap")
    assert np.max(np.abs(np.diff(got["joint_deg"], axis=0))) <= TOL_DEG
    assert np.max(np.abs(np.diff(got["xyz_mm"], axis=0))) <= TOL_MM


def test_quaternion_sign_flips_change_nothing(shape_impl):
    rng = seed("flips")
    robot = random_robot(rng, 8, "xy")
    joint = rng.uniform(-80, 80, (30, 8, 2))
    q = sensor_quaternions(random_base(rng, 30), joint, "xy")
    flipped = q * rng.choice([-1.0, 1.0], size=q.shape[:2])[..., None]
    a, b = shape_impl.shape_from_quaternion(robot, q), shape_impl.shape_from_quaternion(robot, flipped)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def _random_inputs(rng, robot, frames):
    joint, base_rpy, world = synthetic_sensors(rng, robot, frames)
    q = sensor_quaternions(base_rpy, joint, robot.joint_order)
    return {"shape": rpy_from_matrix(world), "shape_from_quaternion": q, "shape_from_matrix": world,
            "forward": joint}


@pytest.mark.parametrize("method", ["shape", "shape_from_quaternion", "shape_from_matrix", "forward"])
def test_batch_equals_per_frame_loop(method):
    rng = seed("batch", method)
    robot = random_robot(rng, 7, "yx")
    x = _random_inputs(rng, robot, 300)[method]
    batch = getattr(robot, method)(x)
    single = [getattr(robot, method)(x[f]) for f in range(x.shape[0])]
    for key in ("joint_deg", "twist_deg", "xyz_mm", "p0_from_body", "rpy_deg"):
        np.testing.assert_array_equal(getattr(batch, key), np.stack([getattr(s, key) for s in single]), key)


@pytest.mark.parametrize("method", ["shape", "shape_from_quaternion", "shape_from_matrix", "forward"])
def test_threads_equal_single_thread(method):
    rng = seed("threads", method)
    robot = random_robot(rng, 9, "xy")
    x = _random_inputs(rng, robot, 5001)[method]  # > 2 * 256 frames: the core really uses 2 workers
    one = getattr(robot, method)(x, threads=1)
    for threads in (2, 0):
        np.testing.assert_array_equal(getattr(robot, method)(x, threads=threads).buffer, one.buffer)


# ---------------------------------------------------------------------------
# testdata/cases: the vectors the C tests read
# ---------------------------------------------------------------------------


def _case_dirs() -> list[Path]:
    return sorted(p for p in CASES_DIR.iterdir() if p.is_dir()) if CASES_DIR.is_dir() else []


def _read_csv(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], np.array(rows[1:], dtype=float).reshape(-1, len(rows[0]))
    return {name.strip(): body[:, k] for k, name in enumerate(header)}


def _case_robot(path: Path) -> Robot:
    """robot.toml read here with tomllib (format: docs/formats.md)."""
    with open(path, "rb") as f:
        d = tomllib.load(f)
    n = d["modules"]
    d1, d2 = [float(d.get("d1_mm", 25.0))] * n, [float(d.get("d2_mm", 25.0))] * n
    for j, module in enumerate(d.get("module", [])):
        d1[j] = float(module.get("d1_mm", d1[j]))
        d2[j] = float(module.get("d2_mm", d2[j]))
    tool = d.get("tool", {})
    return Robot(modules=n, d1_mm=d1, d2_mm=d2, joint_order=d.get("joint_order", "yx"),
                 tool=Tool(tuple(tool.get("xyz_mm", (0, 0, 0))), tuple(tool.get("rpy_deg", (0, 0, 0)))),
                 name=d.get("name", "robot"), joint_limit_deg=d.get("joint_limit_deg", 90.0))


def test_testdata_cases_present():
    if not CASES_DIR.is_dir():
        pytest.skip(f"{CASES_DIR} not generated yet")
    assert _case_dirs(), f"{CASES_DIR} has no cases"


@pytest.mark.parametrize("case", _case_dirs(), ids=lambda p: p.name)
def test_testdata_case(case):
    robot = _case_robot(case / "robot.toml")
    n = robot.modules
    angles, expected = _read_csv(case / "angles.csv"), _read_csv(case / "shape.csv")
    euler = np.stack([np.stack([angles[f"s{i}_{a}_deg"] for a in ("roll", "pitch", "yaw")], -1)
                      for i in range(n + 1)], axis=1)
    want_joint = np.stack([np.stack([expected[f"j{j}_{a}_deg"] for a in "xy"], -1) for j in range(1, n + 1)], 1)
    bodies = [f"p{j}" for j in range(1, n + 1)] + ["g"]
    want_xyz = np.stack([np.stack([expected[f"{b}_{a}_mm"] for a in "xyz"], -1) for b in bodies], 1)
    want_rpy = np.stack([np.stack([expected[f"{b}_{a}_deg"] for a in ("roll", "pitch", "yaw")], -1)
                         for b in bodies], 1)
    np.testing.assert_array_equal(angles["t_s"], expected["t_s"])
    results = [("angles.csv", robot.shape(euler))]
    if (case / "quat.csv").exists():
        quat = _read_csv(case / "quat.csv")
        wxyz = np.stack([np.stack([quat[f"s{i}_q{a}"] for a in "wxyz"], -1) for i in range(n + 1)], axis=1)
        results.append(("quat.csv", robot.shape_from_quaternion(wxyz)))
    twist = _read_csv(case / "twist.csv") if (case / "twist.csv").exists() else None
    for source, got in results:
        assert_angles(got.joint_deg, want_joint, f"{case.name} {source} joint_deg")
        err = np.max(np.abs(got.xyz_mm - want_xyz))
        assert err <= TOL_MM, f"{case.name} {source} xyz_mm: max error {err:.3g} mm"
        # Compare orientations as rotations (robust at gimbal lock) and as angles.
        assert np.max(geodesic_deg(matrix_from_rpy(got.rpy_deg), matrix_from_rpy(want_rpy))) <= TOL_DEG
        assert_angles(got.rpy_deg, want_rpy, f"{case.name} {source} rpy_deg")
        if twist is not None:
            want_twist = np.stack([twist[f"j{j}_twist_deg"] for j in range(1, n + 1)], -1)
            assert_angles(got.twist_deg, want_twist, f"{case.name} {source} twist_deg")


def test_sensor_mounting_is_undone_before_the_kinematics():
    """A sensor mounted rotated on its platform reads world_from_platform * platform_from_sensor;
    declaring that mounting gives back the shape of the square-mounted robot."""
    from snakesense import Sensor

    rng = np.random.default_rng(11)
    n = 5
    mounts = {i: tuple(rng.uniform(-40, 40, 3)) for i in (0, 2, 5)}
    square = Robot(modules=n, d1_mm=20, d2_mm=30)
    mounted = Robot(modules=n, d1_mm=20, d2_mm=30,
                    sensors=tuple(Sensor(i, node=i, rpy_deg=mounts.get(i, (0, 0, 0))) for i in range(n + 1)))
    world_from_platform = ref.matrix_from_euler_deg(rng.uniform(-50, 50, (7, n + 1, 3)))
    readings = world_from_platform.copy()
    for i, rpy in mounts.items():
        readings[:, i] = world_from_platform[:, i] @ ref.matrix_from_euler_deg(np.array(rpy))
    want = square.shape_from_matrix(world_from_platform)
    got = mounted.shape_from_matrix(readings)
    np.testing.assert_allclose(got.joint_deg, want.joint_deg, atol=1e-9)
    np.testing.assert_allclose(got.xyz_mm, want.xyz_mm, atol=1e-9)
    got_euler = mounted.shape(ref.euler_deg_from_matrix(readings))
    np.testing.assert_allclose(got_euler.joint_deg, want.joint_deg, atol=1e-9)
    # without the mounting the same readings give a different shape
    assert np.abs(square.shape_from_matrix(readings).joint_deg - want.joint_deg).max() > 1.0
