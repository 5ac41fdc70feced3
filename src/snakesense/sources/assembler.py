"""Frames of all n+1 sensor orientations at the pipeline's rate, from asynchronous samples.

    robot = snakesense.Robot.from_toml("robot.toml")
    with open_source("can:socketcan:can0", robot) as source:
        for frame in frames(source, FrameAssembler(robot, rate_hz=100)):
            if not frame.degraded:
                shape = robot.shape(frame.euler_deg)

Each frame holds every sensor's latest orientation and its age. A sensor whose latest
orientation is older than ``max_age_ms``, or whose node reports the sensor-timeout status
bit, is "stale": its last angles are still given, flagged; a sensor never heard from is
"missing" (angles NaN). A sample with STATUS_SENSOR_TIMEOUT is a node's timeout frame
(firmware/node/README.md): it sets the status only; its zero angles and repeated counter
are not a measurement. Gaps in the snakesense CAN sample counter (uint8, wrapping at 256)
of the Euler frames are counted as drops per sensor; a repeated counter is a duplicate,
not a drop (a gap of more than 255 samples cannot be seen in the counter).

A node that reboots starts its counter again at 0 (firmware/node/README.md): a counter that
comes back as 0 with a gap the time since the sensor's previous sample cannot explain (at its
mean sample interval) is a restart, counted in ``restarts``, not a gap of lost samples; so is
a timeout frame with the counter 255 (a node that has had no sample since it started) after
real samples. After a silence of more than 1260 sample periods (12.6 s at 100 Hz) the time
no longer tells the wrapped counter's gap apart: a restart then counts as drops.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Iterator, Sequence

import numpy as np

from ..model import Robot
from ..model.rotations import euler_deg_from_matrix, matrix_from_quaternion
from .base import STATUS_CHECKSUM_ERRORS, STATUS_SENSOR_TIMEOUT, Sample, Source

DEFAULT_MAX_AGE_MS = 50.0
STATES = ("ok", "stale", "missing")
_RATE_WINDOW_S = 0.5  # sample rates are counted over the last 0.5 .. 1 s
_MAX_REREADS = 3  # reads again when a read took over half a period (frames driver)
_INTERVAL_WEIGHT = 0.05  # the mean sample interval per sensor: an exponential mean of consecutive counters' times


@dataclass(frozen=True, slots=True)
class SensorSummary:
    """Health of one sensor at a frame.

    samples: orientation samples received; rate_hz: orientation samples per second over the
    last 0.5 to 1 s (NaN until then, and for a sensor never heard); drops / duplicates: counter gaps / repeats;
    checksum_flagged: samples whose status had STATUS_CHECKSUM_ERRORS; status: the latest
    status flags; restarts: the node's counter began again (a reboot, module docstring);
    timeout_frames: the node's timeout frames (its sensor silent).
    """

    platform: int
    state: str
    age_ms: float
    samples: int
    rate_hz: float
    drops: int
    duplicates: int
    checksum_flagged: int
    status: int
    restarts: int = 0
    timeout_frames: int = 0


class SensorSummaries(Sequence[SensorSummary]):
    """The SensorSummary of every sensor at one frame, made when first asked for (a frame's own
    snapshot of the counters: most frames are never asked, and the pipeline makes 100 a second)."""

    __slots__ = ("_state", "_age_ms", "_counters", "_rate", "_made")

    def __init__(self, state: tuple[str, ...], age_ms: np.ndarray, counters: np.ndarray, rate: np.ndarray):
        self._state, self._age_ms, self._counters, self._rate = state, age_ms, counters, rate
        self._made: tuple[SensorSummary, ...] | None = None

    def _all(self) -> tuple[SensorSummary, ...]:
        if self._made is None:
            samples, drops, duplicates, checksum, status, restarts, timeouts = self._counters.tolist()
            self._made = tuple(SensorSummary(p, *row) for p, row in enumerate(zip(
                self._state, self._age_ms.tolist(), samples, self._rate.tolist(), drops, duplicates, checksum, status,
                restarts, timeouts)))
        return self._made

    def __getitem__(self, index):  # type: ignore[override]
        return self._all()[index]

    def __len__(self) -> int:
        return len(self._state)

    def __iter__(self) -> Iterator[SensorSummary]:
        return iter(self._all())

    def __eq__(self, other: object) -> bool:
        return tuple(self) == (tuple(other) if isinstance(other, (tuple, SensorSummaries)) else other)

    def __repr__(self) -> str:
        return repr(self._all())


# the counters of FrameAssembler._counters, in this order (SensorSummary's fields)
_COUNTERS = ("samples", "drops", "duplicates", "checksum_flagged", "status", "restarts", "timeout_frames")
_STATE_CODES = np.array(STATES)


@dataclass(frozen=True, slots=True)
class Frame:
    """All n+1 sensor orientations at one tick.

    t_s        the frame's time on the source's clock
    seq        0, 1, 2, ... in the order built
    euler_deg  (n+1, 3) float64 roll, pitch, yaw of sensors P0..Pn (quaternions converted),
               NaN for a missing sensor
    age_ms     (n+1,) time since each sensor's latest orientation, NaN if missing
    state      per sensor: "ok", "stale" or "missing"
    drops      (n+1,) int64 counter gaps so far, per sensor
    status     (n+1,) uint8 latest status flags per sensor (sources.STATUS_*)
    degraded   True when any sensor is not "ok"
    sensors    a SensorSummary per sensor (a sequence; SensorSummaries, made when first read)
    tick       the tick of the frames driver it was built at (0, 1, ...: ticks skipped leave gaps);
               seq when built by hand
    """

    t_s: float
    seq: int
    euler_deg: np.ndarray
    age_ms: np.ndarray
    state: tuple[str, ...]
    drops: np.ndarray
    status: np.ndarray
    degraded: bool
    sensors: Sequence[SensorSummary]
    tick: int = 0


class FrameAssembler:
    """Keeps each sensor's latest sample and builds Frames from them (``add``, then ``frame``).

    rate_hz: the pipeline's frame rate (used by ``frames``); max_age_ms: a sensor whose
    latest orientation is older than this is stale. Also kept, for estimators: the latest
    angular rate (``gyro_dps``) and acceleration (``accel_g``) per sensor, NaN until heard.
    """

    def __init__(self, robot: Robot, rate_hz: float = 100.0, max_age_ms: float = DEFAULT_MAX_AGE_MS):
        if not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz must be a positive number, got {rate_hz!r}")
        if not (isinstance(max_age_ms, (int, float)) and max_age_ms > 0):
            raise ValueError(f"max_age_ms must be a positive number of milliseconds, got {max_age_ms!r}")
        self.robot = robot
        self.rate_hz = float(rate_hz)
        self.period_s = 1.0 / self.rate_hz
        self.max_age_ms = float(max_age_ms)
        b = robot.sensor_count
        self._orientation = np.full((b, 4), np.nan)  # euler in [:3] or a quaternion w, x, y, z
        self._is_quaternion = np.zeros(b, dtype=bool)
        self._t_last = np.full(b, np.nan)
        self._last_counter: list[int | None] = [None] * b
        self._t_counter = [math.nan] * b  # t_s of the sample with the last counter
        self._interval_s = [math.nan] * b  # mean time between consecutive counters
        # every per-sensor counter is a row of one array, so that a frame's snapshot is one copy
        self._counters = np.zeros((len(_COUNTERS), b), dtype=np.int64)
        (self.samples, self.drops, self.duplicates, self.checksum_flagged, self.status, self.restarts,
         self.timeout_frames) = self._counters
        self.gyro_dps = np.full((b, 3), np.nan)
        self.accel_g = np.full((b, 3), np.nan)
        self.samples_ignored = 0  # samples for a platform the robot does not have
        self.seq = 0
        self._rate_marks: list[tuple[float, np.ndarray]] = []  # (t_s, samples) snapshots, oldest first
        self._no_rate = np.full(b, np.nan)
        self._states: dict[bytes, tuple[str, ...]] = {}  # the state tuples met so far, by their codes

    def add(self, sample: Sample) -> None:
        """Take one sample (any order of sensors and kinds)."""
        p = sample.platform
        if not 0 <= p < len(self._t_last):
            self.samples_ignored += 1
            return
        kind = sample.kind
        if kind != "quaternion":  # snakesense quaternion frames carry no status
            self.status[p] = sample.status
            if sample.status & STATUS_CHECKSUM_ERRORS:
                self.checksum_flagged[p] += 1
            if sample.status & STATUS_SENSOR_TIMEOUT:  # a node's timeout frame: status only, no measurement
                self.timeout_frames[p] += 1
                if kind == "euler" and sample.counter == 0xFF and self._last_counter[p] not in (None, 0xFF):
                    self.restarts[p] += 1  # "no sample since I started": the node rebooted
                    self._last_counter[p] = 0xFF  # its first sample, 0, follows without a gap
                    self._t_counter[p] = math.nan  # and says nothing of the interval
                return
        if kind == "euler" or kind == "quaternion":
            v = sample.values
            if kind == "euler":
                self._orientation[p, :3] = v
                self._is_quaternion[p] = False
                counter = sample.counter
                if counter is not None:
                    last = self._last_counter[p]
                    if last is not None:
                        gap = (counter - last - 1) & 0xFF
                        if gap == 0:
                            dt = sample.t_s - self._t_counter[p]
                            mean = self._interval_s[p]
                            if dt == dt:  # a silence in between (timeout frames) counts as 4 intervals at most
                                self._interval_s[p] = dt if not mean > 0 else \
                                    mean + _INTERVAL_WEIGHT * (min(dt, 4.0 * mean) - mean)
                        elif gap == 0xFF:
                            self.duplicates[p] += 1
                        elif counter == 0 and self._restarted(p, gap, sample.t_s):
                            self.restarts[p] += 1
                        else:
                            self.drops[p] += gap
                    self._last_counter[p] = counter
                    self._t_counter[p] = sample.t_s
            else:
                self._orientation[p] = v
                self._is_quaternion[p] = True
            self._t_last[p] = sample.t_s
            self.samples[p] += 1
        elif kind == "gyro":
            self.gyro_dps[p] = sample.values
        elif kind == "accel":
            self.accel_g[p] = sample.values

    def _restarted(self, p: int, gap: int, t_s: float) -> bool:
        """Whether a counter of 0 after ``gap`` missing counters is a restart: the time since the
        previous counter, at the sensor's mean interval, would have lost a number of samples that
        differs from the gap (modulo 256) by more than 2 + 10 %."""
        interval = self._interval_s[p]
        elapsed = t_s - self._t_counter[p]
        if not (interval > 0 and elapsed == elapsed):
            return False
        lost = max(0.0, elapsed / interval - 1.0)
        tolerance = 2.0 + 0.1 * lost
        if tolerance >= 128:
            return False  # too long to tell: the counter has wrapped
        miss = (gap - round(lost)) % 256
        return min(miss, 256 - miss) > tolerance

    def add_many(self, samples: Iterable[Sample]) -> None:
        for s in samples:
            self.add(s)

    def frame(self, t_s: float, tick: int | None = None) -> Frame:
        """The frame at time ``t_s`` (on the source's clock) from what was added so far; ``tick``:
        the driver's tick number (default: seq)."""
        euler = self._orientation[:, :3].copy()
        q = self._is_quaternion
        if q.any():
            euler[q] = euler_deg_from_matrix(matrix_from_quaternion(self._orientation[q]))
        age_ms = (t_s - self._t_last) * 1000.0
        # 0 ok, 1 stale, 2 missing, per sensor; the tuple of names is made once per distinct pattern
        codes = np.where(age_ms != age_ms, 2, ((age_ms > self.max_age_ms) | ((self.status & STATUS_SENSOR_TIMEOUT) != 0))
                         ).astype(np.uint8)
        key = codes.tobytes()
        state = self._states.get(key)
        if state is None:
            state = self._states[key] = tuple(_STATE_CODES[codes].tolist())
        degraded = bool(codes.any())
        counters = self._counters.copy()
        rate = self._rates(t_s)
        frame = Frame(float(t_s), self.seq, euler, age_ms, state, counters[1], counters[4].astype(np.uint8), degraded,
                      SensorSummaries(state, age_ms, counters, rate), self.seq if tick is None else tick)
        self.seq += 1
        return frame

    def _rates(self, t_s: float) -> np.ndarray:
        marks = self._rate_marks
        if not marks or t_s - marks[-1][0] >= _RATE_WINDOW_S:
            marks.append((t_s, self.samples.copy()))
            del marks[:-2]
        if len(marks) < 2 or t_s <= marks[0][0]:
            return self._no_rate
        t0, n0 = marks[0]
        rate = (self.samples - n0) / (t_s - t0)
        rate[self.samples == 0] = np.nan  # never heard: no rate
        return rate


def frames(source: Source, assembler: FrameAssembler) -> Iterator[Frame]:
    """One Frame per tick of ``assembler.period_s`` from ``source``, until it ends or is closed.

    A live source (or a real-time replay) ticks on its clock (``source.now_s()``): the
    driver waits (``source.wait``) until the next tick, at most one period, then takes what
    arrived with ``source.read(0)``, so it wakes once per tick, not once per sample (the
    samples' t_s are their arrival times all the same); a read held up for more than half a
    period (a busy machine) is followed by another (up to 3), so that a frame holds what
    arrived by its time; ticks missed while the consumer was slow are skipped, not caught up. A frame's t_s is the time it was built. The first tick is
    the clock's start (a replay's first sample is a frame of its own), and samples that come
    after the last tick of a source that ends make a last frame: a replay's every sample is in
    some frame. A fast replay ticks on the recording's clock: ticks t0 + k * period (k = 0, 1,
    ...) from its first sample's t0, each frame holding the samples up to its tick, plus a last
    frame for samples after the last tick.
    """
    period = assembler.period_s
    if source.realtime:
        next_tick = None
        added = False  # samples taken since the last frame
        while not source.ended and not source.closed:
            now = source.now_s()
            if next_tick is None:
                if now != now:  # an empty replay has no clock
                    source.read(0.0)
                    continue
                # the first tick is the clock's start: what is there already (a replay's first
                # sample) is a frame at once, not folded into the next tick's
                first = source.read(0.0)
                assembler.add_many(first)
                now = source.now_s()
                next_tick, tick = now + period, 1
                if first:
                    yield assembler.frame(now, 0)
                continue
            source.wait(max(0.0, min(next_tick - now, period)))  # then all that arrived: one wake-up a tick
            before = source.now_s()
            for _ in range(_MAX_REREADS + 1):
                samples = source.read(0.0)
                if samples:
                    assembler.add_many(samples)
                    added = True
                now = source.now_s()
                if now - before <= 0.5 * period:
                    break
                # the read, or the thread after it, was held up (a busy machine): what came meanwhile is
                # taken too, so that the frame is as fresh as its time and no sensor looks stale for it
                before = now
            if now >= next_tick:
                yield assembler.frame(now, tick)
                added = False
                next_tick += period
                tick += 1
                if next_tick <= now:  # the consumer was slow: skip the ticks missed
                    missed = math.floor((now - next_tick) / period) + 1
                    next_tick += missed * period
                    tick += missed
        if added and not source.closed:  # the source ended between ticks: its last samples are a frame too
            yield assembler.frame(source.now_s(), tick)
        return
    t0 = None
    k = 0  # the next tick is t0 + k * period: the first is t0 itself (the first sample is a frame of its own)
    added = False
    while not source.ended and not source.closed:
        for s in source.read(period):
            if t0 is None:
                t0 = s.t_s
            while s.t_s > t0 + k * period:
                yield assembler.frame(t0 + k * period, k)
                k += 1
                added = False
            assembler.add(s)
            added = True
    if added and t0 is not None:
        yield assembler.frame(t0 + k * period, k)
