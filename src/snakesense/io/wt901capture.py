"""WT901 capture files: the raw serial bytes of one or more WT901s, with their arrival times.

Written by serial sources (``serial:...`` with ``record_to=``), read by ``replay:FILE.wt901``
and ``snakesense convert``. The bytes are kept exactly as they came off the wire (garbage,
bad checksums and all), so a replay decodes them with the same parser and counts the same
errors as the live run.

Format (version 1), all numbers little-endian::

    magic    19 bytes   b"SNAKESENSE-WT901 1\\n"
    records, each:
      t_s       float64   arrival time of the chunk, seconds, on the recorder's clock
                          (time.monotonic() for live serial sources; only differences matter)
      platform  uint8     the platform 0..n whose sensor sent the bytes
      length    uint16    number of bytes that follow, 0..65535
      bytes     length    the chunk as read from the port

Records are appended in arrival order and flushed one by one, so a recording cut short
(Ctrl-C, a crash, a full disk) is readable up to its last complete record; a partial final
record is reported (``truncated``) and skipped. Records with a non-finite t_s are skipped
and counted (``bad_records``). Nothing else is checked here: the bytes are the parser's.

A plain raw byte file (``.bin``: what a terminal program or ``cat /dev/ttyUSB0 > f.bin``
saves) is also accepted, as the stream of ONE sensor on platform 0. It has no times, so
they come from the packet order: the stream is cut into output periods (a period starts
at a packet whose type is not greater than the previous packet's type: the sensor sends
0x50..0x59 in increasing order once per period) and period k gets t_s = k / rate_hz. Bytes
between packets travel with the period they precede, so the parser still counts them.
"""

from __future__ import annotations

import math
import os
import struct
import threading
from pathlib import Path
from typing import BinaryIO, Iterator

import numpy as np

MAGIC = b"SNAKESENSE-WT901 1\n"
MAGIC_PREFIX = b"SNAKESENSE-WT901 "
SUFFIX = ".wt901"
RAW_SUFFIX = ".bin"
WT901_SUFFIXES = (SUFFIX, RAW_SUFFIX)  # a capture, or one sensor's raw bytes
_RECORD = struct.Struct("<dBH")
MAX_CHUNK = 0xFFFF
PACKET_SIZE = 11
PACKET_HEADER = 0x55


class CaptureError(ValueError):
    """A file is not a WT901 capture (wrong magic or version); the message names the file."""


class Wt901CaptureWriter:
    """Appends records to a new WT901 capture; thread-safe (one writer, many port threads).

    ``path`` is created or truncated. Every record is written with one call and flushed
    to the OS, so other processes (and a reader after a crash) see complete records.
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._file: BinaryIO | None = open(self.path, "wb")
        self._lock = threading.Lock()
        self.records = 0
        self.bytes = 0
        self._file.write(MAGIC)
        self._file.flush()

    def write(self, t_s: float, platform: int, data: bytes | bytearray | memoryview) -> None:
        """Append ``data`` (any length; split into records of at most 65535 bytes)."""
        if not 0 <= platform <= 255:
            raise ValueError(f"platform must be 0..255, got {platform}")
        view = memoryview(data).cast("B")
        with self._lock:
            if self._file is None:
                raise ValueError(f"{self.path}: capture is closed")
            for start in range(0, max(len(view), 1), MAX_CHUNK):
                part = view[start : start + MAX_CHUNK]
                self._file.write(_RECORD.pack(float(t_s), platform, len(part)) + part)
                self.records += 1
                self.bytes += len(part)
            self._file.flush()

    def close(self) -> None:
        """Flush and close; idempotent."""
        with self._lock:
            if self._file is not None:
                self._file.flush()
                os.fsync(self._file.fileno())
                self._file.close()
                self._file = None

    @property
    def closed(self) -> bool:
        return self._file is None

    def __enter__(self) -> "Wt901CaptureWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class Wt901CaptureReader:
    """Iterates the records of a WT901 capture (or a raw ``.bin`` byte file) as (t_s, platform, bytes).

    After (or during) iteration: ``records`` read, ``bytes`` in them, ``truncated`` (1 when
    the file ends inside a record, which is skipped), ``bad_records`` (non-finite times).
    ``kind`` is "capture" or "raw". A raw file needs ``raw_rate_hz``, the sensor's output rate.
    """

    def __init__(self, path: str | Path, raw_rate_hz: float = 100.0, block_bytes: int = 1 << 20):
        self.path = Path(path)
        self.records = 0
        self.bytes = 0
        self.truncated = 0
        self.bad_records = 0
        self._block_bytes = int(block_bytes)
        with open(self.path, "rb") as f:
            head = f.read(len(MAGIC))
        self.size_bytes = self.path.stat().st_size
        if head == MAGIC:
            self.kind = "capture"
        elif head.startswith(MAGIC_PREFIX) or (len(head) < len(MAGIC) and MAGIC.startswith(head) and head):
            version = head[len(MAGIC_PREFIX):].split(b"\n")[0].decode("ascii", "replace")
            raise CaptureError(f"{self.path}: WT901 capture version {version!r} is not supported (this "
                               f"reader knows version 1)" if head.startswith(MAGIC_PREFIX) else
                               f"{self.path}: truncated WT901 capture header")
        elif self.path.suffix.lower() == RAW_SUFFIX:
            if not (math.isfinite(raw_rate_hz) and raw_rate_hz > 0):
                raise ValueError(f"raw_rate_hz must be a positive number, got {raw_rate_hz}")
            self.kind = "raw"
        else:
            raise CaptureError(f"{self.path}: not a WT901 capture (it does not start with {MAGIC!r}); "
                               f"a raw WT901 byte stream must be named *{RAW_SUFFIX}")
        self.raw_rate_hz = float(raw_rate_hz)

    def __iter__(self) -> Iterator[tuple[float, int, bytes]]:
        self.records = self.bytes = self.truncated = self.bad_records = 0
        return self._records() if self.kind == "capture" else self._raw_periods()

    def _records(self) -> Iterator[tuple[float, int, bytes]]:
        with open(self.path, "rb", buffering=self._block_bytes) as reader:
            reader.seek(len(MAGIC))
            while True:
                head = reader.read(_RECORD.size)
                if not head:
                    return
                if len(head) < _RECORD.size:
                    self.truncated = 1
                    return
                t_s, platform, length = _RECORD.unpack(head)
                data = reader.read(length)
                if len(data) < length:
                    self.truncated = 1
                    return
                if not math.isfinite(t_s):
                    self.bad_records += 1
                    continue
                self.records += 1
                self.bytes += length
                yield t_s, platform, data

    def _raw_periods(self) -> Iterator[tuple[float, int, bytes]]:
        period = -1
        for data, new_period in _split_periods(self.path, self._block_bytes):
            period += new_period or period < 0
            self.records += 1
            self.bytes += len(data)
            yield period / self.raw_rate_hz, 0, data

    def __repr__(self) -> str:
        return f"<Wt901CaptureReader {self.kind} {self.path}>"


def packet_starts(buffer: np.ndarray, scan_from: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Start offsets (>= scan_from) and types of the non-overlapping valid packets in ``buffer`` (uint8).

    A candidate is a 0x55 whose 11 bytes end with the low byte of the sum of the first 10;
    candidates are taken greedily from the start, skipping those that overlap a taken one.
    """
    n = len(buffer) - PACKET_SIZE + 1
    if n <= scan_from:
        return np.empty(0, np.int64), np.empty(0, np.uint8)
    sums = np.concatenate(([0], np.cumsum(buffer, dtype=np.int64)))
    starts = scan_from + np.flatnonzero(buffer[scan_from:n] == PACKET_HEADER)
    checksum_ok = ((sums[starts + 10] - sums[starts]) & 0xFF) == buffer[starts + 10]
    taken, end = [], -1
    for s in starts[checksum_ok].tolist():  # only valid candidates: about one per packet
        if s >= end:
            taken.append(s)
            end = s + PACKET_SIZE
    starts = np.asarray(taken, dtype=np.int64)
    return starts, buffer[starts + 1]


def _split_periods(path: Path, block_bytes: int) -> Iterator[tuple[bytes, bool]]:
    """The raw stream cut into output periods (see the module docstring): (bytes, starts a period).

    A period longer than a block (garbage, no packets) comes in several pieces, the later
    ones with ``False``.
    """
    carry = np.empty(0, np.uint8)
    scan_from = 0    # offset in carry from which packet starts are still undecided
    last_type = -1   # type of the previous packet, -1 before the first
    continued = False  # carry's first byte continues a period already partly passed on
    with open(path, "rb") as f:
        while True:
            block = f.read(block_bytes)
            buffer = np.concatenate((carry, np.frombuffer(block, np.uint8))) if block else carry
            starts, types = packet_starts(buffer, scan_from)
            # A period starts at a packet whose type does not increase on the previous one.
            previous = np.concatenate(([last_type], types[:-1])).astype(np.int64)
            boundaries = starts[(types.astype(np.int64) <= previous) & (previous >= 0)]
            cut = 0
            for b in boundaries.tolist():
                if b > cut:
                    yield buffer[cut:b].tobytes(), cut > 0 or not continued
                cut, continued = b, False
            if not block:
                if cut < len(buffer):
                    yield buffer[cut:].tobytes(), cut > 0 or not continued
                return
            if len(types):
                last_type = int(types[-1])
            # Every start below len - 10 was decided; a packet may straddle the block's end.
            scan_from = max(int(starts[-1]) + PACKET_SIZE if len(starts) else scan_from,
                            len(buffer) - PACKET_SIZE + 1, scan_from)
            if scan_from - cut > block_bytes:  # a long stretch without a period start: pass it on
                yield buffer[cut:scan_from].tobytes(), cut > 0 or not continued
                cut, continued = scan_from, True
            carry = buffer[cut:]
            scan_from -= cut


def open_capture(path: str | Path, raw_rate_hz: float = 100.0) -> Wt901CaptureReader:
    """Open a WT901 capture (``.wt901``) or a raw one-sensor byte file (``.bin``) for reading."""
    return Wt901CaptureReader(path, raw_rate_hz)
