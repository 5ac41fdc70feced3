"""``--source sim``: the simulated sensor network as a sources.Source, in-process.

    with open_source("sim:arbitrary", robot, seed=1, seconds=60) as source:
        for frame in frames(source, FrameAssembler(robot)): ...

URIs: ``sim`` (random motion), ``sim:MOTION`` with MOTION one of random, sweep, arbitrary,
still, or ``sim:csv:FILE`` (a joint trajectory CSV, snakesense.sim.motion). Options (keyword
arguments of open_source / SimSource): profile (a SensorProfile or a TOML file; default the
WT901 profile), seed (default 0), seconds (default: endless, or the CSV's length), still_s,
world_from_base, ahead_s (real time: how far ahead the thread simulates, default 1 s).

In real time (the default) samples come when their simulated arrival time is reached on
time.monotonic() (the clock starts at the first read or now_s), and Sample.t_s is that
monotonic time, like a live bus. The network is simulated ahead of time by a thread (``ahead_s``,
1 s ahead of the clock), so that ``read`` only hands out what is due: making a chunk (a few
ms) never delays a frame. Should the simulation fall behind all the same (a machine that
cannot keep up), the source's clock (``now_s``) waits for it instead of running ahead of the
samples: the simulated sensors are never stale because of the simulator; the time lost shows
as the pipeline's skipped ticks and in ``behind_ms``. With ``fast=True`` samples come as fast
as they are made and Sample.t_s is the arrival time on the simulation's clock (0 at the
start), like a fast replay; the samples are the same in both modes.
"""

from __future__ import annotations

import collections
import heapq
import math
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..model import Robot
from ..sources.base import Sample, Source, SourceError
from .motion import MOTION_KINDS, MotionError, motion_function
from .sensors import ProfileError, SensorNetwork, SensorProfile


class SimSource(Source):
    """Plays the simulated WT901 network of ``robot`` (module docstring).

    The motion is sampled at ``truth_rate_hz`` (1 kHz) and simulated in chunks of about
    ``chunk_s``: in real time by a thread that keeps ``ahead_s`` seconds ahead of the clock
    (``ahead_s=0``: each chunk made inside ``read`` when it is needed), with ``fast=True``
    inside ``read``. ``motion`` / ``network``: the Motion (the true joint angles at any time:
    ``motion.joint_deg(t_s)``) and the SensorNetwork. counters: samples (given), dropped (lost
    by the profile's dropouts), behind_ms (real time: the longest the clock waited for the
    simulation, ms). ``ended`` once ``seconds`` (or a CSV motion) are over and every sample
    was given.
    """

    BATCH = 4096
    CHUNK_S = 0.25
    TRUTH_RATE_HZ = 1000.0
    AHEAD_S = 1.0

    def __init__(self, robot: Robot, profile: SensorProfile | str | Path | None = None, motion: str = "random",
                 seed: int = 0, fast: bool = False, seconds: float | None = None, *, still_s: float = 0.0,
                 csv_path: str | Path | None = None, world_from_base: Any = None, uri: str | None = None,
                 ahead_s: float | None = None):
        super().__init__(uri or ("sim" if motion == "random" and csv_path is None else
                                 f"sim:csv:{csv_path}" if motion == "csv" else f"sim:{motion}"))
        self.robot = robot
        self.realtime = not fast
        self.ahead_s = self.AHEAD_S if ahead_s is None else float(ahead_s)
        if not (self.ahead_s >= 0 and math.isfinite(self.ahead_s)):
            raise ValueError(f"ahead_s must be a number of seconds >= 0, got {ahead_s!r}")
        self.motion = motion_function(robot, motion, seed, seconds, still_s, csv_path)
        self.network = SensorNetwork(robot, profile, seed, world_from_base)
        self.profile = self.network.profile
        self.duration_s = self.motion.duration_s  # None: endless
        period = self.profile.period_s
        self._chunk_s = max(1, round(self.CHUNK_S / period)) * period  # whole sensor periods
        self._generated_s = 0.0   # the motion is simulated up to here
        self._chunks = 0
        self._pending: collections.deque[tuple[float, int, Sample]] = collections.deque()
        self._order = 0  # tie-breaker keeping each chunk's order when merging
        self._clock0: float | None = None
        self._last_t_s = math.nan
        self._horizon_margin_s = 6.0 * self.profile.sample_jitter_ms / 1000.0
        self._lock = threading.Lock()  # the pending samples and the generation state (producer vs read)
        self._producer: threading.Thread | None = None
        self._stop = threading.Event()
        self._producer_error: BaseException | None = None
        self._more = threading.Event()  # set by the producer after each chunk
        self._behind_s = 0.0
        self._last_arrival_s = -math.inf  # of all the samples made so far
        self._counters.update(samples=0, dropped=0)
        if self.realtime:
            self._counters["behind_ms"] = 0

    # ---- generation ----

    @property
    def _finished_generating(self) -> bool:
        return self.duration_s is not None and self._generated_s >= self.duration_s - 1e-12

    def _generate(self) -> None:
        """Simulate the next chunk and merge its samples into the pending ones (by arrival).
        Only one thread generates (the producer in real time, else the reader)."""
        start = self._generated_s
        end = (self._chunks + 1) * self._chunk_s
        if self.duration_s is not None:
            end = min(end, self.duration_s)
        count = max(2, int(math.ceil((end - start) * self.TRUTH_RATE_HZ - 1e-9)) + 1)
        t_s = np.linspace(start, end, count)
        rec = self.network.simulate(t_s, self.motion.joint_deg(t_s))
        order = self._order
        new = []
        for sample in rec.samples():
            new.append((sample.t_s, order, sample))
            order += 1
        with self._lock:
            self._counters["dropped"] += rec.dropped
            pending = self._pending
            if pending and new and new[0][0] < pending[-1][0]:  # arrivals overlap the previous chunk's
                tail = []  # the few pending samples after the chunk's first: merged in place (a reader holds the deque)
                while pending and pending[-1][0] > new[0][0]:
                    tail.append(pending.pop())
                pending.extend(heapq.merge(reversed(tail), new))
            else:
                pending.extend(new)
            self._order = order
            if new:
                self._last_arrival_s = max(self._last_arrival_s, new[-1][0])
            self._generated_s = end
            self._chunks += 1
        self._more.set()

    def _horizon_s(self) -> float:
        """Samples arriving up to here are final: later chunks cannot give an earlier one."""
        return math.inf if self._finished_generating else self._generated_s - self._horizon_margin_s

    def _ready_until(self, t_s: float) -> None:
        """Generate until every sample arriving by t_s is pending (or the motion is over)."""
        while not self._finished_generating and self._horizon_s() <= t_s:
            self._generate()

    def _produce(self) -> None:
        """The producer thread: keep the simulation ``ahead_s`` ahead of the clock."""
        try:
            while not self._stop.is_set() and not self._finished_generating:
                lead = self._horizon_s() - self._elapsed_s()
                if lead >= self.ahead_s:
                    self._stop.wait(min(lead - self.ahead_s + 0.5 * self._chunk_s, 0.1))
                else:
                    self._generate()
        except BaseException as e:  # noqa: BLE001 - handed to the reader, which raises it
            self._producer_error = e

    # ---- the clock ----

    def _start(self) -> None:
        """Start the clock (real time): with a producer, first simulate ``ahead_s`` of the motion."""
        if self.ahead_s > 0:
            while not self._finished_generating and self._generated_s < self.ahead_s - 1e-9:
                self._generate()
        self._clock0 = time.monotonic()
        if self.ahead_s > 0 and not self._finished_generating:
            self._producer = threading.Thread(target=self._produce, name="snakesense-sim", daemon=True)
            self._producer.start()

    def _elapsed_s(self) -> float:
        """Real time since the clock started."""
        if self._clock0 is None:
            self._start()
        return time.monotonic() - self._clock0

    def _sim_now(self) -> float:
        """The simulation's clock: real time, but never past the samples made so far (a producer
        that fell behind holds the clock; the longest hold is kept in behind_ms). Once every
        sample is made the clock stops at the last arrival."""
        now = self._elapsed_s()
        if self._producer is None:
            return now
        if self._finished_generating:
            return min(now, self._last_arrival_s)
        horizon = self._horizon_s()
        if now > horizon:
            if now - horizon > self._behind_s:
                self._behind_s = now - horizon
                self._counters["behind_ms"] = int(math.ceil(self._behind_s * 1000.0))
            return horizon
        return now

    # ---- the Source interface ----

    def now_s(self) -> float:
        if not self.realtime:
            return self._last_t_s
        now = self._sim_now()
        return self._clock0 + now

    def wait(self, timeout_s: float) -> None:
        if not self.realtime:
            return
        if self._producer is not None and self._clock0 is not None:
            self._more.clear()
            if self._elapsed_s() > self._horizon_s():  # the clock waits for the simulation: so does the caller
                self._more.wait(max(timeout_s, self._chunk_s))
                return
        super().wait(timeout_s)

    def read(self, timeout_s: float) -> list[Sample]:
        out: list[Sample] = []
        if self._closed or self.ended:
            return out
        pending = self._pending  # the same deque for the source's life (merges are in place)
        if not self.realtime:
            while len(out) < self.BATCH:
                if not pending or pending[0][0] > self._horizon_s():
                    if self._finished_generating:
                        if not pending:
                            break
                    else:
                        self._generate()
                        continue
                out.append(pending.popleft()[2])
            if not pending and self._finished_generating:
                self.ended = True
            if out:
                self._last_t_s = out[-1].t_s
            self._counters["samples"] += len(out)
            return out
        deadline = time.monotonic() + max(0.0, timeout_s)
        while True:
            if self._producer_error is not None:
                raise RuntimeError(f"{self.uri}: the simulation failed: {self._producer_error}") \
                    from self._producer_error
            now = self._sim_now()
            if self._producer is None:
                self._ready_until(now)
            clock0 = self._clock0
            with self._lock:
                while pending and pending[0][0] <= now and len(out) < self.BATCH:
                    sample = pending.popleft()[2]
                    out.append(Sample(clock0 + sample.t_s, sample.platform, sample.kind, sample.values,
                                      sample.counter, sample.status))
                if not pending and self._finished_generating:
                    self.ended = True
                due = pending[0][0] if pending and pending[0][0] <= self._horizon_s() else None
            if out or self.ended:
                break
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                break
            # the next sample's arrival, or (the producer is behind) a short nap
            time.sleep(min(remaining, 0.002 if due is None else max(0.0, due - self._elapsed_s())))
        self._counters["samples"] += len(out)
        return out

    def _close(self) -> None:
        self._stop.set()
        if self._producer is not None:
            self._producer.join(5.0)
        with self._lock:
            self._pending.clear()


def open_sim_source(uri: str, robot: Robot, *, fast: bool = False, **opts: Any) -> SimSource:
    """SimSource for ``sim``, ``sim:MOTION`` or ``sim:csv:FILE`` (module docstring); bad URIs or
    options raise SourceError naming what is wrong."""
    scheme, sep, rest = uri.partition(":")
    if robot is None:
        raise SourceError(f"{uri!r}: a simulated source needs a robot description (--robot ROBOT.toml)")
    if scheme != "sim":
        raise SourceError(f"{uri!r}: a simulated source starts with 'sim'")
    kind, _, path = rest.partition(":")
    kinds = ", ".join(k for k in MOTION_KINDS if k != "csv")
    if not sep:
        kind = "random"
    if kind not in MOTION_KINDS:
        raise SourceError(f"{uri!r}: unknown motion {kind!r}; expected sim or sim:MOTION with MOTION one of "
                          f"{kinds}, or sim:csv:FILE")
    if kind == "csv" and not path:
        raise SourceError(f"{uri!r}: missing FILE in sim:csv:FILE")
    if kind != "csv" and path:
        raise SourceError(f"{uri!r}: motion {kind!r} takes no argument (only sim:csv:FILE does)")
    allowed = {"profile", "seed", "seconds", "still_s", "world_from_base", "ahead_s"}
    unknown = sorted(set(opts) - allowed)
    if unknown:
        raise SourceError(f"{uri!r}: unknown option {unknown[0]!r} for a simulated source "
                          f"(options: {', '.join(sorted(allowed))})")
    try:
        return SimSource(robot, motion=kind, fast=fast, csv_path=path or None, uri=uri, **opts)
    except (MotionError, ProfileError) as e:
        raise SourceError(f"{uri}: {e}") from None


__all__ = ["SimSource", "open_sim_source"]
