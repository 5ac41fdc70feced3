"""``can:INTERFACE:CHANNEL[@BITRATE]`` sources: a live CAN bus through python-can's Bus
(socketcan, pcan, kvaser, slcan, virtual, udp_multicast, ...), e.g. can:socketcan:can0,
can:pcan:PCAN_USBBUS1@1000000, can:virtual:bench; and the decoding of snakesense and
WitMotion CAN frames shared with CAN log replays (protocol: docs/can.md).
"""

from __future__ import annotations

import re
import time
from typing import Any

from .. import _core
from ..model import Robot
from .base import DEG_PER_LSB, QUATERNION_PER_LSB, UNITS_PER_LSB, Sample, Source, SourceError

CAN_ID_FIRST, CAN_ID_LAST = 0x100, 0x1FF  # 0x100 + k Euler ... 0x1C0 + k acceleration, k = 0..63
DEFAULT_BITRATE = 1_000_000
# python-can interfaces whose bit rate is not set by the program (the OS or nothing sets it).
_NO_BITRATE = frozenset({"socketcan", "virtual", "udp_multicast", "socketcand"})
_WITMOTION_KINDS = {0x51: "accel", 0x52: "gyro", 0x53: "euler"}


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
            scale = UNITS_PER_LSB[kind]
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
        scale = UNITS_PER_LSB[kind]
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

    A receive that fails (python-can's CanError: socketcan's "Network is down" while the
    interface is down, an adapter's bus-off or overrun) is counted (``bus_errors``), its
    message kept in ``bus_error`` until a receive works again, and the read returns what it has
    (waiting out its timeout): the run goes on, its sensors stale, and takes the frames again
    once the bus is back.
    """

    MAX_BATCH = 4096  # frames taken by one read, so that a flooded bus cannot hold it forever
    TIMESTAMP_WINDOW_S = 1.0

    def __init__(self, uri: str, robot: Robot, **bus_kwargs: Any):
        import can

        super().__init__(uri)
        self.robot = robot
        self.decoder = CanDecoder(robot, self._counters)
        self._counters["bus_errors"] = 0
        self.bus_error = ""  # the message of the receive that failed, while the bus fails
        self._can_error = can.CanError
        self.bus = open_can_bus(uri, **bus_kwargs)

    def read(self, timeout_s: float) -> list[Sample]:
        out: list[Sample] = []
        if self._closed:
            return out
        timeout_s = max(0.0, timeout_s)
        deadline = time.monotonic() + timeout_s
        try:
            self._read(timeout_s, deadline, out)
            if self.bus_error:
                self.bus_error = ""
        except self._can_error as e:
            self._counters["bus_errors"] += 1
            self.bus_error = str(e) or type(e).__name__
            rest = deadline - time.monotonic()
            if rest > 0:  # a bus that fails at once is not read again at once
                time.sleep(rest)
        return out

    def _read(self, timeout_s: float, deadline: float, out: list[Sample]) -> None:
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

    def _close(self) -> None:
        self.bus.shutdown()


def dbc_file() -> Any:
    """The snakesense CAN protocol as a DBC file shipped in the package (a Traversable path):
    ``cantools.database.load_file(str(dbc_file()))``."""
    from importlib.resources import files

    return files("snakesense") / "data" / "snakesense.dbc"


def open_can_source(uri: str, robot: Robot, *, fast: bool = False, **opts: Any) -> "CanSource":
    """The registry's opener of ``can:`` URIs (opts go to python-can's Bus)."""
    if fast:
        raise SourceError(f"{uri!r}: fast applies to replay: sources only")
    return CanSource(uri, robot, **opts)
