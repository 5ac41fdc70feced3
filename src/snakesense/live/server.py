"""The HTTP and WebSocket server of ``snakesense run``: the API of docs/api.md and the viewer.

The server runs an asyncio loop (aiohttp) in its own thread, next to the pipeline in the
main thread. The pipeline hands each Result to ``Server.on_result``; that serialises the
frame once per encoding in use, in the pipeline's thread: JSON while a JSON client is connected,
the binary frame of io/framebin.py (``/ws?encoding=binary``, the viewer's) while a binary one is,
and the binary frame alone when there is none (a few microseconds, against tens for the JSON); it
passes the bytes to the loop, which sends the same bytes to every WebSocket client of that
encoding. /api/frame's JSON is made from the binary frame when asked for (byte for byte the JSON
of the frame), once per frame. A client that cannot keep up gets the newest frame when it is
ready again: frames in between are dropped (counted), never queued.

Security: on a loopback bind (127.0.0.0/8, ::1, localhost) no token is needed, but the
Host header must name a loopback address (no DNS rebinding). On any other bind, or when a
token is given, every request (page, API, WebSocket) needs it: ``?token=``, a header
``Authorization: Bearer TOKEN`` or the cookie the page gets when loaded with ``?token=``.
A WebSocket whose Origin header does not match its Host is refused.
"""

from __future__ import annotations

import asyncio
import ipaddress
import json
import math
import secrets
import threading
import time
from concurrent.futures import Future
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable
from urllib.parse import urlsplit

from aiohttp import WSCloseCode, WSMsgType, web

from ..io.framebin import FrameBinaryEncoder, binary_from_json, json_from_binary, paused_binary
from ..io.framejson import FrameEncoder, encode_frame, frame_message, paused_copy  # noqa: F401 - the API's frame
from ..model import Robot
from .pipeline import Result, Window

API_VERSION = 1
STATIC_DIR = Path(__file__).resolve().parent / "static"
COMMANDS = ("pause", "resume", "record", "calibrate", "view")
ENCODINGS = ("json", "binary")  # of /ws frames: ?encoding=, JSON text messages by default
SELECT_TIMEOUT_S = 10.0  # view: asking the other robot for its description, on Zenoh
CONTROL_TIMEOUT_S = 5.0  # a calibration is given its seconds on top of this
MAX_QUEUED_REPLIES = 64  # a client that sends commands and reads no replies is disconnected


# ---- JSON documents ----

def robot_description(robot: Robot, rate_hz: float, max_age_ms: float) -> dict:
    """The /api/robot document."""
    return {
        "api_version": API_VERSION,
        "name": robot.name,
        "modules": robot.modules,
        "d1_mm": list(robot.d1_mm),
        "d2_mm": list(robot.d2_mm),
        "joint_order": robot.joint_order,
        "joint_limit_deg": robot.joint_limit_deg,
        "tool": {"xyz_mm": list(robot.tool.xyz_mm), "rpy_deg": list(robot.tool.rpy_deg)},
        "sensors": [{"platform": s.platform, "node": s.node, "port": s.port, "can_id": s.can_id,
                     "rpy_deg": list(s.rpy_deg)} for s in robot.sensors],
        "rate_hz": rate_hz,
        "max_age_ms": max_age_ms,
    }


def _encode(obj: Any) -> bytes:
    return json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()


def _finite_or_none(x: float) -> float | None:
    return None if x != x or x in (math.inf, -math.inf) else round(x, 4)


# ---- addresses ----

def is_loopback(host: str) -> bool:
    """True for localhost and loopback addresses (127.0.0.0/8, ::1), with or without brackets."""
    host = host.strip().strip("[]").lower()
    if host == "localhost" or host.endswith(".localhost"):
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _url_host(host: str) -> str:
    if host in ("", "0.0.0.0", "::"):
        return "127.0.0.1" if host != "::" else "[::1]"
    return f"[{host}]" if ":" in host and not host.startswith("[") else host


def _host_name(host_header: str) -> str:
    """The name part of a Host header ("[::1]:8080" -> "::1", "a:80" -> "a")."""
    if host_header.startswith("["):
        return host_header[1:].partition("]")[0]
    return host_header.rpartition(":")[0] if host_header.count(":") == 1 else host_header


# ---- the server ----

@dataclass(slots=True)
class _Item:
    """A frame for the clients: its JSON, its binary frame or both (the loop makes the other from one
    when it is needed, once: Server._json_of, _binary_of)."""
    data: bytes | None  # the JSON bytes sent to every JSON client (and /api/frame)
    latency_ms: float   # arrival -> result ready
    ready_s: float      # time.monotonic() at result ready
    binary: bytes | None = None  # the binary frame sent to every binary client


class _Client:
    """One WebSocket: the newest frame not sent yet (one slot) and its replies (a short queue)."""

    def __init__(self, ws: web.WebSocketResponse, binary: bool = False):
        self.ws = ws
        self.binary = binary  # ?encoding=binary
        self.item: _Item | None = None
        self.replies: list[bytes] = []
        self.wake = asyncio.Event()
        self.sent = 0
        self.dropped = 0

    def offer(self, item: _Item) -> None:
        if self.item is not None:
            self.dropped += 1
        self.item = item
        self.wake.set()

    def reply(self, data: bytes) -> bool:
        if len(self.replies) >= MAX_QUEUED_REPLIES:
            return False
        self.replies.append(data)
        self.wake.set()
        return True


class Server:
    """The API and viewer server (module docstring), a pipeline output.

    token: None for the default (a random token on a non-loopback bind, none on loopback);
    a string to require that token on any bind. control: called in the loop's thread with a
    command dict ({"cmd": "record", "on": true}), returns a concurrent Future of the reply
    (Pipeline.submit). status: returns extra fields for /api/status (the pipeline's figures).
    robots: returns the robots alive on the Zenoh network for /api/robots (404 without it).
    select_robot: shows another of them (the ``view`` command of ``snakesense view``): called in the
    loop's thread with the robot's name, returns a concurrent Future of the reply; it calls
    ``set_robot`` when it switches.
    """

    def __init__(self, robot: Robot, *, host: str = "127.0.0.1", port: int = 8080, rate_hz: float = 100.0,
                 max_age_ms: float = 50.0, token: str | None = None, static_dir: str | Path | None = None,
                 control: Callable[[dict], Future] | None = None,
                 status: Callable[[], dict] | None = None,
                 robots: Callable[[], list[dict]] | None = None,
                 select_robot: Callable[[str], Future] | None = None) -> None:
        self.robot = robot
        self.host = host
        self.port = port
        self.loopback = is_loopback(host)
        self.token = token if token is not None else (None if self.loopback else secrets.token_urlsafe(24))
        self.static_dir = Path(static_dir) if static_dir is not None else STATIC_DIR
        self.control = control
        self.status = status
        self.robots = robots  # the robots alive on the Zenoh network (GET /api/robots), when Zenoh is on
        self.select_robot = select_robot
        self.paused = False
        self.send_latency_ms = Window()
        self.frames_published = 0
        self.frames_sent = 0
        self.frames_dropped = 0  # to slow clients, all clients together
        self.frames_superseded = 0  # handed over by the pipeline while the loop had not taken the one before
        self._description_args = (rate_hz, max_age_ms)
        self._robot_json = _encode(robot_description(robot, rate_hz, max_age_ms))
        self._encoder = FrameEncoder(robot.modules)
        self._binary_encoder = FrameBinaryEncoder(robot.modules)  # the pipeline's (or view's) thread
        self._loop_encoder = FrameEncoder(robot.modules)  # the loop's: the other encoding of a frame, when asked
        self._loop_binary_encoder = FrameBinaryEncoder(robot.modules)
        self._binary_clients = self._json_clients = 0
        self._cookie = f"snakesense-token-{port}"
        self._clients: set[_Client] = set()
        self._latest: _Item | None = None
        self._pending: _Item | None = None
        self._wake_scheduled = False
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._runner: web.AppRunner | None = None

    # ---- addresses ----

    @property
    def base_url(self) -> str:
        return f"http://{_url_host(self.host)}:{self.port}/"

    @property
    def url(self) -> str:
        """The page's address, with the token when one is needed."""
        return self.base_url + (f"?token={self.token}" if self.token else "")

    # ---- life ----

    def start(self, timeout_s: float = 10.0) -> None:
        """Start the loop thread and listen; OSError if the address cannot be bound."""
        loop = asyncio.new_event_loop()
        self._loop = loop
        self._thread = threading.Thread(target=loop.run_forever, name="snakesense-server", daemon=True)
        self._thread.start()
        try:
            asyncio.run_coroutine_threadsafe(self._start(), loop).result(timeout_s)
        except BaseException:
            self._stop_loop()
            raise
        self._cookie = f"snakesense-token-{self.port}"

    async def _start(self) -> None:
        app = self.make_app()
        runner = web.AppRunner(app, access_log=None, handle_signals=False, shutdown_timeout=1.0)
        await runner.setup()
        site = web.TCPSite(runner, self.host, self.port)
        try:
            await site.start()
        except OSError as e:
            await runner.cleanup()
            raise OSError(e.errno, f"cannot listen on {self.host}:{self.port}: {e.strerror or e}") from None
        self._runner = runner
        server = getattr(site, "_server", None)
        if server is not None and server.sockets:
            self.port = server.sockets[0].getsockname()[1]

    def close(self, timeout_s: float = 5.0) -> None:
        """Close every WebSocket (1001 going away), stop listening and end the thread."""
        loop = self._loop
        if loop is None:
            return
        if self._runner is not None and loop.is_running():
            try:
                asyncio.run_coroutine_threadsafe(self._runner.cleanup(), loop).result(timeout_s)
            except Exception:  # noqa: BLE001 - shutting down: the thread is stopped below anyway
                pass
        self._runner = None
        self._stop_loop()

    def _stop_loop(self) -> None:
        loop, self._loop = self._loop, None
        if loop is None:
            return
        loop.call_soon_threadsafe(loop.stop)
        if self._thread is not None:
            self._thread.join(5.0)
        if not loop.is_running():
            loop.close()

    def __enter__(self) -> "Server":
        self.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    # ---- the pipeline's side (its thread) ----

    def set_robot(self, robot: Robot) -> None:
        """A new description of the same robot (e.g. calibrated mountings) for /api/robot."""
        self.robot = robot
        self._robot_json = _encode(robot_description(robot, *self._description_args))

    def set_robot(self, robot: Robot, rate_hz: float | None = None, max_age_ms: float | None = None) -> None:
        """Show ``robot`` from now on (``snakesense view``'s robot picker): /api/robot describes it, the
        last frame (the other robot's) is forgotten, and every WebSocket is closed (1012, service
        restart) so that each viewer reconnects and reads the new /api/robot."""
        rate_hz = self._description_args[0] if rate_hz is None else rate_hz
        max_age_ms = self._description_args[1] if max_age_ms is None else max_age_ms
        self.robot = robot
        self._description_args = (rate_hz, max_age_ms)
        self._robot_json = _encode(robot_description(robot, rate_hz, max_age_ms))
        self._encoder = FrameEncoder(robot.modules)
        self._binary_encoder = FrameBinaryEncoder(robot.modules)
        loop = self._loop
        if loop is not None:
            def forget() -> None:
                self._loop_encoder = FrameEncoder(robot.modules)  # in the loop's thread, which uses them
                self._loop_binary_encoder = FrameBinaryEncoder(robot.modules)
                self._pending = self._latest = None
                clients, self._clients = self._clients, set()  # no frame of the new robot to a page of the old
                self._binary_clients = self._json_clients = 0
                for client in clients:
                    loop.call_later(0.2, lambda ws=client.ws: asyncio.ensure_future(  # after the command's reply
                        ws.close(code=WSCloseCode.SERVICE_RESTART, message=b"another robot")))

            loop.call_soon_threadsafe(forget)
        else:
            self._loop_encoder = FrameEncoder(robot.modules)
            self._loop_binary_encoder = FrameBinaryEncoder(robot.modules)

    def on_result(self, result: Result) -> None:
        """Serialise the frame once per encoding in use (module docstring) and hand it to the loop (at
        most one wake-up pending)."""
        if self._loop is not None:
            data = self._encoder.encode(result) if self._json_clients else None
            binary = self._binary_encoder.encode(result) if self._binary_clients or data is None else None
            self._hand_over(_Item(data, result.latency_ms, result.ready_s, binary))

    def on_frame_json(self, data: bytes, latency_ms: float, ready_s: float) -> None:
        """Show a frame document already encoded (another process's, received by ``snakesense view``);
        its binary frame is made here while a binary client is connected."""
        if self._loop is not None:
            binary = binary_from_json(self._binary_encoder, data) if self._binary_clients else None
            self._hand_over(_Item(data, latency_ms, ready_s, binary))

    def _hand_over(self, item: _Item) -> None:
        loop = self._loop
        if loop is None:
            return
        if self._pending is not None:
            self.frames_superseded += 1
        self._pending = item
        if not self._wake_scheduled:
            self._wake_scheduled = True
            try:
                loop.call_soon_threadsafe(self._deliver)
            except RuntimeError:  # the loop was closed meanwhile
                pass

    # ---- the loop's side ----

    def _deliver(self) -> None:
        self._wake_scheduled = False
        item, self._pending = self._pending, None
        if item is None or self.paused:
            return
        self.frames_published += 1
        self._latest = item
        for client in self._clients:
            client.offer(item)

    def make_app(self) -> web.Application:
        app = web.Application(middlewares=[self._guard])
        app.router.add_get("/", self._page)
        app.router.add_get("/index.html", self._page)
        app.router.add_get("/api/robot", self._api_robot)
        app.router.add_get("/api/frame", self._api_frame)
        app.router.add_get("/api/status", self._api_status)
        app.router.add_get("/api/robots", self._api_robots)
        app.router.add_get("/ws", self._ws)
        app.router.add_get("/{path:.+}", self._static)
        app.on_shutdown.append(self._on_shutdown)
        return app

    async def _on_shutdown(self, app: web.Application) -> None:
        for client in list(self._clients):
            await client.ws.close(code=WSCloseCode.GOING_AWAY, message=b"server shutdown")

    # ---- access ----

    def _presented_token(self, request: web.Request) -> tuple[str | None, str]:
        """(token, where) from the query, the Authorization header or the cookie."""
        if "token" in request.query:
            return request.query["token"], "query"
        auth = request.headers.get("Authorization", "")
        if auth[:7].lower() == "bearer ":
            return auth[7:].strip(), "header"
        cookie = request.cookies.get(self._cookie)
        if cookie is not None:
            return cookie, "cookie"
        return None, ""

    @web.middleware
    async def _guard(self, request: web.Request, handler: Callable) -> web.StreamResponse:
        api = request.path.startswith("/api/") or request.path == "/ws"
        host = request.headers.get("Host")
        if self.loopback and host is not None and not is_loopback(_host_name(host)):
            return _refuse(403, f"host {host!r} is not allowed: this server answers on its loopback "
                                "address only", api)
        if self.token is not None:
            token, where = self._presented_token(request)
            if token is None:
                return _refuse(401, "a token is needed: open the address printed at start "
                                    "(?token=...) or send Authorization: Bearer TOKEN", api)
            if not secrets.compare_digest(token.encode(), self.token.encode()):
                return _refuse(403, "wrong token", api)
            response = await handler(request)
            if where == "query" and not api and not response.prepared:
                response.set_cookie(self._cookie, self.token, httponly=True, samesite="Strict", path="/")
            return response
        return await handler(request)

    # ---- pages and API ----

    async def _page(self, request: web.Request) -> web.StreamResponse:
        index = self.static_dir / "index.html"
        if index.is_file():
            return web.FileResponse(index, headers={"Cache-Control": "no-cache"})
        return web.Response(text=FALLBACK_PAGE, content_type="text/html", headers={"Cache-Control": "no-cache"})

    async def _static(self, request: web.Request) -> web.StreamResponse:
        root = self.static_dir.resolve()
        try:
            path = (root / request.match_info["path"]).resolve()
        except (OSError, ValueError):
            raise web.HTTPNotFound() from None
        if not path.is_relative_to(root) or not path.is_file():
            raise web.HTTPNotFound()
        return web.FileResponse(path, headers={"Cache-Control": "no-cache"})

    async def _api_robot(self, request: web.Request) -> web.Response:
        return web.Response(body=self._robot_json, content_type="application/json",
                            headers={"Cache-Control": "no-store"})

    async def _api_frame(self, request: web.Request) -> web.Response:
        item = self._latest
        if item is None:
            return web.json_response({"error": "no frame yet"}, status=503, headers={"Cache-Control": "no-store"})
        return web.Response(body=self._json_of(item), content_type="application/json",
                            headers={"Cache-Control": "no-store"})

    async def _api_status(self, request: web.Request) -> web.Response:
        p50, p99 = self.send_latency_ms.percentiles()
        doc: dict[str, Any] = {
            "api_version": API_VERSION,
            "clients": len(self._clients),
            "binary_clients": self._binary_clients,
            "paused": self.paused,
            "frames_published": self.frames_published,
            "frames_sent": self.frames_sent,
            "frames_dropped": self.frames_dropped + sum(c.dropped for c in self._clients),
            "frames_superseded": self.frames_superseded,
            "send_latency_ms": {"p50": _finite_or_none(p50), "p99": _finite_or_none(p99),
                                "samples": self.send_latency_ms.count},
        }
        if self.status is not None:
            doc.update(self.status())
        return web.Response(body=_encode(doc), content_type="application/json", headers={"Cache-Control": "no-store"})

    async def _api_robots(self, request: web.Request) -> web.Response:
        if self.robots is None:
            return web.json_response({"error": "no robot list: Zenoh is not on (run --publish zenoh, "
                                      "--source zenoh:ROBOT or snakesense view)"}, status=404)
        doc = {"api_version": API_VERSION, "robots": self.robots(), "showing": self.robot.name,
               "switchable": self.select_robot is not None}
        return web.Response(body=_encode(doc), content_type="application/json", headers={"Cache-Control": "no-store"})

    # ---- WebSocket ----

    async def _ws(self, request: web.Request) -> web.StreamResponse:
        origin = request.headers.get("Origin")
        if origin is not None and origin != "null":
            if urlsplit(origin).netloc.lower() != request.headers.get("Host", "").lower():
                return _refuse(403, f"origin {origin!r} does not match host "
                                    f"{request.headers.get('Host', '')!r}", True)
        elif origin == "null":
            return _refuse(403, "origin 'null' is not allowed", True)
        encoding = request.query.get("encoding", "json")
        if encoding not in ENCODINGS:
            return _refuse(400, f"encoding {encoding!r}: expected one of {', '.join(ENCODINGS)}", True)
        ws = web.WebSocketResponse(compress=False, heartbeat=20.0, max_msg_size=1 << 16)
        await ws.prepare(request)
        client = _Client(ws, binary=encoding == "binary")
        self._clients.add(client)
        self._binary_clients += client.binary
        self._json_clients += not client.binary
        sender = asyncio.get_running_loop().create_task(self._send_loop(client))
        if self._latest is not None:
            client.offer(self._latest)
        try:
            async for msg in ws:
                if msg.type == WSMsgType.TEXT:
                    reply = await self._command(msg.data)
                else:
                    reply = {"reply": None, "ok": False, "error": "control messages are JSON text"}
                if not client.reply(_encode(reply)):
                    await ws.close(code=WSCloseCode.POLICY_VIOLATION, message=b"replies not read")
                    break
        finally:
            if client in self._clients:
                self._binary_clients -= client.binary
                self._json_clients -= not client.binary
            self._clients.discard(client)
            self.frames_dropped += client.dropped
            sender.cancel()
        return ws

    async def _send_loop(self, client: _Client) -> None:
        ws = client.ws
        try:
            while not ws.closed:
                await client.wake.wait()
                client.wake.clear()
                while client.replies:
                    await ws.send_frame(client.replies.pop(0), WSMsgType.TEXT)
                item, client.item = client.item, None
                if item is None:
                    continue
                if client.binary:
                    await ws.send_frame(self._binary_of(item), WSMsgType.BINARY)
                else:
                    await ws.send_frame(self._json_of(item), WSMsgType.TEXT)
                self.send_latency_ms.add(item.latency_ms + (time.monotonic() - item.ready_s) * 1000.0)
                client.sent += 1
                self.frames_sent += 1
        except (ConnectionError, RuntimeError):  # the client went away
            pass

    def _json_of(self, item: _Item) -> bytes:
        """The item's JSON, made from its binary frame the first time it is asked for (the loop's thread)."""
        if item.data is None:
            item.data = json_from_binary(self._loop_encoder, item.binary)
        return item.data

    def _binary_of(self, item: _Item) -> bytes:
        """The item's binary frame, made from its JSON the first time (a frame made before the client came)."""
        if item.binary is None:
            item.binary = binary_from_json(self._loop_binary_encoder, item.data)
        return item.binary

    async def _command(self, text: str) -> dict:
        try:
            command = json.loads(text)
        except ValueError as e:
            return {"reply": None, "ok": False, "error": f"not JSON: {e}"}
        if not isinstance(command, dict) or not isinstance(command.get("cmd"), str):
            return {"reply": None, "ok": False, "error": 'a control message is {"cmd": NAME, ...}'}
        name = command["cmd"]
        if name == "pause":
            self._set_paused(True)
            return {"reply": name, "ok": True, "paused": True}
        if name == "resume":
            self._set_paused(False)
            return {"reply": name, "ok": True, "paused": False}
        if name == "calibrate":
            seconds = command.get("seconds", 3.0)
            if isinstance(seconds, bool) or not isinstance(seconds, (int, float)) or not 0.5 <= seconds <= 60:
                return {"reply": name, "ok": False, "error": '"seconds" must be a number of seconds in 0.5..60'}
            if not isinstance(command.get("level_base", False), bool):
                return {"reply": name, "ok": False, "error": '"level_base" must be true or false'}
            return await self._control(name, {k: command[k] for k in ("seconds", "level_base") if k in command},
                                       CONTROL_TIMEOUT_S + seconds, "calibration is not available")
        if name == "record":
            if not isinstance(command.get("on"), bool):
                return {"reply": name, "ok": False, "error": 'record needs "on": true or false'}
            return await self._control(name, {"on": command["on"]}, CONTROL_TIMEOUT_S, "recording is not available")
        if name == "view":
            robot = command.get("robot")
            if not isinstance(robot, str) or not robot:
                return {"reply": name, "ok": False, "error": 'view needs "robot": the name of a robot on the network'}
            if self.select_robot is None:
                return {"reply": name, "ok": False, "error": "this server shows its own run's robot; snakesense view "
                                                            "shows any robot on the network"}
            try:
                reply = await asyncio.wait_for(asyncio.wrap_future(self.select_robot(robot)), SELECT_TIMEOUT_S)
            except asyncio.TimeoutError:
                return {"reply": name, "ok": False, "error": f"robot {robot!r} did not answer in time"}
            return {"reply": name, **reply}
        return {"reply": name, "ok": False, "error": f"unknown command {name!r}; known: {', '.join(COMMANDS)}"}

    async def _control(self, name: str, fields: dict, timeout_s: float, unavailable: str) -> dict:
        """A command for the pipeline (``control``), awaited for at most ``timeout_s``."""
        if self.control is None:
            return {"reply": name, "ok": False, "error": unavailable}
        try:
            reply = await asyncio.wait_for(asyncio.wrap_future(self.control({"cmd": name, **fields})), timeout_s)
        except asyncio.TimeoutError:
            return {"reply": name, "ok": False, "error": "the pipeline did not answer in time"}
        return {"reply": name, **reply}

    def _set_paused(self, paused: bool) -> None:
        if paused == self.paused:
            return
        self.paused = paused
        if paused and self._latest is not None:  # everyone sees the frozen frame, marked paused
            latest = self._latest
            self._latest = _Item(None if latest.data is None else paused_copy(latest.data), latest.latency_ms,
                                 latest.ready_s, None if latest.binary is None else paused_binary(latest.binary))
            for client in self._clients:
                client.offer(self._latest)


def _refuse(status: int, text: str, api: bool) -> web.Response:
    headers = {"WWW-Authenticate": "Bearer"} if status == 401 else None
    if api:
        return web.json_response({"error": text}, status=status, headers=headers)
    return web.Response(status=status, text=text + "\n", headers=headers)


FALLBACK_PAGE = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>snakesense</title></head>
<body style="font-family: sans-serif; max-width: 40em; margin: 2em auto">
<h1>snakesense</h1>
<p>The server is running, but the 3D viewer is not built into this installation
(<code>src/snakesense/live/static/</code> is missing). Build it from a source checkout:</p>
<pre>cd web &amp;&amp; npm ci &amp;&amp; npm run build</pre>
<p>(or the Makefile's viewer target), then reload this page. Meanwhile the API works:
<a href="api/robot">/api/robot</a>, <a href="api/frame">/api/frame</a>,
<a href="api/status">/api/status</a>, and the WebSocket <code>/ws</code> (docs/api.md).</p>
</body></html>
"""
