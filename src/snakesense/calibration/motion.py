"""Calibration from free motion: every sensor's mounting from a recording of ordinary motion,
by requiring each joint's relative rotation to be a U-joint rotation (no twist).

    cal, report = free_motion(robot, rec.window(3, None), reference=rec.window(1, 2))

The unknowns are the n+1 mountings platform_from_sensor_i = Exp(phi_i) . M_i (M_i the robot
file's, phi_i a rotation vector in Pi's axes). For mountings phi, the relative rotation of
joint j at frame t is R_j(t) = M_(j-1) S_(j-1)(t)^T S_j(t) M_j^T (S: the sensors' orientations),
and its twist tau_j(t) (docs/conventions.md) is its geodesic distance from the U-joint's
reachable set. The estimate minimises sum_t,j (tau_j(t) / sigma_j)^2 over all sensors at once
(Gauss-Newton with Levenberg-Marquardt damping; sigma_j: each joint's twist noise, estimated
from a first fit). With ``reference`` (a still stretch in the reference pose, all platforms
parallel to P0) each joint also has R_j = I there, weighted by the noise the stillness check
measured (each sensor's tilt and heading spreads, the heading about the world's vertical).

What the constraint cannot see (docs/calibration.md, "What free motion cannot see"):
- exactly: the base sensor turned about joint 1's lower axis (y for "yx") only moves that
  joint's zero, Ry(e) Ry(ty) Rx(tx) = Ry(ty + e) Rx(tx), and the last sensor turned about
  joint n's upper axis (x for "yx") only moves joint n's zero. A reference stretch fixes both
  (every joint reads 0 there); without one they stay as the robot file says (an assumption,
  stated with its cost in mm);
- nearly: all sensors turned together about the backbone (z): a chain of U-joints turned about
  its axis is a chain of U-joints again up to second order, and the reference pose does not see
  it at all. P0's heading is therefore the base sensor's, as in the reference-pose method: the
  base sensor's turn about P0's z stays as the robot file says (stated, with its cost).

Every other direction must be determined to ``max_uncertainty_deg`` (predicted 1-sigma from
the fit's covariance), else ExcitationError says which sensor, about which axis, and which
joint axes the motion barely moved.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from ..model import Robot
from ..model.calibration import Calibration
from . import so3
from .recording import Recording
from .reference import HEADING_SPREAD_MAX_DEG, TILT_SPREAD_MAX_DEG, check_still, spreads
from .residuals import joint_residuals, joint_stats, make_calibration, robot_mountings, stale_check

MAX_UNCERTAINTY_DEG = 0.3   # every estimated direction to this predicted 1-sigma, else ExcitationError
MAX_FRAMES = 20000          # longer motions are subsampled evenly to this many frames
BARELY_MOVED_DEG = 5.0      # a joint axis whose RMS angle is below this is named in ExcitationError
NOISE_FLOOR_DEG = 0.002     # smallest noise assumed (about the WT901's int16 angle step, 0.0055 deg / sqrt(12))


class ExcitationError(ValueError):
    """The motion did not determine every mounting direction; the message says which and why."""


@dataclass
class MotionReport:
    """What the free-motion fit found besides the mountings.

    twist_rms_before_deg / after: (n,) per joint over the motion (robot file / calibrated)
    uncertainty_deg: (n+1, 3) predicted 1-sigma per sensor about its platform's x, y, z (0: fixed)
    fixed: the (platform, axis) directions not estimated, with how they were set
    cost_mm_per_deg: per fixed direction, the largest move of G (mm) over the motion per degree of error
    iterations: Gauss-Newton steps; frames: motion frames used
    """

    twist_rms_before_deg: np.ndarray
    twist_rms_after_deg: np.ndarray
    uncertainty_deg: np.ndarray
    fixed: list[tuple[int, int, str]] = field(default_factory=list)
    cost_mm_per_deg: dict[str, float] = field(default_factory=dict)
    iterations: int = 0
    frames: int = 0
    assumptions: list[str] = field(default_factory=list)


class Problem:
    """The least-squares problem: residuals and their Jacobian for mounting perturbations phi."""

    def __init__(self, joint_order: str, world_from_sensor: np.ndarray, initial: np.ndarray, free: np.ndarray,
                 reference: Recording | None = None, ref_sigma: tuple[np.ndarray, np.ndarray] | None = None):
        s = world_from_sensor
        b = s.shape[1]
        self.order = joint_order
        self.n = b - 1
        self.initial = initial
        self.free = free
        # A_j = M_(j-1) S_(j-1)^T S_j M_j^T with the initial mountings: R_j = E_(j-1) A_j E_j^T
        rel = np.swapaxes(s[:, :-1], -1, -2) @ s[:, 1:]
        self.a = initial[None, :-1] @ rel @ np.swapaxes(initial[None, 1:], -1, -2)  # (T, n, 3, 3)
        self.sigma_twist = np.ones(self.n)
        self.ref = None
        if reference is not None:
            mean = so3.chordal_mean(reference.world_from_sensor, axis=0)  # (b, 3, 3)
            a_ref = initial[:-1] @ np.swapaxes(mean[:-1], -1, -2) @ mean[1:] @ np.swapaxes(initial[1:], -1, -2)
            # the world's vertical in each joint's lower platform (initial mounting), for the heading noise
            up = initial[:-1] @ np.swapaxes(mean[:-1], -1, -2) @ np.array([0.0, 0.0, 1.0])
            tilt_sigma, heading_sigma = ref_sigma  # per sensor, radians, of the window's mean
            self.ref = (a_ref, up, np.hypot(heading_sigma[:-1], heading_sigma[1:]),
                        np.hypot(tilt_sigma[:-1], tilt_sigma[1:]))
        self.b = b

    def _twists(self, e: np.ndarray, joints: slice = slice(None)) -> np.ndarray:
        a = self.a[:, joints]
        lo = e[:-1][joints]
        hi = e[1:][joints]
        rel = lo[None] @ a @ np.swapaxes(hi[None], -1, -2)
        return np.radians(so3.joint_from_matrix(rel, self.order)[1]) / self.sigma_twist[joints]

    def _reference(self, e: np.ndarray, joints: slice = slice(None)) -> np.ndarray:
        """(k, 4) per joint: the reference pose's residual rotation along the vertical (heading
        noise) and its three components across it (tilt noise), each over its noise."""
        a_ref, up, sh, st = self.ref
        lo, hi = e[:-1][joints], e[1:][joints]
        r = so3.log3(lo @ a_ref[joints] @ np.swapaxes(hi, -1, -2))  # (k, 3)
        u = np.einsum("kab,kb->ka", lo, up[joints])  # the vertical, turned with the lower mounting
        along = np.einsum("ka,ka->k", r, u)
        across = r - along[:, None] * u
        return np.concatenate([(along / sh[joints])[:, None], across / st[joints][:, None]], axis=1)

    def residuals(self, phi: np.ndarray) -> np.ndarray:
        e = so3.exp3(phi)
        parts = [self._twists(e).ravel()]
        if self.ref is not None:
            parts.append(self._reference(e).ravel())
        return np.concatenate(parts)

    def jacobian(self, phi: np.ndarray, h: float = 1e-6) -> np.ndarray:
        """d residuals / d phi[free] by central differences; a mounting moves only its two joints."""
        t, n = self.a.shape[0], self.n
        columns = np.flatnonzero(self.free.ravel())
        jac = np.zeros((t * n + (4 * n if self.ref is not None else 0), len(columns)))
        twist_rows = jac[: t * n].reshape(t, n, len(columns))
        ref_rows = jac[t * n:].reshape(-1, 4, len(columns))
        for c, k in enumerate(columns):
            i, axis = divmod(int(k), 3)
            joints = slice(max(i - 1, 0), min(i + 1, n))  # joints i (sensor i above) and i + 1 (below)
            plus, minus = phi.copy(), phi.copy()
            plus[i, axis] += h
            minus[i, axis] -= h
            ep, em = so3.exp3(plus), so3.exp3(minus)
            twist_rows[:, joints, c] = (self._twists(ep, joints) - self._twists(em, joints)) / (2 * h)
            if self.ref is not None:
                ref_rows[joints, :, c] = (self._reference(ep, joints) - self._reference(em, joints)) / (2 * h)
        return jac

    def solve(self, phi: np.ndarray, max_iterations: int = 60, tolerance_rad: float = 1e-9) -> tuple[
            np.ndarray, np.ndarray, int]:
        """Levenberg-Marquardt from ``phi`` until a step is below ``tolerance_rad``: (phi, J there, iterations)."""
        columns = np.flatnonzero(self.free.ravel())
        r = self.residuals(phi)
        cost = float(r @ r)
        lam = 1e-3
        iterations = 0
        for iterations in range(1, max_iterations + 1):
            jac = self.jacobian(phi)
            h = jac.T @ jac
            g = jac.T @ r
            while True:
                step = -np.linalg.solve(h + lam * np.diag(np.diag(h) + 1e-12), g)
                trial = phi.copy()
                trial.ravel()[columns] += step
                rt = self.residuals(trial)
                ct = float(rt @ rt)
                if ct <= cost or lam > 1e8:
                    break
                lam *= 4.0
            if ct <= cost:
                phi, r, cost = trial, rt, ct
                lam = max(lam / 3.0, 1e-9)
            if np.abs(step).max() < tolerance_rad:
                break
        return phi, self.jacobian(phi), iterations


def fixed_directions(joint_order: str, modules: int, with_reference: bool,
                     heading: bool = True) -> list[tuple[int, int, str]]:
    """The (platform, axis, kind) directions left as the robot file says (module docstring): the
    two that motion cannot see unless there is a reference, and with ``heading`` P0's heading."""
    lower, upper = so3.JOINT_AXES[joint_order]
    n = modules
    fixed = [(0, 2, "heading")] if heading else []
    if not with_reference:
        fixed += [(0, lower, "joint1"), (n, upper, "jointn")]
    return fixed


def _uncertainty(jac: np.ndarray, free: np.ndarray) -> np.ndarray:
    """(n+1, 3) predicted 1-sigma (deg) of the free directions from whitened residuals' Jacobian; 0 where fixed."""
    out = np.zeros(free.shape)
    try:
        sd = np.sqrt(np.clip(np.diag(np.linalg.inv(jac.T @ jac)), 0.0, None))
    except np.linalg.LinAlgError:
        sd = np.full(int(free.sum()), np.inf)
    out.ravel()[np.flatnonzero(free.ravel())] = np.degrees(sd)
    return out


def _assumption_text(robot: Robot, platform: int, axis: int, kind: str, cost: float, nominal_rpy: tuple) -> str:
    ax = so3.AXIS_NAMES[axis]
    rpy = "[" + ", ".join(f"{v:g}" for v in nominal_rpy) + "]"
    if kind == "heading":
        what = (f"P0's heading is the base sensor's: sensor P0 is taken as turned about P0's z axis as the robot "
                f"file says (rpy_deg {rpy}); this motion did not determine the turn of all sensors together about "
                "the backbone (free motion sees it only at second order: bend the joints further to measure it)")
    elif kind == "joint1":
        what = (f"sensor P0 is taken as square to P0 about joint 1's lower axis ({ax}) as the robot file says "
                f"(rpy_deg {rpy}); an error there only moves joint 1's theta_{ax} zero, which motion cannot see "
                "(give --reference START:END to measure it)")
    else:
        what = (f"sensor P{platform} is taken as square to P{platform} about joint {robot.modules}'s upper axis "
                f"({ax}) as the robot file says (rpy_deg {rpy}); an error there only moves joint {robot.modules}'s "
                f"theta_{ax} zero (give --reference START:END to measure it)")
    return f"{what}; each degree off moves G by up to {cost:.2f} mm over this motion"


def _cost_mm_per_deg(robot: Robot, motion: Recording, mountings: np.ndarray, platform: int, axis: int,
                     kind: str) -> float:
    """The largest move of G over the motion (mm) when a fixed direction is off by 1 degree."""
    step = np.zeros(3)
    step[axis] = np.radians(1.0)
    turned = mountings.copy()
    if kind == "heading":  # all sensors together: the direction the assumption stands for
        turned = so3.exp3(step)[None] @ turned
    else:
        turned[platform] = so3.exp3(step) @ turned[platform]
    square = dataclasses.replace(robot, sensors=tuple(dataclasses.replace(s, rpy_deg=(0.0, 0.0, 0.0))
                                                      for s in robot.sensors))

    def g(m: np.ndarray) -> np.ndarray:
        world_from_platform = np.ascontiguousarray(motion.world_from_sensor @ np.swapaxes(m, -1, -2)[None])
        return square.shape_from_matrix(world_from_platform).g_xyz_mm

    return float(np.max(np.linalg.norm(g(turned) - g(mountings), axis=-1)))


def _subsample(rec: Recording, frames: int) -> Recording:
    if len(rec) <= frames:
        return rec
    keep = np.unique(np.linspace(0, len(rec) - 1, frames).round().astype(int))
    return Recording(rec.t_s[keep], rec.world_from_sensor[keep], None if rec.euler_deg is None else rec.euler_deg[keep],
                     rec.stale[keep], rec.source, rec.offset_s)


def free_motion(robot: Robot, motion: Recording, reference: Recording | None = None, *,
                max_uncertainty_deg: float = MAX_UNCERTAINTY_DEG, max_tilt_spread_deg: float = TILT_SPREAD_MAX_DEG,
                max_heading_spread_deg: float = HEADING_SPREAD_MAX_DEG,
                input_name: str | None = None) -> tuple[Calibration, MotionReport]:
    """The free-motion calibration of ``motion`` (module docstring), with an optional still
    ``reference`` stretch in the reference pose. Raises ExcitationError when a direction is not
    determined, StillnessError when the reference stretch was not still."""
    if motion.sensor_count != robot.sensor_count:
        raise ValueError(f"{motion.source}: {motion.sensor_count} sensors, robot '{robot.name}' has "
                         f"{robot.sensor_count}")
    stale_check(motion, "motion")
    ref_sigma = None
    if reference is not None:
        stale_check(reference, "reference stretch")
        _, tilt, heading, _ = spreads(reference.world_from_sensor)
        check_still(reference, tilt, heading, max_tilt_spread_deg, max_heading_spread_deg, "reference stretch")
        count = max(len(reference), 1)
        floor = np.radians(NOISE_FLOOR_DEG)
        ref_sigma = (np.maximum(np.radians(tilt) / np.sqrt(2), floor) / np.sqrt(count),
                     np.maximum(np.radians(heading), floor) / np.sqrt(count))
    used = _subsample(motion, MAX_FRAMES)
    nominal = robot_mountings(robot)
    b, n = robot.sensor_count, robot.modules

    def mask(fixed: list[tuple[int, int, str]]) -> np.ndarray:
        free = np.ones((b, 3), dtype=bool)
        for platform, axis, _ in fixed:
            free[platform, axis] = False
        return free

    # 1) twist only, unweighted, everything weak left out: each joint's twist noise from what is left
    first = Problem(robot.joint_order, used.world_from_sensor, nominal,
                    mask(fixed_directions(robot.joint_order, n, False)))
    phi, _, iterations = first.solve(np.zeros((b, 3)))
    sigma = np.maximum(so3.rms(first.residuals(phi).reshape(len(used), n)), np.radians(NOISE_FLOOR_DEG))
    # 2) weighted, with the reference, P0's heading estimated; 3) if the motion did not determine the
    # heading, again with it as the base sensor says
    for heading_fixed in (False, True):
        fixed = fixed_directions(robot.joint_order, n, reference is not None, heading_fixed)
        free = mask(fixed)
        problem = Problem(robot.joint_order, used.world_from_sensor, nominal, free, reference, ref_sigma)
        problem.sigma_twist = sigma
        start_phi = phi.copy()
        start_phi[~free] = 0.0
        phi_fit, jac, it = problem.solve(start_phi)
        iterations += it
        uncertainty = _uncertainty(jac, free)
        if heading_fixed or uncertainty[0, 2] <= max_uncertainty_deg:
            break
    phi = phi_fit
    mountings = so3.exp3(phi) @ nominal
    worst = np.unravel_index(np.argmax(np.where(free, uncertainty, -1.0)), uncertainty.shape)
    if not np.isfinite(uncertainty[worst]) or uncertainty[worst] > max_uncertainty_deg:
        raise ExcitationError(_excitation_message(robot, used, mountings, uncertainty, free, max_uncertainty_deg))
    before = joint_stats(robot, used, nominal)
    after = joint_stats(robot, used, mountings)
    report = MotionReport(before["twist_rms"], after["twist_rms"], uncertainty, fixed, iterations=iterations,
                          frames=len(used))
    for platform, axis, kind in fixed:
        cost = _cost_mm_per_deg(robot, used, mountings, platform, axis, kind)
        report.cost_mm_per_deg[kind] = cost
        report.assumptions.append(_assumption_text(robot, platform, axis, kind, cost, robot.sensors[platform].rpy_deg))
    residuals = [{} for _ in range(b)]
    if reference is not None:
        ref_before = joint_stats(robot, reference, nominal)
        ref_after = joint_stats(robot, reference, mountings)
        joints = joint_residuals(before, after, ("twist_rms",))
        joints = tuple(type(j)(j.joint, {**j.values, **{f"{k}_{w}_deg": float(d[k][j.joint - 1])
                                                          for k in ("x_mean", "y_mean") for w, d in
                                                          (("before", ref_before), ("after", ref_after))}})
                       for j in joints)
    else:
        joints = joint_residuals(before, after, ("twist_rms",))
    cal = make_calibration(robot, "motion", "joints", mountings, motion, uncertainty, residuals, joints,
                           input_name=input_name or motion.source, reference=reference,
                           assumptions=report.assumptions)
    return cal, report


def _excitation_message(robot: Robot, motion: Recording, mountings: np.ndarray, uncertainty: np.ndarray,
                        free: np.ndarray, limit: float) -> str:
    bad = [(uncertainty[p, a], p, a) for p in range(len(free)) for a in range(3)
           if free[p, a] and not uncertainty[p, a] <= limit]
    bad.sort(reverse=True)
    listed = ", ".join(f"P{p} about its {so3.AXIS_NAMES[a]} axis to +-{u:.2f} deg" for u, p, a in bad[:4])
    joint_deg, _ = so3.joints(motion.world_from_sensor, mountings, robot.joint_order)
    moved = so3.rms(joint_deg - joint_deg.mean(axis=0))
    still = [f"joint {j + 1} theta_{'xy'[a]} ({moved[j, a]:.1f} deg RMS)" for j in range(robot.modules) for a in (0, 1)
             if moved[j, a] < BARELY_MOVED_DEG]
    hint = (f"; barely moved: {', '.join(still)}" if still else
            "; bend every joint about both axes, further and in more combinations")
    return (f"{motion.source}: the motion did not excite enough axes to calibrate from it: the fit determines "
            f"{listed} (needed: {limit:g} deg, --max-uncertainty-deg){hint}; or use a reference stretch "
            "(--reference START:END) or the reference-pose method")


__all__ = ["ExcitationError", "MAX_UNCERTAINTY_DEG", "MotionReport", "free_motion"]
