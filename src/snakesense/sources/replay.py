"""``replay:FILE`` sources: a recording played back in real time or as fast as possible
(``fast=True``): a python-can log (.log candump -L, .asc, .blf, .trc), a WT901 byte capture
(.wt901, or one sensor's raw bytes .bin), an angles CSV (.csv) or the samples of an MCAP file (.mcap,
snakesense.io.mcap).
"""

from __future__ import annotations

import collections
import math
import time
from pathlib import Path
from typing import Any, Iterator

from .. import _core
from ..io.canlog import CAN_LOG_SUFFIXES, CountingReader, can_log_messages
from ..io.csv import read_angles
from ..io.mcap import MCAP_SUFFIX, McapTruncated, mcap_sample_batches
from ..io.wt901capture import MAGIC, WT901_SUFFIXES, _RECORD, open_capture
from ..model import Robot
from .base import PACKET_KINDS, Sample, Source, SourceError
from .can import CanDecoder

REPLAY_SUFFIXES = CAN_LOG_SUFFIXES + WT901_SUFFIXES + (".csv", MCAP_SUFFIX)
# A recording's clock that jumps further than this from one sample to the next is broken (a corrupt
# record, random bytes): the replay goes on from the previous sample's time (counted: time_jumps).
MAX_JUMP_FORWARD_S = 3600.0
MAX_JUMP_BACKWARD_S = 1.0


class ReplaySource(Source):
    """Samples from a recording: a python-can log (.log, .asc, .blf, .trc), a WT901 capture
    (.wt901, or one sensor's raw bytes .bin: snakesense.wt901capture) or an angles CSV.

    Sample.t_s is the recording's own timestamp. In real time (the default) samples are
    given when the recording's clock, started at the first sample, reaches them (``read``
    sleeps at most its timeout); ``fast=True`` gives them as fast as they are read, and
    ``now_s()`` is then the time of the last sample given. ``bytes_read`` / ``bytes_total``
    tell the progress through the file.

    counters: CAN logs: those of CanDecoder plus decode_errors (unreadable lines, or a
    truncated or corrupt file); WT901 captures: the parsers' packets, bytes_skipped,
    checksum_errors, unknown_types, other_packets (types not used), platform_beyond_robot,
    and the capture's truncated and bad_records; angles CSV and MCAP: truncated (the file is cut
    short: the replay ends with its last whole row, or chunk). Any: time_jumps, samples whose time
    is not finite, more than MAX_JUMP_FORWARD_S (an hour) after the previous sample's or more than
    MAX_JUMP_BACKWARD_S (1 s) before it: from there on the recording's times are shifted to go on
    from the previous sample's (else a replay would wait for, or a fast one tick through, the jump).
    """

    BATCH = 4096

    def __init__(self, path: str | Path, robot: Robot, *, fast: bool = False, uri: str | None = None):
        path = Path(path)
        super().__init__(uri or f"replay:{path}")
        self.path = path
        self.robot = robot
        self.realtime = not fast
        suffix = path.suffix.lower()
        if suffix not in REPLAY_SUFFIXES:
            raise SourceError(f"{path}: cannot replay a {suffix or 'suffix-less'} file (replay takes "
                              f"{', '.join(REPLAY_SUFFIXES)})")
        if not path.exists():
            raise FileNotFoundError(2, "capture file not found", str(path))
        if path.is_dir():
            raise IsADirectoryError(21, "Is a directory", str(path))
        self.bytes_total = path.stat().st_size
        self._pending: collections.deque[Sample] = collections.deque()
        self._clock: tuple[float, float] | None = None  # (recording t_s, monotonic) at the start
        self._last_t_s = math.nan
        # the recording's clock: (the file's time of the last sample on it, the shift added to the
        # file's times since a jump, the file's time a sample jumped to), see _continuous
        self._file_clock: tuple[float | None, float, float | None] = (None, 0.0, None)
        self._counting: CountingReader | None = None
        self._capture: Any = None
        self._parsers: dict[int, Any] = {}
        self._reader: Any = None
        if suffix == ".csv":
            self._reader = read_angles(path, robot, allow_cut=True)
            self._counters.update(truncated=0)
            self._batches: Iterator[list[Sample]] = self._csv_batches()
        elif suffix == MCAP_SUFFIX:
            self._counters.update(platform_beyond_robot=0, truncated=0)
            self._batches = self._mcap_batches()
        elif suffix in WT901_SUFFIXES:
            self._capture = open_capture(path)
            self._counters.update(other_packets=0, platform_beyond_robot=0)
            self._batches = self._wt901_batches()
        else:
            self._counting = CountingReader(open(path, "rb"))
            self.decoder = CanDecoder(robot, self._counters)
            self._counters.setdefault("decode_errors", 0)
            self._batches = self._can_batches(can_log_messages(path, self._counting, self._counters))

    @property
    def counters(self) -> dict[str, int]:
        if self._capture is None:
            return self._counters
        totals = dict.fromkeys(("packets", "bytes_skipped", "checksum_errors", "unknown_types"), 0)
        for parser in self._parsers.values():
            for key in totals:
                totals[key] += getattr(parser, key)
        totals.update(self._counters, truncated=self._capture.truncated, bad_records=self._capture.bad_records)
        return totals

    @property
    def bytes_read(self) -> int:
        if self._counting is not None:
            return self._counting.position
        if self._capture is not None and self._capture.kind == "capture":
            return len(MAGIC) + self._capture.records * _RECORD.size + self._capture.bytes
        if self._capture is not None:
            return self._capture.bytes
        return self.bytes_total if self.ended else 0

    def _can_batches(self, messages: Iterator[Any]) -> Iterator[list[Sample]]:
        decode = self.decoder.decode_message
        out: list[Sample] = []
        for msg in messages:
            decode(msg, float(msg.timestamp), out)
            if len(out) >= 64:
                yield out
                out = []
        if out:
            yield out

    def _csv_batches(self) -> Iterator[list[Sample]]:
        kind = self._reader.kind
        with self._reader:
            for chunk in self._reader:
                for t_s, angles in zip(chunk.t_s.tolist(), chunk.angles.tolist()):
                    yield [Sample(t_s, i, kind, tuple(a), None, 0) for i, a in enumerate(angles)]
            self._counters["truncated"] = self._reader.truncated

    def _mcap_batches(self) -> Iterator[list[Sample]]:
        sensors = self.robot.sensor_count
        batches = mcap_sample_batches(self.path)
        while True:
            try:
                batch = next(batches)
            except StopIteration:
                return
            except McapTruncated:  # a file cut short: what came before the cut is replayed
                self._counters["truncated"] = 1
                return
            out = [Sample(*r) for r in batch.records if r[1] < sensors]
            if len(out) != len(batch.records):
                self._count("platform_beyond_robot", len(batch.records) - len(out))
            if out:
                yield out

    def _wt901_batches(self) -> Iterator[list[Sample]]:
        sensors = self.robot.sensor_count
        for t_s, platform, data in self._capture:
            if platform >= sensors:
                self._count("platform_beyond_robot")
                continue
            parser = self._parsers.get(platform)
            if parser is None:
                parser = self._parsers[platform] = _core.Wt901Parser()
            types, words = parser.feed(data)
            batch = []
            for packet_type, w in zip(types.tolist(), words.tolist()):
                kind = PACKET_KINDS.get(packet_type)
                if kind is None:
                    self._count("other_packets")
                    continue
                name, count, scale = kind
                batch.append(Sample(t_s, platform, name, tuple(v * scale for v in w[:count]), None, 0))
            if batch:
                yield batch

    def _fill(self) -> bool:
        """Make sure a sample is pending unless the file is exhausted; False when nothing is left."""
        while not self._pending:
            batch = next(self._batches, None)
            if batch is None:
                return False
            self._pending.extend(self._continuous(batch))
        return True

    def _continuous(self, batch: list[Sample]) -> list[Sample]:
        """The batch with the jumps of the recording's clock taken out (see time_jumps). A sample
        whose time jumps is put at the time of the last sample before it (and so are those with the same
        time: one record's); if the next time goes on from it, the clock did jump and the replay goes on
        from there; if it goes on from before the jump, that was one bad time."""
        ref, shift, jumped_to = self._file_clock
        out: list[Sample] | None = None
        for k, s in enumerate(batch):
            raw = s.t_s
            if ref is None:  # the first sample
                if math.isfinite(raw):
                    ref = raw
                else:
                    self._count("time_jumps")
                t = raw + shift if ref is not None else 0.0
            elif ref - MAX_JUMP_BACKWARD_S <= raw <= ref + MAX_JUMP_FORWARD_S:
                ref, t, jumped_to = raw, raw + shift, None
            elif raw == jumped_to:  # another sample of the record that jumped
                t = ref + shift
            elif jumped_to is not None and jumped_to - MAX_JUMP_BACKWARD_S <= raw <= jumped_to + MAX_JUMP_FORWARD_S:
                shift = ref + shift - jumped_to  # the clock jumped: it goes on from the time before the jump
                ref, t, jumped_to = raw, raw + shift, None
            else:
                self._count("time_jumps")
                t = ref + shift
                jumped_to = raw if math.isfinite(raw) else None
            if t != raw and out is None:
                out = batch[:k]
            if out is not None:
                out.append(s if t == raw else Sample(t, s.platform, s.kind, s.values, s.counter, s.status))
        self._file_clock = (ref, shift, jumped_to)
        return batch if out is None else out

    def now_s(self) -> float:
        if not self.realtime:
            return self._last_t_s
        if self._clock is None:
            if not self._fill():
                return self._last_t_s
            self._clock = (self._pending[0].t_s, time.monotonic())
        t0, wall0 = self._clock
        return t0 + (time.monotonic() - wall0)

    def read(self, timeout_s: float) -> list[Sample]:
        out: list[Sample] = []
        if self._closed or self.ended:
            return out
        deadline = time.monotonic() + max(0.0, timeout_s)
        pending = self._pending
        while self._fill():
            if not self.realtime:
                while len(out) < self.BATCH and self._fill():
                    out.append(pending.popleft())
                break
            now = self.now_s()
            while len(out) < self.BATCH and self._fill() and pending[0].t_s <= now:
                out.append(pending.popleft())
            if out or not pending:
                break
            wait = min(deadline - time.monotonic(), pending[0].t_s - now)  # the next sample is ahead
            if wait <= 0:
                break
            time.sleep(wait)
        if not self._fill():
            self.ended = True
        if out:
            self._last_t_s = out[-1].t_s
        return out

    def _close(self) -> None:
        self._batches.close()  # type: ignore[attr-defined] - a generator: closes the file it reads
        if self._counting is not None:
            self._counting.close()
        if self._reader is not None:
            self._reader.close()


def open_replay_source(uri: str, robot: Robot, *, fast: bool = False, **opts: Any) -> ReplaySource:
    """The registry's opener of ``replay:FILE`` URIs."""
    path = uri.partition(":")[2]
    if not path:
        raise SourceError(f"{uri!r}: missing FILE in replay:FILE")
    return ReplaySource(path, robot, fast=fast, uri=uri, **opts)
