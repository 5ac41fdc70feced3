"""``snakesense check ROBOT.toml --input FILE``: does a stretch of motion fit the robot file? Swapped
sensors, the joint order, 90/180 deg mounts, frozen sensors, other Euler conventions
(snakesense.calibration.check), each with its evidence and the fix."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from ..calibration import parse_span
from ..calibration.check import check
from ..model import Robot
from .calibrate import add_input_arguments, read_input
from .common import CONVENTIONS, SOURCES_HELP

CHECK_HELP = """\
Looks at a stretch of ordinary motion (bend every joint about both axes; ten seconds or more)
and reports, each with the evidence and the exact fix to the robot file:
  frozen       a sensor that does not move with its platform
  convention   Euler angles of another convention (rotation order, inverse, radians)
  swap         two sensors in each other's place (CAN ids, nodes or ports exchanged)
  joint_order  the other joint order ("yx" vs "xy") fits
  mounting     a sensor turned by a multiple of 90 deg about any axis
Exit status: 0 everything fits, 1 something was found, 2 bad input. --json prints
{"ok", "findings": [{"kind", "platforms", "message", "evidence", "fix"}], "notes", ...}
on standard output. The method: docs/calibration.md."""


def register(sub: Any) -> None:
    fmt = argparse.RawDescriptionHelpFormatter
    p = sub.add_parser("check", formatter_class=fmt, help="commissioning: find wiring, mounting and convention "
                       "mistakes", description="Check that a recording of motion fits the robot file.\n\n"
                       + CHECK_HELP + "\n\n" + SOURCES_HELP, epilog=CONVENTIONS)
    p.add_argument("robot", metavar="ROBOT.toml", help="robot description (docs/formats.md)")
    add_input_arguments(p)
    p.add_argument("--json", action="store_true", help="the result as JSON on standard output")
    p.add_argument("--quiet", action="store_true", help="no progress bar; only the findings")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    robot = Robot.from_toml(args.robot)
    window = parse_span(args.window, "--window") if args.window else None
    rec, name = read_input(args, robot, args.quiet or args.json)
    if window is not None:
        rec = rec.window(*window)
    result = check(robot, rec)
    if args.json:
        doc = {"robot": robot.name, "input": name, **result.as_dict()}
        json.dump(doc, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        for k, f in enumerate(result.findings, 1):
            print(f"snakesense check: finding {k} ({f.kind}): {f.message}", file=sys.stderr)
            print("  fix: " + f.fix.replace("\n", "\n    "), file=sys.stderr)
        for note in result.notes:
            print(f"snakesense check: note: {note}", file=sys.stderr)
        if not args.quiet:
            count = len(result.findings)
            verdict = "everything fits the robot file" if result.ok else f"{count} finding{'s' if count > 1 else ''}"
            print(f"snakesense check: {result.frames} frames of {name}: {verdict}", file=sys.stderr)
    return 0 if result.ok else 1
