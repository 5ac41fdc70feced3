"""What the subcommands share: argument types (each error says what it wants), help texts,
the signal handling that stops a run, progress bars and error messages."""

from __future__ import annotations

import argparse
import contextlib
import math
import signal
import sys
import threading
from typing import Any, Iterator

from ..estimators import ESTIMATORS
from ..model import HEADING_MODES
from ..sources import DEFAULT_MAX_AGE_MS

CONVENTIONS = """\
units and conventions:
  lengths in mm, angles in degrees, time t_s in seconds.
  Sensor i sits on platform Pi (P0 = base). Sensor angles are the WT901's roll, pitch,
  yaw: R = Rz(yaw) Ry(pitch) Rx(roll), platform-to-world. Joint angles theta_x, theta_y
  per module: R = Ry(theta_y) Rx(theta_x) for joint_order "yx" (default), Rx Ry for "xy".
  Output poses of P1..Pn and G are in the base platform's frame P0; twist is the part of
  a relative rotation a U-joint cannot make (about z), a sign of sensor misalignment.
  Details: docs/conventions.md; file formats: docs/formats.md."""

SOURCES_HELP = """\
sources (--source):
  can:INTERFACE:CHANNEL[@BITRATE]  a CAN bus through python-can, e.g. can:socketcan:can0,
                                   can:pcan:PCAN_USBBUS1@1M, can:virtual:bench (default 1 Mbit/s
                                   where the program sets the bit rate)
  serial:PORT[,PORT...]            one WT901 per serial port, e.g. serial:/dev/ttyUSB0,/dev/ttyUSB1
  replay:FILE                      a recording: .log .asc .blf .trc (python-can), .wt901, .csv,
                                   .mcap (its samples)
  sim[:MOTION]                     the robot's simulated WT901 network (needs the robot); MOTION:
                                   random (default), sweep, arbitrary, still or csv:FILE
  zenoh:ROBOT                      a remote robot's raw samples over Zenoh (run --publish zenoh on
                                   its computer; --zenoh-* options where the command has them)
The snakesense CAN protocol, WitMotion CAN sensors and bus load: docs/can.md; the simulator:
docs/simulation.md; Zenoh: docs/distributed.md."""

SOURCE_HELP = "can:..., serial:..., replay:FILE, sim[:MOTION] or zenoh:ROBOT (see above)"  # --source's own help


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return math.nan


def positive(text: str) -> float:
    """A finite number > 0."""
    value = _number(text)
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return value


def non_negative(text: str) -> float:
    """A finite number >= 0."""
    value = _number(text)
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"must be a number >= 0, got {text!r}")
    return value


def non_negative_int(text: str) -> int:
    """An integer >= 0 (thread counts, seeds)."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {text!r}")
    return value


def port(text: str) -> int:
    """A TCP port 0..65535 (0: any free port)."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"must be a port number 0..65535 (0: any free port), got {text!r}")
    return value


def add_frame_arguments(p: argparse.ArgumentParser) -> None:
    """--rate and --max-age-ms of every command that assembles frames from a source."""
    p.add_argument("--rate", type=positive, default=100.0, metavar="HZ", help="frame rate (default 100 Hz)")
    p.add_argument("--max-age-ms", type=positive, default=DEFAULT_MAX_AGE_MS, metavar="MS",
                   help=f"a sensor is stale after MS without an orientation (default {DEFAULT_MAX_AGE_MS:g})")


def add_estimator_arguments(p: argparse.ArgumentParser) -> None:
    """--estimator and the chain's --heading (docs/estimators.md) of the commands that estimate shapes."""
    p.add_argument("--estimator", default="direct", metavar="NAME",
                   help=f"shape estimator (default direct; available: {', '.join(sorted(ESTIMATORS))}): direct "
                        "reads each joint from its two sensors, chain fits all joints to all sensors at once "
                        "(docs/estimators.md)")
    p.add_argument("--heading", choices=HEADING_MODES, metavar="MODE",
                   help="chain only: the magnetometer headings it uses: all, base (the base sensor's only) or none "
                        "(magnetometer-free) (default: the robot file's [estimator] heading, else all)")


def add_timing_arguments(p: argparse.ArgumentParser) -> None:
    """--interpolate and --latency-ms (docs/timing.md) of the commands that read recorded frames (shape,
    calibrate, check, validate hil, validate tracker)."""
    p.add_argument("--interpolate", action="store_true",
                   help="each sensor's orientation interpolated to the row's time from its samples before and "
                        "after it (needs the si_age_ms columns of simulate, convert and run --record; "
                        "docs/timing.md): free-running sensors' samples of different instants no longer mix")
    p.add_argument("--latency-ms", type=non_negative, default=0.0, metavar="MS",
                   help="with --interpolate: the time from a sensor's measurement to its arrival, the same for "
                        "every sensor (default 0; a WT901 on a CAN node: about 1.2, docs/timing.md)")


def check_timing_arguments(args: argparse.Namespace) -> None:
    """--latency-ms without --interpolate does nothing: say so (ValueError: exit 2)."""
    if args.latency_ms and not args.interpolate:
        raise ValueError("--latency-ms goes with --interpolate (docs/timing.md)")


def timing_words(args: argparse.Namespace) -> list[str]:
    """The timing options as given, for a report's command line."""
    if not args.interpolate:
        return []
    return ["--interpolate"] + (["--latency-ms", f"{args.latency_ms:g}"] if args.latency_ms else [])


def estimator_options(args: argparse.Namespace) -> dict[str, Any]:
    """The estimator's keyword arguments from add_estimator_arguments' options (None: not given)."""
    return {"heading": args.heading}


def describe_error(e: BaseException) -> str:
    if isinstance(e, OSError) and e.strerror:
        return f"{e.filename}: {e.strerror}" if e.filename else e.strerror
    return str(e)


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


class ProgressBar:
    """A tqdm bar on stderr fed by the library's ``progress(stage, done, total)`` callbacks.

    enabled: True/False forces it on/off, None shows it on a terminal only. units: the unit of
    each stage (default ``unit``); with ``describe`` the stage's name is the bar's description.
    delay: seconds before the bar appears.
    """

    def __init__(self, enabled: bool | None = None, unit: str = "it", units: dict[str, str] | None = None,
                 unit_scale: bool = False, describe: bool = False, delay: float = 0.0):
        from tqdm import tqdm

        self._bar = tqdm(total=None, unit=unit, unit_scale=unit_scale, file=sys.stderr, leave=False,
                         dynamic_ncols=True, delay=delay, disable=None if enabled is None else not enabled)
        self._units = units or {}
        self._describe = describe
        self._stage: str | None = None

    def __call__(self, stage: str, done: int, total: int | None) -> None:
        bar = self._bar
        if stage != self._stage:
            self._stage = stage
            if self._describe:
                bar.set_description(stage)
            if stage in self._units:
                bar.unit = self._units[stage]
            bar.reset(total=total)
        if total is not None and total != bar.total:
            bar.total = max(total, done)
        bar.update(done - bar.n)

    def close(self) -> None:
        self._bar.close()

    def __enter__(self) -> "ProgressBar":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
