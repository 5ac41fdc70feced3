"""The calibration acceptance figure's two helpers (run.sh):

    table.py aligned ROBOT.toml PROFILE.toml SEED OUT.toml   the true mountings the simulator drew for SEED
                                                              as a calibration file (an aligned robot)
    table.py table DIR SEED...                                G's MAE per axis over the motion, per seed
                                                              and their mean, from DIR/seed-N/shape-*.csv
"""

import sys
from pathlib import Path

import numpy as np

from snakesense import Robot
from snakesense.calibration import write_calibration
from snakesense.model.calibration import Calibration, SensorCalibration
from snakesense.model.rotations import euler_deg_from_matrix
from snakesense.sim.sensors import SensorNetwork

STILL_S = 3.0
ROWS = [("none", "uncalibrated"), ("aligned", "aligned (true mountings)"), ("reference", "reference pose, 0:3 s"),
        ("motion-reference", "free motion 3: s + reference 1:2 s"), ("motion", "free motion 3: s, no reference")]


def aligned(robot_path: str, profile_path: str, seed: str, out: str) -> None:
    robot = Robot.from_toml(robot_path)
    truth = SensorNetwork(robot, profile_path, int(seed)).platform_from_sensor  # the same draws as simulate
    rpy = euler_deg_from_matrix(truth)
    write_calibration(Calibration(robot=robot.name, modules=robot.modules, joint_order=robot.joint_order,
                                  method="reference", input=f"the simulator's truth, seed {seed}",
                                  sensors=tuple(SensorCalibration(p, tuple(rpy[p])) for p in range(len(rpy)))), out)


def g_columns(path: Path) -> tuple[np.ndarray, np.ndarray]:
    header = path.open().readline().strip().split(",")
    columns = [header.index(name) for name in ("t_s", "g_x_mm", "g_y_mm", "g_z_mm")]  # by name: other columns
    data = np.loadtxt(path, delimiter=",", skiprows=1, usecols=columns)              # (the chain's) may be text
    return data[:, 0], data[:, 1:]


def table(directory: str, seeds: list[str]) -> None:
    nan = np.full(3, np.nan)
    rows: dict[str, list[np.ndarray]] = {key: [] for key, _ in ROWS}
    vs_aligned: dict[str, list[np.ndarray]] = {key: [] for key, _ in ROWS}
    for seed in seeds:
        d = Path(directory) / f"seed-{seed}"
        t_s, truth = g_columns(d / "truth.csv")
        motion = t_s >= t_s[0] + STILL_S
        _, ideal = g_columns(d / "shape-aligned.csv")
        for key, _ in ROWS:
            if not (d / f"shape-{key}.csv").exists():  # the calibration refused (its reason: motion.txt)
                rows[key].append(nan)
                vs_aligned[key].append(nan)
                continue
            _, g = g_columns(d / f"shape-{key}.csv")
            rows[key].append(np.abs(g - truth)[motion].mean(axis=0))
            vs_aligned[key].append(np.abs(g - ideal)[motion].mean(axis=0))
    print(f"{directory}: G's mean absolute error per axis (x y z, mm) over the motion (t >= {STILL_S:g} s); "
          "nan: the calibration refused")
    print(f"{'':45s} {'vs truth':>20s}   {'vs the aligned robot':>20s}")
    for key, label in ROWS:
        for k, seed in enumerate(seeds):
            print(f"  seed {seed:>2s}  {label:34s} {fmt(rows[key][k])}   {fmt(vs_aligned[key][k])}")
        print(f"  mean     {label:34s} {fmt(np.nanmean(rows[key], axis=0))}   "
              f"{fmt(np.nanmean(vs_aligned[key], axis=0))}")


def fmt(v: np.ndarray) -> str:
    return " ".join(f"{x:6.2f}" for x in v)


if __name__ == "__main__":
    if sys.argv[1:2] == ["aligned"] and len(sys.argv) == 6:
        aligned(*sys.argv[2:])
    elif sys.argv[1:2] == ["table"] and len(sys.argv) >= 4:
        table(sys.argv[2], sys.argv[3:])
    else:
        sys.exit(__doc__)
