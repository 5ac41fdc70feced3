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
from typing import Any, BinaryIO, Callable, Iterator

import numpy as np

from ..io.atomic import atomic_output
from ..io import canlog
from ..io.csv import ShapeWriter, angles_header, format_csv_rows
from ..model import Robot
from .live import can_frame, can_routes
from .motion import motion_function
from ..sources.base import Sample
from .sensors import SensorNetwork

DEFAULT_SECONDS = 10.0
MOTION_RATE_HZ = 1000.0   # the motion as the sensors see it: sampled here, interpolated linearly
CHUNK_S = 60.0            # the network is simulated a stretch of this length at a time

@dataclass
class Simulation:
    """A simulated run: the motion (true joint angles at any time: ``motion.joint_deg(t_s)``) and the
    sensor network. What the sensors produce is simulated a stretch at a time (``stretches``) every
    time it is asked for, from the seed: the outputs stream it (``angle_chunks``, ``samples``) in
    memory that does not grow with the run's length; ``recording`` holds all of it at once."""

    robot: Robot
    profile: Any        # sim.sensors.SensorProfile
    motion: Any         # sim.motion.Motion
    network: Any        # sim.sensors.SensorNetwork (its virtual robot and per-sensor constants)
    seed: int
    samples_total: int = 0   # samples per sensor times sensors, and those dropped: set by each whole pass
    samples_dropped: int = 0

    @property
    def duration_s(self) -> float:
        return float(self.motion.duration_s)

    def stretches(self) -> Iterator[Any]:
        """The SimulatedRecording of each stretch of CHUNK_S seconds in turn, one sample stream (a fresh
        network from the seed: every pass gives the same samples)."""
        network = SensorNetwork(self.robot, self.profile, self.seed)
        duration = self.duration_s
        total = dropped = 0
        start = 0.0
        while True:
            end = min(duration, start + CHUNK_S)
            count = max(2, int(math.ceil((end - start) * MOTION_RATE_HZ - 1e-9)) + 1)
            t_s = np.linspace(start, end, count)
            stretch = network.simulate(t_s, self.motion.joint_deg_blocks(t_s))
            del t_s
            total += stretch.present.size
            dropped += stretch.dropped
            yield stretch
            del stretch  # before the next is simulated (consumers drop theirs too): one in memory at a time
            if end >= duration:
                break
            start = end
        self.samples_total, self.samples_dropped = total, dropped

    @property
    def recording(self) -> Any:
        """The whole run's SimulatedRecording at once (memory in proportion to its length)."""
        return _concatenate(list(self.stretches()))

    def angle_chunks(self, rate_hz: float) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """(t_s (T,), euler_deg (T, n+1, 3)) chunks of the rows of ANGLES.csv at ``rate_hz``, a stretch at
        a time: the rows of SimulatedRecording.to_angles_table of the whole run, in order."""
        return ((t, e) for t, e, _ in _angle_rows(self.stretches(), self.robot.sensor_count, rate_hz))

    def angle_chunks_with_ages(self, rate_hz: float) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """``angle_chunks`` and each row's sensor ages: (t_s, euler_deg, age_ms (T, n+1)), the time from each
        sensor's latest sample's arrival to the row (ANGLES.csv's si_age_ms)."""
        return _angle_rows(self.stretches(), self.robot.sensor_count, rate_hz)

    def angles_table(self, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
        """(t_s (T,), euler_deg (T, n+1, 3)): the rows of ANGLES.csv at ``rate_hz``."""
        chunks = list(self.angle_chunks(rate_hz))
        b = self.robot.sensor_count
        if not chunks:
            return np.empty(0), np.empty((0, b, 3))
        return np.concatenate([c[0] for c in chunks]), np.concatenate([c[1] for c in chunks])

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

    def samples(self) -> Iterator[Sample]:
        """sources.Sample objects in arrival order (sim.sensors.SimulatedRecording.samples of the whole
        run), streamed a stretch at a time."""
        for batch in _arrival_batches(self.stretches()):
            yield from batch.samples()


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


def _future_bound(stretch: Any) -> np.ndarray:
    """(n+1,) times before which no later stretch has an arrival, per sensor: arrivals are in order
    per sensor (the network's FIFO), so every later one is at or after this stretch's last."""
    return stretch.arrival_t_s[-1] if len(stretch) else np.full(stretch.present.shape[1], -np.inf)


def _angle_rows(stretches: Iterator[Any], b: int, rate_hz: float) -> Iterator[tuple[np.ndarray, np.ndarray,
                                                                                   np.ndarray]]:
    """SimulatedRecording.to_angles_table over consecutive stretches, without joining them: ticks
    t0 + k / rate from the first arrival t0, each row holding every sensor's latest sample arrived by
    then, up to the first tick at or after the last arrival. After each stretch the ticks before any
    later arrival (and before the latest arrival so far) are final; per sensor, the samples that later
    ticks may still need are kept (the latest before the next tick and those after it)."""
    rate = float(rate_hz)
    if not (math.isfinite(rate) and rate > 0):
        raise ValueError(f"rate_hz must be a positive number, got {rate_hz!r}")
    period = 1.0 / rate
    t0: float | None = None
    k_next = 1                                        # the next tick to give
    t_last = -np.inf                                  # the latest present arrival so far
    times = [np.empty(0) for _ in range(b)]           # per sensor: arrivals still needed
    values = [np.empty((0, 3)) for _ in range(b)]     # and their angles
    for stretch in stretches:
        for i in range(b):
            rows = np.flatnonzero(stretch.present[:, i])
            if rows.size:
                times[i] = np.concatenate([times[i], stretch.arrival_t_s[rows, i]])
                values[i] = np.concatenate([values[i], stretch.euler_deg[rows, i]])
                t_last = max(t_last, float(times[i][-1]))
                first = float(stretch.arrival_t_s[rows[0], i])  # the earliest arrival of all: t0 (no tick is
                t0 = first if t0 is None else min(t0, first)    # given before it is final: ticks < limit)
        if t0 is None:
            continue
        limit = min(float(_future_bound(stretch).min()), t_last)
        k_end = k_next
        while t0 + k_end * period < limit:
            k_end += 1
        if k_end > k_next:
            rows = _rows_at(times, values, t0 + np.arange(k_next, k_end) * period)
            k_next = k_end
            if len(rows[0]):
                yield rows
            following = t0 + k_next * period
            for i in range(b):
                keep = max(0, int(np.searchsorted(times[i], following, side="right")) - 1)
                times[i], values[i] = times[i][keep:].copy(), values[i][keep:].copy()
        del stretch
    if t0 is None:
        return
    k_last = max(1, math.ceil((t_last - t0) / period))  # the first tick at or after the last arrival
    while k_last > 1 and t0 + (k_last - 1) * period >= t_last:
        k_last -= 1
    while t0 + k_last * period < t_last:
        k_last += 1
    if k_last >= k_next:
        rows = _rows_at(times, values, t0 + np.arange(k_next, k_last + 1) * period)
        if len(rows[0]):
            yield rows


def _rows_at(times: list[np.ndarray], values: list[np.ndarray], ticks: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                                                           np.ndarray]:
    """The rows at ``ticks``: each sensor's latest sample arrived by each tick (times[i], values[i]: its
    samples in arrival order) and its age at the tick (ms); ticks before every sensor was heard are left out."""
    b = len(times)
    euler = np.empty((len(ticks), b, 3))
    age_ms = np.empty((len(ticks), b))
    ok = np.ones(len(ticks), dtype=bool)
    for i in range(b):
        pos = np.searchsorted(times[i], ticks, side="right") - 1
        ok &= pos >= 0
        if times[i].size:
            euler[:, i] = values[i][np.maximum(pos, 0)]
            age_ms[:, i] = (ticks - times[i][np.maximum(pos, 0)]) * 1000.0
    return ticks[ok], euler[ok], age_ms[ok]


@dataclass
class _Arrivals:
    """Samples of a run in arrival order: platform ii, sample number kk, arrival t, and per sample the
    euler, counter and quaternion (or None) rows (SimulatedRecording.samples' order and fields)."""

    t: np.ndarray
    ii: np.ndarray
    kk: np.ndarray
    euler: np.ndarray
    counter: np.ndarray
    quaternion: np.ndarray | None

    def __len__(self) -> int:
        return len(self.t)

    def take(self, index: Any) -> "_Arrivals":
        q = None if self.quaternion is None else self.quaternion[index]
        return _Arrivals(self.t[index], self.ii[index], self.kk[index], self.euler[index], self.counter[index], q)

    def samples(self) -> Iterator[Sample]:
        euler, counter = self.euler.tolist(), self.counter.tolist()
        quaternion = None if self.quaternion is None else self.quaternion.tolist()
        t, ii = self.t.tolist(), self.ii.tolist()
        for s in range(len(t)):
            yield Sample(t[s], ii[s], "euler", tuple(euler[s]), counter[s], 0)
            if quaternion is not None:
                yield Sample(t[s], ii[s], "quaternion", tuple(quaternion[s]), None, 0)


def _arrivals(stretch: Any) -> _Arrivals:
    rows, ii = np.nonzero(stretch.present)
    q = None if stretch.quaternion is None else stretch.quaternion[rows, ii]
    return _Arrivals(stretch.arrival_t_s[rows, ii], ii, stretch.k[rows], stretch.euler_deg[rows, ii],
                     stretch.counter[rows, ii], q)


def _join(a: _Arrivals, b: _Arrivals) -> _Arrivals:
    q = None if a.quaternion is None else np.concatenate([a.quaternion, b.quaternion])
    return _Arrivals(np.concatenate([a.t, b.t]), np.concatenate([a.ii, b.ii]), np.concatenate([a.kk, b.kk]),
                     np.concatenate([a.euler, b.euler]), np.concatenate([a.counter, b.counter]), q)


def _arrival_batches(stretches: Iterator[Any]) -> Iterator[_Arrivals]:
    """The samples of consecutive stretches in arrival order (ties: by platform, then sample), as the
    whole run's SimulatedRecording.samples: those arriving at or after the next stretch's earliest
    possible arrival wait for it."""
    held: _Arrivals | None = None
    for stretch in stretches:
        batch = _arrivals(stretch)
        if held is not None:
            batch = _join(held, batch)
        batch = batch.take(np.lexsort((batch.kk, batch.ii, batch.t)))
        cut = int(np.searchsorted(batch.t, float(_future_bound(stretch).min()), side="left"))
        del stretch
        if cut:
            yield batch.take(slice(0, cut))
        held = batch.take(slice(cut, None))
    if held is not None and len(held):
        yield held


def simulate(robot: Robot, *, motion: str = "random", seconds: float | None = DEFAULT_SECONDS, seed: int = 0,
             profile: Any = None, still_s: float = 0.0, motion_csv: str | Path | None = None) -> Simulation:
    """The simulation of ``robot``'s sensors for still_s + seconds (None: a CSV motion's whole length).

    profile: a SensorProfile, a TOML file or None (the WT901 defaults). The same arguments
    give identical results. Raises MotionError / ProfileError (ValueErrors naming the file).
    Nothing is simulated yet: the outputs stream it (Simulation).
    """
    trajectory = motion_function(robot, motion, seed, seconds, still_s, None if motion != "csv" else motion_csv)
    network = SensorNetwork(robot, profile, seed)  # checks the profile against the robot now
    return Simulation(robot, network.profile, trajectory, network, seed)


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
    writes it to the open binary file ``out`` and says what it wrote ("6000 rows at 100 Hz"). Formats
    of the ANGLES rows also have ``rows(sim, path, out, rate_hz)``: a sink taking the rows chunk by
    chunk (``write(t_s, euler_deg, age_ms)``, then ``close() -> what it wrote``), so that one pass of the
    simulation can feed it and the truth."""

    what: str
    write: Callable[[Simulation, Path, BinaryIO, float], str]
    rows: Callable[[Simulation, Path, BinaryIO, float], Any] | None = None


class _AnglesCsvSink:
    def __init__(self, sim: Simulation, path: Path, out: BinaryIO, rate_hz: float):
        self.out, self.rate_hz, self.rows = out, rate_hz, 0
        out.write((",".join(angles_header(sim.robot, ages=True)) + "\n").encode())

    def write(self, t_s: np.ndarray, euler_deg: np.ndarray, age_ms: np.ndarray) -> None:
        rows = np.concatenate([np.asarray(t_s, dtype=float)[:, None], euler_deg.reshape(len(t_s), -1), age_ms],
                              axis=1)
        self.out.write(format_csv_rows(rows, trim_first_column=True))
        self.rows += len(t_s)

    def close(self) -> str:
        return f"{self.rows} rows at {self.rate_hz:g} Hz"


class _AnglesParquetSink:
    def __init__(self, sim: Simulation, path: Path, out: BinaryIO, rate_hz: float):
        from ..io.parquet import AnglesParquetWriter

        self.writer, self.rate_hz = AnglesParquetWriter(out, sim.robot, ages=True), rate_hz

    def write(self, t_s: np.ndarray, euler_deg: np.ndarray, age_ms: np.ndarray) -> None:
        self.writer.write(t_s, euler_deg, age_ms)  # a row group per chunk

    def close(self) -> str:
        self.writer.close()
        return f"{self.writer.rows} rows at {self.rate_hz:g} Hz"


class _AnglesMcapSink:
    def __init__(self, sim: Simulation, path: Path, out: BinaryIO, rate_hz: float):
        from ..io.mcap import McapLog

        self.robot, self.rate_hz = sim.robot, rate_hz
        self.log = McapLog(sim.robot, out, rate_hz=rate_hz)

    def write(self, t_s: np.ndarray, euler_deg: np.ndarray, age_ms: np.ndarray | None = None) -> None:
        self.log.write_table(t_s, euler_deg, self.robot.shape(euler_deg))

    def close(self) -> str:
        self.log.close()
        return f"{self.log.frames} frames at {self.rate_hz:g} Hz (samples, shape and /tf)"


def _rows_output(sink: Callable[[Simulation, Path, BinaryIO, float], Any]) -> Callable[..., str]:
    """An Output's write: the simulation's ANGLES rows streamed into ``sink``, a chunk at a time."""
    def write(sim: Simulation, path: Path, out: BinaryIO, rate_hz: float) -> str:
        rows = sink(sim, path, out, rate_hz)
        for t_s, euler, age_ms in sim.angle_chunks_with_ages(rate_hz):
            rows.write(t_s, euler, age_ms)
        return rows.close()

    return write


def _can_log_output(sim: Simulation, path: Path, out: BinaryIO, rate_hz: float) -> str:
    return f"{write_can_log(path, sim, out=out)} CAN frames"


OUTPUTS: dict[str, Output] = {
    ".csv": Output("ANGLES.csv: the sensors' angles at the rate asked, rows as the frame assembler builds them",
                   _rows_output(_AnglesCsvSink), _AnglesCsvSink),
    **{suffix: Output(f"a python-can log ({kind}) of every sample as a snakesense CAN frame", _can_log_output)
       for suffix, kind in zip(canlog.CAN_LOG_SUFFIXES, ("candump -L", "Vector ASCII", "Vector BLF", "PEAK TRC"))},
    ".parquet": Output("the ANGLES.csv rows as a Parquet table (float64, zstd; a row group per minute)",
                       _rows_output(_AnglesParquetSink), _AnglesParquetSink),
    ".mcap": Output("the ANGLES.csv rows as MCAP for Foxglove and replay: (a sample batch per row, its shape as "
                    "/snakesense/shape and /tf, the robot's URDF)", _rows_output(_AnglesMcapSink), _AnglesMcapSink),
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


class TruthWriter:
    """The truth in the SHAPE.csv format to the open binary file ``out``, chunk by chunk: ``write(t_s)``
    writes Simulation.truth at those times (the rows of an angles chunk)."""

    def __init__(self, sim: Simulation, out: BinaryIO):
        self.sim, self.rows = sim, 0
        self._writer = ShapeWriter(out, sim.robot)

    def write(self, t_s: np.ndarray) -> None:
        if len(t_s):
            self._writer.write(np.asarray(t_s, dtype=float), self.sim.truth(t_s))
            self.rows += len(t_s)


def write_outputs(sim: Simulation, rate_hz: float, output: tuple[str | Path, BinaryIO] | None = None,
                  truth: BinaryIO | None = None) -> tuple[str | None, int]:
    """The sensors' output (``output``: its path, for the format, and the open file) and/or the truth
    (SHAPE.csv into the open file ``truth``), streamed: one pass of the simulation when the output is
    of the ANGLES rows (or there is none), else one for each. Returns what the output wrote and the
    truth's rows."""
    what, sink = None, None
    if output is not None:
        fmt = output_for(output[0])
        if truth is None or fmt.rows is None:
            what = fmt.write(sim, Path(output[0]), output[1], rate_hz)
        else:
            sink = fmt.rows(sim, Path(output[0]), output[1], rate_hz)
    if truth is None:
        return what, 0
    truth_rows = TruthWriter(sim, truth)
    for t_s, euler, age_ms in sim.angle_chunks_with_ages(rate_hz):
        if sink is not None:
            sink.write(t_s, euler, age_ms)
        truth_rows.write(t_s)
    if sink is not None:
        what = sink.close()
    return what, truth_rows.rows


__all__ = ["CHUNK_S", "DEFAULT_SECONDS", "MOTION_RATE_HZ", "OUTPUTS", "Output", "Simulation", "can_log_frames",
           "TruthWriter", "output_for", "simulate", "write_angles", "write_can_log", "write_output",
           "write_outputs", "write_truth"]
