"""Write the raw WT901 byte captures of testdata/wt901/ and what they decode to.

    .venv/bin/python testdata/wt901/generate.py

numpy and the standard library only: packets are built here from the protocol
(docs/wt901.md; WT901 datasheet v20-0702 section 5.1), never by snakesense's C code,
which the captures are there to test. Fixed seeds: a rerun rewrites identical files.
See README.md for the files and how the expected counters follow from the bytes.
"""

from __future__ import annotations

import csv
import struct
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
KNOWN_TYPES = {0x50, 0x51, 0x52, 0x53, 0x54, 0x59}
ANGLE, QUATERNION = 0x53, 0x59


def packet(kind: int, words) -> bytes:
    """55 TYPE w0 w1 w2 w3 (int16 little-endian) SUM, SUM = low byte of the sum of the first 10 bytes."""
    body = struct.pack("<BB4h", 0x55, kind, *(int(w) for w in words))
    return body + bytes([sum(body) & 0xFF])


def int16(raw) -> np.ndarray:
    """Round to the nearest integer and wrap into int16 (+180 deg is sent as -32768, i.e. -180)."""
    r = np.rint(np.asarray(raw, dtype=float)).astype(np.int64)
    return ((r + 32768) % 65536 - 32768).astype(np.int16)


def angle_raw(deg) -> np.ndarray:
    return int16(np.asarray(deg) * 32768.0 / 180.0)


def quaternion_raw(wxyz) -> np.ndarray:
    return np.clip(np.rint(np.asarray(wxyz) * 32768.0), -32768, 32767).astype(np.int16)


def quaternion_from_euler_deg(rpy: np.ndarray) -> np.ndarray:
    """w, x, y, z of Rz(yaw) Ry(pitch) Rx(roll), w >= 0."""
    h = np.radians(rpy) / 2.0
    cr, sr, cp, sp, cy, sy = np.cos(h[:, 0]), np.sin(h[:, 0]), np.cos(h[:, 1]), np.sin(h[:, 1]), np.cos(h[:, 2]), np.sin(h[:, 2])
    q = np.stack([cy * cp * cr + sy * sp * sr,
                  cy * cp * sr - sy * sp * cr,
                  cy * sp * cr + sy * cp * sr,
                  sy * cp * cr - cy * sp * sr], axis=-1)
    return q * np.where(q[:, :1] < 0, -1.0, 1.0)


def scaled(kind: int, words) -> list[float]:
    """The values a packet stands for (README.md, column v0..v3)."""
    w = [float(x) for x in words]
    if kind == 0x51:
        return [x * 16.0 / 32768.0 for x in w[:3]] + [w[3] / 100.0]
    if kind == 0x52:
        return [x * 2000.0 / 32768.0 for x in w[:3]] + [w[3] / 100.0]
    if kind == 0x53:
        return [x * 180.0 / 32768.0 for x in w[:3]] + [w[3]]
    if kind == 0x54:
        return w[:3] + [w[3] / 100.0]
    if kind == 0x59:
        return [x / 32768.0 for x in w]
    return w


class Capture:
    """A byte stream and the good packets in it (time, offset, type, words)."""

    def __init__(self) -> None:
        self.data = bytearray()
        self.good: list[tuple[float, int, int, tuple[int, ...]]] = []
        self.good_ranges: list[tuple[int, int]] = []

    def send(self, t_s: float, kind: int, words) -> None:
        words = tuple(int(x) for x in words)
        self.good.append((t_s, len(self.data), kind, words))
        self.good_ranges.append((len(self.data), len(self.data) + 11))
        self.data += packet(kind, words)

    def junk(self, raw: bytes) -> None:
        """Bytes that are not a good packet: garbage, a corrupted or a truncated packet."""
        self.data += raw

    def expected_counters(self) -> dict[str, int]:
        """What a parser that follows docs/wt901.md must count on this stream.

        Outside the good packets every 0x55 byte is tried as a packet start and rejected
        (one checksum error each), every byte outside them is skipped, and nothing is held
        at the end. That holds when no 11-byte window starting at such a 0x55 has a valid
        checksum (it would be a packet: the stream would be ambiguous) and the stream ends
        with a good packet; both are checked here.
        """
        inside = np.zeros(len(self.data), dtype=bool)
        for a, b in self.good_ranges:
            inside[a:b] = True
        data = bytes(self.data)
        if not self.good_ranges or self.good_ranges[-1][1] != len(data):
            raise SystemExit("generate.py: a capture must end with a good packet")
        starts = [i for i in range(len(data)) if data[i] == 0x55 and not inside[i]]
        for i in starts:
            window = data[i:i + 11]
            if len(window) == 11 and sum(window[:10]) & 0xFF == window[10]:
                raise SystemExit(f"generate.py: ambiguous stream: a valid packet window starts at byte {i}")
        return {"bytes": len(data), "packets": len(self.good), "bytes_skipped": int((~inside).sum()),
                "checksum_errors": len(starts),
                "unknown_types": sum(1 for g in self.good if g[2] not in KNOWN_TYPES)}


def garbage(rng: np.random.Generator, count: int, with_headers: bool) -> bytes:
    """Random bytes; with_headers: about one in five is 0x55, some as fake 55 53 headers."""
    b = rng.integers(0, 256, count, dtype=np.uint8)
    if with_headers:
        b[rng.random(count) < 0.2] = 0x55
        fake = np.flatnonzero(rng.random(count - 1) < 0.05)
        b[fake], b[fake + 1] = 0x55, 0x53
    else:
        b[b == 0x55] = 0x56
    return b.tobytes()


def one_sensor_100hz(rng: np.random.Generator) -> Capture:
    """10 s of one WT901 at 100 Hz sending angle + quaternion (RSW = 0x0208), the yaw wrapping
    through +-180, with line noise at 2.0 s, noise full of 0x55 at 5.5 s, a packet cut short
    at 8.25 s (7 of its 11 bytes) and one quaternion packet with a corrupted checksum at 7.0 s."""
    rate_hz, seconds = 100, 10
    t = np.arange(rate_hz * seconds) / rate_hz
    rpy = np.stack([20.0 * np.sin(2 * np.pi * 0.3 * t),
                    15.0 * np.sin(2 * np.pi * 0.2 * t + 1.0),
                    (170.0 + 40.0 * t + 180.0) % 360.0 - 180.0], axis=-1)
    angles = angle_raw(rpy)
    quats = quaternion_raw(quaternion_from_euler_deg(rpy))
    version = 0x2B3
    cap = Capture()
    for i, ti in enumerate(t):
        ts = round(float(ti), 6)
        if i == 200:
            cap.junk(garbage(rng, 37, with_headers=False))
        if i == 550:
            while True:  # noise full of 0x55, drawn again until it is unambiguous
                noise = garbage(rng, 64, with_headers=True)
                trial = bytes(noise) + packet(ANGLE, (*angles[i], version))
                if not any(trial[k] == 0x55 and sum(trial[k:k + 10]) & 0xFF == trial[k + 10]
                           for k in range(len(noise))):
                    break
            cap.junk(noise)
        if i == 825:
            cap.junk(packet(ANGLE, (*angles[i - 1], version))[:7])
        cap.send(ts, ANGLE, (*angles[i], version))
        if i == 700:
            bad = bytearray(packet(QUATERNION, quats[i]))
            bad[10] = (bad[10] + 0x21) & 0xFF
            cap.junk(bytes(bad))
        else:
            cap.send(ts, QUATERNION, quats[i])
    return cap


def all_types_10hz(rng: np.random.Generator) -> Capture:
    """2 s at 10 Hz of every packet type a WT901 sends (time, acceleration, angular rate,
    angle, magnetic field, quaternion), plus once a second a port-status (0x55) and a
    pressure (0x56) packet, which are well formed but not decoded (unknown types)."""
    cap = Capture()
    for i in range(20):
        ts = i / 10.0
        ms = (i % 10) * 100
        time_bytes = bytes([24, 6, 30, 12, 0, i // 10, ms & 0xFF, ms >> 8])
        cap.send(ts, 0x50, struct.unpack("<4h", time_bytes))
        temp = int(rng.integers(2450, 2550))
        accel = int16(np.array([0.01, -0.02, 1.0]) * 2048 + rng.normal(0, 5, 3))
        gyro = int16(rng.normal(0, 20, 3))
        rpy = np.array([[1.5 + 0.1 * i, -2.0, 90.0 - 3.0 * i]])
        mag = int16(np.array([300, -100, 400]) + rng.normal(0, 3, 3))
        cap.send(ts, 0x51, (*accel, temp))
        cap.send(ts, 0x52, (*gyro, temp))
        cap.send(ts, 0x53, (*angle_raw(rpy)[0], 0x2B3))
        cap.send(ts, 0x54, (*mag, temp))
        cap.send(ts, 0x59, quaternion_raw(quaternion_from_euler_deg(rpy))[0])
        if i % 10 == 9:
            cap.send(ts, 0x55, (0x5555, 1, 0, 1023))
            cap.send(ts, 0x56, struct.unpack("<4h", struct.pack("<2i", 100000, 1234)))  # 100000 Pa, 1234 cm
    return cap


def write(name: str, cap: Capture, description: str) -> dict:
    counters = cap.expected_counters()
    data = bytes(cap.data)
    for t_s, offset, kind, words in cap.good:  # the table describes the bytes
        if data[offset:offset + 11] != packet(kind, words):
            raise SystemExit(f"generate.py: {name}: packet at byte {offset} is not what the table says")
    (HERE / f"{name}.bin").write_bytes(data)
    with open(HERE / f"{name}.csv", "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(["t_s", "offset", "type", "w0", "w1", "w2", "w3", "v0", "v1", "v2", "v3"])
        for t_s, offset, kind, words in cap.good:
            w.writerow([repr(t_s), offset, kind, *words, *(repr(v) for v in scaled(kind, words))])
    return {"name": name, **counters, "description": description}


def main() -> None:
    rows = [
        write("one_sensor_100hz", one_sensor_100hz(np.random.default_rng(20240601)),
              "10 s of angle + quaternion at 100 Hz; noise at 2.0 s and 5.5 s; a cut packet at 8.25 s; "
              "a corrupted quaternion checksum at 7.0 s"),
        write("all_types_10hz", all_types_10hz(np.random.default_rng(7)),
              "2 s at 10 Hz of time, acceleration, angular rate, angle, magnetic field and quaternion packets; "
              "port status (0x55) and pressure (0x56) packets once a second"),
    ]
    with open(HERE / "captures.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["name", "bytes", "packets", "bytes_skipped", "checksum_errors",
                                          "unknown_types", "description"], lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
    for r in rows:
        print(f"{r['name']}: {r['bytes']} bytes, {r['packets']} packets, {r['bytes_skipped']} skipped, "
              f"{r['checksum_errors']} checksum errors, {r['unknown_types']} unknown types")


if __name__ == "__main__":
    main()
