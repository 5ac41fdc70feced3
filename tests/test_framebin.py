"""Binary frames (io/framebin.py, docs/api.md "Binary frames"): the same document as the JSON, the
layout's bytes, bad bytes refused, /ws?encoding=binary, and the test vectors the viewer's decoder
is tested on (testdata/frames/, web/src/binary.test.ts)."""

import asyncio
import json
import math
import os
import struct
from pathlib import Path

import aiohttp
import numpy as np
import pytest

from snakesense import Robot, Sensor, Tool
from snakesense.io.framebin import (BINARY_MAGIC, BINARY_VERSION, BinaryFrameError, BinaryLayout, FrameBinaryEncoder,
                                    binary_from_json, decode_frame_binary, json_from_binary,
                                    paused_binary)
from snakesense.io.framejson import FrameEncoder, paused_copy

from test_server import Frames, get, run_async, same_document, strict_json, wait_until, ws_session

VECTORS = Path(__file__).resolve().parents[1] / "testdata" / "frames"


@pytest.fixture
def robot():
    sensors = tuple(Sensor(i, node=i) for i in range(4))
    return Robot(modules=3, d1_mm=[20.0, 25.0, 30.0], d2_mm=25.0, tool=Tool((0, 0, 40), (0, 0, 10)), name="bin",
                 sensors=sensors)


class Health:
    """A chain estimator's health of one frame, by hand (the encoders read these fields)."""

    def __init__(self, n):
        self.heading_residual_deg = np.array([0.4, np.nan, 12.5, -3.0][:n + 1] + [0.0] * max(0, n - 3))
        self.distrusted = np.array([False, False, True, False][:n + 1] + [False] * max(0, n - 3))
        self.unobservable = np.array([False, True, False][:n] + [False] * max(0, n - 3))
        self.cost, self.iterations, self.at_limit_count, self.converged = 3.25, 4, 1, True


def parts(result, **kw):
    f = result.frame
    args = dict(run_s=result.run_s, health=None, calibration=None)
    args.update(kw)
    return (f.t_s, f.seq, result.shape, f.age_ms, f.state, result.latency_ms, f.degraded, result.recording), args


@pytest.mark.parametrize("heard", [None, [0, 1, 3], [1, 2, 3], []], ids=["all", "P2 missing", "P0 missing", "none"])
def test_a_binary_frame_is_the_json_document(robot, heard):
    frames = Frames(robot, heard=heard)
    encoder, binary = FrameEncoder(robot.modules), FrameBinaryEncoder(robot.modules)
    for _ in range(3):
        result = frames.next()
        data = binary.encode(result)
        assert len(data) == BinaryLayout(3, False).size == 40 + 8 * (6 + 24 + 4 + 3) + 4
        doc = decode_frame_binary(data)
        assert same_document(strict_json(encoder.encode(result)), doc, 1e-6), doc
        assert doc["seq"] == result.frame.seq and doc["t_s"] == result.frame.t_s  # exact: float64, no rounding
        assert decode_frame_binary(binary_from_json(FrameBinaryEncoder(3), encoder.encode(result))) == \
            strict_json(encoder.encode(result))  # from another process's JSON: the JSON's very numbers
        assert json_from_binary(FrameEncoder(3), data) == encoder.encode(result)  # /api/frame's, byte for byte


def test_chain_health_calibration_and_flags_in_a_binary_frame(robot):
    frames = Frames(robot, heard=[0, 1, 3])
    frames.next()
    result = frames.next()
    result.recording = True
    calibration = {"state": "collecting", "done_s": 1.5, "total_s": 3.0}
    args, kw = parts(result, health=Health(3), calibration=calibration)
    json_doc = strict_json(FrameEncoder(3).encode_parts(*args, **kw))
    data = FrameBinaryEncoder(3).encode_parts(*args, **kw)
    doc = decode_frame_binary(data)
    assert same_document(json_doc, doc, 1e-6), (json_doc, doc)
    assert doc["chain"] == {"iterations": 4, "converged": True, "cost": 3.25, "at_limit": 1, "unobservable": [2]}
    assert [s["distrusted"] for s in doc["sensors"]] == [False, False, True, False]
    assert doc["calibration"] == calibration and doc["recording"] and doc["degraded"] and not doc["paused"]
    assert json_from_binary(FrameEncoder(3), data) == FrameEncoder(3).encode_parts(*args, **kw)
    assert json_from_binary(FrameEncoder(3), paused_binary(data)) == paused_copy(FrameEncoder(3).encode_parts(*args, **kw))
    paused = decode_frame_binary(paused_binary(data))
    assert paused["paused"] and dict(paused, paused=False) == doc
    assert decode_frame_binary(binary_from_json(FrameBinaryEncoder(3), paused_copy(FrameEncoder(3).encode_parts(
        *args, **kw))))["paused"]


def test_the_layout_is_the_documented_one(robot):
    result = Frames(robot).next()
    data = FrameBinaryEncoder(3).encode(result)
    magic, version, flags, n, seq, t_s, run_s, latency = struct.unpack_from("<4sBBHQddd", data)
    assert (magic, version, flags, n, seq) == (BINARY_MAGIC, BINARY_VERSION, 0, 3, 0)
    assert (t_s, run_s, latency) == (result.frame.t_s, result.run_s, result.latency_ms)
    f = np.frombuffer(data, "<f8", 2 * 3 + 6 * 4 + 4 + 3, 40)
    assert np.array_equal(f[:6], result.shape.joint_deg.ravel())
    assert np.array_equal(f[6:30].reshape(4, 6), np.hstack([result.shape.xyz_mm, result.shape.rpy_deg]))
    assert np.array_equal(f[30:34], result.frame.age_ms) and np.array_equal(f[34:37], result.shape.twist_deg)
    assert data[40 + 8 * 37:] == bytes(4)  # four sensors ok


@pytest.mark.parametrize("damage, message", [
    (lambda d: d[:39], "at least 40 bytes"),
    (lambda d: b"XXXX" + d[4:], "magic"),
    (lambda d: d[:4] + bytes([2]) + d[5:], "version 2"),
    (lambda d: d[:-1], "has 340 bytes, got 339"),
    (lambda d: d[:-1] + bytes([7]), "status code above 2"),
    (lambda d: d[:5] + bytes([d[5] | 16]) + d[6:], "calibration flag is set"),
])
def test_bytes_that_are_not_a_binary_frame_are_refused_by_name(robot, damage, message):
    data = FrameBinaryEncoder(3).encode(Frames(robot).next())
    with pytest.raises(BinaryFrameError, match=message):
        decode_frame_binary(damage(data))


# ---- /ws?encoding=binary ----

@pytest.fixture
def server(robot):
    from snakesense.live.server import Server

    with Server(robot, port=0, static_dir=Path("/nonexistent")) as s:
        yield s


def test_ws_binary_frames_beside_json_clients(server, robot):
    frames = Frames(robot, heard=[0, 1, 3])

    async def script():
        async with aiohttp.ClientSession() as session:
            async with session.ws_connect(server.base_url + "ws?encoding=binary") as wb, \
                    session.ws_connect(server.base_url + "ws?encoding=json") as wj, \
                    session.ws_connect(server.base_url + "ws") as wd:
                loop = asyncio.get_running_loop()
                while server._binary_clients != 1 or len(server._clients) != 3:
                    await asyncio.sleep(0.01)
                got = []
                for _ in range(3):
                    await loop.run_in_executor(None, server.on_result, frames.next())
                    msgs = [await asyncio.wait_for(w.receive(), 20) for w in (wb, wj, wd)]
                    got.append(msgs)
                await wb.send_str(json.dumps({"cmd": "pause"}))
                reply = await asyncio.wait_for(wb.receive(), 20)
                paused = await asyncio.wait_for(wb.receive(), 20)
                return got, reply, paused

    got, reply, paused = run_async(script())
    for binary, text, default in got:
        assert binary.type == aiohttp.WSMsgType.BINARY and text.type == default.type == aiohttp.WSMsgType.TEXT
        assert text.data == default.data  # the JSON unchanged, also without ?encoding
        assert same_document(strict_json(text.data), decode_frame_binary(binary.data), 1e-6)
    assert [decode_frame_binary(g[0].data)["seq"] for g in got] == [0, 1, 2]
    assert reply.type == aiohttp.WSMsgType.TEXT and strict_json(reply.data)["paused"] is True  # replies are JSON text
    assert paused.type == aiohttp.WSMsgType.BINARY and decode_frame_binary(paused.data)["paused"] is True
    assert strict_json(get(server.base_url + "api/frame")[2])["paused"] is True  # /api/frame stays JSON


def test_each_encoding_is_made_once_per_frame_when_needed_and_the_other_from_it(server, robot):
    frames = Frames(robot)
    result = frames.next()
    server.on_result(result)  # no client: the binary frame only (the cheaper)
    wait_until(lambda: server._latest is not None)
    assert server._latest.data is None and server._latest.binary is not None
    assert get(server.base_url + "api/frame")[2] == FrameEncoder(3).encode(result)  # byte for byte, made on request

    async def script():
        async with aiohttp.ClientSession() as session:
            async with session.ws_connect(server.base_url + "ws?encoding=json") as wj:
                await asyncio.wait_for(wj.receive(), 20)  # the latest frame
                loop = asyncio.get_running_loop()
                later = frames.next()
                await loop.run_in_executor(None, server.on_result, later)
                text = await asyncio.wait_for(wj.receive(), 20)
                item = server._latest
                assert item.binary is None and item.data == text.data.encode()  # a JSON client only: JSON only
                async with session.ws_connect(server.base_url + "ws?encoding=binary") as wb:
                    first = await asyncio.wait_for(wb.receive(), 20)  # the latest, made from its JSON
                    return later, text, first

    later, text, first = run_async(script())
    assert first.type == aiohttp.WSMsgType.BINARY
    assert decode_frame_binary(first.data) == strict_json(text.data)
    status, _, body = get(server.base_url + "ws?encoding=xml")
    assert status == 400 and "expected one of json, binary" in strict_json(body)["error"]


# ---- the viewer's test vectors ----

def vectors(robot):
    """(name, binary bytes, JSON bytes) of the frames web/src/binary.test.ts decodes."""
    frames = Frames(robot, heard=[0, 1, 3])
    out = []
    result = frames.next()
    out.append(("n3-missing", FrameBinaryEncoder(3).encode(result), FrameEncoder(3).encode(result)))
    frames.heard = [0, 1, 2, 3]
    result = frames.next()
    frames.heard = [0, 1, 2]
    for _ in range(6):  # 60 ms without P3: stale
        result = frames.next()
    result.recording = True
    calibration = {"state": "collecting", "done_s": 1.5, "total_s": 3.0}
    args, kw = parts(result, health=Health(3), calibration=calibration)
    out.append(("n3-chain-stale", paused_binary(FrameBinaryEncoder(3).encode_parts(*args, **kw)),
                paused_copy(FrameEncoder(3).encode_parts(*args, **kw))))
    big = Robot(modules=50, d1_mm=25.0, d2_mm=25.0, tool=Tool((0, 0, 40)))
    result = Frames(big).next()
    out.append(("n50", FrameBinaryEncoder(50).encode(result), FrameEncoder(50).encode(result)))
    return out


def test_the_viewers_test_vectors_are_what_the_encoders_write(robot):
    """testdata/frames/NAME.bin and NAME.json; SNAKESENSE_WRITE_VECTORS=1 rewrites them."""
    for name, binary, text in vectors(robot):
        if os.environ.get("SNAKESENSE_WRITE_VECTORS") == "1":
            VECTORS.mkdir(exist_ok=True)
            (VECTORS / f"{name}.bin").write_bytes(binary)
            (VECTORS / f"{name}.json").write_bytes(text + b"\n")
        assert (VECTORS / f"{name}.bin").read_bytes() == binary, name
        assert (VECTORS / f"{name}.json").read_bytes() == text + b"\n", name
        assert same_document(strict_json(text), decode_frame_binary(binary), 1e-6)
    assert math.isnan(decode_frame_binary((VECTORS / "n3-missing.bin").read_bytes())["g"]["xyz_mm"][0] or math.nan)
