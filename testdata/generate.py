#!/usr/bin/env python3
"""Write snakesense's language-neutral test vectors (testdata/README.md describes every file).

    .venv/bin/python testdata/generate.py

Uses numpy and snakesense/estimators/reference.py only (loaded from its file with
snakesense/model/rotations.py, so the C extension is never imported). Every case has its own fixed seed: rerunning rewrites identical files.

How a case is made: true joint angles (and, optionally, a known twist per joint) give each
module's relative rotation, Ry(ty) Rz(twist) Rx(tx) for "yx" or Rx(tx) Rz(twist) Ry(ty)
for "xy"; a yawed and tilted base orientation (new every frame) is chained with them into
the sensors' world orientations, which are written as WT901 Euler angles (and quaternions
with random signs). The expected shape is reference.forward of the true joint angles, and
the expected twist is the injected one. Before writing, the reference pipeline is run on
the written inputs and must reproduce the expected outputs to 1e-9.
"""

from __future__ import annotations

import importlib
import sys
import types
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def _load_reference() -> types.ModuleType:
    """snakesense.estimators.reference without the package's __init__ files (they load the C extension)."""
    src = HERE.parent / "src" / "snakesense"
    for name, path in (("_snakesense_files", src), ("_snakesense_files.model", src / "model"),
                       ("_snakesense_files.estimators", src / "estimators")):
        package = types.ModuleType(name)
        package.__path__ = [str(path)]
        sys.modules[name] = package
    return importlib.import_module("_snakesense_files.estimators.reference")


ref = _load_reference()

SEED = 20240611
RATE_HZ = 100.0
SELF_CHECK_TOL = 1e-9  # mm and deg


def fmt(x: float) -> str:
    """Shortest text that reads back as exactly the same double (Python's repr)."""
    return repr(float(x))


# ---- rotations (degrees), vectorised over leading axes ----

def rx(a):
    return ref.matrix_from_euler_deg(np.stack([a, np.zeros_like(a), np.zeros_like(a)], -1))


def ry(a):
    return ref.matrix_from_euler_deg(np.stack([np.zeros_like(a), a, np.zeros_like(a)], -1))


def rz(a):
    return ref.matrix_from_euler_deg(np.stack([np.zeros_like(a), np.zeros_like(a), a], -1))


def relative_rotation(joint_deg, twist_deg, order):
    """(…, 2) [tx, ty] and (…) twist -> (…, 3, 3) Ry Rz Rx ("yx") or Rx Rz Ry ("xy")."""
    tx, ty = joint_deg[..., 0], joint_deg[..., 1]
    if order == "yx":
        return ry(ty) @ rz(twist_deg) @ rx(tx)
    return rx(tx) @ rz(twist_deg) @ ry(ty)


def quaternion_from_matrix(m):
    """(…, 3, 3) -> (…, 4) unit w, x, y, z with w >= 0 (Shepperd's method)."""
    m = np.asarray(m)
    flat = m.reshape(-1, 3, 3)
    q = np.empty((flat.shape[0], 4))
    for i, r in enumerate(flat):
        tr = np.trace(r)
        k = int(np.argmax([tr, r[0, 0], r[1, 1], r[2, 2]]))
        if k == 0:
            s = 2 * np.sqrt(1 + tr)
            v = [s / 4, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
        elif k == 1:
            s = 2 * np.sqrt(1 + r[0, 0] - r[1, 1] - r[2, 2])
            v = [(r[2, 1] - r[1, 2]) / s, s / 4, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s]
        elif k == 2:
            s = 2 * np.sqrt(1 + r[1, 1] - r[0, 0] - r[2, 2])
            v = [(r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, s / 4, (r[1, 2] + r[2, 1]) / s]
        else:
            s = 2 * np.sqrt(1 + r[2, 2] - r[0, 0] - r[1, 1])
            v = [(r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, s / 4]
        v = np.array(v) / np.linalg.norm(v)
        q[i] = -v if v[0] < 0 else v
    return q.reshape(m.shape[:-2] + (4,))


def wrap_deg(a):
    """Angle difference folded into [-180, 180)."""
    return (np.asarray(a) + 180.0) % 360.0 - 180.0


# ---- cases ----

@dataclass
class Case:
    name: str
    modules: int
    d1_mm: float
    d2_mm: float
    joint_order: str = "yx"
    tool_xyz_mm: tuple = (0.0, 0.0, 0.0)
    tool_rpy_deg: tuple = (0.0, 0.0, 0.0)
    module_overrides: list = field(default_factory=list)  # [{"d1_mm": ..}, {"d2_mm": ..}, ...] for modules 1, 2, ...
    joint_limit_deg: float | None = None
    frames: int = 30
    twist_max_deg: float = 0.0
    large_frames: int = 0          # frames with joint angles up to +-120 deg instead of +-60
    quaternions: bool = False
    quaternion_scale: float = 0.0  # quaternions scaled by 1 +- up to this (still "unit" within 0.1)
    base: str = "tilted"           # "tilted": random yaw +-180, roll/pitch +-30; "wrap": yaw through 180; "yaw": yaw only
    comment: str = ""

    def lengths(self):
        d1 = np.full(self.modules, float(self.d1_mm))
        d2 = np.full(self.modules, float(self.d2_mm))
        for j, o in enumerate(self.module_overrides):
            d1[j] = o.get("d1_mm", d1[j])
            d2[j] = o.get("d2_mm", d2[j])
        return d1, d2


CASES = [
    Case("n1", 1, 10.0, 15.0, tool_xyz_mm=(0.0, 0.0, 5.0), frames=50, large_frames=3, joint_limit_deg=135.0,
         quaternions=True, comment="a single module"),
    Case("n4_yx", 4, 25.0, 25.0, tool_xyz_mm=(0.0, 0.0, 40.0), frames=50, large_frames=3, joint_limit_deg=135.0,
         quaternions=True, comment="the paper's n = 4 prototype"),
    Case("n4_twist", 4, 25.0, 25.0, tool_xyz_mm=(0.0, 0.0, 40.0), frames=50, twist_max_deg=20.0,
         quaternions=True, quaternion_scale=0.03, comment="known twists up to +-20 deg; quaternions not of unit norm"),
    Case("n10_xy", 10, 20.0, 25.0, joint_order="xy", tool_xyz_mm=(5.0, -3.0, 40.0), tool_rpy_deg=(10.0, -20.0, 30.0),
         module_overrides=[{"d1_mm": 30.0, "d2_mm": 35.0}, {"d1_mm": 12.5}, {"d2_mm": 40.0}, {"d1_mm": 0.0, "d2_mm": 18.0},
                           {"d1_mm": 22.0, "d2_mm": 22.0}, {"d2_mm": 27.5}],
         frames=40, twist_max_deg=5.0, large_frames=2, joint_limit_deg=135.0, quaternions=True,
         comment="joint order xy, per-module lengths, rotated tool, twists up to +-5 deg"),
    Case("n20_yx", 20, 18.0, 22.0, tool_xyz_mm=(0.0, 0.0, 30.0),
         module_overrides=[{"d1_mm": 30.0}, {"d2_mm": 10.0}, {"d1_mm": 5.0, "d2_mm": 45.0}],
         frames=30, twist_max_deg=2.0, comment="20 modules"),
    Case("n50_yx", 50, 15.0, 15.0, tool_xyz_mm=(0.0, 0.0, 20.0), frames=20, comment="50 modules"),
    Case("yaw_wrap", 6, 25.0, 25.0, tool_xyz_mm=(0.0, 10.0, 30.0), tool_rpy_deg=(0.0, 0.0, 90.0), frames=41,
         base="wrap", quaternions=True, comment="base yaw sweeping 160..200 deg: sensor yaws wrap through +-180"),
    Case("gimbal", 6, 20.0, 30.0, tool_xyz_mm=(0.0, 0.0, 15.0), base="yaw", quaternions=True,
         comment="platforms at pitch +-90 deg in P0 and in the world (gimbal lock, roll = 0) and near it"),
]


def gimbal_joints(rng, n):
    """Joint angles whose platforms reach pitch +-90 exactly, and frames near it."""
    frames = [np.zeros((n, 2))]
    for k in range(n):  # joint k at ty = +-90: P(k+1).. pitch +-90 exactly (x turns keep the pitch)
        for sign in (1.0, -1.0):
            j = np.zeros((n, 2))
            j[k, 1] = 90.0 * sign
            j[k:, 0] = rng.uniform(-45, 45, n - k)
            frames.append(j)
    for sign in (1.0, -1.0):  # the simplest: one joint at 90, everything else straight
        j = np.zeros((n, 2))
        j[n // 2, 1] = 90.0 * sign
        frames.append(j)
    j = np.zeros((n, 2))  # 30 + 60: pitch 90 reached by two joints
    j[0, 1], j[1, 1] = 30.0, 60.0
    frames.append(j)
    for delta in (1.0, 0.1, 0.01):  # near, not at, 90
        for sign in (1.0, -1.0):
            j = np.zeros((n, 2))
            k = int(rng.integers(0, n))
            j[k, 1] = sign * (90.0 - delta)
            j[k:, 0] = rng.uniform(-45, 45, n - k)
            frames.append(j)
    return np.array(frames)


def make_case(case: Case) -> dict:
    rng = np.random.default_rng([SEED, zlib.crc32(case.name.encode())])
    n = case.modules
    if case.name == "gimbal":
        joint = gimbal_joints(rng, n)
    else:
        joint = rng.uniform(-60.0, 60.0, (case.frames, n, 2))
        joint[0] = 0.0  # frame 0: the straight robot
        if case.large_frames:
            for f in rng.choice(np.arange(1, case.frames), case.large_frames, replace=False):
                joint[f] = rng.uniform(-120.0, 120.0, (n, 2))
    t = joint.shape[0]
    twist = np.zeros((t, n))
    if case.twist_max_deg:
        twist = rng.uniform(-case.twist_max_deg, case.twist_max_deg, (t, n))
        twist[0] = 0.0
        twist[1] = case.twist_max_deg * np.where(np.arange(n) % 2 == 0, 1.0, -1.0)  # the extremes, exactly

    if case.base == "tilted":
        base_rpy = np.stack([rng.uniform(-30, 30, t), rng.uniform(-30, 30, t), rng.uniform(-180, 180, t)], -1)
    elif case.base == "wrap":
        yaw = wrap_deg(160.0 + 40.0 * np.arange(t) / (t - 1))  # exactly 180 in the middle
        base_rpy = np.stack([rng.uniform(-10, 10, t), rng.uniform(-10, 10, t), yaw], -1)
        joint *= 0.5  # keep every sensor's yaw near the base's
    else:  # yaw only: the world pitch of the platforms equals their pitch in P0
        base_rpy = np.stack([np.zeros(t), np.zeros(t), rng.uniform(-180, 180, t)], -1)

    world = np.empty((t, n + 1, 3, 3))
    world[:, 0] = ref.matrix_from_euler_deg(base_rpy)
    rel = relative_rotation(joint, twist, case.joint_order)
    for j in range(n):
        world[:, j + 1] = world[:, j] @ rel[:, j]
    euler = ref.euler_deg_from_matrix(world)

    d1, d2 = case.lengths()
    expected = ref.forward(joint, d1, d2, case.joint_order, case.tool_xyz_mm, case.tool_rpy_deg)
    out = {"t_s": np.arange(t) / RATE_HZ, "joint": joint, "twist": twist, "euler": euler, "expected": expected}
    if case.quaternions:
        q = quaternion_from_matrix(world)
        q *= rng.choice([-1.0, 1.0], (t, n + 1, 1))
        if case.quaternion_scale:
            q *= rng.uniform(1 - case.quaternion_scale, 1 + case.quaternion_scale, (t, n + 1, 1))
        out["quat"] = q
    self_check(case, out)
    return out


def self_check(case: Case, data: dict) -> None:
    """The reference pipeline on the written inputs must give the expected outputs."""
    d1, d2 = case.lengths()
    args = (d1, d2, case.joint_order, case.tool_xyz_mm, case.tool_rpy_deg)
    runs = {"euler": ref.shape_from_euler(data["euler"], *args)}
    if "quat" in data:
        runs["quat"] = ref.shape_from_matrix(ref.matrix_from_quaternion(data["quat"]), *args)
    exp = data["expected"]
    for what, got in runs.items():
        errors = {
            "joint": np.abs(got["joint_deg"] - data["joint"]).max(),
            "twist": np.abs(got["twist_deg"] - data["twist"]).max(),
            "xyz": np.abs(got["xyz_mm"] - exp["xyz_mm"]).max(),
            "rpy": np.abs(wrap_deg(got["rpy_deg"] - exp["rpy_deg"])).max(),
        }
        bad = {k: v for k, v in errors.items() if not v <= SELF_CHECK_TOL}
        if bad:
            raise SystemExit(f"{case.name}: reference pipeline ({what}) disagrees with the truth: {bad}")


# ---- writing ----

def write_csv(path: Path, header: list[str], rows) -> None:
    lines = [",".join(header)]
    lines += [",".join(c if isinstance(c, str) else fmt(c) for c in row) for row in rows]
    path.write_text("\n".join(lines) + "\n")


def toml_value(v) -> str:
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, (tuple, list)):
        return "[" + ", ".join(fmt(x) for x in v) + "]"
    if isinstance(v, int):
        return str(v)
    return fmt(v)


def robot_toml(case: Case) -> str:
    lines = [f"# {case.comment}", "# Written by testdata/generate.py: do not edit, regenerate.",
             f"name = {toml_value(case.name)}",
             f"modules = {case.modules}",
             f"d1_mm = {toml_value(case.d1_mm)}   # lower platform to joint centre",
             f"d2_mm = {toml_value(case.d2_mm)}   # joint centre to upper platform",
             f"joint_order = {toml_value(case.joint_order)}"]
    if case.joint_limit_deg is not None:
        lines.append(f"joint_limit_deg = {toml_value(case.joint_limit_deg)}")
    if any(case.tool_xyz_mm) or any(case.tool_rpy_deg):
        lines += ["", "[tool]", f"xyz_mm = {toml_value(case.tool_xyz_mm)}"]
        if any(case.tool_rpy_deg):
            lines.append(f"rpy_deg = {toml_value(case.tool_rpy_deg)}  # ZYX, like the sensors")
    for j, o in enumerate(case.module_overrides, 1):
        lines += ["", f"[[module]]  # module {j}"] + [f"{k} = {toml_value(v)}" for k, v in o.items()]
    return "\n".join(lines) + "\n"


def write_case(case: Case, data: dict, folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    n = case.modules
    t_s = data["t_s"]
    (folder / "robot.toml").write_text(robot_toml(case))

    header = ["t_s"] + [f"s{i}_{a}_deg" for i in range(n + 1) for a in ("roll", "pitch", "yaw")]
    write_csv(folder / "angles.csv", header, ([t_s[f]] + list(data["euler"][f].ravel()) for f in range(len(t_s))))

    if "quat" in data:
        header = ["t_s"] + [f"s{i}_q{c}" for i in range(n + 1) for c in "wxyz"]
        write_csv(folder / "quat.csv", header, ([t_s[f]] + list(data["quat"][f].ravel()) for f in range(len(t_s))))
    else:
        (folder / "quat.csv").unlink(missing_ok=True)

    exp = data["expected"]
    bodies = [f"p{j}" for j in range(1, n + 1)] + ["g"]
    header = ["t_s"] + [f"j{j}_{a}_deg" for j in range(1, n + 1) for a in "xy"]
    header += [f"{b}_{c}" for b in bodies for c in ("x_mm", "y_mm", "z_mm", "roll_deg", "pitch_deg", "yaw_deg")]
    rows = []
    for f in range(len(t_s)):
        poses = np.concatenate([exp["xyz_mm"][f], exp["rpy_deg"][f]], axis=1)  # (n+1, 6)
        rows.append([t_s[f]] + list(data["joint"][f].ravel()) + list(poses.ravel()))
    write_csv(folder / "shape.csv", header, rows)

    header = ["t_s"] + [f"j{j}_twist_deg" for j in range(1, n + 1)]
    write_csv(folder / "twist.csv", header, ([t_s[f]] + list(data["twist"][f]) for f in range(len(t_s))))


# ---- single-function vectors ----

def math_vectors(rng) -> list[list]:
    """Rows: kind, order, status, in0..in8, out0..out8 (README.md)."""
    rows = []

    def row(kind, inputs, outputs, order="", status="ok"):
        cells = [kind, order, status] + list(inputs) + [""] * (9 - len(inputs)) + list(outputs) + [""] * (9 - len(outputs))
        rows.append(cells)

    # Euler -> matrix: random, multiples of 90, beyond +-180, negative zero, big angles.
    eulers = [[0.0, 0.0, 0.0], [-0.0, -0.0, -0.0], [90.0, 0.0, 0.0], [0.0, 90.0, 0.0], [0.0, 0.0, 90.0],
              [180.0, -90.0, -180.0], [270.0, 360.0, -450.0], [720.0, -630.0, 540.0], [45.0, 45.0, 45.0],
              [30.0, -60.0, 135.0], [-179.99999, 89.99999, 179.99999], [1e-10, -1e-10, 1e-12],
              [359.5, -700.25, 719.75]]
    eulers += list(rng.uniform([-180, -90, -180], [180, 90, 180], (20, 3)))
    eulers += list(rng.uniform(-720, 720, (6, 3)))
    for e in eulers:
        row("euler_to_matrix", e, ref.matrix_from_euler_deg(np.array(e, dtype=float)).ravel())

    # Matrix -> Euler: random rotations, exact gimbal-locked ones, near gimbal lock, yaw at 180.
    mats = [ref.matrix_from_euler_deg(e) for e in rng.uniform([-180, -90, -180], [180, 90, 180], (20, 3))]
    mats += [np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]),   # Ry(90)
             np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]),   # Ry(-90)
             np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]]),  # Ry(-90) turned about z
             np.array([[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]]),  # Rz(180)
             np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])]  # Rx(180)
    for roll, yaw, sign in [(25.0, -40.0, 1.0), (-70.0, 150.0, -1.0), (0.0, 180.0, 1.0), (120.0, 10.0, -1.0)]:
        mats.append(ref.matrix_from_euler_deg(np.array([roll, 90.0 * sign, yaw])))  # cos(pitch) ~ 6e-17: locked
    for roll, yaw, pitch in [(25.0, -40.0, 89.9), (-70.0, 150.0, -89.99), (10.0, 20.0, 89.0)]:
        mats.append(ref.matrix_from_euler_deg(np.array([roll, pitch, yaw])))  # near, well conditioned in double
    for m in mats:
        row("matrix_to_euler", m.ravel(), ref.euler_deg_from_matrix(m))

    # Quaternion -> matrix: unit, negated (same matrix), near-unit (normalised), rejected.
    qs = list(rng.normal(size=(10, 4)))
    qs = [q / np.linalg.norm(q) for q in qs]
    qs += [-qs[0], -qs[1], np.array([1.0, 0.0, 0.0, 0.0]), np.array([0.0, 0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0, 0.0])]
    for q in qs:
        row("quaternion_to_matrix", q, ref.matrix_from_quaternion(q).ravel())
    for scale in (1.05, 0.95, 1.09, 0.91, 1.0 + 1e-7):  # within 1 +- 0.1: normalised first
        q = qs[2] * scale
        row("quaternion_to_matrix", q, ref.matrix_from_quaternion(q).ravel())
    for q in ([0.0, 0.0, 0.0, 0.0], list(qs[3] * 1.2), list(qs[3] * 0.85), list(qs[4] * 1.11), list(qs[4] * 0.89)):
        row("quaternion_to_matrix", q, [], status="not_unit")
    for q in ([float("nan"), 0.0, 0.0, 1.0], [1.0, float("inf"), 0.0, 0.0]):
        row("quaternion_to_matrix", q, [], status="not_finite")

    # Matrix -> quaternion (w >= 0): every branch of Shepperd's method, 180 deg turns (w = 0).
    quats = [np.array([1.0, 0.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0, 0.0]),
             np.array([0.0, 0.0, 0.0, 1.0]), np.array([0.1, 0.9, 0.3, -0.2]), np.array([0.1, -0.3, 0.9, 0.2]),
             np.array([0.05, 0.2, -0.1, -0.95])]
    quats += list(rng.normal(size=(10, 4)))
    for q in quats:
        q = q / np.linalg.norm(q)
        q = -q if q[0] < 0 else q
        row("matrix_to_quaternion", ref.matrix_from_quaternion(q).ravel(), q)

    # Joint matrices and the nearest-U-joint extraction, both orders.
    for order in ("yx", "xy"):
        angles = [[0.0, 0.0], [30.0, 0.0], [0.0, -45.0], [90.0, 0.0], [0.0, 90.0], [-90.0, 60.0], [120.0, -150.0]]
        angles += list(rng.uniform(-60, 60, (6, 2)))
        for a in angles:
            row("joint_to_matrix", a, ref.joint_matrix(np.array(a, dtype=float), order).ravel(), order=order)
        cases = [([0.0, 0.0], 0.0), ([0.0, 0.0], 10.0), ([0.0, 0.0], -89.0), ([25.0, -35.0], 15.0),
                 ([-60.0, 50.0], -20.0), ([100.0, -130.0], 45.0), ([10.0, 170.0], -70.0), ([0.0, 90.0], 0.0),
                 ([90.0, 0.0], 5.0)]
        cases += [(list(rng.uniform(-60, 60, 2)), float(rng.uniform(-30, 30))) for _ in range(8)]
        for a, tw in cases:
            m = relative_rotation(np.array(a, dtype=float), np.array(tw), order)
            got, got_tw = ref.joint_from_matrix(m, order)
            assert np.abs(wrap_deg(got - a)).max() < 1e-9 and abs(got_tw - tw) < 1e-9, (order, a, tw)
            row("joint_from_matrix", m.ravel(), [a[0], a[1], tw], order=order)
        for q in rng.normal(size=(4, 4)):  # arbitrary rotations: the reference's own extraction
            m = ref.matrix_from_quaternion(q)
            got, got_tw = ref.joint_from_matrix(m, order)
            row("joint_from_matrix", m.ravel(), [got[0], got[1], got_tw], order=order)
    return rows


def main() -> None:
    cases_dir = HERE / "cases"
    index = []
    for case in CASES:
        data = make_case(case)
        write_case(case, data, cases_dir / case.name)
        index.append([case.name, str(case.modules), str(len(data["t_s"])), case.joint_order,
                      "1" if case.quaternions else "0", fmt(case.twist_max_deg)])
    write_csv(HERE / "cases.csv", ["name", "modules", "frames", "joint_order", "quaternions", "twist_max_deg"], index)
    header = ["kind", "order", "status"] + [f"in{i}" for i in range(9)] + [f"out{i}" for i in range(9)]
    write_csv(HERE / "math_vectors.csv", header, math_vectors(np.random.default_rng([SEED, 1])))


if __name__ == "__main__":
    main()
