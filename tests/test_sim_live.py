"""Live outputs of the simulator (snakesense.sim.live, ``snakesense simulate --to``), read back by
snakesense's own CAN and serial sources. Every wait is bounded; no timing is asserted beyond
"real-time pacing cannot be early"."""

import os
import queue
import signal
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

import numpy as np
import pytest

from snakesense import Robot, Sensor
from snakesense.cli import main
from snakesense.sim.simulate import simulate
from snakesense.sim.live import CanTransmitter, PtyTransmitter, play, raw_words
from snakesense.sim.motion import make_motion
from snakesense.sim.sensors import SensorNetwork, SensorProfile
from snakesense.sources import DEG_PER_LSB, QUATERNION_PER_LSB, SourceError, open_source
from snakesense.sources.can import CanSource
from snakesense.sources.serialport import SerialSource

WAIT_S = 30.0  # upper bound of every wait

ROBOT_TOML = """\
name = "live-n4"
modules = 4
d1_mm = 25.0
d2_mm = 25.0
[tool]
xyz_mm = [0, 0, 40]
"""


@pytest.fixture
def robot_file(tmp_path):
    path = tmp_path / "robot.toml"
    path.write_text(ROBOT_TOML)
    return path


def expected_per_platform(recording, kind="euler"):
    """{platform: [(values, counter), ...]} in sample order, straight from the recording's int16 words."""
    out = {}
    for i in range(recording.present.shape[1]):
        rows = np.flatnonzero(recording.present[:, i])
        if kind == "euler":
            words = recording.euler_raw[rows, i].astype(np.int64)
            out[i] = [(tuple(float(w) * DEG_PER_LSB for w in row), int(recording.k[r] % 256))
                      for r, row in zip(rows, words)]
        else:
            words = recording.quaternion_raw[rows, i].astype(np.int64)
            out[i] = [(tuple(float(w) * QUATERNION_PER_LSB for w in row), None) for row in words]
    return out


def received_per_platform(samples, kind="euler"):
    out = {}
    for s in samples:
        if s.kind == kind:
            out.setdefault(s.platform, []).append((s.values, s.counter))
    return out


def contiguous_run_at(expected, received):
    """Where ``received`` sits as a contiguous run in ``expected`` (None if nowhere)."""
    m = len(received)
    return next((k for k in range(len(expected) - m + 1) if expected[k : k + m] == received), None)


# ---- the words ----

def test_raw_words_are_the_wt901s_int16_words():
    assert raw_words("euler", (DEG_PER_LSB * 5, -DEG_PER_LSB * 32768, 180.0)) == [5, -32768, -32768]  # +180 wraps
    assert raw_words("euler", (179.9945068359375, 0.0, -0.0)) == [32767, 0, 0]
    assert raw_words("quaternion", (1.0, -1.0, 0.5, 2 * QUATERNION_PER_LSB)) == [32767, -32768, 16384, 2]
    assert raw_words("gyro", (2000.0, -2000.0, 0.0)) == [32767, -32768, 0]
    assert raw_words("accel", (1.0, -16.0, 0.5)) == [2048, -32768, 1024]
    with pytest.raises(ValueError, match="not finite"):
        raw_words("euler", (float("nan"), 0.0, 0.0))
    with pytest.raises(ValueError, match="3 values"):
        raw_words("euler", (0.0, 0.0))
    with pytest.raises(ValueError, match="unknown sample kind"):
        raw_words("magnetic", (0.0, 0.0, 0.0))


# ---- CAN ----

def test_simulate_to_a_virtual_can_bus_gives_the_simulated_angles_exactly(robot_file):
    robot = Robot.from_toml(robot_file)
    channel = f"sim-{uuid.uuid4().hex}"
    seconds, seed = 3, 11
    result = {}
    with open_source(f"can:virtual:{channel}", robot) as source:  # listening before anything is sent
        assert isinstance(source, CanSource)
        sender = threading.Thread(target=lambda: result.setdefault("rc", main(
            ["simulate", str(robot_file), "--seconds", str(seconds), "--seed", str(seed), "--quiet",
             "--to", f"can:virtual:{channel}"])))
        sender.start()
        samples = []
        deadline = time.monotonic() + WAIT_S
        while sender.is_alive() and time.monotonic() < deadline:
            samples += source.read(0.05)
        sender.join(WAIT_S)
        samples += source.read(0.2)
        counters = dict(source.counters)
    assert not sender.is_alive() and result["rc"] == 0
    sim = simulate(robot, seconds=seconds, seed=seed)  # what the command simulated: same robot, seed, defaults
    expected = expected_per_platform(sim.recording)
    assert sum(len(v) for v in expected.values()) == robot.sensor_count * seconds * 100
    assert received_per_platform(samples) == expected  # every sample, its angles raw * 180/32768, its counter
    assert all(s.status == 0 for s in samples)
    assert [(s.platform, s.values, s.counter) for s in samples] == \
        [(s.platform, s.values, s.counter) for s in sim.samples()]  # in arrival order
    assert counters["unknown_ids"] == counters["bad_dlc"] == counters["node_beyond_robot"] == 0
    # sent in real time: the last sample cannot come out earlier than the simulated arrival spread allows
    spread = sim.recording.arrival_t_s.max() - sim.recording.arrival_t_s.min()
    assert samples[-1].t_s - samples[0].t_s >= spread - 0.05


def test_can_transmitter_quaternions_nodes_and_witmotion_sensors():
    robot = Robot(modules=2, sensors=(Sensor(0, can_id=0x050), Sensor(1, node=7), Sensor(2, node=3)))
    profile = SensorProfile(quaternion=True, dropout_probability=0.1)
    t_s, joint_deg = make_motion(robot, "arbitrary", 1.0, 1000.0, seed=2)
    rec = SensorNetwork(robot, profile, seed=2).simulate(t_s, joint_deg)
    assert rec.dropped > 0
    channel = f"sim-{uuid.uuid4().hex}"
    with open_source(f"can:virtual:{channel}", robot) as source, CanTransmitter(f"can:virtual:{channel}", robot) as tx:
        for sample in rec.samples():
            tx.send(sample)
        samples = []
        deadline = time.monotonic() + WAIT_S
        while len(samples) < tx.stats.frames and time.monotonic() < deadline:
            samples += source.read(0.05)
    present = int(rec.present.sum())
    witmotion_quaternions = int(rec.present[:, 0].sum())
    assert tx.stats.unsendable == witmotion_quaternions  # a WitMotion CAN frame has no room for a quaternion
    assert tx.stats.frames == 2 * present - witmotion_quaternions
    euler = expected_per_platform(rec)
    got = received_per_platform(samples)
    assert got[1] == euler[1] and got[2] == euler[2]  # snakesense nodes 7 and 3, with counters
    assert got[0] == [(v, None) for v, _ in euler[0]]  # the WitMotion sensor: angles, no counter
    quaternions = expected_per_platform(rec, "quaternion")
    got_q = received_per_platform(samples, "quaternion")
    assert 0 not in got_q and got_q[1] == quaternions[1] and got_q[2] == quaternions[2]


def test_a_bad_can_destination_raises_source_error():
    with pytest.raises(SourceError, match="unknown CAN interface"):
        CanTransmitter("can:nosuchbus:x", Robot(modules=1))


def test_play_stops_at_once_when_asked():
    robot = Robot(modules=1)
    sim = simulate(robot, seconds=5, seed=0)
    channel = f"sim-{uuid.uuid4().hex}"
    stop = threading.Event()
    timer = threading.Timer(0.3, stop.set)
    with CanTransmitter(f"can:virtual:{channel}", robot) as tx:
        timer.start()
        stats = play(sim.samples(), tx, stop=stop, t_start_s=0.0)
    timer.join(WAIT_S)
    total = sum(1 for _ in sim.samples())
    assert stats.stopped and 0 < stats.samples < total and tx.stats.samples == stats.samples
    with pytest.raises(ValueError, match="speed"):
        play([], tx, speed=0.0)


# ---- pseudo-terminals ----

def read_for(source, seconds):
    samples = []
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        samples += source.read(0.05)
    return samples


def test_pty_transmitter_streams_that_a_serial_source_decodes_exactly():
    robot = Robot(modules=2)
    sim = simulate(robot, seconds=2, seed=5, profile=SensorProfile(quaternion=True))
    with PtyTransmitter(robot) as tx:
        assert [p.name for p in tx.links] == ["p0", "p1", "p2"]
        assert [os.readlink(p) for p in tx.links] == tx.slave_names
        assert tx.source_uri == "serial:" + ",".join(map(str, tx.links))
        with open_source(tx.source_uri, robot) as source:
            assert isinstance(source, SerialSource)
            for sample in sim.samples():
                tx.send(sample)
            samples = read_for(source, 1.0)
            deadline = time.monotonic() + WAIT_S
            while source.counters["packets"] < tx.stats.frames and time.monotonic() < deadline:
                samples += source.read(0.05)
            counters = source.counters
        directory = tx.directory
    assert counters["checksum_errors"] == counters["bytes_skipped"] == 0 and tx.stats.bytes_dropped == 0
    for kind in ("euler", "quaternion"):
        expected = {i: [(v, None) for v, _ in rows] for i, rows in expected_per_platform(sim.recording, kind).items()}
        assert received_per_platform(samples, kind) == expected
    assert not directory.exists()  # close removed the links and the directory


def test_simulate_to_serial_prints_the_ports_and_sends_the_simulated_angles(robot_file, tmp_path):
    robot = Robot.from_toml(robot_file)
    seconds, seed = 20, 4  # longer than the test reads: it ends the command with Ctrl-C (SIGINT)
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "snakesense", "simulate", str(robot_file), "--seconds",
                             str(seconds), "--seed", str(seed), "--to", "serial"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [lines.put(line) for line in proc.stdout], daemon=True).start()
    try:
        printed = []
        deadline = time.monotonic() + WAIT_S
        while not (printed and printed[-1].strip().startswith("source:")) and time.monotonic() < deadline:
            printed.append(lines.get(timeout=max(0.01, deadline - time.monotonic())))
        assert printed[0].startswith("snakesense simulate: 5 sensors on pseudo-terminals")
        ports = []
        for i, line in enumerate(printed[1:-1]):
            label, link, arrow, pts = line.split()
            assert (label, arrow) == (f"P{i}", "->") and Path(link).name == f"p{i}" and pts.startswith("/dev/")
            assert os.readlink(link) == pts
            ports.append(link)
        assert len(ports) == robot.sensor_count
        uri = printed[-1].split()[1]
        assert uri == "serial:" + ",".join(ports)
        with open_source(uri, robot) as source:
            samples = read_for(source, 1.5)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(WAIT_S) == 0
        err = proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(WAIT_S)
    assert "stopped: sent" in err, err
    assert not any(Path(p).is_symlink() for p in ports)  # the links are gone after the clean exit
    sim = simulate(robot, seconds=seconds, seed=seed)
    expected = expected_per_platform(sim.recording)
    got = received_per_platform(samples)
    assert sorted(got) == list(range(robot.sensor_count))
    for i in range(robot.sensor_count):
        assert len(got[i]) > 50  # 1.5 s at 100 Hz, less the start-up
        run = [(v, None) for v, _ in expected[i]]
        assert contiguous_run_at(run, got[i]) is not None, f"P{i}: not a contiguous run of the simulated angles"


def test_simulate_to_udp_multicast_reaches_another_process(robot_file):
    from test_can import GROUP, in_private_network  # a private network namespace: loopback only

    robot = Robot.from_toml(robot_file)
    seconds, seed = 2, 6

    def start():
        source = open_source(f"can:udp_multicast:{GROUP}", robot)
        proc = subprocess.Popen([sys.executable, "-m", "snakesense", "simulate", str(robot_file), "--seconds",
                                 str(seconds), "--seed", str(seed), "--quiet", "--to", f"can:udp_multicast:{GROUP}"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        return source, proc

    source, proc = in_private_network(start)
    try:
        samples = []
        deadline = time.monotonic() + WAIT_S
        while proc.poll() is None and time.monotonic() < deadline:
            samples += source.read(0.05)
        samples += source.read(0.5)
        assert proc.wait(WAIT_S) == 0, proc.stderr.read()
    finally:
        source.close()
        if proc.poll() is None:
            proc.kill()
            proc.wait(WAIT_S)
    sim = simulate(robot, seconds=seconds, seed=seed)
    assert received_per_platform(samples) == expected_per_platform(sim.recording)


# ---- record --source sim: the simulated network's CAN frames to a log (SimBus) ----

def test_record_of_a_fast_sim_source_holds_the_frames_simulate_writes(robot_file, robot, tmp_path):
    """`record --source sim:MOTION --fast` records what `simulate -o capture.log` writes: the same frames
    at the same times (the source simulates in chunks; cut anywhere, the samples are the same)."""
    import can

    recorded, written = tmp_path / "recorded.log", tmp_path / "written.log"
    assert main(["record", "--source", "sim:arbitrary", "--robot", str(robot_file), "--seconds", "1.5", "--fast",
                 "-o", str(recorded), "--quiet"]) == 0
    assert main(["simulate", str(robot_file), "--motion", "arbitrary", "--seconds", "1.5", "-o", str(written),
                 "--quiet"]) == 0
    frames = [[(m.timestamp, m.arbitration_id, bytes(m.data)) for m in can.LogReader(str(p))]
              for p in (recorded, written)]
    assert len(frames[0]) > 700 and frames[0] == frames[1]


def test_record_of_a_real_time_sim_source_stamps_frames_like_a_bus_and_converts(robot_file, robot, tmp_path, capsys):
    import can

    log, angles = tmp_path / "capture.blf", tmp_path / "angles.csv"
    before = time.time()
    assert main(["record", "--source", "sim", "--robot", str(robot_file), "--seconds", "1", "-o", str(log)]) == 0
    after = time.time()
    assert "recording sim to" in capsys.readouterr().err
    messages = list(can.LogReader(str(log)))
    stamps = np.array([m.timestamp for m in messages])
    assert 300 < len(messages) <= 520  # 5 sensors at 100 Hz for about a second
    assert before <= stamps[0] and stamps[-1] <= after and np.all(np.diff(stamps) >= 0)  # wall clock, in order
    assert {m.arbitration_id for m in messages} == {0x100 + node for node in range(robot.sensor_count)}
    assert main(["convert", str(log), "--robot", str(robot_file), "-o", str(angles), "--quiet"]) == 0
    assert len(angles.read_text().splitlines()) > 50


def test_record_of_a_sim_source_needs_the_robot_and_a_can_log(robot_file, tmp_path, capsys):
    assert main(["record", "--source", "sim", "--seconds", "1", "-o", str(tmp_path / "x.log")]) == 2
    assert "needs a robot description (--robot ROBOT.toml)" in capsys.readouterr().err
    assert main(["record", "--source", "sim", "--robot", str(robot_file), "-o", str(tmp_path / "x.wt901")]) == 2
    assert "a CAN recording is a python-can log" in capsys.readouterr().err
    assert main(["record", "--source", "sim:wiggle", "--robot", str(robot_file), "-o", str(tmp_path / "x.log")]) == 2
    assert "unknown motion 'wiggle'" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["robot.toml"]
