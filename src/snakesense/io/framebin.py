"""The binary frame: the frame document (io/framejson.py) as fixed-layout little-endian bytes, for
the /ws WebSocket with ``?encoding=binary`` (docs/api.md, "Binary frames"). The same numbers, in
float64 (NaN where the JSON has null), at fixed offsets that depend only on the robot's size, so a
client reads them into typed arrays without parsing.

Layout, version 1 (all little-endian; n = modules, b = n + 1 sensors; offsets in bytes)::

    0   4  magic  b"SSBF"
    4   1  u8     version (1)
    5   1  u8     flags: 1 degraded, 2 paused, 4 recording, 8 chain block present, 16 calibration present
    6   2  u16    n
    8   8  u64    seq
    16  8  f64    t_s
    24  8  f64    run_s (NaN: null)
    32  8  f64    latency_ms (NaN: null)
    40     f64    joints_deg [n][2]        theta_x, theta_y of joints 1..n
           f64    poses [b][6]             P1..Pn, then G: x, y, z mm, roll, pitch, yaw deg
           f64    age_ms [b]               sensors P0..Pn (NaN: never heard)
           f64    twist_deg [n]            joints 1..n
           chain only: f64 heading_residual_deg [b], f64 cost, f64 iterations, f64 at_limit
           u8     status [b]               0 ok, 1 stale, 2 missing
           chain only: u8 distrusted [b], u8 converged, u8 unobservable [n] (1: joint j+1 unobservable)
           calibration only: u32 length, then that many bytes of UTF-8 JSON {"state", "done_s", "total_s"}

The float64 block starts at 40, a multiple of 8 (a Float64Array can view it in place). Size without
chain or calibration: 40 + 8 (2n + 6b + b + n) + b bytes (4,147 at n = 50; the JSON is about 2.4x that).

``FrameBinaryEncoder`` writes them into one buffer made once for the robot's size (numpy views and
``struct.pack_into``); the only allocation of the per-frame path is the ``bytes`` handed over.
"""

from __future__ import annotations

import json
import math
import struct
from typing import Any, Sequence

import numpy as np

from ..model import Shape
from .framejson import FrameEncoder

BINARY_MAGIC = b"SSBF"
BINARY_VERSION = 1
HEADER_BYTES = 40
FLAG_DEGRADED, FLAG_PAUSED, FLAG_RECORDING, FLAG_CHAIN, FLAG_CALIBRATION = 1, 2, 4, 8, 16
STATUS_CODES = {"ok": 0, "stale": 1, "missing": 2}
STATUS_NAMES = ("ok", "stale", "missing")
_HEADER = struct.Struct("<4sBBHQddd")
assert _HEADER.size == HEADER_BYTES


class BinaryFrameError(ValueError):
    """Bytes that are not a binary frame of this version and size."""


class BinaryLayout:
    """Offsets of the binary frame of a robot of ``modules`` modules, with or without the chain block."""

    def __init__(self, modules: int, chain: bool):
        n, b = modules, modules + 1
        self.modules, self.chain = n, chain
        self.floats = 2 * n + 6 * b + b + n + ((b + 3) if chain else 0)
        self.bytes_at = HEADER_BYTES + 8 * self.floats
        self.byte_count = b + ((b + 1 + n) if chain else 0)
        self.size = self.bytes_at + self.byte_count  # without a calibration


class FrameBinaryEncoder:
    """The binary frames (module docstring) of one robot size, into buffers made once."""

    def __init__(self, modules: int):
        self.modules = modules
        self._parts = {chain: self._make(chain) for chain in (False, True)}

    def _make(self, chain: bool) -> dict:
        n, b = self.modules, self.modules + 1
        layout = BinaryLayout(n, chain)
        buf = bytearray(layout.size)
        f = np.frombuffer(buf, "<f8", layout.floats, HEADER_BYTES)
        u = np.frombuffer(buf, np.uint8, layout.byte_count, layout.bytes_at)
        parts = {"layout": layout, "buf": buf, "view": memoryview(buf),
                 "joints": f[:2 * n].reshape(n, 2), "poses": f[2 * n:2 * n + 6 * b].reshape(b, 6),
                 "age": f[2 * n + 6 * b:2 * n + 7 * b], "twist": f[2 * n + 7 * b:3 * n + 7 * b],
                 "status": u[:b]}
        parts["xyz"], parts["rpy"] = parts["poses"][:, :3], parts["poses"][:, 3:]
        if chain:
            k = 3 * n + 7 * b
            parts.update(residual=f[k:k + b], chain_numbers=f[k + b:k + b + 3], distrusted=u[b:2 * b],
                         converged=u[2 * b:2 * b + 1], unobservable=u[2 * b + 1:2 * b + 1 + n])
        return parts

    # the binary frame of a pipeline Result (``paused`` clear): the JSON encoder's, with this encode_parts
    encode = FrameEncoder.encode

    def encode_parts(self, t_s: float, seq: int, shape: Shape, age_ms: Any, state: Sequence[str],
                     latency_ms: float, degraded: bool, recording: bool = False, *, run_s: float = math.nan,
                     health: Any = None, calibration: dict | None = None, paused: bool = False) -> bytes:
        """The binary frame from its parts, as FrameEncoder.encode_parts (io/framejson.py)."""
        chain = health is not None
        p = self._parts[chain]
        flags = (FLAG_DEGRADED if degraded else 0) | (FLAG_PAUSED if paused else 0) | \
            (FLAG_RECORDING if recording else 0) | (FLAG_CHAIN if chain else 0) | \
            (FLAG_CALIBRATION if calibration is not None else 0)
        _HEADER.pack_into(p["buf"], 0, BINARY_MAGIC, BINARY_VERSION, flags, self.modules, seq, t_s, run_s,
                          latency_ms)
        p["joints"][:] = shape.joint_deg
        p["xyz"][:] = shape.xyz_mm
        p["rpy"][:] = shape.rpy_deg
        p["age"][:] = age_ms
        p["twist"][:] = shape.twist_deg
        status = p["status"]
        if degraded:
            for i, st in enumerate(state):
                status[i] = STATUS_CODES[st]
        else:
            status[:] = 0
        if chain:
            p["residual"][:] = health.heading_residual_deg
            numbers = p["chain_numbers"]
            numbers[0], numbers[1], numbers[2] = health.cost, health.iterations, health.at_limit_count
            p["distrusted"][:] = health.distrusted
            p["converged"][0] = bool(health.converged)
            p["unobservable"][:] = health.unobservable
        data = bytes(p["buf"])
        if calibration is not None:
            text = json.dumps(calibration, separators=(",", ":"), allow_nan=False).encode()
            data += struct.pack("<I", len(text)) + text
        return data


def paused_binary(data: bytes) -> bytes:
    """The same binary frame with the paused flag set."""
    out = bytearray(data)
    out[5] |= FLAG_PAUSED
    return bytes(out)


def _none(x: float) -> float | None:
    return None if x != x else x


def decode_frame_binary(data: bytes | bytearray | memoryview) -> dict:
    """The frame document (the dict of io.framejson.frame_message, NaN as None) of a binary frame;
    BinaryFrameError for bytes that are not one. The reference reader of the layout (the viewer's is
    web/src/binary.ts)."""
    data = memoryview(data).cast("B")
    if len(data) < HEADER_BYTES:
        raise BinaryFrameError(f"a binary frame has at least {HEADER_BYTES} bytes, got {len(data)}")
    magic, version, flags, n, seq, t_s, run_s, latency_ms = _HEADER.unpack_from(data, 0)
    if magic != BINARY_MAGIC:
        raise BinaryFrameError(f"not a binary frame: magic {bytes(magic)!r}, expected {BINARY_MAGIC!r}")
    if version != BINARY_VERSION:
        raise BinaryFrameError(f"binary frame version {version}; this reader knows {BINARY_VERSION}")
    chain = bool(flags & FLAG_CHAIN)
    layout = BinaryLayout(n, chain)
    if len(data) < layout.size:
        raise BinaryFrameError(f"a binary frame of n = {n} has {layout.size} bytes, got {len(data)}")
    b = n + 1
    f = np.frombuffer(data, "<f8", layout.floats, HEADER_BYTES)
    u = np.frombuffer(data, np.uint8, layout.byte_count, layout.bytes_at)
    nums = [_none(x) for x in f.tolist()]
    joints, poses = nums[:2 * n], nums[2 * n:2 * n + 6 * b]
    age, twist = nums[2 * n + 6 * b:2 * n + 7 * b], nums[2 * n + 7 * b:3 * n + 7 * b]
    if int(u[:b].max(initial=0)) > 2:
        raise BinaryFrameError(f"a sensor status code above 2 in {u[:b].tolist()}")
    doc: dict[str, Any] = {
        "t_s": t_s, "run_s": _none(run_s), "seq": seq,
        "joints_deg": [joints[2 * j:2 * j + 2] for j in range(n)],
        "platforms": [{"xyz_mm": poses[6 * j:6 * j + 3], "rpy_deg": poses[6 * j + 3:6 * j + 6]} for j in range(n)],
        "g": {"xyz_mm": poses[6 * n:6 * n + 3], "rpy_deg": poses[6 * n + 3:6 * n + 6]},
        "sensors": [{"platform": i, "age_ms": age[i], "status": STATUS_NAMES[int(u[i])],
                     "twist_deg": None if i == 0 else twist[i - 1]} for i in range(b)],
    }
    if chain:
        k = 3 * n + 7 * b
        residual, (cost, iterations, at_limit) = nums[k:k + b], nums[k + b:k + b + 3]
        for i, sensor in enumerate(doc["sensors"]):
            sensor.update(heading_residual_deg=residual[i], distrusted=bool(u[b + i]))
        doc["chain"] = {"iterations": int(iterations), "converged": bool(u[2 * b]), "cost": cost,
                        "at_limit": int(at_limit),
                        "unobservable": (np.flatnonzero(u[2 * b + 1:2 * b + 1 + n]) + 1).tolist()}
    doc.update(latency_ms=_none(latency_ms), degraded=bool(flags & FLAG_DEGRADED), paused=bool(flags & FLAG_PAUSED),
               recording=bool(flags & FLAG_RECORDING))
    if flags & FLAG_CALIBRATION:
        if len(data) < layout.size + 4:
            raise BinaryFrameError("the calibration flag is set but its length is missing")
        (length,) = struct.unpack_from("<I", data, layout.size)
        if len(data) < layout.size + 4 + length:
            raise BinaryFrameError(f"the calibration has {length} bytes, the frame ends before")
        doc["calibration"] = json.loads(bytes(data[layout.size + 4:layout.size + 4 + length]))
    return doc


class _BinaryParts:
    """A binary frame's parts as the encoders take them (views of its bytes, no copies): json_from_binary."""

    def __init__(self, data: memoryview, n: int, flags: int, layout: BinaryLayout):
        b = n + 1
        f = np.frombuffer(data, "<f8", layout.floats, HEADER_BYTES)
        u = np.frombuffer(data, np.uint8, layout.byte_count, layout.bytes_at)
        self.joint_deg = f[:2 * n].reshape(n, 2)
        poses = f[2 * n:2 * n + 6 * b].reshape(b, 6)
        self.xyz_mm, self.rpy_deg = poses[:, :3], poses[:, 3:]
        self.age_ms, self.twist_deg = f[2 * n + 6 * b:2 * n + 7 * b], f[2 * n + 7 * b:3 * n + 7 * b]
        status = u[:b]
        if int(status.max(initial=0)) > 2:
            raise BinaryFrameError(f"a sensor status code above 2 in {status.tolist()}")
        self.state = _ALL_OK[b] if not status.any() else tuple(STATUS_NAMES[c] for c in status.tolist())
        self.health = None
        if flags & FLAG_CHAIN:
            k = 3 * n + 7 * b
            h = self.health = _Health()
            h.heading_residual_deg = f[k:k + b]
            h.cost, h.iterations, h.at_limit_count = f[k + b], int(f[k + b + 1]), int(f[k + b + 2])
            h.distrusted, h.converged, h.unobservable = u[b:2 * b].view(bool), bool(u[2 * b]), u[2 * b + 1:].view(bool)


class _Health:
    """The chain estimator's figures of one frame, as the encoders read them."""


class _AllOk(dict):
    def __missing__(self, b: int) -> tuple:
        self[b] = ("ok",) * b
        return self[b]


_ALL_OK = _AllOk()


def json_from_binary(encoder: Any, data: bytes) -> bytes:
    """The frame document's JSON bytes (io.framejson.FrameEncoder ``encoder``'s, byte for byte what it
    writes of the same Result) of a binary frame: the server keeps the binary frame only while no JSON
    client is connected, and makes /api/frame's document from it on request."""
    data = memoryview(data).cast("B")
    magic, version, flags, n, seq, t_s, run_s, latency_ms = _HEADER.unpack_from(data, 0)
    if magic != BINARY_MAGIC or version != BINARY_VERSION or n != encoder.modules:
        raise BinaryFrameError(f"not a binary frame of version {BINARY_VERSION} for n = {encoder.modules}")
    layout = BinaryLayout(n, bool(flags & FLAG_CHAIN))
    p = _BinaryParts(data, n, flags, layout)
    calibration = None
    if flags & FLAG_CALIBRATION:
        (length,) = struct.unpack_from("<I", data, layout.size)
        calibration = json.loads(bytes(data[layout.size + 4:layout.size + 4 + length]))
    out = encoder.encode_parts(t_s, seq, p, p.age_ms, p.state, latency_ms, bool(flags & FLAG_DEGRADED),
                               bool(flags & FLAG_RECORDING), run_s=run_s, health=p.health, calibration=calibration)
    return out.replace(b'"paused":false', b'"paused":true', 1) if flags & FLAG_PAUSED else out


class _Parts:
    """A frame document's numbers as the encoder's parts (binary_from_json)."""

    def __init__(self, doc: dict, n: int):
        nan = math.nan

        def arr(values: Any, shape: tuple) -> np.ndarray:
            return np.array([nan if v is None else v for v in values], dtype=float).reshape(shape)

        poses = [p for p in doc["platforms"]] + [doc["g"]]
        self.joint_deg = arr([x for j in doc["joints_deg"] for x in j], (n, 2))
        self.xyz_mm = arr([x for p in poses for x in p["xyz_mm"]], (n + 1, 3))
        self.rpy_deg = arr([x for p in poses for x in p["rpy_deg"]], (n + 1, 3))
        self.twist_deg = arr([s["twist_deg"] for s in doc["sensors"][1:]], (n,))
        self.age_ms = arr([s["age_ms"] for s in doc["sensors"]], (n + 1,))
        self.state = [s["status"] for s in doc["sensors"]]
        chain = doc.get("chain")
        self.health = None
        if chain is not None:
            self.health = type("Health", (), {})()
            self.health.heading_residual_deg = arr([s.get("heading_residual_deg") for s in doc["sensors"]], (n + 1,))
            self.health.distrusted = np.array([bool(s.get("distrusted")) for s in doc["sensors"]])
            unobservable = np.zeros(n, bool)
            unobservable[[j - 1 for j in chain["unobservable"]]] = True
            self.health.unobservable = unobservable
            self.health.cost = nan if chain["cost"] is None else chain["cost"]
            self.health.iterations, self.health.at_limit_count = chain["iterations"], chain["at_limit"]
            self.health.converged = chain["converged"]


def binary_from_json(encoder: FrameBinaryEncoder, data: bytes) -> bytes:
    """The binary frame of a frame document's JSON bytes (a frame from another process: ``snakesense
    view``, or the last frame for a client that asked for binary before any was encoded)."""
    doc = json.loads(data)
    p = _Parts(doc, encoder.modules)

    def num(x: Any) -> float:
        return math.nan if x is None else x

    return encoder.encode_parts(doc["t_s"], doc["seq"], p, p.age_ms, p.state, num(doc.get("latency_ms")),
                                doc["degraded"], doc.get("recording", False), run_s=num(doc.get("run_s")),
                                health=p.health, calibration=doc.get("calibration"), paused=doc.get("paused", False))


__all__ = ["BINARY_MAGIC", "BINARY_VERSION", "BinaryFrameError", "BinaryLayout", "FrameBinaryEncoder",
           "binary_from_json", "decode_frame_binary", "json_from_binary", "paused_binary"]
