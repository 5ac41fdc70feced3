"""The commissioning check: does a recording of motion fit the robot file? It looks for the
mistakes of a first run, each with its evidence and the exact fix (docs/calibration.md):

    frozen      a sensor that does not move with its platform (its angles repeat, or it stays
                still while the platform below it turns)
    convention  Euler angles of another convention (another rotation order, the inverse
                rotation, radians): read that way, the joints fit far better
    swap        two sensors' data in each other's place (CAN ids, nodes or ports exchanged)
    joint_order the joints fit the other joint order ("yx" vs "xy") far better
    mounting    a sensor turned by a multiple of 90 deg about any axis (one of the 23 turns of a cube)

How: every relative rotation of a joint must be a U-joint rotation within the joint's range.
A configuration (how the data is read, which column is which platform, the joint order, the
mountings) is scored by score = twist RMS (deg) + 100 * (fraction of frames with a joint angle
beyond joint_limit_deg + LIMIT_MARGIN_DEG), the twist averaged over SMOOTH_S first (a
sensor's noise averages out; the twist of a wrong configuration follows the motion and
stays). Numbers that are all within +-pi and barely move, but move like a robot when read
as radians, are reported as radians first. Every single change of the kinds above is tried;
the best one is a finding when it at least halves the score and lowers it by IMPROVEMENT_DEG;
then the search goes on from there. The REFINED best candidates (and the current configuration)
are scored after a linearised free-motion fit of small mounting errors: the twist that small
errors explain is taken away, and only what no small error explains counts (an uncalibrated
robot's twist does not hide a swap). On clean data no single change can halve the noise-level
score, so nothing is reported.

    result = check(robot, read_recording("first-run.csv", robot))
    result.findings   # [Finding(kind, platforms, message, evidence, fix), ...]
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from ..model import Robot
from ..model.rotations import euler_deg_from_matrix, matrix_from_euler_deg
from . import so3
from .motion import Problem, fixed_directions
from .recording import Recording
from .residuals import robot_mountings

LIMIT_MARGIN_DEG = 5.0      # a joint angle beyond its limit by more than this is impossible
IMPROVEMENT_DEG = 1.0       # a change is a finding when it lowers the score by this, and halves it
NOTE_TWIST_DEG = 1.0        # a smoothed twist RMS above this (after the fixes) is noted: calibrate
REPEAT_FRACTION = 0.5       # frozen: the reading is the same as the frame before in more than this share
STILL_DEG = 1.0             # frozen: turned by at most this (deg from its mean) ...
MOVED_DEG = 10.0            # ... while the platform below turned by more than this
SMALL_MOTION_DEG = 10.0     # below this RMS bend (median over joints) the search is inconclusive: noted
SMOOTH_S = 0.25             # the twist is averaged over this long before its RMS: noise averages out,
                            # a wrong configuration's twist (which follows the motion) does not
REFINED = 8                # the best candidates by the plain score are scored again after a fit of small
                            # mounting errors (a linearised free-motion calibration), which a plain twist
                            # shows as well: only what no small mounting error explains is a mistake
MAX_FRAMES = 6000           # the search uses at most this many frames (every k-th of a longer input)


@dataclass
class Finding:
    """One mistake found: its kind, the platforms concerned, what was seen, and the fix."""

    kind: str
    platforms: tuple[int, ...]
    message: str
    evidence: dict[str, Any]
    fix: str

    def as_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "platforms": list(self.platforms), "message": self.message,
                "evidence": self.evidence, "fix": self.fix}


@dataclass
class CheckResult:
    """What the check found (``findings``), what it could not tell (``notes``), and the fit of the
    data before and after the fixes (twist RMS deg, share of frames out of range)."""

    findings: list[Finding] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    frames: int = 0
    before: dict[str, float] = field(default_factory=dict)
    after: dict[str, float] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return not self.findings

    def as_dict(self) -> dict[str, Any]:
        return {"ok": self.ok, "findings": [f.as_dict() for f in self.findings], "notes": self.notes,
                "frames": self.frames, "before": self.before, "after": self.after}


# ---- how the sensors' numbers may have been meant ----

def _axis_rotation(axis: int, angle_rad: np.ndarray) -> np.ndarray:
    v = np.zeros(np.shape(angle_rad) + (3,))
    v[..., axis] = angle_rad
    return so3.exp3(v)


def _euler_matrix(rpy_deg: np.ndarray, order: str, scale: float = 1.0) -> np.ndarray:
    """R = R_order[0](.) R_order[1](.) R_order[2](.) of roll (x), pitch (y), yaw (z); "zyx" is the WT901's."""
    angles = np.radians(rpy_deg * scale)
    m = None
    for name in order:
        r = _axis_rotation("xyz".index(name), angles[..., "xyz".index(name)])
        m = r if m is None else m @ r
    return m


# name -> (what it is, how to make the matrices from the WT901-labelled numbers)
CONVENTIONS: dict[str, tuple[str, Callable[[np.ndarray], np.ndarray]]] = {
    **{order: (f"R = R{order[0]} R{order[1]} R{order[2]} (rotation order {order.upper()} instead of the WT901's ZYX)",
               lambda e, o=order: _euler_matrix(e, o)) for order in ("xyz", "xzy", "yxz", "yzx", "zxy")},
    "inverse": ("the inverse rotation, sensor_from_world (R = (Rz Ry Rx)^T) instead of world_from_sensor",
                lambda e: np.swapaxes(matrix_from_euler_deg(e), -1, -2)),
    "radians": ("radians instead of degrees", lambda e: matrix_from_euler_deg(np.degrees(e))),
}


def cube_rotations() -> np.ndarray:
    """(24, 3, 3) the rotations that map the axes onto the axes (multiples of 90 deg), identity first."""
    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1, -1), repeat=3):
            m = np.zeros((3, 3))
            for row, (col, sign) in enumerate(zip(perm, signs)):
                m[row, col] = sign
            if np.linalg.det(m) > 0:
                out.append(m)
    out.sort(key=lambda m: -np.trace(m))
    return np.array(out)


def describe_turn(c: np.ndarray) -> str:
    """'90 deg about z', '180 deg about x+y', '120 deg about x-y+z' for a cube rotation."""
    v = so3.log3(c)
    angle = float(np.degrees(np.linalg.norm(v)))
    axis = v / np.linalg.norm(v)
    axis = axis / np.abs(axis[np.abs(axis) > 1e-6]).min()
    text = ""
    for name, a in zip("xyz", np.round(axis).astype(int)):
        if a:
            text += ("-" if a < 0 else "+" if text else "") + name
    return f"{round(angle):d} deg about {text}"


# ---- scoring ----

@dataclass
class _Config:
    matrices: np.ndarray        # (T, b, 3, 3) how the numbers are read, by data column
    convention: str
    columns: tuple[int, ...]    # platform p takes data column columns[p]
    order: str
    mountings: np.ndarray       # (b, 3, 3) platform_from_sensor per platform


def _smoothed(x: np.ndarray, frames: int) -> np.ndarray:
    """Moving average over ``frames`` rows (only whole windows)."""
    if frames <= 1 or len(x) <= frames:
        return x
    c = np.cumsum(np.concatenate([np.zeros((1,) + x.shape[1:]), x]), axis=0)
    return (c[frames:] - c[:-frames]) / frames


def _measure(cfg: _Config, limit_deg: float, joints_used: np.ndarray, smooth_frames: int) -> dict[str, float]:
    s = cfg.matrices[:, list(cfg.columns)]
    joint_deg, twist_deg = so3.joints(s, cfg.mountings, cfg.order)
    joint_deg, twist_deg = joint_deg[:, joints_used], twist_deg[:, joints_used]
    beyond = np.any(np.abs(joint_deg) > limit_deg + LIMIT_MARGIN_DEG, axis=(1, 2))
    twist = float(so3.rms(twist_deg, axis=None))
    smooth = float(so3.rms(_smoothed(twist_deg, smooth_frames), axis=None))
    out_of_range = float(np.mean(beyond))
    return {"twist_rms_deg": twist, "smoothed_twist_rms_deg": smooth, "out_of_range": out_of_range,
            "score": smooth + 100.0 * out_of_range}


def _refine(cfg: _Config, metrics: dict[str, float], joints_used: np.ndarray, smooth_frames: int) -> dict[str, float]:
    """``metrics`` with the twist left after one Gauss-Newton step of a free-motion calibration
    from the configuration's mountings (``refined_twist_rms_deg``, smoothed) and its score."""
    s = np.ascontiguousarray(cfg.matrices[:, list(cfg.columns)])
    b = s.shape[1]
    free = np.ones((b, 3), dtype=bool)
    for p, axis, _ in fixed_directions(cfg.order, b - 1, False):
        free[p, axis] = False
    problem = Problem(cfg.order, s, cfg.mountings, free)
    phi = np.zeros((b, 3))
    r = problem.residuals(phi)
    jac = problem.jacobian(phi)
    rows = np.zeros((len(s), b - 1), dtype=bool)
    rows[:, joints_used] = True
    rows = rows.ravel()
    j = jac[rows]
    h = j.T @ j
    step = np.linalg.solve(h + 1e-12 * np.trace(h) * np.eye(len(h)), j.T @ r[rows])
    left = np.degrees(r - jac @ step).reshape(len(s), b - 1)[:, joints_used]
    refined = float(so3.rms(_smoothed(left, smooth_frames), axis=None))
    return {**metrics, "refined_twist_rms_deg": refined, "score": refined + 100.0 * metrics["out_of_range"]}


def _rounded(values: np.ndarray) -> list[float]:
    return [0.0 if abs(v) < 5e-7 else round(float(v), 6) for v in values]


def _sensor_tables(robot: Robot, changes: dict[int, dict[str, Any]]) -> str:
    """The robot file's [[sensors]] tables, every platform's (a file with [[sensors]] needs them all),
    with ``changes`` {platform: {key: value}} made."""
    intro = ("in the robot file, these [[sensors]] tables (every platform needs one once any is given; "
             f"the changed: {', '.join(f'platform {p}' for p in sorted(changes))}):")
    return "\n".join([intro] + [_sensor_table(robot, p, **changes.get(p, {})) for p in range(robot.sensor_count)])


def _sensor_table(robot: Robot, p: int, **changes: Any) -> str:
    s = robot.sensors[p]
    fields = {"node": s.node, "port": s.port, "can_id": s.can_id, "rpy_deg": list(s.rpy_deg)}
    fields.update(changes)
    lines = ["[[sensors]]", f"platform = {p}"]
    for key, value in fields.items():
        if value is None:
            continue
        if key == "port":
            lines.append(f'port = "{value}"')
        elif key == "can_id":
            lines.append(f"can_id = 0x{value:03X}")
        elif key == "rpy_deg":
            lines.append("rpy_deg = [" + ", ".join(f"{v:g}" for v in value) + "]")
        else:
            lines.append(f"{key} = {value}")
    return "\n".join(lines)


# ---- the check ----

def _frozen(robot: Robot, rec: Recording) -> list[Finding]:
    findings = []
    data = rec.euler_deg if rec.euler_deg is not None else rec.world_from_sensor.reshape(len(rec), rec.sensor_count, 9)
    repeats = np.mean(np.all(data[1:] == data[:-1], axis=-1), axis=0) if len(rec) > 1 else np.zeros(rec.sensor_count)
    mean = so3.chordal_mean(rec.world_from_sensor, axis=0)
    turned = np.max(so3.angle_deg(np.swapaxes(mean, -1, -2)[None] @ rec.world_from_sensor), axis=0)
    for p in range(rec.sensor_count):
        label = _label(robot, p)
        if repeats[p] > REPEAT_FRACTION:
            findings.append(Finding(
                "frozen", (p,), f"sensor P{p} ({label}) does not move with its platform: its angles repeat exactly "
                f"in {100 * repeats[p]:.0f} % of the frames (a live WT901's noise changes them every sample)",
                {"repeat_fraction": round(float(repeats[p]), 4), "turned_deg": round(float(turned[p]), 3)},
                f"no robot file change: sensor P{p} ({label}) sends the same values; check the sensor, its node "
                "and its cable (snakesense sensors shows its rate), then check again"))
        elif p > 0 and turned[p] < STILL_DEG and turned[p - 1] > MOVED_DEG:
            findings.append(Finding(
                "frozen", (p,), f"sensor P{p} ({label}) does not move with its platform: it turned by at most "
                f"{turned[p]:.2f} deg while P{p - 1} below it turned by {turned[p - 1]:.1f} deg",
                {"turned_deg": round(float(turned[p]), 3), "below_turned_deg": round(float(turned[p - 1]), 3)},
                f"no robot file change: sensor P{p} ({label}) is not fixed to platform P{p} or is not reporting "
                "its motion; fix it to the platform, then check again"))
    return findings


def _label(robot: Robot, p: int) -> str:
    s = robot.sensors[p]
    if s.port is not None:
        return f"port {s.port}"
    if s.can_id is not None:
        return f"can_id 0x{s.can_id:03X}"
    return f"node {s.node}"


def check(robot: Robot, rec: Recording, *, progress: Callable[[str, int, int | None], None] | None = None) -> CheckResult:
    """Look for the mistakes of the module docstring in ``rec`` (motion of the robot)."""
    if rec.sensor_count != robot.sensor_count:
        raise ValueError(f"{rec.source}: {rec.sensor_count} sensors, robot '{robot.name}' has {robot.sensor_count}")
    if len(rec) < 10:
        raise ValueError(f"{rec.source}: {len(rec)} frames; the check needs a stretch of motion (seconds of it)")
    report = progress if progress is not None else (lambda stage, done, total: None)
    step = max(1, -(-len(rec) // MAX_FRAMES))
    keep = np.arange(0, len(rec), step)
    dt = float(np.median(np.diff(rec.t_s[keep])))
    smooth_frames = max(1, int(round(SMOOTH_S / dt))) if dt > 0 else 1
    result = CheckResult(frames=len(rec))
    b, n = robot.sensor_count, robot.modules
    result.findings += _frozen(robot, rec)
    frozen = {f.platforms[0] for f in result.findings}
    joints_used = np.array([j for j in range(n) if j not in frozen and j + 1 not in frozen], dtype=int)
    limit = robot.joint_limit_deg
    euler = None if rec.euler_deg is None else rec.euler_deg[keep]
    cfg = _Config(rec.world_from_sensor[keep], "zyx", tuple(range(b)), robot.joint_order, robot_mountings(robot))
    current = _refine(cfg, _measure(cfg, limit, joints_used, smooth_frames), joints_used, smooth_frames)
    result.before = dict(current)
    if not len(joints_used):
        result.notes.append("every joint has a frozen sensor next to it: nothing else could be checked")
        result.after = dict(current)
        return result
    if euler is not None and np.abs(euler).max() <= np.pi + 0.01:
        as_radians = _Config(CONVENTIONS["radians"][1](euler), "radians", cfg.columns, cfg.order, cfg.mountings)
        moved, moved_radians = _bend_deg(cfg, joints_used), _bend_deg(as_radians, joints_used)
        if moved < 1.0 and moved_radians > 10.0 * max(moved, 0.1):
            metrics = _refine(as_radians, _measure(as_radians, limit, joints_used, smooth_frames), joints_used,
                              smooth_frames)
            finding = _finding(robot, "convention", "radians", as_radians, cfg, current, metrics, None)
            finding.evidence.update(bend_rms_deg=round(moved, 4), bend_rms_as_radians_deg=round(moved_radians, 3))
            finding.message = (f"the sensor angles look like radians, not degrees: every value is within +-pi and "
                               f"the joints would have moved by only {moved:.2f} deg RMS; read as radians they move "
                               f"by {moved_radians:.1f} deg RMS, and the twist RMS is "
                               f"{metrics['twist_rms_deg']:.2f} deg")
            result.findings.append(finding)
            cfg, current = as_radians, metrics
    turns = cube_rotations()[1:]
    rounds = 0
    while rounds < 2 * b:
        rounds += 1
        candidates: list[tuple[str, Any, _Config]] = []
        if euler is not None and cfg.convention == "zyx":
            for name, (_, make) in CONVENTIONS.items():
                if name == "radians":
                    continue
                candidates.append(("convention", name, _Config(make(euler), name, cfg.columns, cfg.order,
                                                                cfg.mountings)))
        for p, q in itertools.combinations(range(b), 2):
            if p in frozen or q in frozen:
                continue
            cols = list(cfg.columns)
            cols[p], cols[q] = cols[q], cols[p]
            candidates.append(("swap", (p, q), _Config(cfg.matrices, cfg.convention, tuple(cols), cfg.order,
                                                       cfg.mountings)))
        other = "xy" if cfg.order == "yx" else "yx"
        candidates.append(("joint_order", other, _Config(cfg.matrices, cfg.convention, cfg.columns, other,
                                                         cfg.mountings)))
        for p in range(b):
            if p in frozen:
                continue
            for k, c in enumerate(turns):
                m = cfg.mountings.copy()
                m[p] = c @ m[p]
                candidates.append(("mounting", (p, k), _Config(cfg.matrices, cfg.convention, cfg.columns, cfg.order, m)))
        scored = []
        for i, (kind, what, c) in enumerate(candidates):
            scored.append((_measure(c, limit, joints_used, smooth_frames), kind, what, c))
            if i % 32 == 0:
                report("candidates", i, len(candidates))
        scored.sort(key=lambda s: s[0]["score"])
        refined = [(_refine(c, m, joints_used, smooth_frames), kind, what, c) for m, kind, what, c in scored[:REFINED]]
        metrics, kind, what, new = min(refined, key=lambda s: s[0]["score"])
        if not (metrics["score"] <= 0.5 * current["score"] and current["score"] - metrics["score"] >= IMPROVEMENT_DEG):
            break
        result.findings.append(_finding(robot, kind, what, new, cfg, current, metrics, turns))
        cfg, current = new, metrics
    result.after = dict(current)
    bend = _bend_deg(cfg, joints_used)
    if bend < SMALL_MOTION_DEG:
        result.notes.append(f"the joints moved by only {bend:.1f} deg RMS (median): a wrong joint order, swapped "
                            "neighbours or a sensor turned about the backbone may not show; bend every joint "
                            f"about both axes by more than {SMALL_MOTION_DEG:g} deg and check again")
    if current["smoothed_twist_rms_deg"] > NOTE_TWIST_DEG:
        result.notes.append(f"the twist averaged over {SMOOTH_S:g} s is {current['smoothed_twist_rms_deg']:.1f} deg RMS"
                            f"{' after these fixes' if result.findings else ''}: small mounting errors or magnetic "
                            "disturbance remain: calibrate (snakesense calibrate) and keep iron and motors away from "
                            "the sensors")
    return result


def _bend_deg(cfg: _Config, joints_used: np.ndarray) -> float:
    """The median over joints and axes of each joint angle's RMS about its mean, degrees."""
    joint_deg, _ = so3.joints(cfg.matrices[:, list(cfg.columns)], cfg.mountings, cfg.order)
    return float(np.median(so3.rms(joint_deg - joint_deg.mean(axis=0))[joints_used]))


def _finding(robot: Robot, kind: str, what: Any, new: _Config, old: _Config, before: dict, after: dict,
             turns: np.ndarray) -> Finding:
    evidence = {"twist_rms_before_deg": round(before["twist_rms_deg"], 3),
                "twist_rms_after_deg": round(after["twist_rms_deg"], 3),
                "out_of_range_before": round(before["out_of_range"], 4),
                "out_of_range_after": round(after["out_of_range"], 4)}
    evidence.update(unexplained_twist_before_deg=round(before["refined_twist_rms_deg"], 3),
                    unexplained_twist_after_deg=round(after["refined_twist_rms_deg"], 3))
    seen = (f"the twist RMS falls from {before['twist_rms_deg']:.2f} to {after['twist_rms_deg']:.2f} deg (what no small "
            f"mounting error explains, averaged over {SMOOTH_S:g} s: {before['refined_twist_rms_deg']:.2f} to "
            f"{after['refined_twist_rms_deg']:.2f} deg) and the frames "
            f"with a joint beyond its +-{robot.joint_limit_deg:g} deg range from {100 * before['out_of_range']:.0f} % "
            f"to {100 * after['out_of_range']:.0f} %")
    if kind == "convention":
        text = CONVENTIONS[what][0]
        evidence["convention"] = what
        return Finding(kind, tuple(range(robot.sensor_count)),
                       f"the sensor angles look like {text}: read that way, {seen}", evidence,
                       "no robot file change: snakesense reads WT901 angles, R = Rz(yaw) Ry(pitch) Rx(roll) in degrees "
                       f"(docs/conventions.md); convert the angles from {text.split(' (')[0]} before they reach "
                       "snakesense, or have the node send the WT901's own angle packet")
    if kind == "swap":
        p, q = what
        evidence["platforms"] = [p, q]
        sp, sq = robot.sensors[p], robot.sensors[q]
        ids_p = {"node": sq.node, "port": sq.port, "can_id": sq.can_id}
        ids_q = {"node": sp.node, "port": sp.port, "can_id": sp.can_id}
        fix = (f"exchange the two sensors' cables, or their ids {_sensor_tables(robot, {p: ids_p, q: ids_q})}")
        return Finding(kind, (p, q), f"the sensors of P{p} ({_label(robot, p)}) and P{q} ({_label(robot, q)}) are in "
                       f"each other's place: with their data exchanged, {seen}", evidence, fix)
    if kind == "joint_order":
        evidence["joint_order"] = what
        order = {"yx": "Ry(theta_y) Rx(theta_x)", "xy": "Rx(theta_x) Ry(theta_y)"}[what]
        return Finding(kind, (), f"the joints fit joint_order = \"{what}\" ({order}), not \"{old.order}\": with it, "
                       f"{seen}", evidence, f'joint_order = "{what}"')
    p, k = what
    turn = turns[k]
    rpy = _rounded(euler_deg_from_matrix(new.mountings[p]))
    evidence.update(platform=p, turn=describe_turn(turn), rpy_deg=rpy)
    return Finding(kind, (p,), f"sensor P{p} ({_label(robot, p)}) is mounted turned {describe_turn(turn)} of its "
                   f"platform from what the robot file says: with that mounting, {seen}", evidence,
                   _sensor_tables(robot, {p: {"rpy_deg": rpy}}))


__all__ = ["CONVENTIONS", "CheckResult", "Finding", "check", "cube_rotations", "describe_turn"]
