"""A simulated WT901 on a pseudo-terminal, for tests of serial sources and the wt901 tool.

    sim = SimulatedWt901(tmp_path / "ttyWT0", rate_hz=100, angles_deg=lambda t: (10, -20, 30 * t))
    sim.start()                 # opens a pty pair; tmp_path/ttyWT0 -> /dev/pts/N; thread writes packets
    ... SerialSource opens "serial:" + str(tmp_path / "ttyWT0") ...
    sim.unplug()                # closes the pty (the reader sees EOF/EIO) and removes the link
    sim.replug()                # a NEW pty pair, the same link path re-pointed at it
    sim.stop()                  # unplug and end the thread (idempotent)

Re-plugging: a closed pty cannot be reopened, and the kernel may reuse its /dev/pts number,
so the port a test names is a symbolic link in a temporary directory. ``unplug`` removes it
(opening then fails, as for a USB adapter that is gone) and ``replug`` creates a new pty
pair and points the link at the new slave (atomically, through os.replace).

Packets are encoded here in Python (struct), independently of the C codec under test:
0x55, type, four int16 LE words, checksum = low byte of the sum of the first 10 bytes
(WT901 datasheet 5.1). Each period the simulator writes, in type order, the enabled
packets: 0x51 acceleration, 0x52 angular rate, 0x53 angle, 0x59 quaternion.

It also plays the sensor's side of the configuration protocol (datasheet 5.2): it parses
``FF AA reg lo hi`` commands written to the port and, as the real sensor, obeys them only
within 10 s after the unlock command (KEY 0x69 = 0xB588). It understands RATE (0x03:
changes the output rate at once), RSW (0x02: which packets are sent), CALSW (0x01: 0 normal,
1 accelerometer calibration, 4 zero yaw: the yaw sent from then on is relative to the one
at that moment, 7 magnetometer calibration), SAVE (0x00), and
records every command in ``commands`` (reg, value, obeyed) for the test to check. The
angles of every angle packet written are kept, in order, in ``sent_angles_deg``.
"""

from __future__ import annotations

import collections
import math
import os
import select
import struct
import threading
import time
import tty
from pathlib import Path
from typing import Callable, Sequence

RATE_CODES_HZ = {0x01: 0.2, 0x02: 0.5, 0x03: 1.0, 0x04: 2.0, 0x05: 5.0, 0x06: 10.0, 0x07: 20.0, 0x08: 50.0,
                 0x09: 100.0, 0x0A: 125.0, 0x0B: 200.0}
RSW_ACCEL, RSW_GYRO, RSW_ANGLE, RSW_QUATERNION = 0x02, 0x04, 0x08, 0x200
UNLOCK_KEY = 0xB588
UNLOCK_SECONDS = 10.0

Angles = Callable[[float], Sequence[float]]


def encode(packet_type: int, words: Sequence[int]) -> bytes:
    """One 11-byte WT901 packet."""
    body = bytes([0x55, packet_type]) + struct.pack("<4h", *words)
    return body + bytes([sum(body) & 0xFF])


def raw_angle(deg: float) -> int:
    """The int16 the WT901 sends for an angle in degrees (raw = deg * 32768 / 180, wrapped)."""
    raw = round(deg * 32768.0 / 180.0)
    return (raw + 32768) % 65536 - 32768


def quaternion_wxyz(roll_deg: float, pitch_deg: float, yaw_deg: float) -> tuple[float, float, float, float]:
    """q = qz(yaw) qy(pitch) qx(roll): the same rotation as R = Rz Ry Rx."""
    cr, sr = math.cos(math.radians(roll_deg) / 2), math.sin(math.radians(roll_deg) / 2)
    cp, sp = math.cos(math.radians(pitch_deg) / 2), math.sin(math.radians(pitch_deg) / 2)
    cy, sy = math.cos(math.radians(yaw_deg) / 2), math.sin(math.radians(yaw_deg) / 2)
    return (cy * cp * cr + sy * sp * sr, cy * cp * sr - sy * sp * cr,
            cy * sp * cr + sy * cp * sr, sy * cp * cr - cy * sp * sr)


def raw_unit(v: float) -> int:
    return max(-32768, min(32767, round(v * 32768.0)))


class SimulatedWt901:
    """A WT901 writing to a pty at ``rate_hz``; see the module docstring."""

    def __init__(self, link: str | Path, rate_hz: float = 100.0, angles_deg: Angles | Sequence[float] = (0, 0, 0),
                 quaternion: bool = False, gyro: bool = False, accel: bool = False, version: int = 0x1234):
        self.link = Path(link)
        self.rate_hz = float(rate_hz)
        self._angles = angles_deg if callable(angles_deg) else (lambda t, a=tuple(angles_deg): a)
        self.rsw = RSW_ANGLE | (RSW_QUATERNION if quaternion else 0) | (RSW_GYRO if gyro else 0) | \
            (RSW_ACCEL if accel else 0)
        self.version = version
        self.calsw = 0
        self.yaw_offset_deg = 0.0     # set by zero-yaw (CALSW = 4): the yaw then reads 0
        self.saves = 0
        self.commands: list[tuple[int, int, bool]] = []  # (reg, value, obeyed)
        self.periods_sent = 0
        self.sent_angles_deg: collections.deque[tuple[float, float, float]] = collections.deque(maxlen=100_000)
        self.bytes_dropped = 0        # written while nobody had the port open and the pty was full
        self.respond = True           # False: the sensor goes silent (to test the tool's checks)
        self.noise = b""              # bytes sent every period before the packets (a bad line, a wrong baud rate)
        self.obey = True              # False: commands are parsed but have no effect
        self._unlocked_until = -math.inf
        self._inject = bytearray()
        self._rx = bytearray()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._master = self._slave = -1
        self._t0 = 0.0
        self.plugged = False

    # ---- the pty ----

    @property
    def slave_name(self) -> str:
        return os.readlink(self.link)

    def _open_pty(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)  # binary bytes pass unchanged (no CR/LF translation, no echo)
        os.set_blocking(master, False)
        name = os.ttyname(slave)
        temp = self.link.with_name(self.link.name + ".new")
        if temp.is_symlink() or temp.exists():
            temp.unlink()
        os.symlink(name, temp)
        os.replace(temp, self.link)
        with self._lock:
            self._master, self._slave = master, slave
            self._rx.clear()
            self.plugged = True

    def _close_pty(self) -> None:
        with self._lock:
            master, slave = self._master, self._slave
            self._master = self._slave = -1
            self.plugged = False
        if self.link.is_symlink():
            self.link.unlink()
        for fd in (master, slave):
            if fd >= 0:
                os.close(fd)

    def start(self) -> "SimulatedWt901":
        self._open_pty()
        self._t0 = time.monotonic()
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=f"wt901sim {self.link.name}", daemon=True)
        self._thread.start()
        return self

    def unplug(self) -> None:
        """Close the pty: a reader gets EOF/EIO, and the path disappears."""
        self._close_pty()

    def replug(self) -> None:
        """A new pty pair behind the same path."""
        if self.plugged:
            raise RuntimeError("replug: the simulated sensor is still plugged in")
        self._open_pty()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
            self._thread = None
        self._close_pty()

    def __enter__(self) -> "SimulatedWt901":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # ---- what it sends ----

    def inject(self, data: bytes) -> None:
        """Send these bytes (garbage, corrupted packets) before the next period's packets."""
        with self._lock:
            self._inject += data

    def angles_at(self, t_s: float) -> tuple[float, float, float]:
        """The angles sent at t_s (seconds since start): the given ones, yaw minus the zero-yaw offset."""
        roll, pitch, yaw = self._angles(t_s)
        yaw = (float(yaw) - self.yaw_offset_deg + 180.0) % 360.0 - 180.0
        return float(roll), float(pitch), yaw

    def period_bytes(self, t_s: float) -> bytes:
        roll, pitch, yaw = self.angles_at(t_s)
        out = bytearray()
        if self.rsw & RSW_ACCEL:
            out += encode(0x51, (0, 0, 2048, 2500))  # 1 g on z, 25 degC
        if self.rsw & RSW_GYRO:
            out += encode(0x52, (0, 0, 0, 2500))
        if self.rsw & RSW_ANGLE:
            out += encode(0x53, (raw_angle(roll), raw_angle(pitch), raw_angle(yaw), self.version))
            self.sent_angles_deg.append((roll, pitch, yaw))
        if self.rsw & RSW_QUATERNION:
            out += encode(0x59, tuple(raw_unit(v) for v in quaternion_wxyz(roll, pitch, yaw)))
        return bytes(out)

    def _write(self, data: bytes) -> None:
        with self._lock:
            master = self._master
            if master < 0:
                return
            try:
                written = os.write(master, data)
            except BlockingIOError:  # nobody reads and the pty buffer is full: the bytes are lost
                written = 0
            except OSError:  # EIO once the slave side is gone
                written = 0
            self.bytes_dropped += len(data) - written

    def _run(self) -> None:
        next_t = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= next_t:
                with self._lock:
                    extra, self._inject = bytes(self._inject), bytearray()
                if self.plugged and self.respond and self.rate_hz > 0:
                    self._write(extra + self.noise + self.period_bytes(now - self._t0))
                    self.periods_sent += 1
                period = 1.0 / self.rate_hz if self.rate_hz > 0 else 0.05
                next_t = max(next_t + period, now - period)  # no burst after a stall
            self._read_commands(max(0.0, min(next_t - time.monotonic(), 0.05)))

    # ---- what it receives ----

    def _read_commands(self, timeout_s: float) -> None:
        master = self._master
        if master < 0:
            self._stop.wait(timeout_s)
            return
        try:
            ready, _, _ = select.select([master], [], [], timeout_s)
            data = os.read(master, 4096) if ready else b""
        except OSError:  # the pty was closed under us (unplug) or nobody has the slave open
            self._stop.wait(timeout_s)
            return
        self._rx += data
        while True:
            start = self._rx.find(b"\xff\xaa")
            if start < 0:
                del self._rx[:-1]
                return
            if len(self._rx) - start < 5:
                del self._rx[:start]
                return
            reg, value = self._rx[start + 2], self._rx[start + 3] | self._rx[start + 4] << 8
            del self._rx[: start + 5]
            self._command(reg, value)

    def _command(self, reg: int, value: int) -> None:
        now = time.monotonic()
        if reg == 0x69:
            obeyed = value == UNLOCK_KEY and self.obey
            if obeyed:
                self._unlocked_until = now + UNLOCK_SECONDS
        else:
            obeyed = self.obey and now < self._unlocked_until
            if obeyed:
                if reg == 0x03 and value in RATE_CODES_HZ:
                    self.rate_hz = RATE_CODES_HZ[value]
                elif reg == 0x02:
                    self.rsw = value
                elif reg == 0x01:
                    self.calsw = value
                    if value == 0x04:  # heading to zero: from now on the yaw is relative to this one
                        self.yaw_offset_deg += self.angles_at(now - self._t0)[2]
                elif reg == 0x00 and value == 0:
                    self.saves += 1
                else:
                    obeyed = False
        self.commands.append((reg, value, obeyed))
