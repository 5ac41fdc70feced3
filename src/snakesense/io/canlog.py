"""CAN logs: the python-can log files snakesense reads and writes (.log candump -L, .asc,
.blf, .trc), read robustly (garbage and truncation are counted, not fatal)."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any, Iterator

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
    (a truncated or corrupt file) is counted and ends the replay.
    """
    from can.io.asc import ASCReader
    from can.io.blf import BLFReader
    from can.io.canutils import CanutilsLogReader
    from can.io.trc import TRCReader

    suffix = path.suffix.lower()
    buffered = io.BufferedReader(counting, 1 << 16)
    if suffix == ".blf":
        file: Any = buffered
    else:
        file = io.TextIOWrapper(buffered, encoding="utf-8", errors="replace", newline=None)
    try:
        reader_class = {".log": CanutilsLogReader, ".asc": ASCReader, ".blf": BLFReader, ".trc": TRCReader}[suffix]
        while True:
            try:
                yield from reader_class(file)
                return
            except Exception:  # noqa: BLE001 - python-can's readers raise whatever parsing hits
                counters["decode_errors"] = counters.get("decode_errors", 0) + 1
                if suffix != ".log" or file.closed:
                    return
                # candump lines are independent: go on with the next line on the same file
    finally:
        file.close()
