"""``snakesense convert CAPTURE --robot ROBOT.toml -o ANGLES.csv``: a capture's frames as sensor angles."""

from __future__ import annotations

import argparse
import sys
from typing import Any

import numpy as np

from ..model import Robot
from ..sources.capture import convert
from .common import CONVENTIONS, ProgressBar, add_frame_arguments


def register(sub: Any) -> None:
    fmt = argparse.RawDescriptionHelpFormatter
    p = sub.add_parser("convert", formatter_class=fmt, help="CAN log or WT901 capture -> sensor angles CSV",
                       description="Assemble the frames of a recording at --rate and write ANGLES.csv (t_s, "
                                   "si_roll_deg, si_pitch_deg, si_yaw_deg for every sensor i; docs/formats.md), "
                                   "one row per frame, starting when every sensor has been heard. A stale "
                                   "sensor (no orientation for --max-age-ms) keeps its last angles; such rows "
                                   "are counted in the summary. The output appears only when complete.",
                       epilog=CONVENTIONS)
    p.add_argument("capture", metavar="CAPTURE", help="a python-can log (.log, .asc, .blf, .trc) or a WT901 "
                   "capture (.wt901, .bin)")
    p.add_argument("--robot", required=True, metavar="ROBOT.toml", help="robot description (docs/formats.md)")
    p.add_argument("-o", "--output", required=True, metavar="ANGLES.csv", help="output CSV (replaced atomically)")
    add_frame_arguments(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar and no summary line")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    robot = Robot.from_toml(args.robot)
    with ProgressBar(False if args.quiet else None, unit="B", unit_scale=True) as bar:
        s = convert(args.capture, robot, args.output, rate_hz=args.rate, max_age_ms=args.max_age_ms, progress=bar)
    if not args.quiet:
        def per_sensor(values: np.ndarray) -> str:
            return ", ".join(f"P{p} {int(v)}" for p, v in enumerate(values) if v) or "none"

        counts = ", ".join(f"{k} {v}" for k, v in s.counters.items() if v)
        print(f"snakesense: {s.rows} rows at {args.rate:g} Hz (t_s {s.t_first_s:.3f} .. {s.t_last_s:.3f}) in "
              f"{s.seconds:.2f} s; {s.skipped_leading} frames before every sensor was heard skipped; rows with "
              f"a stale sensor: {s.stale_rows} ({per_sensor(s.stale_per_sensor)}); drops: {per_sensor(s.drops)}; "
              f"source: {counts or 'no counts'}; wrote {args.output}", file=sys.stderr)
    return 0
