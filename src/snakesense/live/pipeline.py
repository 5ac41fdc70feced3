"""The live pipeline: source -> frame assembler -> calibration -> estimator -> outputs.

    robot = Robot.from_toml("robot.toml")
    with open_source("can:socketcan:can0", robot) as source:
        pipeline = Pipeline(robot, source, rate_hz=100, outputs=[Recorder(robot, "run1")])
        stats = pipeline.run(stop=threading.Event(), seconds=60)

Every period (``rate_hz``) the frames driver (snakesense.sources.assembler.frames) hands over the
latest orientation of every sensor; the estimator turns it into joint angles and poses in
a preallocated Shape; each output's ``on_result`` gets the Result. Per cycle the pipeline
measures the latency from the newest sample's arrival to the result being ready, counts
overruns (a cycle whose work took longer than a period) and the ticks skipped because of
them (the driver skips missed ticks: nothing queues). A stale or missing sensor makes the
frame degraded, never stops the run; a missing sensor's joints and the poses that depend
on it are NaN (the other joints and the poses below it are still computed).

Outputs must copy what they keep: the Shape is reused by the next cycle.
"""

from __future__ import annotations

import collections
import math
import queue
import threading
import time
from concurrent.futures import Future
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Protocol

import numpy as np

from ..calibration.live import DEFAULT_SECONDS, LiveCalibration
from ..estimators import make_estimator
from ..model import Robot, Shape
from ..model.calibration import Calibration
from ..sources import DEFAULT_MAX_AGE_MS, Frame, FrameAssembler, Source, frames
from .recorder import Recorder, new_recording_dir

DEFAULT_RATE_HZ = 100.0
FALLING_BEHIND_WINDOW_S = 5.0  # "falling behind": over the last 5 s (live), or the whole run (summary),
FALLING_BEHIND_SHARE = 0.01    # overruns and skipped ticks were at least 1 % of the ticks


# ---- results and statistics ----

@dataclass(slots=True)
class Result:
    """One cycle's output.

    frame        the assembler's Frame (t_s on the source's clock, sensor states, ages)
    shape        the estimate (a buffer reused by the next cycle: copy what you keep)
    latency_ms   newest sample's arrival -> result ready (realtime sources, on the source's
                 clock); for a fast replay, frame handed over -> result ready. NaN when no
                 sensor has been heard yet
    ready_s      time.monotonic() when the result was ready (outputs add their own delay)
    recording    whether a Recorder is attached
    calibration  while a live calibration collects frames, its progress (state, done_s, total_s)
    run_s        seconds since the run started, on the source's clock (the frame's t_s less the
                 source's time when the pipeline started; for a fast replay, its first frame's)
    health       the estimator's health figures of this frame (the chain's ChainHealth, reused by
                 the next cycle like the shape), or None (direct)
    """

    frame: Frame
    shape: Shape
    latency_ms: float
    ready_s: float
    recording: bool = False
    calibration: dict | None = None
    run_s: float = math.nan
    health: Any = None


class Window:
    """The last ``size`` values of a series (a ring buffer) and their percentiles."""

    def __init__(self, size: int = 4096):
        self._values = np.full(size, np.nan)
        self._next = 0
        self.count = 0  # values added in all

    def add(self, value: float) -> None:
        if value == value:
            self._values[self._next] = value
            self._next = (self._next + 1) % len(self._values)
            self.count += 1

    def values(self) -> np.ndarray:
        v = self._values
        return v[~np.isnan(v)]

    def percentiles(self, q: Iterable[float] = (50.0, 99.0)) -> list[float]:
        v = self.values()
        q = list(q)
        return np.percentile(v, q).tolist() if len(v) else [math.nan] * len(q)

    def clear(self) -> None:
        self._values[:] = np.nan
        self._next = 0
        self.count = 0


@dataclass
class PipelineStats:
    """What a run did. latency: arrival -> result (ms) of the last cycles; cycle: the work of a cycle (ms)."""

    frames: int = 0
    degraded: int = 0          # frames with a stale or missing sensor
    overruns: int = 0          # cycles whose work took longer than a period
    skipped: int = 0           # ticks the driver skipped (a slow cycle or source) since the first frame
    started_s: float = math.nan
    period_s: float = math.nan  # the pipeline's period
    first_frame_s: float = math.nan  # time.monotonic() of the first and the last result
    last_frame_s: float = math.nan
    seconds: float = 0.0
    ended: str = ""            # why the run stopped: "source ended", "stopped", "seconds", "error"
    latency_ms: Window = field(default_factory=Window)
    cycle_ms: Window = field(default_factory=Window)
    frame_times_s: Window = field(default_factory=lambda: Window(256))  # monotonic time of each frame
    behind: collections.deque = field(default_factory=collections.deque)  # (monotonic, overruns + ticks skipped)

    def note_behind(self, now_s: float, events: int) -> None:
        """Count overruns or skipped ticks at now_s (for falling_behind; kept for its window only)."""
        self.behind.append((now_s, events))
        while self.behind and self.behind[0][0] < now_s - FALLING_BEHIND_WINDOW_S:
            self.behind.popleft()

    def falling_behind(self, now_s: float | None = None) -> bool:
        """Whether the machine does not keep up: overruns and skipped ticks in the last 5 s were
        at least 1 % of its ticks (a lone late tick is not falling behind)."""
        now_s = time.monotonic() if now_s is None else now_s
        events = sum(k for t, k in self.behind if t >= now_s - FALLING_BEHIND_WINDOW_S)
        return events > 0 and events >= FALLING_BEHIND_SHARE * FALLING_BEHIND_WINDOW_S / self.period_s

    def fell_behind(self) -> bool:
        """Whether the run as a whole did not keep up: overruns and skipped ticks >= 1 % of its ticks."""
        events = self.overruns + self.skipped
        return events > 0 and events >= FALLING_BEHIND_SHARE * (self.frames + self.skipped)

    def mean_rate_hz(self) -> float:
        """Frames per second from the first frame to the last."""
        span = self.last_frame_s - self.first_frame_s
        return (self.frames - 1) / span if self.frames > 1 and span > 0 else math.nan

    def rate_hz(self) -> float:
        """Frames per second over the last ~2.5 s (the last 256 frames)."""
        t = self.frame_times_s.values()
        if len(t) < 2:
            return math.nan
        t = np.sort(t)
        t = t[t >= t[-1] - 2.5]
        return (len(t) - 1) / (t[-1] - t[0]) if len(t) > 1 and t[-1] > t[0] else math.nan


class Output(Protocol):
    def on_result(self, result: Result) -> None: ...
    def close(self) -> None: ...


# ---- the pipeline ----

class Pipeline:
    """Runs the stages at ``rate_hz`` until stopped (see the module docstring).

    estimator, estimator_options: the estimator's name (snakesense.estimators.ESTIMATORS) and keyword
    arguments (the chain's; None values left out).
    outputs: objects with ``on_result(Result)`` and ``close()``, called in order every cycle.
    record_root: where ``record on`` commands without a directory create recordings.
    calibration: a calibration file (or Calibration) applied to the robot's sensor mountings.
    Commands (``submit``, thread-safe; the server's control messages): {"cmd": "record",
    "on": bool} and {"cmd": "calibrate", "seconds": S, "level_base": bool}; they run in the
    pipeline's thread between cycles. A calibration collects S seconds of frames (the robot
    held still in the reference pose) and replies when done: the file is written next to the
    recording (into it while recording, else into record_root) and applied at once; outputs
    with ``set_robot`` are told the calibrated robot.
    """

    MAX_PENDING_COMMANDS = 64

    def __init__(self, robot: Robot, source: Source, *, rate_hz: float = DEFAULT_RATE_HZ,
                 max_age_ms: float = DEFAULT_MAX_AGE_MS, estimator: str = "direct",
                 calibration: str | Path | None = None, outputs: Iterable[Any] = (),
                 record_root: str | Path = ".", estimator_options: dict[str, Any] | None = None) -> None:
        self.robot = robot
        self.source = source
        self.assembler = FrameAssembler(robot, rate_hz, max_age_ms)
        self.period_s = self.assembler.period_s
        if calibration is not None:
            robot = self.robot = robot.with_calibration(calibration)
        self.calibration: Calibration | str | Path | None = calibration
        self.estimator_name = estimator
        self.estimator_options = dict(estimator_options or {})
        self.estimator = make_estimator(estimator, robot, **self.estimator_options)
        self.calibrating: tuple[LiveCalibration, Future] | None = None
        self.outputs = list(outputs)
        self.recorder: Recorder | None = None
        self.last_recording: Recorder | None = None
        self.record_root = Path(record_root)
        self.stats = PipelineStats()
        self.last: Result | None = None
        self._shape = robot.empty_shape()
        self._commands: queue.Queue[tuple[dict, Future]] = queue.Queue(self.MAX_PENDING_COMMANDS)
        np.percentile(np.zeros(2), [50.0, 99.0])  # numpy's first percentile costs milliseconds: not in a cycle

    # ---- recording ----

    def start_recording(self, directory: str | Path | None = None) -> Recorder:
        if self.recorder is not None:
            raise RuntimeError(f"already recording to {self.recorder.directory}")
        self.recorder = Recorder(self.robot, directory if directory is not None else new_recording_dir(self.record_root),
                                 chain=self.estimator.health is not None)
        return self.recorder

    def stop_recording(self) -> Recorder | None:
        recorder, self.recorder = self.recorder, None
        if recorder is not None:
            recorder.close()
            self.last_recording = recorder
        return recorder

    # ---- commands from other threads ----

    def submit(self, command: dict) -> Future:
        """Queue a command for the pipeline's thread; the Future gets the reply dict."""
        future: Future = Future()
        try:
            self._commands.put_nowait((command, future))
        except queue.Full:
            future.set_result({"ok": False, "error": "too many commands pending"})
        return future

    def handle_commands(self, source_ended: bool = False) -> None:
        while True:
            try:
                command, future = self._commands.get_nowait()
            except queue.Empty:
                return
            try:
                reply = self._command(command, source_ended, future)
            except (OSError, ValueError, RuntimeError) as e:
                reply = {"ok": False, "error": str(e)}
            if reply is not None and not future.done():
                future.set_result(reply)

    def _command(self, command: dict, source_ended: bool, future: Future) -> dict | None:
        if command.get("cmd") == "calibrate":
            return self._start_calibration(command, source_ended, future)
        if command.get("cmd") != "record":
            return {"ok": False, "error": f"the pipeline has no command {command.get('cmd')!r}"}
        on = command.get("on")
        if not isinstance(on, bool):
            return {"ok": False, "error": 'record needs "on": true or false'}
        if on:
            if self.recorder is not None:
                return {"ok": True, "recording": True, "dir": str(self.recorder.directory.resolve())}
            if source_ended:
                return {"ok": False, "recording": False, "error": "the source has ended: nothing to record"}
            recorder = self.start_recording()
            return {"ok": True, "recording": True, "dir": str(recorder.directory.resolve())}
        recorder = self.stop_recording()
        if recorder is None:
            return {"ok": True, "recording": False}
        return {"ok": True, "recording": False, "dir": str(recorder.directory.resolve()), "rows": recorder.rows}

    # ---- live calibration ----

    def _start_calibration(self, command: dict, source_ended: bool, future: Future) -> dict | None:
        if self.calibrating is not None:
            return {"ok": False, "error": "a calibration is already running: hold still"}
        if source_ended:
            return {"ok": False, "error": "the source has ended: nothing to calibrate from"}
        level_base = command.get("level_base", False)
        if not isinstance(level_base, bool):
            return {"ok": False, "error": '"level_base" must be true or false'}
        collector = LiveCalibration(self.robot, command.get("seconds", DEFAULT_SECONDS), self.assembler.rate_hz,
                                    level_base=level_base, source=f"live calibration from {self.source.uri}")
        self.calibrating = (collector, future)
        return None  # the reply comes when the frames are in

    def _calibration_step(self, frame: Frame) -> None:
        collector, future = self.calibrating
        if not collector.add(frame):
            return
        self.calibrating = None
        recorder = self.recorder or self.last_recording
        directory = recorder.directory if recorder is not None else self.record_root
        try:
            outcome = collector.finish(directory)
        except (OSError, ValueError) as e:
            outcome = None
            reply = {"ok": False, "error": str(e)}
        else:
            reply = outcome.reply
        if outcome is not None and outcome.robot is not None:
            self.set_robot(outcome.robot)
            self.calibration = outcome.path
        if not future.done():
            future.set_result(reply)

    def set_robot(self, robot: Robot) -> None:
        """Use ``robot`` (e.g. newly calibrated mountings) from the next frame on, and tell the outputs."""
        self.robot = robot
        self.estimator = make_estimator(self.estimator_name, robot, **self.estimator_options)
        for output in self.outputs:
            if hasattr(output, "set_robot"):
                output.set_robot(robot)

    def _cancel_calibration(self, why: str) -> None:
        if self.calibrating is not None:
            _, future = self.calibrating
            self.calibrating = None
            if not future.done():
                future.set_result({"ok": False, "error": why})

    # ---- the loop ----

    def run(self, stop: threading.Event | None = None, seconds: float | None = None) -> PipelineStats:
        """Cycle until the source ends, ``stop`` is set or ``seconds`` have passed.

        The outputs (and a recording) are flushed but not closed: ``close`` does that, so that
        a server can go on showing the last frame.
        """
        stats, source, period = self.stats, self.source, self.period_s
        stats.period_s = period
        realtime = source.realtime
        shape, outputs = self._shape, self.outputs
        start = time.monotonic()
        stats.started_s = start
        run_t0 = source.now_s() if realtime else math.nan  # the run's start on the source's clock
        deadline = math.inf if seconds is None else start + seconds
        first_tick = None
        driver = frames(source, self.assembler)
        stats.ended = "source ended"
        try:
            for frame in driver:
                t0 = time.perf_counter()
                # the calibration stage: the sensors' mountings, applied by the estimator's robot
                self.estimator.estimate(frame, shape)
                newest_age_ms = _newest_age_ms(frame.age_ms)
                if realtime:
                    latency_ms = (source.now_s() - frame.t_s) * 1000.0 + newest_age_ms
                else:
                    latency_ms = (time.perf_counter() - t0) * 1000.0 if newest_age_ms == newest_age_ms else math.nan
                ready = time.monotonic()
                if run_t0 != run_t0:  # a fast replay (or a live source whose clock had not started)
                    run_t0 = frame.t_s
                calibrating = self.calibrating
                result = Result(frame, shape, latency_ms, ready, self.recorder is not None,
                                None if calibrating is None else calibrating[0].progress, frame.t_s - run_t0,
                                self.estimator.health)
                self.last = result
                for output in outputs:
                    output.on_result(result)
                if self.recorder is not None:
                    self.recorder.on_result(result)
                stats.frames += 1
                stats.degraded += frame.degraded
                stats.latency_ms.add(latency_ms)
                stats.frame_times_s.add(ready)
                if stats.frames == 1:
                    stats.first_frame_s = ready
                stats.last_frame_s = ready
                if realtime:  # ticks of the driver since the first frame, less the frames given
                    if first_tick is None:
                        first_tick = frame.tick
                    skipped = frame.tick - first_tick + 1 - stats.frames
                    if skipped > stats.skipped:
                        stats.note_behind(ready, skipped - stats.skipped)
                        stats.skipped = skipped
                if calibrating is not None:
                    self._calibration_step(frame)
                if not self._commands.empty():
                    self.handle_commands()
                cycle_s = time.perf_counter() - t0
                stats.cycle_ms.add(cycle_s * 1000.0)
                if cycle_s > period:
                    stats.overruns += 1
                    stats.note_behind(ready, 1)
                if stop is not None and stop.is_set():
                    stats.ended = "stopped"
                    break
                if ready >= deadline:
                    stats.ended = "seconds"
                    break
        except BaseException:
            stats.ended = "error"
            raise
        finally:
            driver.close()
            self._cancel_calibration(f"the run stopped ({stats.ended}) before the calibration was complete")
            stats.seconds = time.monotonic() - start
            if self.recorder is not None:
                self.recorder.flush()
        return stats

    def close(self) -> None:
        """Close the recording and the outputs (each once; errors of one do not skip the others)."""
        errors: list[BaseException] = []
        for close in [self.stop_recording] + [o.close for o in self.outputs]:
            try:
                close()
            except Exception as e:  # noqa: BLE001 - close every output, then report the first error
                errors.append(e)
        self.outputs = []
        if errors:
            raise errors[0]


def _newest_age_ms(age_ms: np.ndarray) -> float:
    """The smallest age (the newest sample), NaN when no sensor was heard."""
    return float(np.fmin.reduce(age_ms))
