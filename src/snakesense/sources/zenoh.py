"""Zenoh: the key space of snakesense robots, Zenoh sessions from the command line's options, and
the ``zenoh:ROBOT`` source (a remote robot's raw samples). Deployment and measured costs:
docs/distributed.md.

Key space (ROBOT is the robot file's ``name``):

    snakesense/ROBOT             liveliness token: the robot is publishing (gone when its process is)
    snakesense/ROBOT/shape       every frame: the /api/frame JSON (docs/api.md), encoding
                                 application/json;snakesense.Frame/1; the newest is kept for late joiners;
                                 attachment: float64 LE, the result's ready time (publisher's monotonic clock)
    snakesense/ROBOT/samples     the raw samples as read, one batch per pipeline cycle, in the binary
                                 encoding of snakesense.io.samples (docs/formats.md)
    snakesense/ROBOT/status      health once a second and at the end: JSON (docs/distributed.md)
    snakesense/ROBOT/robot       queryable: the /api/robot JSON of the robot

The three streams are Zenoh "advanced" publishers (zenoh.ext) with a cache, so a subscriber that
starts late gets the newest frame and status at once and the last SAMPLES_CACHE sample batches, and
one that misses a batch has it sent again (sample-miss detection with heartbeats). The cache needs
Zenoh's timestamping, which ``zenoh_config`` turns on.

Sessions: ``ZenohOptions`` (a JSON5 configuration file, connect and listen endpoints) -> Zenoh's
own defaults where not given (peer mode, multicast scouting). Processes in one program share one
session per options (``shared_session``), so a run that reads a robot and publishes another listens
once.
"""

from __future__ import annotations

import collections
import json
import math
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..io.samples import SampleCodecError, decode_samples
from ..model import Robot
from .base import Sample, Source, SourceError

KEY_PREFIX = "snakesense"
SAMPLES_CACHE = 200       # sample batches a late subscriber gets (2 s at 100 Hz)
HEARTBEAT_S = 0.5         # sample-miss heartbeat period of the publishers
_BAD_NAME_CHARS = set("/*$?#")


def check_robot_name(name: str) -> str:
    """``name`` if it can be one chunk of a Zenoh key (no / * $ ? #, not empty), else ValueError."""
    if not isinstance(name, str) or not name or name.strip() != name or _BAD_NAME_CHARS & set(name):
        raise ValueError(f"robot name {name!r} cannot be a Zenoh key chunk: it must be non-empty, without "
                         "leading or trailing spaces and without / * $ ? # (set name = \"...\" in the robot file)")
    return name


def robot_key(name: str, leaf: str | None = None) -> str:
    """snakesense/ROBOT or snakesense/ROBOT/LEAF."""
    check_robot_name(name)
    return f"{KEY_PREFIX}/{name}" if leaf is None else f"{KEY_PREFIX}/{name}/{leaf}"


def robot_name_of_key(key: str) -> str | None:
    """ROBOT of snakesense/ROBOT[/...], else None."""
    parts = str(key).split("/")
    return parts[1] if len(parts) >= 2 and parts[0] == KEY_PREFIX and parts[1] else None


# ---- sessions ----

@dataclass(frozen=True)
class ZenohOptions:
    """Where a session connects and listens. config_file: Zenoh's own JSON5 configuration; connect,
    listen: endpoints such as tcp/127.0.0.1:7447 (they replace the file's). Nothing given: Zenoh's
    defaults (peer mode, multicast scouting)."""

    config_file: str | None = None
    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()

    def key(self) -> tuple:
        return (None if self.config_file is None else str(Path(self.config_file).resolve()), self.connect, self.listen)


def zenoh_config(options: ZenohOptions) -> Any:
    """A zenoh.Config from the options, with timestamping on (the publishers' caches need it)."""
    import zenoh

    if options.config_file is not None:
        path = Path(options.config_file)
        if not path.is_file():
            raise FileNotFoundError(2, "Zenoh configuration file not found", str(path))
        try:
            config = zenoh.Config.from_file(str(path))
        except zenoh.ZError as e:
            raise ValueError(f"{path}: not a Zenoh configuration: {e}") from None
    else:
        config = zenoh.Config()
    try:
        if options.connect:
            config.insert_json5("connect/endpoints", json.dumps(list(options.connect)))
        if options.listen:
            config.insert_json5("listen/endpoints", json.dumps(list(options.listen)))
        config.insert_json5("timestamping/enabled", "true")
    except zenoh.ZError as e:
        raise ValueError(f"Zenoh endpoints {list(options.connect) + list(options.listen)}: {e}") from None
    return config


_sessions: dict[tuple, list] = {}   # options key -> [session, users]
_sessions_lock = threading.Lock()


def shared_session(options: ZenohOptions) -> Any:
    """A Zenoh session for ``options``, shared by every user in this process until each has called
    ``release_session``. Errors (an endpoint that cannot be bound, a bad configuration): ValueError."""
    import zenoh

    key = options.key()
    with _sessions_lock:
        entry = _sessions.get(key)
        if entry is None or entry[0].is_closed():
            config = zenoh_config(options)
            try:
                session = zenoh.open(config)
            except zenoh.ZError as e:
                raise ValueError(f"cannot open a Zenoh session: {e}") from None
            entry = _sessions[key] = [session, 0]
        entry[1] += 1
        return entry[0]


def release_session(session: Any) -> None:
    """One user of a shared session is done; the last closes it."""
    with _sessions_lock:
        for key, entry in list(_sessions.items()):
            if entry[0] is session:
                entry[1] -= 1
                if entry[1] <= 0:
                    del _sessions[key]
                    session.close()
                return
    session.close()


# ---- the zenoh:ROBOT source ----

class ZenohSource(Source):
    """A remote robot's raw samples from ``snakesense/ROBOT/samples`` (module docstring).

    Live (the default): Sample.t_s is the arrival here on this machine's monotonic clock, each sample
    keeping its age at the sender: t_s = arrival - (batch sent_s - sample t_s); the latency measured
    downstream therefore includes the network. ``fast=True``: the samples keep the sender's times and
    the frames are built on them (as for a fast replay): a consumer then computes exactly the frames
    the robot's own computer would, whatever the network's timing; the source ends when the
    publisher's source ends or its liveliness token goes.

    The source ends when the publisher says its source has ended (a replay is over). counters:
    batches, samples, batches_lost (sequence gaps), decode_errors, publisher_lost (its liveliness
    token went), publisher_seen.
    """

    BATCH = 4096

    def __init__(self, name: str, robot: Robot, *, fast: bool = False, options: ZenohOptions | None = None,
                 uri: str | None = None):
        from zenoh import ext

        super().__init__(uri or f"zenoh:{name}")
        self.name = check_robot_name(name)
        self.robot = robot
        self.realtime = not fast
        self.options = options or ZenohOptions()
        self._pending: collections.deque[Sample] = collections.deque()
        self._lock = threading.Lock()
        self._arrived = threading.Event()
        self._end = False
        self._gone = False
        self._last_seq: int | None = None
        self._last_t_s = math.nan
        self.publisher_alive = False
        self._counters.update(batches=0, samples=0, batches_lost=0, decode_errors=0, publisher_lost=0,
                              publisher_seen=0)
        self.session = shared_session(self.options)
        try:
            self._liveliness = self.session.liveliness().declare_subscriber(robot_key(name), self._on_liveliness,
                                                                            history=True)
            self._subscriber = ext.declare_advanced_subscriber(
                self.session, robot_key(name, "samples"), self._on_sample,
                history=ext.HistoryConfig(detect_late_publishers=True, max_samples=SAMPLES_CACHE),
                recovery=ext.RecoveryConfig(heartbeat=True))
        except BaseException:
            release_session(self.session)
            raise

    # ---- Zenoh's threads ----

    def _on_liveliness(self, sample: Any) -> None:
        import zenoh

        if sample.kind == zenoh.SampleKind.PUT:
            self.publisher_alive = True
            self._count("publisher_seen")
        else:
            self.publisher_alive = False
            self._count("publisher_lost")
            if not self.realtime:
                self._gone = True
            self._arrived.set()

    def _on_sample(self, sample: Any) -> None:
        arrival = time.monotonic()
        try:
            batch = decode_samples(sample.payload.to_bytes())
        except SampleCodecError:
            self._count("decode_errors")
            return
        if self._last_seq is not None and batch.seq != (self._last_seq + 1) & 0xFFFFFFFF and batch.seq != 0:
            self._count("batches_lost", (batch.seq - self._last_seq - 1) & 0xFFFFFFFF)
        self._last_seq = batch.seq
        self._count("batches")
        self._count("samples", len(batch.records))
        if self.realtime:
            sent = batch.sent_s
            shift = arrival - sent if sent == sent else None
            samples = [Sample(arrival if shift is None else r[0] + shift, *r[1:]) for r in batch.records]
        else:
            samples = [Sample(*r) for r in batch.records]
        with self._lock:
            self._pending.extend(samples)
            if batch.end:
                self._end = True
        self._arrived.set()

    # ---- the Source interface ----

    def now_s(self) -> float:
        return time.monotonic() if self.realtime else self._last_t_s

    def read(self, timeout_s: float) -> list[Sample]:
        if self._closed or self.ended:
            return []
        if not self._pending and not self._end and not self._gone and timeout_s > 0:
            self._arrived.wait(timeout_s)
        with self._lock:
            self._arrived.clear()
            pending = self._pending
            out = [pending.popleft() for _ in range(min(len(pending), self.BATCH))]
            if not pending and (self._end or self._gone):
                self.ended = True
        if out:
            self._last_t_s = out[-1].t_s
        return out

    def _close(self) -> None:
        for entity in (self._subscriber, self._liveliness):
            try:
                entity.undeclare()
            except Exception:  # noqa: BLE001 - the session may be closing already
                pass
        release_session(self.session)


def open_zenoh_source(uri: str, robot: Robot, *, fast: bool = False, zenoh: ZenohOptions | None = None,
                      **opts: Any) -> ZenohSource:
    """The registry's opener of ``zenoh:ROBOT`` URIs; ``zenoh``: the session's options."""
    name = uri.partition(":")[2]
    if not name:
        raise SourceError(f"{uri!r}: missing ROBOT in zenoh:ROBOT (the robot's name, as it publishes)")
    try:
        check_robot_name(name)
    except ValueError as e:
        raise SourceError(f"{uri!r}: {e}") from None
    if opts:
        raise SourceError(f"{uri!r}: unknown options {sorted(opts)}")
    return ZenohSource(name, robot, fast=fast, options=zenoh, uri=uri)
