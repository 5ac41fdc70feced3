"""The source interface: where timestamped IMU samples come from (protocol: docs/can.md).

Every source gives ``Sample`` objects through one interface (``Source``): ``read(timeout_s)``
returns what arrived within ``timeout_s`` and never blocks longer; iterating yields samples
until a replay ends or the source is closed; ``close`` (idempotent, also on leaving a
``with``) releases the bus, port or file; ``counters`` reports what could not be used.
Sources are opened by URI with ``snakesense.sources.open_source`` (the registry of schemes).

Robot mapping (``robot.sensors``): a snakesense CAN frame from node k is the sensor whose
``node`` is k; a WitMotion CAN sensor frame is the sensor whose ``can_id`` is its identifier.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Iterator

from .. import _core
from ..model import Robot, Sensor

KINDS = ("euler", "quaternion", "gyro", "accel")

# Units of the raw int16 words (WT901 and snakesense CAN).
DEG_PER_LSB = 180.0 / 32768.0
QUATERNION_PER_LSB = 1.0 / 32768.0
DPS_PER_LSB = 2000.0 / 32768.0
G_PER_LSB = 16.0 / 32768.0
UNITS_PER_LSB = {"euler": DEG_PER_LSB, "quaternion": QUATERNION_PER_LSB, "gyro": DPS_PER_LSB, "accel": G_PER_LSB}

# Status bit flags of snakesense CAN frames (docs/can.md).
STATUS_SENSOR_TIMEOUT = _core.STATUS_SENSOR_TIMEOUT    # 1: the node heard nothing from its WT901 in time
STATUS_CHECKSUM_ERRORS = _core.STATUS_CHECKSUM_ERRORS  # 2: WT901 checksum errors since the previous frame
STATUS_RESYNC = _core.STATUS_RESYNC                    # 4: bytes skipped to resynchronise since then
STATUS_NAMES = {STATUS_SENSOR_TIMEOUT: "timeout", STATUS_CHECKSUM_ERRORS: "checksum", STATUS_RESYNC: "resync"}

# WT901 packet type -> (sample kind, number of words, units per raw LSB): serial sources and WT901 captures.
PACKET_KINDS = {
    0x53: ("euler", 3, DEG_PER_LSB),
    0x59: ("quaternion", 4, QUATERNION_PER_LSB),
    0x52: ("gyro", 3, DPS_PER_LSB),
    0x51: ("accel", 3, G_PER_LSB),
}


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


def any_robot() -> Robot:
    """The robot assumed without a robot file: the most sensors, sensor i = CAN node i on Pi."""
    return Robot(modules=_core.MAX_MODULES - 1)  # 64 sensors: nodes 0..63
