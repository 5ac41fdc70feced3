"""``snakesense sensors --source SRC``: a live table of every sensor's state, rate, age, drops, errors."""

from __future__ import annotations

import argparse
import math
import sys
import time
from typing import Any, TextIO

from ..model import Robot
from ..sources import STATUS_NAMES, Frame, FrameAssembler, Source, any_robot, frames, open_source, sensor_label
from ..sources.assembler import DEFAULT_MAX_AGE_MS
from .common import CONVENTIONS, SOURCE_HELP, SOURCES_HELP, add_frame_arguments, positive


def register(sub: Any) -> None:
    fmt = argparse.RawDescriptionHelpFormatter
    p = sub.add_parser("sensors", formatter_class=fmt, help="live table of the sensors of a source",
                       description="Show every sensor's state (ok, stale, missing), orientation rate, age of "
                                   "its latest orientation, samples, counter drops, node restarts, checksum errors and "
                                   "status flags, about twice a second (redrawn on a terminal, plain lines "
                                   "otherwise), until Ctrl-C, --seconds or the end of a replay. Without "
                                   "--robot, sensor i is CAN node i and only sensors heard are shown.\n\n"
                                   + SOURCES_HELP,
                       epilog=CONVENTIONS)
    p.add_argument("--source", required=True, metavar="SRC", help=SOURCE_HELP)
    p.add_argument("--robot", metavar="ROBOT.toml", help="robot description (docs/formats.md)")
    p.add_argument("--seconds", type=positive, metavar="N", help="stop after N seconds")
    add_frame_arguments(p)
    p.add_argument("--fast", action="store_true", help="replay: sources: as fast as possible")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    robot = Robot.from_toml(args.robot) if args.robot else None
    watch_sensors(args.source, robot, sys.stdout, seconds=args.seconds, rate_hz=args.rate,
                  max_age_ms=args.max_age_ms, fast=args.fast)
    return 0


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
             f"{'restart':>7} {'chk err':>7}  status"
    lines = [f"snakesense sensors: {source.uri}  t {elapsed_s:.1f} s  frame {frame.seq}"
             f"{'  DEGRADED' if frame.degraded else ''}", header]
    for s in frame.sensors:
        if only_heard and s.state == "missing":
            continue
        chk = checksum_errors.get(s.platform, s.checksum_flagged)
        label = labels.get(s.platform) or sensor_label(robot.sensors[s.platform])
        lines.append(f"{s.platform:>3} {label:<16} {s.state:<8} "
                     f"{_number(s.rate_hz, '.1f'):>8} {_number(s.age_ms, '.1f'):>8} {s.samples:>9} {s.drops:>7} "
                     f"{s.restarts:>7} {chk:>7}  {_flags(s.status)}")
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
