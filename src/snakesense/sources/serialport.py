"""``serial:`` sources: one WT901 per serial port (USB adapters on a bench), through pyserial.

URI syntax::

    serial:PORT[@BAUD][,PORT[@BAUD]...][,@BAUD]

    serial:/dev/ttyUSB0                     one sensor, 115200 baud
    serial:/dev/ttyUSB0,/dev/ttyUSB1@9600   the second port at 9600 baud
    serial:/dev/ttyUSB0,/dev/ttyUSB1,@9600  both at 9600 (an item "@BAUD" sets the default)
    serial:COM3,COM4                        Windows ports; pyserial URLs (loop://, rfc2217://...) work too

A port's own ``@BAUD`` wins over the default; the default is the ``@BAUD`` item, else the
``baud=`` option (``--baud`` on the command line), else 115200. Port names cannot contain
``,``, and a ``@`` in an item must be followed by a baud rate (a positive integer).

Platforms: if the robot's [[sensors]] tables give ports, each port of the URI must be one
of them (compared as written, then as resolved paths) and its sensor's platform is used;
otherwise the ports are platforms 0, 1, ... in the order given.

Each port has a reader thread that feeds the bytes to its own WT901 parser (the C codec,
snakesense._core.Wt901Parser) and turns packets into Samples: 0x53 angle -> "euler"
(roll, pitch, yaw deg), 0x59 -> "quaternion" (w, x, y, z), 0x52 -> "gyro" (deg/s),
0x51 -> "accel" (g); other packet types are counted (``other_packets``), not returned.
t_s is time.monotonic() when the chunk holding the packet was read.

A port that fails (device unplugged, pty closed: the read raises or reports EOF) is
closed and marked disconnected (``disconnects``); the source keeps running and its thread
tries to open the port again every ``reopen_interval_s`` (0.5 s), counting ``reconnects``
when it comes back. Bytes that queued in the port before it was (re)opened are discarded:
their arrival times are unknown. With ``record_to=FILE.wt901`` every chunk read is also
written, with its time and platform, to a WT901 capture (snakesense.io.wt901capture).
"""

from __future__ import annotations

import collections
import os
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import serial

from .. import _core
from ..io.wt901capture import Wt901CaptureWriter
from ..model import Robot
from .base import PACKET_KINDS, Sample, Source, SourceError

DEFAULT_BAUD = 115200
REOPEN_INTERVAL_S = 0.5
READ_TIMEOUT_S = 0.1
MAX_QUEUED_SAMPLES = 100_000

_PARSER_COUNTERS = ("packets", "bytes_skipped", "checksum_errors", "unknown_types")


@dataclass(frozen=True)
class PortSpec:
    """One port of a serial: URI and the platform its sensor is on."""

    port: str
    baud: int
    platform: int


@dataclass(frozen=True)
class PortStatus:
    """A snapshot of one port's health (SerialSource.port_status())."""

    port: str
    baud: int
    platform: int
    connected: bool
    disconnects: int
    reconnects: int
    bytes_read: int
    packets: int
    bytes_skipped: int
    checksum_errors: int
    last_error: str


def _baud(text: str, uri: str) -> int:
    if not text.isdigit() or int(text) <= 0:
        raise SourceError(f"{uri}: baud rate must be a positive integer, got {text!r}")
    return int(text)


def parse_serial_uri(uri: str, robot: Robot, baud: int | None = None) -> list[PortSpec]:
    """The ports of ``serial:PORT[@BAUD][,PORT[@BAUD]...][,@BAUD]`` mapped to robot platforms.

    SourceError (a ValueError) naming the wrong part: no ports, an empty item, a bad baud rate, a port
    twice, a port not in the robot's [[sensors]], more ports than sensors.
    """
    body = uri[len("serial:"):] if uri.startswith("serial:") else uri
    shown = uri if uri.startswith("serial:") else f"serial:{uri}"
    default = DEFAULT_BAUD if baud is None else _baud(str(baud), shown)
    items: list[tuple[str, int | None]] = []
    default_given = False
    for item in body.split(","):
        item = item.strip()
        if not item:
            raise SourceError(f"{shown}: empty port name (ports are separated by ',')")
        port, at, rate = item.rpartition("@") if "@" in item else (item, "", "")
        if at and not port:
            if default_given:
                raise SourceError(f"{shown}: the default baud rate '@{rate}' is given twice")
            default, default_given = _baud(rate, shown), True
            continue
        items.append((port, _baud(rate, shown) if at else None))
    if not items:
        raise SourceError(f"{shown}: no serial port given (serial:PORT[@BAUD][,PORT...])")
    ports = [p for p, _ in items]
    for p in ports:
        if ports.count(p) > 1:
            raise SourceError(f"{shown}: port {p!r} is given twice")

    by_port = {s.port: s.platform for s in robot.sensors if s.port}
    specs = []
    if by_port:
        resolved = {os.path.realpath(p): platform for p, platform in by_port.items() if "://" not in p}
        for port, rate in items:
            platform = by_port.get(port)
            if platform is None and "://" not in port:
                platform = resolved.get(os.path.realpath(port))
            if platform is None:
                raise SourceError(f"{shown}: port {port!r} is not one of the robot's [[sensors]] ports "
                                 f"({', '.join(sorted(by_port))})")
            specs.append(PortSpec(port, rate or default, platform))
        platforms = [s.platform for s in specs]
        for s in specs:
            if platforms.count(s.platform) > 1:
                raise SourceError(f"{shown}: two ports name the sensor of platform {s.platform}")
    else:
        if len(items) > robot.sensor_count:
            raise SourceError(f"{shown}: {len(items)} ports but the robot has {robot.sensor_count} sensors "
                             f"(platforms 0..{robot.modules})")
        specs = [PortSpec(port, rate or default, k) for k, (port, rate) in enumerate(items)]
    return specs


class _Port:
    """State of one port: touched by its reader thread under ``lock``, read by the source."""

    def __init__(self, spec: PortSpec):
        self.spec = spec
        self.parser = _core.Wt901Parser()
        self.lock = threading.Lock()
        self.serial: Any = None
        self.connected = False
        self.ever_connected = False
        self.disconnects = 0
        self.reconnects = 0
        self.bytes_read = 0
        self.other_packets = 0
        self.last_error = ""
        self.thread: threading.Thread | None = None


class SerialSource(Source):
    """Samples from WT901s on serial ports; see the module docstring for the URI and behaviour.

    counters: packets, bytes_skipped, checksum_errors, unknown_types (the parsers'),
    other_packets, bytes_read, samples, samples_dropped (queue full: nobody reads),
    disconnects, reconnects, ports_disconnected (now), record_errors. port_status() gives
    them per port.

    missing_ok: a port that cannot be opened at start is retried like an unplugged one
    (default: SourceError naming the port). record_to: path of a WT901 capture to write;
    if writing it fails (disk full) recording stops, ``record_error`` says why, and
    ``counters["record_errors"]`` is 1; the samples keep coming.
    """

    def __init__(self, uri: str, robot: Robot, *, baud: int | None = None, record_to: str | Path | None = None,
                 missing_ok: bool = False, reopen_interval_s: float = REOPEN_INTERVAL_S,
                 max_queued_samples: int = MAX_QUEUED_SAMPLES):
        super().__init__(uri if uri.startswith("serial:") else f"serial:{uri}")
        self.robot = robot
        self.specs = parse_serial_uri(uri, robot, baud)
        self.reopen_interval_s = float(reopen_interval_s)
        self._ports = [_Port(spec) for spec in self.specs]
        self._queue: collections.deque[Sample] = collections.deque()
        self._max_queued = int(max_queued_samples)
        self._cond = threading.Condition()
        self._stopping = threading.Event()
        self._samples = 0
        self._dropped = 0
        self._capture: Wt901CaptureWriter | None = None
        self.record_error = ""  # why recording stopped, if it did (the source goes on)
        try:
            for port in self._ports:
                if not self._open(port) and not missing_ok:
                    raise SourceError(f"{self.uri}: cannot open {port.spec.port}: {port.last_error}")
            if record_to is not None:
                self._capture = Wt901CaptureWriter(record_to)
        except BaseException:
            self.close()
            raise
        for port in self._ports:
            port.thread = threading.Thread(target=self._run, args=(port,), daemon=True,
                                           name=f"snakesense serial {port.spec.port}")
            port.thread.start()

    # ---- the Source interface ----

    def read(self, timeout_s: float) -> list[Sample]:
        """The samples that arrived, waiting at most ``timeout_s`` for the first one."""
        deadline = time.monotonic() + max(0.0, float(timeout_s))
        with self._cond:
            while not self._queue and not self._closed:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    break
                self._cond.wait(remaining)
            samples = list(self._queue)
            self._queue.clear()
        return samples

    @property
    def counters(self) -> dict[str, int]:
        totals = dict.fromkeys(_PARSER_COUNTERS, 0)
        totals.update(other_packets=0, bytes_read=0, disconnects=0, reconnects=0, ports_disconnected=0)
        for port in self._ports:
            with port.lock:
                for name in _PARSER_COUNTERS:
                    totals[name] += getattr(port.parser, name)
                totals["other_packets"] += port.other_packets
                totals["bytes_read"] += port.bytes_read
                totals["disconnects"] += port.disconnects
                totals["reconnects"] += port.reconnects
                totals["ports_disconnected"] += not port.connected
        with self._cond:
            totals["samples"] = self._samples
            totals["samples_dropped"] = self._dropped
        totals["record_errors"] = int(bool(self.record_error))
        return totals

    def port_status(self) -> list[PortStatus]:
        """One PortStatus per port, in the URI's order."""
        out = []
        for port in self._ports:
            with port.lock:
                out.append(PortStatus(port.spec.port, port.spec.baud, port.spec.platform, port.connected,
                                      port.disconnects, port.reconnects, port.bytes_read, port.parser.packets,
                                      port.parser.bytes_skipped, port.parser.checksum_errors, port.last_error))
        return out

    def _close(self) -> None:
        """Stop the reader threads, close the ports and the capture (Source.close: once)."""
        self._stopping.set()
        for port in self._ports:
            ser = port.serial
            if ser is not None and hasattr(ser, "cancel_read"):
                try:
                    ser.cancel_read()
                except (OSError, serial.SerialException):
                    pass
        for port in self._ports:
            if port.thread is not None:
                port.thread.join(timeout=5 * READ_TIMEOUT_S + self.reopen_interval_s)
        for port in self._ports:
            with port.lock:
                self._release(port)
        if self._capture is not None:
            self._capture.close()
        with self._cond:
            self._cond.notify_all()

    # ---- reader threads ----

    def _open(self, port: _Port) -> bool:
        spec = port.spec
        try:
            kwargs: dict[str, Any] = dict(baudrate=spec.baud, timeout=READ_TIMEOUT_S)
            if "://" not in spec.port:
                kwargs["exclusive"] = True  # another program reading the same port would steal bytes
            ser = serial.serial_for_url(spec.port, **kwargs)
            ser.reset_input_buffer()
        except (OSError, serial.SerialException, ValueError) as e:
            with port.lock:
                port.last_error = str(e) or type(e).__name__
            return False
        with port.lock:
            port.serial = ser
            port.connected = True
            if port.ever_connected:
                port.reconnects += 1
            port.ever_connected = True
        return True

    def _release(self, port: _Port) -> None:
        ser, port.serial = port.serial, None
        if ser is not None:
            try:
                ser.close()
            except (OSError, serial.SerialException):
                pass

    def _run(self, port: _Port) -> None:
        while not self._stopping.is_set():
            ser = port.serial
            if ser is None:
                if not self._open(port):
                    self._stopping.wait(self.reopen_interval_s)
                continue
            try:
                data = ser.read(ser.in_waiting or 1)
            except (OSError, serial.SerialException, TypeError, AttributeError) as e:
                # TypeError/AttributeError: pyserial internals after close() from another thread.
                if self._stopping.is_set():
                    return
                with port.lock:
                    port.last_error = str(e) or type(e).__name__
                    port.connected = False
                    port.disconnects += 1
                    self._release(port)
                continue
            if data:
                self._handle(port, time.monotonic(), data)

    def _handle(self, port: _Port, t_s: float, data: bytes) -> None:
        platform = port.spec.platform
        if self._capture is not None and not self.record_error:
            try:
                self._capture.write(t_s, platform, data)
            except (OSError, ValueError) as e:  # disk full, file gone: stop recording, keep reading
                self.record_error = f"{self._capture.path}: {e}"
        with port.lock:
            port.bytes_read += len(data)
            types, words = port.parser.feed(data)
        samples = []
        other = 0
        for packet_type, w in zip(types.tolist(), words.tolist()):
            kind = PACKET_KINDS.get(packet_type)
            if kind is None:
                other += 1
                continue
            name, count, scale = kind
            samples.append(Sample(t_s, platform, name, tuple(v * scale for v in w[:count]), None, 0))
        if other:
            with port.lock:
                port.other_packets += other
        if samples:
            with self._cond:
                overflow = len(self._queue) + len(samples) - self._max_queued
                if overflow > 0:  # keep the newest
                    for _ in range(min(overflow, len(self._queue))):
                        self._queue.popleft()
                    self._dropped += overflow
                self._queue.extend(samples[-self._max_queued:])
                self._samples += len(samples)
                self._cond.notify_all()


def open_serial_source(uri: str, robot: Robot, *, fast: bool = False, **opts: Any) -> SerialSource:
    """The registry's opener of ``serial:PORT[,PORT...]`` URIs (opts: baud=, record_to=, ...)."""
    if fast:
        raise SourceError(f"{uri!r}: fast applies to replay: sources only")
    if not uri.partition(":")[2]:
        raise SourceError(f"{uri!r}: missing PORT in serial:PORT[,PORT...]")
    return SerialSource(uri, robot, **opts)
