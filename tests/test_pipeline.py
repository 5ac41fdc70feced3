"""The live pipeline (snakesense.live.pipeline) and `snakesense run` (snakesense.cli.run) on replayed recordings."""

import math
import os
import re
import select
import signal
import subprocess
import sys
import threading
import time

import can
import numpy as np
import pytest

from snakesense import FrameAssembler, Robot, _core
from snakesense.estimators import DirectEstimator, make_estimator
from snakesense.estimators.files import run_shape
from snakesense.io.csv import angles_header, read_angles, shape_columns
from snakesense.live.pipeline import Pipeline, Window
from snakesense.live.recorder import Recorder
from snakesense.model.calibration import CalibrationError, load_calibration
from snakesense.sources import DEG_PER_LSB, Sample, open_source

WAIT_S = 30.0
ROBOT_TOML = 'name = "test-n{n}"\nmodules = {n}\nd1_mm = 25.0\nd2_mm = 30.0\n[tool]\nxyz_mm = [0, 0, 40]\n'


def sensor_angles(t_s, sensors):
    """Smooth test angles (T, sensors, 3) in degrees at times t_s (T,)."""
    t = np.asarray(t_s)[:, None]
    i = np.arange(sensors)[None, :]
    return np.stack([25 * np.sin(0.9 * t + 0.4 * i), 20 * np.sin(0.6 * t + 0.3 * i),
                     30 * np.cos(0.4 * t + 0.2 * i)], axis=2)


def write_angles_csv(path, modules, seconds, rate_hz=100.0, t0_s=1000.0):
    t_s = t0_s + np.arange(round(seconds * rate_hz)) / rate_hz
    e = sensor_angles(t_s, modules + 1).reshape(len(t_s), -1)
    robot = Robot(modules=modules)
    np.savetxt(path, np.column_stack([t_s, e]), delimiter=",", header=",".join(angles_header(robot)),
               comments="", fmt="%.6f")
    return t_s


def write_can_log(path, modules, seconds, rate_hz=100.0, silent_from_s=None, silent_node=None):
    """A candump .log of snakesense Euler frames from nodes 0..modules at rate_hz; node
    ``silent_node`` sends nothing from ``silent_from_s`` on (seconds from the start)."""
    t0 = 5000.0
    writer = can.CanutilsLogWriter(str(path), channel="can0")
    try:
        for k in range(round(seconds * rate_hz)):
            t = k / rate_hz
            angles = sensor_angles([t], modules + 1)[0]
            for node in range(modules + 1):
                if node == silent_node and t >= silent_from_s:
                    continue
                raw = [int(round(a / DEG_PER_LSB)) for a in angles[node]]
                can_id, data = _core.can_pack("euler", node, raw, k % 256, 0)
                writer.on_message_received(can.Message(timestamp=t0 + t + node * 1e-5, arbitration_id=can_id,
                                                       data=data, is_extended_id=False, channel="can0"))
    finally:
        writer.stop()
    return t0


class Collect:
    """An output that keeps a copy of what it is given."""

    def __init__(self, on_result=None):
        self.results = []
        self.closed = False
        self._hook = on_result

    def on_result(self, result):
        self.results.append((result.frame, result.shape.g_xyz_mm.copy(), result.shape.joint_deg.copy(),
                             result.latency_ms))
        if self._hook is not None:
            self._hook(result)

    def close(self):
        self.closed = True


@pytest.fixture
def robot3():
    return Robot(modules=3, d1_mm=25.0, d2_mm=30.0)


# ---- estimator and calibration hooks ----

def test_unknown_estimator_lists_the_available_ones(robot3):
    with pytest.raises(ValueError, match=r"unknown estimator 'kalman'; available: chain, direct$"):
        make_estimator("kalman", robot3)
    assert isinstance(make_estimator("direct", robot3), DirectEstimator)


def test_a_missing_calibration_file_is_named(tmp_path):
    with pytest.raises(CalibrationError, match="cal.toml: calibration file not found"):
        load_calibration(tmp_path / "cal.toml")


def test_direct_estimator_computes_what_robot_shape_computes_and_masks_a_missing_sensor():
    robot = Robot(modules=5, d1_mm=25.0, d2_mm=30.0)
    angles = sensor_angles([0.7], 6)[0]
    full = robot.shape(angles)
    estimator = DirectEstimator(robot)
    out = robot.empty_shape()
    for missing in (0, 2, 5):
        assembler = FrameAssembler(robot)
        for p in range(6):
            if p != missing:
                assembler.add(Sample(1.0, p, "euler", tuple(angles[p]), None, 0))
        frame = assembler.frame(1.0)
        assert frame.state[missing] == "missing" and frame.degraded
        estimator.estimate(frame, out)
        for j in range(1, 6):  # joint j links sensors j-1 and j
            if missing in (j - 1, j):
                assert np.isnan(out.joint_deg[j - 1]).all() and np.isnan(out.twist_deg[j - 1])
            else:
                np.testing.assert_allclose(out.joint_deg[j - 1], full.joint_deg[j - 1], atol=1e-9)
        below = max(missing - 1, 0)  # bodies P1..P(missing-1) do not depend on the missing sensor
        np.testing.assert_allclose(out.xyz_mm[:below], full.xyz_mm[:below], atol=1e-9)
        assert np.isnan(out.xyz_mm[below:]).all() and np.isnan(out.rpy_deg[below:]).all()
    assembler = FrameAssembler(robot)
    for p in range(6):
        assembler.add(Sample(1.0, p, "euler", tuple(angles[p]), None, 0))
    estimator.estimate(assembler.frame(1.0), out)
    np.testing.assert_allclose(out.buffer, full.buffer, atol=1e-12)


def test_window_percentiles_ignore_nan_and_keep_the_last_values():
    w = Window(4)
    assert all(math.isnan(v) for v in w.percentiles())
    for v in [100.0, float("nan"), 1.0, 2.0, 3.0, 4.0]:
        w.add(v)
    assert w.count == 5
    assert sorted(w.values().tolist()) == [1.0, 2.0, 3.0, 4.0]  # 100 fell out of the ring
    assert w.percentiles([0, 100]) == [1.0, 4.0]


# ---- the pipeline on replays ----

def test_frames_come_out_at_the_set_rate_from_a_realtime_replay(tmp_path, robot3):
    csv = tmp_path / "angles.csv"
    write_angles_csv(csv, 3, seconds=1.5)
    rate_hz = 50.0
    collect = Collect()
    with open_source(f"replay:{csv}", robot3) as source:
        pipeline = Pipeline(robot3, source, rate_hz=rate_hz, outputs=[collect])
        stats = pipeline.run(seconds=WAIT_S)
        pipeline.close()
    assert stats.ended == "source ended" and collect.closed
    n = len(collect.results)
    expected = 1.5 * rate_hz
    assert 0.6 * expected <= n <= expected + 2, n  # generous: a loaded machine skips ticks, never adds them
    frames = [r[0] for r in collect.results]
    assert [f.seq for f in frames] == list(range(n))
    dt = np.diff([f.t_s for f in frames])
    assert np.all(dt > 0)
    assert abs(np.median(dt) - 1 / rate_hz) < 0.2 / rate_hz  # ticks a period apart on the recording's clock
    assert stats.frames == n and stats.skipped + n >= 0.9 * expected - 2
    latencies = np.array([r[3] for r in collect.results])
    assert np.all(np.isfinite(latencies)) and np.all(latencies >= 0)  # arrival -> result, measured every cycle
    assert stats.latency_ms.count == n and stats.cycle_ms.count == n
    # the shape of each frame is that of its sensors' angles
    for frame, g, joints, _ in collect.results[::10]:
        np.testing.assert_allclose(g, robot3.shape(frame.euler_deg).g_xyz_mm, atol=1e-9)


@pytest.mark.parametrize("fast", [False, True], ids=["realtime", "fast"])
def test_run_s_is_the_time_since_the_run_started(tmp_path, robot3, fast):
    """Each result's run_s is its frame's time less the run's start on the source's clock (the
    replay's first row at 1000 s): what the viewer shows, rather than the source's clock."""
    csv = tmp_path / "angles.csv"
    t_s = write_angles_csv(csv, 3, seconds=0.3, t0_s=1000.0)
    got = []

    class Keep:
        def on_result(self, result):
            got.append((result.frame.t_s, result.run_s))

        def close(self):
            pass

    with open_source(f"replay:{csv}", robot3, fast=fast) as source:
        Pipeline(robot3, source, rate_hz=100.0, outputs=[Keep()]).run(seconds=WAIT_S)
    assert len(got) >= 10  # of 30 rows: a loaded machine skips ticks (16 seen once); run_s is the point
    assert got[0][1] == pytest.approx(0.0, abs=1e-3) and got[0][0] == pytest.approx(t_s[0], abs=1e-3)
    for t, run_s in got:
        assert run_s == pytest.approx(t - 1000.0, abs=1e-3)


def test_a_sensor_that_stops_is_reported_stale_within_max_age_and_the_run_goes_on(tmp_path, robot3):
    log = tmp_path / "stops.log"
    silent_from_s, max_age_ms, rate_hz = 0.8, 50.0, 100.0
    t0 = write_can_log(log, 3, seconds=1.6, silent_from_s=silent_from_s, silent_node=2)
    collect = Collect()
    with open_source(f"replay:{log}", robot3) as source:
        pipeline = Pipeline(robot3, source, rate_hz=rate_hz, max_age_ms=max_age_ms, outputs=[collect])
        stats = pipeline.run(seconds=WAIT_S)
        pipeline.close()
    assert stats.ended == "source ended"
    frames = [r[0] for r in collect.results]
    last_sample = t0 + silent_from_s - 1 / rate_hz + 2e-5  # node 2's last frame
    before = [f for f in frames if f.t_s <= last_sample + max_age_ms / 1000 - 2 / rate_hz]
    after = [f for f in frames if f.t_s > last_sample + max_age_ms / 1000 + 1 / rate_hz]
    assert len(before) > 30 and len(after) > 30  # and the run went on to the end of the recording
    for f in frames[2:]:  # each frame tells the state at its own time: stale once older than max_age_ms
        silent_ms = (f.t_s - last_sample) * 1000
        if silent_ms > max_age_ms + 0.01:
            assert f.state == ("ok", "ok", "stale", "ok") and f.degraded, (silent_ms, f.state)
            assert f.age_ms[2] == pytest.approx(silent_ms, abs=0.01)
        elif f.age_ms[2] < max_age_ms - 0.01:
            assert f.state == ("ok",) * 4, (silent_ms, f.state)
    assert stats.degraded == sum(f.degraded for f in frames)
    # a stale sensor keeps its last angles: the shape is still computed
    assert all(np.isfinite(g).all() for _, g, _, _ in collect.results[-20:])



def test_a_recording_names_the_stale_sensor_in_each_row_and_holds_the_twist(tmp_path, robot3):
    log = tmp_path / "stops.log"
    write_can_log(log, 3, seconds=1.6, silent_from_s=0.8, silent_node=2)
    collect = Collect()
    with open_source(f"replay:{log}", robot3) as source:
        pipeline = Pipeline(robot3, source, rate_hz=100.0, max_age_ms=50.0, outputs=[collect])
        pipeline.start_recording(tmp_path / "rec")
        stats = pipeline.run(seconds=WAIT_S)
        pipeline.close()
    recorded = [r[0] for r in collect.results if "missing" not in r[0].state]
    want = ["degraded:P2" if f.state == ("ok", "ok", "stale", "ok") else "ok" for f in recorded]
    assert all(f.state in (("ok",) * 4, ("ok", "ok", "stale", "ok")) for f in recorded)
    assert want.count("degraded:P2") > 30 and want.count("ok") > 30
    for name in ("angles.csv", "shape.csv"):
        lines = (tmp_path / "rec" / name).read_text().splitlines()
        assert lines[0].endswith(",status")
        assert [line.rsplit(",", 1)[1] for line in lines[1:]] == want, name
    columns = shape_columns(robot3)
    table = np.loadtxt(tmp_path / "rec" / "shape.csv", delimiter=",", skiprows=1, ndmin=2, usecols=range(len(columns)))
    with read_angles(tmp_path / "rec" / "angles.csv", robot3) as reader:
        angles = np.concatenate([c.angles for c in reader])
    twist = table[:, [columns.index(f"j{j}_twist_deg") for j in range(1, 4)]]
    np.testing.assert_allclose(twist, robot3.shape(angles).twist_deg, atol=1e-4)
    assert np.abs(twist).max() > 0.01  # the test angles are not U-joint rotations: the twist is there to see
    assert stats.degraded >= want.count("degraded:P2")


def test_a_slow_cycle_is_an_overrun_and_its_ticks_are_skipped_not_queued(tmp_path, robot3):
    csv = tmp_path / "angles.csv"
    write_angles_csv(csv, 3, seconds=1.0)
    rate_hz = 50.0
    period = 1 / rate_hz

    def slow(result):
        if result.frame.seq == 10:
            time.sleep(3.5 * period)

    collect = Collect(slow)
    with open_source(f"replay:{csv}", robot3) as source:
        pipeline = Pipeline(robot3, source, rate_hz=rate_hz, outputs=[collect])
        stats = pipeline.run(seconds=WAIT_S)
    assert stats.overruns >= 1 and stats.skipped >= 2
    t = [r[0].t_s for r in collect.results]
    assert t[11] - t[10] >= 3 * period  # no burst of late frames to catch up:
    t = np.array(t)
    assert np.min(t[2:] - t[:-2]) > period  # at most one frame a tick (ticks stay on their grid)


def test_a_run_that_cannot_keep_up_says_so_in_the_status_line_summary_and_api_status(tmp_path, robot3):
    """Overruns and skipped ticks are the machine's doing, not the sensors': the status line puts
    "falling behind: N overruns, M ticks skipped" first, the summary and /api/status say so
    (falling_behind), and the frames' sensors stay ok (each frame has the newest samples)."""
    import io

    from snakesense.cli.run import StatusLine, _summary
    from snakesense.live.session import pipeline_status

    csv = tmp_path / "angles.csv"
    write_angles_csv(csv, 3, seconds=0.6)

    def slow(result):
        if result.frame.seq in (10, 20):
            time.sleep(0.035)  # 3.5 periods

    collect = Collect(slow)
    with open_source(f"replay:{csv}", robot3) as source:
        pipeline = Pipeline(robot3, source, rate_hz=100.0, outputs=[collect])
        stats = pipeline.run(seconds=WAIT_S)
        status = pipeline_status(pipeline, source)
    assert stats.overruns >= 2 and stats.skipped >= 4 and stats.falling_behind()
    assert status["falling_behind"] is True and status["overruns"] == stats.overruns
    line = StatusLine(pipeline, io.StringIO(), tty=False).line(pipeline.last)
    assert line.split("  ")[1] == f"falling behind: {stats.overruns} overruns, {stats.skipped} ticks skipped", line
    assert all(r[0].state == ("ok",) * 4 for r in collect.results[1:])
    out = io.StringIO()
    _summary(out, "snakesense", pipeline, None)
    assert f"falling behind: {stats.overruns} overruns, {stats.skipped} ticks skipped, 0 degraded frames" \
        in out.getvalue()
    assert not stats.falling_behind(time.monotonic() + 10.0)  # "falling behind" is about the last 5 s
    # a lone late tick is not falling behind: it takes 1 % of the ticks (5 in 5 s at 100 Hz)
    from snakesense.live.pipeline import PipelineStats

    lone = PipelineStats(frames=1000, skipped=3, period_s=0.01)
    lone.note_behind(100.0, 3)
    assert not lone.falling_behind(100.5) and not lone.fell_behind()
    lone.note_behind(101.0, 2)
    assert lone.falling_behind(101.5) and not lone.falling_behind(106.5)
    lone.skipped = 20
    assert lone.fell_behind()

    with open_source(f"replay:{csv}", robot3, fast=True) as source:  # a run that kept up
        pipeline = Pipeline(robot3, source, rate_hz=100.0)
        pipeline.run(seconds=WAIT_S)
        assert pipeline_status(pipeline, source)["falling_behind"] is False
    out = io.StringIO()
    _summary(out, "snakesense", pipeline, None)
    assert "no overruns" in out.getvalue() and "falling behind" not in out.getvalue()
    assert "falling behind" not in StatusLine(pipeline, io.StringIO(), tty=False).line(pipeline.last)


def test_fast_replay_records_every_row_and_the_shape_equals_snakesense_shape(tmp_path, robot3):
    robot_file = tmp_path / "robot.toml"
    robot_file.write_text(ROBOT_TOML.format(n=3))
    robot = Robot.from_toml(robot_file)
    csv = tmp_path / "angles.csv"
    t_s = write_angles_csv(csv, 3, seconds=3.0)
    with open_source(f"replay:{csv}", robot, fast=True) as source:
        pipeline = Pipeline(robot, source, rate_hz=100.0)
        pipeline.start_recording(tmp_path / "rec")
        stats = pipeline.run(seconds=WAIT_S)
        pipeline.close()
    assert stats.ended == "source ended"
    assert stats.frames == len(t_s)  # frame k at t0 + k periods holds row k, from row 0 on
    run_shape(robot, tmp_path / "rec" / "angles.csv", tmp_path / "reference.csv")
    recorded = (tmp_path / "rec" / "shape.csv").read_text().splitlines()
    assert recorded[0] == ",".join(shape_columns(robot)) + ",status"
    assert all(line.endswith(",ok") for line in recorded[1:])  # a replay's sensors are never stale
    assert "\n".join(line.removesuffix(",status").removesuffix(",ok") for line in recorded) + "\n" == \
        (tmp_path / "reference.csv").read_text()
    with read_angles(tmp_path / "rec" / "angles.csv", robot) as reader:
        angles = np.concatenate([c.angles for c in reader])
    np.testing.assert_allclose(angles, sensor_angles(t_s, 4), atol=1e-6)


def test_record_commands_from_another_thread_start_and_stop_a_recording(tmp_path, robot3):
    csv = tmp_path / "angles.csv"
    write_angles_csv(csv, 3, seconds=2.0)
    replies = {}

    def commander(pipeline):
        replies["on"] = pipeline.submit({"cmd": "record", "on": True}).result(WAIT_S)
        time.sleep(0.4)
        replies["off"] = pipeline.submit({"cmd": "record", "on": False}).result(WAIT_S)
        replies["bad"] = pipeline.submit({"cmd": "record"}).result(WAIT_S)

    with open_source(f"replay:{csv}", robot3) as source:
        pipeline = Pipeline(robot3, source, rate_hz=100.0, record_root=tmp_path)
        thread = threading.Thread(target=commander, args=(pipeline,))
        thread.start()
        pipeline.run(seconds=WAIT_S)
        thread.join(WAIT_S)
        pipeline.close()
    assert replies["on"]["ok"] and replies["on"]["recording"]
    assert replies["off"]["ok"] and not replies["off"]["recording"] and replies["off"]["dir"] == replies["on"]["dir"]
    assert replies["bad"] == {"ok": False, "error": 'record needs "on": true or false'}
    rows = replies["off"]["rows"]
    assert 0 < rows <= pipeline.stats.frames  # about 40: 0.4 s at 100 Hz
    columns = len(shape_columns(robot3))
    table = np.loadtxt(os.path.join(replies["on"]["dir"], "shape.csv"), delimiter=",", skiprows=1, ndmin=2,
                       usecols=range(columns))
    assert table.shape == (rows, columns)


def test_recorder_refuses_to_overwrite_a_recording(tmp_path, robot3):
    Recorder(robot3, tmp_path / "r").close()
    with pytest.raises(FileExistsError):
        Recorder(robot3, tmp_path / "r")


# ---- `snakesense run` in a subprocess ----

def run_cmd(*args):
    return [sys.executable, "-m", "snakesense", *args]


def wait_for_line(proc, text, timeout_s=WAIT_S):
    """Read proc's stderr (a binary pipe) until a line containing ``text``; returns the lines read."""
    fd = proc.stderr.fileno()
    data = b""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        ready, _, _ = select.select([fd], [], [], 0.1)
        if ready:
            chunk = os.read(fd, 65536)
            if not chunk:
                break
            data += chunk
            lines = data.decode(errors="replace").split("\n")
            if any(text in line for line in lines[:-1]):
                return lines
        elif proc.poll() is not None:
            break
    raise AssertionError(f"no line with {text!r} within {timeout_s} s; got {data.decode(errors='replace')!r}")


def check_record_files(directory, robot):
    """Every row of both files has the full column count and a status; both are readable; returns the row count."""
    counts = []
    for name, columns in (("angles.csv", angles_header(robot, ages=True)), ("shape.csv", shape_columns(robot))):
        text = (directory / name).read_text()
        assert text.endswith("\n")
        lines = text.splitlines()
        assert lines[0].split(",") == columns + ["status"]
        assert all(len(line.split(",")) == len(columns) + 1 for line in lines[1:])
        assert all(re.fullmatch(r"ok|degraded:P\d+(\+P\d+)*", line.rsplit(",", 1)[1]) for line in lines[1:])
        table = np.loadtxt(directory / name, delimiter=",", skiprows=1, ndmin=2, usecols=range(len(columns)))
        assert np.isfinite(table).all()
        counts.append(len(lines) - 1)
    with read_angles(directory / "angles.csv", robot) as reader:
        assert sum(len(c) for c in reader) == counts[0]
    assert counts[0] == counts[1]
    return counts[0]


@pytest.mark.parametrize("server, sig", [(False, signal.SIGTERM), (True, signal.SIGTERM), (False, signal.SIGINT),
                                         (False, signal.SIGKILL)], ids=["term", "term-server", "int", "kill"])
def test_a_stop_by_signal_leaves_complete_record_files(tmp_path, server, sig):
    robot_file = tmp_path / "robot.toml"
    robot_file.write_text(ROBOT_TOML.format(n=4))
    robot = Robot.from_toml(robot_file)
    csv = tmp_path / "angles.csv"
    write_angles_csv(csv, 4, seconds=60.0)
    rec = tmp_path / "rec"
    args = [str(robot_file), "--source", f"replay:{csv}", "--record", str(rec), "--seconds", str(WAIT_S)]
    args += ["--port", "0"] if server else ["--no-server"]
    proc = subprocess.Popen(run_cmd("run", *args), stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, cwd=tmp_path)
    try:
        wait_for_line(proc, "Ctrl-C to stop")
        deadline = time.monotonic() + WAIT_S
        while (rec / "shape.csv").stat().st_size < 2000 and time.monotonic() < deadline:
            time.sleep(0.05)  # rows reach the file every half second
        proc.send_signal(sig)
        stderr = proc.communicate(timeout=WAIT_S)[1].decode()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(WAIT_S)
    rows = check_record_files(rec, robot)  # whole rows only, even after a kill
    assert rows > 10
    if sig == signal.SIGKILL:
        assert proc.returncode == -signal.SIGKILL
    else:  # a clean stop: the last rows flushed, the summary printed
        assert proc.returncode == 0, stderr
        assert f"recorded {rows} rows to {rec}" in stderr and "stopped" in stderr


def test_run_stops_after_seconds_and_a_replay_without_server_ends_the_run(tmp_path):
    robot_file = tmp_path / "robot.toml"
    robot_file.write_text(ROBOT_TOML.format(n=2))
    csv = tmp_path / "angles.csv"
    write_angles_csv(csv, 2, seconds=0.5)
    result = subprocess.run(run_cmd("run", str(robot_file), "--source", f"replay:{csv}", "--no-server"),
                            capture_output=True, text=True, timeout=WAIT_S)
    assert result.returncode == 0, result.stderr
    assert "source ended" in result.stderr
    result = subprocess.run(run_cmd("run", str(robot_file), "--source", f"replay:{csv}", "--no-server", "--fast",
                                    "--record", str(tmp_path / "rec"), "--quiet"),
                            capture_output=True, text=True, timeout=WAIT_S)
    assert result.returncode == 0 and result.stderr == ""
    assert check_record_files(tmp_path / "rec", Robot.from_toml(robot_file)) == 50  # every row


def test_a_recording_of_a_realtime_replay_holds_every_row(tmp_path):
    """`run ROBOT --source replay:angles.csv --record DIR` in real time: one row of the recording
    per row of the replay, the first and the last included (rows 50 ms apart at 20 Hz ticks:
    only a stall of a whole period could fold two rows into one frame)."""
    robot_file = tmp_path / "robot.toml"
    robot_file.write_text(ROBOT_TOML.format(n=2))
    robot = Robot.from_toml(robot_file)
    csv = tmp_path / "angles.csv"
    t_s = write_angles_csv(csv, 2, seconds=0.6, rate_hz=20.0)
    result = subprocess.run(run_cmd("run", str(robot_file), "--source", f"replay:{csv}", "--no-server", "--rate", "20",
                                    "--record", str(tmp_path / "run1")),
                            capture_output=True, text=True, timeout=WAIT_S)
    assert result.returncode == 0, result.stderr
    assert check_record_files(tmp_path / "run1", robot) == len(t_s) == 12
    assert f"recorded {len(t_s)} rows" in result.stderr
    with read_angles(tmp_path / "run1" / "angles.csv", robot) as reader:
        angles = np.concatenate([c.angles for c in reader])
    np.testing.assert_allclose(angles, sensor_angles(t_s, 3), atol=1e-6)


def test_open_without_a_browser_says_so_with_the_address(tmp_path, monkeypatch):
    """`run --open` where no browser can start (a headless machine): a line saying so, with the
    viewer's address, even with --quiet; the run goes on."""
    robot_file = tmp_path / "robot.toml"
    robot_file.write_text(ROBOT_TOML.format(n=2))
    csv = tmp_path / "angles.csv"
    write_angles_csv(csv, 2, seconds=0.3)
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["BROWSER"] = str(tmp_path / "no-such-browser")  # webbrowser.open cannot start it: returns False
    result = subprocess.run(run_cmd("run", str(robot_file), "--source", f"replay:{csv}", "--port", "0", "--open",
                                    "--seconds", "1", "--quiet"), capture_output=True, text=True, timeout=WAIT_S,
                            env=env)
    assert result.returncode == 0, result.stderr
    url = re.search(r"serving the viewer at (http://\S+)", result.stderr).group(1)
    assert f"snakesense: --open: no browser found on this machine (no display?); open {url} in a browser " \
           "yourself" in result.stderr

    import io
    import webbrowser

    from snakesense.cli.run import run_live

    def fails(url):
        raise webbrowser.Error("could not locate runnable browser")

    monkeypatch.setattr(webbrowser, "open", fails)
    out = io.StringIO()
    run_live(Robot.from_toml(robot_file), f"replay:{csv}", port=0, seconds=0.5, quiet=True, open_browser=True,
             out=out, title="snakesense demo")
    assert re.search(r"^snakesense demo: --open: the browser did not start: could not locate runnable browser; "
                     r"open http://127\.0\.0\.1:\d+/ in a browser yourself$", out.getvalue(), re.M), out.getvalue()


@pytest.mark.parametrize("extra, message", [
    (["--calibration", "cal.toml"], "cal.toml: calibration file not found"),
    (["--estimator", "kalman"], "unknown estimator 'kalman'; available: chain, direct"),
    (["--record", "."], "a recording is already there"),
])
def test_run_refuses_bad_options_with_exit_2(tmp_path, extra, message):
    robot_file = tmp_path / "robot.toml"
    robot_file.write_text(ROBOT_TOML.format(n=2))
    csv = tmp_path / "angles.csv"
    write_angles_csv(csv, 2, seconds=0.2)
    (tmp_path / "shape.csv").write_text("t_s\n")  # makes "." a directory with a recording
    result = subprocess.run(run_cmd("run", str(robot_file), "--source", f"replay:{csv}", "--no-server", *extra),
                            capture_output=True, text=True, timeout=WAIT_S, cwd=tmp_path)
    assert result.returncode == 2
    assert message in result.stderr
    assert not (tmp_path / "angles.csv.tmp").exists() and sorted(p.name for p in tmp_path.iterdir()) == \
        ["angles.csv", "robot.toml", "shape.csv"]


def test_status_line_shows_rate_latency_sensors_and_g(tmp_path, robot3):
    import io

    from snakesense.cli.run import StatusLine

    csv = tmp_path / "angles.csv"
    write_angles_csv(csv, 3, seconds=0.5)
    with open_source(f"replay:{csv}", robot3) as source:
        pipeline = Pipeline(robot3, source, rate_hz=100.0, max_age_ms=50.0)
        pipeline.run(seconds=WAIT_S)
    result = pipeline.last
    tty, plain = io.StringIO(), io.StringIO()
    StatusLine(pipeline, tty, tty=True).show(result)
    StatusLine(pipeline, plain, tty=False).show(result)
    g = result.shape.g_xyz_mm
    for text in (tty.getvalue(), plain.getvalue()):
        assert " Hz" in text and "latency p50 " in text and " p99 " in text and "sensors 4/4 ok" in text
        assert f"G {g[0]:.1f} {g[1]:.1f} {g[2]:.1f} mm" in text
    assert tty.getvalue().startswith("\r") and "\n" not in tty.getvalue()
    assert plain.getvalue().startswith("snakesense: ") and plain.getvalue().endswith("\n")
    # a stale sensor is named
    frames = FrameAssembler(robot3, 100.0, 50.0)
    for p in range(4):
        frames.add(Sample(0.0, p, "euler", (1.0, 2.0, 3.0), None, 0))
    for p in (0, 1, 3):
        frames.add(Sample(0.2, p, "euler", (1.0, 2.0, 3.0), None, 0))
    result.frame = frames.frame(0.21)
    assert "sensors 3/4 ok (stale: P2)" in StatusLine(pipeline, io.StringIO(), tty=False).line(result)


def test_the_recorders_writer_thread_writes_every_row_in_order_and_its_errors_reach_the_caller(tmp_path, monkeypatch):
    """Rows handed over every few frames (flush_s 0) are all in the files, in order, after flush(); a write
    that fails in the recorder's thread is raised by the next call in the caller's."""
    from snakesense.live import recorder as recorder_module
    from snakesense.live.pipeline import Result

    robot = Robot(modules=2)
    a = FrameAssembler(robot)
    shape = robot.empty_shape()
    rec = Recorder(robot, tmp_path / "r", flush_s=0.0, rows=4)
    for k in range(37):
        for p in range(3):
            a.add(Sample(k * 0.01, p, "euler", (float(k), 0.0, 0.0), k & 0xFF, 0))
        rec.on_result(Result(a.frame(k * 0.01 + 0.005), shape, 0.0, 0.0))
    rec.flush()
    table = np.loadtxt(tmp_path / "r" / "angles.csv", delimiter=",", skiprows=1, usecols=range(13))
    assert len(table) == 37 and np.array_equal(table[:, 1], np.arange(37.0))
    assert len((tmp_path / "r" / "shape.csv").read_text().splitlines()) == 38

    def fail(f, data):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(recorder_module, "_write_all", fail)
    rec.on_result(Result(a.frame(0.5), shape, 0.0, 0.0))
    with pytest.raises(OSError, match="No space left"):
        rec.flush()
    monkeypatch.undo()
    rec.close()
