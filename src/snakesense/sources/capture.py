"""Captures: recording a source's raw frames or bytes, and converting a capture to ANGLES.csv
(the record and convert commands of snakesense.cli).

record:  a CAN source's raw frames -> a python-can log (.log candump -L, .asc, .blf, .trc;
         the writer is chosen by the suffix); a serial source's bytes -> a WT901 capture
         (.wt901); any bus-like object's frames (``open_bus``: the simulated network's,
         snakesense.sim.live.sim_bus) -> a python-can log. Stopped by SIGINT (Ctrl-C) or SIGTERM, or after ``seconds``: the writer
         is closed properly, so the file is complete and readable.
convert: a CAN log or WT901 capture -> ANGLES.csv (docs/formats.md), one row per frame of
         the FrameAssembler at ``rate_hz``, written atomically.
"""

from __future__ import annotations

import math
import re
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

from ..io.atomic import atomic_output
from ..io.canlog import CAN_LOG_SUFFIXES, CountingReader, can_log_messages
from ..io.csv import angles_header, format_csv_rows
from ..io.mcap import MCAP_SUFFIX
from ..io.wt901capture import WT901_SUFFIXES
from ..model import Robot
from . import open_source
from .assembler import DEFAULT_MAX_AGE_MS, Frame, FrameAssembler, frames
from .base import SourceError, any_robot, sensor_label
from .can import open_can_bus
from .replay import ReplaySource
from .serialport import SerialSource


def _strip_replay(path: str | Path) -> Path:
    text = str(path)
    return Path(text[len("replay:"):] if text.startswith("replay:") else text)


# ---- record ----

@dataclass
class RecordStats:
    frames: int = 0   # CAN frames written
    bytes: int = 0    # serial bytes written (serial sources)
    samples: int = 0  # decoded samples written (an MCAP output)
    seconds: float = 0.0
    counters: dict[str, int] = field(default_factory=dict)


def record(source: str, output: str | Path, *, seconds: float | None = None, robot: Robot | None = None,
           fast: bool = False, overwrite: bool = False, started: Callable[[], None] | None = None,
           stop: threading.Event | None = None, open_bus: Callable[[], Any] | None = None) -> RecordStats:
    """Record ``source`` to ``output`` until ``stop`` is set (the command line sets it on
    SIGINT/SIGTERM), ``seconds`` or the end of a replay.

    can:... and replay:LOG write the raw frames with python-can's Logger (by the output's
    suffix); serial:... writes a WT901 capture (.wt901); an ``.mcap`` output takes any source's
    decoded samples (snakesense.io.mcap; ``RecordStats.samples``). ``open_bus``, when given, opens what
    the frames come from instead of ``source``: an object with python-can's ``recv(timeout)``
    and ``shutdown()`` and an ``ended`` flag, opened once the output has been checked (how a
    ``sim:`` source is recorded: snakesense.sim.live.sim_bus; sources cannot import sim).
    ``started`` is called once the source is open and recording has begun.
    """
    import can

    output = Path(output)
    suffix = output.suffix.lower()
    scheme = source.partition(":")[0]
    if output.exists() and not overwrite:
        raise FileExistsError(17, "the output exists (record does not replace a capture; --overwrite does)",
                              str(output))
    if seconds is not None and not (math.isfinite(seconds) and seconds > 0):
        raise ValueError(f"seconds must be a positive number, got {seconds}")
    stop = stop if stop is not None else threading.Event()
    if suffix == MCAP_SUFFIX:
        return _record_mcap(source, output, seconds, robot or any_robot(), fast, started, stop, overwrite)
    if scheme == "serial":
        if suffix != ".wt901":
            raise ValueError(f"{output}: a serial source records a WT901 capture, name it *.wt901")
        return _record_serial(source, output, seconds, robot or any_robot(), started, stop)
    if suffix not in CAN_LOG_SUFFIXES:
        raise ValueError(f"{output}: a CAN recording is a python-can log: {', '.join(CAN_LOG_SUFFIXES)}")
    stats = RecordStats()
    if open_bus is not None:
        bus = open_bus()
        receive, close, ended = bus.recv, bus.shutdown, lambda: bus.ended
    elif scheme == "replay":
        path = _strip_replay(source)
        if path.suffix.lower() not in CAN_LOG_SUFFIXES:
            raise ValueError(f"{source}: record takes a CAN log replay ({', '.join(CAN_LOG_SUFFIXES)})")
        if path.resolve() == output.resolve():
            raise ValueError(f"{output}: the output would overwrite the input")
        if not path.is_file():
            raise FileNotFoundError(2, "capture file not found", str(path))
        messages = can_log_messages(path, CountingReader(open(path, "rb")), stats.counters)
        paced = _Paced(messages, fast)
        receive, ended = paced.recv, lambda: paced.ended
        close: Callable[[], None] = messages.close
    elif scheme == "can":
        bus = open_can_bus(source)
        receive, close, ended = bus.recv, bus.shutdown, lambda: False
    else:
        open_source(source, robot or any_robot()).close()  # the source's own error ("sim", unknown, ...)
        raise SourceError(f"{source!r}: record takes a can:, serial: or replay: source (or open_bus)")
    start = time.monotonic()
    deadline = math.inf if seconds is None else start + seconds
    try:
        logger = can.Logger(output)
    except BaseException:
        close()
        raise
    try:
        if started is not None:
            started()
        while not stop.is_set() and not ended():
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                break
            msg = receive(timeout=min(0.1, remaining))
            if msg is not None:
                logger.on_message_received(_writable(msg, suffix))
                stats.frames += 1
        live = scheme == "can" or (open_bus is not None and not fast)
        for _ in range(100_000 if live else 0):  # what the bus had received at the stop
            msg = receive(timeout=0.0)
            if msg is None:
                break
            logger.on_message_received(_writable(msg, suffix))
            stats.frames += 1
    finally:
        try:
            logger.stop()
        finally:
            close()
    stats.seconds = time.monotonic() - start
    return stats


def _record_mcap(source: str, output: Path, seconds: float | None, robot: Robot, fast: bool,
                 started: Callable[[], None] | None, stop: threading.Event, overwrite: bool) -> RecordStats:
    """Any source's decoded samples -> an MCAP file's /snakesense/samples (snakesense.io.mcap), one batch
    per read; the file is finished on every stop."""
    from ..io.mcap import McapLog

    stats = RecordStats()
    src = open_source(source, robot, fast=fast)
    start = time.monotonic()
    deadline = math.inf if seconds is None else start + seconds
    try:
        if overwrite and output.exists():
            output.unlink()
        log = McapLog(robot, output)
    except BaseException:
        src.close()
        raise
    try:
        if started is not None:
            started()
        while not stop.is_set() and not src.ended and time.monotonic() < deadline:
            batch = src.read(min(0.1, max(0.0, deadline - time.monotonic())))
            log.write_samples(batch)
            stats.samples += len(batch)
        stats.counters = dict(src.counters)
    finally:
        try:
            log.close()
        finally:
            src.close()
    stats.seconds = time.monotonic() - start
    return stats


_LOG_CHANNEL = re.compile(r"^[A-Za-z0-9_.-]+$")


def _writable(msg: Any, suffix: str) -> Any:
    """The message with a channel its log format can hold (else none: the writer's default).

    .log writes the channel as a word; .asc, .blf and .trc write a channel number, which
    python-can takes from the digits at the end of the name ("can0" -> 0).
    """
    from can.util import channel2int

    channel = msg.channel
    if channel is None or isinstance(channel, int) and 0 <= channel < 256:
        return msg
    if suffix == ".log":
        ok = isinstance(channel, str) and _LOG_CHANNEL.match(channel)
    else:
        number = channel2int(channel)
        ok = number is not None and 0 <= number < 256
    if not ok:
        msg.channel = None
    return msg


class _Paced:
    """A bus-like recv(timeout) over recorded messages, at their recorded pace or at once (fast)."""

    def __init__(self, messages: Iterator[Any], fast: bool):
        self.messages = messages
        self.fast = fast
        self.ended = False
        self._next: Any = None
        self._clock: tuple[float, float] | None = None  # (first timestamp, monotonic then)

    def recv(self, timeout: float) -> Any:
        if self._next is None:
            self._next = next(self.messages, None)
            if self._next is None:
                self.ended = True
                return None
        msg = self._next
        if not self.fast:
            if self._clock is None:
                self._clock = (msg.timestamp, time.monotonic())
            wait = (msg.timestamp - self._clock[0]) - (time.monotonic() - self._clock[1])
            if wait > timeout:
                time.sleep(timeout)
                return None
            if wait > 0:
                time.sleep(wait)
        self._next = None
        return msg


def _record_serial(source: str, output: Path, seconds: float | None, robot: Robot,
                   started: Callable[[], None] | None, stop: threading.Event) -> RecordStats:
    stats = RecordStats()
    start = time.monotonic()
    deadline = math.inf if seconds is None else start + seconds
    with SerialSource(source, robot, record_to=output) as src:
        if started is not None:
            started()
        while not stop.is_set() and time.monotonic() < deadline:
            src.read(min(0.1, max(0.0, deadline - time.monotonic())))
        stats.counters = dict(src.counters)
        stats.bytes = stats.counters.get("bytes_read", 0)
    stats.seconds = time.monotonic() - start
    return stats


# ---- convert ----

@dataclass
class ConvertStats:
    rows: int = 0
    frames: int = 0                 # frames assembled, rows + leading frames skipped
    skipped_leading: int = 0        # frames before every sensor had been heard
    stale_rows: int = 0             # rows with at least one stale sensor
    stale_per_sensor: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    drops: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    t_first_s: float = math.nan
    t_last_s: float = math.nan
    seconds: float = 0.0
    counters: dict[str, int] = field(default_factory=dict)


def convert(capture: str | Path, robot: Robot, output: str | Path, *, rate_hz: float = 100.0,
            max_age_ms: float = DEFAULT_MAX_AGE_MS, progress: Callable[[str, int, int | None], None] | None = None,
            chunk_rows: int = 4096) -> ConvertStats:
    """A CAN log or WT901 capture -> ANGLES.csv at ``rate_hz`` (written atomically).

    Rows start at the first frame in which every sensor has been heard; a stale sensor's
    row holds its last angles and is counted (stale_rows, stale_per_sensor).
    progress(stage, done, total) is called as the file is read: stage "bytes", bytes read of
    the file's size.
    """
    report = progress if progress is not None else (lambda stage, done, total: None)
    path = _strip_replay(capture)
    if path.suffix.lower() not in CAN_LOG_SUFFIXES + WT901_SUFFIXES + (MCAP_SUFFIX,):
        raise ValueError(f"{path}: convert takes a CAN log ({', '.join(CAN_LOG_SUFFIXES)}), a WT901 capture "
                         f"({', '.join(WT901_SUFFIXES)}) or an MCAP file ({MCAP_SUFFIX})")
    if Path(output).resolve() == path.resolve():
        raise ValueError(f"{output}: the output would overwrite the input")
    assembler = FrameAssembler(robot, rate_hz, max_age_ms)
    b = robot.sensor_count
    stats = ConvertStats(stale_per_sensor=np.zeros(b, dtype=np.int64))
    start = time.perf_counter()
    with ReplaySource(path, robot, fast=True) as source, atomic_output(output) as out:
        report("bytes", 0, source.bytes_total)
        out.write((",".join(angles_header(robot, ages=True)) + "\n").encode())
        rows = np.empty((chunk_rows, 1 + 4 * b))  # t_s, the angles, the ages
        k = 0
        last: Frame | None = None
        for frame in frames(source, assembler):
            last = frame
            stats.frames += 1
            if stats.rows == 0 and "missing" in frame.state:
                stats.skipped_leading += 1
                continue
            if frame.degraded:
                stats.stale_rows += 1
                stats.stale_per_sensor += np.fromiter((s != "ok" for s in frame.state), bool, b)
            if stats.rows == 0:
                stats.t_first_s = frame.t_s
            stats.t_last_s = frame.t_s
            rows[k, 0] = frame.t_s
            rows[k, 1:1 + 3 * b] = frame.euler_deg.reshape(-1)
            rows[k, 1 + 3 * b:] = frame.age_ms
            k += 1
            stats.rows += 1
            if k == chunk_rows:
                out.write(format_csv_rows(rows, trim_first_column=True))
                k = 0
                report("bytes", source.bytes_read, source.bytes_total)
        if k:
            out.write(format_csv_rows(rows[:k], trim_first_column=True))
        report("bytes", source.bytes_total, source.bytes_total)
        stats.counters = dict(source.counters)
        stats.drops = assembler.drops.copy()
        if stats.rows == 0:
            raise ValueError(_no_rows_message(path, robot, last, stats.counters))
    stats.seconds = time.perf_counter() - start
    return stats


def _no_rows_message(path: Path, robot: Robot, last: Frame | None, counters: dict[str, int]) -> str:
    used = ", ".join(f"{k} {v}" for k, v in counters.items() if v)
    if last is None:
        return f"{path}: no samples for the robot's sensors in the capture ({used or 'empty'})"
    never = [f"P{p} ({sensor_label(robot.sensors[p])})" for p, s in enumerate(last.state) if s == "missing"]
    return f"{path}: no rows: never heard from {', '.join(never)} ({used})"
