"""Recording and replay: the record, convert and sensors commands, replay: sources of every format."""

import io
import math
import os
import select
import signal
import subprocess
import sys
import threading
import time
import uuid

import can
import cantools
import numpy as np
import pytest

from snakesense import Robot, _core
from snakesense.cli import main
from snakesense.io.csv import angles_header, read_angles
from snakesense.sources import DEG_PER_LSB, SourceError, open_source
from snakesense.sources.can import dbc_file
from snakesense.sources.replay import ReplaySource

NODES = 11           # the capture: 11 nodes (10 modules) at 100 Hz
RATE_HZ = 100.0
SAMPLES = 150        # per node: 1.5 s
QUANTUM_DEG = 180 / 32768  # 0.0055 deg
WAIT_S = 30.0

ROBOT_TOML = f"""\
name = "bench-n{NODES - 1}"
modules = {NODES - 1}
d1_mm = 25.0
d2_mm = 25.0
"""


def sent_angles(node, k):
    """The float angles node ``node`` measures at sample k (before the int16 quantisation)."""
    roll = (node * 31.7 + k * 0.913) % 359.0 - 179.5
    pitch = 85.0 * math.sin(0.05 * k + node)
    yaw = 179.0 * math.cos(0.021 * k + 0.3 * node)
    return roll, pitch, yaw


def sent_raw(node, k):
    return [int(round(a / DEG_PER_LSB)) for a in sent_angles(node, k)]


def send_robot_frames(channel, samples=SAMPLES, nodes=NODES, rate_hz=RATE_HZ, start=None, extra=()):
    """What a bus of nodes does: every period, each node sends one Euler frame (counter k % 256).
    ``extra``: frames (id, data) sent once before the first sample (garbage for the counters)."""
    with can.Bus(interface="virtual", channel=channel) as bus:
        for can_id, data in extra:
            bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
        t0 = time.monotonic() if start is None else start
        for k in range(samples):
            for node in range(nodes):
                can_id, data = _core.can_pack("euler", node, sent_raw(node, k), k % 256, 0)
                bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
            delay = t0 + (k + 1) / rate_hz - time.monotonic()
            if delay > 0:
                time.sleep(delay)


class _Watch(io.StringIO):
    """A stderr that sets ``event`` when the record command says it is recording."""

    def __init__(self, event):
        super().__init__()
        self.event = event

    def write(self, text):
        if "Ctrl-C to stop" in text:
            self.event.set()
        return super().write(text)


def record_while_sending(output, sender, *extra_args):
    """`snakesense record` in this process from a virtual bus, with ``sender(channel)`` in a thread;
    when the sender is done the recorder gets SIGINT, like a Ctrl-C. Returns (rc, stderr)."""
    channel = f"rec-{uuid.uuid4().hex}"
    started = threading.Event()
    done = threading.Event()

    def run():
        try:
            if started.wait(WAIT_S):
                sender(channel)
        finally:
            done.set()
            os.kill(os.getpid(), signal.SIGINT)  # the recorder's handler turns it into a stop

    thread = threading.Thread(target=run)
    stderr = _Watch(started)
    real = sys.stderr
    sys.stderr = stderr
    try:
        thread.start()
        rc = main(["record", "--source", f"can:virtual:{channel}", "-o", str(output), "--seconds", str(WAIT_S),
                   *extra_args])
    finally:
        sys.stderr = real
        thread.join(WAIT_S)
    assert done.is_set()
    return rc, stderr.getvalue()


@pytest.fixture(scope="module")
def capture(tmp_path_factory):
    """A .log recorded with `snakesense record` from 11 nodes at 100 Hz, and its robot file."""
    folder = tmp_path_factory.mktemp("capture")
    robot_file = folder / "robot.toml"
    robot_file.write_text(ROBOT_TOML)
    log = folder / "capture.log"
    extra = [(0x7FF, b"\x01"), (0x105, b"\x00" * 4), (0x130, bytes(8))]  # unknown id, bad DLC, node 48
    rc, stderr = record_while_sending(log, lambda ch: send_robot_frames(ch, extra=extra))
    assert rc == 0, stderr
    assert f"recorded {SAMPLES * NODES + 3} frames" in stderr
    return robot_file, log


def log_frames(path):
    """(timestamp, node, counter, roll/pitch/yaw raw) of the Euler frames of a log, read by python-can and
    decoded by cantools with the shipped DBC (independently of snakesense's decoder)."""
    db = cantools.database.load_file(str(dbc_file()))
    out = []
    for msg in can.LogReader(str(path)):
        if 0x100 <= msg.arbitration_id < 0x140 and len(msg.data) == 8 and msg.arbitration_id - 0x100 < NODES:
            d = db.decode_message(msg.arbitration_id, bytes(msg.data), scaling=False)
            out.append((msg.timestamp, msg.arbitration_id - 0x100, d["counter"],
                        [d["roll_deg"], d["pitch_deg"], d["yaw_deg"]]))
    return out


# ---- the "done when" ----

def test_record_then_convert_gives_the_sent_angles_within_the_int16_quantum(capture, tmp_path, capsys):
    robot_file, log = capture
    frames = log_frames(log)
    assert len(frames) == SAMPLES * NODES  # the recording holds every frame sent
    times = {node: np.array([t for t, n, _, _ in frames if n == node]) for node in range(NODES)}
    for node in range(NODES):
        assert [c for _, n, c, _ in frames if n == node] == [k % 256 for k in range(SAMPLES)]
        assert [r for _, n, _, r in frames if n == node] == [sent_raw(node, k) for k in range(SAMPLES)]

    out = tmp_path / "angles.csv"
    rc = main(["convert", str(log), "--robot", str(robot_file), "-o", str(out), "--rate", "100"])
    _, stderr = capsys.readouterr()
    assert rc == 0, stderr
    robot = Robot.from_toml(robot_file)
    with open(out) as f:
        assert f.readline().strip().split(",") == angles_header(robot, ages=True)
    with read_angles(out, robot) as reader:
        chunks = list(reader)
    t_s = np.concatenate([c.t_s for c in chunks])
    angles = np.concatenate([c.angles for c in chunks])
    assert len(t_s) >= SAMPLES - 5 and np.all(np.diff(t_s) > 0)
    np.testing.assert_allclose(np.diff(t_s), 0.01, atol=2e-6)  # one row per frame at 100 Hz
    worst = 0.0
    for row, t in enumerate(t_s):
        for node in range(NODES):
            # the latest sample at the row's time (t_s has 6 decimals: a sample within 0.5 us of it may be either)
            ks = {int(np.searchsorted(times[node], t + d, side="right")) - 1 for d in (-0.5e-6, 0.5e-6)}
            assert min(ks) >= 0
            worst = max(worst, min(float(np.max(np.abs(angles[row, node] - sent_angles(node, k)))) for k in ks))
    assert worst <= QUANTUM_DEG / 2 + 1e-6  # round to the nearest int16: half a quantum, plus 6-decimal text
    assert f"{len(t_s)} rows at 100 Hz" in stderr and "unknown_ids 1" in stderr and "bad_dlc 1" in stderr
    assert "node_beyond_robot 1" in stderr


def test_replay_reproduces_the_sent_angles_exactly(capture):
    robot_file, log = capture
    robot = Robot.from_toml(robot_file)
    with open_source(f"replay:{log}", robot, fast=True) as src:
        assert isinstance(src, ReplaySource) and not src.realtime
        samples = list(src)
        assert src.ended
        assert {k: src.counters[k] for k in ("unknown_ids", "bad_dlc", "node_beyond_robot", "decode_errors")} == \
            dict(unknown_ids=1, bad_dlc=1, node_beyond_robot=1, decode_errors=0)
        assert src.bytes_read == src.bytes_total == log.stat().st_size
    frames = log_frames(log)
    assert [s.t_s for s in samples] == [t for t, _, _, _ in frames]  # the recording's own clock
    for node in range(NODES):
        mine = [s for s in samples if s.platform == node]
        assert [s.values for s in mine] == [tuple(r * DEG_PER_LSB for r in sent_raw(node, k)) for k in range(SAMPLES)]
        assert [s.counter for s in mine] == [k % 256 for k in range(SAMPLES)]
        assert all(s.kind == "euler" and s.status == 0 for s in mine)


@pytest.mark.parametrize("suffix", [".asc", ".blf", ".trc"])
def test_every_python_can_format_replays_the_same_samples(capture, tmp_path, capsys, suffix):
    robot_file, log = capture
    robot = Robot.from_toml(robot_file)
    other = tmp_path / f"capture{suffix}"
    assert main(["record", "--source", f"replay:{log}", "--fast", "-o", str(other), "--quiet"]) == 0
    with open_source(f"replay:{log}", robot, fast=True) as a, open_source(f"replay:{other}", robot, fast=True) as b:
        sa, sb = list(a), list(b)
    assert [(s.platform, s.kind, s.values, s.counter) for s in sa] == [(s.platform, s.kind, s.values, s.counter)
                                                                      for s in sb]
    ta, tb = np.array([s.t_s for s in sa]), np.array([s.t_s for s in sb])
    np.testing.assert_allclose(np.diff(tb), np.diff(ta), atol=2e-5)  # .asc keeps times relative to its start
    out = tmp_path / "angles.csv"
    assert main(["convert", str(other), "--robot", str(robot_file), "-o", str(out), "--quiet"]) == 0
    assert len(out.read_text().splitlines()) >= SAMPLES - 5


def test_realtime_replay_keeps_the_recording_pace_and_bounded_reads(capture):
    robot_file, log = capture
    robot = Robot.from_toml(robot_file)
    with open_source(f"replay:{log}", robot) as src:
        assert src.realtime
        t0_wall, first = time.monotonic(), None
        got, reads = 0, []
        while got < 30 * NODES:
            t = time.monotonic()
            samples = src.read(0.02)
            reads.append(time.monotonic() - t)
            for s in samples:
                first = s.t_s if first is None else first
                # never early: a sample comes once the replay clock has reached it
                assert time.monotonic() - t0_wall >= s.t_s - first - 1e-3
            assert first is None or abs(src.now_s() - first - (time.monotonic() - t0_wall)) < 0.5
            got += len(samples)
        assert max(reads) < 0.02 + 1.0  # a generous bound: read never waits much past its timeout
        assert not src.ended


# ---- bad input: truncated files and garbage, counted, never a crash ----

def test_garbage_lines_in_a_candump_log_are_counted_and_skipped(capture, tmp_path):
    robot_file, log = capture
    robot = Robot.from_toml(robot_file)
    lines = log.read_text().splitlines(keepends=True)
    garbage = ["hello world\n", "(abc) vcan0 101#0011223344556677\n", "(1.5) vcan0 1z1#00\n",
               "\x00\x01\x02 binary junk\n", "(2.0) vcan0\n", "#\n"]
    mixed = lines[:100] + garbage[:3] + lines[100:500] + ["\n", "   \n"] + garbage[3:] + lines[500:]
    bad = tmp_path / "garbage.log"
    bad.write_text("".join(mixed))
    with open_source(f"replay:{bad}", robot, fast=True) as a, open_source(f"replay:{log}", robot, fast=True) as b:
        assert [s.values for s in a] == [s.values for s in b]
        assert a.counters["decode_errors"] == len(garbage)
    out = tmp_path / "angles.csv"
    assert main(["convert", str(bad), "--robot", str(robot_file), "-o", str(out), "--quiet"]) == 0


@pytest.mark.parametrize("suffix", [".log", ".asc", ".blf", ".trc"])
def test_truncated_files_give_what_they_hold(capture, tmp_path, suffix, capsys):
    robot_file, log = capture
    robot = Robot.from_toml(robot_file)
    full = tmp_path / f"full{suffix}"
    if suffix == ".log":
        full.write_bytes(log.read_bytes())
    else:
        assert main(["record", "--source", f"replay:{log}", "--fast", "-o", str(full), "--quiet"]) == 0
    with open_source(f"replay:{full}", robot, fast=True) as src:
        complete = [s.values for s in src]
    data = full.read_bytes()
    for fraction in (0.37, 0.71, 0.999):
        cut = tmp_path / f"cut{suffix}"
        cut.write_bytes(data[: int(len(data) * fraction)])
        with open_source(f"replay:{cut}", robot, fast=True) as src:
            got = [s.values for s in src]
            assert src.ended
        assert 0 < len(got) <= len(complete) and got == complete[: len(got)]
        rc = main(["convert", str(cut), "--robot", str(robot_file), "-o", str(tmp_path / "a.csv"), "--quiet"])
        assert rc == 0, capsys.readouterr().err


def test_truncated_last_line_is_counted(capture, tmp_path):
    robot_file, log = capture
    text = log.read_text()
    cut = tmp_path / "cut.log"
    cut.write_text(text[: text.rindex("#") + 7])  # the last frame keeps 3 of its 8 data bytes
    with open_source(f"replay:{cut}", Robot.from_toml(robot_file), fast=True) as src:
        samples = list(src)
        # the recorded one; the cut line is not read as a frame with 3 bytes: the file is cut short
        assert src.counters["bad_dlc"] == 1 and src.counters["decode_errors"] == 1
    assert len(samples) == SAMPLES * NODES - 1


def test_empty_and_missing_captures(capture, tmp_path, capsys):
    robot_file, _ = capture
    empty = tmp_path / "empty.log"
    empty.write_text("")
    with open_source(f"replay:{empty}", Robot.from_toml(robot_file), fast=True) as src:
        assert list(src) == [] and src.ended
    rc = main(["convert", str(empty), "--robot", str(robot_file), "-o", str(tmp_path / "a.csv")])
    err = capsys.readouterr().err
    assert rc == 2 and "no samples for the robot's sensors" in err and not (tmp_path / "a.csv").exists()
    rc = main(["convert", str(tmp_path / "none.log"), "--robot", str(robot_file), "-o", str(tmp_path / "a.csv")])
    assert rc == 2 and "none.log: capture file not found" in capsys.readouterr().err
    with pytest.raises(SourceError, match="cannot replay a .txt file"):
        open_source(f"replay:{tmp_path / 'x.txt'}", Robot.from_toml(robot_file))


def test_convert_names_a_sensor_never_heard_and_leaves_no_output(capture, tmp_path, capsys):
    _, log = capture
    robot_file = tmp_path / "big.toml"
    robot_file.write_text(ROBOT_TOML.replace(f"modules = {NODES - 1}", f"modules = {NODES}"))  # wants node 11
    out = tmp_path / "angles.csv"
    out.write_text("previous\n")
    rc = main(["convert", str(log), "--robot", str(robot_file), "-o", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and "never heard from P11 (node 11)" in err and "Traceback" not in err
    assert out.read_text() == "previous\n" and sorted(os.listdir(tmp_path)) == ["angles.csv", "big.toml"]


@pytest.mark.parametrize("argv, message", [
    (["convert", "x.csv", "--robot", "R", "-o", "o.csv"], "convert takes a CAN log"),
    (["convert", "x.log", "--robot", "R", "-o", "o.csv", "--rate", "0"], "must be a positive number"),
    (["record", "--source", "sim", "-o", "x.log"], "a simulated source needs a robot description"),
    (["record", "--source", "udp:x", "-o", "x.log"], "unknown source"),
    (["record", "--source", "can:virtual:x", "-o", "x.txt"], "a CAN recording is a python-can log"),
    (["record", "--source", "serial:/dev/null", "-o", "x.log"], "name it *.wt901"),
    (["record", "--source", "replay:in.csv", "-o", "x.log"], "record takes a CAN log replay"),
    (["sensors", "--source", "sim"], "a simulated source needs a robot description"),
    (["sensors", "--source", "can:nosuch:0"], "unknown CAN interface"),
])
def test_command_errors_exit_2(capture, tmp_path, monkeypatch, capsys, argv, message):
    robot_file, _ = capture
    monkeypatch.chdir(tmp_path)
    argv = [str(robot_file) if a == "R" else a for a in argv]
    try:
        rc = main(argv)
    except SystemExit as e:  # argparse's own checks
        rc = e.code
    err = capsys.readouterr().err
    assert rc == 2 and message in err, err
    assert os.listdir(tmp_path) == []


def test_record_does_not_replace_an_existing_capture(capture, tmp_path, capsys):
    _, log = capture
    out = tmp_path / "c.log"
    out.write_text("keep\n")
    rc = main(["record", "--source", f"replay:{log}", "--fast", "-o", str(out)])
    assert rc == 2 and "the output exists" in capsys.readouterr().err and out.read_text() == "keep\n"
    assert main(["record", "--source", f"replay:{log}", "--fast", "-o", str(out), "--overwrite", "--quiet"]) == 0
    assert len(log_frames(out)) == SAMPLES * NODES


# ---- Ctrl-C and SIGTERM leave a complete, readable file ----

def _wait_for_line(proc, text, timeout_s=WAIT_S):
    deadline = time.monotonic() + timeout_s
    seen = ""
    while time.monotonic() < deadline:
        ready, _, _ = select.select([proc.stderr], [], [], max(0.0, deadline - time.monotonic()))
        if not ready:
            break
        line = proc.stderr.readline()
        if not line:
            break
        seen += line
        if text in line:
            return seen
    raise AssertionError(f"{text!r} not seen within {timeout_s} s; stderr so far: {seen!r}")


@pytest.mark.parametrize("suffix, signum", [(".blf", signal.SIGINT), (".log", signal.SIGINT),
                                            (".asc", signal.SIGTERM)])
def test_a_signal_leaves_a_complete_readable_recording(capture, tmp_path, suffix, signum):
    _, log = capture
    out = tmp_path / f"stopped{suffix}"
    proc = subprocess.Popen([sys.executable, "-m", "snakesense", "record", "--source", f"replay:{log}",
                             "-o", str(out)], stderr=subprocess.PIPE, text=True)
    try:
        _wait_for_line(proc, "Ctrl-C to stop")
        time.sleep(0.4)  # a real-time replay of 1.5 s: stop it part-way
        proc.send_signal(signum)
        assert proc.wait(WAIT_S) == 0
        err = proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(WAIT_S)
    assert "recorded" in err and "Traceback" not in err
    recorded = list(can.LogReader(str(out)))
    original = list(can.LogReader(str(log)))
    assert 0 < len(recorded) < len(original)
    key = (lambda m: (m.arbitration_id, bytes(m.data)))
    assert [key(m) for m in recorded] == [key(m) for m in original[: len(recorded)]]  # a clean prefix
    assert f"recorded {len(recorded)} frames" in err


# ---- other replays: angles CSV and WT901 captures ----

def test_angles_csv_replays_as_samples(tmp_path):
    robot = Robot(modules=2)
    rows = [[0.01 * k] + [float(10 * k + c) for c in range(9)] for k in range(5)]
    path = tmp_path / "angles.csv"
    path.write_text(",".join(angles_header(robot)) + "\n" + "".join(",".join(map(str, r)) + "\n" for r in rows))
    with open_source(f"replay:{path}", robot, fast=True) as src:
        samples = list(src)
    assert [(s.t_s, s.platform, s.kind, s.values, s.counter) for s in samples] == [
        (r[0], p, "euler", tuple(r[1 + 3 * p: 4 + 3 * p]), None) for r in rows for p in range(3)]


def test_wt901_capture_replays_and_converts(tmp_path, capsys):
    from snakesense.io.wt901capture import Wt901CaptureWriter

    robot = Robot(modules=1)
    robot_file = tmp_path / "r.toml"
    robot_file.write_text("modules = 1\nd1_mm = 10\nd2_mm = 10\n")
    path = tmp_path / "bench.wt901"
    with Wt901CaptureWriter(path) as w:
        for k in range(50):
            for p in range(2):
                words = [100 * k + p, -k, 1000 * p, 0]
                packet = _core.wt901_encode(0x53, words) + _core.wt901_encode(0x52, [1, 2, 3, 0])
                if k == 10 and p == 1:
                    packet = b"\xAA\x55junk" + packet[:-1] + bytes([packet[-1] ^ 1])  # garbage, bad checksum
                w.write(5.0 + 0.01 * k + 0.001 * p, p, packet)
        w.write(5.6, 7, _core.wt901_encode(0x53, [1, 2, 3, 0]))  # a platform the robot lacks
    with open_source(f"replay:{path}", robot, fast=True) as src:
        samples = list(src)
        counters = src.counters
    euler = [s for s in samples if s.kind == "euler"]
    assert len(euler) == 100 and sum(s.kind == "gyro" for s in samples) == 99
    assert euler[0].values == (0.0, 0.0, 0.0) and euler[0].t_s == 5.0
    assert euler[-1].values == tuple(v * DEG_PER_LSB for v in (4901, -49, 1000))
    assert counters["checksum_errors"] >= 1 and counters["bytes_skipped"] >= 6
    assert counters["platform_beyond_robot"] == 1
    out = tmp_path / "angles.csv"
    assert main(["convert", str(path), "--robot", str(robot_file), "-o", str(out)]) == 0, capsys.readouterr().err
    with read_angles(out, robot) as reader:
        table = np.concatenate([c.angles for c in reader])
    assert len(table) >= 45
    np.testing.assert_allclose(table[-1, 1], [v * DEG_PER_LSB for v in (4901, -49, 1000)], rtol=0, atol=5e-7)


# ---- the sensors command ----

def test_sensors_table_from_a_live_bus(capture, tmp_path, capsys):
    robot_file, _ = capture
    channel = f"sensors-{uuid.uuid4().hex}"
    stop = threading.Event()

    def nodes():  # node 10 silent, node 4 loses every third sample, node 2 reports checksum errors
        with can.Bus(interface="virtual", channel=channel) as bus:
            k = 0
            while not stop.is_set() and k < 1000:
                for node in range(NODES - 1):
                    if node == 4 and k % 3 == 2:
                        continue
                    status = 2 if node == 2 else 0
                    can_id, data = _core.can_pack("euler", node, sent_raw(node, k), k % 256, status)
                    bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
                k += 1
                time.sleep(0.01)

    thread = threading.Thread(target=nodes)
    thread.start()
    try:
        rc = main(["sensors", "--source", f"can:virtual:{channel}", "--robot", str(robot_file), "--seconds", "1.2"])
    finally:
        stop.set()
        thread.join(WAIT_S)
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert "\x1b[" not in out  # not a terminal: plain lines
    last = out.strip().split("\n\n")[-1].splitlines()
    assert last[0].startswith(f"snakesense sensors: can:virtual:{channel}") and "DEGRADED" in last[0]
    rows = {int(line.split()[0]): line.split() for line in last[2:2 + NODES]}
    assert sorted(rows) == list(range(NODES))
    assert rows[10][3] == "missing" and rows[10][4:7] == ["-", "-", "0"]
    assert all(rows[p][3] == "ok" for p in range(10))
    assert int(rows[4][-4]) > 0 and all(int(rows[p][-4]) == 0 for p in range(10) if p != 4)  # drops
    assert all(int(rows[p][-3]) == 0 for p in range(NODES))  # restarts
    assert int(rows[2][-2]) > 0 and rows[2][-1] == "checksum" and rows[0][-1] == "-"
    assert last[-1].startswith("source: ")
    assert out.count("snakesense sensors:") >= 2  # refreshed, about twice a second


def test_sensors_without_a_robot_shows_the_nodes_heard(capture, capsys):
    _, log = capture
    rc = main(["sensors", "--source", f"replay:{log}", "--fast"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    last = out.strip().split("\n\n")[-1].splitlines()
    rows = [line.split() for line in last[2:-1]]
    # only the nodes heard, of 64: the robot's 11 and node 48 (one frame, beyond the 11-node robot)
    assert [int(r[0]) for r in rows] == list(range(NODES)) + [48]
    assert all(r[6] == str(SAMPLES) and r[7] == "0" for r in rows[:NODES])  # samples, drops
    assert rows[-1][1:4] == ["node", "48", "stale"] and rows[-1][6] == "1"
    assert "unknown_ids 1" in last[-1] and "bad_dlc 1" in last[-1] and "node_beyond_robot" not in last[-1]


# ---- serial: record a WT901 capture, convert it ----

def test_record_serial_sensors_then_convert(tmp_path, capsys):
    from wt901sim import SimulatedWt901  # tests/wt901sim.py: a WT901 on a pty

    robot_file = tmp_path / "r.toml"
    robot_file.write_text("modules = 1\nd1_mm = 10\nd2_mm = 10\n")
    sims = [SimulatedWt901(tmp_path / f"ttyWT{p}", rate_hz=100, angles_deg=lambda t, p=p: (10 * p + 5 * t, -20, 30 * t))
            for p in range(2)]
    capture = tmp_path / "bench.wt901"
    try:
        for sim in sims:
            sim.start()
        rc = main(["record", "--source", f"serial:{sims[0].link},{sims[1].link}", "-o", str(capture),
                   "--seconds", "0.6", "--robot", str(robot_file)])
    finally:
        for sim in sims:
            sim.stop()
    err = capsys.readouterr().err
    assert rc == 0 and "recorded" in err and "bytes" in err, err
    out = tmp_path / "angles.csv"
    assert main(["convert", str(capture), "--robot", str(robot_file), "-o", str(out)]) == 0, capsys.readouterr().err
    robot = Robot.from_toml(robot_file)
    with read_angles(out, robot) as reader:
        angles = np.concatenate([c.angles for c in reader])
    assert len(angles) >= 20
    for p, sim in enumerate(sims):
        sent = np.array(sim.sent_angles_deg)
        wrapped = (sent + 180.0) % 360.0 - 180.0
        quantised = np.round(wrapped / DEG_PER_LSB) * DEG_PER_LSB
        index = [int(np.argmin(np.abs(quantised - row).max(axis=1))) for row in angles[:, p]]
        assert np.abs(quantised[index] - angles[:, p]).max() <= 1e-6  # each row is one sample sent
        assert np.all(np.diff(index) >= 0)  # in the order sent


def test_sensors_table_of_serial_ports_shows_their_checksum_errors(tmp_path, capsys):
    from wt901sim import SimulatedWt901, encode

    bad = bytearray(encode(0x53, [1, 2, 3, 0]))
    bad[-1] ^= 0xFF  # a packet with a wrong checksum, every period
    with SimulatedWt901(tmp_path / "ttyWT0", rate_hz=100, angles_deg=(1.0, 2.0, 3.0)) as sim:
        sim.noise = bytes(bad)
        sim.start()
        rc = main(["sensors", "--source", f"serial:{sim.link}", "--seconds", "0.8"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    last = out.strip().split("\n\n")[-1].splitlines()
    row = last[2].split()
    assert row[:3] == ["0", str(sim.link), "ok"]
    assert int(row[-2]) > 0  # the port's parser counted the checksum errors
    assert "checksum_errors" in last[-1]
