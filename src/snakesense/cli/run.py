"""``snakesense run ROBOT.toml --source SRC``: live shape sensing (snakesense.live) with its status
line, banner and summary; ``snakesense demo`` (snakesense.cli.demo) is the same on the simulator."""

from __future__ import annotations

import argparse
import shutil
import sys
import time
import webbrowser
from typing import Any, Callable, TextIO

from ..live import DEFAULT_RATE_HZ, LiveRun, Pipeline, PipelineStats, Result, live
from ..live.extras import PUBLISHERS, setup_extras
from ..live.session import DEFAULT_HOST, DEFAULT_PORT
from ..model import Robot
from ..sources import DEFAULT_MAX_AGE_MS, Source
from ..sources.zenoh import ZenohOptions
from .common import CONVENTIONS, SOURCE_HELP, SOURCES_HELP, add_estimator_arguments, estimator_options, port, positive, stop_on_signals

STATUS_TTY_S = 0.25    # the status line is redrawn this often on a terminal
STATUS_PLAIN_S = 5.0   # and printed this often otherwise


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
        if stats.falling_behind():  # the machine, not the sensors (every frame has the newest samples): said first
            parts.insert(1, f"falling behind: {stats.overruns} overruns, {stats.skipped} ticks skipped")
        elif stats.overruns or stats.skipped:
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


def run_live(robot: Robot, source: str | Source, *, title: str = "snakesense", quiet: bool = False,
             open_browser: bool = False, out: TextIO | None = None,
             on_started: Callable[[Pipeline, Any], None] | None = None,
             banner: Callable[[], tuple[list[str], list[str]]] | None = None, **options: Any) -> LiveRun:
    """snakesense.live.live with what a person at the terminal sees: the banner (the viewer's
    address), the status line, the source-ended note and the summary, stopped by SIGINT/SIGTERM.
    banner: more lines of the banner once started, (addresses shown even when quiet, notes) (the
    Foxglove server, Zenoh, MCAP: snakesense.live.extras). options: those of ``live`` (rate_hz,
    record, port, serve, seconds, ...)."""
    out = out if out is not None else sys.stderr

    def started(pipeline: Pipeline, server: Any) -> None:
        addresses, notes = banner() if banner is not None else ([], [])
        _banner(out, title, robot, pipeline.source, options.get("rate_hz", DEFAULT_RATE_HZ), server, pipeline, quiet,
                addresses, notes)
        if server is not None and open_browser:
            _open_browser(out, title, server.url)
        if not quiet:
            pipeline.outputs.append(StatusLine(pipeline, out, server))
        if on_started is not None:
            on_started(pipeline, server)

    def source_ended(pipeline: Pipeline, server: Any) -> None:
        _status_close(pipeline)
        if not quiet:
            print(f"{title}: the source has ended; the last frame stays on show at {server.base_url} until Ctrl-C",
                  file=out, flush=True)

    with stop_on_signals() as stop:
        result = live(robot, source, stop=stop, on_started=started, on_source_ended=source_ended, **options)
    if not quiet:
        _summary(out, title, result.pipeline, result.recording)
    return result


def _open_browser(out: TextIO, title: str, url: str) -> None:
    """--open: the viewer in the default browser, or say why not and where to point one (also
    with --quiet: the user asked for it). webbrowser.open returns False when it finds no
    browser (a headless machine, no DISPLAY) and raises when the one it found fails."""
    try:
        opened = webbrowser.open(url)
        why = "no browser found on this machine (no display?)"
    except Exception as e:  # noqa: BLE001 - webbrowser.Error, OSError of a browser that fails to start, ...
        opened, why = False, f"the browser did not start: {e}"
    if not opened:
        out.write(f"{title}: --open: {why}; open {url} in a browser yourself\n")
        out.flush()


def _status_close(pipeline: Pipeline) -> None:
    for o in pipeline.outputs:
        if isinstance(o, StatusLine):
            o.close()
            pipeline.outputs.remove(o)
            return


def _banner(out: TextIO, title: str, robot: Robot, source: Source, rate_hz: float, server: Any,
            pipeline: Pipeline, quiet: bool, addresses: list[str] = (), notes: list[str] = ()) -> None:
    if quiet and server is None and not addresses:
        return
    lines = []
    if not quiet:
        lengths = sorted(set(robot.d1_mm + robot.d2_mm))
        length_text = f"d1 = d2 = {lengths[0]:g} mm" if len(lengths) == 1 else "per-module lengths"
        lines.append(f"{title}: robot {robot.name} ({robot.modules} modules, {length_text}), source "
                     f"{source.uri}, {rate_hz:g} Hz")
        if pipeline.recorder is not None:
            lines.append(f"{title}: recording to {pipeline.recorder.directory}/angles.csv and shape.csv")
        lines += [f"{title}: {note}" for note in notes]
    if server is not None:
        lines.append(f"{title}: serving the viewer at {server.url}")  # printed even with --quiet: the address
        if server.host in ("0.0.0.0", "::", ""):
            import socket

            lines.append(f"{title}: from other machines: http://{socket.gethostname()}:{server.port}/"
                         f"?token={server.token}")
        if server.token:
            lines.append(f"{title}: a token is required on {server.host}; it is in the address above "
                         f"(or send Authorization: Bearer {server.token})")
    lines += [f"{title}: {address}" for address in addresses]  # printed even with --quiet, like the viewer's
    if not quiet:
        lines.append(f"{title}: Ctrl-C to stop")
    out.write("\n".join(lines) + "\n")
    out.flush()


def _summary(out: TextIO, title: str, pipeline: Pipeline, recording: Any) -> None:
    s = pipeline.stats
    p50, p99 = s.latency_ms.percentiles()
    rate = s.mean_rate_hz()
    counts = f"{s.overruns} overruns, {s.skipped} ticks skipped"
    behind = f"falling behind: {counts}" if s.fell_behind() else counts if s.overruns or s.skipped else "no overruns"
    text = (f"{title}: {s.frames} frames in {s.seconds:.1f} s ({_fmt(rate, '.1f')} Hz; {s.ended}), latency p50 "
            f"{_fmt(p50, '.2f')} p99 {_fmt(p99, '.2f')} ms, {behind}, {s.degraded} degraded frames")
    if recording is not None:
        text += f"; recorded {recording.rows} rows to {recording.directory}"
        if recording.skipped_missing:
            text += f" ({recording.skipped_missing} frames before every sensor was heard not recorded)"
    text += _faults(pipeline)
    print(text, file=out, flush=True)


# source counters of normal traffic (all else counts a fault): CAN frames, samples, WT901 packets, bytes,
# packets of types not used (time, magnetic field), Zenoh batches and publishers seen
_TOTALS = ("frames", "samples", "packets", "bytes_read", "other_packets", "witmotion_other", "batches",
           "publisher_seen")


def _faults(pipeline: Pipeline) -> str:
    """What went wrong in the run, if anything: the source's counters of faults that are not 0
    (can.md#faults-and-health) and the sensors' counter drops and node restarts."""
    parts = [f"{k} {v}" for k, v in pipeline.source.counters.items() if v and k not in _TOTALS]
    last = pipeline.last
    for s in last.frame.sensors if last is not None else ():
        parts += [f"P{s.platform} {name} {n}" for name, n in (("drops", s.drops), ("restarts", s.restarts)) if n]
    return "; faults: " + ", ".join(parts) if parts else ""



def add_live_options(p: argparse.ArgumentParser, *, demo: bool) -> None:
    p.add_argument("--rate", type=positive, default=DEFAULT_RATE_HZ, metavar="HZ",
                   help=f"frame rate (default {DEFAULT_RATE_HZ:g} Hz)")
    p.add_argument("--max-age-ms", type=positive, default=DEFAULT_MAX_AGE_MS, metavar="MS",
                   help=f"a sensor is stale after MS without an orientation (default {DEFAULT_MAX_AGE_MS:g})")
    if not demo:
        p.add_argument("--calibration", metavar="FILE", help="calibration file (snakesense calibrate): the "
                       "sensors' measured mountings; one made for another robot is an error")
        add_estimator_arguments(p)
    p.add_argument("--record", metavar="DIR", help="write DIR/angles.csv and DIR/shape.csv as the run goes "
                   "(complete after any stop; the files must not exist)")
    p.add_argument("--host", default=DEFAULT_HOST, help=f"address to serve on (default {DEFAULT_HOST}; any other "
                   "address requires the token printed at start)")
    p.add_argument("--port", type=port, default=DEFAULT_PORT, help=f"port (default {DEFAULT_PORT}; 0: a free port)")
    p.add_argument("--no-server", action="store_true", help="no API and no viewer")
    p.add_argument("--open", action="store_true", help="open the viewer in the browser")
    p.add_argument("--seconds", type=positive, metavar="S", help="stop after S seconds")
    if not demo:
        p.add_argument("--fast", action="store_true", help="replay: sources: as fast as possible")
    p.add_argument("--quiet", action="store_true", help="no status line and no summary (the address is printed)")
    if not demo:
        add_network_options(p)


def add_network_options(p: argparse.ArgumentParser) -> None:
    """--publish, --zenoh-*, --foxglove and --mcap (docs/distributed.md)."""
    g = p.add_argument_group("several machines, Foxglove and MCAP (docs/distributed.md)")
    g.add_argument("--publish", choices=PUBLISHERS, help="put every frame, the raw samples and health on the "
                   "network: zenoh: keys snakesense/ROBOT/shape, /samples, /status and a liveliness token")
    add_zenoh_options(g)
    g.add_argument("--foxglove", type=port, nargs="?", const=8765, metavar="PORT", help="serve /tf, the URDF, "
                   "the frames and samples live to the Foxglove app (foxglove-sdk's WebSocket server; default "
                   "port 8765)")
    g.add_argument("--foxglove-host", default=DEFAULT_HOST, metavar="ADDR",
                   help=f"address of the Foxglove server (default {DEFAULT_HOST})")
    g.add_argument("--mcap", action="store_true", help="with --record DIR: also write DIR/run.mcap (Foxglove's "
                   "schemas: /tf, /robot_description, /snakesense/shape, /snakesense/samples)")


def add_zenoh_options(p: Any) -> None:
    p.add_argument("--zenoh-config", metavar="FILE", help="Zenoh's own JSON5 configuration (default: Zenoh's "
                   "defaults: peer mode, multicast scouting)")
    p.add_argument("--zenoh-connect", action="append", default=[], metavar="ENDPOINT",
                   help="connect to ENDPOINT, e.g. tcp/192.168.1.10:7447 (repeatable)")
    p.add_argument("--zenoh-listen", action="append", default=[], metavar="ENDPOINT",
                   help="listen on ENDPOINT, e.g. tcp/0.0.0.0:7447 (repeatable)")


def zenoh_options(args: argparse.Namespace) -> ZenohOptions:
    return ZenohOptions(args.zenoh_config, tuple(args.zenoh_connect), tuple(args.zenoh_listen))


def run(args: argparse.Namespace) -> int:
    robot = Robot.from_toml(args.robot)
    if args.calibration is not None:  # before anything is opened
        robot.with_calibration(args.calibration)
    extras = setup_extras(robot, args.source, publish=args.publish, zenoh=zenoh_options(args),
                          foxglove_port=args.foxglove, foxglove_host=args.foxglove_host, record=args.record,
                          mcap=args.mcap, rate_hz=args.rate, max_age_ms=args.max_age_ms, fast=args.fast)
    try:
        run_live(robot, extras.source, rate_hz=args.rate, max_age_ms=args.max_age_ms, estimator=args.estimator,
                 estimator_options=estimator_options(args),
                 calibration=args.calibration, record=args.record, host=args.host, port=args.port,
                 serve=not args.no_server, open_browser=args.open, seconds=args.seconds, fast=args.fast,
                 quiet=args.quiet, outputs=extras.outputs, on_started=extras.started, banner=extras.banner)
    finally:
        extras.close()
    return 0


def register(subparsers: Any) -> None:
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
    p.add_argument("--source", required=True, metavar="SRC", help=SOURCE_HELP)
    add_live_options(p, demo=False)
    p.set_defaults(func=run)
