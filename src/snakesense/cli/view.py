"""``snakesense view [ROBOT]``: the 3D viewer on the frames a robot publishes on Zenoh (docs/distributed.md)."""

from __future__ import annotations

import argparse
import sys
import webbrowser
from typing import Any

from ..live.session import DEFAULT_HOST, DEFAULT_PORT
from ..live.zenoh import view
from .common import port, positive, stop_on_signals
from .run import add_zenoh_options, zenoh_options


def register(sub: Any) -> None:
    p = sub.add_parser("view", help="the viewer on a robot publishing on Zenoh (run --publish zenoh elsewhere)",
                       description="Serve the 3D viewer and the API (docs/api.md) on the frames that ROBOT publishes "
                                   "on Zenoh (snakesense/ROBOT/shape), as computed on the robot's computer, until "
                                   "Ctrl-C or --seconds. Without ROBOT: the only robot alive on the network. /api/robots lists "
                                   "the robots alive.")
    p.add_argument("robot", nargs="?", metavar="ROBOT", help="the robot's name (its robot file's name)")
    p.add_argument("--host", default=DEFAULT_HOST, help=f"address to serve on (default {DEFAULT_HOST})")
    p.add_argument("--port", type=port, default=DEFAULT_PORT, help=f"port (default {DEFAULT_PORT}; 0: a free port)")
    p.add_argument("--open", action="store_true", help="open the viewer in the browser")
    p.add_argument("--seconds", type=positive, metavar="S", help="stop after S seconds")
    add_zenoh_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    def started(server: Any, name: str) -> None:
        print(f"snakesense: robot {name} (zenoh): serving the viewer at {server.url}\nsnakesense: Ctrl-C to stop",
              file=sys.stderr, flush=True)
        if args.open:
            webbrowser.open(server.url)

    with stop_on_signals() as stop:
        frames = view(args.robot, zenoh_options(args), host=args.host, port=args.port, stop=stop, seconds=args.seconds,
                      on_started=started)
    print(f"snakesense: {frames} frames shown", file=sys.stderr)
    return 0
