"""``snakesense demo``: the live viewer on the built-in simulated robot (snakesense.sim.demo)."""

from __future__ import annotations

import argparse
from typing import Any

from ..sim.demo import DEMO_LENGTH_MM, DEMO_MODULES, demo_robot, demo_source
from .common import CONVENTIONS
from .run import add_live_options, run_live


def register(subparsers: Any) -> None:
    fmt = argparse.RawDescriptionHelpFormatter
    p = subparsers.add_parser(
        "demo", formatter_class=fmt, help="the live viewer on a simulated 10-module robot",
        description=f"A built-in robot of {DEMO_MODULES} modules (d1 = d2 = {DEMO_LENGTH_MM:g} mm) moving at "
                    "random on the simulated WT901 network (the datasheet's noise, with light magnetic "
                    "disturbance now and then), served like `snakesense run`: open the printed address.",
        epilog=CONVENTIONS)
    add_live_options(p, demo=True)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    robot = demo_robot()
    source = demo_source(robot)
    run_live(robot, source, rate_hz=args.rate, max_age_ms=args.max_age_ms, record=args.record, host=args.host,
             port=args.port, serve=not args.no_server, open_browser=args.open, seconds=args.seconds,
             quiet=args.quiet, title="snakesense demo")
    return 0
