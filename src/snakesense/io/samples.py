"""The raw-samples encoding: a batch of timestamped IMU samples as compact binary, the payload of the
Zenoh key ``snakesense/ROBOT/samples`` and of MCAP's ``/snakesense/samples`` channel (docs/formats.md,
docs/distributed.md). Exact: every number a source gave comes back bit for bit.

Little-endian. A 20-byte header, then ``count`` records of 44 bytes:

    header  magic b"SSMP" | uint8 version (1) | uint8 flags | uint16 count | uint32 seq | float64 sent_s
    record  float64 t_s | uint8 platform | uint8 kind | uint8 counter | uint8 status | float64 values[4]

flags: bit 0 END (the stream's source has ended; no record follows in later batches). seq: the batch
number from 0, +1 per batch of one publisher (a gap is a lost batch). sent_s: when the batch was
encoded, on the sender's clock (the clock of the records' t_s). kind: bits 0-1 the sample kind
(0 euler, 1 quaternion, 2 gyro, 3 accel), bit 7 set when ``counter`` is the transport's counter
(clear: no counter). values: euler (roll, pitch, yaw) deg, quaternion (w, x, y, z), gyro (x, y, z)
deg/s, accel (x, y, z) g; the fourth value of three-value kinds is 0. A record is a
snakesense.sources.Sample (t_s, platform, kind, values, counter, status).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Any, Iterable

MAGIC = b"SSMP"
VERSION = 1
FLAG_END = 0x01
SAMPLE_KINDS = ("euler", "quaternion", "gyro", "accel")
_KIND_CODE = {k: i for i, k in enumerate(SAMPLE_KINDS)}
_VALUES = {"euler": 3, "quaternion": 4, "gyro": 3, "accel": 3}
_HAS_COUNTER = 0x80
HEADER = struct.Struct("<4sBBHId")
RECORD = struct.Struct("<dBBBB4d")
MAX_BATCH = 0xFFFF  # records per batch (uint16 count)


class SampleCodecError(ValueError):
    """Bytes that are not a batch of this encoding (the message says what is wrong)."""


@dataclass(frozen=True, slots=True)
class SampleBatch:
    """A decoded batch: ``records`` are (t_s, platform, kind, values, counter, status) tuples."""

    seq: int
    sent_s: float
    end: bool
    records: list[tuple]


def encode_samples(samples: Iterable[Any], seq: int, *, sent_s: float = math.nan, end: bool = False) -> bytes:
    """One batch of samples (objects with the fields of sources.Sample) as bytes; at most MAX_BATCH."""
    pack = RECORD.pack
    body = []
    for s in samples:
        kind = s.kind
        v = s.values
        n = _VALUES[kind]
        if len(v) != n:
            raise ValueError(f"a {kind} sample has {n} values, got {len(v)}")
        code = _KIND_CODE[kind] | (0 if s.counter is None else _HAS_COUNTER)
        if n == 3:
            body.append(pack(s.t_s, s.platform, code, s.counter or 0, s.status, v[0], v[1], v[2], 0.0))
        else:
            body.append(pack(s.t_s, s.platform, code, s.counter or 0, s.status, v[0], v[1], v[2], v[3]))
    if len(body) > MAX_BATCH:
        raise ValueError(f"a batch holds at most {MAX_BATCH} samples, got {len(body)}")
    return HEADER.pack(MAGIC, VERSION, FLAG_END if end else 0, len(body), seq & 0xFFFFFFFF, sent_s) + b"".join(body)


def decode_samples(data: bytes | bytearray | memoryview) -> SampleBatch:
    """The batch in ``data``; SampleCodecError names what is wrong (never anything else)."""
    data = bytes(data)
    if len(data) < HEADER.size:
        raise SampleCodecError(f"a samples batch has a {HEADER.size}-byte header, got {len(data)} bytes")
    magic, version, flags, count, seq, sent_s = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise SampleCodecError(f"not a samples batch (magic {magic!r}, expected {MAGIC!r})")
    if version != VERSION:
        raise SampleCodecError(f"samples batch version {version}, this snakesense reads version {VERSION}")
    if len(data) != HEADER.size + count * RECORD.size:
        raise SampleCodecError(f"a batch of {count} samples is {HEADER.size + count * RECORD.size} bytes, "
                               f"got {len(data)}")
    records = []
    for t_s, platform, code, counter, status, a, b, c, d in RECORD.iter_unpack(memoryview(data)[HEADER.size:]):
        kind = SAMPLE_KINDS[code & 0x03]
        if code & 0x7C:
            raise SampleCodecError(f"sample {len(records)}: unknown kind byte 0x{code:02x}")
        values = (a, b, c) if kind != "quaternion" else (a, b, c, d)
        records.append((t_s, platform, kind, values, counter if code & _HAS_COUNTER else None, status))
    return SampleBatch(seq, sent_s, bool(flags & FLAG_END), records)


__all__ = ["FLAG_END", "MAGIC", "MAX_BATCH", "SAMPLE_KINDS", "SampleBatch", "SampleCodecError", "decode_samples",
           "encode_samples"]
