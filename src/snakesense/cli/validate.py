"""``snakesense validate hil``: the paper's HIL method (snakesense.validate.hil) from the command line."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ..validate.hil import DEFAULT_TOLERANCE_DEG, DEFAULT_TOLERANCE_MM, summary_lines, validate_hil
from .common import ProgressBar, describe_error, non_negative_int, positive


HIL_HELP = """\
Runs snakesense's algorithm (the C core on --input, or the SHAPE.csv of --shape computed
elsewhere, e.g. on the robot's microcontroller) and the virtual model (Pinocchio on the
robot's URDF, with its own joint extraction) on the same sensor data, and reports per joint
the errors of theta_x, theta_y (deg) and per platform P1..Pn and G the errors of x, y, z
(mm), roll, pitch, yaw (deg, differences wrapped to (-180, 180]) and the rotation angle
between the two orientations (deg, free of gimbal-lock artefacts; the summary's orientation
error): mean, MAE, RMSE, max and the variation range of the reference. With --truth (a SHAPE.csv of the true motion) also the estimate
against ground truth. Rows are matched by t_s (to 1 us).

Writes DIR/report.json, DIR/report.html (self-contained) and PNG figures in the style of
the paper's Figs. 8-11 (docs/validation.md). DIR is replaced as a whole when complete.
Exit status: 0 report written, 1 with --check when the algorithm and the virtual model
disagree beyond the tolerances, 2 bad input."""


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``validate`` subcommand (with ``hil``) to an argparse subparsers object."""
    fmt = argparse.RawDescriptionHelpFormatter
    p = subparsers.add_parser("validate", formatter_class=fmt, help="validate the shape algorithm (HIL method)",
                              description="Validation methods for the shape-sensing algorithm.")
    methods = p.add_subparsers(dest="validate_method", metavar="METHOD", required=True)
    h = methods.add_parser("hil", formatter_class=fmt, help="algorithm vs virtual robot on the same sensor data",
                           description="The paper's hardware-in-the-loop method (Section 4.1).\n\n" + HIL_HELP)
    h.add_argument("robot", metavar="ROBOT.toml", help="robot description (docs/formats.md)")
    h.add_argument("--input", required=True, metavar="ANGLES.csv", help="the sensor angles both sides read")
    h.add_argument("--truth", metavar="TRUTH.csv", help="true joint angles and poses (SHAPE.csv format)")
    h.add_argument("--shape", metavar="SHAPE.csv", help="the algorithm's output computed elsewhere, instead of "
                   "running snakesense's core")
    h.add_argument("--report", required=True, metavar="DIR", help="report directory (created or replaced)")
    h.add_argument("--tolerance-mm", type=positive, default=DEFAULT_TOLERANCE_MM, metavar="MM",
                   help=f"agreement tolerance for positions (default {DEFAULT_TOLERANCE_MM:g})")
    h.add_argument("--tolerance-deg", type=positive, default=DEFAULT_TOLERANCE_DEG, metavar="DEG",
                   help=f"agreement tolerance for angles (default {DEFAULT_TOLERANCE_DEG:g})")
    h.add_argument("--check", action="store_true", help="exit 1 if the agreement is not within the tolerances")
    h.add_argument("--threads", type=non_negative_int, default=0, metavar="N", help="core threads (default 0: all cores)")
    h.add_argument("--quiet", action="store_true", help="no progress bar and no summary")
    h.set_defaults(func=run)
    return p


def _command_line(args: argparse.Namespace) -> list[str]:
    words = ["snakesense", "validate", "hil", args.robot, "--input", args.input]
    for option in ("truth", "shape"):
        if getattr(args, option):
            words += [f"--{option}", getattr(args, option)]
    words += ["--report", args.report]
    if args.tolerance_mm != DEFAULT_TOLERANCE_MM:
        words += ["--tolerance-mm", f"{args.tolerance_mm:g}"]
    if args.tolerance_deg != DEFAULT_TOLERANCE_DEG:
        words += ["--tolerance-deg", f"{args.tolerance_deg:g}"]
    return words + (["--check"] if args.check else [])


def run(args: argparse.Namespace) -> int:
    """Run ``snakesense validate hil``; 0 done, 1 --check failed, 2 bad input."""
    try:
        with ProgressBar(False if args.quiet else None, unit=" frames", units={"figures": " figures"}, describe=True,
                         delay=0.5) as bar:
            result = validate_hil(args.robot, args.input, args.report, truth_path=args.truth, shape_path=args.shape,
                                  threads=args.threads, tolerance_mm=args.tolerance_mm, tolerance_deg=args.tolerance_deg,
                                  progress=bar, command=_command_line(args))
    except (ValueError, OSError) as e:  # ValidationError, CsvError, RobotFileError
        print(f"snakesense: error: {describe_error(e)}", file=sys.stderr)
        return 2
    if not args.quiet:
        for line in summary_lines(result):
            print(f"snakesense validate hil: {line}", file=sys.stderr)
        rows = result["frames"]["rows"]
        print(f"snakesense validate hil: {rows['compared']} frames compared (of {rows['input']} input rows); "
              f"wrote {Path(args.report) / 'report.html'}", file=sys.stderr)
    if args.check and not result["hil"]["agreement"]["within_tolerance"]:
        return 1
    return 0
