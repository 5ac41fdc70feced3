"""``snakesense simulate ROBOT.toml``: the simulated sensor network to files or live (snakesense.sim).

    snakesense simulate robot.toml --seconds 60 --motion arbitrary --seed 1 -o angles.csv --truth truth.csv
    snakesense simulate robot.toml --seconds 20 -o capture.blf
    snakesense simulate robot.toml --seconds 30 --to can:udp_multicast:239.74.163.2
    snakesense simulate robot.toml --seconds 30 --to serial

Outputs (any combination; at least one): ``-o FILE`` in the format of its suffix (ANGLES.csv, a
CAN log, Parquet or MCAP: snakesense.sim.simulate.OUTPUTS) and ``--truth truth.csv`` (written to temporary names and
renamed when complete; on any error neither appears), ``--to
can:INTERFACE:CHANNEL[@BITRATE]`` / ``--to serial``: every sample in real time, as snakesense CAN
frames or as WT901 byte streams on pseudo-terminals (snakesense.sim.live), until the motion ends
or Ctrl-C / SIGTERM; files are written first. Errors exit with status 2.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import time
from pathlib import Path
from typing import Any

from ..io.atomic import atomic_output
from ..model import Robot, RobotFileError
from ..sim.live import CanTransmitter, PtyTransmitter, play
from ..sim.motion import MOTION_KINDS
from ..sim.simulate import DEFAULT_SECONDS, OUTPUTS, Simulation, output_for, simulate, write_outputs
from ..sim.tracker import load_tracker_profile, simulate_tracker, write_tracker
from ..sources.can import parse_can_uri
from .common import describe_error, non_negative, non_negative_int, positive, stop_on_signals

DESCRIPTION = """\
Simulate a robot moving (--motion) and its WT901 sensors, one per platform P0..Pn (--profile),
and write what they measured and the ground truth, or send the samples live in real time:

  -o angles.csv      ANGLES.csv at --rate, rows as the frame assembler builds them (each row
                     holds every sensor's latest sample; docs/formats.md)
  -o capture.blf     every sample as the CAN frame its node sends (the snakesense CAN protocol,
                     docs/can.md), stamped with its arrival time: a python-can log by the suffix,
                     .log (candump -L), .asc, .blf or .trc, to try replay:, convert and record
                     without a bus
  -o angles.parquet  the ANGLES.csv rows as a Parquet table (float64, for pandas, polars, DuckDB)
  -o angles.mcap     the same rows as MCAP for Foxglove (samples, the shape, /tf, the URDF) and
                     replay:angles.mcap (docs/formats.md#mcap)
  --truth truth.csv  at the same t_s, the true joint angles and poses of P1..Pn and G in the
                     SHAPE.csv format, from the virtual robot (Pinocchio)
  --tracker FILE     what a Polhemus Patriot with its probe on G would have recorded (60 Hz
                     ASCII records; --tracker-profile: latency, source pose, probe offset, noise)
  --to DEST          every sample in real time on a CAN bus or on pseudo-terminals, until the
                     motion ends or Ctrl-C (files are written first)

The same --seed gives the same output, byte for byte (a .asc log but for the date python-can
writes on its first line). Errors exit with status 2 and write no file."""

EPILOG = """\
destinations (--to):
  can:INTERFACE:CHANNEL[@BITRATE]  the snakesense CAN protocol (docs/can.md) on a python-can bus,
                                   e.g. can:socketcan:can0, can:udp_multicast:239.74.163.2 (other
                                   processes on this machine), can:virtual:NAME (this process only)
  serial                           one pseudo-terminal per sensor with the WT901 byte stream; the
                                   ports are printed, with the serial: source that reads them
The sensor model and its profile keys: docs/simulation.md. File formats: docs/formats.md."""



def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``simulate`` subcommand to an argparse subparsers object; returns its parser."""
    fmt = argparse.RawDescriptionHelpFormatter
    p = subparsers.add_parser(
        "simulate", formatter_class=fmt, help="simulate the robot's WT901 network: angles CSV + truth, or live",
        description=DESCRIPTION,
        epilog=EPILOG)
    p.add_argument("robot", metavar="ROBOT.toml", help="robot description (docs/formats.md)")
    p.add_argument("--seconds", type=positive, metavar="S",
                   help=f"length of the motion (default {DEFAULT_SECONDS:g}; --motion csv: the file's length)")
    p.add_argument("--rate", type=positive, default=100.0, metavar="HZ",
                   help="rows per second of -o angles.csv and --truth (default 100; a CAN log holds every "
                        "sample); the sensors' own rate is the profile's rate_hz")
    p.add_argument("--motion", choices=MOTION_KINDS, metavar="KIND",
                   help=f"{', '.join(MOTION_KINDS)} (default random; csv with --motion-csv)")
    p.add_argument("--motion-csv", metavar="FILE", help="joint trajectory: t_s, j1_x_deg, j1_y_deg, ... "
                   "(the joint columns of SHAPE.csv; a truth file plays back)")
    p.add_argument("--profile", metavar="PROFILE.toml", help="sensor profile (default: the WT901 datasheet "
                   "values; keys left out keep them)")
    p.add_argument("--seed", type=non_negative_int, default=0, metavar="N", help="random seed (default 0)")
    p.add_argument("--still", type=non_negative, default=0.0, metavar="S",
                   help="hold the calibration pose (all platforms parallel to P0) for S seconds first")
    p.add_argument("-o", "--output", metavar="FILE", help="what the sensors sent, in the format of the suffix: "
                   f"{', '.join(OUTPUTS)} (see above; replaced atomically)")
    p.add_argument("--truth", metavar="truth.csv", help="the true joint angles and poses (replaced atomically)")
    p.add_argument("--tracker", metavar="patriot.txt", help="what a Polhemus Patriot with its probe on G would have "
                   "recorded (ASCII records; the tracker model: docs/simulation.md; replaced atomically)")
    p.add_argument("--tracker-profile", metavar="TRACKER.toml", help="the tracker model's profile (default: "
                   "snakesense/data/patriot_profile.toml; keys left out keep its values)")
    p.add_argument("--to", metavar="DEST", help="send live in real time: can:INTERFACE:CHANNEL[@BITRATE] or "
                   "serial (see below)")
    p.add_argument("--quiet", action="store_true", help="no summary lines")
    p.set_defaults(func=run)
    return p


class _Refused(ValueError):
    """Bad arguments found before any work."""


def _check_outputs(args: argparse.Namespace) -> list[Path]:
    outputs = [Path(p) for p in (args.output, args.truth, args.tracker) if p]
    inputs = [Path(p) for p in (args.robot, args.profile, args.motion_csv, args.tracker_profile) if p]
    resolved = [p.resolve() for p in outputs]
    if len(set(resolved)) < len(resolved):
        raise _Refused(f"two outputs are the same file (-o, --truth, --tracker): {outputs[0]}")
    if args.output:
        output_for(args.output)  # a ValueError naming the suffixes there are
    for path, full in zip(outputs, resolved):
        if any(full == q.resolve() for q in inputs):
            raise _Refused(f"{path}: the output would overwrite an input")
        if path.is_dir():
            raise _Refused(f"{path}: is a directory")
        if not full.parent.is_dir():
            raise _Refused(f"{path}: no such directory: {path.parent}")
    return outputs


def _destination(to: str | None) -> str | None:
    if to is None or to == "serial":
        return to
    if to.startswith("can:"):
        parse_can_uri(to)  # SourceError naming the wrong part
        return to
    raise _Refused(f"--to {to!r}: expected can:INTERFACE:CHANNEL[@BITRATE] (e.g. can:socketcan:can0, "
                   f"can:udp_multicast:239.74.163.2) or serial")


def run(args: argparse.Namespace) -> int:
    """Run ``snakesense simulate``; 0 when done (or stopped by Ctrl-C while live), 2 on bad input."""
    try:
        return _run(args)
    except (RobotFileError, ValueError, OSError, ImportError) as e:  # MotionError, ProfileError, SourceError
        print(f"snakesense: error: {describe_error(e)}", file=sys.stderr)
        return 2


def _run(args: argparse.Namespace) -> int:
    motion = args.motion or ("csv" if args.motion_csv else "random")
    if motion == "csv" and not args.motion_csv:
        raise _Refused("--motion csv needs --motion-csv FILE (a joint trajectory CSV)")
    if motion != "csv" and args.motion_csv:
        raise _Refused(f"--motion-csv goes with --motion csv, not --motion {motion}")
    if not (args.output or args.truth or args.tracker or args.to):
        raise _Refused("nothing to do: give -o angles.csv, --truth truth.csv, --tracker patriot.txt and/or --to DEST")
    if args.tracker_profile and not args.tracker:
        raise _Refused("--tracker-profile goes with --tracker FILE")
    destination = _destination(args.to)
    _check_outputs(args)
    tracker_model = load_tracker_profile(args.tracker_profile) if args.tracker else None  # fails before any file
    seconds = args.seconds if args.seconds is not None else (None if motion == "csv" else DEFAULT_SECONDS)

    robot = Robot.from_toml(args.robot)
    started = time.perf_counter()
    sim = simulate(robot, motion=motion, seconds=seconds, seed=args.seed, profile=args.profile,
                   still_s=args.still, motion_csv=args.motion_csv)
    say = (lambda text: None) if args.quiet else (lambda text: print(f"snakesense: {text}", file=sys.stderr,
                                                                       flush=True))
    transmitter = None if destination is None else _open_destination(destination, robot)  # fails before any file
    try:
        if args.output or args.truth:
            _write_files(sim, args, motion, started, say)
        if tracker_model is not None:
            record = simulate_tracker(sim, tracker_model)
            write_tracker(args.tracker, record, tracker_model)
            say(f"simulated a {tracker_model.name} tracker with its probe on G ({tracker_model.rate_hz:g} Hz, latency "
                f"{tracker_model.latency_ms:g} ms): {len(record.t_s)} records to {args.tracker}")
        if transmitter is not None:
            _live(sim, transmitter, destination, say)
    finally:
        if transmitter is not None:
            transmitter.close()
    return 0


def _write_files(sim: Simulation, args: argparse.Namespace, motion: str, started: float, say: Any) -> None:
    robot = sim.robot
    wrote = []
    with contextlib.ExitStack() as files:  # all renamed into place only when all are complete
        output = (args.output, files.enter_context(atomic_output(args.output))) if args.output else None
        truth = files.enter_context(atomic_output(args.truth)) if args.truth else None
        what, truth_rows = write_outputs(sim, args.rate, output, truth)  # streamed, a stretch at a time
        if args.output:
            wrote.append(f"{what} to {args.output}")
        if args.truth:
            wrote.append(f"the truth ({truth_rows} rows at {args.rate:g} Hz) to {args.truth}")
    say(f"simulated {robot.sensor_count} sensors of '{robot.name}' ({sim.profile.name} profile, "
        f"{sim.profile.rate_hz:g} Hz) over {sim.duration_s:g} s of {motion} motion, seed {args.seed}: "
        f"{sim.samples_total - sim.samples_dropped} samples ({sim.samples_dropped} dropped) in "
        f"{time.perf_counter() - started:.2f} s; wrote {' and '.join(wrote)}")


def _open_destination(destination: str, robot: Robot) -> Any:
    return PtyTransmitter(robot) if destination == "serial" else CanTransmitter(destination, robot)


def _live(sim: Simulation, transmitter: Any, destination: str, say: Any) -> None:
    robot = sim.robot
    # Catch Ctrl-C / SIGTERM before printing the ports: a caller that starts reading on the printed
    # paths may stop us at once, and that must end the play cleanly, not interrupt it.
    with stop_on_signals() as stop:
        if destination == "serial":
            print(f"snakesense simulate: {robot.sensor_count} sensors on pseudo-terminals "
                  f"(WT901 at {sim.profile.rate_hz:g} Hz, 115200 baud):")
            for i, (link, name) in enumerate(zip(transmitter.links, transmitter.slave_names)):
                print(f"  P{i} {link} -> {name}")
            print(f"  source: {transmitter.source_uri}", flush=True)
            what = "WT901 byte streams on pseudo-terminals"
        else:
            what = f"snakesense CAN frames on {destination}"
        say(f"sending {what} in real time for {sim.duration_s:g} s; Ctrl-C to stop")
        stats = play(sim.samples(), transmitter, stop=stop, t_start_s=0.0)
    sent = transmitter.stats
    problems = ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in (
        ("send_errors", sent.send_errors), ("unsendable", sent.unsendable), ("bytes_dropped", sent.bytes_dropped))
        if v)
    say(f"{'stopped' if stats.stopped else 'done'}: sent {sent.samples} samples in {stats.seconds:.1f} s "
        f"(at most {stats.max_late_s * 1000:.1f} ms late){f'; {problems}' if problems else ''}")
