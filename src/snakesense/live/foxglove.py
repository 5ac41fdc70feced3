"""Foxglove in a live run: ``run --foxglove [PORT]`` serves the channels of snakesense.io.foxglove
(/tf, /robot_description, /snakesense/shape, /snakesense/samples) through foxglove-sdk's WebSocket
server, and ``run --record DIR --mcap`` logs the same to DIR/run.mcap. Both are background outputs
(snakesense.live.background): the pipeline's thread only queues.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from ..io.foxglove import ROBOT_DESCRIPTION_TOPIC, FoxgloveChannels, time_ns
from ..io.framejson import FrameEncoder
from ..io.mcap import McapLog
from ..model import Robot
from .background import BackgroundOutput, FrameCopy

DESCRIPTION_PERIOD_S = 2.0  # /robot_description is logged again this often (live clients join at any time)


class McapRecording(BackgroundOutput):
    """DIR/run.mcap of a recording (snakesense.io.mcap), written as the run goes; complete after a clean
    stop (a kill leaves a file without its summary, which the mcap tools can recover)."""

    def __init__(self, robot: Robot, path: str | Path, queue_size: int = 8192):
        super().__init__(robot, "snakesense-mcap", queue_size)
        self.path = Path(path)
        self.log = McapLog(robot, self.path)
        self._encoder = FrameEncoder(robot.modules)
        self.start()

    def handle_samples(self, samples: list, clock_offset_s: float) -> None:
        self.log.write_samples(samples)

    def handle_frame(self, f: FrameCopy) -> None:
        self.log.write_frame(f.t_s, f.encode(self._encoder), f.shape)

    def finish(self) -> None:
        self.log.close()


class FoxgloveLive(BackgroundOutput):
    """foxglove-sdk's WebSocket server with the robot's channels (module docstring). Messages are logged at
    the wall-clock time they are sent (the Foxglove app's live clock); /tf is stamped the same."""

    def __init__(self, robot: Robot, *, host: str = "127.0.0.1", port: int = 8765, queue_size: int = 256):
        import foxglove

        super().__init__(robot, "snakesense-foxglove", queue_size)
        self.context = foxglove.Context()
        self.channels = FoxgloveChannels(robot, self.context)
        self._encoder = FrameEncoder(robot.modules)
        self._next_description = 0.0
        self.frames_sent = 0
        channels = self.channels

        class Listener:
            def on_subscribe(self, client: Any, channel: Any) -> None:  # a new viewer gets the robot at once
                if channel.topic == ROBOT_DESCRIPTION_TOPIC:
                    channels.log_robot_description()

        try:
            self.server = foxglove.start_server(name=f"snakesense {robot.name}", host=host, port=port,
                                                context=self.context, server_listener=Listener())
        except Exception as e:  # noqa: BLE001 - the SDK's error for a port in use
            raise OSError(98, f"cannot serve Foxglove on {host}:{port}: {e}") from None
        self.port = self.server.port
        self.host = host
        self.start()

    @property
    def url(self) -> str:
        return f"ws://{host_for_url(self.host)}:{self.port}"

    def handle_samples(self, samples: list, clock_offset_s: float) -> None:
        from ..io.samples import encode_samples

        self.channels.log_samples(encode_samples(samples, 0, sent_s=samples[-1].t_s))

    def handle_frame(self, f: FrameCopy) -> None:
        now = time.time()
        doc = f.encode(self._encoder)
        self.channels.log_frame(now, doc, f.shape, time_ns(now))
        self.frames_sent += 1

    def tick(self, now_s: float) -> None:
        if now_s >= self._next_description:
            self._next_description = now_s + DESCRIPTION_PERIOD_S
            self.channels.log_robot_description()

    def finish(self) -> None:
        self.server.stop()


def host_for_url(host: str) -> str:
    return f"[{host}]" if ":" in host and not host.startswith("[") else host
