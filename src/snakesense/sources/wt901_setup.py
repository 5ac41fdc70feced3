"""A WT901's own set-up over its serial port, checking each reply (``snakesense wt901 PORT COMMAND``).

The procedures follow the WitMotion WT901 datasheet (v20-0702), section 5.2 "Config
Commands": every command is the 5-byte frame ``FF AA reg lo hi`` (5.2.1 register
addresses), and WitMotion's standard protocol requires the unlock command ``FF AA 69 88 B5``
(KEY register 0x69 = 0xB588) less than 10 s before a write, or the sensor ignores it.
Register table and sources: docs/wt901.md.

    set-rate HZ       unlock, RATE (0x03) = code of HZ (5.2.9 Return Rate), save (5.2.2)
    calibrate-accel   sensor level and still: unlock, CALSW (0x01) = 1, hold ~5 s,
                      unlock, CALSW = 0, save (5.2.3 Calibrate)
    calibrate-mag     unlock, CALSW = 7 (magnetic calibration), prompt the operator to turn
                      the sensor slowly about all axes and press Enter, unlock, CALSW = 0, save
    zero-yaw          unlock, CALSW = 4 (set the heading angle to zero), CALSW = 0, save
    save              unlock, SAVE (0x00) = 0: keep the configuration over power cycles

"Checking each reply": the WT901 does not acknowledge commands; it keeps streaming. So
before anything is sent the tool reads the stream (``--wait`` seconds, 1 s by default) and
stops if no valid packet arrives (wrong port, baud rate or wiring); after each procedure it
reads the stream again and checks that valid packets still come; set-rate also measures the
packet rate (within 20 % of the one asked for; at rates below 3 Hz the check reads for 3
periods) and zero-yaw checks that the yaw now reads within 2 deg of 0. Any failure is
reported with what was seen, exit status 2.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, TextIO

from .. import _core

# Registers and values (datasheet 5.2.1; WitMotion SDK REG.h names).
REG_SAVE = 0x00
REG_CALSW = 0x01
REG_RSW = 0x02
REG_RATE = 0x03
REG_BAUD = 0x04
REG_KEY = 0x69
KEY_UNLOCK = 0xB588
SAVE_PARAMETERS = 0x0000
CALSW_NORMAL = 0x00
CALSW_ACCEL = 0x01
CALSW_ZERO_YAW = 0x04
CALSW_MAG = 0x07
# RATE codes (5.2.9 Return Rate). Not offered: 0x0A 125 Hz (WT931 only, per WitMotion's SDK),
# 0x0C single output on request, 0x0D no output.
RATE_CODES = {0.2: 0x01, 0.5: 0x02, 1.0: 0x03, 2.0: 0x04, 5.0: 0x05, 10.0: 0x06, 20.0: 0x07, 50.0: 0x08,
              100.0: 0x09, 200.0: 0x0B}
# RSW (output content, 5.2.8) bits: one per packet type 0x50 + k.
RSW_BITS = {0x50: 0x001, 0x51: 0x002, 0x52: 0x004, 0x53: 0x008, 0x54: 0x010, 0x59: 0x200}

DEFAULT_BAUD = 115200
COMMAND_GAP_S = 0.1     # between two command frames: the sensor needs a moment to act on each
RATE_TOLERANCE = 0.2    # set-rate: measured rate within 20 % of the asked one
ZERO_YAW_TOLERANCE_DEG = 2.0
ACCEL_HOLD_S = 5.0
MAG_PROMPT = "turn the sensor slowly about all axes, press Enter when done"


# ---- command frames (snakesense._core.wt901_command: FF AA reg lo hi) ----

def unlock_command() -> bytes:
    return _core.wt901_command(REG_KEY, KEY_UNLOCK)


def save_command() -> bytes:
    return _core.wt901_command(REG_SAVE, SAVE_PARAMETERS)


def rate_code(rate_hz: float) -> int:
    """The RATE register value of an output rate; ValueError listing the rates the sensor has."""
    for hz, code in RATE_CODES.items():
        if math.isclose(rate_hz, hz, rel_tol=1e-9):
            return code
    raise ValueError(f"the WT901 has no output rate {rate_hz:g} Hz; it has "
                     f"{', '.join(f'{hz:g}' for hz in RATE_CODES)} Hz")


def rate_command(rate_hz: float) -> bytes:
    return _core.wt901_command(REG_RATE, rate_code(rate_hz))


def content_command(packet_types: list[int]) -> bytes:
    """RSW: which packets the sensor sends, e.g. [0x53, 0x59] for angles and quaternions."""
    mask = 0
    for t in packet_types:
        if t not in RSW_BITS:
            raise ValueError(f"packet type 0x{t:02X} is not one of {', '.join(f'0x{k:02X}' for k in RSW_BITS)}")
        mask |= RSW_BITS[t]
    return _core.wt901_command(REG_RSW, mask)


def calibration_command(mode: int) -> bytes:
    return _core.wt901_command(REG_CALSW, mode)


# ---- reading the stream ----

@dataclass
class StreamCheck:
    """What the sensor sent during one look at its stream."""

    seconds: float = 0.0
    bytes: int = 0
    arrivals_s: dict[int, list[float]] = field(default_factory=dict)  # packet type -> arrival times
    checksum_errors: int = 0
    bytes_skipped: int = 0
    last_angles_deg: tuple[float, ...] | None = None

    @property
    def packets(self) -> dict[int, int]:
        return {t: len(v) for t, v in self.arrivals_s.items()}

    @property
    def valid_packets(self) -> int:
        return sum(len(v) for v in self.arrivals_s.values())

    def rate_hz(self) -> float:
        """Output periods per second, from the arrival times of the most frequent packet type."""
        t = max(self.arrivals_s.values(), key=len, default=[])
        if len(t) >= 3 and t[-1] > t[0]:
            return (len(t) - 1) / (t[-1] - t[0])
        return len(t) / self.seconds if self.seconds > 0 else math.nan

    def describe(self) -> str:
        kinds = ", ".join(f"{n} x 0x{t:02X}" for t, n in sorted(self.packets.items())) or "no valid packets"
        return (f"{self.bytes} bytes in {self.seconds:.1f} s: {kinds}; {self.checksum_errors} checksum errors, "
                f"{self.bytes_skipped} bytes skipped")


def read_stream(port: Any, seconds: float) -> StreamCheck:
    """Read the port for ``seconds`` (what queued before is dropped) and parse what comes."""
    parser = _core.Wt901Parser()
    check = StreamCheck()
    port.reset_input_buffer()
    start = time.monotonic()
    deadline = start + seconds
    while time.monotonic() < deadline:
        data = port.read(max(1, port.in_waiting))
        if not data:
            continue
        now = time.monotonic()
        check.bytes += len(data)
        types, words = parser.feed(data)
        for t, w in zip(types.tolist(), words.tolist()):
            check.arrivals_s.setdefault(t, []).append(now)
            if t == 0x53:
                check.last_angles_deg = tuple(v * 180.0 / 32768.0 for v in w[:3])
    check.seconds = time.monotonic() - start
    check.checksum_errors = parser.checksum_errors
    check.bytes_skipped = parser.bytes_skipped
    return check


class CheckFailed(Exception):
    """The sensor's stream did not show what a command should have done."""


# ---- the procedures ----

class Wt901Session:
    """A WT901 on an open serial port; ``say`` prints progress."""

    def __init__(self, port: Any, wait_s: float, say: Callable[[str], None]):
        self.port = port
        self.wait_s = wait_s
        self.say = say

    def send(self, *frames: bytes) -> None:
        for frame in frames:
            self.port.write(frame)
            self.port.flush()
            time.sleep(COMMAND_GAP_S)

    def check_alive(self, what: str, seconds: float | None = None) -> StreamCheck:
        check = read_stream(self.port, self.wait_s if seconds is None else seconds)
        if check.valid_packets == 0:
            raise CheckFailed(f"{what}: no valid WT901 packets ({check.describe()}); check the port, the baud "
                              f"rate (--baud) and the sensor's power")
        return check

    def set_rate(self, rate_hz: float) -> None:
        code = rate_code(rate_hz)
        before = self.check_alive("before set-rate")
        self.say(f"sensor sends at {before.rate_hz():.3g} Hz; setting {rate_hz:g} Hz (RATE = 0x{code:02X}) and saving")
        self.send(unlock_command(), _core.wt901_command(REG_RATE, code), unlock_command(), save_command())
        seconds = max(self.wait_s, 3.0 / rate_hz + 0.5)
        after = self.check_alive("after set-rate", seconds)
        measured = after.rate_hz()
        if not (abs(measured - rate_hz) <= RATE_TOLERANCE * rate_hz):
            raise CheckFailed(f"after set-rate: the sensor sends at {measured:.3g} Hz, not {rate_hz:g} Hz "
                              f"({after.describe()}); was it locked, or is the baud rate too low for this "
                              f"rate and output content? (The rate was saved: if this firmware applies a new "
                              f"rate only after a power cycle, datasheet 5.2.9, power it off and on and look "
                              f"again.)")
        self.say(f"ok: the sensor now sends at {measured:.3g} Hz")

    def calibrate_accel(self, hold_s: float) -> None:
        self.check_alive("before calibrate-accel")
        self.say(f"calibrating the accelerometer for {hold_s:g} s: keep the sensor level and still")
        self.send(unlock_command(), calibration_command(CALSW_ACCEL))
        time.sleep(hold_s)
        self.send(unlock_command(), calibration_command(CALSW_NORMAL), unlock_command(), save_command())
        self.check_alive("after calibrate-accel")
        self.say("ok: accelerometer calibrated and saved")

    def calibrate_mag(self, stdin: TextIO, prompt_to: TextIO) -> None:
        self.check_alive("before calibrate-mag")
        self.send(unlock_command(), calibration_command(CALSW_MAG))
        prompt_to.write(f"magnetometer calibration started: {MAG_PROMPT} ")
        prompt_to.flush()
        try:
            answer = stdin.readline()
        except KeyboardInterrupt:
            self.send(unlock_command(), calibration_command(CALSW_NORMAL))
            raise
        if not stdin.isatty():
            prompt_to.write("\n")
        if not answer:  # end of input: nobody pressed Enter
            self.send(unlock_command(), calibration_command(CALSW_NORMAL))
            raise CheckFailed("calibrate-mag: no Enter on standard input (end of input); calibration stopped "
                              "and not saved")
        self.send(unlock_command(), calibration_command(CALSW_NORMAL), unlock_command(), save_command())
        self.check_alive("after calibrate-mag")
        self.say("ok: magnetometer calibrated and saved")

    def zero_yaw(self) -> None:
        self.check_alive("before zero-yaw")
        self.send(unlock_command(), calibration_command(CALSW_ZERO_YAW))
        time.sleep(0.3)
        self.send(unlock_command(), calibration_command(CALSW_NORMAL), unlock_command(), save_command())
        after = self.check_alive("after zero-yaw")
        if after.last_angles_deg is None:
            raise CheckFailed(f"after zero-yaw: the sensor sends no angle packets (0x53) to check the yaw "
                              f"({after.describe()})")
        yaw = after.last_angles_deg[2]
        if abs(yaw) > ZERO_YAW_TOLERANCE_DEG:
            raise CheckFailed(f"after zero-yaw: yaw reads {yaw:.2f} deg, not ~0 (keep the sensor still; "
                              f"was it locked?)")
        self.say(f"ok: yaw reads {yaw:.2f} deg; saved")

    def save(self) -> None:
        self.check_alive("before save")
        self.send(unlock_command(), save_command())
        self.check_alive("after save")
        self.say("ok: configuration saved")


def open_port(port: str, baud: int) -> Any:
    import serial

    try:
        return serial.serial_for_url(port, baudrate=baud, timeout=0.05, write_timeout=2.0,
                                     **({} if "://" in port else {"exclusive": True}))
    except (OSError, ValueError) as e:
        raise OSError(f"{port}: cannot open: {e}") from None
