"""``--source sim``: the simulated sensor network as a sources.Source, in-process.

    with open_source("sim:arbitrary", robot, seed=1, seconds=60) as source:
        for frame in frames(source, FrameAssembler(robot)): ...

URIs: ``sim`` (random motion), ``sim:MOTION`` with MOTION one of random, sweep, arbitrary,
still, or ``sim:csv:FILE`` (a joint trajectory CSV, snakesense.sim.motion). Options (keyword
arguments of open_source / SimSource): profile (a SensorProfile or a TOML file; default the
WT901 profile), seed (default 0), seconds (default: endless, or the CSV's length), still_s,
world_from_base.

In real time (the default) samples come when their simulated arrival time is reached on
time.monotonic() (the clock starts at the first read or now_s), and Sample.t_s is that
monotonic time, like a live bus. With ``fast=True`` they come as fast as they are made and
Sample.t_s is the arrival time on the simulation's clock (0 at the start), like a fast replay.
"""

from __future__ import annotations

import collections
import heapq
import math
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
    ``chunk_s`` as it is needed. ``motion`` / ``network``: the Motion (the true joint angles
    at any time: ``motion.joint_deg(t_s)``) and the SensorNetwork. counters: samples (given),
    dropped (lost by the profile's dropouts). ``ended`` once ``seconds`` (or a CSV motion)
    are over and every sample was given.
    """

    BATCH = 4096
    CHUNK_S = 0.25
    TRUTH_RATE_HZ = 1000.0

    def __init__(self, robot: Robot, profile: SensorProfile | str | Path | None = None, motion: str = "random",
                 seed: int = 0, fast: bool = False, seconds: float | None = None, *, still_s: float = 0.0,
                 csv_path: str | Path | None = None, world_from_base: Any = None, uri: str | None = None):
        super().__init__(uri or ("sim" if motion == "random" and csv_path is None else
                                 f"sim:csv:{csv_path}" if motion == "csv" else f"sim:{motion}"))
        self.robot = robot
        self.realtime = not fast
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
        self._counters.update(samples=0, dropped=0)

    # ---- generation ----

    @property
    def _finished_generating(self) -> bool:
        return self.duration_s is not None and self._generated_s >= self.duration_s - 1e-12

    def _generate(self) -> None:
        """Simulate the next chunk and merge its samples into the pending ones (by arrival)."""
        start = self._generated_s
        end = (self._chunks + 1) * self._chunk_s
        if self.duration_s is not None:
            end = min(end, self.duration_s)
        count = max(2, int(math.ceil((end - start) * self.TRUTH_RATE_HZ - 1e-9)) + 1)
        t_s = np.linspace(start, end, count)
        rec = self.network.simulate(t_s, self.motion.joint_deg(t_s))
        self._counters["dropped"] += rec.dropped
        new = []
        for sample in rec.samples():
            new.append((sample.t_s, self._order, sample))
            self._order += 1
        if self._pending and new and new[0][0] < self._pending[-1][0]:
            self._pending = collections.deque(heapq.merge(self._pending, new))
        else:
            self._pending.extend(new)
        self._generated_s = end
        self._chunks += 1

    def _horizon_s(self) -> float:
        """Samples arriving up to here are final: later chunks cannot give an earlier one."""
        return math.inf if self._finished_generating else self._generated_s - self._horizon_margin_s

    def _ready_until(self, t_s: float) -> None:
        """Generate until every sample arriving by t_s is pending (or the motion is over)."""
        while not self._finished_generating and self._horizon_s() <= t_s:
            self._generate()

    # ---- the Source interface ----

    def _sim_now(self) -> float:
        if self._clock0 is None:
            self._clock0 = time.monotonic()
        return time.monotonic() - self._clock0

    def now_s(self) -> float:
        if not self.realtime:
            return self._last_t_s
        self._sim_now()
        return time.monotonic()

    def wait(self, timeout_s: float) -> None:
        if self.realtime:
            super().wait(timeout_s)

    def read(self, timeout_s: float) -> list[Sample]:
        out: list[Sample] = []
        if self._closed or self.ended:
            return out
        pending = self._pending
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
            now = self._sim_now()
            self._ready_until(now)
            clock0 = self._clock0
            while pending and pending[0][0] <= now and len(out) < self.BATCH:
                sample = pending.popleft()[2]
                out.append(Sample(clock0 + sample.t_s, sample.platform, sample.kind, sample.values, sample.counter,
                                  sample.status))
            if not pending and self._finished_generating:
                self.ended = True
            if out or self.ended:
                break
            due = pending[0][0] if pending else self._generated_s
            wait = min(deadline - time.monotonic(), due - self._sim_now())
            if wait <= 0:
                break
            time.sleep(wait)
        self._counters["samples"] += len(out)
        return out

    def _close(self) -> None:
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
    allowed = {"profile", "seed", "seconds", "still_s", "world_from_base"}
    unknown = sorted(set(opts) - allowed)
    if unknown:
        raise SourceError(f"{uri!r}: unknown option {unknown[0]!r} for a simulated source "
                          f"(options: {', '.join(sorted(allowed))})")
    try:
        return SimSource(robot, motion=kind, fast=fast, csv_path=path or None, uri=uri, **opts)
    except (MotionError, ProfileError) as e:
        raise SourceError(f"{uri}: {e}") from None


__all__ = ["SimSource", "open_sim_source"]
