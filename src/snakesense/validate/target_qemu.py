"""The HIL target: stream sensor frames to the HIL firmware in QEMU and read the shapes back.

The firmware (embedded/hil/firmware.c, built by `make embedded`) runs on an emulated STM32F405
(qemu-system-arm -M netduinoplus2) and computes each frame with the core in the precision it was
built with; its USART1 is QEMU's stdio, this process's pipes. The wire format is in
embedded/hil/protocol.h and docs/embedded.md. ``snakesense validate hil --target qemu``
(snakesense.validate.hil) compares what it computes with the virtual model. numpy and the
standard library only; the robot may be a ``snakesense.Robot`` or a plain mapping.

    from snakesense.validate.target_qemu import run_on_qemu
    result = run_on_qemu(robot, euler_deg)          # euler_deg (T, n+1, 3), degrees
    result.xyz_mm, result.rpy_deg, result.p0_from_body, result.joint_deg, result.twist_deg, result.status

The images are looked for in the checkout's build/embedded/arm (the package installed editable
from a clone, `make install`), unless ``image`` names one. Errors are QemuHilError subclasses
with a message that says what to do: QemuNotFound, ImageNotFound, QemuExited, QemuTimeout,
ProtocolError, ConfigRejected.
"""

from __future__ import annotations

import os
import queue
import shutil
import signal
import struct
import subprocess
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

REPO = Path(__file__).resolve().parents[3]      # the checkout: src/snakesense/validate/ is three below it
IMAGE_DIR = REPO / "build" / "embedded" / "arm"  # where `make embedded` puts the images
MACHINE = "netduinoplus2"
QEMU = "qemu-system-arm"
TARGET = "qemu-netduinoplus2 (STM32F405, Cortex-M4F)"
PROTOCOL_VERSION = 2
SYNC = b"SS"

STATUS = {0: "ok", 1: "invalid argument", 2: "input is NaN or infinite", 3: "quaternion is not of unit norm",
          4: "value out of range"}                                   # ss_status (core/include/snakesense/ss_types.h)
STAGES = {1: "ss_robot_initialise", 2: "ss_robot_set_module", 3: "ss_robot_set_mounting", 4: "message length"}
ERRORS = {1: "CRC mismatch", 2: "unknown message type", 3: "wrong payload length", 4: "frame before a robot config",
          5: "message too long"}                                     # HIL_ERROR_* (embedded/hil/protocol.h)


class QemuHilError(RuntimeError):
    """Anything that kept the HIL run from completing."""


class QemuNotFound(QemuHilError):
    pass


class ImageNotFound(QemuHilError):
    pass


class QemuExited(QemuHilError):
    pass


class QemuTimeout(QemuHilError):
    pass


class ProtocolError(QemuHilError):
    pass


class ConfigRejected(QemuHilError):
    pass


@dataclass
class QemuShapes:
    """The MCU's output for T frames (NaN where a frame's status is not 0). Bodies: P1..Pn, then G."""

    joint_deg: np.ndarray   # (T, n, 2)   theta_x, theta_y
    twist_deg: np.ndarray   # (T, n)
    xyz_mm: np.ndarray      # (T, n+1, 3) positions in P0
    rpy_deg: np.ndarray     # (T, n+1, 3) ZYX roll, pitch, yaw in P0
    p0_from_body: np.ndarray  # (T, n+1, 3, 3) the same orientations as rotation matrices (as the MCU computed them)
    status: np.ndarray      # (T,) ss_status of each frame (0 = ok, 2 = an input was NaN or infinite, ...)
    cycles: np.ndarray      # (T,) CPU cycles of ss_shape_from_euler (SysTick mod 2^24; meaningful with -icount)
    precision: str          # "float" or "double": what the MCU computed in
    target: str = TARGET
    build: str = ""         # the firmware's own description (precision, -O level, compiler)
    wall_s: float = 0.0     # host time of the whole run
    extra: dict = field(default_factory=dict)


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE, as the firmware computes it."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def encode(kind: bytes, payload: bytes) -> bytes:
    body = kind + struct.pack("<H", len(payload)) + payload
    return SYNC + body + struct.pack("<H", crc16(body))


def _robot_fields(robot: Any) -> dict:
    """modules, joint order, per-module d1/d2, tool and mountings from a snakesense.Robot or a mapping.

    Mapping keys: modules, joint_order ("yx"/"xy"), d1_mm and d2_mm (a number or one per module),
    tool_xyz_mm, tool_rpy_deg, and optionally mounting_rpy_deg (n+1 triples, platform_from_sensor).
    """
    get = robot.get if isinstance(robot, Mapping) else (lambda k, d=None: getattr(robot, k, d))
    n = get("modules")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= int(n) <= 255:
        raise ValueError(f"robot: modules must be an integer 1..255, got {n!r}")
    n = int(n)
    order = get("joint_order", "yx")
    if order not in ("yx", "xy"):
        raise ValueError(f'robot: joint_order must be "yx" or "xy", got {order!r}')

    def lengths(key: str) -> list[float]:
        v = get(key)
        values = [float(v)] * n if np.isscalar(v) else [float(x) for x in v]
        if len(values) != n:
            raise ValueError(f"robot: {key} has {len(values)} values for {n} modules")
        return values

    tool = get("tool")
    xyz = get("tool_xyz_mm", getattr(tool, "xyz_mm", (0.0, 0.0, 0.0)))
    rpy = get("tool_rpy_deg", getattr(tool, "rpy_deg", (0.0, 0.0, 0.0)))
    mounting = get("mounting_rpy_deg")
    if mounting is None and get("sensors"):
        mounting = [(0.0, 0.0, 0.0)] * (n + 1)
        for s in get("sensors"):
            mounting[s.platform] = tuple(s.rpy_deg)
    if mounting is not None:
        mounting = np.asarray(mounting, dtype=float)
        if mounting.shape != (n + 1, 3):
            raise ValueError(f"robot: mounting_rpy_deg must be ({n + 1}, 3), got {mounting.shape}")
        if not mounting.any():
            mounting = None
    return {"n": n, "order": order, "d1": lengths("d1_mm"), "d2": lengths("d2_mm"),
            "tool": [float(x) for x in xyz] + [float(x) for x in rpy], "mounting": mounting}


class _Link:
    """QEMU running the firmware, its serial line on our pipes, messages read by a thread."""

    def __init__(self, image: Path, qemu: str, icount: bool):
        exe = check_available(image, qemu)
        self.tmp = tempfile.TemporaryDirectory(prefix="qemu-hil-")
        self.console = Path(self.tmp.name) / "semihosting.txt"
        cmd = [exe, "-M", MACHINE, "-display", "none", "-monitor", "none", "-nodefaults",
               "-chardev", f"file,id=semihosting,path={self.console}",
               "-semihosting-config", "enable=on,target=native,chardev=semihosting",
               "-serial", "stdio", "-kernel", str(image)]
        if icount:
            cmd += ["-icount", "shift=0"]
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     bufsize=0)
        self.messages: queue.Queue = queue.Queue()
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self) -> None:
        buf = b""
        out = self.proc.stdout
        try:
            while True:
                chunk = out.read1(65536) if hasattr(out, "read1") else os.read(out.fileno(), 65536)
                if not chunk:
                    break
                buf += chunk
                while True:
                    at = buf.find(SYNC)
                    if at < 0:
                        buf = buf[-1:]
                        break
                    if len(buf) < at + 5:
                        buf = buf[at:]
                        break
                    length = struct.unpack_from("<H", buf, at + 3)[0]
                    end = at + 5 + length + 2
                    if len(buf) < end:
                        buf = buf[at:]
                        break
                    body = buf[at + 2:end - 2]
                    crc = struct.unpack_from("<H", buf, end - 2)[0]
                    if crc != crc16(body):
                        self.messages.put(("bad", f"CRC mismatch in a reply of type {body[:1]!r}"))
                        buf = buf[at + 1:]
                        continue
                    self.messages.put((body[:1].decode("latin-1"), body[3:]))
                    buf = buf[end:]
        finally:
            self.messages.put(("eof", b""))

    def send(self, data: bytes) -> None:
        try:
            self.proc.stdin.write(data)
        except (BrokenPipeError, OSError):
            self._exited("while sending")

    def receive(self, timeout_s: float) -> tuple[str, bytes]:
        try:
            kind, payload = self.messages.get(timeout=timeout_s)
        except queue.Empty:
            raise QemuTimeout(f"no reply from the firmware within {timeout_s:g} s "
                              f"(QEMU {'still running' if self.proc.poll() is None else 'exited'})") from None
        if kind == "eof":
            self._exited("before replying")
        if kind == "bad":
            raise ProtocolError(payload)
        return kind, payload

    def _exited(self, when: str) -> None:
        try:
            code = self.proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            code = None
        err = self.proc.stderr.read().decode(errors="replace").strip() if code is not None else ""
        console = self.console.read_text(errors="replace").strip() if self.console.exists() else ""
        detail = "; ".join(x for x in (err, console) if x)
        how = f"exit code {code}"
        if code is not None and code < 0:
            try:
                how = f"killed by {signal.Signals(-code).name}"
            except ValueError:
                how = f"killed by signal {-code}"
        raise QemuExited(f"QEMU exited {when} ({how}){': ' + detail if detail else ''}")

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        try:
            self.proc.wait(timeout=5)
        finally:
            for f in (self.proc.stdin, self.proc.stdout, self.proc.stderr):
                try:
                    f.close()
                except OSError:
                    pass
            self.tmp.cleanup()


def default_image(precision: str = "float", opt: str = "O2") -> Path:
    """The HIL firmware `make embedded` builds for ``precision`` ("float", "double") at ``-O{opt}``."""
    return IMAGE_DIR / f"hil_firmware_{precision}_{opt}.elf"


def check_available(image: str | Path, qemu: str = QEMU) -> str:
    """The path of the QEMU executable, after checking that it and the firmware ``image`` exist."""
    exe = shutil.which(qemu)
    if exe is None:
        raise QemuNotFound(f"{qemu} not found: install QEMU (Debian: apt-get install qemu-system-arm)")
    if not Path(image).is_file():
        raise ImageNotFound(f"{image} not found: build the HIL firmware with `make embedded` (in the snakesense "
                            f"checkout)")
    return exe


def run_on_qemu(robot: Any, euler_deg_frames: Any, *, precision: str = "float", image: str | Path | None = None,
                qemu: str = QEMU, timeout_s: float = 30.0, window: int = 16, icount: bool = False,
                progress: Callable[[str, int, int | None], None] | None = None) -> QemuShapes:
    """Compute the shape of every frame on the emulated MCU.

    robot: a snakesense.Robot or a mapping (see _robot_fields). euler_deg_frames: (T, n+1, 3) WT901
    roll, pitch, yaw of P0..Pn in degrees, or one frame (n+1, 3). precision: which firmware
    ("float", the default, or "double"), unless ``image`` names an ELF. Frames go out ``window``
    at a time ahead of the replies; ``timeout_s`` bounds the wait for the start and for each reply. ``icount``:
    run QEMU with -icount shift=0, so that ``cycles`` counts instructions x 0.168 (slower).
    progress(stage, done, total): stage "target", frames answered so far (every 16 frames and at the end).
    """
    fields = _robot_fields(robot)
    n = fields["n"]
    frames = np.asarray(euler_deg_frames, dtype=float)
    if frames.ndim == 2:
        frames = frames[None]
    if frames.ndim != 3 or frames.shape[1:] != (n + 1, 3):
        raise ValueError(f"euler_deg_frames must be (T, {n + 1}, 3) for {n} modules, got {frames.shape}")
    if precision not in ("float", "double"):
        raise ValueError(f'precision must be "float" or "double", got {precision!r}')
    path = Path(image) if image is not None else default_image(precision)
    started = time.monotonic()
    link = _Link(path, qemu, icount)
    try:
        kind, hello = link.receive(timeout_s)
        if kind != "h" or len(hello) < 8:
            raise ProtocolError(f"expected the firmware's hello, got a message of type {kind!r}")
        version, real_bytes, max_modules = hello[0], hello[1], hello[2]
        if version != PROTOCOL_VERSION or real_bytes not in (4, 8):
            raise ProtocolError(f"firmware speaks protocol {version} with {real_bytes}-byte reals; "
                                f"this client speaks {PROTOCOL_VERSION} (rebuild with `make embedded`)")
        build = hello[8:].decode("ascii", errors="replace")
        if n > max_modules:
            raise ConfigRejected(f"robot has {n} modules, the firmware at most {max_modules} (SS_MAX_MODULES)")
        real = "<f" if real_bytes == 4 else "<d"
        dtype = np.dtype(real)

        cfg = struct.pack("<BBBB", n, 0 if fields["order"] == "yx" else 1, 1 if fields["mounting"] is not None else 0, 0)
        values = fields["d1"] + fields["d2"] + fields["tool"]
        if fields["mounting"] is not None:
            values += list(fields["mounting"].ravel())
        link.send(encode(b"C", cfg + np.asarray(values, dtype=dtype).tobytes()))
        kind, reply = link.receive(timeout_s)
        if kind != "c":
            raise ProtocolError(f"expected the config result, got {kind!r} {reply[:4].hex()}")
        if reply[0] != 0:
            where = STAGES.get(reply[1], f"stage {reply[1]}")
            index = f" {reply[2]}" if reply[1] in (2, 3) else ""
            raise ConfigRejected(f"the firmware refused the robot: {where}{index}: {STATUS.get(reply[0], reply[0])}")

        t = len(frames)
        out = QemuShapes(joint_deg=np.full((t, n, 2), np.nan), twist_deg=np.full((t, n), np.nan),
                         xyz_mm=np.full((t, n + 1, 3), np.nan), rpy_deg=np.full((t, n + 1, 3), np.nan),
                         p0_from_body=np.full((t, n + 1, 3, 3), np.nan),
                         status=np.zeros(t, dtype=np.int64), cycles=np.zeros(t, dtype=np.int64),
                         precision="float" if real_bytes == 4 else "double", build=build)
        counts = (2 * n, n, 3 * (n + 1), 3 * (n + 1), 9 * (n + 1))
        payload = frames.astype(dtype).reshape(t, -1)
        sent = 0
        if progress is not None:
            progress("target", 0, t)
        for done in range(t):
            if progress is not None and done and done % window == 0:
                progress("target", done, t)
            try:
                while sent < t and sent < done + window:
                    link.send(encode(b"F", struct.pack("<I", sent) + payload[sent].tobytes()))
                    sent += 1
                kind, reply = link.receive(timeout_s)
            except (QemuExited, QemuTimeout) as e:  # say how far it got
                raise type(e)(f"after {done} of {t} frames: {e}") from None
            if kind == "e":
                raise ProtocolError(f"frame {done}: the firmware answered error "
                                    f"{ERRORS.get(reply[0], reply[0])} for a message of type {chr(reply[1])!r}")
            if kind != "s" or len(reply) < 12:
                raise ProtocolError(f"frame {done}: expected a shape, got {kind!r}")
            seq, status, cycles = struct.unpack_from("<IB3xI", reply)
            if seq != done:
                raise ProtocolError(f"frame {done}: the reply is for frame {seq}")
            out.status[done], out.cycles[done] = status, cycles
            if status == 0:
                v = np.frombuffer(reply, dtype=dtype, offset=12)
                if len(v) != sum(counts):
                    raise ProtocolError(f"frame {done}: {len(v)} values in the reply, expected {sum(counts)}")
                a, b, c, d = np.cumsum(counts[:4])
                out.joint_deg[done] = v[:a].reshape(n, 2)
                out.twist_deg[done] = v[a:b]
                out.xyz_mm[done] = v[b:c].reshape(n + 1, 3)
                out.rpy_deg[done] = v[c:d].reshape(n + 1, 3)
                out.p0_from_body[done] = v[d:].reshape(n + 1, 3, 3)
        out.wall_s = time.monotonic() - started
        if progress is not None:
            progress("target", t, t)
        return out
    finally:
        link.close()
