"""Zenoh in a live run (key space and sessions: snakesense.sources.zenoh; docs/distributed.md):

- ``ZenohPublisher``: a pipeline output and sample tap that puts every frame on
  ``snakesense/ROBOT/shape`` (the /api/frame JSON), the raw samples on ``.../samples``, health on
  ``.../status``, answers ``.../robot`` with the /api/robot JSON and holds the liveliness token
  ``snakesense/ROBOT``; all from its own thread (snakesense.live.background), never the pipeline's.
- ``RobotDirectory``: the robots alive on the network (their liveliness tokens) with their latest
  status: GET /api/robots.
- ``remote_robot`` and ``RemoteShapes``: a remote robot's description and its frames, for
  ``snakesense view``.
"""

from __future__ import annotations

import json
import math
import struct
import threading
import time
from typing import Any, Callable

from ..io.framejson import FRAME_ENCODING, FrameEncoder
from ..io.samples import encode_samples
from ..model import Robot, Sensor, Tool
from ..sources.zenoh import (HEARTBEAT_S, SAMPLES_CACHE, ZenohOptions, check_robot_name, release_session,
                             robot_key, robot_name_of_key, shared_session)
from .background import BackgroundOutput, FrameCopy
from .server import API_VERSION, robot_description

STATUS_PERIOD_S = 1.0
_READY = struct.Struct("<d")  # the attachment of a frame (its result's ready time) and of a sample batch (when sent):
                              # the publisher's time.monotonic()


class ZenohPublisher(BackgroundOutput):
    """Publishes a robot on Zenoh (module docstring). ``status``: returns the pipeline's fields of the
    status document (snakesense.live.session.pipeline_status), set once the pipeline exists."""

    def __init__(self, robot: Robot, options: ZenohOptions | None = None, *, rate_hz: float = 100.0,
                 max_age_ms: float = 50.0, queue_size: int = 256):
        from zenoh import CongestionControl, Encoding, ext

        super().__init__(robot, "snakesense-zenoh", queue_size)
        self.name = check_robot_name(robot.name)
        self.options = options or ZenohOptions()
        self.status: Callable[[], dict] | None = None
        self.state = "running"
        self.frames_published = 0
        self.batches_published = 0
        self.samples_published = 0
        self.bytes_published = 0
        self._encoder = FrameEncoder(robot.modules)
        self._frame_encoding = Encoding(FRAME_ENCODING)
        self._json = Encoding.APPLICATION_JSON
        self._rate_hz, self._max_age_ms = rate_hz, max_age_ms
        self.set_robot(robot)
        self._seq = 0
        self._next_status = 0.0
        self.session = shared_session(self.options)
        self._entities: list[Any] = []
        try:
            def advanced(leaf: str, encoding: Any, **kw: Any) -> Any:
                pub = ext.declare_advanced_publisher(self.session, robot_key(self.name, leaf), encoding=encoding,
                                                     express=True, publisher_detection=True, **kw)
                self._entities.append(pub)
                return pub

            self._shape = advanced("shape", self._frame_encoding, cache=ext.CacheConfig(1),
                                   congestion_control=CongestionControl.DROP)
            self._samples = advanced("samples", Encoding.APPLICATION_OCTET_STREAM,
                                     cache=ext.CacheConfig(SAMPLES_CACHE),
                                     sample_miss_detection=ext.MissDetectionConfig(heartbeat=HEARTBEAT_S,
                                                                                   sporadic_heartbeat=None),
                                     congestion_control=CongestionControl.DROP)  # a slow peer must not stall
            self._status = advanced("status", self._json, cache=ext.CacheConfig(1))
            self._entities.append(self.session.declare_queryable(robot_key(self.name, "robot"), self._on_query))
            self._entities.append(self.session.liveliness().declare_token(robot_key(self.name)))
        except BaseException:
            self._undeclare()
            raise
        self.start()

    def set_robot(self, robot: Robot) -> None:
        """The robot that .../robot answers with from now on (a live calibration's new mountings)."""
        self._robot_json = json.dumps(robot_description(robot, self._rate_hz, self._max_age_ms),
                                      separators=(",", ":")).encode()

    def _on_query(self, query: Any) -> None:
        query.reply(query.key_expr, self._robot_json, encoding=self._json)

    # ---- the worker ----

    def handle_frame(self, f: FrameCopy) -> None:
        data = f.encode(self._encoder)
        self._shape.put(data, attachment=_READY.pack(f.ready_s))
        self.frames_published += 1
        self.bytes_published += len(data)

    def handle_samples(self, samples: list, clock_offset_s: float) -> None:
        for k in range(0, len(samples), 0xFFFF):  # sent_s on the samples' clock: their age at sending is sent_s - t_s
            now = time.monotonic()
            data = encode_samples(samples[k:k + 0xFFFF], self._seq, sent_s=now + clock_offset_s)
            self._seq += 1
            self._samples.put(data, attachment=_READY.pack(now))
            self.batches_published += 1
            self.bytes_published += len(data)
        self.samples_published += len(samples)

    def handle_end(self) -> None:
        self._samples.put(encode_samples((), self._seq, sent_s=time.monotonic(), end=True))
        self._seq += 1
        self.state = "source ended"
        self._put_status()

    def tick(self, now_s: float) -> None:
        if now_s >= self._next_status:
            self._next_status = now_s + STATUS_PERIOD_S
            self._put_status()

    def status_document(self) -> dict:
        doc: dict[str, Any] = {"api_version": API_VERSION, "robot": self.name, "state": self.state,
                               "publisher": self.counters()}
        if self.status is not None:
            try:
                doc.update(self.status())
            except (RuntimeError, ValueError):  # figures read while the pipeline writes them: next time
                pass
        return doc

    def counters(self) -> dict:
        return {"frames_published": self.frames_published, "frames_dropped": self.frames_dropped,
                "batches_published": self.batches_published, "batches_dropped": self.batches_dropped,
                "samples_published": self.samples_published, "bytes_published": self.bytes_published}

    def _put_status(self) -> None:
        self._status.put(json.dumps(self.status_document(), separators=(",", ":"), allow_nan=False,
                                    default=_no_nan).encode())

    def finish(self) -> None:
        try:
            if self.state == "running":
                self.state = "stopped"
            if not self.session.is_closed():
                self._put_status()
        finally:
            self._undeclare()

    def _undeclare(self) -> None:
        entities, self._entities = self._entities, []
        for entity in reversed(entities):
            try:
                entity.undeclare()
            except Exception:  # noqa: BLE001 - closing: the session goes next
                pass
        if self.session is not None:
            release_session(self.session)
            self.session = None


def _no_nan(x: Any) -> Any:
    raise TypeError(f"not JSON: {x!r}")


# ---- who is on the network ----

class RobotDirectory:
    """The robots alive on the network (liveliness tokens snakesense/*) and their latest status."""

    def __init__(self, options: ZenohOptions | None = None):
        from zenoh import ext

        self.session = shared_session(options or ZenohOptions())
        self._alive: dict[str, float] = {}   # name -> time.monotonic() when it appeared
        self._status: dict[str, dict] = {}
        self._lock = threading.Lock()
        try:
            self._liveliness = self.session.liveliness().declare_subscriber("snakesense/*", self._on_token,
                                                                            history=True)
            self._status_sub = ext.declare_advanced_subscriber(
                self.session, "snakesense/*/status", self._on_status,
                history=ext.HistoryConfig(detect_late_publishers=True, max_samples=1))
        except BaseException:
            release_session(self.session)
            raise

    def _on_token(self, sample: Any) -> None:
        import zenoh

        name = robot_name_of_key(sample.key_expr)
        if name is None:
            return
        with self._lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self._alive.setdefault(name, time.monotonic())
            else:
                self._alive.pop(name, None)

    def _on_status(self, sample: Any) -> None:
        name = robot_name_of_key(sample.key_expr)
        try:
            doc = json.loads(sample.payload.to_bytes())
        except ValueError:
            return
        if name is not None and isinstance(doc, dict):
            with self._lock:
                self._status[name] = doc

    def names(self) -> list[str]:
        with self._lock:
            return sorted(self._alive)

    def robots(self) -> list[dict]:
        """The /api/robots list: name, key, seconds since it appeared, its latest status (or null)."""
        now = time.monotonic()
        with self._lock:
            return [{"name": name, "key": robot_key(name), "alive_s": round(now - t, 3),
                     "status": self._status.get(name)} for name, t in sorted(self._alive.items())]

    def close(self) -> None:
        for entity in (self._status_sub, self._liveliness):
            try:
                entity.undeclare()
            except Exception:  # noqa: BLE001
                pass
        release_session(self.session)


# ---- a remote robot, for snakesense view ----

def robot_from_description(doc: dict) -> Robot:
    """The Robot of an /api/robot document (docs/api.md)."""
    try:
        return Robot(modules=doc["modules"], d1_mm=doc["d1_mm"], d2_mm=doc["d2_mm"], joint_order=doc["joint_order"],
                     tool=Tool(tuple(doc["tool"]["xyz_mm"]), tuple(doc["tool"]["rpy_deg"])), name=doc["name"],
                     joint_limit_deg=doc["joint_limit_deg"],
                     sensors=tuple(Sensor(s["platform"], s["node"], s["port"], s["can_id"], tuple(s["rpy_deg"]))
                                   for s in doc["sensors"]))
    except (KeyError, TypeError) as e:
        raise ValueError(f"not a robot description (/api/robot document): {e!r}") from None


def remote_robot(session: Any, name: str, timeout_s: float = 5.0) -> tuple[Robot, dict]:
    """The Robot and /api/robot document that ``snakesense/NAME/robot`` answers; ValueError if none does."""
    for reply in session.get(robot_key(name, "robot"), timeout=timeout_s):
        if reply.ok is not None:
            try:
                doc = json.loads(reply.ok.payload.to_bytes())
            except ValueError:
                continue
            return robot_from_description(doc), doc
    raise ValueError(f"no answer from robot {name!r} on Zenoh within {timeout_s:g} s (is it publishing? "
                     f"query {robot_key(name, 'robot')})")


class RemoteShapes:
    """A remote robot's frames (``snakesense/NAME/shape``, newest first for a late joiner) and status,
    each handed to ``on_frame(data: bytes, latency_ms, arrival_s)`` in Zenoh's thread."""

    def __init__(self, session: Any, name: str, on_frame: Callable[[bytes, float, float], None]):
        from zenoh import ext

        self.frames = 0
        self.status: dict = {}
        self._on_frame = on_frame
        self._subs = [
            ext.declare_advanced_subscriber(session, robot_key(name, "shape"), self._frame,
                                            history=ext.HistoryConfig(detect_late_publishers=True, max_samples=1)),
            ext.declare_advanced_subscriber(session, robot_key(name, "status"), self._status,
                                            history=ext.HistoryConfig(detect_late_publishers=True, max_samples=1)),
        ]

    def _frame(self, sample: Any) -> None:
        data = sample.payload.to_bytes()
        self.frames += 1
        self._on_frame(data, _latency_ms(data), time.monotonic())

    def _status(self, sample: Any) -> None:
        try:
            doc = json.loads(sample.payload.to_bytes())
        except ValueError:
            return
        if isinstance(doc, dict):
            self.status = doc

    def close(self) -> None:
        for sub in self._subs:
            try:
                sub.undeclare()
            except Exception:  # noqa: BLE001
                pass


def _latency_ms(data: bytes) -> float:
    """The latency_ms field of a frame document (NaN if null or absent), without parsing the rest."""
    k = data.rfind(b'"latency_ms":')
    if k < 0:
        return math.nan
    end = data.find(b",", k)
    try:
        return float(data[k + 13:end])
    except ValueError:
        return math.nan


def view(name: str | None, options: ZenohOptions | None = None, *, host: str = "127.0.0.1", port: int = 8080,
         stop: threading.Event | None = None, seconds: float | None = None, wait_s: float = 10.0,
         on_started: Callable[[Any, str], None] | None = None) -> int:
    """Serve the viewer (snakesense.live.server) on a remote robot's frames until ``stop`` (or ``seconds``):
    ROBOT, or the only robot alive on the network (waiting up to ``wait_s`` for it to appear); the viewer's ``view``
    command (its robot picker, from /api/robots) shows another. Returns the frames shown."""
    from concurrent.futures import ThreadPoolExecutor

    from .server import Server

    stop = stop if stop is not None else threading.Event()
    options = options or ZenohOptions()
    directory = RobotDirectory(options)
    session = shared_session(options)
    server = None
    showing: dict[str, Any] = {"shapes": None, "frames": 0}
    switching = ThreadPoolExecutor(1, thread_name_prefix="snakesense-view")
    lock = threading.Lock()

    def show(robot_name: str, robot: Robot, doc: dict) -> None:
        with lock:
            if showing["shapes"] is not None:  # another robot than the one shown: the server switches too
                showing["shapes"].close()
                showing["frames"] += showing["shapes"].frames
                server.set_robot(robot, doc.get("rate_hz", 100.0), doc.get("max_age_ms", 50.0))
            showing["name"] = robot_name
            showing["shapes"] = RemoteShapes(session, robot_name, server.on_frame_json)

    def select(robot_name: str) -> dict:
        try:
            if robot_name != showing["name"]:
                show(robot_name, *remote_robot(session, check_robot_name(robot_name)))
        except ValueError as e:
            return {"ok": False, "error": str(e)}
        return {"ok": True, "robot": robot_name}

    try:
        deadline = time.monotonic() + wait_s  # for the robot (or any, without a name) to appear
        while (name not in directory.names() if name is not None else not directory.names()) \
                and time.monotonic() < deadline and not stop.is_set():
            time.sleep(0.05)
        if name is None:
            names = directory.names()
            if len(names) != 1:
                raise ValueError("no robot is publishing on the network (liveliness snakesense/*)" if not names else
                                 f"several robots are publishing: {', '.join(names)}; name one")
            name = names[0]
        robot, doc = remote_robot(session, check_robot_name(name))
        showing["name"] = name
        server = Server(robot, host=host, port=port, rate_hz=doc.get("rate_hz", 100.0),
                        max_age_ms=doc.get("max_age_ms", 50.0), robots=directory.robots,
                        select_robot=lambda robot_name: switching.submit(select, robot_name),
                        status=lambda: {"source": f"zenoh:{showing['name']}",
                                        "remote": getattr(showing["shapes"], "status", None)})
        server.start()
        show(name, robot, doc)
        if on_started is not None:
            on_started(server, name)
        stop.wait(seconds)
        return showing["frames"] + showing["shapes"].frames
    finally:
        switching.shutdown(wait=True, cancel_futures=True)
        if showing["shapes"] is not None:
            showing["shapes"].close()
        if server is not None:
            server.close()
        release_session(session)
        directory.close()
