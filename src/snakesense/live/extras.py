"""The optional outputs of a live run, set up together for ``snakesense run``: publishing on Zenoh
(``--publish zenoh``), reading a remote robot (``--source zenoh:ROBOT``), the robots on the network
for /api/robots, the Foxglove WebSocket server (``--foxglove``) and the MCAP log of a recording
(``--record DIR --mcap``). They see the raw samples through a TappedSource and the frames as
pipeline outputs; all do their work in their own threads.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..model import Robot
from ..sources import Source, open_source
from ..sources.tap import TappedSource
from ..sources.zenoh import ZenohOptions

PUBLISHERS = ("zenoh",)


@dataclass
class Extras:
    """What ``setup_extras`` made: the source to run (maybe tapped), the outputs to add, and the
    hook for ``live``'s on_started. ``close`` closes what was opened here (idempotent)."""

    source: str | Source
    outputs: list[Any] = field(default_factory=list)
    directory: Any = None
    publisher: Any = None
    foxglove: Any = None
    mcap: Any = None
    zenoh: ZenohOptions = field(default_factory=ZenohOptions)
    reads_zenoh: bool = False

    def started(self, pipeline: Any, server: Any) -> None:
        from .session import pipeline_status

        if self.publisher is not None:
            self.publisher.status = lambda: pipeline_status(pipeline, pipeline.source)
        if server is not None and self.directory is not None:
            server.robots = self.directory.robots

    def banner(self) -> tuple[list[str], list[str]]:
        """What the run's banner says of these outputs: (addresses, printed even when quiet; notes)."""
        addresses, notes = [], []
        if self.foxglove is not None:
            addresses.append(f"serving Foxglove at {self.foxglove.url} (Foxglove: Open connection -> "
                             "Foxglove WebSocket)")
        if self.publisher is not None:
            notes.append(f"publishing on Zenoh: snakesense/{self.publisher.name}/shape, /samples, /status"
                         f"{_endpoints(self.zenoh)}")
        if self.reads_zenoh:
            notes.append(f"reading the samples of {self.source.uri} on Zenoh{_endpoints(self.zenoh)}")
        if self.mcap is not None:
            notes.append(f"recording to {self.mcap.path} too (MCAP: open it in Foxglove)")
        return addresses, notes

    def close(self) -> None:
        errors = []
        for thing in self.outputs + [self.directory]:
            if thing is None:
                continue
            try:
                thing.close()
            except Exception as e:  # noqa: BLE001 - close all, report the first
                errors.append(e)
        self.directory = None
        if errors:
            raise errors[0]


def _endpoints(options: ZenohOptions) -> str:
    """The session's configuration as the banner says it: " (listen ..., connect ..., config FILE)"."""
    parts = [f"listen {' '.join(options.listen)}"] if options.listen else []
    parts += [f"connect {' '.join(options.connect)}"] if options.connect else []
    parts += [f"config {options.config_file}"] if options.config_file else []
    return f" ({', '.join(parts) or 'Zenoh defaults: peer mode, multicast scouting'})"


def setup_extras(robot: Robot, source: str | Source, *, publish: str | None = None,
                 zenoh: ZenohOptions | None = None, foxglove_port: int | None = None,
                 foxglove_host: str = "127.0.0.1", record: str | None = None, mcap: bool = False,
                 rate_hz: float = 100.0, max_age_ms: float = 50.0, fast: bool = False) -> Extras:
    """Open the run's extra outputs (module docstring); ``source`` is opened here when one needs its samples."""
    zenoh = zenoh or ZenohOptions()
    if publish is not None and publish not in PUBLISHERS:
        raise ValueError(f"--publish {publish!r}: unknown; available: {', '.join(PUBLISHERS)}")
    if mcap and record is None:
        raise ValueError("--mcap writes DIR/run.mcap of a recording: give --record DIR")
    for name in ("run.mcap", "angles.csv", "shape.csv") if mcap else ():  # before run.mcap is begun
        if (Path(record) / name).exists():
            raise FileExistsError(17, "a recording is already there (choose another directory)",
                                  str(Path(record) / name))
    extras = Extras(source, zenoh=zenoh)
    try:
        if isinstance(source, str) and source.startswith("zenoh:"):
            extras.source = open_source(source, robot, fast=fast, zenoh=zenoh)
            extras.reads_zenoh = True
        uses_zenoh = publish == "zenoh" or (isinstance(source, str) and source.startswith("zenoh:"))
        if publish == "zenoh":
            from .zenoh import ZenohPublisher

            extras.publisher = ZenohPublisher(robot, zenoh, rate_hz=rate_hz, max_age_ms=max_age_ms)
            extras.outputs.append(extras.publisher)
        if mcap:
            from .foxglove import McapRecording

            Path(record).mkdir(parents=True, exist_ok=True)
            extras.mcap = McapRecording(robot, Path(record) / "run.mcap")
            extras.outputs.append(extras.mcap)
        if foxglove_port is not None:
            from .foxglove import FoxgloveLive

            extras.foxglove = FoxgloveLive(robot, host=foxglove_host, port=foxglove_port)
            extras.outputs.append(extras.foxglove)
        if uses_zenoh:
            from .zenoh import RobotDirectory

            extras.directory = RobotDirectory(zenoh)
        if extras.outputs:
            src = extras.source
            if isinstance(src, str):
                src = open_source(src, robot, fast=fast)
            extras.source = TappedSource(src, extras.outputs)
    except BaseException:
        extras.close()
        if isinstance(extras.source, Source):
            extras.source.close()
        raise
    return extras
