"""Live outputs of the simulated sensor network: a CAN bus or one pseudo-terminal per sensor.

    robot = Robot.from_toml("robot.toml")
    samples = network.samples()                       # sim.sensors.SensorNetwork, arrival order
    with CanTransmitter("can:udp_multicast:239.74.163.2", robot) as tx:
        play(samples, tx, stop=threading.Event())      # in real time, until the samples end or stop is set

    with PtyTransmitter(robot) as tx:                  # /tmp/snakesense-sim-XXXX/p0 .. pN -> /dev/pts/K
        print(tx.source_uri)                           # serial:/tmp/.../p0,/tmp/.../p1,...
        play(samples, tx)

What goes out is what real hardware would send for each ``sources.Sample`` (docs/can.md,
docs/wt901.md): the sample's values turned back into the int16 words of the WT901
(angle deg * 32768/180, quaternion * 32768, rate deg/s * 32768/2000, acceleration
g * 32768/16, rounded; angles wrap like the sensor's, so +180 deg is sent as -32768, the
others saturate), so a receiver decodes exactly the simulated quantised values.

- ``CanTransmitter``: the snakesense CAN protocol through ``snakesense._core.can_pack``: an
  Euler frame (0x100 + node, with the sample's counter and status), a quaternion frame
  (0x140 + node), rate and acceleration frames (0x180 / 0x1C0 + node) for such samples; a
  sensor with a ``can_id`` in the robot file is a WitMotion CAN sensor and gets WitMotion
  frames (``55 TYPE`` + three words; no quaternion) on that identifier instead.
- ``PtyTransmitter``: one pty pair per sensor, the WT901's UART byte stream written to the
  master side through ``snakesense._core.wt901_encode``: 0x53 angle (fourth word 0),
  0x59 quaternion, 0x52 rate, 0x51 acceleration packets. Symbolic links ``p0`` .. ``pN``
  (sensor of platform Pi) in a temporary directory name the slave sides.

- ``sim_bus``: the other way round, a ``sim:`` source's samples as the CAN frames a bus would
  deliver (a python-can-like ``recv(timeout)``), which is how ``record --source sim`` records them.

``play`` paces the samples on ``time.monotonic()``: sample time ``t_s`` goes out at
``start + (t_s - t_start_s)``; when it falls behind (a slow machine) it sends the late
samples at once rather than skipping them.
"""

from __future__ import annotations

import collections
import itertools
import math
import os
import shutil
import tempfile
import threading
import time
import tty
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Protocol, Sequence

from .. import _core
from ..model import Robot
from ..sources import open_source
from ..sources.base import DEG_PER_LSB, DPS_PER_LSB, G_PER_LSB, QUATERNION_PER_LSB, Sample, Source
from ..sources.can import open_can_bus

# kind -> (units per LSB, WT901 packet type, number of words)
_KINDS = {
    "euler": (DEG_PER_LSB, 0x53, 3),
    "quaternion": (QUATERNION_PER_LSB, 0x59, 4),
    "gyro": (DPS_PER_LSB, 0x52, 3),
    "accel": (G_PER_LSB, 0x51, 3),
}


def raw_words(kind: str, values: Sequence[float]) -> list[int]:
    """The int16 words the WT901 sends for a sample's values (see the module docstring).

    Angles wrap (the sensor's range is -180 .. 179.9945 deg: raw 32768 is -32768); the
    other kinds saturate at -32768 .. 32767. ValueError for an unknown kind, a wrong
    number of values or a non-finite value.
    """
    try:
        scale, _, count = _KINDS[kind]
    except KeyError:
        raise ValueError(f"unknown sample kind {kind!r} (expected one of {', '.join(_KINDS)})") from None
    if len(values) != count:
        raise ValueError(f"a {kind} sample has {count} values, got {len(values)}")
    words = []
    for v in values:
        if not math.isfinite(v):
            raise ValueError(f"{kind} sample value {v} is not finite")
        raw = round(v / scale)
        if kind == "euler":
            raw = (raw + 32768) % 65536 - 32768
        else:
            raw = max(-32768, min(32767, raw))
        words.append(raw)
    return words


class Transmitter(Protocol):
    """What ``play`` sends samples through."""

    def send(self, sample: Sample) -> None: ...


@dataclass
class TransmitStats:
    """What a transmitter did: samples sent, samples it had no way to send, errors."""

    samples: int = 0
    frames: int = 0          # CAN frames or WT901 packets sent
    bytes: int = 0           # serial: bytes written
    unsendable: int = 0      # e.g. a quaternion for a WitMotion CAN sensor, a platform without a sensor route
    send_errors: int = 0     # CAN: the bus refused the frame (buffer full, bus off)
    bytes_dropped: int = 0   # serial: written while nobody read and the pty buffer was full


def can_routes(robot: Robot) -> dict[int, tuple[str, int]]:
    """platform -> ("snakesense", node) or ("witmotion", can_id): how each sensor reaches the bus
    (a sensor with a can_id is a WitMotion CAN sensor, else the snakesense node of robot.sensors)."""
    routes: dict[int, tuple[str, int]] = {}
    for s in robot.sensors:
        if s.can_id is not None:
            routes[s.platform] = ("witmotion", s.can_id)
        elif s.node is not None:
            routes[s.platform] = ("snakesense", s.node)
    return routes


def can_frame(sample: Sample, routes: dict[int, tuple[str, int]]) -> tuple[int, bytes] | None:
    """(CAN id, 8 data bytes) of a sample, or None if it has none (a platform without a route, or a
    quaternion for a WitMotion CAN sensor, whose frames hold three words)."""
    route = routes.get(sample.platform)
    if route is None:
        return None
    words = raw_words(sample.kind, sample.values)
    how, number = route
    if how == "snakesense":
        return _core.can_pack(sample.kind, number, words, (sample.counter or 0) & 0xFF, sample.status & 0xFF)
    if sample.kind == "quaternion":
        return None
    data = bytes([0x55, _KINDS[sample.kind][1]]) + b"".join((w & 0xFFFF).to_bytes(2, "little") for w in words)
    return number, data


class CanTransmitter:
    """Sends samples as snakesense CAN frames (or WitMotion CAN frames) on a python-can bus.

    bus_uri: can:INTERFACE:CHANNEL[@BITRATE] (sources.open_can_bus; a bad URI or a bus that
    cannot be opened raises SourceError, a ValueError). bus_kwargs go to python-can's Bus.
    """

    SEND_TIMEOUT_S = 0.1

    def __init__(self, bus_uri: str, robot: Robot, **bus_kwargs: Any):
        import can

        self._can = can
        self.uri = bus_uri
        self.robot = robot
        self.stats = TransmitStats()
        self.last_error = ""
        self.routes = can_routes(robot)
        self.bus = open_can_bus(bus_uri, **bus_kwargs)
        self._closed = False

    def frame(self, sample: Sample) -> tuple[int, bytes] | None:
        """(CAN id, 8 data bytes) of a sample, or None (``can_frame``)."""
        return can_frame(sample, self.routes)

    def send(self, sample: Sample) -> None:
        frame = self.frame(sample)
        if frame is None:
            self.stats.unsendable += 1
            return
        can_id, data = frame
        msg = self._can.Message(arbitration_id=can_id, data=data, is_extended_id=False)
        try:
            self.bus.send(msg, timeout=self.SEND_TIMEOUT_S)
        except self._can.CanError as e:
            self.stats.send_errors += 1
            self.last_error = str(e)
            return
        self.stats.samples += 1
        self.stats.frames += 1

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self.bus.shutdown()

    def __enter__(self) -> "CanTransmitter":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


class PtyTransmitter:
    """One pseudo-terminal per sensor of ``robot``, carrying the WT901's byte stream.

    ``links[i]`` (``DIR/p<i>``) points at ``slave_names[i]`` (``/dev/pts/K``), the port of the
    sensor on platform Pi; ``source_uri`` is the matching ``serial:`` source (ports in
    platform order, as SerialSource maps them for a robot whose [[sensors]] name no ports).
    DIR is a new temporary directory unless ``directory`` is given; ``close`` closes the
    ptys and removes the links (and DIR if it made it). The slave sides stay open here as
    well, so that a reader may close and reopen its port; bytes queued before a reader
    opens the port are discarded by it (SerialSource resets its input).
    """

    def __init__(self, robot: Robot, directory: str | Path | None = None):
        self.robot = robot
        self.stats = TransmitStats()
        self._made_dir = directory is None
        self.directory = Path(tempfile.mkdtemp(prefix="snakesense-sim-")) if directory is None else Path(directory)
        self._masters: list[int] = []
        self._slaves: list[int] = []
        self.links: list[Path] = []
        self.slave_names: list[str] = []
        self._lock = threading.Lock()
        self._closed = False
        try:
            for i in range(robot.sensor_count):
                master, slave = os.openpty()
                self._masters.append(master)
                self._slaves.append(slave)
                tty.setraw(slave)  # bytes pass unchanged: no echo, no CR/LF translation
                os.set_blocking(master, False)
                name = os.ttyname(slave)
                link = self.directory / f"p{i}"
                if link.is_symlink() or link.exists():
                    link.unlink()
                os.symlink(name, link)
                self.links.append(link)
                self.slave_names.append(name)
        except BaseException:
            self.close()
            raise

    @property
    def source_uri(self) -> str:
        return "serial:" + ",".join(str(p) for p in self.links)

    def packet(self, sample: Sample) -> bytes:
        """The WT901 packet of a sample (11 bytes)."""
        words = raw_words(sample.kind, sample.values)
        if len(words) == 3:
            words.append(0)  # angle: version; rate, acceleration: temperature
        return _core.wt901_encode(_KINDS[sample.kind][1], words)

    def send(self, sample: Sample) -> None:
        if not 0 <= sample.platform < len(self._masters):
            self.stats.unsendable += 1
            return
        self.write(sample.platform, self.packet(sample))
        self.stats.samples += 1
        self.stats.frames += 1

    def write(self, platform: int, data: bytes) -> None:
        """Write raw bytes to a sensor's port (what is not taken by a full pty is counted as dropped)."""
        with self._lock:
            if self._closed:
                return
            try:
                written = os.write(self._masters[platform], data)
            except BlockingIOError:  # nobody reads and the buffer is full: lost, as on a real line
                written = 0
            except OSError:
                written = 0
        self.stats.bytes += written
        self.stats.bytes_dropped += len(data) - written

    def close(self) -> None:
        with self._lock:
            if self._closed:
                return
            self._closed = True
        for link in self.links:
            if link.is_symlink():
                link.unlink()
        for fd in self._masters + self._slaves:
            try:
                os.close(fd)
            except OSError:
                pass
        if self._made_dir:
            shutil.rmtree(self.directory, ignore_errors=True)

    def __enter__(self) -> "PtyTransmitter":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


class SimBus:
    """The CAN frames of a simulated network's samples, received like a bus's (python-can's
    ``recv(timeout)`` -> ``can.Message`` or None, ``shutdown()``), for ``sources.capture.record``.

    Each sample of ``source`` becomes the frame its node (or WitMotion CAN sensor) sends for it
    (``can_frame``; samples without one are counted in ``unsendable``), stamped as a bus stamps
    what it receives: the wall clock (time.time()) at its arrival, or, from a fast source, its
    arrival on the simulation's clock (0 at the start, as ``simulate -o capture.blf`` writes).
    ``ended`` once the source has ended and every frame was received.
    """

    def __init__(self, source: Source, robot: Robot):
        import can

        self._message = can.Message
        self.source = source
        self.routes = can_routes(robot)
        self.unsendable = 0
        self._offset_s = time.time() - time.monotonic() if getattr(source, "realtime", True) else 0.0
        self._pending: collections.deque[Any] = collections.deque()

    @property
    def ended(self) -> bool:
        return self.source.ended and not self._pending

    def recv(self, timeout: float | None = None) -> Any:
        if not self._pending and not self.source.ended:
            for sample in self.source.read(0.1 if timeout is None else timeout):
                frame = can_frame(sample, self.routes)
                if frame is None:
                    self.unsendable += 1
                    continue
                self._pending.append(self._message(timestamp=sample.t_s + self._offset_s, arbitration_id=frame[0],
                                                   data=frame[1], is_extended_id=False, channel="can0"))
        return self._pending.popleft() if self._pending else None

    def shutdown(self) -> None:
        self.source.close()


def sim_bus(uri: str, robot: Robot | None, *, fast: bool = False, seconds: float | None = None, **opts: Any) -> SimBus:
    """A SimBus over ``open_source(uri, robot, fast=fast, seconds=seconds, **opts)`` (a sim: URI;
    the source's own errors, e.g. without a robot, are SourceErrors)."""
    return SimBus(open_source(uri, robot, fast=fast, seconds=seconds, **opts), robot)  # type: ignore[arg-type]


@dataclass
class PlayStats:
    samples: int = 0
    seconds: float = 0.0         # wall-clock time of the play
    stopped: bool = False        # True when ``stop`` ended it before the samples did
    max_late_s: float = 0.0      # the latest a sample went out after its due time


def play(samples: Iterable[Sample], transmitter: Transmitter, *, stop: threading.Event | None = None,
         t_start_s: float | None = None, seconds: float | None = None, speed: float = 1.0,
         clock: Any = time.monotonic) -> PlayStats:
    """Send ``samples`` (in time order) through ``transmitter`` in real time.

    Sample time t goes out at wall time start + (t - t_start_s) / speed; t_start_s defaults
    to the first sample's t_s. Returns when the samples end, when ``stop`` is set, or after
    ``seconds`` of sample time. Waits are on ``stop`` so that setting it ends the play at once.
    """
    if not (math.isfinite(speed) and speed > 0):
        raise ValueError(f"speed must be a positive number, got {speed}")
    stop = stop or threading.Event()
    stats = PlayStats()
    samples = iter(samples)
    first = next(samples, None)  # a generator may do its set-up here: before the clock starts
    start = clock()
    if first is None:
        return stats
    t0 = t_start_s
    send = transmitter.send
    for sample in itertools.chain((first,), samples):
        if t0 is None:
            t0 = sample.t_s
        if seconds is not None and sample.t_s - t0 > seconds:
            break
        due = start + (sample.t_s - t0) / speed
        delay = due - clock()
        if delay > 0:
            if stop.wait(delay):
                stats.stopped = True
                break
        elif stop.is_set():
            stats.stopped = True
            break
        else:
            stats.max_late_s = max(stats.max_late_s, -delay)
        send(sample)
        stats.samples += 1
    stats.seconds = clock() - start
    return stats


__all__ = ["CanTransmitter", "PlayStats", "PtyTransmitter", "SimBus", "TransmitStats", "Transmitter", "can_frame",
           "can_routes", "play", "raw_words", "sim_bus"]
