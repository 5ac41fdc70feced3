"""``snakesense record --source SRC -o FILE``: a source's raw frames or bytes to a capture file, or its
decoded samples to MCAP."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ..model import Robot
from ..sim.live import sim_bus
from ..sources.capture import record
from .common import CONVENTIONS, SOURCE_HELP, SOURCES_HELP, positive, stop_on_signals


def register(sub: Any) -> None:
    fmt = argparse.RawDescriptionHelpFormatter
    p = sub.add_parser("record", formatter_class=fmt, help="record a CAN bus or serial sensors to a file",
                       description="Record the raw frames of a CAN source to a python-can log (the format "
                                   "by the suffix: .log candump -L, .asc, .blf, .trc), or the bytes of a "
                                   "serial source to a WT901 capture (.wt901), until Ctrl-C, SIGTERM or "
                                   "--seconds. A simulated source (sim[:MOTION], needs --robot) is recorded "
                                   "as the CAN frames its nodes would send (docs/can.md). -o capture.mcap "
                                   "records any source's decoded samples as MCAP (/snakesense/samples, the "
                                   "robot's URDF; docs/formats.md#mcap) for Foxglove and replay:capture.mcap; "
                                   "give --robot, else the file names a robot of 64 sensors. The file is closed "
                                   "properly on every stop: complete and readable.\n\n" + SOURCES_HELP,
                       epilog=CONVENTIONS)
    p.add_argument("--source", required=True, metavar="SRC", help=SOURCE_HELP)
    p.add_argument("-o", "--output", required=True, metavar="capture.log", help="the recording, its format by the "
                   "suffix: .log, .asc, .blf, .trc (CAN), .wt901 (serial), .mcap (any source's samples); not "
                   "replaced unless --overwrite")
    p.add_argument("--seconds", type=positive, metavar="N", help="stop after N seconds")
    p.add_argument("--robot", metavar="ROBOT.toml", help="robot description (serial: maps ports to platforms; "
                   "sim: the robot simulated)")
    p.add_argument("--fast", action="store_true", help="replay: and sim: sources: as fast as possible, not in real "
                   "time")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output file")
    p.add_argument("--quiet", action="store_true", help="no messages")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    robot = Robot.from_toml(args.robot) if args.robot else None

    def started() -> None:
        if not args.quiet:
            print(f"snakesense: recording {args.source} to {args.output}; Ctrl-C to stop", file=sys.stderr,
                  flush=True)

    open_bus = None
    if args.source.partition(":")[0] == "sim":  # the simulated network's CAN frames
        def open_bus() -> Any:
            return sim_bus(args.source, robot, fast=args.fast, seconds=args.seconds)

    with stop_on_signals() as stop:
        stats = record(args.source, args.output, seconds=args.seconds, robot=robot, fast=args.fast,
                       overwrite=args.overwrite, started=started, stop=stop, open_bus=open_bus)
    if not args.quiet:
        what = (f"{stats.samples} samples" if Path(args.output).suffix.lower() == ".mcap" else
                f"{stats.bytes} bytes" if args.source.startswith("serial:") else f"{stats.frames} frames")
        problems = ", ".join(f"{k} {v}" for k, v in stats.counters.items() if v)
        print(f"snakesense: recorded {what} in {stats.seconds:.1f} s to {args.output}"
              f"{f' ({problems})' if problems else ''}", file=sys.stderr)
    return 0
