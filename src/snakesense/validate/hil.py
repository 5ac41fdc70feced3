"""``snakesense validate hil``: the paper's hardware-in-the-loop check (Section 4.1), and accuracy.

The paper runs its shape-sensing algorithm (on a Discovery board) and a virtual robot (Simscape
on dSPACE) on the same sensor data and compares joint angles, platform positions and
orientations (Figs. 8-11, MAE). Here:

- the **algorithm** is snakesense's C core (an estimator, ``--estimator``: ``direct`` by default,
  or ``chain``, on ANGLES.csv), on the host or, with ``--target qemu``, in the HIL firmware on an
  emulated Cortex-M4F in single precision (snakesense.validate.target_qemu), or, with ``--shape``,
  a SHAPE.csv computed elsewhere (e.g. on the robot's microcontroller);
- the **virtual model** is ``snakesense.sim.virtual.VirtualRobot``: Pinocchio on the robot's
  URDF, with its own reading of the sensors (a numerical nearest-U-joint projection), its own
  forward kinematics and Euler angles; none of snakesense's kinematics code. It reads each joint
  from its two sensors as ``direct`` does, so with ``--estimator chain`` the HIL comparison
  measures how far the chain's fit moves from that reading (its correction of the sensors'
  errors), and only ``--truth`` measures accuracy;
- with ``--truth`` (a SHAPE.csv of the true motion, e.g. from ``snakesense simulate``) the
  algorithm's estimate is also compared with ground truth.

Rows of the files are matched by ``t_s`` (rounded to the microsecond, SHAPE.csv's
resolution); only frames present in every file given are compared. The report (report.json,
PNG figures, report.html; schema in docs/validation.md) is written into a temporary directory
beside ``--report DIR`` and renamed into place when complete; with ``--target`` it holds the
target's output as DIR/shape.csv too.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from .._version import __version__
from ..estimators import make_estimator
from ..io.csv import ShapeWriter, read_angles, shape_columns
from ..model import Robot
from ..model.rotations import (euler_deg_from_matrix, matrix_from_euler_deg, matrix_from_quaternion,
                               rotation_angle_deg, wrap_deg)
from . import report, target_qemu

SCHEMA = "snakesense-validate-hil/2"
DEFAULT_TOLERANCE_MM = 1e-6   # --check: algorithm vs virtual model, positions (double precision)
DEFAULT_TOLERANCE_DEG = 1e-6  # --check: joint angles and orientations (the paper: < 1e-6 deg)
TARGETS = ("host", "qemu")    # --target: where the algorithm runs
FLOAT32_EPSILON = 2.0 ** -23  # the spacing of float32 numbers at 1 (numpy.finfo(numpy.float32).eps)
TARGET_TOLERANCE_FACTOR = 4.0  # target_tolerances: the rounding of every angle, summed along the chain, times this
_PRECISIONS = {"float": "float32", "double": "float64"}  # the firmware's precision -> the report's name
CHUNK_FRAMES = 2000           # frames per call of the virtual model (progress bar steps)
_TIME_TICKS_PER_S = 1_000_000  # t_s matching resolution: 1 us


_ALGORITHMS = {
    "direct": "snakesense C core, estimator direct: each joint from its two sensors (robot.shape) on the input angles",
    "chain": "snakesense C core, estimator chain: all joints fitted to all sensors at once, frames in order; the "
             "virtual model reads each joint from its two sensors, so the HIL difference is the chain's correction "
             "of the sensors' errors, not an implementation error (accuracy: --truth)",
}


class ValidationError(ValueError):
    """Inputs that cannot be validated; the message names the file (and line, column)."""


@dataclass
class Series:
    """Joint angles and body poses over T frames (bodies P1..Pn then G, in P0)."""

    label: str
    joint_deg: np.ndarray     # (T, n, 2) theta_x, theta_y
    xyz_mm: np.ndarray        # (T, n+1, 3)
    rpy_deg: np.ndarray       # (T, n+1, 3) roll, pitch, yaw (ZYX, docs/conventions.md)
    p0_from_body: np.ndarray  # (T, n+1, 3, 3)

    def take(self, index: np.ndarray) -> "Series":
        return Series(self.label, self.joint_deg[index], self.xyz_mm[index], self.rpy_deg[index],
                      self.p0_from_body[index])


# ---- reading ----

def read_angles_all(path: str | Path, robot: Robot, steps: Steps | None = None, *, interpolate: bool = False,
                    latency_ms: float = 0.0) -> tuple[np.ndarray, np.ndarray, str]:
    """All rows of an ANGLES.csv: t_s (T,), angles (T, n+1, 3|4), kind ("euler" | "quaternion").
    ``interpolate``: every sensor's orientation at the rows' times from the si_age_ms columns
    (estimators.files.aligned_chunks, docs/timing.md), as Euler angles."""
    from ..estimators.files import aligned_chunks  # here: its writers' modules are not needed otherwise

    times, blocks = [], []
    steps = steps if steps is not None else Steps()
    with read_angles(path, robot, ages=interpolate) as reader:
        chunks = aligned_chunks(reader, robot, latency_ms) if interpolate else reader
        steps.start("reading", reader.rows_total_estimate)
        for chunk in chunks:
            times.append(chunk.t_s)
            blocks.append(euler_deg_from_matrix(matrix_from_quaternion(chunk.wxyz)) if interpolate else chunk.angles)
            steps.update(len(chunk))
        kind = "euler" if interpolate else reader.kind
    if not times:
        raise ValidationError(f"{path}: no data rows (only a header)")
    return np.concatenate(times), np.concatenate(blocks), kind


def _first_bad_cell(path: str, header: list[str], rows: list[tuple[int, str]], usecols: list[int]) -> ValidationError:
    for number, line in rows:
        parts = line.split(",")
        for c in sorted(usecols):
            cell = parts[c].strip()
            try:
                value = float(cell)
                ok = math.isfinite(value) and cell.isascii() and "_" not in cell
                problem = "is not a finite number"
            except ValueError:
                ok, problem = False, "is empty; a number is expected" if not cell else "is not a number"
            if not ok:
                return ValidationError(f"{path}:{number}: column '{header[c]}' (column {c + 1}): {cell!r} {problem}")
    return ValidationError(f"{path}: unreadable rows")


def read_shape_csv(path: str | Path, robot: Robot, label: str, role: str) -> tuple[np.ndarray, Series]:
    """A SHAPE.csv (docs/formats.md) for ``robot``: t_s (T,) and its Series. ``role`` names the file in errors."""
    path = str(path)
    try:
        with open(path, encoding="utf-8-sig", errors="replace", newline="") as f:
            lines = f.read().splitlines()
    except FileNotFoundError:
        raise ValidationError(f"{path}: {role} file not found") from None
    except IsADirectoryError:
        raise ValidationError(f"{path}: {role} file is a directory, not a CSV file") from None
    except OSError as e:
        raise ValidationError(f"{path}: cannot read the {role} file: {e.strerror or e}") from None
    if not lines or not lines[0].strip():
        raise ValidationError(f"{path}: empty {role} file; expected a SHAPE.csv header 't_s,j1_x_deg,j1_y_deg,...'")
    header = [name.strip().strip('"').strip() for name in lines[0].split(",")]
    index: dict[str, int] = {}
    for c, name in enumerate(header):
        if name and name in index:
            raise ValidationError(f"{path}:1: column '{name}' appears twice (columns {index[name] + 1} and {c + 1})")
        index.setdefault(name, c)
    joints = {int(m.group(1)) for m in (re.fullmatch(r"j(\d+)_[xy]_deg", name) for name in header) if m}
    if joints and max(joints) != robot.modules:
        raise ValidationError(f"{path}:1: the {role} file has columns for {max(joints)} joints (j1..j{max(joints)}) "
                              f"but robot '{robot.name}' has {robot.modules} modules")
    needed = shape_columns(robot, twist=False)  # the twist columns (and a recording's status) are not compared
    missing = [name for name in needed if name not in index]
    if missing:
        raise ValidationError(f"{path}:1: missing column '{missing[0]}' (a SHAPE.csv for robot '{robot.name}' has "
                              f"these {len(needed)} columns and the twist, docs/formats.md)")
    usecols = [index[name] for name in needed]
    rows = [(k + 2, line) for k, line in enumerate(lines[1:]) if line.strip()]
    if not rows:
        raise ValidationError(f"{path}: no data rows in the {role} file (only a header)")
    commas = len(header) - 1
    for number, line in rows:
        if line.count(",") != commas:
            raise ValidationError(f"{path}:{number}: the row has {line.count(',') + 1} cells, the header {commas + 1}")
    try:
        table = np.loadtxt([line for _, line in rows], delimiter=",", usecols=usecols, dtype=np.float64,
                           comments=None, quotechar=None, ndmin=2)
    except ValueError:
        raise _first_bad_cell(path, header, rows, usecols) from None
    if not np.isfinite(table).all():
        raise _first_bad_cell(path, header, rows, usecols)
    n, frames = robot.modules, len(table)
    joint_deg = np.ascontiguousarray(table[:, 1 : 1 + 2 * n]).reshape(frames, n, 2)
    poses = table[:, 1 + 2 * n :].reshape(frames, n + 1, 6)
    xyz, rpy = np.ascontiguousarray(poses[:, :, :3]), np.ascontiguousarray(poses[:, :, 3:])
    return table[:, 0].copy(), Series(label, joint_deg, xyz, rpy, matrix_from_euler_deg(rpy))


def _time_keys(t_s: np.ndarray, path: str) -> np.ndarray:
    keys = np.round(np.asarray(t_s) * _TIME_TICKS_PER_S).astype(np.int64)
    unique, first, counts = np.unique(keys, return_index=True, return_counts=True)
    if (counts > 1).any():
        k = int(np.argmax(counts > 1))
        raise ValidationError(f"{path}: t_s {unique[k] / _TIME_TICKS_PER_S:g} appears {counts[k]} times; rows are "
                              f"matched by t_s, so every t_s must be unique")
    return keys


def match_frames(named_times: Sequence[tuple[str, np.ndarray]]) -> list[np.ndarray]:
    """Row indices into each file of the frames whose t_s (to 1 us) is in every file, in time order."""
    keys = [_time_keys(t, name) for name, t in named_times]
    common = np.unique(keys[0])
    for k in keys[1:]:
        common = np.intersect1d(common, k)
    if len(common) == 0:
        ranges = "; ".join(f"{name}: t_s {t.min():g} .. {t.max():g}" for name, t in named_times)
        raise ValidationError(f"no frame has the same t_s in every file ({ranges}); rows are matched by t_s")
    rows = []
    for k in keys:
        order = np.argsort(k)
        rows.append(order[np.searchsorted(k, common, sorter=order)])
    return rows


# ---- the two computations ----

def run_algorithm(robot: Robot, angles: np.ndarray, kind: str, threads: int = 0, estimator: str = "direct",
                  options: dict[str, Any] | None = None) -> Series:
    """snakesense's C core on the sensor inputs: the estimator (ESTIMATORS, with ``options``) over the
    frames in order."""
    est = make_estimator(estimator, robot, **(options or {}))
    shape, _ = est.estimate_batch(np.ascontiguousarray(angles), kind, threads=threads)
    return Series("snakesense", shape.joint_deg.copy(), shape.xyz_mm.copy(), shape.rpy_deg.copy(),
                  shape.p0_from_body.copy())


def run_target(robot: Robot, t_s: np.ndarray, euler_deg: np.ndarray, image: str | Path | None = None,
               steps: Steps | None = None) -> tuple[Series, Any, dict]:
    """The algorithm (the core's direct pipeline) on the HIL firmware in QEMU (snakesense.validate.target_qemu):
    its Series, the raw QemuShapes and the report's ``algorithm`` section. Any failure of the target is a
    ValidationError that says what to do (install QEMU, `make embedded`, ...)."""
    steps = steps if steps is not None else Steps()
    path = Path(image) if image is not None else target_qemu.default_image("float")
    steps.start("target", len(euler_deg))
    try:
        mcu = target_qemu.run_on_qemu(robot, euler_deg, image=path,
                                      progress=lambda stage, done, total: steps.update(done - steps.n))
    except target_qemu.QemuHilError as e:
        raise ValidationError(f"--target qemu: {e}") from e
    bad = np.flatnonzero(mcu.status != 0)
    if len(bad):
        status = int(mcu.status[bad[0]])
        raise ValidationError(f"--target qemu: the firmware did not compute the frame at t_s {t_s[bad[0]]:g} "
                              f"({target_qemu.STATUS.get(status, f'status {status}')}; {len(bad)} frames in all)")
    precision = _PRECISIONS[mcu.precision]
    series = Series(f"snakesense on the target ({precision})", mcu.joint_deg, mcu.xyz_mm, mcu.rpy_deg,
                    mcu.p0_from_body)  # its own matrices: float Euler angles near gimbal lock would lose digits
    about = {"source": "target", "target": mcu.target, "precision": precision, "estimator": "direct",
             "image": str(path), "build": mcu.build, "frames": int(len(euler_deg)), "wall_s": round(mcu.wall_s, 3),
             "description": f"snakesense C core, estimator direct (ss_shape_from_euler), in the HIL firmware "
                            f"({mcu.build}) on {mcu.target} under QEMU, in {precision}; frames sent over its "
                            f"USART, the shapes sent back (docs/embedded.md); written as shape.csv"}
    return series, mcu, about


def target_tolerances(robot: Robot, precision: str) -> tuple[float, float, str]:
    """The default --check tolerances (mm, deg) for the algorithm computed in ``precision`` ("float64",
    "float32"), and why (docs/validation.md, "A float32 target").

    float64: DEFAULT_TOLERANCE_MM, DEFAULT_TOLERANCE_DEG. float32: every angle (up to 180 deg) is
    rounded to about FLOAT32_EPSILON * 180 deg, the errors of the n joints add up along the chain, and
    a turn of a joint moves what is above it by the angle times the lever arm, at most the chain's
    length L (the d1 + d2 of every module and the tool offset): TARGET_TOLERANCE_FACTOR * n * eps *
    180 deg and the same angle in radians times L mm.
    """
    if precision != "float32":
        return DEFAULT_TOLERANCE_MM, DEFAULT_TOLERANCE_DEG, "default for double precision"
    n = robot.modules
    length_mm = float(sum(robot.d1_mm) + sum(robot.d2_mm) + math.hypot(*robot.tool.xyz_mm))
    angle_rad = TARGET_TOLERANCE_FACTOR * n * FLOAT32_EPSILON * math.pi
    return (angle_rad * length_mm, math.degrees(angle_rad),
            f"default for float32: {TARGET_TOLERANCE_FACTOR:g} * n * eps * 180 deg and that angle in radians "
            f"times the chain's length {length_mm:g} mm (n = {n}, eps = 2^-23)")


def write_shape_csv(path: Path, robot: Robot, t_s: np.ndarray, series: Series, twist_deg: np.ndarray) -> None:
    """A SHAPE.csv (docs/formats.md) of ``series`` and its twists at ``t_s``."""
    shape = robot.empty_shape(len(t_s))
    shape.joint_deg[:] = series.joint_deg
    shape.twist_deg[:] = twist_deg
    shape.xyz_mm[:] = series.xyz_mm
    shape.rpy_deg[:] = series.rpy_deg
    shape.p0_from_body[:] = series.p0_from_body
    with open(path, "wb") as f:
        ShapeWriter(f, robot).write(t_s, shape)


def run_virtual(robot: Robot, angles: np.ndarray, kind: str, steps: Steps | None = None) -> tuple[Series, dict]:
    """The virtual model (Pinocchio on the URDF) on the same sensor inputs; also a description of it.

    Everything on this side is the virtual model's own: Euler angles or quaternions to matrices,
    undoing the sensor mounting, the numerical nearest-U-joint projection, Pinocchio's forward
    kinematics and the Euler angles of the result (snakesense.sim.virtual).
    """
    try:
        import pinocchio

        from ..sim.virtual import VirtualRobot
    except ImportError as e:
        raise ValidationError(f"the virtual model cannot be loaded ({e}); it needs Pinocchio: pip install pin") from None
    virtual = VirtualRobot(robot)
    compute = virtual.shape_from_euler if kind == "euler" else virtual.shape_from_quaternion
    frames, n = len(angles), robot.modules
    joint_deg = np.empty((frames, n, 2))
    xyz = np.empty((frames, n + 1, 3))
    rpy = np.empty((frames, n + 1, 3))
    mats = np.empty((frames, n + 1, 3, 3))
    steps = steps if steps is not None else Steps()
    steps.start("virtual model", frames)
    for start in range(0, frames, CHUNK_FRAMES):
        stop = min(frames, start + CHUNK_FRAMES)
        try:
            out = compute(angles[start:stop])
        except RuntimeError as e:  # the numerical projection did not converge: not a rotation a U-joint explains
            raise ValidationError(f"the virtual model cannot read frames {start + 1}..{stop} of the compared "
                                  f"frames: {e}") from None
        joint_deg[start:stop] = out["joint_deg"]
        xyz[start:stop] = out["xyz_mm"]
        rpy[start:stop] = out["rpy_deg"]
        mats[start:stop] = out["p0_from_body"]
        steps.update(stop - start)
    about = {"kind": "pinocchio", "pinocchio_version": pinocchio.__version__,
             "description": "snakesense.sim.virtual.VirtualRobot: a Pinocchio model built from robot.to_urdf(); "
                            "joint angles by a numerical projection of each relative rotation onto the U-joint "
                            "(Gauss-Newton on the geodesic distance), poses by Pinocchio's forward kinematics; "
                            "no code of snakesense's C core or snakesense.estimators.reference"}
    return Series("virtual model", joint_deg, xyz, rpy, mats), about


# ---- statistics ----

def angle_range_deg(a: np.ndarray) -> float:
    """The length of the shortest arc of the circle that holds every angle of ``a`` (degrees, 0..360).

    An angle that swings from 170 to -170 deg has a range of 20 deg, and one that turns round
    and round (a yaw through gimbal lock) at most 360 deg, never the sum of its turns.
    """
    s = np.sort(np.asarray(a, dtype=np.float64) % 360.0)
    if len(s) < 2:
        return 0.0
    gaps = np.diff(s)
    largest = max(float(gaps.max()), 360.0 - float(s[-1] - s[0]))  # the gap across 0 deg too
    return max(0.0, 360.0 - largest)


def _stats(error: np.ndarray, ref: np.ndarray | None, t_s: np.ndarray, angle: bool = False) -> dict:
    """mean (signed), mae, rmse, max |error|, t_max_s, and range of the reference signal (for angles
    the shortest arc holding every value, ``angle_range_deg``)."""
    abs_error = np.abs(error)
    k = int(np.argmax(abs_error))
    out = {"mean": float(np.mean(error)), "mae": float(np.mean(abs_error)),
           "rmse": float(np.sqrt(np.mean(error ** 2))), "max": float(abs_error[k]), "t_max_s": float(t_s[k])}
    if ref is not None:
        out["range"] = angle_range_deg(ref) if angle else float(np.ptp(ref))
    return out


def compare(subject: Series, ref: Series, t_s: np.ndarray, modules: int) -> dict:
    """Per joint and per body error statistics of ``subject`` against ``ref`` (docs/validation.md)."""
    joints = []
    for j in range(modules):
        row: dict[str, Any] = {"joint": j + 1}
        for a, axis in enumerate("xy"):
            e = wrap_deg(subject.joint_deg[:, j, a] - ref.joint_deg[:, j, a])
            row[f"theta_{axis}_deg"] = _stats(e, ref.joint_deg[:, j, a], t_s, angle=True)
        joints.append(row)
    bodies = []
    rot = rotation_angle_deg(subject.p0_from_body, ref.p0_from_body)
    names = [f"p{j}" for j in range(1, modules + 1)] + ["g"]
    for b, name in enumerate(names):
        row = {"body": name}
        d = subject.xyz_mm[:, b] - ref.xyz_mm[:, b]
        for a, axis in enumerate("xyz"):
            row[f"{axis}_mm"] = _stats(d[:, a], ref.xyz_mm[:, b, a], t_s)
        row["distance_mm"] = _stats(np.sqrt(np.sum(d ** 2, axis=1)), None, t_s)
        for a, axis in enumerate(("roll", "pitch", "yaw")):
            e = wrap_deg(subject.rpy_deg[:, b, a] - ref.rpy_deg[:, b, a])
            row[f"{axis}_deg"] = _stats(e, ref.rpy_deg[:, b, a], t_s, angle=True)
        row["rotation_deg"] = _stats(rot[:, b], None, t_s)
        bodies.append(row)

    def worst(rows: list[dict], key: str, fields: Sequence[str]) -> dict:
        best = max(((r[f]["max"], r[key], f) for r in rows for f in fields), key=lambda x: x[0])
        return {"value": best[0], key: best[1], "quantity": best[2]}

    euler = worst(bodies, "body", ("roll_deg", "pitch_deg", "yaw_deg"))
    b = names.index(euler["body"])
    k = int(np.flatnonzero(t_s == bodies[b][euler["quantity"]]["t_max_s"])[0])
    euler["reference_pitch_deg"] = float(ref.rpy_deg[k, b, 1])  # near +-90: gimbal lock, roll and yaw ill-defined
    summary = {
        "max_joint_error_deg": worst(joints, "joint", ("theta_x_deg", "theta_y_deg")),
        "max_position_error_mm": worst(bodies, "body", ("x_mm", "y_mm", "z_mm")),
        "max_distance_mm": worst(bodies, "body", ("distance_mm",)),
        "max_rotation_error_deg": worst(bodies, "body", ("rotation_deg",)),
        "max_euler_error_deg": euler,
    }
    return {"subject": subject.label, "reference": ref.label, "joints": joints, "bodies": bodies, "summary": summary}


def euler_within(subject: Series, ref: Series, tolerance_deg: float) -> bool:
    """Whether the Euler angles agree within ``tolerance_deg`` as far as they are defined: pitch within it,
    roll and yaw within tolerance_deg / |cos(reference pitch)|. Near pitch +-90 deg (gimbal lock) roll
    and yaw carry the rounding of their matrix entries divided by cos(pitch), in any precision; the
    orientation itself is checked by the rotation angle."""
    e = np.abs(wrap_deg(subject.rpy_deg - ref.rpy_deg))
    cos_pitch = np.abs(np.cos(np.radians(ref.rpy_deg[..., 1])))
    return bool((e[..., 1] <= tolerance_deg).all() and (e[..., 0] * cos_pitch <= tolerance_deg).all()
                and (e[..., 2] * cos_pitch <= tolerance_deg).all())


def agreement(comparison: dict, tolerance_mm: float, tolerance_deg: float, euler_ok: bool | None = None) -> dict:
    """Whether every error of a comparison is within the tolerances. ``euler_ok``: the Euler angles' verdict
    (``euler_within``); None: their largest error against ``tolerance_deg``."""
    s = comparison["summary"]
    deg = max(s["max_joint_error_deg"]["value"], s["max_rotation_error_deg"]["value"])
    if euler_ok is None:
        euler_ok = s["max_euler_error_deg"]["value"] <= tolerance_deg
    mm = max(s["max_position_error_mm"]["value"], s["max_distance_mm"]["value"])
    return {"tolerance_mm": tolerance_mm, "tolerance_deg": tolerance_deg,
            "within_tolerance": bool(mm <= tolerance_mm and deg <= tolerance_deg and euler_ok)}


# ---- the report directory ----

def _report_files() -> set[str]:
    return {"report.json", "report.html", "shape.csv"} | {f"{key}_{kind}.png" for key in ("hil", "accuracy")
                                                          for kind in report.FIGURE_KINDS}


def _prepare_target(target: Path, inputs: Sequence[str | None], files: set[str] | None = None) -> None:
    """Refuse a --report DIR that is a file, or holds anything but a previous report (``files``:
    its file names, default the HIL report's), or an input."""
    if target.exists() and not target.is_dir():
        raise ValidationError(f"{target}: exists and is not a directory; --report needs a directory")
    inside = target.resolve()
    for path in inputs:
        if path is not None and inside in Path(path).resolve().parents:
            raise ValidationError(f"{path}: is inside --report {target}, which is replaced as a whole")
    if target.is_dir():
        allowed = _report_files() if files is None else files
        foreign = sorted(p.name for p in target.iterdir() if p.name not in allowed)
        if foreign:
            raise ValidationError(f"{target}: holds '{foreign[0]}', which is not part of a report; the report "
                                  f"directory is replaced as a whole, so give a new or empty directory or a "
                                  f"previous report")


def _commit(temp: Path, target: Path) -> None:
    """Rename the finished temporary report into place (replacing a previous report)."""
    old = None
    if target.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old.", dir=target.parent))
        os.rmdir(old)
        os.replace(target, old)
    os.replace(temp, target)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


# ---- the command ----

def validate_hil(robot_path: str, input_path: str, report_dir: str, truth_path: str | None = None,
                 shape_path: str | None = None, threads: int = 0, tolerance_mm: float | None = None,
                 tolerance_deg: float | None = None,
                 progress: Callable[[str, int, int | None], None] | None = None,
                 command: Sequence[str] | None = None, calibration_path: str | None = None,
                 estimator: str = "direct", options: dict[str, Any] | None = None, target: str = "host",
                 image: str | None = None, interpolate: bool = False, latency_ms: float = 0.0) -> dict:
    """Run the HIL validation and write the report into ``report_dir``; returns the report's dict.

    interpolate, latency_ms: both sides read every sensor's orientation interpolated to the rows'
    times (read_angles_all; not with ``shape_path``, computed elsewhere from the samples as they were).

    calibration_path: a calibration file whose mountings both sides use (robot.with_calibration).
    estimator, options: the algorithm's estimator and its keyword arguments (not with ``shape_path``).
    target: where the algorithm runs, "host" (the extension) or "qemu" (the HIL firmware in QEMU,
    the direct estimator; ``image``: its ELF, default the float firmware of `make embedded`).
    tolerance_mm, tolerance_deg: for ``agreement``; None: the default for the precision that
    computed the shape (``target_tolerances``).
    progress(stage, done, total) follows the stages "reading" (rows), "target" (frames, with
    --target qemu), "virtual model" (frames) and "figures".
    """
    if target not in TARGETS:
        raise ValidationError(f"--target must be one of {', '.join(TARGETS)}, got {target!r}")
    report_path = Path(report_dir)
    _prepare_target(report_path, (robot_path, input_path, truth_path, shape_path, calibration_path, image))
    robot = Robot.from_toml(robot_path)
    if calibration_path is not None:
        robot = robot.with_calibration(calibration_path)
    if shape_path is not None and (estimator != "direct" or any(v is not None for v in (options or {}).values())):
        raise ValidationError("--estimator and its options choose how snakesense computes the shape; with --shape "
                              "it comes from the file")
    if image is not None and target == "host":
        raise ValidationError("--image is the firmware of --target qemu")
    if interpolate and shape_path is not None:
        raise ValidationError("--interpolate changes the input of the shape computed here; with --shape it was "
                              "computed elsewhere: one or the other")
    if target == "qemu":
        if shape_path is not None:
            raise ValidationError("--target qemu computes the shape on the target; --shape gives one computed "
                                  "elsewhere: one or the other")
        if estimator != "direct":
            raise ValidationError(f"--target qemu runs the direct estimator (the HIL firmware calls "
                                  f"ss_shape_from_euler), not {estimator!r}")
        try:  # before reading any data
            target_qemu.check_available(image if image is not None else target_qemu.default_image("float"))
        except target_qemu.QemuHilError as e:
            raise ValidationError(f"--target qemu: {e}") from e
    make_estimator(estimator, robot, **(options or {}))  # a bad name or option before any work
    return _validate(robot, robot_path, input_path, report_path, truth_path, shape_path, threads, tolerance_mm,
                     tolerance_deg, command, Steps(progress), estimator, options or {}, target, image, interpolate,
                     latency_ms)


class Steps:
    """Counts the work of a stage and tells ``progress(stage, done, total)`` (None: nobody)."""

    def __init__(self, progress: Callable[[str, int, int | None], None] | None = None):
        self.progress = progress
        self.stage = ""
        self.n = 0
        self.total: int | None = None

    def start(self, stage: str, total: int | None = None) -> None:
        self.stage, self.n, self.total = stage, 0, total
        if self.progress is not None:
            self.progress(stage, 0, total)

    def update(self, k: int = 1) -> None:
        self.n += k
        if self.total is not None and self.n > self.total:  # an estimate that was low
            self.total = self.n
        if self.progress is not None:
            self.progress(self.stage, self.n, self.total)


def _validate(robot: Robot, robot_path: str, input_path: str, report_path: Path, truth_path: str | None,
              shape_path: str | None, threads: int, tolerance_mm: float | None, tolerance_deg: float | None,
              command: Sequence[str] | None, steps: Steps, estimator: str = "direct",
              options: dict[str, Any] | None = None, target: str = "host", image: str | None = None,
              interpolate: bool = False, latency_ms: float = 0.0) -> dict:
    t_in, angles, kind = read_angles_all(input_path, robot, steps, interpolate=interpolate, latency_ms=latency_ms)
    if target != "host" and kind != "euler":
        raise ValidationError(f"{input_path}: --target {target} takes the WT901's Euler angles (columns "
                              f"si_roll_deg, si_pitch_deg, si_yaw_deg), the firmware's input; this file has "
                              f"quaternions")
    files = [(input_path, t_in)]
    shape_t = truth_t = None
    if shape_path is not None:
        shape_t, shape_series = read_shape_csv(shape_path, robot, "algorithm (SHAPE.csv)", "--shape")
        files.append((shape_path, shape_t))
    if truth_path is not None:
        truth_t, truth_series = read_shape_csv(truth_path, robot, "truth", "--truth")
        files.append((truth_path, truth_t))
    rows = match_frames(files)
    t_s, angles = t_in[rows[0]], angles[rows[0]]
    mcu = None
    if shape_path is not None:
        subject = shape_series.take(rows[1])
        algorithm = {"source": "shape_csv", "target": None, "precision": None, "estimator": None,
                     "description": f"SHAPE.csv {shape_path} computed elsewhere"}
    elif target == "qemu":
        subject, mcu, algorithm = run_target(robot, t_s, angles, image, steps)
    else:
        subject = run_algorithm(robot, angles, kind, threads, estimator, options)
        algorithm = {"source": "snakesense_core", "target": "host", "precision": "float64", "estimator": estimator,
                     "description": _ALGORITHMS.get(estimator, f"snakesense C core, estimator {estimator}")}
    virtual, virtual_about = run_virtual(robot, angles, kind, steps)

    hil = compare(subject, virtual, t_s, robot.modules)
    default_mm, default_deg, basis = target_tolerances(robot, algorithm["precision"] or "float64")
    given = [what for what, value in (("positions", tolerance_mm), ("angles", tolerance_deg)) if value is not None]
    if given:
        basis = "given" if len(given) == 2 else f"given for {given[0]}, otherwise the {basis}"
    tolerance_mm = default_mm if tolerance_mm is None else tolerance_mm
    tolerance_deg = default_deg if tolerance_deg is None else tolerance_deg
    hil["agreement"] = agreement(hil, tolerance_mm, tolerance_deg, euler_within(subject, virtual, tolerance_deg))
    hil["agreement"]["tolerance_basis"] = basis
    series = {"hil": (subject, virtual)}
    accuracy = None
    if truth_path is not None:
        truth = truth_series.take(rows[-1])
        accuracy = compare(subject, truth, t_s, robot.modules)
        series["accuracy"] = (subject, truth)
    counts = {"input": int(len(t_in)), "compared": int(len(t_s))}
    if shape_t is not None:
        counts["shape"] = int(len(shape_t))
    if truth_t is not None:
        counts["truth"] = int(len(truth_t))
    result = {
        "schema": SCHEMA,
        "snakesense_version": __version__,
        "command": list(command) if command is not None else None,
        "robot": {"file": str(robot_path), "name": robot.name, "modules": robot.modules,
                  "d1_mm": list(robot.d1_mm), "d2_mm": list(robot.d2_mm), "joint_order": robot.joint_order,
                  "tool": {"xyz_mm": list(robot.tool.xyz_mm), "rpy_deg": list(robot.tool.rpy_deg)}},
        "inputs": {"angles": str(input_path), "angles_kind": kind, "shape": shape_path, "truth": truth_path,
                   "interpolated": {"latency_ms": latency_ms} if interpolate else None},
        "frames": {"rows": counts, "t_first_s": float(t_s[0]), "t_last_s": float(t_s[-1])},
        "algorithm": algorithm,
        "virtual_model": virtual_about,
        "hil": hil,
        "accuracy": accuracy,
        "figures": {},
    }

    steps.start("figures", len(series) * len(report.FIGURE_KINDS))
    report_path.parent.mkdir(parents=True, exist_ok=True)
    temp = Path(tempfile.mkdtemp(prefix=f".{report_path.name}.", suffix=".tmp", dir=report_path.parent))
    try:
        if mcu is not None:
            write_shape_csv(temp / "shape.csv", robot, t_s, subject, mcu.twist_deg)
            result["algorithm"]["shape_csv"] = "shape.csv"
        result["figures"] = report.write_figures(temp, t_s, series, {k: result[k] for k in series},
                                                  step=steps.update)
        with open(temp / "report.json", "w", encoding="utf-8") as f:
            json.dump(result, f, indent=1, allow_nan=False)
            f.write("\n")
        (temp / "report.html").write_text(report.html(result, temp), encoding="utf-8")
        os.chmod(temp, 0o777 & ~_umask())
        _commit(temp, report_path)
    except BaseException:
        shutil.rmtree(temp, ignore_errors=True)
        raise
    return result


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def summary_lines(result: dict) -> list[str]:
    """A few lines for the terminal: the largest errors of each comparison.

    The orientation error is the angle of the rotation between the two orientations
    (convention-free); Euler-angle differences can be far larger near gimbal lock and are in
    the report only.
    """
    lines = []
    algorithm = result.get("algorithm") or {}
    on = f" on {algorithm['target']}, {algorithm['precision']}" if algorithm.get("source") == "target" else ""
    for key, title in (("hil", f"algorithm{on} vs virtual model"), ("accuracy", f"estimate{on} vs truth")):
        c = result.get(key)
        if not c:
            continue
        s = c["summary"]
        j, p, o = s["max_joint_error_deg"], s["max_position_error_mm"], s["max_rotation_error_deg"]
        text = (f"{title}: max joint error {j['value']:.3g} deg (joint {j['joint']} {j['quantity'][:7]}), "
                f"max position error {p['value']:.3g} mm ({p['body'].upper()} {p['quantity'][0]}), "
                f"max orientation error {o['value']:.3g} deg ({o['body'].upper()}, rotation angle)")
        if "agreement" in c:
            a = c["agreement"]
            text += (f"; within {a['tolerance_mm']:.3g} mm / {a['tolerance_deg']:.3g} deg" if a["within_tolerance"]
                     else f"; NOT within {a['tolerance_mm']:.3g} mm / {a['tolerance_deg']:.3g} deg")
            if a.get("tolerance_basis", "").startswith("default for float32"):
                text += " (the float32 default)"
        lines.append(text)
    return lines
