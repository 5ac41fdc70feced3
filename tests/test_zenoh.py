"""Zenoh between processes (snakesense.sources.zenoh, snakesense.live.zenoh, snakesense.io.samples),
on loopback only: every session has explicit tcp/127.0.0.1 endpoints and multicast scouting off,
so nothing leaves the machine."""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

zenoh = pytest.importorskip("zenoh")

from snakesense.io.samples import SampleCodecError, decode_samples, encode_samples  # noqa: E402
from snakesense.sources import Sample, SourceError, open_source  # noqa: E402
from snakesense.sources.zenoh import ZenohOptions, check_robot_name, release_session, shared_session  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
ROBOT = REPO / "examples" / "python-n4.toml"
MOTION = REPO / "examples" / "python-n4-motion.csv"
GONE_WITHIN_S = 2.0   # a publisher killed with SIGKILL is gone from liveliness within this (docs/distributed.md)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def zconf(tmp_path: Path) -> Path:
    """A Zenoh configuration with multicast scouting off (nothing may leave this machine)."""
    path = tmp_path / "loopback.json5"
    path.write_text("{ scouting: { multicast: { enabled: false } } }\n")
    return path


def short_motion(tmp_path: Path, rows: int = 200) -> Path:
    lines = MOTION.read_text().splitlines()[: rows + 1]
    path = tmp_path / "motion.csv"
    path.write_text("\n".join(lines) + "\n")
    return path


def robot_named(tmp_path: Path, name: str) -> Path:
    text = ROBOT.read_text()
    path = tmp_path / f"{name}.toml"
    path.write_text(f'name = "{name}"\n' + "\n".join(l for l in text.splitlines() if not l.startswith("name")) + "\n")
    return path


def snakesense(*args: str) -> list[str]:
    return [sys.executable, "-m", "snakesense", *map(str, args)]


def loopback(zconf: Path, *, listen: int | None = None, connect: int | None = None) -> list[str]:
    args = ["--zenoh-config", str(zconf), "--zenoh-listen", f"tcp/127.0.0.1:{listen or 0}"]
    if connect is not None:
        args += ["--zenoh-connect", f"tcp/127.0.0.1:{connect}"]
    return args


def session_options(zconf: Path, port: int) -> ZenohOptions:
    return ZenohOptions(str(zconf), listen=(f"tcp/127.0.0.1:{port}",))


def read_shape_csv(path: Path) -> list[dict]:
    with open(path) as f:
        return list(csv.DictReader(f))


# ---- the samples encoding ----

def test_samples_codec_is_exact_and_rejects_garbage():
    samples = [Sample(1.25 + i * 1e-7, i, "euler", (0.1 * i, -2.5, 179.9945068359375), i * 50 % 256, i % 8)
               for i in range(5)]
    samples += [Sample(3.0, 1, "quaternion", (0.5, -0.5, 0.5, -0.5), None, 0),
                Sample(math.pi, 2, "gyro", (1e-300, -0.0, 2000.0), 255, 1), Sample(4.0, 64, "accel", (0.0, 0, 16), None, 0)]
    data = encode_samples(samples, 7, sent_s=2.5)
    assert len(data) == 20 + 44 * len(samples)
    batch = decode_samples(data)
    assert (batch.seq, batch.sent_s, batch.end) == (7, 2.5, False)
    assert [Sample(*r) for r in batch.records] == samples
    assert decode_samples(encode_samples([], 3, end=True)).end
    for bad, why in [(b"", "header"), (b"XXXX" + data[4:], "magic"), (data[:-1], "bytes"),
                     (data[:4] + b"\x09" + data[5:], "version"), (data[:20 + 9] + b"\x7c" + data[30:], "kind")]:
        with pytest.raises(SampleCodecError, match=why):
            decode_samples(bad)


def test_robot_names_must_be_key_chunks(zconf):
    assert check_robot_name("python-n4") == "python-n4"
    for bad in ("", "a/b", "a*", "$x", " a"):
        with pytest.raises(ValueError, match="Zenoh key chunk"):
            check_robot_name(bad)
    with pytest.raises(SourceError, match="missing ROBOT"):
        open_source("zenoh:", None)
    with pytest.raises(SourceError, match="Zenoh key chunk"):
        open_source("zenoh:a/b", None)


def test_cli_zenoh_errors_exit_2(tmp_path, zconf):
    missing = subprocess.run(snakesense("run", ROBOT, "--source", "replay:" + str(MOTION), "--no-server",
                                        "--publish", "zenoh", "--zenoh-config", tmp_path / "nope.json5"),
                             capture_output=True, text=True, timeout=60)
    assert missing.returncode == 2 and "Zenoh configuration file not found" in missing.stderr
    port = free_port()
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", port))
        taken.listen()
        busy = subprocess.run(snakesense("run", ROBOT, "--source", "replay:" + str(MOTION), "--no-server",
                                         "--publish", "zenoh", *loopback(zconf, listen=port)),
                              capture_output=True, text=True, timeout=60)
    assert busy.returncode == 2 and "cannot open a Zenoh session" in busy.stderr


# ---- two processes ----

def test_replay_received_frame_for_frame_with_g(tmp_path, zconf):
    port = free_port()
    session = shared_session(session_options(zconf, port))
    got: list[bytes] = []
    encodings = set()

    def on_frame(sample):
        got.append(sample.payload.to_bytes())
        encodings.add(str(sample.encoding))

    sub = session.declare_subscriber("snakesense/python-n4/shape", on_frame)
    try:
        motion = short_motion(tmp_path)
        subprocess.run(snakesense("run", ROBOT, "--source", f"replay:{motion}", "--no-server", "--quiet",
                                  "--publish", "zenoh", "--record", tmp_path / "rec", *loopback(zconf, connect=port)),
                       check=True, timeout=60)
        time.sleep(0.3)
    finally:
        sub.undeclare()
        release_session(session)
    rows = read_shape_csv(tmp_path / "rec" / "shape.csv")
    frames = [json.loads(d) for d in got]
    assert encodings == {"application/json;snakesense.Frame/1"}
    assert [f["seq"] for f in frames] == list(range(len(frames)))  # frame for frame, in order
    assert len(frames) == len(rows) > 150
    for f, row in zip(frames, rows):
        assert f["t_s"] == float(row["t_s"])
        assert f["g"]["xyz_mm"] == [float(row["g_x_mm"]), float(row["g_y_mm"]), float(row["g_z_mm"])]
        assert f["g"]["rpy_deg"] == [float(row["g_roll_deg"]), float(row["g_pitch_deg"]), float(row["g_yaw_deg"])]


def test_late_subscriber_gets_the_newest_frame_and_the_robot(tmp_path, zconf):
    port = free_port()
    publisher = subprocess.Popen(snakesense("run", ROBOT, "--source", f"replay:{MOTION}", "--no-server", "--quiet",
                                            "--publish", "zenoh", "--seconds", "15", *loopback(zconf, listen=port)))
    session = shared_session(ZenohOptions(str(zconf), connect=(f"tcp/127.0.0.1:{port}",),
                                          listen=("tcp/127.0.0.1:0",)))
    try:
        from zenoh import ext

        deadline = time.monotonic() + 20
        while not list(session.liveliness().get("snakesense/python-n4", timeout=1.0)):
            assert time.monotonic() < deadline and publisher.poll() is None
        time.sleep(1.5)  # the robot has been publishing for a while: ~150 frames
        first: list[tuple[float, dict]] = []
        subscribed = time.monotonic()
        sub = ext.declare_advanced_subscriber(
            session, "snakesense/python-n4/shape",
            lambda s: first.append((time.monotonic(), json.loads(s.payload.to_bytes()))),
            history=ext.HistoryConfig(detect_late_publishers=True, max_samples=1))
        while not first and time.monotonic() < subscribed + 5:
            time.sleep(0.001)
        sub.undeclare()
        assert first, "no frame reached the late subscriber"
        waited_s, frame = first[0]
        assert frame["seq"] > 100            # the newest frame, not the first ones
        assert waited_s - subscribed < 0.5   # from the cache at once, not the next put 10 ms later by luck
        replies = [r.ok for r in session.get("snakesense/python-n4/robot", timeout=5.0) if r.ok is not None]
        doc = json.loads(replies[0].payload.to_bytes())
        assert (doc["name"], doc["modules"], doc["api_version"]) == ("python-n4", 4, 1)
    finally:
        publisher.kill()
        publisher.wait(30)
        release_session(session)


def test_sigkill_shows_the_robot_gone(tmp_path, zconf):
    from snakesense.live.zenoh import RobotDirectory

    port = free_port()
    directory = RobotDirectory(session_options(zconf, port))
    publisher = subprocess.Popen(snakesense("run", ROBOT, "--source", f"replay:{MOTION}", "--no-server", "--quiet",
                                            "--publish", "zenoh", "--seconds", "30", *loopback(zconf, connect=port)))
    try:
        deadline = time.monotonic() + 20
        while directory.names() != ["python-n4"]:
            assert time.monotonic() < deadline and publisher.poll() is None
            time.sleep(0.02)
        deadline = time.monotonic() + 10
        while (directory.robots()[0]["status"] or {}).get("frames", 0) < 10:
            assert time.monotonic() < deadline
            time.sleep(0.05)
        robots = directory.robots()
        assert robots[0]["key"] == "snakesense/python-n4" and robots[0]["status"]["state"] == "running"
        killed = time.monotonic()
        os.kill(publisher.pid, signal.SIGKILL)
        while directory.names():
            assert time.monotonic() - killed < GONE_WITHIN_S, "the killed robot still shows alive"
            time.sleep(0.005)
    finally:
        publisher.kill()
        publisher.wait(30)
        directory.close()


def test_three_robots_keep_their_streams_apart(tmp_path, zconf):
    port = free_port()
    session = shared_session(session_options(zconf, port))
    got: dict[str, list[dict]] = {}
    lock = threading.Lock()

    def on_frame(sample):
        with lock:
            got.setdefault(str(sample.key_expr), []).append(json.loads(sample.payload.to_bytes()))

    sub = session.declare_subscriber("snakesense/*/shape", on_frame)
    names = ["alpha", "beta", "gamma"]
    procs = []
    try:
        for k, name in enumerate(names):  # different robots: different rows of the motion, different lengths
            rows = MOTION.read_text().splitlines()
            m = tmp_path / f"{name}.csv"
            m.write_text("\n".join([rows[0]] + rows[1 + 300 * k: 1 + 300 * k + 150 + 25 * k]) + "\n")
            procs.append(subprocess.Popen(snakesense(
                "run", robot_named(tmp_path, name), "--source", f"replay:{m}", "--no-server", "--quiet",
                "--publish", "zenoh", "--record", tmp_path / name, *loopback(zconf, connect=port))))
        for p in procs:
            assert p.wait(60) == 0
        time.sleep(0.3)
    finally:
        for p in procs:
            p.kill()
        sub.undeclare()
        release_session(session)
    assert sorted(got) == [f"snakesense/{n}/shape" for n in names]
    for name in names:
        frames, rows = got[f"snakesense/{name}/shape"], read_shape_csv(tmp_path / name / "shape.csv")
        assert [f["seq"] for f in frames] == list(range(len(rows)))
        assert [f["g"]["xyz_mm"][2] for f in frames] == [float(r["g_z_mm"]) for r in rows]


def test_remote_source_equals_the_local_result(tmp_path, zconf):
    """Samples published by one process, the shape computed in another: the same rows as locally."""
    port = free_port()
    motion = short_motion(tmp_path, 300)
    consumer = subprocess.Popen(snakesense("run", ROBOT, "--source", "zenoh:python-n4", "--fast", "--no-server",
                                           "--quiet", "--record", tmp_path / "remote", *loopback(zconf, listen=port)),
                                stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(1.0)
        subprocess.run(snakesense("run", ROBOT, "--source", f"replay:{motion}", "--no-server", "--quiet", "--publish",
                                  "zenoh", *loopback(zconf, connect=port)), check=True, timeout=60)
        assert consumer.wait(30) == 0, consumer.stderr.read()
    finally:
        consumer.kill()
    subprocess.run(snakesense("run", ROBOT, "--source", f"replay:{motion}", "--fast", "--no-server", "--quiet",
                              "--record", tmp_path / "local"), check=True, timeout=60)
    for name in ("angles.csv", "shape.csv"):
        remote, local = (tmp_path / "remote" / name).read_bytes(), (tmp_path / "local" / name).read_bytes()
        assert remote == local and remote.count(b"\n") == 1 + 300  # the header and every frame of the replay


def test_a_live_remote_source_keeps_the_samples_ages(tmp_path, zconf):
    """Without --fast the workstation's samples are stamped on its own clock less their age at sending, told
    on the samples' clock (a real-time replay's times are its file's, not the publisher's monotonic clock):
    the frames are fresh, not every sensor stale."""
    port = free_port()
    consumer = subprocess.Popen(snakesense("run", ROBOT, "--source", "zenoh:python-n4", "--no-server", "--record",
                                           tmp_path / "remote", *loopback(zconf, listen=port)),
                                stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(1.0)
        subprocess.run(snakesense("run", ROBOT, "--source", f"replay:{short_motion(tmp_path, 200)}", "--no-server",
                                  "--quiet", "--publish", "zenoh", *loopback(zconf, connect=port)), check=True, timeout=60)
        assert consumer.wait(30) == 0, consumer.stderr.read()
    finally:
        consumer.kill()
    status = [row["status"] for row in read_shape_csv(tmp_path / "remote" / "shape.csv")]
    assert len(status) > 150 and status.count("ok") >= 0.9 * len(status), status[:20]


def test_view_serves_a_remote_robot_and_lists_robots(tmp_path, zconf):
    import urllib.request

    port, http = free_port(), free_port()
    publisher = subprocess.Popen(snakesense("run", ROBOT, "--source", f"replay:{MOTION}", "--no-server", "--quiet",
                                            "--publish", "zenoh", "--seconds", "20", *loopback(zconf, listen=port)))
    viewer = subprocess.Popen(snakesense("view", "--port", http, *loopback(zconf, connect=port)),
                              stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 20
        while True:
            try:
                frame = json.loads(urllib.request.urlopen(f"http://127.0.0.1:{http}/api/frame", timeout=2).read())
                break
            except OSError:
                assert time.monotonic() < deadline and viewer.poll() is None
                time.sleep(0.1)
        robot = json.loads(urllib.request.urlopen(f"http://127.0.0.1:{http}/api/robot", timeout=2).read())
        robots = json.loads(urllib.request.urlopen(f"http://127.0.0.1:{http}/api/robots", timeout=2).read())
        assert robot["name"] == "python-n4" and len(frame["joints_deg"]) == 4
        assert [r["name"] for r in robots["robots"]] == ["python-n4"]
        viewer.send_signal(signal.SIGTERM)
        assert viewer.wait(20) == 0
        assert "frames shown" in viewer.stderr.read()
    finally:
        viewer.kill()
        publisher.kill()
        publisher.wait(30)


def test_frames_are_the_servers_bytes_with_the_chain_and_view_serves_them_exactly(tmp_path, zconf):
    """With the chain estimator: every frame on Zenoh is byte for byte what the publisher's /api/frame serves
    (run_s, the chain's fields), valid against FRAME_SCHEMA; snakesense view's /api/frame is one of them."""
    import urllib.request

    jsonschema = pytest.importorskip("jsonschema")
    from snakesense.io.framejson import FRAME_SCHEMA

    port, http, view_http = free_port(), free_port(), free_port()
    session = shared_session(session_options(zconf, port))
    got: dict[int, bytes] = {}
    lock = threading.Lock()

    def on_frame(sample):
        data = sample.payload.to_bytes()
        with lock:
            got[json.loads(data)["seq"]] = data

    sub = session.declare_subscriber("snakesense/python-n4/shape", on_frame)
    publisher = subprocess.Popen(snakesense("run", ROBOT, "--source", f"replay:{MOTION}", "--estimator", "chain",
                                            "--quiet", "--port", http, "--publish", "zenoh", "--seconds", "8",
                                            *loopback(zconf, connect=port)), stderr=subprocess.PIPE, text=True)
    viewer = None
    deadline = time.monotonic() + 30

    def api_frames(where: int, proc: subprocess.Popen, count: int) -> list[bytes]:
        """``count`` responses of GET /api/frame of the server on port ``where`` (run by ``proc``)."""
        out: list[bytes] = []
        while len(out) < count:
            try:
                out.append(urllib.request.urlopen(f"http://127.0.0.1:{where}/api/frame", timeout=2).read())
            except OSError:
                pass
            assert time.monotonic() < deadline and proc.poll() is None, proc.stderr.read()
            time.sleep(0.03)
        return out

    try:
        served = api_frames(http, publisher, 20)
        viewer = subprocess.Popen(snakesense("view", "python-n4", "--port", view_http, "--seconds", "20",
                                             *loopback(zconf, connect=port)), stderr=subprocess.PIPE, text=True)
        viewed = api_frames(view_http, viewer, 10)
        time.sleep(0.3)  # the last frames served have reached this subscriber too
    finally:
        if viewer is not None:
            viewer.kill()
        publisher.kill()
        publisher.wait(30)
        sub.undeclare()
        release_session(session)
    with lock:
        frames = dict(got)
    validator = jsonschema.Draft202012Validator(FRAME_SCHEMA)
    for data in served + viewed:
        doc = json.loads(data)
        assert frames[doc["seq"]] == data  # the very bytes, from both servers
    docs = [json.loads(d) for d in frames.values()]
    for doc in docs:
        validator.validate(doc)
    assert all("chain" in d and "heading_residual_deg" in d["sensors"][0] and d["run_s"] is not None for d in docs)


def test_view_switches_to_another_robot_on_the_view_command(tmp_path, zconf):
    """snakesense view's robot picker: {"cmd": "view", "robot": NAME} shows another robot on the network:
    /api/robot and the frames are then its own, and every WebSocket is closed (1012) so viewers reload."""
    import asyncio
    import urllib.request

    import aiohttp

    port, http = free_port(), free_port()
    two = tmp_path / "beta.toml"
    two.write_text('name = "beta"\nmodules = 2\nd1_mm = 20.0\nd2_mm = 20.0\n')
    publishers = [
        subprocess.Popen(snakesense("run", ROBOT, "--source", f"replay:{MOTION}", "--no-server", "--quiet",
                                    "--publish", "zenoh", "--seconds", "30", *loopback(zconf, listen=port))),
        subprocess.Popen(snakesense("run", two, "--source", "sim", "--no-server", "--quiet", "--publish", "zenoh",
                                    "--seconds", "30", *loopback(zconf, connect=port)))]
    viewer = subprocess.Popen(snakesense("view", "python-n4", "--port", http, *loopback(zconf, connect=port)),
                              stderr=subprocess.PIPE, text=True)

    def get(path: str) -> dict:
        deadline = time.monotonic() + 20
        while True:
            try:
                return json.loads(urllib.request.urlopen(f"http://127.0.0.1:{http}{path}", timeout=2).read())
            except OSError:
                assert time.monotonic() < deadline and viewer.poll() is None, viewer.stderr.read()
                time.sleep(0.1)

    async def command(*messages: dict) -> tuple[list[dict], int | None]:
        replies = []
        async with aiohttp.ClientSession() as session, session.ws_connect(f"ws://127.0.0.1:{http}/ws") as ws:
            for message in messages:
                await ws.send_json(message)
                while True:
                    msg = await asyncio.wait_for(ws.receive(), 15)
                    doc = json.loads(msg.data)
                    if "reply" in doc:
                        replies.append(doc)
                        break
            while not ws.closed:  # frames until the server closes the link
                msg = await asyncio.wait_for(ws.receive(), 5)
                if msg.type in (aiohttp.WSMsgType.CLOSE, aiohttp.WSMsgType.CLOSED):
                    break
            return replies, ws.close_code

    try:
        assert len(get("/api/frame")["joints_deg"]) == 4
        deadline = time.monotonic() + 20
        while [r["name"] for r in get("/api/robots")["robots"]] != ["beta", "python-n4"]:
            assert time.monotonic() < deadline
            time.sleep(0.1)
        robots = get("/api/robots")
        assert robots["showing"] == "python-n4" and robots["switchable"] is True
        replies, code = asyncio.run(command({"cmd": "view", "robot": "nobody"}, {"cmd": "view", "robot": "beta"}))
        assert replies[0]["ok"] is False and "nobody" in replies[0]["error"]
        assert replies[1] == {"reply": "view", "ok": True, "robot": "beta"} and code == 1012
        assert get("/api/robot")["name"] == "beta" and get("/api/robots")["showing"] == "beta"
        while len(get("/api/frame")["joints_deg"]) != 2:  # the frames of the robot shown now
            assert time.monotonic() < deadline
            time.sleep(0.05)
    finally:
        viewer.kill()
        for p in publishers:
            p.kill()
            p.wait(30)
