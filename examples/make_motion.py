"""Generate python-n4-motion.csv: 20 s at 100 Hz of WT901 readings from the n = 4 robot.

The robot (python-n4.toml) makes a smooth "arbitrary continuous movement": every joint
angle theta_x, theta_y is a sum of three sinusoids with random amplitudes, frequencies and
phases (seeded, so the file is reproducible). The base platform P0 is slightly tilted and
yawed. Sensor orientations world_from_Pi = world_from_P0 * J1 * ... * Ji become WT901
Euler angles (snakesense.estimators.reference, independent of the C core), get noise like a real
sensor (0.05 deg on roll and pitch, 0.5 deg on yaw, Gaussian sigma), and are quantised to
the WT901's resolution of 180/32768 deg.

    .venv/bin/python examples/make_motion.py          # rewrites examples/python-n4-motion.csv
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from snakesense.estimators import reference

HERE = Path(__file__).resolve().parent
WT901_STEP_DEG = 180.0 / 32768.0
BASE_RPY_DEG = (1.5, -2.0, 35.0)  # P0 in the world: roll, pitch, yaw
TILT_NOISE_DEG, YAW_NOISE_DEG = 0.05, 0.5


def motion(seed: int = 4, seconds: float = 20.0, rate_hz: float = 100.0, modules: int = 4,
           joint_order: str = "yx") -> dict:
    """The motion and the sensor readings: t_s (T,), joint_deg (T, n, 2), euler_deg (T, n+1, 3)."""
    rng = np.random.default_rng(seed)
    t_s = np.arange(round(seconds * rate_hz)) / rate_hz
    amplitude_deg = rng.uniform(4.0, 14.0, (modules, 2, 3))
    frequency_hz = rng.uniform(0.04, 0.4, (modules, 2, 3))
    phase = rng.uniform(0, 2 * np.pi, (modules, 2, 3))
    joint_deg = np.sum(amplitude_deg * np.sin(2 * np.pi * frequency_hz * t_s[:, None, None, None] + phase), axis=-1)

    world = np.empty((len(t_s), modules + 1, 3, 3))
    world[:, 0] = reference.matrix_from_euler_deg(np.array(BASE_RPY_DEG))
    joints = reference.joint_matrix(joint_deg, joint_order)
    for j in range(modules):
        world[:, j + 1] = world[:, j] @ joints[:, j]
    euler_deg = reference.euler_deg_from_matrix(world)

    euler_deg[..., :2] += rng.normal(0.0, TILT_NOISE_DEG, euler_deg[..., :2].shape)
    euler_deg[..., 2] += rng.normal(0.0, YAW_NOISE_DEG, euler_deg[..., 2].shape)
    euler_deg[..., 1] = np.clip(euler_deg[..., 1], -90.0, 90.0)
    euler_deg[..., 0::2] = (euler_deg[..., 0::2] + 180.0) % 360.0 - 180.0  # roll, yaw in [-180, 180)
    euler_deg = np.round(euler_deg / WT901_STEP_DEG) * WT901_STEP_DEG
    return {"t_s": t_s, "joint_deg": joint_deg, "euler_deg": euler_deg}


def write_csv(path: Path, t_s: np.ndarray, euler_deg: np.ndarray) -> None:
    sensors = euler_deg.shape[1]
    header = ["t_s"] + [f"s{i}_{a}_deg" for i in range(sensors) for a in ("roll", "pitch", "yaw")]
    row = ",".join(["%.2f"] + ["%.4f"] * (3 * sensors)) + "\n"
    table = np.column_stack([t_s, euler_deg.reshape(len(t_s), -1)])
    with open(path, "w") as f:
        f.write(",".join(header) + "\n")
        f.write((row * len(table)) % tuple(table.ravel().tolist()))


def main() -> int:
    m = motion()
    path = HERE / "python-n4-motion.csv"
    write_csv(path, m["t_s"], m["euler_deg"])
    print(f"wrote {path}: {len(m['t_s'])} rows, |joint angle| <= {np.abs(m['joint_deg']).max():.1f} deg")
    return 0


if __name__ == "__main__":
    sys.exit(main())
