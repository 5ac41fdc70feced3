"""`snakesense run` and `snakesense demo`: the live pipeline with its recording, status line and server.

cli.py adds both subcommands with ``runcmd.register(sub)``.
"""

from __future__ import annotations

import argparse
import math
import shutil
import sys
import time
import webbrowser
from pathlib import Path
from typing import Any, Callable, Sequence, TextIO

from .argtypes import positive as _positive
from .assembler import DEFAULT_MAX_AGE_MS
from .pipeline import DEFAULT_RATE_HZ, Pipeline, PipelineStats, Result, load_calibration, make_estimator, ESTIMATORS
from .robot import Robot, Tool
from .sources import Source, open_source

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8080
STATUS_TTY_S = 0.25    # the status line is redrawn this often on a terminal
STATUS_PLAIN_S = 5.0   # and printed this often otherwise

# The demo: a 10-module robot, d1 = d2 = 30 mm, G 30 mm above P10, on the simulated WT901 network.
DEMO_MODULES = 10
DEMO_LENGTH_MM = 30.0


def demo_robot() -> Robot:
    return Robot(modules=DEMO_MODULES, d1_mm=DEMO_LENGTH_MM, d2_mm=DEMO_LENGTH_MM,
                 tool=Tool(xyz_mm=(0.0, 0.0, 30.0)), name="demo-n10")


# ---- the status line ----

def _fmt(x: float, spec: str) -> str:
    return "-" if x != x else format(x, spec)


class StatusLine:
    """A pipeline output printing one line of live status: rate, latency p50/p99, sensors, G.

    On a terminal the line is redrawn in place (``\\r``) every STATUS_TTY_S, else a plain line
    every STATUS_PLAIN_S.
    """

    def __init__(self, pipeline: Pipeline, out: TextIO, server: Any = None, tty: bool | None = None):
        self.pipeline = pipeline
        self.server = server
        self.out = out
        self.tty = out.isatty() if tty is None else tty
        self.every_s = STATUS_TTY_S if self.tty else STATUS_PLAIN_S
        self._next_s = time.monotonic() + (0.0 if self.tty else 1.0)
        self._shown = False

    def on_result(self, result: Result) -> None:
        now = time.monotonic()
        if now >= self._next_s:
            self._next_s = now + self.every_s
            self.show(result)

    def line(self, result: Result) -> str:
        stats: PipelineStats = self.pipeline.stats
        frame, shape = result.frame, result.shape
        p50, p99 = stats.latency_ms.percentiles()
        ok = frame.state.count("ok")
        bad = [f"P{p}{'?' if s == 'missing' else ''}" for p, s in enumerate(frame.state) if s != "ok"]
        sensors = f"sensors {ok}/{len(frame.state)} ok" + (f" (stale: {' '.join(bad)})" if bad else "")
        g, r = shape.g_xyz_mm, shape.g_rpy_deg
        parts = [f"{_fmt(stats.rate_hz(), '.1f')} Hz", f"latency p50 {_fmt(p50, '.2f')} p99 {_fmt(p99, '.2f')} ms",
                 sensors,
                 f"G {_fmt(g[0], '.1f')} {_fmt(g[1], '.1f')} {_fmt(g[2], '.1f')} mm "
                 f"rpy {_fmt(r[0], '.1f')} {_fmt(r[1], '.1f')} {_fmt(r[2], '.1f')} deg"]
        if stats.overruns or stats.skipped:
            parts.append(f"overruns {stats.overruns} skipped {stats.skipped}")
        server = self.server
        if server is not None:
            clients = len(server._clients)
            if clients:
                _, ws99 = server.send_latency_ms.percentiles()
                parts.append(f"ws {clients} p99 {_fmt(ws99, '.2f')} ms")
            if server.paused:
                parts.append("PAUSED")
        if result.recording:
            parts.append("REC")
        return "  ".join(parts)

    def show(self, result: Result) -> None:
        text = self.line(result)
        if self.tty:
            width = shutil.get_terminal_size((120, 24)).columns - 1
            self.out.write("\r" + text[:width].ljust(width))
        else:
            self.out.write(f"snakesense: {text}\n")
        self.out.flush()
        self._shown = True

    def close(self) -> None:
        if self.tty and self._shown:
            self.out.write("\n")
            self.out.flush()
            self._shown = False


# ---- the run ----

def live(robot: Robot, source: str | Source, *, rate_hz: float = DEFAULT_RATE_HZ,
         max_age_ms: float = DEFAULT_MAX_AGE_MS, estimator: str = "direct", calibration: str | None = None,
         record: str | None = None, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, serve: bool = True,
         open_browser: bool = False, seconds: float | None = None, fast: bool = False, quiet: bool = False,
         out: TextIO | None = None, title: str = "snakesense",
         on_started: Callable[[Pipeline, Any], None] | None = None) -> PipelineStats:
    """Run the pipeline on ``source`` (a URI or an open Source, closed at the end) until
    SIGINT/SIGTERM, ``seconds`` or, without a server, the end of the source.

    With a server, a source that ends leaves the last frame on show until a stop.
    on_started(pipeline, server or None) is called once everything is set up, before the
    first cycle (benchmarks and tests look inside there).
    """
    from .capture import stop_on_signals

    out = out if out is not None else sys.stderr
    if calibration is not None:
        load_calibration(calibration)
    make_estimator(estimator, robot)
    if record is not None:
        for name in ("angles.csv", "shape.csv"):
            if (Path(record) / name).exists():
                raise FileExistsError(17, "a recording is already there (choose another directory)",
                                      str(Path(record) / name))
    start = time.monotonic()
    deadline = math.inf if seconds is None else start + seconds
    with stop_on_signals() as stop:
        src = open_source(source, robot, fast=fast) if isinstance(source, str) else source
        pipeline = server = recording = None
        try:
            record_root = Path(record).parent if record is not None else Path(".")
            pipeline = Pipeline(robot, src, rate_hz=rate_hz, max_age_ms=max_age_ms, estimator=estimator,
                                record_root=record_root)
            if serve:
                from .server import Server

                server = Server(robot, host=host, port=port, rate_hz=rate_hz, max_age_ms=max_age_ms,
                                control=pipeline.submit, status=lambda: pipeline_status(pipeline, src))
                server.start()
                pipeline.outputs.append(server)
            if record is not None:
                pipeline.start_recording(record)
            _banner(out, title, robot, src, rate_hz, server, pipeline, quiet)
            if server is not None and open_browser:
                webbrowser.open(server.url)
            if not quiet:
                pipeline.outputs.append(StatusLine(pipeline, out, server))
            if on_started is not None:
                on_started(pipeline, server)
            remaining = None if seconds is None else max(0.0, deadline - time.monotonic())
            stats = pipeline.run(stop, remaining)
            if stats.ended == "source ended":
                pipeline.stop_recording()
                if server is not None and not stop.is_set() and time.monotonic() < deadline:
                    _status_close(pipeline)
                    if not quiet:
                        print(f"{title}: the source has ended; the last frame stays on show at {server.base_url} "
                              f"until Ctrl-C", file=out, flush=True)
                    while not stop.wait(0.02) and time.monotonic() < deadline:
                        pipeline.handle_commands(source_ended=True)
        finally:
            try:
                if pipeline is not None:
                    recording = pipeline.recorder or pipeline.last_recording
                    pipeline.close()
            finally:
                src.close()
        if not quiet:
            _summary(out, title, pipeline, recording)
    return pipeline.stats


def _status_close(pipeline: Pipeline) -> None:
    for o in pipeline.outputs:
        if isinstance(o, StatusLine):
            o.close()
            pipeline.outputs.remove(o)
            return


def pipeline_status(pipeline: Pipeline, source: Source) -> dict:
    """The pipeline's fields of /api/status."""
    s = pipeline.stats
    p50, p99 = s.latency_ms.percentiles()
    c50, c99 = s.cycle_ms.percentiles()
    recorder = pipeline.recorder

    def num(x: float) -> float | None:
        return None if x != x else round(x, 4)

    return {
        "source": source.uri,
        "source_ended": bool(source.ended),
        "source_counters": {k: int(v) for k, v in source.counters.items()},
        "frames": s.frames,
        "degraded_frames": s.degraded,
        "rate_hz": num(s.rate_hz()),
        "latency_ms": {"p50": num(p50), "p99": num(p99), "samples": s.latency_ms.count},
        "cycle_ms": {"p50": num(c50), "p99": num(c99)},
        "overruns": s.overruns,
        "skipped": s.skipped,
        "recording": None if recorder is None else {"dir": str(recorder.directory.resolve()), "rows": recorder.rows},
    }


def _banner(out: TextIO, title: str, robot: Robot, source: Source, rate_hz: float, server: Any,
            pipeline: Pipeline, quiet: bool) -> None:
    if quiet and server is None:
        return
    lines = []
    if not quiet:
        lengths = sorted(set(robot.d1_mm + robot.d2_mm))
        length_text = f"d1 = d2 = {lengths[0]:g} mm" if len(lengths) == 1 else "per-module lengths"
        lines.append(f"{title}: robot {robot.name} ({robot.modules} modules, {length_text}), source "
                     f"{source.uri}, {rate_hz:g} Hz")
        if pipeline.recorder is not None:
            lines.append(f"{title}: recording to {pipeline.recorder.directory}/angles.csv and shape.csv")
    if server is not None:
        lines.append(f"{title}: serving the viewer at {server.url}")  # printed even with --quiet: the address
        if server.host in ("0.0.0.0", "::", ""):
            import socket

            lines.append(f"{title}: from other machines: http://{socket.gethostname()}:{server.port}/"
                         f"?token={server.token}")
        if server.token:
            lines.append(f"{title}: a token is required on {server.host}; it is in the address above "
                         f"(or send Authorization: Bearer {server.token})")
    if not quiet:
        lines.append(f"{title}: Ctrl-C to stop")
    out.write("\n".join(lines) + "\n")
    out.flush()


def _summary(out: TextIO, title: str, pipeline: Pipeline, recording: Any) -> None:
    s = pipeline.stats
    p50, p99 = s.latency_ms.percentiles()
    rate = s.mean_rate_hz()
    text = (f"{title}: {s.frames} frames in {s.seconds:.1f} s ({_fmt(rate, '.1f')} Hz; {s.ended}), latency p50 "
            f"{_fmt(p50, '.2f')} p99 {_fmt(p99, '.2f')} ms, {s.overruns} overruns, {s.skipped} ticks skipped, "
            f"{s.degraded} degraded frames")
    if recording is not None:
        text += f"; recorded {recording.rows} rows to {recording.directory}"
        if recording.skipped_missing:
            text += f" ({recording.skipped_missing} frames before every sensor was heard not recorded)"
    print(text, file=out, flush=True)


# ---- the subcommands ----

def _port(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"must be a port number 0..65535 (0: any free port), got {text!r}")
    return value


def _add_live_options(p: argparse.ArgumentParser, *, demo: bool) -> None:
    p.add_argument("--rate", type=_positive, default=DEFAULT_RATE_HZ, metavar="HZ",
                   help=f"frame rate (default {DEFAULT_RATE_HZ:g} Hz)")
    p.add_argument("--max-age-ms", type=_positive, default=DEFAULT_MAX_AGE_MS, metavar="MS",
                   help=f"a sensor is stale after MS without an orientation (default {DEFAULT_MAX_AGE_MS:g})")
    if not demo:
        p.add_argument("--calibration", metavar="FILE", help="calibration file (not supported yet)")
        p.add_argument("--estimator", default="direct", metavar="NAME",
                       help=f"shape estimator (default direct; available: {', '.join(sorted(ESTIMATORS))})")
    p.add_argument("--record", metavar="DIR", help="write DIR/angles.csv and DIR/shape.csv as the run goes "
                   "(complete after any stop; the files must not exist)")
    p.add_argument("--host", default=DEFAULT_HOST, help=f"address to serve on (default {DEFAULT_HOST}; any other "
                   "address requires the token printed at start)")
    p.add_argument("--port", type=_port, default=DEFAULT_PORT, help=f"port (default {DEFAULT_PORT}; 0: a free port)")
    p.add_argument("--no-server", action="store_true", help="no API and no viewer")
    p.add_argument("--open", action="store_true", help="open the viewer in the browser")
    p.add_argument("--seconds", type=_positive, metavar="S", help="stop after S seconds")
    if not demo:
        p.add_argument("--fast", action="store_true", help="replay: sources: as fast as possible")
    p.add_argument("--quiet", action="store_true", help="no status line and no summary (the address is printed)")


def _run(args: argparse.Namespace) -> int:
    if args.calibration is not None:  # before anything is opened
        load_calibration(args.calibration)
    robot = Robot.from_toml(args.robot)
    live(robot, args.source, rate_hz=args.rate, max_age_ms=args.max_age_ms, estimator=args.estimator,
         calibration=args.calibration, record=args.record, host=args.host, port=args.port,
         serve=not args.no_server, open_browser=args.open, seconds=args.seconds, fast=args.fast, quiet=args.quiet)
    return 0


def demo_source(robot: Robot, seed: int = 0) -> Source:
    """The demo's source: the simulated WT901 network, random smooth motion, a light magnetic
    disturbance on a few sensors now and then."""
    from .sim.sensors import load_profile
    from .sim.source import SimSource

    profile = demo_profile(load_profile(None), robot)
    return SimSource(robot, profile=profile, motion="random", seed=seed)


DEMO_DISTURBANCE_EVERY_S = 30.0
DEMO_DISTURBANCE_HOURS = 1.0


def demo_profile(profile: Any, robot: Robot) -> Any:
    """The datasheet profile with light magnetic disturbance: every 30 s for the first hour, two
    neighbouring sensors (moving up the robot) get a 6 deg heading error for 6 s, ramped over 1 s."""
    from .sim.sensors import Disturbance

    b = robot.sensor_count
    episodes = tuple(
        Disturbance(sensors=((3 + 2 * k) % b, (4 + 2 * k) % b), start_s=8.0 + DEMO_DISTURBANCE_EVERY_S * k,
                    duration_s=6.0, heading_error_deg=6.0, ramp_s=1.0)
        for k in range(round(DEMO_DISTURBANCE_HOURS * 3600 / DEMO_DISTURBANCE_EVERY_S)))
    return profile.with_changes(disturbances=tuple(profile.disturbances) + episodes,
                                source=f"{profile.source} + the demo's disturbances")


def _demo(args: argparse.Namespace) -> int:
    robot = demo_robot()
    source = demo_source(robot)
    live(robot, source, rate_hz=args.rate, max_age_ms=args.max_age_ms, record=args.record, host=args.host,
         port=args.port, serve=not args.no_server, open_browser=args.open, seconds=args.seconds, quiet=args.quiet,
         title="snakesense demo")
    return 0


def register(subparsers: Any) -> None:
    """Add the ``run`` and ``demo`` subcommands to snakesense's argument parser."""
    from .cli import CONVENTIONS, SOURCES_HELP

    fmt = argparse.RawDescriptionHelpFormatter
    p = subparsers.add_parser(
        "run", formatter_class=fmt, help="live shape sensing: pipeline, recording, API and 3D viewer",
        description="Read the sensors of --source, compute the shape at --rate and serve it (the API of "
                    "docs/api.md and the 3D viewer) until Ctrl-C, SIGTERM or --seconds. A status line shows "
                    "the rate, the latency from the newest sample to the result (p50/p99), the sensors' "
                    "health and G's pose. A stale or missing sensor marks the frame degraded; the run goes "
                    "on. --record writes angles.csv and shape.csv (docs/formats.md) as the run goes. Without "
                    "a server the run ends with a replay; with one the last frame stays on show.\n\n"
                    + SOURCES_HELP, epilog=CONVENTIONS)
    p.add_argument("robot", metavar="ROBOT.toml", help="robot description (docs/formats.md)")
    p.add_argument("--source", required=True, metavar="SRC", help="can:..., serial:... or replay:FILE (see above)")
    _add_live_options(p, demo=False)
    p.set_defaults(func=_run)

    p = subparsers.add_parser(
        "demo", formatter_class=fmt, help="the live viewer on a simulated 10-module robot",
        description=f"A built-in robot of {DEMO_MODULES} modules (d1 = d2 = {DEMO_LENGTH_MM:g} mm) moving at "
                    "random on the simulated WT901 network (the datasheet's noise, with light magnetic "
                    "disturbance now and then), served like `snakesense run`: open the printed address.",
        epilog=CONVENTIONS)
    _add_live_options(p, demo=True)
    p.set_defaults(func=_demo)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m snakesense.runcmd run|demo ...``: the same as ``snakesense run|demo ...``."""
    from .cli import main as cli_main

    return cli_main(argv)


if __name__ == "__main__":
    sys.exit(main())


__all__ = ["StatusLine", "demo_robot", "demo_source", "live", "pipeline_status", "register"]
