"""Pipeline outputs that do their work in a thread of their own (the Zenoh publisher, the Foxglove
server, the MCAP log): the pipeline's thread only copies the frame's shape and queues it, so a slow
network, subscriber or disk never lengthens a cycle. A full queue drops the newest item and counts
it (``dropped``), never blocks.

Items reach the worker in the order given: sample batches (``on_samples``, from a
snakesense.sources.tap.TappedSource) before the frame built from them (``on_result``).
"""

from __future__ import annotations

import math
import queue
import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..io.framejson import FrameEncoder
from ..model import Robot, Shape
from ..sources import Sample


@dataclass(frozen=True, slots=True)
class HealthCopy:
    """The fields of one frame's chain health (snakesense.estimators.chain.ChainHealth, reused by the
    next cycle) that its frame document holds."""

    iterations: int
    converged: bool
    cost: float
    at_limit_count: int
    distrusted: np.ndarray
    unobservable: np.ndarray
    heading_residual_deg: np.ndarray

    @classmethod
    def of(cls, health: Any) -> "HealthCopy":
        return cls(int(health.iterations), bool(health.converged), float(health.cost), int(health.at_limit_count),
                   np.array(health.distrusted), np.array(health.unobservable), np.array(health.heading_residual_deg))


@dataclass(frozen=True, slots=True)
class FrameCopy:
    """What a background output keeps of a pipeline Result (its Shape and health are the pipeline's
    buffers): enough for the very frame document the server sends (``encode``)."""

    t_s: float
    seq: int
    shape: Shape
    age_ms: np.ndarray
    state: tuple[str, ...]
    latency_ms: float
    degraded: bool
    recording: bool
    ready_s: float
    run_s: float = math.nan
    health: HealthCopy | None = None
    calibration: dict | None = None

    @classmethod
    def of(cls, result: Any, modules: int) -> "FrameCopy":
        frame = result.frame
        shape = Shape(modules)
        shape.buffer[:] = result.shape.buffer
        health = None if result.health is None else HealthCopy.of(result.health)
        calibration = None if result.calibration is None else dict(result.calibration)
        return cls(frame.t_s, frame.seq, shape, frame.age_ms, frame.state, result.latency_ms, frame.degraded,
                   result.recording, result.ready_s, result.run_s, health, calibration)

    def encode(self, encoder: FrameEncoder) -> bytes:
        """The frame document, byte for byte what the server sends for the Result (docs/api.md)."""
        return encoder.encode_parts(self.t_s, self.seq, self.shape, self.age_ms, self.state, self.latency_ms,
                                    self.degraded, self.recording, run_s=self.run_s, health=self.health,
                                    calibration=self.calibration)


@dataclass(frozen=True, slots=True)
class SamplesRead:
    """A batch of samples as read, with the source's clock less time.monotonic() at the read: the time on
    the samples' clock at any later moment is time.monotonic() + clock_offset_s."""

    samples: list[Sample]
    clock_offset_s: float


_STOP = object()


class BackgroundOutput:
    """A pipeline output with a worker thread (module docstring). Subclasses implement
    ``handle_frame(FrameCopy)``, ``handle_samples(list[Sample], clock_offset_s)``, and may implement
    ``handle_end()`` (the source ended), ``tick(now_s)`` (called at least every ``tick_s``) and
    ``finish()`` (in the worker, after the last item).
    """

    tick_s = 0.25

    def __init__(self, robot: Robot, name: str, queue_size: int = 256):
        self.robot = robot
        self.frames_queued = 0
        self.frames_dropped = 0
        self.batches_queued = 0
        self.batches_dropped = 0
        self.error: BaseException | None = None
        self._queue: queue.Queue = queue.Queue(queue_size)
        self._thread = threading.Thread(target=self._work, name=name, daemon=True)
        self._started = False
        self._closed = False

    def start(self) -> None:
        if not self._started:
            self._started = True
            self._thread.start()

    # ---- the pipeline's thread: copy and queue, nothing else ----

    def on_result(self, result: Any) -> None:
        item = FrameCopy.of(result, self.robot.modules)
        try:
            self._queue.put_nowait(item)
            self.frames_queued += 1
        except queue.Full:
            self.frames_dropped += 1

    def on_samples(self, samples: list[Sample], clock_offset_s: float = 0.0) -> None:
        try:
            self._queue.put_nowait(SamplesRead(samples, clock_offset_s))
            self.batches_queued += 1
        except queue.Full:
            self.batches_dropped += 1

    def on_source_end(self) -> None:
        self._put_control("end")

    def _put_control(self, item: Any) -> None:
        try:
            self._queue.put(item, timeout=1.0)  # rare: worth a short wait rather than lost
        except queue.Full:
            pass

    # ---- the worker ----

    def _work(self) -> None:
        get, tick_s = self._queue.get, self.tick_s
        next_tick = time.monotonic() + tick_s
        try:
            while True:
                try:
                    item = get(timeout=max(0.0, next_tick - time.monotonic()))
                except queue.Empty:
                    item = None
                if item is _STOP:
                    break
                if type(item) is FrameCopy:
                    self.handle_frame(item)
                elif type(item) is SamplesRead:
                    self.handle_samples(item.samples, item.clock_offset_s)
                elif item == "end":
                    self.handle_end()
                now = time.monotonic()
                if now >= next_tick:
                    self.tick(now)
                    next_tick = now + tick_s
        except BaseException as e:  # noqa: BLE001 - reported by close(); the pipeline goes on
            self.error = e
            while True:  # keep draining so the pipeline's puts stay cheap
                if get() is _STOP:
                    break
        finally:
            try:
                self.finish()
            except BaseException as e:  # noqa: BLE001
                self.error = self.error or e

    def handle_frame(self, frame: FrameCopy) -> None:
        raise NotImplementedError

    def handle_samples(self, samples: list[Sample], clock_offset_s: float) -> None:
        raise NotImplementedError

    def handle_end(self) -> None:
        pass

    def tick(self, now_s: float) -> None:
        pass

    def finish(self) -> None:
        pass

    def close(self, timeout_s: float = 10.0) -> None:
        """Let the worker do what is queued, finish and end (at most ``timeout_s``); raises its error."""
        if self._closed:
            return
        self._closed = True
        if self._started:
            self._queue.put(_STOP)  # blocks only while the worker drains a full queue
            self._thread.join(timeout_s)
        else:
            self.finish()
        if self.error is not None:
            raise self.error
