"""MCAP files (https://mcap.dev) for Foxglove and for snakesense's own replay: written with foxglove-sdk
(its MCAP writer and Foxglove's schemas; the channels of snakesense.io.foxglove), read with the
``mcap`` library. Format and channels: docs/formats.md#mcap.

Besides the channels, a file holds the robot: metadata ``snakesense`` (``robot``: the /api/robot JSON,
``frame_schema``: the frame document's version) and the attachment ``robot.urdf`` (the URDF of
snakesense.model.urdf, for Pinocchio, RViz...). Log times are the frames' and samples' t_s (the
source's clock) in ns.

    write_angles_mcap(path, robot, t_s, euler_deg)    an angles table -> samples, shape and /tf
    McapLog(robot, path_or_file)                      the streaming writer (recordings, shape files)
    mcap_sample_batches(path)                         the raw sample batches back, exactly
    mcap_frames(path), mcap_metadata(path)            the frame documents, the robot
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from typing import IO, Any, Iterator

import numpy as np

from ..model import Robot, Sensor, Shape
from .atomic import atomic_output
from .foxglove import SAMPLES_ENCODING, SAMPLES_TOPIC, SHAPE_TOPIC, FoxgloveChannels, chain_transforms, time_ns
from .framejson import FRAME_VERSION, FrameEncoder
from .samples import SampleBatch, decode_samples, encode_samples

MCAP_SUFFIX = ".mcap"
PROFILE = ""  # no ROS profile: Foxglove's own schemas
EULER = "euler"


class McapError(ValueError):
    """An MCAP file snakesense cannot read (the message names the file)."""


class McapTruncated(McapError):
    """An MCAP file cut short (no footer: a copy cut off, a writer killed): raised after every
    message of its complete chunks was given."""


MAGIC = b"\x89MCAP0\r\n"  # an MCAP file begins and ends with it


class _Row:
    """A Sample-like record of one sensor's angles in one frame (for encode_samples)."""

    __slots__ = ("t_s", "platform", "kind", "values", "counter", "status")

    def __init__(self, t_s: float, platform: int, kind: str, values: tuple):
        self.t_s, self.platform, self.kind, self.values, self.counter, self.status = t_s, platform, kind, values, None, 0


class McapLog:
    """An MCAP file being written: the channels of snakesense.io.foxglove plus the robot (module docstring).

    ``target``: a path (must not exist) or a binary file open for writing (seekable). ``write_samples``
    takes one batch of samples (objects with Sample's fields), ``write_frame`` one frame's document and
    Shape, ``write_table`` whole tables at once. ``close`` finishes the file (also on leaving a with).
    """

    def __init__(self, robot: Robot, target: str | Path | IO[bytes], *, rate_hz: float = 100.0,
                 max_age_ms: float = 50.0):
        import foxglove
        from foxglove.mcap import MCAPCompression, MCAPWriteOptions

        from .framejson import FRAME_SCHEMA_NAME

        self.robot = robot
        self.frames = 0
        self.batches = 0
        self._encoder = FrameEncoder(robot.modules)
        self._seq = 0
        self._context = foxglove.Context()
        self.channels = FoxgloveChannels(robot, self._context)
        if isinstance(target, (str, Path)) and Path(target).exists():
            raise FileExistsError(17, "the MCAP file exists", str(target))
        metadata = {"robot": json.dumps(robot_fields(robot)), "rate_hz": repr(rate_hz), "max_age_ms": repr(max_age_ms),
                    "frame_schema": f"{FRAME_SCHEMA_NAME}/{FRAME_VERSION}"}
        urdf = robot.to_urdf().encode()  # both made before the file is: nothing half-written if they fail
        options = MCAPWriteOptions(compression=MCAPCompression.Zstd, profile=PROFILE, compression_threads=0)
        self._writer = foxglove.open_mcap(target if not isinstance(target, Path) else str(target),
                                          context=self._context, writer_options=options)
        self._writer.write_metadata("snakesense", metadata)
        now = time.time_ns()
        self._writer.attach(log_time=now, create_time=now, name="robot.urdf", media_type="application/xml", data=urdf)
        self._described = False

    def _describe(self, log_time_ns: int) -> None:
        if not self._described:
            self._described = True
            self.channels.log_robot_description(log_time_ns)

    def write_samples(self, samples: list[Any], t_s: float | None = None) -> None:
        """One batch of raw samples, logged at ``t_s`` (default: its last sample's time)."""
        if not samples:
            return
        t = samples[-1].t_s if t_s is None else t_s
        ns = time_ns(t)
        self._describe(ns)
        self.channels.log_samples(encode_samples(samples, self._seq, sent_s=t), ns)
        self._seq += 1
        self.batches += 1

    def write_frame(self, t_s: float, frame_json: bytes, shape: Shape) -> None:
        ns = time_ns(t_s)
        self._describe(ns)
        self.channels.log_frame(t_s, frame_json, shape, ns)
        self.frames += 1

    def write_table(self, t_s: np.ndarray, angles: np.ndarray | None, shape: Shape | None,
                    kind: str = EULER, health: Any = None) -> None:
        """Frames of a table: angles (T, n+1, 3 or 4) as one sample batch per frame and/or their batch
        Shape as frame documents (sensors "ok", ages 0, latency null) and /tf; with ``health`` (the chain
        estimator's ChainHealth of the T frames) the documents have its fields as in /api/frame."""
        b = self.robot.sensor_count
        ages, state = np.zeros(b), ("ok",) * b
        single = self.robot.empty_shape()
        if shape is not None:
            tf_t, tf_q = chain_transforms(shape)
        for k, t in enumerate(np.asarray(t_s, dtype=np.float64).tolist()):
            if angles is not None:
                self.write_samples([_Row(t, i, kind, tuple(a)) for i, a in enumerate(angles[k].tolist())], t)
            if shape is not None:
                single.buffer[:] = _frame_buffer(shape, k)
                doc = self._encoder.encode_parts(t, self.frames, single, ages, state, float("nan"), False,
                                                 health=None if health is None else _FrameHealth(health, k))
                ns = time_ns(t)
                self._describe(ns)
                self.channels.log_frame_transforms(t, doc, tf_t[k], tf_q[k], ns)
                self.frames += 1

    def close(self) -> None:
        if self._writer is not None:
            writer, self._writer = self._writer, None
            writer.close()

    def __enter__(self) -> "McapLog":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


class _FrameHealth:
    """Frame k of a batch ChainHealth, with the fields a frame document takes (FrameEncoder.encode_parts)."""

    __slots__ = ("iterations", "converged", "cost", "at_limit_count", "distrusted", "unobservable",
                 "heading_residual_deg")

    def __init__(self, health: Any, k: int):
        for name in self.__slots__:
            setattr(self, name, getattr(health, name)[k])


def _frame_buffer(shape: Shape, k: int) -> np.ndarray:
    """The one-frame Shape buffer of frame k of a batch Shape (the same layout, frame by frame)."""
    return np.concatenate([shape.joint_deg[k].reshape(-1), shape.twist_deg[k], shape.xyz_mm[k].reshape(-1),
                           shape.p0_from_body[k].reshape(-1), shape.rpy_deg[k].reshape(-1)])


def robot_fields(robot: Robot) -> dict:
    """The Robot's constructor arguments as JSON-able data (``robot_from_fields`` gives it back): its parts
    (tool, geometry, the estimator's settings: dataclasses) as objects, the sensors as a list of them."""
    out = {}
    for f in dataclasses.fields(robot):
        if f.init:
            value = getattr(robot, f.name)
            if dataclasses.is_dataclass(value):
                value = dataclasses.asdict(value)
            elif f.name == "sensors":
                value = [dataclasses.asdict(s) for s in value]
            out[f.name] = value
    return out


def robot_from_fields(data: dict) -> Robot:
    """The Robot of ``robot_fields``; ValueError if the data are not one."""
    try:
        kwargs = dict(data)
        for f in dataclasses.fields(Robot):  # the parts: their classes are the fields' default factories
            factory = f.default_factory
            if isinstance(kwargs.get(f.name), dict) and isinstance(factory, type) and dataclasses.is_dataclass(factory):
                kwargs[f.name] = factory(**kwargs[f.name])
        kwargs["sensors"] = tuple(Sensor(**s) for s in kwargs.get("sensors", ()))
        return Robot(**kwargs)
    except (KeyError, TypeError, AttributeError) as e:
        raise ValueError(f"not a robot description: {e}") from None


def write_angles_mcap(path: str | Path, robot: Robot, t_s: np.ndarray, euler_deg: np.ndarray, *,
                      shape: bool = True) -> None:
    """An angles table (t_s (T,), euler_deg (T, n+1, 3)) as an MCAP file, written atomically: the angles
    as samples and, with ``shape``, the robot's shape of every row (/snakesense/shape, /tf)."""
    euler_deg = np.ascontiguousarray(euler_deg, dtype=np.float64)
    computed = robot.shape(euler_deg) if shape and len(euler_deg) else None
    with atomic_output(path) as f, McapLog(robot, f) as log:
        log.write_table(t_s, euler_deg, computed)


# ---- reading ----

def _reader(f: IO[bytes], path: Path) -> Any:
    from mcap.reader import make_reader

    try:
        return make_reader(f)
    except Exception as e:  # noqa: BLE001 - the mcap library's errors vary by fault
        raise McapError(f"{path}: not an MCAP file: {e}") from None


def _messages(path: str | Path, topics: list[str]) -> Iterator[tuple[Any, Any]]:
    """The messages of ``topics``; a file without its end (cut short) is read as a stream up to the
    cut, which raises McapTruncated."""
    path = Path(path)
    with open(path, "rb") as f:
        head = f.read(len(MAGIC))
        f.seek(-min(len(MAGIC), f.seek(0, 2)), 2)
        whole = f.read(len(MAGIC)) == MAGIC
        f.seek(0)
        if head == MAGIC and not whole:
            yield from _streamed_messages(f, path, topics)
            return
        try:
            for _, channel, message in _reader(f, path).iter_messages(topics=topics, log_time_order=False):
                yield channel, message
        except McapError:
            raise
        except Exception as e:  # noqa: BLE001 - a corrupt file
            raise McapError(f"{path}: unreadable MCAP: {e}") from None


def _streamed_messages(f: IO[bytes], path: Path, topics: list[str]) -> Iterator[tuple[Any, Any]]:
    from mcap.reader import NonSeekingReader

    why = "it has no footer"
    try:
        for _, channel, message in NonSeekingReader(f).iter_messages(topics=topics, log_time_order=False):
            yield channel, message
    except Exception as e:  # noqa: BLE001 - the record at the cut: EndOfFile, struct.error, ...
        why = f"it ends inside a record ({type(e).__name__}{': ' if str(e) else ''}{e})"
    raise McapTruncated(f"{path}: the file is cut short: {why}")


def mcap_sample_batches(path: str | Path) -> Iterator[SampleBatch]:
    """The /snakesense/samples batches of a file in the order written (exactly what was given)."""
    for channel, message in _messages(path, [SAMPLES_TOPIC]):
        if channel.message_encoding != SAMPLES_ENCODING:
            raise McapError(f"{path}: channel {SAMPLES_TOPIC} has encoding {channel.message_encoding!r}, "
                            f"expected {SAMPLES_ENCODING!r}")
        yield decode_samples(message.data)


def mcap_frames(path: str | Path) -> Iterator[dict]:
    """The frame documents of /snakesense/shape, in the order written."""
    for _, message in _messages(path, [SHAPE_TOPIC]):
        yield json.loads(message.data)


def mcap_metadata(path: str | Path) -> dict:
    """The ``snakesense`` metadata of a file (``robot``: the Robot); {} if it has none."""
    path = Path(path)
    with open(path, "rb") as f:
        try:
            for record in _reader(f, path).iter_metadata():
                if record.name == "snakesense":
                    out = dict(record.metadata)
                    if "robot" in out:
                        out["robot"] = robot_from_fields(json.loads(out["robot"]))
                    return out
        except McapError:
            raise
        except Exception as e:  # noqa: BLE001
            raise McapError(f"{path}: unreadable MCAP: {e}") from None
    return {}
