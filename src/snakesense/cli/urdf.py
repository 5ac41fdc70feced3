"""``snakesense urdf ROBOT.toml -o robot.urdf``: the robot for RViz, Pinocchio and other URDF tools."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from ..io.atomic import atomic_output
from ..model import Robot
from .common import CONVENTIONS


def register(sub: Any) -> None:
    fmt = argparse.RawDescriptionHelpFormatter
    p = sub.add_parser("urdf", formatter_class=fmt, help="export the robot as URDF",
                       description="Write the robot as URDF (lengths in metres, angles in radians): links "
                                   "p0..pN and g, revolute joints j<k>_y and j<k>_x in the joint order, with "
                                   "discs, U-joint blocks and rods as visual and collision geometry, inertias "
                                   "and joint limits (sizes, masses and limits: the robot file's [geometry], "
                                   "joint_limit_deg, joint_effort_nm, joint_velocity_deg_s; docs/formats.md).",
                       epilog=CONVENTIONS)
    p.add_argument("robot", metavar="ROBOT.toml", help="robot description (docs/formats.md)")
    p.add_argument("-o", "--output", metavar="robot.urdf", required=True, help="output file, - for stdout")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    text = Robot.from_toml(args.robot).to_urdf()
    if args.output == "-":
        sys.stdout.write(text)
        sys.stdout.flush()
    else:
        with atomic_output(args.output, "w") as f:
            f.write(text)
    return 0
