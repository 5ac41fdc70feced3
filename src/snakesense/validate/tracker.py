"""``snakesense validate tracker``: the end-effector pose G against an external tracker, the
paper's second testing method (Section 4.2, Figs. 12-13), in one command (docs/validation.md).

The two recordings share neither a clock nor a frame. Here:

1. **G from snakesense**: a SHAPE.csv computed elsewhere (``--shape``), or an estimator
   (``--estimator``, default ``direct``: the C core) over ANGLES.csv (``--input``).
2. **The tracker**: its probe's pose in its own frame (snakesense.io.tracker: Patriot,
   OptiTrack Motive, generic CSV).
3. **Time alignment**: the tracker's clock is ``t_tracker = t_robot + offset + drift (t_robot -
   t_ref)``. A coarse offset comes from the normalised cross-correlation of two motion features
   both see whatever the frames: the speed of G (of the probe: nearly the same) and its angular
   speed; on long recordings (>= DRIFT_MIN_S) the offsets of windows give a first drift. Both are
   then refined with the registration. ``time_offset_s`` fixes the offset (no drift).
4. **Registration**: tracker_from_base (X: the robot's base P0 in the tracker's frame) and
   probe_from_g (G in the probe's frame) with ``source_from_probe(t) = X . P0_from_G(t) .
   probe_from_g^-1``: a hand-eye problem. A closed-form start (rotations from the axes of relative
   motions, then a linear solve for the translations) and a least-squares fit of positions (mm)
   and orientations (deg, weighted ROTATION_WEIGHT_MM_PER_DEG) over the whole trajectory, with
   the time offset and drift. ``registration`` (4x4 matrices, e.g. from a file) fixes them. The
   Jacobian at the optimum tells how well the motion determines them (``conditioning``).
5. **Metrics**: on the robot's timestamps, the tracker interpolated there (positions linearly,
   orientations by slerp) and taken into P0, G's errors snakesense - tracker: MAE, RMSE, max and
   the tracker's range (the paper's "at a variation of") of x, y, z, roll, pitch, yaw; rows near
   a tracker gap and TRIM_S at each end are left out.

The report (report.json, PNG figures, report.html) is written into a temporary directory beside
``report_dir`` and renamed into place when complete (like ``validate hil``).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from .._version import __version__
from ..io.tracker import TrackerRecording, read_registration, read_tracker
from ..model import Robot
from ..model.calibration import load_calibration
from ..model.rotations import euler_deg_from_matrix
from . import hil

SCHEMA = "snakesense-validate-tracker/1"
ROTATION_WEIGHT_MM_PER_DEG = 1.0  # in the fit, 1 deg of orientation residual weighs like 1 mm of position
GRID_HZ = 50.0                    # the motion features' common grid
FEATURE_SMOOTH_S = 0.1            # Gaussian smoothing (sigma) of positions and orientations before the speeds
MIN_OVERLAP_S = 10.0              # a lag needs this much overlap of the features (and MIN_OVERLAP_FRACTION)
MIN_OVERLAP_FRACTION = 0.3
DRIFT_MIN_S = 120.0               # recordings at least this long get a clock drift
DRIFT_WINDOW_S = 30.0             # windows of the drift's first estimate
DRIFT_SEARCH_S = 1.0              # each window's offset is searched within +- this of the global one
GAP_FACTOR = 1.5                  # tracker samples further apart than 1.5 periods border a gap
GAP_MARGIN_S = 0.1                # robot rows this close to a gap are not compared
TRIM_S = 0.5                      # left out at each end of the overlap
SENSITIVITY_WARN = 0.1            # mm of RMS residual per mm or deg along the weakest direction of the fit
MAX_EVALUATIONS = 50              # of the least-squares fit (a well-posed fit needs about 5-10)
CORRELATION_WARN = 0.5            # a cross-correlation peak below this makes the time alignment uncertain
METRIC_KEYS = ("g_x_mm", "g_y_mm", "g_z_mm", "g_roll_deg", "g_pitch_deg", "g_yaw_deg")
REPORT_FILES = ("report.json", "report.html", "tracker_position.png", "tracker_orientation.png",
                "tracker_alignment.png")


class TrackerValidationError(hil.ValidationError):
    """The inputs cannot be validated against the tracker; the message says why."""


@dataclass
class PoseSeries:
    """Poses of G over time: t_s (T,), xyz_mm (T, 3), rot (T, 3, 3) (P0_from_G, or source_from_probe)."""

    t_s: np.ndarray
    xyz_mm: np.ndarray
    rot: np.ndarray


def _rotation():
    from scipy.spatial.transform import Rotation

    return Rotation


# ---- G from snakesense ----

def robot_g(robot: Robot, shape_path: str | None = None, input_path: str | None = None, estimator: str = "direct",
            threads: int = 0, steps: hil.Steps | None = None, interpolate: bool = False,
            latency_ms: float = 0.0) -> tuple[PoseSeries, dict]:
    """G's pose in P0 from a SHAPE.csv, or from ANGLES.csv through the estimator ``estimator``
    (``interpolate``: the sensors' orientations at the rows' times, docs/timing.md)."""
    if (shape_path is None) == (input_path is None):
        raise TrackerValidationError("give either a SHAPE.csv (--shape) or an ANGLES.csv (--input)")
    if shape_path is not None:
        t_s, series = hil.read_shape_csv(shape_path, robot, "snakesense (SHAPE.csv)", "--shape")
        about = {"source": "shape_csv", "file": str(shape_path), "rows": int(len(t_s))}
    else:
        t_s, angles, kind = hil.read_angles_all(input_path, robot, steps, interpolate=interpolate,
                                                latency_ms=latency_ms)
        if estimator == "direct":  # the direct estimator is the C core: all rows at once
            series = hil.run_algorithm(robot, angles, kind, threads)
        else:
            series = _estimate_rows(robot, t_s, angles, kind, estimator)
        about = {"source": "estimator", "estimator": estimator, "file": str(input_path), "angles_kind": kind,
                 "rows": int(len(t_s)), "interpolated": {"latency_ms": latency_ms} if interpolate else None}
    g = PoseSeries(np.asarray(t_s, dtype=float), series.xyz_mm[:, -1].copy(), series.p0_from_body[:, -1].copy())
    ok = np.isfinite(g.xyz_mm).all(axis=1) & np.isfinite(g.rot).all(axis=(1, 2))
    if ok.sum() < 2:
        raise TrackerValidationError(f"{shape_path or input_path}: fewer than 2 rows with a pose of G")
    order = np.argsort(g.t_s[ok], kind="stable")
    g = PoseSeries(g.t_s[ok][order], g.xyz_mm[ok][order], g.rot[ok][order])
    if not (np.diff(g.t_s) > 0).all():
        raise TrackerValidationError(f"{shape_path or input_path}: t_s repeats; every row must have its own time")
    about["rows_with_g"] = int(len(g.t_s))
    return g, about


def _estimate_rows(robot: Robot, t_s: np.ndarray, angles: np.ndarray, kind: str, name: str) -> Any:
    """An estimator of the registry over the rows, one Frame each (as the live pipeline gives them)."""
    from ..estimators import make_estimator
    from ..model.rotations import matrix_from_quaternion
    from ..sources.assembler import Frame, SensorSummary

    estimator = make_estimator(name, robot)
    euler = angles if kind == "euler" else euler_deg_from_matrix(matrix_from_quaternion(angles))
    b = robot.sensor_count
    out_xyz = np.empty((len(t_s), b, 3))
    out_rot = np.empty((len(t_s), b, 3, 3))
    shape = robot.empty_shape()
    zeros, status = np.zeros(b), np.zeros(b, dtype=np.uint8)
    drops = np.zeros(b, dtype=np.int64)
    sensors = tuple(SensorSummary(p, "ok", 0.0, 0, math.nan, 0, 0, 0, 0) for p in range(b))
    for k in range(len(t_s)):
        frame = Frame(float(t_s[k]), k, np.ascontiguousarray(euler[k]), zeros, ("ok",) * b, drops, status, False,
                      sensors)
        estimator.estimate(frame, shape)
        out_xyz[k], out_rot[k] = shape.xyz_mm, shape.p0_from_body
    return hil.Series(name, np.empty((len(t_s), robot.modules, 2)), out_xyz, np.empty((len(t_s), b, 3)), out_rot)


# ---- resampling ----

def _valid_tracker(rec: TrackerRecording) -> PoseSeries:
    v = rec.valid
    return PoseSeries(rec.t_s[v], rec.xyz_mm[v], rec.source_from_probe[v])


def _gaps(rec: TrackerRecording) -> list[tuple[float, float]]:
    """(start, end) of the tracker's gaps: invalid samples, and spacings above GAP_FACTOR nominal periods."""
    t, valid = rec.t_s, rec.valid
    period = 1.0 / rec.rate_hz if rec.rate_hz else float(np.median(np.diff(t)))
    tv = t[valid]
    jumps = np.flatnonzero(np.diff(tv) > GAP_FACTOR * period)
    return [(float(tv[k]), float(tv[k + 1])) for k in jumps]


class Interpolator:
    """A pose series at any times within its span: positions linearly, orientations by slerp."""

    def __init__(self, series: PoseSeries):
        from scipy.spatial.transform import Slerp

        self.series = series
        self.lo, self.hi = float(series.t_s[0]), float(series.t_s[-1])
        self._slerp = Slerp(series.t_s, _rotation().from_matrix(series.rot))

    def __call__(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = np.clip(t, self.lo, self.hi)
        s = self.series
        xyz = np.stack([np.interp(t, s.t_s, s.xyz_mm[:, a]) for a in range(3)], axis=1)
        return xyz, self._slerp(t).as_matrix()


def usable_rows(t_robot: np.ndarray, tracker_t: np.ndarray, offset: Callable[[np.ndarray], np.ndarray],
                gaps: Sequence[tuple[float, float]], trim_s: float, margin_s: float = GAP_MARGIN_S) -> np.ndarray:
    """Robot rows whose tracker time lies TRIM_S inside the tracker's span and away from its gaps."""
    tau = t_robot + offset(t_robot)
    ok = (tau >= tracker_t[0] + trim_s) & (tau <= tracker_t[-1] - trim_s)
    for start, end in gaps:
        ok &= ~((tau > start - margin_s) & (tau < end + margin_s))
    return ok


# ---- time alignment: motion features and their cross-correlation ----

def _smooth(values: np.ndarray, mask: np.ndarray, sigma_samples: float) -> np.ndarray:
    """Gaussian smoothing along axis 0 that ignores masked samples (normalised convolution)."""
    half = int(math.ceil(4 * sigma_samples))
    kernel = np.exp(-0.5 * (np.arange(-half, half + 1) / sigma_samples) ** 2)
    m = mask.astype(float)
    v = np.where(mask[:, None], values, 0.0)
    num = np.stack([np.convolve(v[:, c], kernel, mode="same") for c in range(v.shape[1])], axis=1)
    den = np.convolve(m, kernel, mode="same")
    with np.errstate(invalid="ignore", divide="ignore"):
        out = num / den[:, None]
    out[den < 0.5 * kernel.sum()] = np.nan
    return out


def motion_features(series: PoseSeries, gaps: Sequence[tuple[float, float]] = (), grid_hz: float = GRID_HZ
                    ) -> tuple[float, np.ndarray]:
    """(t0, features (K, 2)): the speed (mm/s) and angular speed (deg/s) of a pose series on a grid
    t0 + k / grid_hz, smoothed by FEATURE_SMOOTH_S; NaN in gaps. Both are the same in any frame."""
    t0 = float(series.t_s[0])
    grid = t0 + np.arange(int(math.floor((series.t_s[-1] - t0) * grid_hz)) + 1) / grid_hz
    mask = np.ones(len(grid), dtype=bool)
    for start, end in gaps:
        mask &= ~((grid > start) & (grid < end))
    xyz, rot = Interpolator(series)(grid)
    quat = _rotation().from_matrix(rot).as_quat()
    flip = np.cumprod(np.where(np.sum(quat[1:] * quat[:-1], axis=1) < 0, -1.0, 1.0))  # one hemisphere
    quat[1:] *= flip[:, None]
    sigma = FEATURE_SMOOTH_S * grid_hz
    xyz = _smooth(xyz, mask, sigma)
    quat = _smooth(quat, mask, sigma)
    good = np.isfinite(quat).all(axis=1)
    quat[good] /= np.linalg.norm(quat[good], axis=1, keepdims=True)
    speed = np.full(len(grid), np.nan)
    angular = np.full(len(grid), np.nan)
    speed[1:] = np.linalg.norm(np.diff(xyz, axis=0), axis=1) * grid_hz
    dot = np.abs(np.sum(quat[1:] * quat[:-1], axis=1))
    angular[1:] = np.degrees(2.0 * np.arccos(np.clip(dot, 0.0, 1.0))) * grid_hz
    return t0, np.stack([speed, angular], axis=1)


def _ncc(f: np.ndarray, g: np.ndarray, min_overlap: int) -> tuple[np.ndarray, np.ndarray]:
    """Masked normalised cross-correlation of two series (NaN = no sample) at every lag L (g's index
    minus f's): (lags, correlation), NaN where the overlap is below ``min_overlap`` samples."""
    mf, mg = np.isfinite(f), np.isfinite(g)
    fz = np.where(mf, (f - np.nanmean(f)) / (np.nanstd(f) or 1.0), 0.0)
    gz = np.where(mg, (g - np.nanmean(g)) / (np.nanstd(g) or 1.0), 0.0)
    n = len(f) + len(g) - 1
    size = 1 << (n - 1).bit_length()

    def xcorr(a: np.ndarray, b: np.ndarray) -> np.ndarray:  # sum_i a[i] b[i + L], L = -(len(f)-1) .. len(g)-1
        full = np.fft.irfft(np.conj(np.fft.rfft(a, size)) * np.fft.rfft(b, size), size)
        return np.concatenate([full[size - (len(f) - 1):], full[: len(g)]])

    num = xcorr(fz, gz)
    count = np.rint(xcorr(mf.astype(float), mg.astype(float)))
    ef = xcorr(fz * fz, mg.astype(float))
    eg = xcorr(mf.astype(float), gz * gz)
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = num / np.sqrt(ef * eg)
    corr[count < min_overlap] = np.nan
    return np.arange(-(len(f) - 1), len(g)), corr


def coarse_offset(robot: PoseSeries, tracker: PoseSeries, gaps: Sequence[tuple[float, float]]) -> dict:
    """The offset t_tracker - t_robot at the peak of the features' mean normalised cross-correlation."""
    r0, fr = motion_features(robot)
    k0, fk = motion_features(tracker, gaps)
    shorter = min(len(fr), len(fk))
    min_overlap = max(int(MIN_OVERLAP_S * GRID_HZ), int(MIN_OVERLAP_FRACTION * shorter))
    if shorter < min_overlap or shorter < 3:
        raise TrackerValidationError(f"the recordings are too short to align: {len(fr) / GRID_HZ:.1f} s of G from "
                                     f"snakesense and {len(fk) / GRID_HZ:.1f} s of the tracker; at least "
                                     f"{MIN_OVERLAP_S:g} s of common motion are needed")
    lags, c0 = _ncc(fr[:, 0], fk[:, 0], min_overlap)
    _, c1 = _ncc(fr[:, 1], fk[:, 1], min_overlap)
    corr = 0.5 * (c0 + c1)
    if not np.isfinite(corr).any():
        raise TrackerValidationError("the two recordings do not overlap enough in time to be aligned")
    k = int(np.nanargmax(corr))
    frac = 0.0
    if 0 < k < len(corr) - 1 and np.isfinite(corr[k - 1 : k + 2]).all():  # parabola through the peak
        a, b, c = corr[k - 1], corr[k], corr[k + 1]
        denom = a - 2 * b + c
        frac = 0.5 * (a - c) / denom if denom < 0 else 0.0
    offset = (k0 - r0) + (lags[k] + frac) / GRID_HZ
    return {"offset_s": float(offset), "peak": float(corr[k]), "peak_speed": float(c0[k]),
            "peak_angular_speed": float(c1[k]), "lags_s": (k0 - r0) + lags / GRID_HZ, "correlation": corr,
            "robot_features": (r0, fr), "tracker_features": (k0, fk), "grid_hz": GRID_HZ}


def drift_windows(coarse: dict, duration_s: float) -> list[dict]:
    """Per window of DRIFT_WINDOW_S of the robot's features: the offset of the best correlation within
    DRIFT_SEARCH_S of the global one (for a first clock drift)."""
    r0, fr = coarse["robot_features"]
    k0, fk = coarse["tracker_features"]
    windows = []
    width = int(DRIFT_WINDOW_S * GRID_HZ)
    search = int(DRIFT_SEARCH_S * GRID_HZ)
    base = int(round((coarse["offset_s"] - (k0 - r0)) * GRID_HZ))
    for start in range(0, len(fr) - width + 1, width):
        best, scores = (-np.inf, 0), {}
        for lag in range(base - search, base + search + 1):
            j = start + lag
            if j < 0 or j + width > len(fk):
                continue
            vals = []
            for c in range(2):
                a, b = fr[start : start + width, c], fk[j : j + width, c]
                m = np.isfinite(a) & np.isfinite(b)
                if m.sum() < width // 2:
                    break
                vals.append(np.corrcoef(a[m], b[m])[0, 1])
            if len(vals) == 2:
                scores[lag] = float(np.mean(vals))
                if scores[lag] > best[0]:
                    best = (scores[lag], lag)
        if np.isfinite(best[0]):
            a, b, c = scores.get(best[1] - 1), best[0], scores.get(best[1] + 1)
            frac = 0.5 * (a - c) / (a - 2 * b + c) if a is not None and c is not None and a - 2 * b + c < 0 else 0.0
            windows.append({"t_s": float(r0 + (start + width / 2) / GRID_HZ),
                            "offset_s": float((k0 - r0) + (best[1] + frac) / GRID_HZ), "peak": best[0]})
    return windows


# ---- registration ----

def _inverse(m: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = m[:3, :3].T
    out[:3, 3] = -m[:3, :3].T @ m[:3, 3]
    return out


def _transform(rotvec_deg: np.ndarray, xyz_mm: np.ndarray) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = _rotation().from_rotvec(np.radians(rotvec_deg)).as_matrix()
    m[:3, 3] = xyz_mm
    return m


def _params(m: np.ndarray) -> np.ndarray:
    return np.concatenate([np.degrees(_rotation().from_matrix(m[:3, :3]).as_rotvec()), m[:3, 3]])


def initial_registration(robot: PoseSeries, tracker_xyz: np.ndarray, tracker_rot: np.ndarray,
                         pair_step: int) -> tuple[np.ndarray, np.ndarray]:
    """A closed-form start: tracker_from_base's rotation from the axes of relative motions (A = X B X^T),
    probe_from_g's rotation as the mean of the rest, then both translations by linear least squares."""
    Rotation = _rotation()
    rr, rk = robot.rot, tracker_rot
    i = np.arange(0, len(rr) - pair_step)
    a = Rotation.from_matrix(rk[i + pair_step] @ np.swapaxes(rk[i], 1, 2)).as_rotvec()
    b = Rotation.from_matrix(rr[i + pair_step] @ np.swapaxes(rr[i], 1, 2)).as_rotvec()
    moving = (np.linalg.norm(b, axis=1) > math.radians(2.0)) & (np.linalg.norm(a, axis=1) > math.radians(2.0))
    if moving.sum() >= 3:
        with warnings.catch_warnings():  # a motion about one axis only: conditioning() tells the user
            warnings.simplefilter("ignore", UserWarning)
            rx = Rotation.align_vectors(a[moving], b[moving])[0].as_matrix()
    else:  # hardly any rotation: a start from the first sample (the fit warns)
        rx = rk[0] @ rr[0].T
    ry = Rotation.from_matrix(np.swapaxes(rr, 1, 2) @ rx.T @ rk).mean().as_matrix()  # G_from_probe
    # p_k = R_X (R_r t_Y + p_r) + t_X  ->  [R_X R_r, I] [t_Y; t_X] = p_k - R_X p_r
    lhs = np.concatenate([rx @ rr, np.broadcast_to(np.eye(3), rr.shape)], axis=2).reshape(-1, 6)
    rhs = (tracker_xyz - robot.xyz_mm @ rx.T).reshape(-1)
    solution = np.linalg.lstsq(lhs, rhs, rcond=None)[0]
    x, g_from_probe = np.eye(4), np.eye(4)
    x[:3, :3], x[:3, 3] = rx, solution[3:]
    g_from_probe[:3, :3], g_from_probe[:3, 3] = ry, solution[:3]
    return x, _inverse(g_from_probe)


@dataclass
class Fit:
    tracker_from_base: np.ndarray
    probe_from_g: np.ndarray
    offset_s: float
    drift_ppm: float
    t_ref_s: float
    jacobian: np.ndarray | None      # d residuals / d (X rotvec deg, X mm, G_from_probe rotvec deg, mm)
    residuals: np.ndarray            # the final residuals of the fitted rows
    rows: int
    iterations: int

    def offset(self, t: np.ndarray) -> np.ndarray:
        return self.offset_s + self.drift_ppm * 1e-6 * (np.asarray(t) - self.t_ref_s)


def pose_residuals(x: np.ndarray, probe_from_g: np.ndarray, robot: PoseSeries, tracker_xyz: np.ndarray,
                   tracker_rot: np.ndarray) -> np.ndarray:
    """(T, 6): position residual (mm) and rotation residual (rotation vector, deg) of
    X . P0_from_G . probe_from_g^-1 against the tracker's source_from_probe."""
    y = _inverse(probe_from_g)  # G_from_probe
    pred_rot = x[:3, :3] @ robot.rot @ y[:3, :3]
    pred_xyz = (robot.rot @ y[:3, 3] + robot.xyz_mm) @ x[:3, :3].T + x[:3, 3]
    rot_err = _rotation().from_matrix(np.swapaxes(tracker_rot, 1, 2) @ pred_rot).as_rotvec()
    return np.concatenate([pred_xyz - tracker_xyz, np.degrees(rot_err)], axis=1)


def fit_registration(robot: PoseSeries, tracker: Interpolator, rows: np.ndarray, offset_s: float, drift_ppm: float,
                     t_ref_s: float, *, fit_time: bool, fit_drift: bool, fixed: dict[str, np.ndarray] | None) -> Fit:
    """Least squares over the rows ``rows`` of the robot's series: the registration (unless ``fixed``),
    the time offset (``fit_time``) and the drift (``fit_drift``)."""
    from scipy.optimize import least_squares

    sub = PoseSeries(robot.t_s[rows], robot.xyz_mm[rows], robot.rot[rows])
    weight = np.array([1.0, 1.0, 1.0] + [ROTATION_WEIGHT_MM_PER_DEG] * 3)
    base_offset = lambda a, b: a + b * 1e-6 * (sub.t_s - t_ref_s)  # noqa: E731
    if fixed is None:
        xyz0, rot0 = tracker(sub.t_s + base_offset(offset_s, drift_ppm))
        x0, p0 = initial_registration(sub, xyz0, rot0, max(1, int(round(0.5 / np.median(np.diff(sub.t_s))))))
        reg0 = np.concatenate([_params(x0), _params(_inverse(p0))])
    else:
        reg0 = np.concatenate([_params(fixed["tracker_from_base"]), _params(_inverse(fixed["probe_from_g"]))])
    time0 = [offset_s * 1000.0] if fit_time else []
    time0 += [drift_ppm] if fit_drift else []
    start = np.concatenate([reg0 if fixed is None else [], time0])

    def unpack(p: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float]:
        reg = p[:12] if fixed is None else reg0
        rest = list(p[12:] if fixed is None else p)
        a = rest.pop(0) / 1000.0 if fit_time else offset_s
        b = rest.pop(0) if fit_drift else drift_ppm
        return _transform(reg[:3], reg[3:6]), _inverse(_transform(reg[6:9], reg[9:12])), a, b

    cache: dict[tuple[float, float], tuple[np.ndarray, np.ndarray]] = {}

    def residuals(p: np.ndarray) -> np.ndarray:
        x, probe_from_g, a, b = unpack(p)
        if (a, b) not in cache:  # the registration's derivatives do not move the tracker's samples
            if len(cache) > 8:
                cache.clear()
            cache[(a, b)] = tracker(sub.t_s + base_offset(a, b))
        xyz, rot = cache[(a, b)]
        return (pose_residuals(x, probe_from_g, sub, xyz, rot) * weight).ravel()

    if len(start):
        scale = np.concatenate([np.ones(12) if fixed is None else [], [10.0] if fit_time else [],
                                [10.0] if fit_drift else []])
        result = least_squares(residuals, start, x_scale=scale, diff_step=1e-7, method="trf", max_nfev=MAX_EVALUATIONS)
        p, jac, nfev = result.x, result.jac, int(result.nfev)
    else:
        p, jac, nfev = start, None, 0
    x, probe_from_g, a, b = unpack(p)
    return Fit(x, probe_from_g, float(a), float(b), float(t_ref_s),
               None if jac is None or fixed is not None else np.asarray(jac)[:, :12], residuals(p), int(len(sub.t_s)),
               nfev)


def conditioning(fit: Fit) -> dict | None:
    """How well the motion determined the registration: the weakest direction of the fit's Jacobian
    (RMS residual per frame per unit change: mm per mm or deg) and 1-sigma uncertainties."""
    if fit.jacobian is None:
        return None
    j = fit.jacobian
    _, s, vt = np.linalg.svd(j, full_matrices=False)
    sensitivity = s / math.sqrt(fit.rows)
    names = ([f"tracker_from_base rotation {a}" for a in "xyz"] + [f"tracker_from_base {a}" for a in "xyz"]
             + [f"G_from_probe rotation {a}" for a in "xyz"] + [f"G_from_probe {a}" for a in "xyz"])
    weakest = vt[-1]
    parts = [names[k] for k in np.argsort(-np.abs(weakest)) if abs(weakest[k]) > 0.3]
    dof = max(1, len(fit.residuals) - j.shape[1] - 2)
    sigma2 = float(np.sum(fit.residuals ** 2) / dof)
    with np.errstate(divide="ignore"):
        inv_s2 = np.where(s > s[0] * 1e-12, 1.0 / s ** 2, np.inf)
    std = np.sqrt(sigma2 * (vt.T ** 2) @ inv_s2)
    return {"weakest_sensitivity": float(sensitivity[-1]), "strongest_sensitivity": float(sensitivity[0]),
            "condition_number": float(s[0] / s[-1]) if s[-1] > 0 else math.inf,
            "weakest_direction": parts,
            "std": {"tracker_from_base": {"rotation_deg": _finite(std[0:3]), "xyz_mm": _finite(std[3:6])},
                    "g_from_probe": {"rotation_deg": _finite(std[6:9]), "xyz_mm": _finite(std[9:12])}}}


def _finite(v: np.ndarray) -> list[float | None]:
    return [float(x) if math.isfinite(x) else None for x in v]


def _pose_dict(m: np.ndarray) -> dict:
    rpy = euler_deg_from_matrix(m[:3, :3])
    return {"xyz_mm": [float(v) for v in m[:3, 3]], "rpy_deg": [float(v) for v in rpy]}


# ---- the whole method ----

@dataclass
class Comparison:
    """G from snakesense and from the tracker (taken into P0) on the compared robot rows."""

    t_s: np.ndarray
    robot_xyz: np.ndarray
    robot_rpy: np.ndarray
    robot_rot: np.ndarray
    tracker_xyz: np.ndarray
    tracker_rpy: np.ndarray
    tracker_rot: np.ndarray


def align_and_register(robot: PoseSeries, rec: TrackerRecording, time_offset_s: float | None = None,
                       registration: dict[str, np.ndarray] | None = None, trim_s: float = TRIM_S,
                       steps: hil.Steps | None = None) -> tuple[Fit, dict, Comparison]:
    """Time alignment and registration of a tracker recording to G's poses; returns the fit, the
    alignment's details and the comparison on the robot's rows."""
    steps = steps if steps is not None else hil.Steps()
    tracker = _valid_tracker(rec)
    gaps = _gaps(rec)
    interp = Interpolator(tracker)
    steps.start("alignment", 2)
    alignment: dict[str, Any] = {"method": "given (--time-offset)" if time_offset_s is not None else
                                 "cross-correlation of G's speed and angular speed, refined by the fit"}
    coarse = None
    if time_offset_s is None:
        coarse = coarse_offset(robot, tracker, gaps)
        offset0 = coarse["offset_s"]
        alignment.update({"coarse_offset_s": offset0, "correlation_peak": coarse["peak"],
                          "correlation_peak_speed": coarse["peak_speed"],
                          "correlation_peak_angular_speed": coarse["peak_angular_speed"]})
    else:
        offset0 = float(time_offset_s)
    steps.update(1)
    overlap = usable_rows(robot.t_s, tracker.t_s, lambda t: np.full_like(t, offset0), gaps, trim_s, 0.0)
    if overlap.sum() < 10:
        raise TrackerValidationError(f"with the time offset {offset0:+.3f} s the recordings overlap in "
                                     f"{int(overlap.sum())} rows of G; nothing to compare")
    t_ov = robot.t_s[overlap]
    t_ref = float(0.5 * (t_ov[0] + t_ov[-1]))
    duration = float(t_ov[-1] - t_ov[0])
    fit_drift = time_offset_s is None and duration >= DRIFT_MIN_S
    drift0 = 0.0
    if fit_drift:
        windows = drift_windows(coarse, duration)
        alignment["windows"] = windows
        if len(windows) >= 3:
            w = np.array([[d["t_s"], d["offset_s"]] for d in windows])
            slope, intercept = np.polyfit(w[:, 0] - t_ref, w[:, 1], 1)
            drift0, offset0 = float(slope * 1e6), float(intercept)
    alignment["drift_estimated"] = bool(fit_drift)
    steps.update(1)
    steps.start("registration", 2)
    # rows for the fit: inside the tracker's span with room for the offset to move, away from gaps
    room = trim_s + 0.2
    first = lambda t: offset0 + drift0 * 1e-6 * (t - t_ref)  # noqa: E731
    rows = usable_rows(robot.t_s, tracker.t_s, first, gaps, room, GAP_MARGIN_S + 0.2)
    if rows.sum() < 10:
        raise TrackerValidationError(f"only {int(rows.sum())} rows of G fall within the tracker's recording "
                                     f"(time offset {offset0:+.3f} s); nothing to fit")
    fit = fit_registration(robot, interp, rows, offset0, drift0, t_ref, fit_time=time_offset_s is None,
                           fit_drift=fit_drift, fixed=registration)
    steps.update(1)
    final = usable_rows(robot.t_s, tracker.t_s, fit.offset, gaps, trim_s)
    if final.sum() < 10:
        raise TrackerValidationError("after the alignment fewer than 10 rows of G are within the tracker's recording")
    t = robot.t_s[final]
    xyz_k, rot_k = interp(t + fit.offset(t))
    base_from_tracker = _inverse(fit.tracker_from_base)
    rot_t = base_from_tracker[:3, :3] @ rot_k @ fit.probe_from_g[:3, :3]
    xyz_t = (rot_k @ fit.probe_from_g[:3, 3] + xyz_k) @ base_from_tracker[:3, :3].T + base_from_tracker[:3, 3]
    comp = Comparison(t, robot.xyz_mm[final], euler_deg_from_matrix(robot.rot[final]), robot.rot[final], xyz_t,
                      euler_deg_from_matrix(rot_t), rot_t)
    alignment["coarse"] = coarse
    alignment["gaps"] = gaps
    alignment["rows_fitted"] = int(rows.sum())
    steps.update(1)
    return fit, alignment, comp


def metrics(comp: Comparison) -> dict:
    """Per coordinate of G: error statistics snakesense - tracker, and the tracker's range."""
    out = {}
    for a, key in enumerate(METRIC_KEYS[:3]):
        out[key] = hil._stats(comp.robot_xyz[:, a] - comp.tracker_xyz[:, a], comp.tracker_xyz[:, a], comp.t_s)
    for a, key in enumerate(METRIC_KEYS[3:]):
        e = hil.wrap_deg(comp.robot_rpy[:, a] - comp.tracker_rpy[:, a])
        out[key] = hil._stats(e, comp.tracker_rpy[:, a], comp.t_s, angle=True)
    out["g_distance_mm"] = hil._stats(np.linalg.norm(comp.robot_xyz - comp.tracker_xyz, axis=1), None, comp.t_s)
    out["g_rotation_deg"] = hil._stats(hil.rotation_angle_deg(comp.robot_rot, comp.tracker_rot), None, comp.t_s)
    return out


def _residual_summary(fit: Fit) -> dict:
    r = fit.residuals.reshape(-1, 6)
    pos = np.linalg.norm(r[:, :3], axis=1)
    rot = np.linalg.norm(r[:, 3:], axis=1) / ROTATION_WEIGHT_MM_PER_DEG
    return {"position_rms_mm": float(np.sqrt(np.mean(pos ** 2))), "position_max_mm": float(pos.max()),
            "rotation_rms_deg": float(np.sqrt(np.mean(rot ** 2))), "rotation_max_deg": float(rot.max()),
            "rows": int(len(r)), "rotation_weight_mm_per_deg": ROTATION_WEIGHT_MM_PER_DEG}


def _motion_extent(comp: Comparison) -> dict:
    """How much G moved: the spread of its positions and its largest rotation from the mean orientation."""
    Rotation = _rotation()
    centred = comp.tracker_xyz - comp.tracker_xyz.mean(axis=0)
    spread = np.linalg.svd(centred / math.sqrt(len(centred)), compute_uv=False)
    rots = Rotation.from_matrix(comp.tracker_rot)
    angle = np.degrees(np.linalg.norm((rots.mean().inv() * rots).as_rotvec(), axis=1))
    return {"position_spread_mm": [float(v) for v in spread], "rotation_from_mean_max_deg": float(angle.max()),
            "rotation_from_mean_rms_deg": float(np.sqrt(np.mean(angle ** 2)))}


def _warnings(fit: Fit, alignment: dict, cond: dict | None, comp: Comparison, rec: TrackerRecording,
              extent: dict) -> list[str]:
    out = []
    peak = alignment.get("correlation_peak")
    if peak is not None and peak < CORRELATION_WARN:
        out.append(f"the time alignment is uncertain: the motion features correlate at only {peak:.2f} at the best "
                   f"offset (below {CORRELATION_WARN}); check the offset, or give it (--time-offset)")
    if cond is not None and cond["weakest_sensitivity"] < SENSITIVITY_WARN:
        out.append(f"the motion is too small to determine the registration: moving "
                   f"{' / '.join(cond['weakest_direction']) or 'a combination of parameters'} by 1 mm or 1 deg "
                   f"changes the residual by only {cond['weakest_sensitivity']:.3f} mm RMS; turn G through larger "
                   f"angles about more axes, or give measured values (--registration)")
    if extent["rotation_from_mean_max_deg"] < 5.0 and cond is not None:
        out.append(f"G turned by at most {extent['rotation_from_mean_max_deg']:.1f} deg: the probe offset "
                   f"(probe_from_g) is hardly determined")
    if rec.frame_gaps:
        out.append(f"the tracker lost {rec.frame_gaps} samples; rows within {GAP_MARGIN_S:g} s of a gap are not "
                   f"compared")
    return out


def validate_tracker(robot_path: str, tracker_path: str, tracker_format: str, report_dir: str, *,
                     shape_path: str | None = None, input_path: str | None = None, units: str | None = None,
                     rate_hz: float | None = None, probe: str | None = None, time_offset_s: float | None = None,
                     registration_path: str | None = None, estimator: str = "direct",
                     calibration_path: str | None = None, trim_s: float = TRIM_S, threads: int = 0,
                     progress: Callable[[str, int, int | None], None] | None = None,
                     command: Sequence[str] | None = None, interpolate: bool = False, latency_ms: float = 0.0) -> dict:
    """Run the tracker validation and write the report into ``report_dir``; returns the report's dict.
    interpolate, latency_ms: with ``input_path``, the sensors' orientations at the rows' times (docs/timing.md).

    progress(stage, done, total) follows "reading", "alignment", "registration" and "figures".
    """
    from . import tracker_report

    target = Path(report_dir)
    hil._prepare_target(target, (robot_path, tracker_path, shape_path, input_path, registration_path,
                                 calibration_path), files=set(REPORT_FILES))
    robot = Robot.from_toml(robot_path)
    if interpolate and shape_path is not None:
        raise ValueError("--interpolate goes with --input (a SHAPE.csv is already computed)")
    if calibration_path is not None:
        if shape_path is not None:
            raise ValueError("--calibration goes with --input (a SHAPE.csv is already computed)")
        robot = robot.with_calibration(load_calibration(calibration_path, robot))  # the calibration stage
    if estimator != "direct":
        from ..estimators import make_estimator

        make_estimator(estimator, robot)  # an unknown name fails before any reading
    fixed = read_registration(registration_path) if registration_path is not None else None
    steps = hil.Steps(progress)
    rec = read_tracker(tracker_path, tracker_format, units=units, rate_hz=rate_hz, probe=probe)
    g, about = robot_g(robot, shape_path, input_path, estimator, threads, steps, interpolate, latency_ms)
    fit, alignment, comp = align_and_register(g, rec, time_offset_s, fixed, trim_s, steps)
    cond = conditioning(fit)
    extent = _motion_extent(comp)
    result = {
        "schema": SCHEMA,
        "snakesense_version": __version__,
        "command": list(command) if command is not None else None,
        "robot": {"file": str(robot_path), "name": robot.name, "modules": robot.modules,
                  "tool": {"xyz_mm": list(robot.tool.xyz_mm), "rpy_deg": list(robot.tool.rpy_deg)}},
        "inputs": {"snakesense": about, "calibration": calibration_path,
                   "tracker": {"file": str(tracker_path), "format": tracker_format, "units": rec.units,
                               "probe": rec.probe, "time_source": rec.time_source, "rate_hz": rec.rate_hz,
                               "samples": int(len(rec)), "samples_with_pose": int(rec.valid.sum()),
                               "skipped_lines": rec.skipped_lines, "lost_samples": rec.frame_gaps},
                   "registration": registration_path, "time_offset_s": time_offset_s},
        "frames": {"compared": int(len(comp.t_s)), "t_first_s": float(comp.t_s[0]), "t_last_s": float(comp.t_s[-1]),
                   "trim_s": trim_s, "tracker_gaps": len(alignment["gaps"]), "gap_margin_s": GAP_MARGIN_S},
        "time_offset_s": fit.offset_s,
        "clock_drift_ppm": fit.drift_ppm if alignment["drift_estimated"] else None,
        "time_alignment": {k: v for k, v in alignment.items() if k not in ("coarse", "gaps")}
        | {"t_ref_s": fit.t_ref_s, "model": "t_tracker = t_robot + time_offset_s + clock_drift_ppm * 1e-6 * "
                                            "(t_robot - t_ref_s)"},
        "registration": {"tracker_from_base": _pose_dict(fit.tracker_from_base),
                         "probe_from_g": _pose_dict(fit.probe_from_g),
                         "estimated": fixed is None, "residual": _residual_summary(fit),
                         "conditioning": cond, "motion": extent, "fit_evaluations": fit.iterations},
        "metrics": metrics(comp),
        "warnings": [],
        "figures": {},
    }
    result["warnings"] = _warnings(fit, alignment, cond, comp, rec, extent)
    steps.start("figures", len(tracker_report.FIGURES))
    target.parent.mkdir(parents=True, exist_ok=True)
    temp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent))
    try:
        result["figures"] = tracker_report.write_figures(temp, comp, result, alignment, fit, step=steps.update)
        with open(temp / "report.json", "w", encoding="utf-8") as f:
            json.dump(result, f, indent=1, allow_nan=False)
            f.write("\n")
        (temp / "report.html").write_text(tracker_report.html(result, temp), encoding="utf-8")
        os.chmod(temp, 0o777 & ~hil._umask())
        hil._commit(temp, target)
    except BaseException:
        shutil.rmtree(temp, ignore_errors=True)
        raise
    return result


def summary_lines(result: dict) -> list[str]:
    """A few lines for the terminal, like the paper's Section 4.2."""
    m, reg = result["metrics"], result["registration"]
    drift = result["clock_drift_ppm"]
    lines = [f"time offset {result['time_offset_s'] * 1000:+.1f} ms (tracker clock - robot clock)"
             + (f", clock drift {drift:+.1f} ppm" if drift is not None else "")
             + f"; registration residual {reg['residual']['position_rms_mm']:.3g} mm RMS, "
               f"{reg['residual']['rotation_rms_deg']:.3g} deg RMS"]
    parts = []
    for key in METRIC_KEYS:
        unit = "mm" if key.endswith("_mm") else "deg"
        name = key[2:].rsplit("_", 1)[0]
        parts.append(f"G_{name} {m[key]['mae']:.3g} {unit} at a range of {m[key]['range']:.1f} {unit}")
    lines.append("MAE " + ", ".join(parts))
    lines += [f"warning: {w}" for w in result["warnings"]]
    return lines


__all__ = ["Comparison", "Fit", "PoseSeries", "SCHEMA", "TrackerValidationError", "align_and_register",
           "coarse_offset", "fit_registration", "metrics", "motion_features", "robot_g", "summary_lines",
           "validate_tracker"]
