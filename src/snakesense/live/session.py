"""A live run: source -> pipeline (assembler, calibration, estimator) -> outputs (recorder,
server), set up, run until stopped and closed in order. ``snakesense run`` and ``demo`` are
this plus their status line (snakesense.cli.run).
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable

from ..estimators import make_estimator
from ..model import Robot
from ..model.calibration import Calibration
from ..sources import DEFAULT_MAX_AGE_MS, STATUS_NAMES, SensorSummary, Source, open_source
from .pipeline import DEFAULT_RATE_HZ, Pipeline, PipelineStats
from .recorder import Recorder

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8080


@dataclass
class LiveRun:
    """What a live run did: the pipeline (its stats) and the recording it made, if any."""

    pipeline: Pipeline
    recording: Recorder | None

    @property
    def stats(self) -> PipelineStats:
        return self.pipeline.stats


def live(robot: Robot, source: str | Source, *, rate_hz: float = DEFAULT_RATE_HZ,
         max_age_ms: float = DEFAULT_MAX_AGE_MS, estimator: str = "direct",
         calibration: str | Path | Calibration | None = None,
         record: str | None = None, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, serve: bool = True,
         seconds: float | None = None, fast: bool = False, stop: threading.Event | None = None,
         outputs: Iterable[Any] = (), on_started: Callable[[Pipeline, Any], None] | None = None,
         on_source_ended: Callable[[Pipeline, Any], None] | None = None,
         estimator_options: dict[str, Any] | None = None) -> LiveRun:
    """Run the pipeline on ``source`` (a URI or an open Source, closed at the end) until ``stop``
    is set (the command line sets it on SIGINT/SIGTERM), ``seconds`` or, without a server, the
    end of the source.

    With a server, a source that ends leaves the last frame on show until a stop;
    on_source_ended(pipeline, server) is called then. on_started(pipeline, server or None) is
    called once everything is set up, before the first cycle (the command line prints its
    banner there; benchmarks and tests look inside). ``calibration``: a calibration file (or
    Calibration) applied to the robot's sensor mountings; one made for another robot is an error.
    estimator_options: the estimator's keyword arguments (the chain's heading, ...). outputs: more
    pipeline outputs (on_result, close), before the server's; closed with the pipeline.
    """
    stop = stop if stop is not None else threading.Event()
    if calibration is not None:  # before anything is opened: a file for another robot is an error
        robot = robot.with_calibration(calibration)
    make_estimator(estimator, robot, **(estimator_options or {}))
    if record is not None:
        for name in ("angles.csv", "shape.csv"):
            if (Path(record) / name).exists():
                raise FileExistsError(17, "a recording is already there (choose another directory)",
                                      str(Path(record) / name))
    start = time.monotonic()
    deadline = math.inf if seconds is None else start + seconds
    src = open_source(source, robot, fast=fast) if isinstance(source, str) else source
    pipeline = server = None
    recording = None
    try:
        record_root = Path(record).parent if record is not None else Path(".")
        pipeline = Pipeline(robot, src, rate_hz=rate_hz, max_age_ms=max_age_ms, estimator=estimator,
                            record_root=record_root, estimator_options=estimator_options)
        pipeline.outputs.extend(outputs)
        if serve:
            from .server import Server  # aiohttp: only when serving

            server = Server(robot, host=host, port=port, rate_hz=rate_hz, max_age_ms=max_age_ms,
                            control=pipeline.submit, status=lambda: pipeline_status(pipeline, src))
            server.start()
            pipeline.outputs.append(server)
        if record is not None:
            pipeline.start_recording(record)
        if on_started is not None:
            on_started(pipeline, server)
        remaining = None if seconds is None else max(0.0, deadline - time.monotonic())
        stats = pipeline.run(stop, remaining)
        if stats.ended == "source ended":
            pipeline.stop_recording()
            if server is not None and not stop.is_set() and time.monotonic() < deadline:
                if on_source_ended is not None:
                    on_source_ended(pipeline, server)
                while not stop.wait(0.02) and time.monotonic() < deadline:
                    pipeline.handle_commands(source_ended=True)
    finally:
        try:
            if pipeline is not None:
                recording = pipeline.recorder or pipeline.last_recording
                pipeline.close()
        finally:
            src.close()
    return LiveRun(pipeline, recording)


def pipeline_status(pipeline: Pipeline, source: Source) -> dict:
    """The pipeline's fields of /api/status."""
    s = pipeline.stats
    p50, p99 = s.latency_ms.percentiles()
    c50, c99 = s.cycle_ms.percentiles()
    recorder = pipeline.recorder
    num = _num

    return {
        "source": source.uri,
        "source_ended": bool(source.ended),
        "source_counters": {k: int(v) for k, v in source.counters.items()},
        "run_s": num(time.monotonic() - s.started_s),
        "frames": s.frames,
        "degraded_frames": s.degraded,
        "rate_hz": num(s.rate_hz()),
        "latency_ms": {"p50": num(p50), "p99": num(p99), "samples": s.latency_ms.count},
        "cycle_ms": {"p50": num(c50), "p99": num(c99)},
        "overruns": s.overruns,
        "skipped": s.skipped,
        "falling_behind": s.falling_behind(),
        "recording": None if recorder is None else {"dir": str(recorder.directory.resolve()), "rows": recorder.rows},
        "sensors": [] if pipeline.last is None else [sensor_status(s) for s in pipeline.last.frame.sensors],
        "ports": None if not hasattr(source, "port_status") else [
            {"port": p.port, "platform": p.platform, "connected": p.connected, "disconnects": p.disconnects,
             "reconnects": p.reconnects, "last_error": p.last_error or None} for p in source.port_status()],
        "bus_error": getattr(source, "bus_error", "") or None,
    }


def sensor_status(s: SensorSummary) -> dict:
    """One sensor's health at the latest frame, for /api/status (docs/api.md)."""
    return {"platform": s.platform, "state": s.state, "age_ms": _num(s.age_ms), "samples": s.samples,
            "rate_hz": _num(s.rate_hz), "drops": s.drops, "duplicates": s.duplicates, "restarts": s.restarts,
            "timeout_frames": s.timeout_frames, "checksum_flagged": s.checksum_flagged,
            "status": [name for bit, name in STATUS_NAMES.items() if s.status & bit]}


def _num(x: float) -> float | None:
    return None if x != x else round(x, 4)


__all__ = ["DEFAULT_HOST", "DEFAULT_PORT", "LiveRun", "live", "pipeline_status"]
