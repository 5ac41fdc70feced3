"""The input of a calibration or check: every sensor's orientation at every frame, from a file
(anything ``shape`` or ``convert`` reads) or from a live source for some seconds.

    rec = read_recording("angles.csv", robot)            # ANGLES.csv, a CAN log, a .wt901 capture
    rec = record_source("can:socketcan:can0", robot, seconds=3)
    still = rec.window(0.5, 3.0)                          # seconds from the first frame

Captures are assembled into frames like ``snakesense convert`` does (FrameAssembler at
``rate_hz``), starting at the first frame in which every sensor has been heard. A frame in
which a sensor is stale (no new orientation for ``max_age_ms``) keeps its last angles and is
marked in ``stale``. With ``interpolate`` every sensor's orientation is interpolated to the
frame's time from its samples before and after it (model.resample, docs/timing.md): the frames'
ages (an ANGLES.csv's si_age_ms columns) give each sample's time.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from ..io.csv import no_ages_message, read_angles
from ..model import Robot
from ..model.resample import align, quaternions_of
from ..model.rotations import euler_deg_from_matrix, matrix_from_euler_deg, matrix_from_quaternion, quaternion_from_matrix
from ..sources import DEFAULT_MAX_AGE_MS, FrameAssembler, Source, frames, open_source
from ..sources.base import sensor_label
from ..sources.replay import ReplaySource

Progress = Callable[[str, int, "int | None"], None]


@dataclass(frozen=True)
class Recording:
    """Frames of all n+1 sensors.

    t_s                (T,) the frames' times on the input's clock, increasing
    world_from_sensor  (T, n+1, 3, 3) each sensor's orientation as it reported it
    euler_deg          (T, n+1, 3) the WT901 angles as read, or None (an input of quaternions)
    stale              (T, n+1) bool: the sensor had no new orientation for max_age_ms at that frame
    source             what was read (a file or a source URI), for messages
    offset_s           seconds from the input's first frame to this recording's first frame
    """

    t_s: np.ndarray
    world_from_sensor: np.ndarray
    euler_deg: np.ndarray | None
    stale: np.ndarray
    source: str
    offset_s: float = 0.0

    def __len__(self) -> int:
        return len(self.t_s)

    @property
    def sensor_count(self) -> int:
        return self.world_from_sensor.shape[1]

    @property
    def seconds(self) -> float:
        """From the first frame to the last."""
        return float(self.t_s[-1] - self.t_s[0]) if len(self.t_s) else 0.0

    def window(self, start_s: float | None = None, end_s: float | None = None, what: str = "window") -> "Recording":
        """The frames from ``start_s`` to ``end_s`` (inclusive) seconds after the input's first frame
        (None: from the start, to the end). ValueError when no frame lies there."""
        if not len(self.t_s):
            raise ValueError(f"{self.source}: no frames")
        t0 = float(self.t_s[0]) - self.offset_s
        lo = -math.inf if start_s is None else t0 + start_s
        hi = math.inf if end_s is None else t0 + end_s
        keep = (self.t_s >= lo - 1e-9) & (self.t_s <= hi + 1e-9)
        if keep.sum() < 2:
            span = f"{_fmt(start_s, '0')}:{_fmt(end_s, 'end')}"
            raise ValueError(f"{self.source}: the {what} {span} s holds {int(keep.sum())} frames (the input has "
                             f"{len(self.t_s)} frames over {self.seconds:.3f} s from t_s {self.t_s[0]:.3f})")
        first = int(np.argmax(keep))
        return Recording(self.t_s[keep], self.world_from_sensor[keep],
                         None if self.euler_deg is None else self.euler_deg[keep], self.stale[keep], self.source,
                         float(self.t_s[first] - t0))

    def span_s(self) -> tuple[float, float]:
        """(first, last) frame in seconds from the input's first frame."""
        return (self.offset_s, self.offset_s + self.seconds)


def _fmt(v: float | None, default: str) -> str:
    return default if v is None else f"{v:g}"


def _from_euler(t_s: np.ndarray, euler: np.ndarray, stale: np.ndarray, source: str) -> Recording:
    euler = np.ascontiguousarray(euler, dtype=float)
    return Recording(np.asarray(t_s, dtype=float), matrix_from_euler_deg(euler), euler, stale, source)


def _interpolated(rec: Recording, age_ms: np.ndarray, latency_ms: float) -> Recording:
    """``rec`` with every sensor's orientation at the frames' times (model.resample.align)."""
    wxyz = quaternions_of(rec.euler_deg, "euler") if rec.euler_deg is not None else \
        quaternion_from_matrix(rec.world_from_sensor)
    aligned, _, _ = align(rec.t_s, wxyz, age_ms, latency_ms=latency_ms)
    m = matrix_from_quaternion(aligned)
    return Recording(rec.t_s, m, euler_deg_from_matrix(m), rec.stale, rec.source, rec.offset_s)


def read_recording(path: str | Path, robot: Robot, *, rate_hz: float = 100.0, max_age_ms: float = DEFAULT_MAX_AGE_MS,
                   progress: Progress | None = None, interpolate: bool = False, latency_ms: float = 0.0) -> Recording:
    """Every frame of a file: an ANGLES.csv (read as it is) or a capture (CAN log, .wt901, .bin;
    assembled at ``rate_hz``). ``replay:FILE`` is the same as FILE. Errors name the file.
    ``interpolate``: each sensor's orientation at the frames' times (module docstring; an ANGLES.csv
    needs its si_age_ms columns), ``latency_ms`` from a measurement to its arrival."""
    text = str(path)
    path = Path(text[len("replay:"):] if text.startswith("replay:") else text)
    report = progress if progress is not None else (lambda stage, done, total: None)
    if path.suffix.lower() == ".csv":
        times, angles, ages = [], [], []
        with read_angles(path, robot, ages=interpolate) as reader:
            if interpolate and not reader.has_ages:
                raise ValueError(no_ages_message(path, robot))
            report("rows", 0, reader.rows_total_estimate)
            for chunk in reader:
                times.append(chunk.t_s)
                angles.append(chunk.angles)
                ages.append(chunk.age_ms)
                report("rows", sum(map(len, times)), reader.rows_total_estimate)
            kind = reader.kind
        if not times:
            raise ValueError(f"{path}: no rows")
        t_s, a = np.concatenate(times), np.concatenate(angles)
        if np.any(np.diff(t_s) <= 0):
            k = int(np.argmax(np.diff(t_s) <= 0)) + 1
            raise ValueError(f"{path}: t_s does not increase at row {k + 1} ({t_s[k - 1]:g} then {t_s[k]:g})")
        stale = np.zeros(a.shape[:2], dtype=bool)
        rec = _from_euler(t_s, a, stale, str(path)) if kind == "euler" else \
            Recording(t_s, matrix_from_quaternion(a), None, stale, str(path))
        return _interpolated(rec, np.concatenate(ages), latency_ms) if interpolate else rec
    with ReplaySource(path, robot, fast=True) as source:
        rec, age_ms = _collect(source, robot, rate_hz, max_age_ms, None, None, lambda: report(
            "bytes", source.bytes_read, source.bytes_total), str(path))
    return _interpolated(rec, age_ms, latency_ms) if interpolate else rec


def record_source(source: str | Source, robot: Robot, seconds: float, *, rate_hz: float = 100.0,
                  max_age_ms: float = DEFAULT_MAX_AGE_MS, stop: threading.Event | None = None,
                  progress: Progress | None = None, interpolate: bool = False, latency_ms: float = 0.0) -> Recording:
    """``seconds`` of frames from a live source (a URI, or an open Source, closed at the end),
    counted from the first frame in which every sensor has been heard; ``stop`` ends it early.
    progress(stage "seconds", done, total) in whole seconds. ``interpolate``, ``latency_ms``: as
    read_recording's."""
    if not (math.isfinite(seconds) and seconds > 0):
        raise ValueError(f"seconds must be a positive number, got {seconds}")
    src = open_source(source, robot) if isinstance(source, str) else source
    report = progress if progress is not None else (lambda stage, done, total: None)
    try:
        rec, age_ms = _collect(src, robot, rate_hz, max_age_ms, seconds, stop,
                               None, src.uri, lambda done: report("seconds", int(done), int(math.ceil(seconds))))
    finally:
        src.close()
    return _interpolated(rec, age_ms, latency_ms) if interpolate else rec


def _collect(source: Source, robot: Robot, rate_hz: float, max_age_ms: float, seconds: float | None,
             stop: threading.Event | None, tick: Callable[[], None] | None, name: str,
             elapsed: Callable[[float], None] | None = None) -> tuple[Recording, np.ndarray]:
    assembler = FrameAssembler(robot, rate_hz, max_age_ms)
    b = robot.sensor_count
    t_s: list[float] = []
    euler: list[np.ndarray] = []
    ages: list[np.ndarray] = []
    stale: list[np.ndarray] = []
    last = None
    wall_start = time.monotonic()
    for k, frame in enumerate(frames(source, assembler)):
        last = frame
        if "missing" not in frame.state or t_s:
            if "missing" in frame.state:
                lost = [p for p, s in enumerate(frame.state) if s == "missing"]
                raise ValueError(f"{name}: sensor P{lost[0]} went missing at t_s {frame.t_s:.3f}")
            t_s.append(frame.t_s)
            euler.append(frame.euler_deg)
            ages.append(frame.age_ms)
            stale.append(np.fromiter((s != "ok" for s in frame.state), bool, b))
        if tick is not None and k % 1024 == 0:
            tick()
        if seconds is not None and t_s:
            done = t_s[-1] - t_s[0]
            if elapsed is not None and k % 10 == 0:
                elapsed(done)
            if done >= seconds:
                break
        if stop is not None and stop.is_set():
            break
        if seconds is not None and not t_s and time.monotonic() - wall_start > seconds + 10.0:
            break
    if tick is not None:
        tick()
    if not t_s:
        if last is None:
            raise ValueError(f"{name}: no samples for the robot's sensors")
        never = [f"P{p} ({sensor_label(robot.sensors[p])})" for p, s in enumerate(last.state) if s == "missing"]
        raise ValueError(f"{name}: never heard from {', '.join(never)}")
    return _from_euler(np.array(t_s), np.stack(euler), np.stack(stale), name), np.stack(ages)


def parse_span(text: str, what: str = "window") -> tuple[float | None, float | None]:
    """'START:END' seconds ('1.5:3', ':3', '2:'): (start, end), None where left out. ValueError otherwise."""
    start, sep, end = text.partition(":")
    try:
        lo = float(start) if start.strip() else None
        hi = float(end) if end.strip() else None
    except ValueError:
        lo = hi = math.nan
    if not sep or any(v is not None and not math.isfinite(v) for v in (lo, hi)) or (
            lo is not None and hi is not None and hi <= lo) or any(v is not None and v < 0 for v in (lo, hi)):
        raise ValueError(f"{what} must be START:END in seconds from the input's first frame, START < END, "
                         f"either may be left out (e.g. 0.5:3, :3, 10:), got {text!r}")
    return lo, hi


__all__ = ["Recording", "parse_span", "read_recording", "record_source"]
