"""``snakesense shape ROBOT.toml ANGLES.csv -o SHAPE.csv``: the shape of every row of a file."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from ..estimators.files import run_shape
from ..model import Robot
from .common import (CONVENTIONS, ProgressBar, add_estimator_arguments, add_timing_arguments, check_timing_arguments,
                     estimator_options, non_negative_int)

SHAPE_HELP = """\
Reads ANGLES.csv (t_s and, per sensor i = 0..n, si_roll_deg, si_pitch_deg, si_yaw_deg,
or si_qw, si_qx, si_qy, si_qz; any column order, other columns ignored) and writes
SHAPE.csv: t_s, j1_x_deg, j1_y_deg, ..., then pj_x_mm, pj_y_mm, pj_z_mm, pj_roll_deg,
pj_pitch_deg, pj_yaw_deg for j = 1..n, the same six for g_, then j1_twist_deg ..
jN_twist_deg, each joint's residual twist (the sensor-health signal; 6 decimals).
With --estimator chain the rows run in order (each warm-started from the one before) and
its health columns follow: chain_iterations, chain_converged, chain_at_limit,
jj_unobservable, chain_cost, si_heading_residual_deg, chain_distrusted (P3+P7 or empty).
With --interpolate each sensor's orientation is first interpolated to the row's time from its
samples before and after (the si_age_ms columns; docs/timing.md).
The output appears only when the whole input was read without error."""



def register(sub: Any) -> None:
    fmt = argparse.RawDescriptionHelpFormatter
    p = sub.add_parser("shape", formatter_class=fmt, help="sensor angles CSV -> joint angles and poses CSV",
                       description="Compute the robot's shape for every row of a sensor-angles CSV.\n\n" + SHAPE_HELP,
                       epilog=CONVENTIONS)
    p.add_argument("robot", metavar="ROBOT.toml", help="robot description (docs/formats.md)")
    p.add_argument("angles", metavar="ANGLES.csv", help="sensor angles, one row per frame")
    p.add_argument("-o", "--output", metavar="SHAPE.csv", required=True, help="output CSV (replaced atomically)")
    p.add_argument("--calibration", metavar="FILE", help="calibration file (snakesense calibrate): the sensors' "
                   "measured mountings in place of the robot file's; one made for another robot is an error")
    add_estimator_arguments(p)
    add_timing_arguments(p)
    p.add_argument("--threads", type=non_negative_int, default=0, metavar="N", help="worker threads (default 0: all cores)")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no summary line")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    check_timing_arguments(args)
    robot = Robot.from_toml(args.robot)
    if args.calibration is not None:
        robot = robot.with_calibration(args.calibration)
    with ProgressBar(False if args.quiet else None, unit=" rows", unit_scale=True) as bar:
        stats = run_shape(robot, args.angles, args.output, threads=args.threads, progress=bar,
                          estimator=args.estimator, options=estimator_options(args), interpolate=args.interpolate,
                          latency_ms=args.latency_ms)
    if not args.quiet:
        rate = stats.rows / stats.seconds if stats.seconds > 0 else float("inf")
        twist = (f"max |twist| {abs(stats.max_twist_deg):.3f} deg on joint {stats.max_twist_joint} "
                 f"(t_s {stats.max_twist_t_s:g})" if stats.rows else "no rows")
        chain = ""
        if stats.estimator == "chain" and stats.rows:
            chain = (f"chain: {stats.iterations / stats.rows:.1f} iterations per row, {stats.distrusted_rows} rows "
                     f"with a distrusted sensor, {stats.unobservable_rows} with an unobservable joint, "
                     f"{stats.unconverged_rows} not converged; ")
        print(f"snakesense: {stats.rows} rows in {stats.seconds:.2f} s ({rate:,.0f} rows/s; read "
              f"{stats.read_s:.2f} s, compute {stats.compute_s:.2f} s, write {stats.write_s:.2f} s); "
              f"{twist}; {chain}wrote {args.output}", file=sys.stderr)
    return 0
