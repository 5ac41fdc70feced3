"""CAN logs: the python-can log files snakesense reads and writes (.log candump -L, .asc,
.blf, .trc), read robustly (garbage and truncation are counted, not fatal), and written from
frames (``write_can_log``) through python-can's writers."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any, BinaryIO, Iterable, Iterator

CAN_LOG_SUFFIXES = (".log", ".asc", ".blf", ".trc")


class CountingReader(io.RawIOBase):
    """A binary file that counts the bytes read from it (progress of a replay)."""

    def __init__(self, raw: Any):
        self._raw = raw
        self.position = 0

    def readable(self) -> bool:
        return True

    def readinto(self, buffer: Any) -> int:
        n = self._raw.readinto(buffer)
        self.position += n or 0
        return n

    def close(self) -> None:
        self._raw.close()
        super().close()


def can_log_messages(path: Path, counting: CountingReader, counters: dict[str, int]) -> Iterator[Any]:
    """python-can Messages of a .log/.asc/.blf/.trc file, surviving garbage and truncation.

    A candump .log line that python-can cannot parse is counted (decode_errors) and skipped;
    in the other formats python-can skips what it cannot parse, and an error from its reader
    (a truncated or corrupt file) is counted and ends the replay. A file cut short is counted
    too (once): a text log whose last line has no line end (that line is not read: it would be a
    frame cut in two), a .blf shorter than its header says or ending inside an object.
    """
    from can.io.asc import ASCReader
    from can.io.blf import FILE_HEADER_SIZE, BLFReader
    from can.io.canutils import CanutilsLogReader
    from can.io.trc import TRCReader

    suffix = path.suffix.lower()
    buffered = io.BufferedReader(counting, 1 << 16)
    if suffix == ".blf":
        file: Any = buffered
    else:
        file = _WholeLines(buffered, encoding="utf-8", errors="replace", newline=None)
    try:
        reader_class = {".log": CanutilsLogReader, ".asc": ASCReader, ".blf": BLFReader, ".trc": TRCReader}[suffix]
        while True:
            try:
                reader = reader_class(file)
                yield from reader
            except Exception:  # noqa: BLE001 - python-can's readers raise whatever parsing hits
                counters["decode_errors"] = counters.get("decode_errors", 0) + 1
                if suffix != ".log" or file.closed:
                    return
                continue  # candump lines are independent: go on with the next line on the same file
            if suffix == ".blf":
                declared = reader.file_size  # the writer sets it when it stops (else the header's size)
                shorter = FILE_HEADER_SIZE < declared and path.stat().st_size < declared
                cut = shorter or bool(getattr(reader, "_tail", b""))  # _tail: the bytes of an object cut off
            else:
                cut = file.cut
            if cut:
                counters["decode_errors"] = counters.get("decode_errors", 0) + 1
            return
    finally:
        file.close()


class _WholeLines(io.TextIOWrapper):
    """A text file whose lines end at a line end: iteration stops before a last line without one
    (a file cut short) and sets ``cut``."""

    cut = False

    def __next__(self) -> str:
        line = super().__next__()
        if not line.endswith("\n"):
            self.cut = True
            raise StopIteration
        return line


class _KeepOpen(io.RawIOBase):
    """Writes through to ``out``; closing it leaves ``out`` open (python-can's writers close their
    file on stop, and ``out`` belongs to the caller, e.g. an atomic output still to be renamed)."""

    def __init__(self, out: BinaryIO, name: str):
        self._out = out
        self.name = name  # the .trc header names its file

    def writable(self) -> bool:
        return True

    def write(self, data: Any) -> int:
        self._out.write(data)
        return len(data)

    def seekable(self) -> bool:
        return self._out.seekable()

    def seek(self, offset: int, whence: int = io.SEEK_SET) -> int:
        return self._out.seek(offset, whence)

    def tell(self) -> int:
        return self._out.tell()


def write_can_log(out: BinaryIO, suffix: str, frames: Iterable[tuple[float, int, bytes]], *, start_s: float = 0.0,
                  name: str = "", channel: str = "can0") -> int:
    """Write ``frames`` (t_s, 11-bit id, data), in time order, to the open binary file ``out`` as a
    python-can log of the format of ``suffix`` (.log, .asc, .blf, .trc); returns the frame count.

    A reader gets the times back as given: .log and .trc hold them whole, and the formats that
    count time from the start of the measurement have it at ``start_s`` rather than at the first
    frame (.blf: the writer's start timestamp; .asc: its trigger block, begun at ``start_s``).
    ``name``: the file's name (the .trc header shows it). ``out`` is left open.
    """
    import can

    suffix = suffix.lower()
    if suffix not in CAN_LOG_SUFFIXES:
        raise ValueError(f"{suffix!r} is not a CAN log ({', '.join(CAN_LOG_SUFFIXES)})")
    raw = _KeepOpen(out, name)
    if suffix == ".blf":
        writer: Any = can.BLFWriter(raw)
        writer.start_timestamp = start_s  # else the first frame's time, cut to the millisecond
    else:
        text = io.TextIOWrapper(io.BufferedWriter(raw, 1 << 16), encoding="ascii", newline="\n")
        writer = {".log": can.CanutilsLogWriter, ".asc": can.ASCWriter, ".trc": can.TRCWriter}[suffix](text)
        if suffix == ".asc":
            writer.log_event("Start of measurement", start_s)  # the trigger block's time base
    count = 0
    try:
        for t_s, can_id, data in frames:
            writer.on_message_received(can.Message(timestamp=t_s, arbitration_id=can_id, data=data,
                                                   is_extended_id=False, channel=channel))
            count += 1
    finally:
        writer.stop()
    return count
