"""Sensor sources: where timestamped IMU samples come from (protocol: docs/can.md).

Every source is chosen by a URI-like string, the ``--source`` of the command line:

    can:INTERFACE:CHANNEL[@BITRATE]   python-can's Bus (socketcan, pcan, kvaser, slcan, virtual,
                                      udp_multicast, ...), e.g. can:socketcan:can0,
                                      can:pcan:PCAN_USBBUS1@1000000, can:virtual:bench
    serial:PORT[,PORT...]             one WT901 per serial port (snakesense.serial_source)
    replay:FILE                       a recording: a python-can log (.log candump -L, .asc, .blf,
                                      .trc), a WT901 byte capture (.wt901) or an angles CSV (.csv),
                                      in real time, or as fast as possible with ``fast=True``
    sim[:MOTION]                      the simulated WT901 network of the robot (snakesense.sim.source;
                                      MOTION: random, sweep, arbitrary, still or csv:FILE)

and gives ``Sample`` objects through one interface (``Source``): ``read(timeout_s)`` returns
what arrived within ``timeout_s`` and never blocks longer; iterating yields samples until a
replay ends or the source is closed; ``close`` (idempotent, also on leaving a ``with``)
releases the bus, port or file; ``counters`` reports what could not be used.

Robot mapping (``robot.sensors``): a snakesense CAN frame from node k is the sensor whose
``node`` is k; a WitMotion CAN sensor frame is the sensor whose ``can_id`` is its identifier.
"""

from __future__ import annotations

import collections
import io
import math
import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

from . import _core
from .robot import Robot, Sensor

KINDS = ("euler", "quaternion", "gyro", "accel")

# Units of the raw int16 words (WT901 and snakesense CAN).
DEG_PER_LSB = 180.0 / 32768.0
QUATERNION_PER_LSB = 1.0 / 32768.0
DPS_PER_LSB = 2000.0 / 32768.0
G_PER_LSB = 16.0 / 32768.0
_SCALE = {"euler": DEG_PER_LSB, "quaternion": QUATERNION_PER_LSB, "gyro": DPS_PER_LSB, "accel": G_PER_LSB}

# Status bit flags of snakesense CAN frames (docs/can.md).
STATUS_SENSOR_TIMEOUT = _core.STATUS_SENSOR_TIMEOUT    # 1: the node heard nothing from its WT901 in time
STATUS_CHECKSUM_ERRORS = _core.STATUS_CHECKSUM_ERRORS  # 2: WT901 checksum errors since the previous frame
STATUS_RESYNC = _core.STATUS_RESYNC                    # 4: bytes skipped to resynchronise since then
STATUS_NAMES = {STATUS_SENSOR_TIMEOUT: "timeout", STATUS_CHECKSUM_ERRORS: "checksum", STATUS_RESYNC: "resync"}

CAN_ID_FIRST, CAN_ID_LAST = 0x100, 0x1FF  # 0x100 + k Euler ... 0x1C0 + k acceleration, k = 0..63
CAN_LOG_SUFFIXES = (".log", ".asc", ".blf", ".trc")
WT901_SUFFIXES = (".wt901", ".bin")  # snakesense.wt901capture: a capture, or one sensor's raw bytes
REPLAY_SUFFIXES = CAN_LOG_SUFFIXES + WT901_SUFFIXES + (".csv",)
DEFAULT_BITRATE = 1_000_000
# python-can interfaces whose bit rate is not set by the program (the OS or nothing sets it).
_NO_BITRATE = frozenset({"socketcan", "virtual", "udp_multicast", "socketcand"})
_WITMOTION_KINDS = {0x51: "accel", 0x52: "gyro", 0x53: "euler"}


class SourceError(ValueError):
    """A source cannot be opened or its URI is wrong; the message names the part at fault."""


@dataclass(frozen=True, slots=True)
class Sample:
    """One measurement of one sensor.

    t_s      when it arrived, on the source's clock: time.monotonic() for live sources,
             the recording's own timestamp for replays
    platform 0..n, the platform the sensor sits on (robot.sensors)
    kind     "euler" | "quaternion" | "gyro" | "accel"
    values   euler: (roll, pitch, yaw) deg (WT901); quaternion: (w, x, y, z);
             gyro: angular rate (x, y, z) deg/s; accel: (x, y, z) g
    counter  the sample counter when the transport has one (snakesense CAN: uint8), else None
    status   STATUS_* flags, 0 when the transport has none. An Euler sample with
             STATUS_SENSOR_TIMEOUT is a node's timeout frame (zero angles, the last counter
             repeated): it tells the sensor is silent and carries no measurement
    """

    t_s: float
    platform: int
    kind: str
    values: tuple
    counter: int | None
    status: int


def dbc_file() -> Any:
    """The snakesense CAN protocol as a DBC file shipped in the package (a Traversable path):
    ``cantools.database.load_file(str(dbc_file()))``."""
    from importlib.resources import files

    return files("snakesense") / "data" / "snakesense.dbc"


def sensor_label(sensor: Sensor) -> str:
    """How a sensor is reached, for tables and messages: "node 3", "can 0x050", "/dev/ttyUSB0"."""
    parts = []
    if sensor.node is not None:
        parts.append(f"node {sensor.node}")
    if sensor.can_id is not None:
        parts.append(f"can 0x{sensor.can_id:03X}")
    if sensor.port is not None:
        parts.append(sensor.port)
    return ", ".join(parts) or "-"


class Source:
    """The interface of every source (see the module docstring); subclasses implement ``read``.

    realtime: True when ``now_s()`` follows the wall clock (live sources, real-time replays);
    False for a fast replay, whose time is that of the samples it has given.
    """

    realtime = True

    def __init__(self, uri: str = ""):
        self.uri = uri
        self.ended = False
        self._counters: dict[str, int] = {}
        self._closed = False

    @property
    def counters(self) -> dict[str, int]:
        """Health counts of this source (what each counts: the subclass's docstring)."""
        return self._counters

    def read(self, timeout_s: float) -> list[Sample]:
        """The samples that arrived within ``timeout_s`` seconds (maybe none); never blocks longer."""
        raise NotImplementedError

    def now_s(self) -> float:
        """The current time on the source's clock (the clock of Sample.t_s)."""
        return time.monotonic()

    def wait(self, timeout_s: float) -> None:
        """Sleep ``timeout_s`` on the source's clock (the frames driver waits for its ticks here)."""
        if timeout_s > 0:
            time.sleep(timeout_s)

    @property
    def closed(self) -> bool:
        return self._closed

    def close(self) -> None:
        """Release the bus, port or file; safe to call more than once."""
        if not self._closed:
            self._closed = True
            self._close()

    def _close(self) -> None:
        pass

    def _count(self, key: str, k: int = 1) -> None:
        self._counters[key] = self._counters.get(key, 0) + k

    def __enter__(self) -> "Source":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def __iter__(self) -> Iterator[Sample]:
        while not self.ended and not self._closed:
            yield from self.read(0.1)

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.uri}>"


# ---- CAN decoding (shared by the live bus and CAN log replays) ----

class CanDecoder:
    """snakesense and WitMotion CAN frames -> Samples for a robot, counting what it cannot use.

    counters: frames, samples (frames that gave one), unknown_ids (not ours and no WitMotion
    sensor of the robot), bad_dlc (one of our identifiers with a DLC other than 8),
    node_beyond_robot (a snakesense frame
    from a node no sensor of the robot has), error_frames, remote_frames, extended_ids,
    witmotion_bad (a WitMotion sensor's identifier carrying something else), witmotion_other
    (magnetometer or other WitMotion packets, not used). unknown_id_counts: the unknown
    identifiers seen (at most 64 of them) and how often.
    """

    MAX_UNKNOWN_IDS_KEPT = 64

    def __init__(self, robot: Robot, counters: dict[str, int]):
        self.platform_of_node = {s.node: s.platform for s in robot.sensors if s.node is not None}
        self.platform_of_can_id = {s.can_id: s.platform for s in robot.sensors if s.can_id is not None}
        self.counters = counters
        self.unknown_id_counts: dict[int, int] = {}
        for key in ("frames", "samples", "unknown_ids", "bad_dlc", "node_beyond_robot"):
            counters.setdefault(key, 0)

    def _count(self, key: str) -> None:
        self.counters[key] = self.counters.get(key, 0) + 1

    def decode(self, can_id: int, data: bytes, t_s: float, out: list[Sample], *, extended: bool = False,
               remote: bool = False, error: bool = False) -> None:
        """Append the Sample of one frame to ``out`` (or count why there is none)."""
        if error or remote or extended:
            self.counters["frames"] += 1
            return self._count("error_frames" if error else "remote_frames" if remote else "extended_ids")
        self._decode(can_id, data, t_s, out)

    def decode_message(self, msg: Any, t_s: float, out: list[Sample]) -> None:
        """As ``decode`` for a python-can Message (its data's length is taken as the DLC)."""
        if msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id:
            self.decode(msg.arbitration_id, b"", t_s, out, extended=msg.is_extended_id,
                        remote=msg.is_remote_frame, error=msg.is_error_frame)
        else:
            self._decode(msg.arbitration_id, msg.data or b"", t_s, out)

    def _decode(self, can_id: int, data: Any, t_s: float, out: list[Sample]) -> None:
        counters = self.counters
        counters["frames"] += 1
        platform = self.platform_of_can_id.get(can_id)
        if platform is not None:
            return self._decode_witmotion(bytes(data), platform, t_s, out)
        try:
            kind, node, raw, counter, status = _core.can_unpack(can_id, data)
        except ValueError:
            if CAN_ID_FIRST <= can_id <= CAN_ID_LAST:
                counters["bad_dlc"] += 1
                return None
            counters["unknown_ids"] += 1
            if can_id in self.unknown_id_counts or len(self.unknown_id_counts) < self.MAX_UNKNOWN_IDS_KEPT:
                self.unknown_id_counts[can_id] = self.unknown_id_counts.get(can_id, 0) + 1
            return None
        platform = self.platform_of_node.get(node)
        if platform is None:
            counters["node_beyond_robot"] += 1
            return None
        counters["samples"] += 1
        if kind == "euler":
            out.append(Sample(t_s, platform, kind, (raw[0] * DEG_PER_LSB, raw[1] * DEG_PER_LSB, raw[2] * DEG_PER_LSB),
                              counter, status))
        elif kind == "quaternion":
            q = QUATERNION_PER_LSB
            out.append(Sample(t_s, platform, kind, (raw[0] * q, raw[1] * q, raw[2] * q, raw[3] * q), None, 0))
        else:
            scale = _SCALE[kind]
            out.append(Sample(t_s, platform, kind, (raw[0] * scale, raw[1] * scale, raw[2] * scale), counter, status))
        return None

    def _decode_witmotion(self, data: bytes, platform: int, t_s: float, out: list[Sample]) -> None:
        try:
            packet_type, words = _core.can_unpack_witmotion(data)
        except ValueError:
            return self._count("witmotion_bad")
        kind = _WITMOTION_KINDS.get(packet_type)
        if kind is None:
            return self._count("witmotion_other")
        scale = _SCALE[kind]
        self.counters["samples"] += 1
        out.append(Sample(t_s, platform, kind, (words[0] * scale, words[1] * scale, words[2] * scale), None, 0))
        return None


# ---- can:INTERFACE:CHANNEL[@BITRATE] ----

_BITRATE = re.compile(r"^(\d+(?:\.\d+)?)([kKmM]?)$")


def parse_can_uri(uri: str) -> tuple[str, str, int | None]:
    """("can:pcan:PCAN_USBBUS1@500k") -> ("pcan", "PCAN_USBBUS1", 500000). CHANNEL may hold colons."""
    import can

    scheme, _, rest = uri.partition(":")
    if scheme != "can":
        raise SourceError(f"{uri!r}: a CAN source starts with 'can:'")
    interface, sep, channel = rest.partition(":")
    if not interface:
        raise SourceError(f"{uri!r}: missing INTERFACE in can:INTERFACE:CHANNEL[@BITRATE]")
    if interface not in can.VALID_INTERFACES:
        raise SourceError(f"{uri!r}: unknown CAN interface {interface!r} (python-can knows: "
                          f"{', '.join(sorted(can.VALID_INTERFACES))})")
    bitrate = None
    head, at, tail = channel.rpartition("@")
    if at:
        m = _BITRATE.match(tail)
        if not m:
            raise SourceError(f"{uri!r}: bit rate {tail!r} is not a number of bit/s (e.g. 1000000, 500k, 1M)")
        bitrate = round(float(m.group(1)) * {"": 1, "k": 1000, "m": 1_000_000}[m.group(2).lower()])
        if bitrate <= 0:
            raise SourceError(f"{uri!r}: bit rate must be > 0, got {tail!r}")
        channel = head
    if not sep or not channel:
        raise SourceError(f"{uri!r}: missing CHANNEL in can:INTERFACE:CHANNEL[@BITRATE] "
                          f"(e.g. can:socketcan:can0, can:virtual:bench)")
    return interface, channel, bitrate


def open_can_bus(uri: str, **bus_kwargs: Any) -> Any:
    """A python-can Bus for a can: URI (the default bit rate, 1 Mbit/s, where the program sets it)."""
    import can

    interface, channel, bitrate = parse_can_uri(uri)
    if bitrate is not None:
        bus_kwargs["bitrate"] = bitrate
    elif interface not in _NO_BITRATE:
        bus_kwargs.setdefault("bitrate", DEFAULT_BITRATE)
    try:
        return can.Bus(interface=interface, channel=channel, **bus_kwargs)
    except (can.CanError, OSError, ImportError, ValueError, TypeError) as e:
        raise SourceError(f"{uri}: cannot open the CAN bus: {e}") from None


class CanSource(Source):
    """Samples from a live CAN bus through python-can (see CanDecoder for the counters).

    Sample.t_s is when the frame arrived, on time.monotonic(): the interface's receive
    timestamp (socketcan's kernel time, ...) moved to the monotonic clock when it is a
    wall-clock time within the last ``TIMESTAMP_WINDOW_S``, else the time ``read`` took it.
    """

    MAX_BATCH = 4096  # frames taken by one read, so that a flooded bus cannot hold it forever
    TIMESTAMP_WINDOW_S = 1.0

    def __init__(self, uri: str, robot: Robot, **bus_kwargs: Any):
        super().__init__(uri)
        self.robot = robot
        self.decoder = CanDecoder(robot, self._counters)
        self.bus = open_can_bus(uri, **bus_kwargs)

    def read(self, timeout_s: float) -> list[Sample]:
        out: list[Sample] = []
        if self._closed:
            return out
        timeout_s = max(0.0, timeout_s)
        deadline = time.monotonic() + timeout_s
        decode = self.decoder.decode_message
        recv = self.bus.recv
        msg = recv(timeout=timeout_s)
        taken = 0
        if msg is not None:
            now = time.monotonic()
            wall_minus_mono = time.time() - now
            oldest = now - self.TIMESTAMP_WINDOW_S
        while msg is not None:
            t_s = (msg.timestamp or 0.0) - wall_minus_mono
            decode(msg, t_s if oldest <= t_s <= now else now, out)
            taken += 1
            if taken >= self.MAX_BATCH or (taken & 63 == 0 and time.monotonic() >= deadline):
                break
            msg = recv(timeout=0.0)
        return out

    def _close(self) -> None:
        self.bus.shutdown()


# ---- replay:FILE ----

class _CountingReader(io.RawIOBase):
    """A binary file that counts the bytes read from it (progress of a replay)."""

    def __init__(self, raw: Any):
        self._raw = raw
        self.position = 0

    def readable(self) -> bool:
        return True

    def readinto(self, buffer: Any) -> int:
        n = self._raw.readinto(buffer)
        self.position += n or 0
        return n

    def close(self) -> None:
        self._raw.close()
        super().close()


def _can_log_messages(path: Path, counting: _CountingReader, counters: dict[str, int]) -> Iterator[Any]:
    """python-can Messages of a .log/.asc/.blf/.trc file, surviving garbage and truncation.

    A candump .log line that python-can cannot parse is counted (decode_errors) and skipped;
    in the other formats python-can skips what it cannot parse, and an error from its reader
    (a truncated or corrupt file) is counted and ends the replay.
    """
    from can.io.asc import ASCReader
    from can.io.blf import BLFReader
    from can.io.canutils import CanutilsLogReader
    from can.io.trc import TRCReader

    suffix = path.suffix.lower()
    buffered = io.BufferedReader(counting, 1 << 16)
    if suffix == ".blf":
        file: Any = buffered
    else:
        file = io.TextIOWrapper(buffered, encoding="utf-8", errors="replace", newline=None)
    try:
        reader_class = {".log": CanutilsLogReader, ".asc": ASCReader, ".blf": BLFReader, ".trc": TRCReader}[suffix]
        while True:
            try:
                yield from reader_class(file)
                return
            except Exception:  # noqa: BLE001 - python-can's readers raise whatever parsing hits
                counters["decode_errors"] = counters.get("decode_errors", 0) + 1
                if suffix != ".log" or file.closed:
                    return
                # candump lines are independent: go on with the next line on the same file
    finally:
        file.close()


class ReplaySource(Source):
    """Samples from a recording: a python-can log (.log, .asc, .blf, .trc), a WT901 capture
    (.wt901, or one sensor's raw bytes .bin: snakesense.wt901capture) or an angles CSV.

    Sample.t_s is the recording's own timestamp. In real time (the default) samples are
    given when the recording's clock, started at the first sample, reaches them (``read``
    sleeps at most its timeout); ``fast=True`` gives them as fast as they are read, and
    ``now_s()`` is then the time of the last sample given. ``bytes_read`` / ``bytes_total``
    tell the progress through the file.

    counters: CAN logs: those of CanDecoder plus decode_errors (unreadable lines, or a
    truncated or corrupt file); WT901 captures: the parsers' packets, bytes_skipped,
    checksum_errors, unknown_types, other_packets (types not used), platform_beyond_robot,
    and the capture's truncated and bad_records.
    """

    BATCH = 4096

    def __init__(self, path: str | Path, robot: Robot, *, fast: bool = False, uri: str | None = None):
        path = Path(path)
        super().__init__(uri or f"replay:{path}")
        self.path = path
        self.robot = robot
        self.realtime = not fast
        suffix = path.suffix.lower()
        if suffix not in REPLAY_SUFFIXES:
            raise SourceError(f"{path}: cannot replay a {suffix or 'suffix-less'} file (replay takes "
                              f"{', '.join(REPLAY_SUFFIXES)})")
        if not path.exists():
            raise FileNotFoundError(2, "capture file not found", str(path))
        if path.is_dir():
            raise IsADirectoryError(21, "Is a directory", str(path))
        self.bytes_total = path.stat().st_size
        self._pending: collections.deque[Sample] = collections.deque()
        self._clock: tuple[float, float] | None = None  # (recording t_s, monotonic) at the start
        self._last_t_s = math.nan
        self._counting: _CountingReader | None = None
        self._capture: Any = None
        self._parsers: dict[int, Any] = {}
        self._reader: Any = None
        if suffix == ".csv":
            from .csvio import read_angles

            self._reader = read_angles(path, robot)
            self._batches: Iterator[list[Sample]] = self._csv_batches()
        elif suffix in WT901_SUFFIXES:
            from .wt901capture import open_capture

            self._capture = open_capture(path)
            self._counters.update(other_packets=0, platform_beyond_robot=0)
            self._batches = self._wt901_batches()
        else:
            self._counting = _CountingReader(open(path, "rb"))
            self.decoder = CanDecoder(robot, self._counters)
            self._counters.setdefault("decode_errors", 0)
            self._batches = self._can_batches(_can_log_messages(path, self._counting, self._counters))

    @property
    def counters(self) -> dict[str, int]:
        if self._capture is None:
            return self._counters
        totals = dict.fromkeys(("packets", "bytes_skipped", "checksum_errors", "unknown_types"), 0)
        for parser in self._parsers.values():
            for key in totals:
                totals[key] += getattr(parser, key)
        totals.update(self._counters, truncated=self._capture.truncated, bad_records=self._capture.bad_records)
        return totals

    @property
    def bytes_read(self) -> int:
        if self._counting is not None:
            return self._counting.position
        if self._capture is not None and self._capture.kind == "capture":
            from .wt901capture import MAGIC, _RECORD

            return len(MAGIC) + self._capture.records * _RECORD.size + self._capture.bytes
        if self._capture is not None:
            return self._capture.bytes
        return self.bytes_total if self.ended else 0

    def _can_batches(self, messages: Iterator[Any]) -> Iterator[list[Sample]]:
        decode = self.decoder.decode_message
        out: list[Sample] = []
        for msg in messages:
            decode(msg, float(msg.timestamp), out)
            if len(out) >= 64:
                yield out
                out = []
        if out:
            yield out

    def _csv_batches(self) -> Iterator[list[Sample]]:
        kind = self._reader.kind
        with self._reader:
            for chunk in self._reader:
                for t_s, angles in zip(chunk.t_s.tolist(), chunk.angles.tolist()):
                    yield [Sample(t_s, i, kind, tuple(a), None, 0) for i, a in enumerate(angles)]

    def _wt901_batches(self) -> Iterator[list[Sample]]:
        from .serial_source import PACKET_KINDS  # the serial source's packet -> Sample mapping

        sensors = self.robot.sensor_count
        for t_s, platform, data in self._capture:
            if platform >= sensors:
                self._count("platform_beyond_robot")
                continue
            parser = self._parsers.get(platform)
            if parser is None:
                parser = self._parsers[platform] = _core.Wt901Parser()
            types, words = parser.feed(data)
            batch = []
            for packet_type, w in zip(types.tolist(), words.tolist()):
                kind = PACKET_KINDS.get(packet_type)
                if kind is None:
                    self._count("other_packets")
                    continue
                name, count, scale = kind
                batch.append(Sample(t_s, platform, name, tuple(v * scale for v in w[:count]), None, 0))
            if batch:
                yield batch

    def _fill(self) -> bool:
        """Make sure a sample is pending unless the file is exhausted; False when nothing is left."""
        while not self._pending:
            batch = next(self._batches, None)
            if batch is None:
                return False
            self._pending.extend(batch)
        return True

    def now_s(self) -> float:
        if not self.realtime:
            return self._last_t_s
        if self._clock is None:
            if not self._fill():
                return self._last_t_s
            self._clock = (self._pending[0].t_s, time.monotonic())
        t0, wall0 = self._clock
        return t0 + (time.monotonic() - wall0)

    def read(self, timeout_s: float) -> list[Sample]:
        out: list[Sample] = []
        if self._closed or self.ended:
            return out
        deadline = time.monotonic() + max(0.0, timeout_s)
        pending = self._pending
        while self._fill():
            if not self.realtime:
                while len(out) < self.BATCH and self._fill():
                    out.append(pending.popleft())
                break
            now = self.now_s()
            while len(out) < self.BATCH and self._fill() and pending[0].t_s <= now:
                out.append(pending.popleft())
            if out or not pending:
                break
            wait = min(deadline - time.monotonic(), pending[0].t_s - now)  # the next sample is ahead
            if wait <= 0:
                break
            time.sleep(wait)
        if not self._fill():
            self.ended = True
        if out:
            self._last_t_s = out[-1].t_s
        return out

    def _close(self) -> None:
        self._batches.close()  # type: ignore[attr-defined] - a generator: closes the file it reads
        if self._counting is not None:
            self._counting.close()
        if self._reader is not None:
            self._reader.close()


# ---- the factory ----

def open_source(uri: str, robot: Robot, *, fast: bool = False, **opts: Any) -> Source:
    """Open a source by its URI (module docstring). Bad URIs raise SourceError (a ValueError).

    fast: replays and sim only, give the recording (or simulation) as fast as possible. opts: passed to the source
    (for can: to python-can's Bus, e.g. receive_own_messages=True).
    """
    if not isinstance(uri, str) or not uri:
        raise SourceError(f"source must be a non-empty string such as can:socketcan:can0, got {uri!r}")
    scheme, sep, rest = uri.partition(":")
    if scheme == "sim":
        from .sim.source import open_sim_source

        return open_sim_source(uri, robot, fast=fast, **opts)
    if fast and scheme != "replay":
        raise SourceError(f"{uri!r}: fast applies to replay: sources only")
    if scheme == "can" and sep:
        return CanSource(uri, robot, **opts)
    if scheme == "serial" and sep:
        if not rest:
            raise SourceError(f"{uri!r}: missing PORT in serial:PORT[,PORT...]")
        from .serial_source import SerialSource

        return SerialSource(uri, robot, **opts)
    if scheme == "replay" and sep:
        if not rest:
            raise SourceError(f"{uri!r}: missing FILE in replay:FILE")
        return ReplaySource(rest, robot, fast=fast, uri=uri, **opts)
    raise SourceError(f"{uri!r}: unknown source; expected can:INTERFACE:CHANNEL[@BITRATE], "
                      f"serial:PORT[,PORT...], replay:FILE or sim[:MOTION]")


__all__ = ["CanDecoder", "CanSource", "KINDS", "ReplaySource", "dbc_file", "STATUS_CHECKSUM_ERRORS", "STATUS_RESYNC",
           "STATUS_SENSOR_TIMEOUT", "Sample", "Source", "SourceError", "open_source", "parse_can_uri",
           "open_can_bus", "sensor_label"]
