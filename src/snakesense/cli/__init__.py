"""The ``snakesense`` command line: one module per subcommand, each with ``register(subparsers)``
(its arguments) and ``run(args) -> int`` (calling the packages that do the work). Only this
package parses arguments or prints status lines.

    shape urdf record convert sensors run view demo wt901 simulate validate calibrate check
"""

from __future__ import annotations

import argparse
import importlib
import sys
from types import ModuleType
from typing import Sequence

from .._version import __version__

# The command modules, in the order of `snakesense --help`. Each is imported only when needed: a
# command's run imports only its own module (start-up stays cheap: `snakesense shape` does not load
# the web server, and `snakesense --version` not even numpy).
COMMANDS = ("shape", "urdf", "record", "convert", "sensors", "run", "view", "demo", "wt901", "simulate", "validate",
            "calibrate", "check")


def command_module(name: str) -> ModuleType:
    """The module of command ``name`` (snakesense.cli.NAME: ``register(sub)`` and ``run(args)``)."""
    return importlib.import_module(f"{__name__}.{name}")


def build_parser(commands: Sequence[str] = COMMANDS) -> argparse.ArgumentParser:
    """The argument parser with the subcommands ``commands`` (default: all of them)."""
    from .common import CONVENTIONS

    parser = argparse.ArgumentParser(
        prog="snakesense", formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Shape sensing of snake-like robots from a network of WT901 AHRS IMUs: "
                    "one IMU per platform P0..Pn of n 2-DoF modules in series.",
        epilog=CONVENTIONS)
    parser.add_argument("--version", action="version", version=f"snakesense {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in commands:
        command_module(name).register(sub)
    return parser


def _commands_for(argv: list[str]) -> Sequence[str] | None:
    """The commands to register for ``argv``: only the one it names (the first word; the top level has
    no options with values), none for a plain --version, None (all) otherwise (--help, mistakes)."""
    for word in argv:
        if not word.startswith("-"):
            return (word,) if word in COMMANDS else None
        if word in ("-h", "--help"):
            return None
    return () if "--version" in argv else None


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (0 ok, 2 bad input, 130 interrupted)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    commands = _commands_for(argv)
    if commands == ():  # as argparse's version action, without building every command's parser
        print(f"snakesense {__version__}")
        raise SystemExit(0)
    args = build_parser(COMMANDS if commands is None else commands).parse_args(argv)
    from ..io.csv import CsvError
    from ..model import RobotFileError
    from .common import describe_error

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


__all__ = ["COMMANDS", "build_parser", "command_module", "main"]
