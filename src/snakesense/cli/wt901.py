"""``snakesense wt901 PORT COMMAND``: a WT901's own set-up over its serial port (snakesense.sources.wt901_setup)."""

from __future__ import annotations

import argparse
import math
import sys
from typing import Any

from ..sources.wt901_setup import (ACCEL_HOLD_S, DEFAULT_BAUD, RATE_CODES, CheckFailed, Wt901Session, open_port,
                                   rate_code)


EPILOG = """\
procedures (WitMotion WT901 datasheet v20-0702, 5.2 Config Commands; registers in docs/wt901.md):
  every write is FF AA reg lo hi, preceded by the unlock FF AA 69 88 B5 (valid 10 s).
  set-rate HZ      RATE 0x03 (5.2.9), then SAVE (5.2.2). HZ: 0.2 0.5 1 2 5 10 20 50 100 200.
  calibrate-accel  CALSW 0x01 = 1 for --hold s with the sensor level and still, then 0, SAVE (5.2.3).
  calibrate-mag    CALSW = 7, turn the sensor about all axes, Enter, CALSW = 0, SAVE (5.2.3).
  zero-yaw         CALSW = 4 (heading to zero), CALSW = 0, SAVE.
  save             SAVE 0x00 = 0.
checks: the sensor does not answer commands, it streams; the tool reads the stream before
and after each procedure (--wait s) and fails (exit 2) if no valid packets come, if the
rate after set-rate is not within 20 % of HZ, or if the yaw after zero-yaw is not within 2 deg of 0.
At 100 Hz or more the sensor needs a fast link: 115200 baud (the factory default is 9600).
"""


def _rate(text: str) -> float:
    try:
        value = float(text)
        rate_code(value)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e) if "WT901" in str(e) else f"not a number: {text!r}") from None
    return value


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a number of seconds > 0, got {text!r}")
    return value


def _baud(text: str) -> int:
    if not text.isdigit() or int(text) <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}")
    return int(text)


def _add_link_options(p: argparse.ArgumentParser, default: Any) -> None:
    p.add_argument("--baud", type=_baud, default=default, metavar="BAUD",
                   help=f"the sensor's baud rate (default {DEFAULT_BAUD})")
    p.add_argument("--wait", type=_seconds, default=default, metavar="S",
                   help="seconds of the stream read for each check (default 1)")


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``wt901`` subcommand to an argparse subparsers object; returns its parser."""
    fmt = argparse.RawDescriptionHelpFormatter
    p = subparsers.add_parser(
        "wt901", formatter_class=fmt, help="set up a WT901 over serial: rate, calibration, zero yaw, save",
        description="Run a WT901's own set-up over its serial port as its datasheet describes, and "
                    "check the sensor's stream after each step.", epilog=EPILOG)
    p.add_argument("port", metavar="PORT", help="the sensor's serial port, e.g. /dev/ttyUSB0 or COM3")
    _add_link_options(p, None)
    commands = p.add_subparsers(dest="wt901_command", metavar="COMMAND", required=True)
    c = commands.add_parser("set-rate", formatter_class=fmt, help="set the output rate and save",
                            description="Set the output rate (datasheet 5.2.9) and save it (5.2.2).")
    c.add_argument("rate_hz", metavar="HZ", type=_rate,
                   help=f"one of {', '.join(f'{hz:g}' for hz in RATE_CODES)}")
    c = commands.add_parser("calibrate-accel", help="accelerometer calibration (sensor level and still)",
                            description="Accelerometer calibration (datasheet 5.2.3): put the sensor level "
                                        "and keep it still.")
    c.add_argument("--hold", type=_seconds, default=ACCEL_HOLD_S, metavar="S",
                   help=f"seconds in calibration mode (default {ACCEL_HOLD_S:g})")
    commands.add_parser("calibrate-mag", help="magnetometer calibration (turn the sensor about all axes)",
                        description="Magnetometer calibration (datasheet 5.2.3): start, turn the sensor "
                                    "slowly about all axes, press Enter to stop and save.")
    commands.add_parser("zero-yaw", help="set the heading (yaw) to zero and save")
    commands.add_parser("save", help="save the configuration (datasheet 5.2.2)")
    for c in commands.choices.values():
        _add_link_options(c, argparse.SUPPRESS)  # --baud/--wait also after COMMAND
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Run one ``snakesense wt901`` command; 0 when done and checked, 2 on any failure."""
    baud = args.baud or DEFAULT_BAUD
    wait_s = args.wait or 1.0

    def say(text: str) -> None:
        print(f"snakesense wt901: {text}", file=sys.stderr)

    try:
        port = open_port(args.port, baud)
    except OSError as e:
        say(f"error: {e}")
        return 2
    try:
        session = Wt901Session(port, wait_s, say)
        command = args.wt901_command
        if command == "set-rate":
            session.set_rate(args.rate_hz)
        elif command == "calibrate-accel":
            session.calibrate_accel(args.hold)
        elif command == "calibrate-mag":
            session.calibrate_mag(sys.stdin, sys.stderr)
        elif command == "zero-yaw":
            session.zero_yaw()
        elif command == "save":
            session.save()
        else:  # argparse only lets the commands above through
            raise CheckFailed(f"unknown command {command!r}")
    except CheckFailed as e:
        say(f"error: {e}")
        return 2
    except OSError as e:  # the port went away mid-procedure
        say(f"error: {args.port}: {e}")
        return 2
    finally:
        port.close()
    return 0
