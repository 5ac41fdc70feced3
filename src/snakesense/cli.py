"""The ``snakesense`` command line: shape, urdf, run, demo, record, convert, sensors, wt901, simulate, validate."""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

import snakesense

from .argtypes import non_negative_int as _threads, positive as _positive
from .assembler import DEFAULT_MAX_AGE_MS
from .csvio import CsvError, ShapeWriter, atomic_output, read_angles, shape_columns
from .robot import Robot, RobotFileError
from . import runcmd, wt901_tool
from .sim import cli_simulate
from . import validate

CONVENTIONS = """\
units and conventions:
  lengths in mm, angles in degrees, time t_s in seconds.
  Sensor i sits on platform Pi (P0 = base). Sensor angles are the WT901's roll, pitch,
  yaw: R = Rz(yaw) Ry(pitch) Rx(roll), platform-to-world. Joint angles theta_x, theta_y
  per module: R = Ry(theta_y) Rx(theta_x) for joint_order "yx" (default), Rx Ry for "xy".
  Output poses of P1..Pn and G are in the base platform's frame P0; twist is the part of
  a relative rotation a U-joint cannot make (about z), a sign of sensor misalignment.
  Details: docs/conventions.md; file formats: docs/formats.md."""

SHAPE_HELP = """\
Reads ANGLES.csv (t_s and, per sensor i = 0..n, si_roll_deg, si_pitch_deg, si_yaw_deg,
or si_qw, si_qx, si_qy, si_qz; any column order, other columns ignored) and writes
SHAPE.csv: t_s, j1_x_deg, j1_y_deg, ..., then pj_x_mm, pj_y_mm, pj_z_mm, pj_roll_deg,
pj_pitch_deg, pj_yaw_deg for j = 1..n and the same six for g_ (6 decimals).
The output appears only when the whole input was read without error."""


@dataclass
class ShapeStats:
    """What ``run_shape`` saw: counts, ranges and time spent (seconds) per stage."""

    rows: int = 0
    seconds: float = 0.0
    t_first_s: float = float("nan")
    t_last_s: float = float("nan")
    g_min_mm: np.ndarray = field(default_factory=lambda: np.full(3, np.inf))
    g_max_mm: np.ndarray = field(default_factory=lambda: np.full(3, -np.inf))
    max_abs_joint_deg: np.ndarray = field(default_factory=lambda: np.zeros(2))  # theta_x, theta_y
    max_twist_deg: float = 0.0  # signed value of the largest |twist|
    max_twist_joint: int = 0
    max_twist_t_s: float = float("nan")
    read_s: float = 0.0
    compute_s: float = 0.0
    write_s: float = 0.0

    def add(self, t_s: np.ndarray, shape: snakesense.Shape) -> None:
        if self.rows == 0:
            self.t_first_s = float(t_s[0])
        self.t_last_s = float(t_s[-1])
        self.rows += len(t_s)
        g = shape.g_xyz_mm
        self.g_min_mm = np.minimum(self.g_min_mm, g.min(axis=0))
        self.g_max_mm = np.maximum(self.g_max_mm, g.max(axis=0))
        self.max_abs_joint_deg = np.maximum(self.max_abs_joint_deg, np.abs(shape.joint_deg).max(axis=(0, 1)))
        k, j = np.unravel_index(np.argmax(np.abs(shape.twist_deg)), shape.twist_deg.shape)
        if abs(shape.twist_deg[k, j]) > abs(self.max_twist_deg) or self.max_twist_joint == 0:
            self.max_twist_deg = float(shape.twist_deg[k, j])
            self.max_twist_joint = int(j) + 1
            self.max_twist_t_s = float(t_s[k])


def run_shape(robot: Robot, angles_path: str | Path, output_path: str | Path, threads: int = 0,
              progress: bool | None = None, chunk_rows: int = 20000) -> ShapeStats:
    """Stream ANGLES.csv through robot.shape into SHAPE.csv (written atomically), chunk by chunk.

    progress: True/False to force the tqdm bar on/off, None to show it only on a terminal.
    """
    from tqdm import tqdm

    if Path(output_path).resolve() == Path(angles_path).resolve():
        raise ValueError(f"{output_path}: the output would overwrite the input")
    stats = ShapeStats()
    start = time.perf_counter()
    with read_angles(angles_path, robot, chunk_rows) as reader, atomic_output(output_path) as out, tqdm(
        total=reader.rows_total_estimate, unit=" rows", unit_scale=True, file=sys.stderr,
        disable=None if progress is None else not progress, leave=False, dynamic_ncols=True,
    ) as bar:
        writer = ShapeWriter(out, robot)
        compute = robot.shape if reader.kind == "euler" else robot.shape_from_quaternion
        chunks = iter(reader)
        while True:
            t0 = time.perf_counter()
            chunk = next(chunks, None)
            t1 = time.perf_counter()
            stats.read_s += t1 - t0
            if chunk is None:
                break
            try:
                shape = compute(chunk.angles, threads=threads)
            except ValueError as e:  # the reader checks cells; anything left is named by row here
                raise CsvError(f"{angles_path}:{chunk.line[0]}-{chunk.line[-1]}: {e}") from None
            stats.add(chunk.t_s, shape)
            t2 = time.perf_counter()
            stats.compute_s += t2 - t1
            writer.write(chunk.t_s, shape)
            stats.write_s += time.perf_counter() - t2
            if bar.total is not None and bar.n + len(chunk) > bar.total:  # the estimate was low
                bar.total = bar.n + len(chunk)
            bar.update(len(chunk))
        t0 = time.perf_counter()
    stats.write_s += time.perf_counter() - t0  # flush, fsync and rename
    stats.seconds = time.perf_counter() - start
    return stats


# ---- subcommands ----

def _cmd_shape(args: argparse.Namespace) -> int:
    robot = Robot.from_toml(args.robot)
    stats = run_shape(robot, args.angles, args.output, threads=args.threads, progress=False if args.quiet else None)
    if not args.quiet:
        rate = stats.rows / stats.seconds if stats.seconds > 0 else float("inf")
        twist = (f"max |twist| {abs(stats.max_twist_deg):.3f} deg on joint {stats.max_twist_joint} "
                 f"(t_s {stats.max_twist_t_s:g})" if stats.rows else "no rows")
        print(f"snakesense: {stats.rows} rows in {stats.seconds:.2f} s ({rate:,.0f} rows/s; read "
              f"{stats.read_s:.2f} s, compute {stats.compute_s:.2f} s, write {stats.write_s:.2f} s); "
              f"{twist}; wrote {args.output}", file=sys.stderr)
    return 0


def _cmd_urdf(args: argparse.Namespace) -> int:
    text = Robot.from_toml(args.robot).to_urdf()
    if args.output == "-":
        sys.stdout.write(text)
        sys.stdout.flush()
    else:
        with atomic_output(args.output, "w") as f:
            f.write(text)
    return 0


SOURCES_HELP = """\
sources (--source):
  can:INTERFACE:CHANNEL[@BITRATE]  a CAN bus through python-can, e.g. can:socketcan:can0,
                                   can:pcan:PCAN_USBBUS1@1M, can:virtual:bench (default 1 Mbit/s
                                   where the program sets the bit rate)
  serial:PORT[,PORT...]            one WT901 per serial port, e.g. serial:/dev/ttyUSB0,/dev/ttyUSB1
  replay:FILE                      a recording: .log .asc .blf .trc (python-can), .wt901, .csv
The snakesense CAN protocol, WitMotion CAN sensors and bus load: docs/can.md."""


def _cmd_record(args: argparse.Namespace) -> int:
    from .capture import record

    robot = Robot.from_toml(args.robot) if args.robot else None

    def started() -> None:
        if not args.quiet:
            print(f"snakesense: recording {args.source} to {args.output}; Ctrl-C to stop", file=sys.stderr,
                  flush=True)

    stats = record(args.source, args.output, seconds=args.seconds, robot=robot, fast=args.fast,
                   overwrite=args.overwrite, started=started)
    if not args.quiet:
        what = f"{stats.bytes} bytes" if args.source.startswith("serial:") else f"{stats.frames} frames"
        problems = ", ".join(f"{k} {v}" for k, v in stats.counters.items() if v)
        print(f"snakesense: recorded {what} in {stats.seconds:.1f} s to {args.output}"
              f"{f' ({problems})' if problems else ''}", file=sys.stderr)
    return 0


def _cmd_convert(args: argparse.Namespace) -> int:
    from .capture import convert

    robot = Robot.from_toml(args.robot)
    s = convert(args.capture, robot, args.output, rate_hz=args.rate, max_age_ms=args.max_age_ms,
                progress=False if args.quiet else None)
    if not args.quiet:
        def per_sensor(values: np.ndarray) -> str:
            return ", ".join(f"P{p} {int(v)}" for p, v in enumerate(values) if v) or "none"

        counts = ", ".join(f"{k} {v}" for k, v in s.counters.items() if v)
        print(f"snakesense: {s.rows} rows at {args.rate:g} Hz (t_s {s.t_first_s:.3f} .. {s.t_last_s:.3f}) in "
              f"{s.seconds:.2f} s; {s.skipped_leading} frames before every sensor was heard skipped; rows with "
              f"a stale sensor: {s.stale_rows} ({per_sensor(s.stale_per_sensor)}); drops: {per_sensor(s.drops)}; "
              f"source: {counts or 'no counts'}; wrote {args.output}", file=sys.stderr)
    return 0


def _cmd_sensors(args: argparse.Namespace) -> int:
    from .capture import watch_sensors

    robot = Robot.from_toml(args.robot) if args.robot else None
    watch_sensors(args.source, robot, sys.stdout, seconds=args.seconds, rate_hz=args.rate,
                  max_age_ms=args.max_age_ms, fast=args.fast)
    return 0


def add_frame_arguments(p: argparse.ArgumentParser) -> None:
    """--rate and --max-age-ms of every command that assembles frames from a source."""
    p.add_argument("--rate", type=_positive, default=100.0, metavar="HZ", help="frame rate (default 100 Hz)")
    p.add_argument("--max-age-ms", type=_positive, default=DEFAULT_MAX_AGE_MS, metavar="MS",
                   help=f"a sensor is stale after MS without an orientation (default {DEFAULT_MAX_AGE_MS:g})")


def build_parser() -> argparse.ArgumentParser:
    fmt = argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(
        prog="snakesense", formatter_class=fmt,
        description="Shape sensing of snake-like robots from a network of WT901 AHRS IMUs: "
                    "one IMU per platform P0..Pn of n 2-DoF modules in series.",
        epilog=CONVENTIONS)
    parser.add_argument("--version", action="version", version=f"snakesense {snakesense.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    p = sub.add_parser("shape", formatter_class=fmt, help="sensor angles CSV -> joint angles and poses CSV",
                       description="Compute the robot's shape for every row of a sensor-angles CSV.\n\n" + SHAPE_HELP,
                       epilog=CONVENTIONS)
    p.add_argument("robot", metavar="ROBOT.toml", help="robot description (docs/formats.md)")
    p.add_argument("angles", metavar="ANGLES.csv", help="sensor angles, one row per frame")
    p.add_argument("-o", "--output", metavar="SHAPE.csv", required=True, help="output CSV (replaced atomically)")
    p.add_argument("--threads", type=_threads, default=0, metavar="N", help="worker threads (default 0: all cores)")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no summary line")
    p.set_defaults(func=_cmd_shape)

    p = sub.add_parser("urdf", formatter_class=fmt, help="export the robot as URDF",
                       description="Write the robot as URDF (lengths in metres, angles in radians): links "
                                   "p0..pN and g, revolute joints j<k>_y and j<k>_x in the joint order.",
                       epilog=CONVENTIONS)
    p.add_argument("robot", metavar="ROBOT.toml", help="robot description (docs/formats.md)")
    p.add_argument("-o", "--output", metavar="robot.urdf", required=True, help="output file, - for stdout")
    p.set_defaults(func=_cmd_urdf)


    p = sub.add_parser("record", formatter_class=fmt, help="record a CAN bus or serial sensors to a file",
                       description="Record the raw frames of a CAN source to a python-can log (the format "
                                   "by the suffix: .log candump -L, .asc, .blf, .trc), or the bytes of a "
                                   "serial source to a WT901 capture (.wt901), until Ctrl-C, SIGTERM or "
                                   "--seconds. The file is closed properly on every stop: complete and "
                                   "readable.\n\n" + SOURCES_HELP,
                       epilog=CONVENTIONS)
    p.add_argument("--source", required=True, metavar="SRC", help="can:..., serial:... or replay:LOG (see above)")
    p.add_argument("-o", "--output", required=True, metavar="capture.log", help="the recording (not replaced "
                   "unless --overwrite)")
    p.add_argument("--seconds", type=_positive, metavar="N", help="stop after N seconds")
    p.add_argument("--robot", metavar="ROBOT.toml", help="robot description (serial: maps ports to platforms)")
    p.add_argument("--fast", action="store_true", help="replay: sources: as fast as possible, not in real time")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output file")
    p.add_argument("--quiet", action="store_true", help="no messages")
    p.set_defaults(func=_cmd_record)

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
    p.set_defaults(func=_cmd_convert)

    p = sub.add_parser("sensors", formatter_class=fmt, help="live table of the sensors of a source",
                       description="Show every sensor's state (ok, stale, missing), orientation rate, age of "
                                   "its latest orientation, samples, counter drops, checksum errors and "
                                   "status flags, about twice a second (redrawn on a terminal, plain lines "
                                   "otherwise), until Ctrl-C, --seconds or the end of a replay. Without "
                                   "--robot, sensor i is CAN node i and only sensors heard are shown.\n\n"
                                   + SOURCES_HELP,
                       epilog=CONVENTIONS)
    p.add_argument("--source", required=True, metavar="SRC", help="can:..., serial:... or replay:FILE (see above)")
    p.add_argument("--robot", metavar="ROBOT.toml", help="robot description (docs/formats.md)")
    p.add_argument("--seconds", type=_positive, metavar="N", help="stop after N seconds")
    add_frame_arguments(p)
    p.add_argument("--fast", action="store_true", help="replay: sources: as fast as possible")
    p.set_defaults(func=_cmd_sensors)
    runcmd.register(sub)
    wt901_tool.register(sub)
    cli_simulate.register(sub)
    validate.register(sub)
    return parser


def _describe(e: BaseException) -> str:
    if isinstance(e, OSError) and e.strerror:
        return f"{e.filename}: {e.strerror}" if e.filename else e.strerror
    return str(e)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (0 ok, 2 bad input, 130 interrupted)."""
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (RobotFileError, CsvError, ValueError, OSError) as e:
        if isinstance(e, BrokenPipeError):
            return 1
        print(f"snakesense: error: {_describe(e)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("snakesense: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
