"""The demo: a built-in 10-module robot on the simulated WT901 network (``snakesense demo``)."""

from __future__ import annotations

from typing import Any

from ..model import Robot, Tool
from ..sources import Source
from .sensors import Disturbance, load_profile
from .source import SimSource

# A 10-module robot, d1 = d2 = 30 mm, G 30 mm above P10.
DEMO_MODULES = 10
DEMO_LENGTH_MM = 30.0


def demo_robot() -> Robot:
    return Robot(modules=DEMO_MODULES, d1_mm=DEMO_LENGTH_MM, d2_mm=DEMO_LENGTH_MM,
                 tool=Tool(xyz_mm=(0.0, 0.0, 30.0)), name="demo-n10")


def demo_source(robot: Robot, seed: int = 0, ahead_s: float | None = None) -> Source:
    """The demo's source: the simulated WT901 network, random smooth motion, a light magnetic
    disturbance on a few sensors now and then; simulated ``ahead_s`` ahead of time in a thread
    (SimSource; 0: inside read, as bench/bench_demo.py compares)."""
    profile = demo_profile(load_profile(None), robot)
    return SimSource(robot, profile=profile, motion="random", seed=seed, ahead_s=ahead_s)


DEMO_DISTURBANCE_EVERY_S = 30.0
DEMO_DISTURBANCE_HOURS = 1.0


def demo_profile(profile: Any, robot: Robot) -> Any:
    """The datasheet profile with light magnetic disturbance: every 30 s for the first hour, two
    neighbouring sensors (moving up the robot) get a 6 deg heading error for 6 s, ramped over 1 s."""
    b = robot.sensor_count
    episodes = tuple(
        Disturbance(sensors=((3 + 2 * k) % b, (4 + 2 * k) % b), start_s=8.0 + DEMO_DISTURBANCE_EVERY_S * k,
                    duration_s=6.0, heading_error_deg=6.0, ramp_s=1.0)
        for k in range(round(DEMO_DISTURBANCE_HOURS * 3600 / DEMO_DISTURBANCE_EVERY_S)))
    return profile.with_changes(disturbances=tuple(profile.disturbances) + episodes,
                                source=f"{profile.source} + the demo's disturbances")


__all__ = ["DEMO_MODULES", "DEMO_LENGTH_MM", "demo_profile", "demo_robot", "demo_source"]
