"""``snakesense calibrate ROBOT.toml --input FILE -o calibration.toml``: each sensor's mounting from
the reference pose (the paper's rods) or from free motion (snakesense.calibration)."""

from __future__ import annotations

import argparse
import sys
from typing import Any

import numpy as np

from ..calibration import (HEADING_SPREAD_MAX_DEG, TILT_SPREAD_MAX_DEG, Recording, free_motion, parse_span,
                           read_recording, record_source, reference_pose, write_calibration)
from ..calibration.motion import MAX_UNCERTAINTY_DEG
from ..model import Robot
from ..model.calibration import Calibration
from ..sources import DEFAULT_MAX_AGE_MS
from .common import (CONVENTIONS, SOURCES_HELP, ProgressBar, add_timing_arguments, check_timing_arguments, positive,
                     stop_on_signals)

CALIBRATE_HELP = f"""\
methods (--method):
  reference  the reference pose (default): every platform held parallel to P0 (the paper's
             rods) and still. Checks the stillness (per sensor tilt spread <= {TILT_SPREAD_MAX_DEG:g} deg,
             heading spread <= {HEADING_SPREAD_MAX_DEG:g} deg; else exit 2 naming the sensor), averages each
             sensor's orientation on SO(3) and stores its full mounting so that every platform
             reads parallel to P0. The base sensor defines P0; --level-base: P0 is level,
             its heading from the base sensor (the paper's assumption).
  motion     free motion, no rods: every joint's relative rotation must be a U-joint rotation
             (no twist); least squares over all sensors at once. --reference START:END, a
             still stretch in the reference pose (1 s is enough), measures what motion cannot
             see (joint 1's and joint n's zeros); without it they stay as the robot file says,
             and the output states that assumption and its cost in mm. Exit 2 when the motion
             did not determine every direction to --max-uncertainty-deg.
Times (--window, --reference) are seconds from the input's first frame, START:END, either
may be left out (0.5:3, :3, 3:). FILE is anything shape or convert reads: ANGLES.csv, a CAN
log (.log .asc .blf .trc) or a WT901 capture (.wt901 .bin), also as replay:FILE. The file
format and the method: docs/formats.md, docs/calibration.md."""


def add_input_arguments(p: argparse.ArgumentParser) -> None:
    """--input FILE | --source SRC --seconds S, --window, --rate, --max-age-ms, --interpolate, --latency-ms
    (calibrate and check)."""
    p.add_argument("--input", metavar="FILE", help="a recording: ANGLES.csv, a CAN log or a WT901 capture")
    p.add_argument("--source", metavar="SRC", help="record live from a source instead (with --seconds)")
    p.add_argument("--seconds", type=positive, metavar="S", help="with --source: seconds to record")
    p.add_argument("--window", metavar="START:END", help="the stretch to use, seconds from the first frame "
                   "(default: all)")
    p.add_argument("--rate", type=positive, default=100.0, metavar="HZ",
                   help="frame rate for captures and sources (default 100 Hz)")
    p.add_argument("--max-age-ms", type=positive, default=DEFAULT_MAX_AGE_MS, metavar="MS",
                   help=f"a sensor is stale after MS without an orientation (default {DEFAULT_MAX_AGE_MS:g})")
    add_timing_arguments(p)


def read_input(args: argparse.Namespace, robot: Robot, quiet: bool) -> tuple[Recording, str]:
    """The recording of --input or --source (errors as ValueError: exit 2) and the input's name."""
    check_timing_arguments(args)
    if (args.input is None) == (args.source is None):
        raise ValueError("give either --input FILE or --source SRC --seconds S")
    if args.source is not None and args.seconds is None:
        raise ValueError("--source needs --seconds S (how long to record)")
    if args.input is not None and args.seconds is not None:
        raise ValueError("--seconds goes with --source, not with --input (use --window for a stretch of a file)")
    with ProgressBar(False if quiet else None, unit="", describe=True, delay=0.5) as bar:
        if args.input is not None:
            rec = read_recording(args.input, robot, rate_hz=args.rate, max_age_ms=args.max_age_ms, progress=bar,
                                 interpolate=args.interpolate, latency_ms=args.latency_ms)
            name = args.input
        else:
            if not quiet:
                print(f"snakesense: recording {args.seconds:g} s from {args.source}", file=sys.stderr, flush=True)
            with stop_on_signals() as stop:
                rec = record_source(args.source, robot, args.seconds, rate_hz=args.rate, max_age_ms=args.max_age_ms,
                                    stop=stop, progress=bar, interpolate=args.interpolate,
                                    latency_ms=args.latency_ms)
            name = args.source
    return rec, name


def register(sub: Any) -> None:
    fmt = argparse.RawDescriptionHelpFormatter
    p = sub.add_parser("calibrate", formatter_class=fmt, help="measure each sensor's mounting -> calibration file",
                       description="Measure every sensor's mounting on its platform from a recording (or a few "
                                   "seconds of a live source) and write a calibration file for --calibration "
                                   "(shape, run, validate) and robot.with_calibration().\n\n" + CALIBRATE_HELP
                                   + "\n\n" + SOURCES_HELP, epilog=CONVENTIONS)
    p.add_argument("robot", metavar="ROBOT.toml", help="robot description (docs/formats.md)")
    add_input_arguments(p)
    p.add_argument("--method", choices=("reference", "motion"), default="reference",
                   help="reference (the reference pose, default) or motion (free motion)")
    p.add_argument("--level-base", action="store_true", help="reference: P0 is level, its heading from the "
                   "base sensor (the paper's assumption); default: the base sensor defines P0")
    p.add_argument("--reference", metavar="START:END", help="motion: a still stretch in the reference pose "
                   "(all platforms parallel to P0) that fixes what motion cannot see")
    p.add_argument("--max-tilt-spread-deg", type=positive, default=TILT_SPREAD_MAX_DEG, metavar="DEG",
                   help=f"stillness limit of a sensor's tilt spread (default {TILT_SPREAD_MAX_DEG:g})")
    p.add_argument("--max-heading-spread-deg", type=positive, default=HEADING_SPREAD_MAX_DEG, metavar="DEG",
                   help=f"stillness limit of a sensor's heading spread (default {HEADING_SPREAD_MAX_DEG:g})")
    p.add_argument("--max-uncertainty-deg", type=positive, default=MAX_UNCERTAINTY_DEG, metavar="DEG",
                   help=f"motion: every estimated direction to this 1-sigma (default {MAX_UNCERTAINTY_DEG:g})")
    p.add_argument("-o", "--output", required=True, metavar="calibration.toml",
                   help="the calibration file (written only when the calibration succeeded)")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no summary")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    robot = Robot.from_toml(args.robot)
    if args.method == "motion" and args.level_base:
        raise ValueError("--level-base is for the reference-pose method (--method reference)")
    if args.method == "reference" and args.reference:
        raise ValueError("--reference is for --method motion (with --method reference, --window is the still stretch)")
    reference_span = parse_span(args.reference, "--reference") if args.reference else None
    window = parse_span(args.window, "--window") if args.window else (None, None)
    rec, name = read_input(args, robot, args.quiet)
    used = rec.window(*window) if args.window else rec
    limits = dict(max_tilt_spread_deg=args.max_tilt_spread_deg, max_heading_spread_deg=args.max_heading_spread_deg)
    if args.method == "reference":
        cal = reference_pose(robot, used, level_base=args.level_base, input_name=name, **limits)
        report = None
    else:
        reference = rec.window(*reference_span, what="reference stretch") if reference_span else None
        cal, report = free_motion(robot, used, reference, max_uncertainty_deg=args.max_uncertainty_deg,
                                  input_name=name, **limits)
    write_calibration(cal, args.output)
    if not args.quiet:
        for line in summary_lines(cal, report):
            print(f"snakesense calibrate: {line}", file=sys.stderr)
        print(f"snakesense calibrate: wrote {args.output}", file=sys.stderr)
    return 0


def _v(values: Any, spec: str = ".3f") -> str:
    return "[" + ", ".join(format(float(v), spec) for v in values) + "]"


def summary_lines(cal: Calibration, report: Any = None) -> list[str]:
    """What a person reads after a calibration: per sensor and per joint, then the assumptions."""
    start, end = cal.window_s
    method = {"reference": "the reference pose", "motion": "free motion"}[cal.method]
    base = {"sensor": "the base sensor defines P0", "level": "P0 level, its heading from the base sensor",
            "joints": "P0 from joint 1's axes"}[cal.base]
    lines = [f"{method} of robot '{cal.robot}', {cal.frames} frames ({start:.2f}:{end:.2f} s of {cal.input}"
             + (f", reference {cal.reference_s[0]:.2f}:{cal.reference_s[1]:.2f} s" if cal.reference_s else "")
             + f"); {base}"]
    for s in cal.sensors:
        extra = ""
        if "tilt_spread_deg" in s.residuals:
            extra = (f", spread tilt {s.residuals['tilt_spread_deg']:.3f} heading "
                     f"{s.residuals['heading_spread_deg']:.3f} deg")
        sigma = f", +-{_v(s.uncertainty_deg)} deg (x y z)" if s.uncertainty_deg is not None else ""
        lines.append(f"  P{s.platform}: rpy_deg {_v(s.rpy_deg)}, {s.change_deg:.3f} deg from the robot file{sigma}{extra}")
    for j in cal.joints:
        v = j.values
        if "x_mean_before_deg" in v and "twist_mean_before_deg" in v:
            lines.append(f"  joint {j.joint}: read in the window before (theta_x, theta_y) ({v['x_mean_before_deg']:.3f}, "
                         f"{v['y_mean_before_deg']:.3f}) deg, twist {v['twist_mean_before_deg']:.3f} deg; after "
                         f"({v['x_mean_after_deg']:.3f}, {v['y_mean_after_deg']:.3f}), twist "
                         f"{v['twist_mean_after_deg']:.3f} deg (RMS {v['twist_rms_before_deg']:.2f} -> "
                         f"{v['twist_rms_after_deg']:.2f} deg)")
        else:
            text = f"  joint {j.joint}: twist RMS {v['twist_rms_before_deg']:.2f} -> {v['twist_rms_after_deg']:.2f} deg"
            if "x_mean_before_deg" in v:
                text += (f"; in the reference stretch (theta_x, theta_y) ({v['x_mean_before_deg']:.3f}, "
                         f"{v['y_mean_before_deg']:.3f}) -> ({v['x_mean_after_deg']:.3f}, {v['y_mean_after_deg']:.3f}) deg")
            lines.append(text)
    if report is not None:
        lines.append(f"  {report.frames} motion frames, {report.iterations} Gauss-Newton steps; twist RMS over all joints "
                     f"{float(np.sqrt(np.mean(report.twist_rms_before_deg ** 2))):.2f} -> "
                     f"{float(np.sqrt(np.mean(report.twist_rms_after_deg ** 2))):.2f} deg")
    for a in cal.assumptions:
        lines.append(f"assumption: {a}")
    return lines
