"""``snakesense validate hil`` and ``validate tracker``: the paper's two testing methods
(snakesense.validate.hil, snakesense.validate.tracker) from the command line."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from ..validate.hil import DEFAULT_TOLERANCE_DEG, DEFAULT_TOLERANCE_MM, TARGETS, summary_lines, validate_hil
from .common import (ProgressBar, add_estimator_arguments, add_timing_arguments, check_timing_arguments,
                     describe_error, estimator_options, non_negative, non_negative_int, positive, timing_words)


HIL_HELP = """\
Runs snakesense's algorithm (the C core's --estimator on --input, on this machine or with
--target qemu in the HIL firmware on an emulated Cortex-M4F in single precision, or the SHAPE.csv
of --shape computed elsewhere, e.g. on the robot's microcontroller) and the virtual model (Pinocchio on the
robot's URDF, with its own joint extraction) on the same sensor data, and reports per joint
the errors of theta_x, theta_y (deg) and per platform P1..Pn and G the errors of x, y, z
(mm), roll, pitch, yaw (deg, differences wrapped to (-180, 180]) and the rotation angle
between the two orientations (deg, free of gimbal-lock artefacts; the summary's orientation
error): mean, MAE, RMSE, max and the variation range of the reference. With --truth (a SHAPE.csv of the true motion) also the estimate
against ground truth. Rows are matched by t_s (to 1 us). The virtual model reads each joint from
its two sensors like --estimator direct: with --estimator chain the HIL difference is the chain's
correction of the sensor errors (expected, not a fault), and --truth measures its accuracy.

Writes DIR/report.json, DIR/report.html (self-contained) and PNG figures in the style of
the paper's Figs. 8-11 (docs/validation.md), and with --target qemu the target's output as
DIR/shape.csv. DIR is replaced as a whole when complete.
Exit status: 0 report written, 1 with --check when the algorithm and the virtual model
disagree beyond the tolerances, 2 bad input (or a target that cannot run: no QEMU, no firmware
image, QEMU stopped)."""


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``validate`` subcommand (with ``hil``) to an argparse subparsers object."""
    fmt = argparse.RawDescriptionHelpFormatter
    p = subparsers.add_parser("validate", formatter_class=fmt, help="validate the shape algorithm (HIL, tracker)",
                              description="Validation methods for the shape-sensing algorithm.")
    methods = p.add_subparsers(dest="validate_method", metavar="METHOD", required=True)
    h = methods.add_parser("hil", formatter_class=fmt, help="algorithm vs virtual robot on the same sensor data",
                           description="The paper's hardware-in-the-loop method (Section 4.1).\n\n" + HIL_HELP)
    h.add_argument("robot", metavar="ROBOT.toml", help="robot description (docs/formats.md)")
    h.add_argument("--input", required=True, metavar="ANGLES.csv", help="the sensor angles both sides read")
    h.add_argument("--truth", metavar="TRUTH.csv", help="true joint angles and poses (SHAPE.csv format)")
    h.add_argument("--shape", metavar="SHAPE.csv", help="the algorithm's output computed elsewhere, instead of "
                   "running snakesense's core")
    h.add_argument("--calibration", metavar="FILE", help="calibration file (snakesense calibrate) applied on both "
                   "sides: the sensors' measured mountings; one made for another robot is an error")
    h.add_argument("--report", required=True, metavar="DIR", help="report directory (created or replaced)")
    add_estimator_arguments(h)
    add_timing_arguments(h)
    h.add_argument("--target", choices=TARGETS, default="host", help="where the algorithm runs: host (default: "
                   "this machine, double) or qemu (the HIL firmware on an emulated STM32F405, float; `make "
                   "embedded` builds it; the direct estimator on Euler angles)")
    h.add_argument("--image", metavar="ELF", help="with --target qemu: the firmware image (default "
                   "build/embedded/arm/hil_firmware_float_O2.elf of the checkout)")
    h.add_argument("--tolerance-mm", type=positive, metavar="MM",
                   help=f"agreement tolerance for positions (default {DEFAULT_TOLERANCE_MM:g}; for a float32 "
                        f"target from the chain, docs/validation.md)")
    h.add_argument("--tolerance-deg", type=positive, metavar="DEG",
                   help=f"agreement tolerance for angles (default {DEFAULT_TOLERANCE_DEG:g}; for a float32 "
                        f"target from the chain)")
    h.add_argument("--check", action="store_true", help="exit 1 if the agreement is not within the tolerances")
    h.add_argument("--threads", type=non_negative_int, default=0, metavar="N", help="core threads (default 0: all cores)")
    h.add_argument("--quiet", action="store_true", help="no progress bar and no summary")
    h.set_defaults(func=run)
    register_tracker(methods)
    return p


def _command_line(args: argparse.Namespace) -> list[str]:
    words = ["snakesense", "validate", "hil", args.robot, "--input", args.input]
    for option in ("truth", "shape", "calibration"):
        if getattr(args, option):
            words += [f"--{option}", getattr(args, option)]
    words += ["--report", args.report]
    if args.estimator != "direct":
        words += ["--estimator", args.estimator]
    if args.heading is not None:
        words += ["--heading", args.heading]
    words += timing_words(args)
    if args.target != "host":
        words += ["--target", args.target]
    if args.image is not None:
        words += ["--image", args.image]
    if args.tolerance_mm is not None:
        words += ["--tolerance-mm", f"{args.tolerance_mm:g}"]
    if args.tolerance_deg is not None:
        words += ["--tolerance-deg", f"{args.tolerance_deg:g}"]
    return words + (["--check"] if args.check else [])


def run(args: argparse.Namespace) -> int:
    """Run ``snakesense validate hil``; 0 done, 1 --check failed, 2 bad input."""
    try:
        check_timing_arguments(args)
        with ProgressBar(False if args.quiet else None, unit=" frames", units={"figures": " figures"}, describe=True,
                         delay=0.5) as bar:
            result = validate_hil(args.robot, args.input, args.report, truth_path=args.truth, shape_path=args.shape,
                                  threads=args.threads, tolerance_mm=args.tolerance_mm, tolerance_deg=args.tolerance_deg,
                                  progress=bar, command=_command_line(args), calibration_path=args.calibration,
                                  estimator=args.estimator, options=estimator_options(args), target=args.target,
                                  image=args.image, interpolate=args.interpolate, latency_ms=args.latency_ms)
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


TRACKER_HELP = """\
Compares the pose of the end effector G computed by snakesense (--shape SHAPE.csv computed
elsewhere, or --estimator on --input ANGLES.csv) with an external tracker whose probe is on
the end effector (--tracker FILE, --format patriot|optitrack|csv; docs/formats.md). The two
clocks are aligned (offset, and drift on recordings of 120 s or more) by correlating G's
speed and angular speed, the tracker's frame and probe are registered to the base P0 and to
G by least squares over the whole trajectory (a hand-eye problem), and G's errors
snakesense - tracker are reported per coordinate: MAE, RMSE, max and the tracker's range
(x, y, z in mm; roll, pitch, yaw in deg), like the paper's Section 4.2.

Writes DIR/report.json, DIR/report.html (self-contained) and PNG figures in the style of the
paper's Figs. 12-13 (docs/validation.md). DIR is replaced as a whole when complete. What
registration absorbs of a real error (a wrong tool offset, for one): docs/validation.md.
Exit status: 0 report written, 2 bad input."""


def register_tracker(methods: Any) -> None:
    """Add ``validate tracker`` to the methods' subparsers."""
    from ..estimators import ESTIMATORS
    from ..io.tracker import FORMATS, MM_PER_UNIT
    from ..validate.tracker import TRIM_S

    t = methods.add_parser("tracker", formatter_class=argparse.RawDescriptionHelpFormatter,
                           help="G against an external tracker (Polhemus Patriot, OptiTrack, CSV)",
                           description="The paper's end-effector test against a tracker (Section 4.2).\n\n"
                                       + TRACKER_HELP)
    t.add_argument("robot", metavar="ROBOT.toml", help="robot description (docs/formats.md)")
    src = t.add_mutually_exclusive_group(required=True)
    src.add_argument("--shape", metavar="SHAPE.csv", help="G's poses computed elsewhere (SHAPE.csv)")
    src.add_argument("--input", metavar="ANGLES.csv", help="sensor angles: snakesense computes G (see --estimator)")
    t.add_argument("--tracker", required=True, metavar="FILE", help="the tracker's recording")
    t.add_argument("--format", required=True, choices=FORMATS, help="patriot (Polhemus ASCII), optitrack (Motive "
                   "CSV export) or csv (t_s,x_mm,y_mm,z_mm + qw,qx,qy,qz or roll_deg,pitch_deg,yaw_deg)")
    t.add_argument("--units", choices=tuple(MM_PER_UNIT), help="the file's length unit where it does not say it "
                   "(patriot: in or cm, required; optitrack: from its header)")
    t.add_argument("--rate", type=positive, metavar="HZ", help="patriot records without timestamps: their rate "
                   "(default 60)")
    t.add_argument("--probe", metavar="NAME", help="the Patriot station number or the Motive rigid body "
                   "(default: the first station, the only rigid body)")
    t.add_argument("--time-offset", type=_finite, metavar="S", help="t_tracker - t_robot in seconds: skips the "
                   "time alignment (and the drift)")
    t.add_argument("--registration", metavar="FILE", help="measured tracker_from_base and probe_from_g (TOML, "
                   "docs/formats.md) instead of fitting them")
    t.add_argument("--estimator", default="direct", metavar="NAME",
                   help=f"with --input: the shape estimator (default direct; available: {', '.join(sorted(ESTIMATORS))})")
    t.add_argument("--calibration", metavar="FILE", help="with --input: a calibration file (as in shape)")
    add_timing_arguments(t)
    t.add_argument("--trim", type=non_negative, default=TRIM_S, metavar="S",
                   help=f"left out at each end of the overlap (default {TRIM_S:g} s)")
    t.add_argument("--report", required=True, metavar="DIR", help="report directory (created or replaced)")
    t.add_argument("--threads", type=non_negative_int, default=0, metavar="N", help="core threads (default 0: all)")
    t.add_argument("--quiet", action="store_true", help="no progress bar and no summary")
    t.set_defaults(func=run_tracker)


def _finite(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a number of seconds, got {text!r}")
    return value


def _tracker_command_line(args: argparse.Namespace) -> list[str]:
    words = ["snakesense", "validate", "tracker", args.robot]
    for option in ("shape", "input", "tracker", "format", "units", "rate", "probe", "time_offset", "registration",
                   "calibration"):
        value = getattr(args, option)
        if value is not None:
            words += [f"--{option.replace('_', '-')}", f"{value:g}" if isinstance(value, float) else str(value)]
    if args.estimator != "direct":
        words += ["--estimator", args.estimator]
    words += timing_words(args)
    return words + ["--report", args.report]


def run_tracker(args: argparse.Namespace) -> int:
    """Run ``snakesense validate tracker``; 0 done, 2 bad input."""
    from ..validate.tracker import summary_lines as tracker_summary, validate_tracker

    if args.shape and (args.estimator != "direct" or args.calibration):
        print("snakesense: error: --estimator and --calibration go with --input (a SHAPE.csv is already computed)",
              file=sys.stderr)
        return 2
    try:
        check_timing_arguments(args)
        with ProgressBar(False if args.quiet else None, unit=" steps", units={"reading": " rows"}, describe=True,
                         delay=0.5) as bar:
            result = validate_tracker(args.robot, args.tracker, args.format, args.report, shape_path=args.shape,
                                      input_path=args.input, units=args.units, rate_hz=args.rate, probe=args.probe,
                                      time_offset_s=args.time_offset, registration_path=args.registration,
                                      estimator=args.estimator, calibration_path=args.calibration, trim_s=args.trim,
                                      threads=args.threads, progress=bar, command=_tracker_command_line(args),
                                      interpolate=args.interpolate, latency_ms=args.latency_ms)
    except (ValueError, OSError) as e:  # TrackerFileError, ValidationError, CsvError, RobotFileError, CalibrationError
        print(f"snakesense: error: {describe_error(e)}", file=sys.stderr)
        return 2
    if not args.quiet:
        for line in tracker_summary(result):
            print(f"snakesense validate tracker: {line}", file=sys.stderr)
        print(f"snakesense validate tracker: {result['frames']['compared']} frames compared; wrote "
              f"{Path(args.report) / 'report.html'}", file=sys.stderr)
    return 0
