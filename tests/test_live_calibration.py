"""The live reference-pose calibration (snakesense.calibration.live, the pipeline's and the server's
``calibrate`` command, the viewer's Calibrate button): hold still, progress in the frames, the stillness
check, before/after twist in the reply, the file next to the recording, applied at once."""

import asyncio
import dataclasses
import json
import threading
import time
import urllib.request

import aiohttp
import numpy as np
import pytest

from snakesense import Robot, Tool
from snakesense.live.pipeline import Pipeline
from snakesense.live.session import live
from snakesense.model.calibration import read_calibration
from snakesense.sim.sensors import load_profile
from snakesense.sim.source import SimSource

WAIT_S = 30.0


def robot():
    return Robot(modules=3, d1_mm=30.0, d2_mm=30.0, tool=Tool((0, 0, 40), (0, 0, 0)), name="live-cal")


def source(r, motion="still", seconds=None, seed=61):
    profile = dataclasses.replace(load_profile(None), mounting_misalignment_max_deg=3.0)
    return SimSource(r, profile=profile, motion=motion, seed=seed, seconds=seconds)


def run_with(commander, r, src, tmp_path, record=None):
    """Run a pipeline on ``src`` until it ends, ``commander(pipeline)`` in another thread."""
    pipeline = Pipeline(r, src, rate_hz=100.0, record_root=tmp_path)
    if record is not None:
        pipeline.start_recording(record)
    thread = threading.Thread(target=commander, args=(pipeline,))
    thread.start()
    try:
        pipeline.run(seconds=WAIT_S)
    finally:
        thread.join(WAIT_S)
        pipeline.close()
        src.close()
    return pipeline


def test_the_pipeline_calibrates_on_command_writes_the_file_into_the_recording_and_applies_it(tmp_path):
    r = robot()
    replies, twist = {}, {}

    def mean_twist(pipeline):
        """Each joint's twist averaged over 0.5 s of frames (the WT901's heading noise averages out)."""
        seen = []
        for _ in range(50):
            seen.append(pipeline.last.shape.twist_deg.copy())
            time.sleep(0.01)
        return np.abs(np.mean(seen, axis=0)).max()

    def commander(pipeline):
        time.sleep(0.2)
        twist["before"] = mean_twist(pipeline)
        future = pipeline.submit({"cmd": "calibrate", "seconds": 1.0})
        replies["busy"] = pipeline.submit({"cmd": "calibrate"}).result(WAIT_S)
        replies["done"] = future.result(WAIT_S)
        twist["after"] = mean_twist(pipeline)
        replies["bad"] = pipeline.submit({"cmd": "calibrate", "seconds": 0.1}).result(WAIT_S)

    pipeline = run_with(commander, r, source(r, seconds=5.0), tmp_path, record=tmp_path / "run1")
    done = replies["done"]
    assert done["ok"], done
    assert replies["busy"] == {"ok": False, "error": "a calibration is already running: hold still"}
    assert "seconds must be a number in 0.5..60" in replies["bad"]["error"]
    path = tmp_path / "run1" / done["file"].rsplit("/", 1)[1]
    assert done["file"] == str(path.resolve()) and path.name.startswith("calibration-")
    cal = read_calibration(path)
    assert cal.robot == "live-cal" and cal.frames == done["frames"] == 100
    assert len(done["twist_before_deg"]) == 3 and max(abs(t) for t in done["twist_after_deg"]) < 0.01
    # applied at once: the pipeline's robot has the file's mountings, and the twist is gone
    assert [s.rpy_deg for s in pipeline.robot.sensors] == [s.rpy_deg for s in cal.sensors]
    assert max(abs(t) for t in done["twist_before_deg"]) > 1.0
    assert twist["before"] > 1.0 and twist["after"] < 0.5


def test_a_robot_that_moves_is_refused_and_nothing_changes(tmp_path):
    r = robot()
    replies = {}

    def commander(pipeline):
        time.sleep(0.2)
        replies["done"] = pipeline.submit({"cmd": "calibrate", "seconds": 1.0}).result(WAIT_S)

    pipeline = run_with(commander, r, source(r, motion="random", seconds=3.0), tmp_path)
    assert replies["done"]["ok"] is False and "not still" in replies["done"]["error"]
    assert "tilt spread" in replies["done"]["error"] and pipeline.robot == r
    assert list(tmp_path.iterdir()) == []


def test_the_viewer_s_calibrate_message_shows_progress_and_the_result(tmp_path):
    """The server's side of the Calibrate button: frames carry the progress, the reply the twists,
    /api/robot the new mountings."""
    r = robot()
    stop = threading.Event()
    ready = threading.Event()
    started = {}

    def on_started(pipeline, server):
        started["server"] = server
        ready.set()

    result = {}
    thread = threading.Thread(target=lambda: result.setdefault("run", live(
        r, source(r), port=0, stop=stop, on_started=on_started, record=str(tmp_path / "rec"))))
    thread.start()
    try:
        assert ready.wait(WAIT_S)
        url = started["server"].base_url

        async def script():
            async with aiohttp.ClientSession() as session:
                async with session.ws_connect(url + "ws") as ws:
                    await ws.send_str(json.dumps({"cmd": "calibrate", "seconds": 1}))
                    progress, reply = [], None
                    while reply is None:
                        msg = json.loads((await asyncio.wait_for(ws.receive(), WAIT_S)).data)
                        if "reply" in msg:
                            reply = msg
                        elif "calibration" in msg:
                            progress.append(msg["calibration"])
                    await ws.send_str(json.dumps({"cmd": "calibrate", "seconds": "3"}))
                    bad = json.loads((await asyncio.wait_for(ws.receive_str(), WAIT_S)))
                    while "reply" not in bad:
                        bad = json.loads((await asyncio.wait_for(ws.receive_str(), WAIT_S)))
                    return progress, reply, bad

        progress, reply, bad = asyncio.run(asyncio.wait_for(script(), WAIT_S))
        with urllib.request.urlopen(url + "api/robot", timeout=WAIT_S) as resp:
            description = json.loads(resp.read())
    finally:
        stop.set()
        thread.join(WAIT_S)
    assert reply["reply"] == "calibrate" and reply["ok"], reply
    assert progress and progress[0]["state"] == "hold still" and progress[-1]["total_s"] == 1.0
    assert all(0 <= p["done_s"] <= 1.0 for p in progress)
    assert [d["done_s"] for d in progress] == sorted(d["done_s"] for d in progress)
    cal = read_calibration(reply["file"])
    assert reply["file"].startswith(str((tmp_path / "rec").resolve()))
    assert [s["rpy_deg"] for s in description["sensors"]] == [list(s.rpy_deg) for s in cal.sensors]
    assert bad["ok"] is False and "seconds" in bad["error"]


@pytest.mark.parametrize("message, error", [
    ({"cmd": "calibrate", "seconds": 0.1}, '"seconds" must be a number of seconds in 0.5..60'),
    ({"cmd": "calibrate", "level_base": 1}, '"level_base" must be true or false'),
])
def test_the_server_checks_the_calibrate_message(message, error):
    from snakesense.live.server import Server

    srv = Server(robot(), port=0)
    srv.start()
    try:
        async def script():
            async with aiohttp.ClientSession() as session:
                async with session.ws_connect(srv.base_url + "ws") as ws:
                    await ws.send_str(json.dumps(message))
                    first = json.loads(await asyncio.wait_for(ws.receive_str(), WAIT_S))
                    await ws.send_str(json.dumps({"cmd": "calibrate"}))
                    second = json.loads(await asyncio.wait_for(ws.receive_str(), WAIT_S))
                    return first, second

        first, second = asyncio.run(asyncio.wait_for(script(), WAIT_S))
    finally:
        srv.close()
    assert first == {"reply": "calibrate", "ok": False, "error": error}
    assert second == {"reply": "calibrate", "ok": False, "error": "calibration is not available"}


def test_a_missing_or_mostly_stale_sensor_fails_the_live_calibration(tmp_path):
    from types import SimpleNamespace

    from snakesense.calibration.live import LiveCalibration

    r = robot()
    still = np.zeros((4, 3))
    collector = LiveCalibration(r, seconds=1.0, rate_hz=100.0)
    done = False
    for k in range(100):
        state = ("ok", "ok", "stale" if k % 3 == 0 else "ok", "ok")
        done = collector.add(SimpleNamespace(t_s=k / 100, euler_deg=still + 0.01 * np.sin(k), state=state))
    assert done
    outcome = collector.finish(tmp_path)
    assert outcome.robot is None and "sensor P2 was stale" in outcome.reply["error"] and not list(tmp_path.iterdir())
    collector = LiveCalibration(r, seconds=1.0, rate_hz=100.0)
    assert collector.add(SimpleNamespace(t_s=0.0, euler_deg=still, state=("ok", "missing", "ok", "ok")))
    assert collector.finish(tmp_path).reply == {"ok": False, "error": "sensor P1 missing during the calibration: "
                                                                        "every sensor must be heard"}
