"""The ``snakesense`` command line: one module per subcommand, each with ``register(subparsers)``
(its arguments) and ``run(args) -> int`` (calling the packages that do the work). Only this
package parses arguments or prints status lines.

    shape urdf record convert sensors run view demo wt901 simulate validate calibrate check
"""

from __future__ import annotations

import argparse
import sys
from typing import Sequence

from .._version import __version__
from ..io.csv import CsvError
from ..model import RobotFileError
from . import calibrate, check, convert, demo, record, run, sensors, shape, simulate, urdf, validate, view, wt901
from .common import CONVENTIONS, describe_error

# In the order of `snakesense --help`.
COMMANDS = (shape, urdf, record, convert, sensors, run, view, demo, wt901, simulate, validate, calibrate, check)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="snakesense", formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Shape sensing of snake-like robots from a network of WT901 AHRS IMUs: "
                    "one IMU per platform P0..Pn of n 2-DoF modules in series.",
        epilog=CONVENTIONS)
    parser.add_argument("--version", action="version", version=f"snakesense {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for command in COMMANDS:
        command.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (0 ok, 2 bad input, 130 interrupted)."""
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (RobotFileError, CsvError, ValueError, OSError) as e:
        if isinstance(e, BrokenPipeError):
            return 1
        print(f"snakesense: error: {describe_error(e)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("snakesense: interrupted", file=sys.stderr)
        return 130


__all__ = ["COMMANDS", "build_parser", "main"]
