"""The simulated scenarios of the chain estimator's acceptance tests and study (issue 11;
docs/estimators.md, "Measured"), shared by tests/test_chain.py and bench/bench_chain.py.

n = 10, d1 = d2 = 25 mm, tool 40 mm along z, snakesense.sim's "random" motion with the joint
limit at 48 deg (peaks drawn up to 85 % of it: 34.7 deg with seed 11), 20 s; WT901 errors tilt
0.05 deg, heading 0.3 deg plus a per-sensor heading bias in +-1 deg, int16 quantisation; the
sensors sampling at the same instants (phase 0, no jitter, no latency), so that the comparison is
of orientation errors, not of timing (``unsynchronised`` puts the default WT901 timing back).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model import Robot, Tool
from .motion import make_motion
from .sensors import Disturbance, SensorNetwork, SensorProfile, SimulatedRecording

SEED = 11
SECONDS = 20.0
JOINT_LIMIT_DEG = 48.0
UPRIGHT_BASE = (1.5, -2.0, 35.0)  # roll, pitch, yaw of P0 in the world, deg
WALL_BASE = (1.5, 70.0, 35.0)     # a wall-mounted robot: the base pitched 70 deg
# Three sensors, heading errors peaking at 15, 20 and 25 deg for several seconds (0.5 s ramps).
DISTURBANCES = (Disturbance((3,), 3.0, 5.0, 15.0, 0.5), Disturbance((6,), 7.0, 5.0, 20.0, 0.5),
                Disturbance((9,), 12.5, 6.0, 25.0, 0.5))


def study_robot(modules: int = 10) -> Robot:
    """The study's robot: d1 = d2 = 25 mm, G 40 mm above Pn, joint limit 48 deg."""
    return Robot(modules=modules, d1_mm=25.0, d2_mm=25.0, tool=Tool((0.0, 0.0, 40.0)),
                 joint_limit_deg=JOINT_LIMIT_DEG, name=f"chain-n{modules}")


def study_profile(base_rpy_deg: tuple[float, float, float] = UPRIGHT_BASE, disturbances: tuple = (),
                  unsynchronised: bool = False) -> SensorProfile:
    """The study's WT901 errors on a base at ``base_rpy_deg``, with magnetic ``disturbances``;
    sampled together unless ``unsynchronised`` (the default profile's random phases, jitter, latency)."""
    timing = {} if unsynchronised else dict(phase_offset_ms=(), sample_jitter_ms=0.0, latency_ms=0.0,
                                            latency_jitter_ms=0.0)
    return SensorProfile().with_changes(tilt_noise_deg=0.05, heading_noise_deg=0.3, heading_bias_max_deg=1.0,
                                        base_rpy_deg=tuple(base_rpy_deg), disturbances=tuple(disturbances),
                                        source="snakesense.sim.scenarios", **timing)


@dataclass
class StudyRun:
    """One simulated scenario: what the sensors measured, each sample's time, the truth there.

    euler_deg        (T, n+1, 3) every sensor's sample k (at the same instants unless unsynchronised)
    t_s              (T,) sensor 0's sample times
    truth_joint_deg  (T, n, 2) the true joint angles at t_s
    recording        the SimulatedRecording (disturbance_deg, sample times, samples(), ...)
    """

    euler_deg: np.ndarray
    t_s: np.ndarray
    truth_joint_deg: np.ndarray
    recording: SimulatedRecording


def simulate_study(robot: Robot, profile: SensorProfile, seconds: float = SECONDS, seed: int = SEED) -> StudyRun:
    """The "random" motion of ``seconds`` (1 kHz truth) and what the profile's sensors measured of it."""
    t_s, joint_deg = make_motion(robot, "random", seconds=seconds, rate_hz=1000.0, seed=seed)
    rec = SensorNetwork(robot, profile, seed=seed).simulate(t_s, joint_deg)
    t_sample = rec.sample_t_s[:, 0]
    n = robot.modules
    truth = np.stack([np.interp(t_sample, t_s, joint_deg[:, j, a]) for j in range(n) for a in range(2)],
                     axis=-1).reshape(len(t_sample), n, 2)
    return StudyRun(np.ascontiguousarray(rec.euler_deg), t_sample, truth, rec)


__all__ = ["DISTURBANCES", "JOINT_LIMIT_DEG", "SECONDS", "SEED", "StudyRun", "UPRIGHT_BASE", "WALL_BASE",
           "simulate_study", "study_profile", "study_robot"]
