"""Simulated runs: the robot's motion and its WT901 network over a whole recording, and its
outputs (ANGLES.csv of what the sensors measured, the truth as SHAPE.csv). ``snakesense
simulate`` (snakesense.cli.simulate) is the command line of this module.

The robot moves as ``motion`` says (snakesense.sim.motion; ``still_s`` first holds the
calibration pose) and its n+1 WT901s are simulated with ``profile`` (default: the WT901
datasheet profile, snakesense/data/wt901_profile.toml), all from ``seed``. The motion is
sampled at 1 kHz for the sensors (which interpolate it linearly), and the sensor network is
simulated in stretches of a minute that continue one sample stream.

- ANGLES.csv (``write_angles``): rows at ``rate_hz`` as the frame assembler builds them from the
  samples in arrival order (SimulatedRecording.to_angles_table: ticks t0 + k / rate from the
  first arrival t0, each row holding every sensor's latest sample arrived by then, from the
  first tick at which every sensor has been heard).
- a CAN log (``write_can_log``; .log candump -L, .asc, .blf, .trc): every sample as the frame a
  snakesense node (or a WitMotion CAN sensor of the robot file) sends for it, in the snakesense
  CAN protocol (docs/can.md), stamped with its simulated arrival time; python-can's writers
  (snakesense.io.canlog). What ``record`` writes from a bus, so that replay, convert and
  record can be tried without one.
- the truth (``Simulation.truth``, ``write_truth``): at the same t_s, the true joint angles and the
  poses of P1..Pn and G in the SHAPE.csv format, from the virtual robot (Pinocchio,
  VirtualRobot.forward). A row's angles are the latest samples, taken up to a sensor period
  plus the latency before its t_s; the truth is the robot at t_s itself.

- Parquet and MCAP (``.parquet``, ``.mcap``): the ANGLES.csv rows as a table (snakesense.io.parquet), or
  as one sample batch per row with its shape and /tf for Foxglove (snakesense.io.mcap).

``OUTPUTS`` maps the suffix of the sensors' output (``-o``) to its writer: a new format is a
writer ``(sim, out, rate_hz) -> what it wrote`` and one line there.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO, Callable

import numpy as np

from ..io.atomic import atomic_output
from ..io import canlog
from ..io.csv import ShapeWriter, angles_header, format_csv_rows
from ..model import Robot
from .live import can_frame, can_routes
from .motion import motion_function
from .sensors import SensorNetwork

DEFAULT_SECONDS = 10.0
MOTION_RATE_HZ = 1000.0   # the motion as the sensors see it: sampled here, interpolated linearly
CHUNK_S = 60.0            # the network is simulated a stretch of this length at a time

@dataclass
class Simulation:
    """A simulated run: the motion (true joint angles at any time: ``motion.joint_deg(t_s)``), the
    sensor network and everything it produced (``recording``, one sample stream)."""

    robot: Robot
    profile: Any        # sim.sensors.SensorProfile
    motion: Any         # sim.motion.Motion
    network: Any        # sim.sensors.SensorNetwork
    recording: Any      # sim.sensors.SimulatedRecording
    seed: int

    @property
    def duration_s(self) -> float:
        return float(self.motion.duration_s)

    def angles_table(self, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
        """(t_s (T,), euler_deg (T, n+1, 3)): the rows of ANGLES.csv at ``rate_hz``."""
        return self.recording.to_angles_table(rate_hz)

    def truth(self, t_s: np.ndarray) -> Any:
        """A Shape of T frames: the true joint angles at ``t_s`` and the virtual robot's poses of
        P1..Pn and G (twist 0)."""
        joint_deg = self.motion.joint_deg(t_s)
        shape = self.robot.empty_shape(len(t_s))
        shape.joint_deg[...] = joint_deg
        shape.twist_deg[...] = 0.0
        if len(t_s):
            fk = self.network.virtual.forward(joint_deg)
            shape.xyz_mm[...] = fk["xyz_mm"]
            shape.p0_from_body[...] = fk["p0_from_body"]
            shape.rpy_deg[...] = fk["rpy_deg"]
        return shape

    def samples(self) -> Any:
        """sources.Sample objects in arrival order (sim.sensors.SimulatedRecording.samples)."""
        return self.recording.samples()


_PER_SAMPLE = ("k", "sample_t_s", "arrival_t_s", "counter", "present", "euler_deg", "euler_raw", "quaternion",
               "quaternion_raw", "true_world_from_sensor", "true_euler_deg", "disturbance_deg")


def _concatenate(recordings: list[Any]) -> Any:
    """One SimulatedRecording from consecutive ones of a network (their per-sample arrays joined)."""
    if len(recordings) == 1:
        return recordings[0]
    joined = {}
    for name in _PER_SAMPLE:
        parts = [getattr(r, name) for r in recordings]
        joined[name] = None if parts[0] is None else np.concatenate(parts)
    return dataclasses.replace(recordings[0], **joined)


def simulate(robot: Robot, *, motion: str = "random", seconds: float | None = DEFAULT_SECONDS, seed: int = 0,
             profile: Any = None, still_s: float = 0.0, motion_csv: str | Path | None = None) -> Simulation:
    """Simulate ``robot``'s sensors for still_s + seconds (None: a CSV motion's whole length).

    profile: a SensorProfile, a TOML file or None (the WT901 defaults). The same arguments
    give identical results. Raises MotionError / ProfileError (ValueErrors naming the file).
    """
    trajectory = motion_function(robot, motion, seed, seconds, still_s, None if motion != "csv" else motion_csv)
    network = SensorNetwork(robot, profile, seed)
    duration = float(trajectory.duration_s)
    recordings = []
    start = 0.0
    while True:
        end = min(duration, start + CHUNK_S)
        count = max(2, int(math.ceil((end - start) * MOTION_RATE_HZ - 1e-9)) + 1)
        t_s = np.linspace(start, end, count)
        recordings.append(network.simulate(t_s, trajectory.joint_deg(t_s)))
        if end >= duration:
            break
        start = end
    return Simulation(robot, network.profile, trajectory, network, _concatenate(recordings), seed)


# ---- writing ----

def write_angles(path: str | Path, robot: Robot, t_s: np.ndarray, euler_deg: np.ndarray, out: Any = None) -> None:
    """ANGLES.csv (header ``angles_header``, 6 decimals) to an open binary file ``out`` or to ``path``
    (atomically)."""
    def write(f: Any) -> None:
        f.write((",".join(angles_header(robot)) + "\n").encode())
        if len(t_s):
            rows = np.concatenate([np.asarray(t_s, dtype=float)[:, None], euler_deg.reshape(len(t_s), -1)], axis=1)
            f.write(format_csv_rows(rows, trim_first_column=True))

    if out is not None:
        write(out)
    else:
        with atomic_output(path) as f:
            write(f)


def can_log_frames(sim: Simulation) -> Any:
    """(t_s, CAN id, 8 data bytes) of every sample in arrival order: the frame its node (or WitMotion
    CAN sensor) sends, stamped with the arrival time (sim.live.can_frame; samples without a frame,
    a quaternion of a WitMotion sensor, are left out)."""
    routes = can_routes(sim.robot)
    for sample in sim.samples():
        frame = can_frame(sample, routes)
        if frame is not None:
            yield (sample.t_s, *frame)


def write_can_log(path: str | Path, sim: Simulation, out: BinaryIO | None = None) -> int:
    """The samples as a python-can log of the format of ``path``'s suffix (.log, .asc, .blf, .trc), to
    ``out`` or to ``path`` (atomically); the times are the simulation's clock (0 at the start),
    which the log keeps (snakesense.io.canlog.write_can_log). Returns the number of frames."""
    def write(f: BinaryIO) -> int:
        return canlog.write_can_log(f, Path(path).suffix, can_log_frames(sim), name=str(Path(path).resolve()))

    if out is not None:
        return write(out)
    with atomic_output(path) as f:
        return write(f)


# ---- the outputs of the sensors, by suffix ----

@dataclass(frozen=True)
class Output:
    """A format of the sensors' output: what it is, and ``write(sim, path, out, rate_hz)``, which
    writes it to the open binary file ``out`` and says what it wrote ("6000 rows at 100 Hz")."""

    what: str
    write: Callable[[Simulation, Path, BinaryIO, float], str]


def _angles_output(sim: Simulation, path: Path, out: BinaryIO, rate_hz: float) -> str:
    t_s, euler = sim.angles_table(rate_hz)
    write_angles(path, sim.robot, t_s, euler, out=out)
    return f"{len(t_s)} rows at {rate_hz:g} Hz"


def _can_log_output(sim: Simulation, path: Path, out: BinaryIO, rate_hz: float) -> str:
    return f"{write_can_log(path, sim, out=out)} CAN frames"


def _parquet_output(sim: Simulation, path: Path, out: BinaryIO, rate_hz: float) -> str:
    from ..io.parquet import write_angles_parquet

    t_s, euler = sim.angles_table(rate_hz)
    write_angles_parquet(out, sim.robot, t_s, euler)
    return f"{len(t_s)} rows at {rate_hz:g} Hz"


def _mcap_output(sim: Simulation, path: Path, out: BinaryIO, rate_hz: float) -> str:
    from ..io.mcap import McapLog

    t_s, euler = sim.angles_table(rate_hz)
    with McapLog(sim.robot, out, rate_hz=rate_hz) as log:
        log.write_table(t_s, euler, sim.robot.shape(euler) if len(t_s) else None)
    return f"{len(t_s)} frames at {rate_hz:g} Hz (samples, shape and /tf)"


OUTPUTS: dict[str, Output] = {
    ".csv": Output("ANGLES.csv: the sensors' angles at the rate asked, rows as the frame assembler builds them",
                   _angles_output),
    **{suffix: Output(f"a python-can log ({kind}) of every sample as a snakesense CAN frame", _can_log_output)
       for suffix, kind in zip(canlog.CAN_LOG_SUFFIXES, ("candump -L", "Vector ASCII", "Vector BLF", "PEAK TRC"))},
    ".parquet": Output("the ANGLES.csv rows as a Parquet table (float64, zstd)", _parquet_output),
    ".mcap": Output("the ANGLES.csv rows as MCAP for Foxglove and replay: (a sample batch per row, its shape as "
                    "/snakesense/shape and /tf, the robot's URDF)", _mcap_output),
}


def output_for(path: str | Path) -> Output:
    """The Output of ``path``'s suffix; ValueError naming the suffixes there are."""
    suffix = Path(path).suffix.lower()
    output = OUTPUTS.get(suffix)
    if output is None:
        raise ValueError(f"{path}: no output format for {suffix or 'a name without a suffix'!r}; the suffix chooses "
                         f"one of {', '.join(OUTPUTS)}")
    return output


def write_output(path: str | Path, sim: Simulation, rate_hz: float = 100.0, out: BinaryIO | None = None) -> str:
    """The sensors' output in the format of ``path``'s suffix (``OUTPUTS``) to ``out`` or to ``path``
    (atomically); says what it wrote."""
    output = output_for(path)
    if out is not None:
        return output.write(sim, Path(path), out, rate_hz)
    with atomic_output(path) as f:
        return output.write(sim, Path(path), f, rate_hz)


def write_truth(path: str | Path, robot: Robot, t_s: np.ndarray, shape: Any, out: Any = None) -> None:
    """The truth in the SHAPE.csv format (snakesense.io.csv.ShapeWriter) to ``out`` or to ``path`` (atomically)."""
    def write(f: Any) -> None:
        writer = ShapeWriter(f, robot)
        if len(t_s):
            writer.write(np.asarray(t_s, dtype=float), shape)

    if out is not None:
        write(out)
    else:
        with atomic_output(path) as f:
            write(f)


__all__ = ["CHUNK_S", "DEFAULT_SECONDS", "MOTION_RATE_HZ", "OUTPUTS", "Output", "Simulation", "can_log_frames",
           "output_for", "simulate", "write_angles", "write_can_log", "write_output", "write_truth"]
