"""Simulation: a virtual robot (Pinocchio), its motions, the WT901 sensor network and a
``sim`` source (docs/simulation.md).

    from snakesense.sim import SensorNetwork, VirtualRobot, make_motion, load_profile

Submodules: ``virtual`` (VirtualRobot), ``motion`` (make_motion), ``sensors`` (SensorProfile,
load_profile, SensorNetwork), ``source`` (SimSource, behind ``open_source("sim...")``),
``live`` (CAN and pseudo-terminal outputs), ``simulate`` (a whole simulated run and its files),
``demo`` (the built-in demo robot and its source). Names are imported on first use, so that
``snakesense.sim.motion`` works without Pinocchio.
"""

from __future__ import annotations

import importlib
from typing import Any

_NAMES = {
    "VirtualRobot": "virtual", "nearest_ujoint": "virtual",
    "MOTION_KINDS": "motion", "Motion": "motion", "MotionError": "motion", "make_motion": "motion",
    "motion_function": "motion", "read_joint_csv": "motion",
    "SensorProfile": "sensors", "ProfileError": "sensors", "load_profile": "sensors", "SensorNetwork": "sensors",
    "SimulatedRecording": "sensors", "Disturbance": "sensors", "DropoutEpisode": "sensors",
    "SimSource": "source", "open_sim_source": "source",
    "Simulation": "simulate", "simulate": "simulate", "write_angles": "simulate", "write_truth": "simulate",
    "demo_robot": "demo", "demo_source": "demo",
}

__all__ = sorted(_NAMES)


def __getattr__(name: str) -> Any:
    module = _NAMES.get(name)
    if module is None:
        raise AttributeError(f"module 'snakesense.sim' has no attribute {name!r}")
    return getattr(importlib.import_module(f".{module}", __name__), name)
