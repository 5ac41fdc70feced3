"""The API server (snakesense.live.server): schemas of /api/robot, /api/frame and /ws, control messages,
the token on non-loopback binds, the WebSocket Origin check, static files; and `snakesense run` serving."""

import asyncio
import json
import os
import re
import select
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.request
from concurrent.futures import Future

import aiohttp
import numpy as np
import pytest

from snakesense import FrameAssembler, Robot, Sensor, Tool
from snakesense.estimators import DirectEstimator
from snakesense.live.pipeline import Result
from snakesense.live.server import (API_VERSION, FrameEncoder, Server, _Client, encode_frame, frame_message, is_loopback,
                               paused_copy)

WAIT_S = 20.0


def strict_json(data):
    """json.loads that refuses NaN and Infinity (what a browser's JSON.parse refuses)."""
    def refuse(name):
        raise ValueError(f"{name} is not JSON")
    return json.loads(data, parse_constant=refuse)


@pytest.fixture
def robot():
    sensors = (Sensor(0, node=0), Sensor(1, node=5, rpy_deg=(0, 0, 90)), Sensor(2, port="/dev/ttyUSB0", node=2),
               Sensor(3, can_id=0x50, node=3))
    return Robot(modules=3, d1_mm=[20.0, 25.0, 30.0], d2_mm=25.0, tool=Tool((0, 0, 40), (0, 0, 10)), name="srv",
                 sensors=sensors)


class Frames:
    """Results as the pipeline makes them: assembler + direct estimator, one shared Shape."""

    def __init__(self, robot, heard=None):
        self.robot = robot
        self.assembler = FrameAssembler(robot, 100.0, 50.0)
        self.estimator = DirectEstimator(robot)
        self.shape = robot.empty_shape()
        self.heard = range(robot.sensor_count) if heard is None else heard
        self.t_s = 10.0

    def next(self):
        from snakesense.sources import Sample

        self.t_s += 0.01
        for p in self.heard:
            a = (10.0 * np.sin(self.t_s + p), 5.0 * p, 20.0 * np.cos(self.t_s))
            self.assembler.add(Sample(self.t_s - 0.002, p, "euler", a, None, 0))
        frame = self.assembler.frame(self.t_s)
        self.estimator.estimate(frame, self.shape)
        return Result(frame, self.shape, 0.5, time.monotonic(), False, run_s=self.t_s - 10.0)  # the run started at 10 s


@pytest.fixture
def server(robot):
    replies = []

    def control(command):
        future = Future()
        replies.append(command)
        if command["cmd"] == "calibrate":  # the pipeline's reply when the robot moved
            future.set_result({"ok": False, "error": "the robot was not still"})
        else:
            future.set_result({"ok": True, "recording": command["on"], "dir": "/tmp/x"})
        return future

    srv = Server(robot, host="127.0.0.1", port=0, rate_hz=100.0, control=control)
    srv.commands = replies
    srv.start()
    try:
        yield srv
    finally:
        srv.close()


def get(url, headers=None):
    """(status, headers, body bytes) of a GET."""
    request = urllib.request.Request(url, headers=headers or {})
    try:
        with urllib.request.urlopen(request, timeout=WAIT_S) as r:
            return r.status, r.headers, r.read()
    except urllib.error.HTTPError as e:
        return e.code, e.headers, e.read()


def run_async(coro):
    return asyncio.run(asyncio.wait_for(coro, WAIT_S))


def wait_until(condition, timeout_s=WAIT_S):
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError("condition not met in time")
        time.sleep(0.005)


# ---- documents ----

def test_api_robot_describes_the_robot(server, robot):
    status, headers, body = get(server.base_url + "api/robot")
    assert status == 200 and headers["Content-Type"].startswith("application/json")
    doc = strict_json(body)
    assert doc == {
        "api_version": API_VERSION, "name": "srv", "modules": 3, "d1_mm": [20.0, 25.0, 30.0],
        "d2_mm": [25.0, 25.0, 25.0], "joint_order": "yx", "joint_limit_deg": 90.0,
        "tool": {"xyz_mm": [0.0, 0.0, 40.0], "rpy_deg": [0.0, 0.0, 10.0]},
        "sensors": [{"platform": 0, "node": 0, "port": None, "can_id": None, "rpy_deg": [0.0, 0.0, 0.0]},
                    {"platform": 1, "node": 5, "port": None, "can_id": None, "rpy_deg": [0.0, 0.0, 90.0]},
                    {"platform": 2, "node": 2, "port": "/dev/ttyUSB0", "can_id": None, "rpy_deg": [0.0, 0.0, 0.0]},
                    {"platform": 3, "node": 3, "port": None, "can_id": 0x50, "rpy_deg": [0.0, 0.0, 0.0]}],
        "rate_hz": 100.0, "max_age_ms": 50.0}


def test_api_frame_is_503_before_the_first_frame_then_the_latest(server, robot):
    status, _, body = get(server.base_url + "api/frame")
    assert status == 503 and "error" in strict_json(body)
    frames = Frames(robot)
    for _ in range(3):
        result = frames.next()
        server.on_result(result)
    wait_until(lambda: server._latest is not None and strict_json(server._json_of(server._latest))["seq"] == 2)
    status, headers, body = get(server.base_url + "api/frame")
    assert status == 200 and headers["Cache-Control"] == "no-store"
    doc = strict_json(body)
    assert set(doc) == {"t_s", "run_s", "seq", "joints_deg", "platforms", "g", "sensors", "latency_ms", "degraded",
                        "paused", "recording"}
    shape = result.shape
    assert doc["seq"] == 2 and doc["t_s"] == pytest.approx(result.frame.t_s, abs=1e-6)
    assert doc["run_s"] == pytest.approx(result.run_s, abs=1e-6) and doc["run_s"] < 1.0 < doc["t_s"]
    assert np.allclose(doc["joints_deg"], shape.joint_deg, atol=1e-6) and len(doc["joints_deg"]) == 3
    assert len(doc["platforms"]) == 3
    assert np.allclose([p["xyz_mm"] for p in doc["platforms"]], shape.platform_xyz_mm, atol=1e-6)
    assert np.allclose([p["rpy_deg"] for p in doc["platforms"]], shape.platform_rpy_deg, atol=1e-6)
    assert np.allclose(doc["g"]["xyz_mm"], shape.g_xyz_mm, atol=1e-6)
    assert np.allclose(doc["g"]["rpy_deg"], shape.g_rpy_deg, atol=1e-6)
    assert [s["platform"] for s in doc["sensors"]] == [0, 1, 2, 3]
    assert all(s["status"] == "ok" and s["age_ms"] == pytest.approx(2.0, abs=1e-6) for s in doc["sensors"])
    assert doc["sensors"][0]["twist_deg"] is None
    assert [s["twist_deg"] for s in doc["sensors"][1:]] == pytest.approx(shape.twist_deg.tolist(), abs=1e-6)
    assert doc["latency_ms"] == 0.5 and doc["degraded"] is False and doc["paused"] is False
    assert doc["recording"] is False


def same_document(a, b, tol=1.5e-6):
    """JSON documents equal, numbers within tol (6-decimal rounding of the two encoders)."""
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(same_document(a[k], b[k], tol) for k in a)
    if isinstance(a, list):
        return isinstance(b, list) and len(a) == len(b) and all(same_document(x, y, tol) for x, y in zip(a, b))
    if isinstance(a, float) and not isinstance(b, bool) and isinstance(b, (int, float)):
        return abs(a - b) <= tol
    return type(a) is type(b) and a == b


@pytest.mark.parametrize("heard", [None, [0, 1, 3], [1, 2, 3], []], ids=["all", "P2 missing", "P0 missing", "none"])
def test_the_fast_encoder_writes_the_reference_document(robot, heard):
    frames = Frames(robot, heard=heard)
    encoder = FrameEncoder(robot.modules)
    for _ in range(3):
        result = frames.next()
        fast, reference = strict_json(encoder.encode(result)), strict_json(encode_frame(frame_message(result)))
        assert same_document(fast, reference), (fast, reference)
        result.recording = True
        paused = strict_json(paused_copy(encoder.encode(result)))
        assert paused["paused"] is True and paused["recording"] is True
        assert same_document(dict(paused, paused=False, recording=False), reference)


def test_a_missing_sensor_gives_null_not_nan_and_names_the_sensor(robot):
    frames = Frames(robot, heard=[0, 1, 3])
    result = frames.next()
    data = FrameEncoder(robot.modules).encode(result)
    doc = strict_json(data)
    assert doc["degraded"] is True
    assert [s["status"] for s in doc["sensors"]] == ["ok", "ok", "missing", "ok"]
    assert doc["sensors"][2]["age_ms"] is None and doc["sensors"][2]["twist_deg"] is None
    assert doc["joints_deg"][0] != [None, None] and doc["joints_deg"][1] == [None, None]
    assert doc["joints_deg"][2] == [None, None]
    assert doc["platforms"][0]["xyz_mm"][0] is not None and doc["platforms"][1]["xyz_mm"] == [None] * 3
    assert doc["g"] == {"xyz_mm": [None] * 3, "rpy_deg": [None] * 3}


def test_a_stale_sensor_is_named_in_the_frame(robot):
    frames = Frames(robot)
    frames.next()
    frames.heard = [0, 1, 2]
    for _ in range(6):  # 60 ms without sensor 3
        result = frames.next()
    doc = strict_json(FrameEncoder(robot.modules).encode(result))
    assert [s["status"] for s in doc["sensors"]] == ["ok", "ok", "ok", "stale"] and doc["degraded"] is True
    assert doc["sensors"][3]["age_ms"] > 50.0 and doc["g"]["xyz_mm"][0] is not None


# ---- WebSocket ----

async def ws_session(url, script, **kwargs):
    async with aiohttp.ClientSession() as session:
        async with session.ws_connect(url, **kwargs) as ws:
            return await script(ws)


async def next_json(ws, predicate=lambda m: True):
    while True:
        msg = await asyncio.wait_for(ws.receive(), WAIT_S)
        assert msg.type == aiohttp.WSMsgType.TEXT, msg
        doc = strict_json(msg.data)
        if predicate(doc):
            return doc


def is_frame(doc):
    return "seq" in doc


def test_ws_streams_every_frame_in_the_api_frame_schema(server, robot):
    frames = Frames(robot)

    async def script(ws):
        got = []
        loop = asyncio.get_running_loop()
        for k in range(5):
            await loop.run_in_executor(None, server.on_result, frames.next())
            got.append(await next_json(ws, is_frame))
        return got

    got = run_async(ws_session(server.base_url + "ws", script))
    assert [d["seq"] for d in got] == [0, 1, 2, 3, 4]
    _, _, body = get(server.base_url + "api/frame")
    assert strict_json(body) == got[-1]  # the same document, byte for byte the same bytes
    status = strict_json(get(server.base_url + "api/status")[2])
    assert status["frames_sent"] == 5 and status["send_latency_ms"]["samples"] == 5
    assert status["send_latency_ms"]["p99"] >= 0.5  # the frame's latency plus the time to the send


def test_ws_control_messages_and_their_replies(server, robot):
    frames = Frames(robot)

    async def script(ws):
        loop = asyncio.get_running_loop()
        await loop.run_in_executor(None, server.on_result, frames.next())
        first = await next_json(ws, is_frame)
        out = {"first": first}
        await ws.send_str(json.dumps({"cmd": "pause"}))
        out["pause"] = await next_json(ws, lambda d: "reply" in d)
        out["paused_frame"] = await next_json(ws, is_frame)
        for _ in range(3):  # frames while paused are not shown
            await loop.run_in_executor(None, server.on_result, frames.next())
        await ws.send_str(json.dumps({"cmd": "calibrate"}))
        out["calibrate"] = await next_json(ws, lambda d: "reply" in d)
        out["api_paused"] = strict_json(await loop.run_in_executor(None, lambda: get(server.base_url + "api/frame")[2]))
        await ws.send_str(json.dumps({"cmd": "resume"}))
        out["resume"] = await next_json(ws, lambda d: "reply" in d)
        await loop.run_in_executor(None, server.on_result, frames.next())
        out["after"] = await next_json(ws, is_frame)
        await ws.send_str(json.dumps({"cmd": "record", "on": True}))
        out["record"] = await next_json(ws, lambda d: "reply" in d)
        await ws.send_str(json.dumps({"cmd": "record"}))
        out["record_bad"] = await next_json(ws, lambda d: "reply" in d)
        await ws.send_str(json.dumps({"cmd": "jump"}))
        out["unknown"] = await next_json(ws, lambda d: "reply" in d)
        await ws.send_str(json.dumps({"cmd": "view", "robot": "other"}))
        out["view"] = await next_json(ws, lambda d: "reply" in d)
        await ws.send_str("{not json")
        out["bad"] = await next_json(ws, lambda d: "reply" in d)
        await ws.send_bytes(b"\x00")
        out["binary"] = await next_json(ws, lambda d: "reply" in d)
        return out

    out = run_async(ws_session(server.base_url + "ws", script))
    assert out["pause"] == {"reply": "pause", "ok": True, "paused": True}
    assert out["paused_frame"]["seq"] == out["first"]["seq"] and out["paused_frame"]["paused"] is True
    assert out["calibrate"] == {"reply": "calibrate", "ok": False, "error": "the robot was not still"}
    assert out["api_paused"]["seq"] == 0 and out["api_paused"]["paused"] is True
    assert out["resume"] == {"reply": "resume", "ok": True, "paused": False}
    assert out["after"]["seq"] == 4 and out["after"]["paused"] is False  # frames 1..3 came while paused
    assert out["record"] == {"reply": "record", "ok": True, "recording": True, "dir": "/tmp/x"}
    assert server.commands == [{"cmd": "calibrate"}, {"cmd": "record", "on": True}]
    assert out["record_bad"]["ok"] is False and "on" in out["record_bad"]["error"]
    assert out["unknown"]["reply"] == "jump" and out["unknown"]["ok"] is False
    assert "known: pause, resume, record, calibrate, view" in out["unknown"]["error"]
    assert out["view"]["ok"] is False and "its own run's robot" in out["view"]["error"]  # only snakesense view switches
    assert out["bad"]["reply"] is None and out["bad"]["ok"] is False and "not JSON" in out["bad"]["error"]
    assert out["binary"]["ok"] is False


def test_a_slow_client_gets_the_newest_frame_never_a_queue():
    async def scenario():
        client = _Client(ws=None)
        items = [object() for _ in range(5)]
        for item in items:
            client.offer(item)
        return client

    client = run_async(scenario())
    assert client.dropped == 4 and client.item is not None and client.wake.is_set()


def test_the_same_bytes_go_to_every_client(server, robot):
    frames = Frames(robot)

    async def script():
        async with aiohttp.ClientSession() as session:
            a = await session.ws_connect(server.base_url + "ws")
            b = await session.ws_connect(server.base_url + "ws")
            await asyncio.get_running_loop().run_in_executor(None, server.on_result, frames.next())
            ma = await asyncio.wait_for(a.receive(), WAIT_S)
            mb = await asyncio.wait_for(b.receive(), WAIT_S)
            await a.close()
            await b.close()
            return ma.data, mb.data

    da, db = run_async(script())
    assert da == db == server._json_of(server._latest).decode()


# ---- access ----

def test_loopback_addresses():
    assert all(is_loopback(h) for h in ("127.0.0.1", "127.0.0.2", "localhost", "::1", "[::1]"))
    assert not any(is_loopback(h) for h in ("0.0.0.0", "::", "192.168.1.2", "example.com", ""))


def ws_status(url, **kwargs):
    """The HTTP status of a WebSocket handshake (101 when accepted)."""
    async def attempt():
        async with aiohttp.ClientSession() as session:
            try:
                async with session.ws_connect(url, **kwargs) as ws:
                    await ws.close()
                    return 101
            except aiohttp.WSServerHandshakeError as e:
                return e.status
    return run_async(attempt())


@pytest.mark.parametrize("host", ["token", "0.0.0.0"])
def test_without_the_token_page_api_and_ws_are_refused(robot, tmp_path, host):
    """A server that needs a token: one given on a loopback bind, or the default on a non-loopback bind."""
    (tmp_path / "index.html").write_text("<html>viewer</html>")
    if host == "token":
        srv = Server(robot, host="127.0.0.1", port=0, token="s3cret", static_dir=tmp_path)
    else:
        srv = Server(robot, host="0.0.0.0", port=0, static_dir=tmp_path)
    with srv:
        token = srv.token
        assert token and f"?token={token}" in srv.url
        base = f"http://127.0.0.1:{srv.port}/"
        for path in ("", "index.html", "api/robot", "api/frame", "api/status"):
            assert get(base + path)[0] == 401, path
            assert get(base + path + "?token=wrong")[0] == 403, path
            assert get(base + path, {"Authorization": "Bearer wrong"})[0] == 403, path
        assert ws_status(base + "ws") == 401
        assert ws_status(base + "ws?token=wrong") == 403
        # with the token: the query, the header, or the cookie the page sets
        assert get(base + "api/robot?token=" + token)[0] == 200
        assert get(base + "api/robot", {"Authorization": f"Bearer {token}"})[0] == 200
        status, headers, body = get(base + "?token=" + token)
        assert status == 200 and body == b"<html>viewer</html>"
        cookie = headers["Set-Cookie"]
        assert "HttpOnly" in cookie and "SameSite=Strict" in cookie
        name_value = cookie.split(";")[0]
        assert get(base + "api/robot", {"Cookie": name_value})[0] == 200
        assert ws_status(base + "ws?token=" + token) == 101
        assert ws_status(base + "ws", headers={"Authorization": f"Bearer {token}"}) == 101


def test_no_token_is_needed_on_loopback(server):
    assert server.token is None and server.url == server.base_url
    assert get(server.base_url + "api/robot")[0] == 200
    assert ws_status(server.base_url + "ws") == 101


def test_a_websocket_from_another_origin_is_refused(server):
    host = f"127.0.0.1:{server.port}"
    assert ws_status(server.base_url + "ws", origin="http://evil.example") == 403
    assert ws_status(server.base_url + "ws", origin=f"http://127.0.0.1:{server.port + 1}") == 403
    assert ws_status(server.base_url + "ws", origin="null") == 403
    assert ws_status(server.base_url + "ws", origin=f"http://{host}") == 101


def test_a_loopback_server_refuses_other_host_names(server):
    """DNS rebinding: a page of evil.example resolved to 127.0.0.1 sends Host: evil.example."""
    assert get(server.base_url + "api/robot", {"Host": f"evil.example:{server.port}"})[0] == 403
    assert get(server.base_url + "api/robot", {"Host": f"localhost:{server.port}"})[0] == 200


# ---- static files ----

def test_static_files_and_the_fallback_page(robot, tmp_path):
    static = tmp_path / "static"
    (static / "assets").mkdir(parents=True)
    (static / "index.html").write_text("<html>viewer</html>")
    (static / "assets" / "app.js").write_text("console.log(1)")
    (tmp_path / "secret.txt").write_text("no")
    with Server(robot, port=0, static_dir=static) as srv:
        assert get(srv.base_url)[2] == b"<html>viewer</html>"
        status, headers, body = get(srv.base_url + "assets/app.js")
        assert status == 200 and body == b"console.log(1)" and "javascript" in headers["Content-Type"]
        assert get(srv.base_url + "assets/none.js")[0] == 404
        assert get(srv.base_url + "..%2Fsecret.txt")[0] == 404
        assert get(srv.base_url + "assets/..%2F..%2Fsecret.txt")[0] == 404
    with Server(robot, port=0, static_dir=tmp_path / "missing") as srv:
        status, _, body = get(srv.base_url)
        assert status == 200 and b"viewer is not built" in body and b"npm run build" in body


def test_a_taken_port_is_a_clear_error(server, robot):
    with pytest.raises(OSError, match=f"cannot listen on 127.0.0.1:{server.port}"):
        Server(robot, port=server.port).start()


# ---- `snakesense run` serving a replay ----

ROBOT_TOML = 'name = "srv-n4"\nmodules = 4\nd1_mm = 25.0\nd2_mm = 25.0\n'


def test_run_serves_the_api_and_records_on_command_then_stops_on_sigterm(tmp_path):
    from test_pipeline import check_record_files, write_angles_csv

    robot_file = tmp_path / "robot.toml"
    robot_file.write_text(ROBOT_TOML)
    csv = tmp_path / "angles.csv"
    t_s = write_angles_csv(csv, 4, seconds=60.0)
    proc = subprocess.Popen([sys.executable, "-m", "snakesense", "run", str(robot_file), "--source",
                             f"replay:{csv}", "--port", "0", "--seconds", "60"], cwd=tmp_path,
                            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        fd, data, url = proc.stderr.fileno(), b"", None
        deadline = time.monotonic() + WAIT_S
        while url is None and time.monotonic() < deadline and proc.poll() is None:
            if select.select([fd], [], [], 0.1)[0]:
                data += os.read(fd, 65536)
                m = re.search(rb"serving the viewer at (http://127\.0\.0\.1:\d+/)", data)
                url = m and m.group(1).decode()
        assert url, data
        assert strict_json(get(url + "api/robot")[2])["modules"] == 4

        async def script(ws):
            first = await next_json(ws, is_frame)
            await ws.send_str(json.dumps({"cmd": "record", "on": True}))
            on = await next_json(ws, lambda d: "reply" in d)
            recording = await next_json(ws, lambda d: is_frame(d) and d["recording"])
            await asyncio.sleep(0.5)
            await ws.send_str(json.dumps({"cmd": "record", "on": False}))
            off = await next_json(ws, lambda d: "reply" in d)
            return first, on, recording, off

        first, on, recording, off = run_async(ws_session(url + "ws", script))
        assert first["t_s"] >= t_s[0] and len(first["sensors"]) == 5
        assert on["ok"] and on["recording"] and os.path.dirname(on["dir"]) == str(tmp_path)
        assert off["ok"] and off["recording"] is False and off["rows"] > 0
        rows = check_record_files(tmp_path / os.path.basename(on["dir"]), Robot.from_toml(robot_file))
        assert rows == off["rows"]
        status = strict_json(get(url + "api/status")[2])
        assert status["frames"] > 0 and status["latency_ms"]["p99"] is not None and status["source_ended"] is False
        proc.send_signal(signal.SIGTERM)
        stderr = (data + proc.communicate(timeout=WAIT_S)[1]).decode()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(WAIT_S)
    assert proc.returncode == 0, stderr
    assert "stopped" in stderr


def test_demo_serves_the_simulated_10_module_robot_and_stops_after_seconds(tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "snakesense", "demo", "--port", "0", "--seconds", "6"],
                            cwd=tmp_path, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        fd, data, url = proc.stderr.fileno(), b"", None
        deadline = time.monotonic() + WAIT_S
        while url is None and time.monotonic() < deadline and proc.poll() is None:
            if select.select([fd], [], [], 0.1)[0]:
                data += os.read(fd, 65536)
                m = re.search(rb"serving the viewer at (http://127\.0\.0\.1:\d+/)", data)
                url = m and m.group(1).decode()
        assert url, data
        robot = strict_json(get(url + "api/robot")[2])
        assert robot["modules"] == 10 and robot["d1_mm"] == [30.0] * 10 and robot["d2_mm"] == [30.0] * 10
        deadline = time.monotonic() + WAIT_S
        while (status := get(url + "api/frame"))[0] == 503 and time.monotonic() < deadline:
            time.sleep(0.05)
        frame = strict_json(status[2])
        assert len(frame["sensors"]) == 11 and len(frame["joints_deg"]) == 10
        stderr = (data + proc.communicate(timeout=WAIT_S)[1]).decode()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(WAIT_S)
    assert proc.returncode == 0, stderr
    assert "source sim" in stderr and "(seconds)" not in stderr and "; seconds)" in stderr
