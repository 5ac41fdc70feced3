"""What the record, convert and sensors commands do (snakesense.cli wires them to arguments).

record:  a CAN source's raw frames -> a python-can log (.log candump -L, .asc, .blf, .trc;
         the writer is chosen by the suffix); a serial source's bytes -> a WT901 capture
         (.wt901). Stopped by SIGINT (Ctrl-C) or SIGTERM, or after ``seconds``: the writer
         is closed properly, so the file is complete and readable.
convert: a CAN log or WT901 capture -> ANGLES.csv (docs/formats.md), one row per frame of
         the FrameAssembler at ``rate_hz``, written atomically.
sensors: a table of every sensor's state, rate, age, drops and checksum errors.
"""

from __future__ import annotations

import contextlib
import math
import re
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, TextIO

import numpy as np

from . import _core
from .assembler import DEFAULT_MAX_AGE_MS, Frame, FrameAssembler, frames
from .csvio import angles_header, atomic_output, format_csv_rows
from .robot import Robot
from .sources import (CAN_LOG_SUFFIXES, STATUS_NAMES, WT901_SUFFIXES, ReplaySource, Source, SourceError,
                      _can_log_messages, _CountingReader, open_can_bus, open_source, sensor_label)


def any_robot() -> Robot:
    """The robot assumed without a robot file: the most sensors, sensor i = CAN node i on Pi."""
    return Robot(modules=_core.MAX_MODULES - 1)  # 64 sensors: nodes 0..63


def _strip_replay(path: str | Path) -> Path:
    text = str(path)
    return Path(text[len("replay:"):] if text.startswith("replay:") else text)


# ---- record ----

@contextlib.contextmanager
def stop_on_signals() -> Iterator[threading.Event]:
    """An Event set by SIGINT or SIGTERM while inside (main thread only; elsewhere never set).

    After the first signal the default handlers are back, so a second Ctrl-C interrupts.
    """
    stop = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return
    previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}

    def handler(signum: int, frame: Any) -> None:
        # Not stop.set() here: the signal may interrupt the main thread inside stop.wait() while it
        # holds the Event's lock, and set() would then deadlock on it. Another thread waits its turn.
        threading.Thread(target=stop.set, name="snakesense-stop", daemon=True).start()
        for s, h in previous.items():
            signal.signal(s, h)

    for s in previous:
        signal.signal(s, handler)
    try:
        yield stop
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


@dataclass
class RecordStats:
    frames: int = 0   # CAN frames written
    bytes: int = 0    # serial bytes written (serial sources)
    seconds: float = 0.0
    counters: dict[str, int] = field(default_factory=dict)


def record(source: str, output: str | Path, *, seconds: float | None = None, robot: Robot | None = None,
           fast: bool = False, overwrite: bool = False, started: Callable[[], None] | None = None) -> RecordStats:
    """Record ``source`` to ``output`` until SIGINT/SIGTERM, ``seconds`` or the end of a replay.

    can:... and replay:LOG write the raw frames with python-can's Logger (by the output's
    suffix); serial:... writes a WT901 capture (.wt901). ``started`` is called once the
    source is open and recording has begun.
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
    if scheme == "serial":
        if suffix != ".wt901":
            raise ValueError(f"{output}: a serial source records a WT901 capture, name it *.wt901")
        return _record_serial(source, output, seconds, robot or any_robot(), started)
    if suffix not in CAN_LOG_SUFFIXES:
        raise ValueError(f"{output}: a CAN recording is a python-can log: {', '.join(CAN_LOG_SUFFIXES)}")
    stats = RecordStats()
    if scheme == "replay":
        path = _strip_replay(source)
        if path.suffix.lower() not in CAN_LOG_SUFFIXES:
            raise ValueError(f"{source}: record takes a CAN log replay ({', '.join(CAN_LOG_SUFFIXES)})")
        if path.resolve() == output.resolve():
            raise ValueError(f"{output}: the output would overwrite the input")
        if not path.is_file():
            raise FileNotFoundError(2, "capture file not found", str(path))
        messages = _can_log_messages(path, _CountingReader(open(path, "rb")), stats.counters)
        paced = _Paced(messages, fast)
        receive, ended = paced.recv, lambda: paced.ended
        close: Callable[[], None] = messages.close
    elif scheme == "can":
        bus = open_can_bus(source)
        receive, close, ended = bus.recv, bus.shutdown, lambda: False
    else:
        open_source(source, robot or any_robot()).close()  # the source's own error ("sim", unknown, ...)
        raise SourceError(f"{source!r}: record takes a can:, serial: or replay: source")
    start = time.monotonic()
    deadline = math.inf if seconds is None else start + seconds
    try:
        logger = can.Logger(output)
    except BaseException:
        close()
        raise
    try:
        with stop_on_signals() as stop:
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
            for _ in range(100_000 if scheme == "can" else 0):  # what the bus had received at the stop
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
                   started: Callable[[], None] | None) -> RecordStats:
    from .serial_source import SerialSource

    stats = RecordStats()
    start = time.monotonic()
    deadline = math.inf if seconds is None else start + seconds
    with SerialSource(source, robot, record_to=output) as src, stop_on_signals() as stop:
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
            max_age_ms: float = DEFAULT_MAX_AGE_MS, progress: bool | None = None,
            chunk_rows: int = 4096) -> ConvertStats:
    """A CAN log or WT901 capture -> ANGLES.csv at ``rate_hz`` (written atomically).

    Rows start at the first frame in which every sensor has been heard; a stale sensor's
    row holds its last angles and is counted (stale_rows, stale_per_sensor).
    progress: True/False forces the bar on/off, None shows it on a terminal.
    """
    from tqdm import tqdm

    path = _strip_replay(capture)
    if path.suffix.lower() not in CAN_LOG_SUFFIXES + WT901_SUFFIXES:
        raise ValueError(f"{path}: convert takes a CAN log ({', '.join(CAN_LOG_SUFFIXES)}) or a WT901 capture "
                         f"({', '.join(WT901_SUFFIXES)})")
    if Path(output).resolve() == path.resolve():
        raise ValueError(f"{output}: the output would overwrite the input")
    assembler = FrameAssembler(robot, rate_hz, max_age_ms)
    b = robot.sensor_count
    stats = ConvertStats(stale_per_sensor=np.zeros(b, dtype=np.int64))
    start = time.perf_counter()
    with ReplaySource(path, robot, fast=True) as source, atomic_output(output) as out, tqdm(
        total=source.bytes_total, unit="B", unit_scale=True, file=sys.stderr, leave=False, dynamic_ncols=True,
        disable=None if progress is None else not progress,
    ) as bar:
        out.write((",".join(angles_header(robot)) + "\n").encode())
        rows = np.empty((chunk_rows, 1 + 3 * b))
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
            rows[k, 1:] = frame.euler_deg.reshape(-1)
            k += 1
            stats.rows += 1
            if k == chunk_rows:
                out.write(format_csv_rows(rows, trim_first_column=True))
                k = 0
                bar.update(source.bytes_read - bar.n)
        if k:
            out.write(format_csv_rows(rows[:k], trim_first_column=True))
        bar.update(source.bytes_total - bar.n)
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


# ---- sensors ----

def _flags(status: int) -> str:
    names = [name for bit, name in STATUS_NAMES.items() if status & bit]
    other = status & ~sum(STATUS_NAMES)
    if other:
        names.append(f"0x{other:02X}")
    return ",".join(names) or "-"


def _number(x: float, fmt: str) -> str:
    return "-" if x != x else format(x, fmt)


def sensors_table(frame: Frame, robot: Robot, source: Source, elapsed_s: float, only_heard: bool = False) -> list[str]:
    """The lines of the sensors table at ``frame``: one per sensor, then the source's counters."""
    ports = source.port_status() if hasattr(source, "port_status") else []  # serial sources
    checksum_errors = {p.platform: p.checksum_errors for p in ports}
    labels = {p.platform: p.port for p in ports}
    header = f"{'P':>3} {'sensor':<16} {'state':<8} {'rate Hz':>8} {'age ms':>8} {'samples':>9} {'drops':>7} " \
             f"{'chk err':>7}  status"
    lines = [f"snakesense sensors: {source.uri}  t {elapsed_s:.1f} s  frame {frame.seq}"
             f"{'  DEGRADED' if frame.degraded else ''}", header]
    for s in frame.sensors:
        if only_heard and s.state == "missing":
            continue
        chk = checksum_errors.get(s.platform, s.checksum_flagged)
        label = labels.get(s.platform) or sensor_label(robot.sensors[s.platform])
        lines.append(f"{s.platform:>3} {label:<16} {s.state:<8} "
                     f"{_number(s.rate_hz, '.1f'):>8} {_number(s.age_ms, '.1f'):>8} {s.samples:>9} {s.drops:>7} "
                     f"{chk:>7}  {_flags(s.status)}")
    if only_heard and all(s.state == "missing" for s in frame.sensors):
        lines.append("    (no sensor heard yet)")
    counters = ", ".join(f"{k} {v}" for k, v in source.counters.items() if v)
    lines.append(f"source: {counters or 'no counts'}")
    return lines


def watch_sensors(source_uri: str, robot: Robot | None, out: TextIO, *, seconds: float | None = None,
                  rate_hz: float = 100.0, max_age_ms: float = DEFAULT_MAX_AGE_MS, fast: bool = False,
                  refresh_s: float = 0.5, tty: bool | None = None) -> Frame | None:
    """Show the sensors table every ``refresh_s`` until ``seconds``, the end of a replay or Ctrl-C.

    On a terminal the table is redrawn in place; otherwise each refresh prints it as plain
    lines, followed by an empty line. Returns the last frame.
    """
    only_heard = robot is None
    if robot is None and source_uri.split(":", 1)[0] == "sim":
        raise ValueError("a simulated source needs a robot description (--robot ROBOT.toml)")
    robot = robot or any_robot()
    tty = out.isatty() if tty is None else tty
    start = time.monotonic()
    deadline = math.inf if seconds is None else start + seconds
    last: Frame | None = None
    shown: Frame | None = None
    shown_at = -math.inf

    def show(frame: Frame) -> None:
        nonlocal shown
        shown = frame
        lines = sensors_table(frame, robot, source, time.monotonic() - start, only_heard)
        out.write(("\x1b[H\x1b[J" if tty else "") + "\n".join(lines) + ("\n" if tty else "\n\n"))
        out.flush()

    with open_source(source_uri, robot, fast=fast) as source:
        try:
            for frame in frames(source, FrameAssembler(robot, rate_hz, max_age_ms)):
                last = frame
                now = time.monotonic()
                if now - shown_at >= refresh_s:
                    show(frame)
                    shown_at = now
                if now >= deadline:
                    break
        except KeyboardInterrupt:
            pass
        if last is not None and last is not shown:
            show(last)
    return last
