"""Joint trajectories for the virtual robot (docs/simulation.md, "Motions").

    t_s, joint_deg = make_motion(robot, "arbitrary", seconds=60, rate_hz=100, seed=1, still_s=2)

Kinds (all within +-robot.joint_limit_deg, deterministic for a seed):

- ``random``: every joint axis a sum of 5 sinusoids of random frequency (0.05-0.4 Hz),
  phase and weight; its peak amplitude is drawn in 40-85 % of the joint limit.
- ``sweep``: one joint axis at a time (j1 x, j1 y, j2 x, ...), the others at 0: one full
  sine period 0 -> +90 % of the limit -> 0 -> -90 % -> 0 per axis; ``seconds`` is shared
  equally between the 2n axes (5 s per axis for an endless motion). The seed is not used.
- ``arbitrary``: the paper's "arbitrary continuous movement" (Section 4): slow, irregular
  bends that cover the workspace. Poses are drawn every 1.5-4 s: a bend of random size
  (20-90 % of the limit) in a random direction, each module's share and direction varied;
  the motion between two poses is a smootherstep (zero velocity and acceleration at each
  pose), like a hand moving the robot from pose to pose.
- ``still``: every joint at 0, all platforms parallel to P0 (the calibration pose).
- ``csv``: a joint trajectory file with ``t_s`` and ``j1_x_deg, j1_y_deg, ..., jN_y_deg``
  (the joint columns of SHAPE.csv; other columns are ignored, so a SHAPE.csv or a truth file
  plays back), linearly interpolated; it starts at its first row.

``still_s > 0`` prepends the still pose for that long; the motion then fades in over its
first second (at most a quarter of it), so that it starts from the still pose smoothly.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from ..model import Robot

MOTION_KINDS = ("random", "sweep", "arbitrary", "still", "csv")
SWEEP_AMPLITUDE = 0.9          # of the joint limit
SWEEP_SEGMENT_S = 5.0          # per axis for an endless sweep
FADE_IN_S = 1.0                # after the still pose
RANDOM_COMPONENTS = 5
RANDOM_FREQUENCY_HZ = (0.05, 0.4)
RANDOM_AMPLITUDE = (0.4, 0.85)  # of the joint limit
ARBITRARY_HOLD_S = (1.5, 4.0)   # time between poses
ARBITRARY_BEND = (0.2, 0.9)     # of the joint limit
_ARBITRARY_BLOCK = 64           # poses drawn at a time for an endless motion


class MotionError(ValueError):
    """A motion cannot be made: a bad kind or a bad trajectory file (named with line and column)."""


def _smootherstep(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u * u * u * (u * (6.0 * u - 15.0) + 10.0)


class Motion:
    """A joint trajectory as a function of time: ``joint_deg(t_s)`` -> (T, n, 2) [theta_x, theta_y].

    duration_s: the length including the still pose, or None for an endless motion.
    """

    def __init__(self, robot: Robot, kind: str, duration_s: float | None, still_s: float):
        self.robot = robot
        self.kind = kind
        self.duration_s = duration_s
        self.still_s = float(still_s)
        self.n = robot.modules
        self.limit_deg = float(robot.joint_limit_deg)

    def _base(self, t_s: np.ndarray) -> np.ndarray:
        """The motion itself at times t_s >= 0 after the still pose."""
        raise NotImplementedError

    def joint_deg(self, t_s: Any) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        out = np.zeros((len(t), self.n, 2))
        rel = t - self.still_s
        moving = rel >= 0
        if moving.any():
            base = self._base(rel[moving])
            if self.still_s > 0:
                fade = FADE_IN_S if self.duration_s is None else min(FADE_IN_S, (self.duration_s - self.still_s) / 4)
                if fade > 0:
                    base = base * _smootherstep(rel[moving] / fade)[:, None, None]
            out[moving] = base
        return out

    def joint_deg_blocks(self, t_s: Any, block: int = 4096) -> np.ndarray:
        """``joint_deg(t_s)``, computed ``block`` times at a time (the same values: each time is on its
        own), so that the temporaries of a long t_s stay small."""
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        if len(t) <= block:
            return self.joint_deg(t)
        out = np.empty((len(t), self.n, 2))
        for first in range(0, len(t), block):
            out[first:first + block] = self.joint_deg(t[first:first + block])
        return out

    def __repr__(self) -> str:
        length = "endless" if self.duration_s is None else f"{self.duration_s:g} s"
        return f"<Motion {self.kind} of {self.n} modules, {length}>"


class _Still(Motion):
    def _base(self, t_s: np.ndarray) -> np.ndarray:
        return np.zeros((len(t_s), self.n, 2))


class _Random(Motion):
    def __init__(self, robot: Robot, duration_s: float | None, still_s: float, rng: np.random.Generator):
        super().__init__(robot, "random", duration_s, still_s)
        shape = (self.n, 2, RANDOM_COMPONENTS)
        self.frequency_hz = rng.uniform(*RANDOM_FREQUENCY_HZ, size=shape)
        self.phase_rad = rng.uniform(0.0, 2 * math.pi, size=shape)
        weights = rng.uniform(0.2, 1.0, size=shape)
        amplitude = rng.uniform(*RANDOM_AMPLITUDE, size=(self.n, 2)) * self.limit_deg
        self.weight_deg = weights / weights.sum(axis=-1, keepdims=True) * amplitude[..., None]  # sum = amplitude

    def _base(self, t_s: np.ndarray) -> np.ndarray:
        arg = 2 * math.pi * self.frequency_hz * t_s[:, None, None, None] + self.phase_rad
        return np.einsum("tjak,jak->tja", np.sin(arg), self.weight_deg)


class _Sweep(Motion):
    def __init__(self, robot: Robot, duration_s: float | None, still_s: float):
        super().__init__(robot, "sweep", duration_s, still_s)
        axes = 2 * self.n
        self.segment_s = SWEEP_SEGMENT_S if duration_s is None else (duration_s - still_s) / axes

    def _base(self, t_s: np.ndarray) -> np.ndarray:
        out = np.zeros((len(t_s), self.n, 2))
        if self.segment_s <= 0:
            return out
        segment = np.floor(t_s / self.segment_s).astype(np.int64)
        u = t_s / self.segment_s - segment
        axis = segment % (2 * self.n)  # endless: start again with j1 x
        values = SWEEP_AMPLITUDE * self.limit_deg * np.sin(2 * math.pi * u)
        out.reshape(len(t_s), -1)[np.arange(len(t_s)), axis] = values
        return out


class _Arbitrary(Motion):
    def __init__(self, robot: Robot, duration_s: float | None, still_s: float, rng: np.random.Generator):
        super().__init__(robot, "arbitrary", duration_s, still_s)
        self.rng = rng
        self.times_s = np.zeros(1)
        self.poses_deg = self._draw_poses(1)
        self._extend(0.0 if duration_s is None else duration_s - still_s)

    def _draw_poses(self, count: int) -> np.ndarray:
        rng, n, limit = self.rng, self.n, self.limit_deg
        size = rng.uniform(*ARBITRARY_BEND, size=(count, 1)) * limit
        direction = rng.uniform(0.0, 2 * math.pi, size=(count, 1))
        share = rng.uniform(0.5, 1.0, size=(count, n))
        angle = direction + rng.normal(0.0, 0.5, size=(count, n))
        pose = np.stack([size * share * np.cos(angle), size * share * np.sin(angle)], axis=-1)
        return np.clip(pose, -0.9 * limit, 0.9 * limit)

    def _extend(self, t_s: float) -> None:
        while self.times_s[-1] < t_s:
            holds = self.rng.uniform(*ARBITRARY_HOLD_S, size=_ARBITRARY_BLOCK)
            self.times_s = np.concatenate([self.times_s, self.times_s[-1] + np.cumsum(holds)])
            self.poses_deg = np.concatenate([self.poses_deg, self._draw_poses(_ARBITRARY_BLOCK)])

    def _base(self, t_s: np.ndarray) -> np.ndarray:
        self._extend(float(t_s.max()))
        k = np.clip(np.searchsorted(self.times_s, t_s, side="right") - 1, 0, len(self.times_s) - 2)
        u = (t_s - self.times_s[k]) / (self.times_s[k + 1] - self.times_s[k])
        s = _smootherstep(u)[:, None, None]
        return (1.0 - s) * self.poses_deg[k] + s * self.poses_deg[k + 1]


class _Csv(Motion):
    def __init__(self, robot: Robot, still_s: float, t_s: np.ndarray, joint_deg: np.ndarray, seconds: float | None):
        self.file_t_s = t_s - t_s[0]
        self.file_joint_deg = joint_deg
        length = float(self.file_t_s[-1]) if seconds is None else seconds
        super().__init__(robot, "csv", still_s + length, still_s)

    def _base(self, t_s: np.ndarray) -> np.ndarray:
        flat = self.file_joint_deg.reshape(len(self.file_t_s), -1)
        out = np.empty((len(t_s), flat.shape[1]))
        for c in range(flat.shape[1]):
            out[:, c] = np.interp(t_s, self.file_t_s, flat[:, c])
        return out.reshape(len(t_s), self.n, 2)


# ---- the joint trajectory CSV ----

def joint_columns(robot: Robot) -> list[str]:
    """j1_x_deg, j1_y_deg, ..., jN_y_deg: the joint columns of SHAPE.csv."""
    return [f"j{j}_{axis}_deg" for j in range(1, robot.modules + 1) for axis in "xy"]


def read_joint_csv(path: str | Path, robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """A joint trajectory CSV -> (t_s (T,), joint_deg (T, n, 2)).

    Columns ``t_s`` and ``j1_x_deg .. jN_y_deg`` in any order, others ignored; at least two
    rows; t_s strictly increasing; every angle finite and within +-robot.joint_limit_deg.
    Errors name the file, the line (the header is line 1) and the column.
    """
    path = str(path)
    try:
        with open(path, encoding="utf-8-sig") as f:
            lines = f.read().splitlines()
    except FileNotFoundError:
        raise MotionError(f"{path}: joint trajectory file not found") from None
    except IsADirectoryError:
        raise MotionError(f"{path}: is a directory, not a CSV file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise MotionError(f"{path}: cannot read: {getattr(e, 'strerror', None) or e}") from None
    if not lines or not lines[0].strip():
        raise MotionError(f"{path}:1: empty header; expected t_s,{','.join(joint_columns(robot)[:2])},...")
    header = [name.strip() for name in lines[0].split(",")]
    wanted = ["t_s"] + joint_columns(robot)
    index: dict[str, int] = {}
    for c, name in enumerate(header):
        if name in index and name in wanted:
            raise MotionError(f"{path}:1: column '{name}' appears twice (columns {index[name] + 1} and {c + 1})")
        index.setdefault(name, c)
    for name in wanted:
        if name not in index:
            extra = ""
            if name.startswith("j") and any(h.startswith(f"j{robot.modules + 1}_") for h in header):
                extra = f" (the file has more joints than robot '{robot.name}' with {robot.modules} modules)"
            raise MotionError(f"{path}:1: missing column '{name}'{extra}")
    extra_joints = [h for h in header if h.startswith(f"j{robot.modules + 1}_") and h.endswith("_deg")]
    if extra_joints:
        raise MotionError(f"{path}:1: column '{extra_joints[0]}': robot '{robot.name}' has only "
                          f"{robot.modules} modules")
    cols = [index[name] for name in wanted]
    limit = robot.joint_limit_deg
    rows, numbers = [], []
    for number, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        cells = line.split(",")
        if len(cells) != len(header):
            raise MotionError(f"{path}:{number}: the row has {len(cells)} cells, the header {len(header)}")
        row = []
        for name, c in zip(wanted, cols):
            cell = cells[c].strip()
            try:
                value = float(cell)
            except ValueError:
                value = None
            if value is None or not math.isfinite(value):
                what = "is empty; a number is expected" if not cell else "is not a finite number"
                raise MotionError(f"{path}:{number}: column '{name}' (column {c + 1}): {cell!r} {what}")
            if name != "t_s" and abs(value) > limit:
                raise MotionError(f"{path}:{number}: column '{name}' (column {c + 1}): {value:g} deg is beyond "
                                  f"the joint limit +-{limit:g} deg of robot '{robot.name}'")
            row.append(value)
        if rows and row[0] <= rows[-1][0]:
            raise MotionError(f"{path}:{number}: column 't_s' (column {cols[0] + 1}): {row[0]:g} does not come "
                              f"after {rows[-1][0]:g} on line {numbers[-1]}; t_s must increase")
        rows.append(row)
        numbers.append(number)
    if len(rows) < 2:
        raise MotionError(f"{path}: {len(rows)} data rows; a trajectory needs at least 2")
    table = np.array(rows)
    return table[:, 0].copy(), table[:, 1:].reshape(len(rows), robot.modules, 2).copy()


# ---- the factory ----

def motion_function(robot: Robot, kind: str, seed: int = 0, seconds: float | None = None, still_s: float = 0.0,
                    csv_path: str | Path | None = None) -> Motion:
    """A Motion of ``kind`` (module docstring): still_s of still pose, then ``seconds`` of motion
    (None: endless, or for "csv" the whole file)."""
    if kind not in MOTION_KINDS:
        raise MotionError(f"unknown motion {kind!r}; expected one of {', '.join(MOTION_KINDS)}")
    if seconds is not None and not (math.isfinite(seconds) and seconds > 0):
        raise MotionError(f"seconds must be a positive number, got {seconds!r}")
    if not (math.isfinite(still_s) and still_s >= 0):
        raise MotionError(f"still_s must be a number >= 0, got {still_s!r}")
    if (csv_path is None) != (kind != "csv"):
        raise MotionError("csv_path goes with the motion kind 'csv', and only with it")
    duration = None if seconds is None else still_s + seconds
    rng = np.random.default_rng(seed)
    if kind == "random":
        return _Random(robot, duration, still_s, rng)
    if kind == "sweep":
        return _Sweep(robot, duration, still_s)
    if kind == "arbitrary":
        return _Arbitrary(robot, duration, still_s, rng)
    if kind == "still":
        return _Still(robot, "still", duration, still_s)
    t_s, joint_deg = read_joint_csv(csv_path, robot)
    if seconds is not None and seconds > t_s[-1] - t_s[0] + 1e-9:
        raise MotionError(f"{csv_path}: the trajectory lasts {t_s[-1] - t_s[0]:g} s, less than the "
                          f"{seconds:g} s asked for")
    return _Csv(robot, still_s, t_s, joint_deg, seconds)


def time_grid(seconds: float, rate_hz: float) -> np.ndarray:
    """0, 1/rate_hz, ..., up to and including ``seconds`` (when it is a whole number of periods)."""
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise MotionError(f"rate_hz must be a positive number, got {rate_hz!r}")
    count = int(math.floor(seconds * rate_hz + 1e-9)) + 1
    return np.arange(count) / rate_hz


def make_motion(robot: Robot, kind: str, seconds: float | None, rate_hz: float, seed: int = 0,
                still_s: float = 0.0, csv_path: str | Path | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(t_s (T,), joint_deg (T, n, 2)) at ``rate_hz`` from 0 to still_s + seconds inclusive.

    seconds may be None only for "csv" (the whole file). Every angle is within
    +-robot.joint_limit_deg; the same arguments give the same arrays.
    """
    if seconds is None and kind != "csv":
        raise MotionError(f"motion {kind!r} needs seconds (only 'csv' can take its length from the file)")
    motion = motion_function(robot, kind, seed, seconds, still_s, csv_path)
    t_s = time_grid(motion.duration_s, rate_hz)
    joint_deg = motion.joint_deg(t_s)
    limit = robot.joint_limit_deg
    if np.abs(joint_deg).max(initial=0.0) > limit:  # cannot happen by construction; never return one
        raise AssertionError(f"motion {kind!r} left the joint limit +-{limit} deg")
    return t_s, joint_deg


__all__ = ["MOTION_KINDS", "Motion", "MotionError", "joint_columns", "make_motion", "motion_function",
           "read_joint_csv", "time_grid"]
