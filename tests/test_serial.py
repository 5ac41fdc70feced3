"""serial: sources against a simulated WT901 on a pty, and WT901 capture files.

Every wait is bounded (a deadline, never an open-ended loop); no assertion is about speed:
rates are checked only within generous sanity bounds.
"""

from __future__ import annotations

import math
import struct
import threading
import time

import numpy as np
import pytest

from snakesense import Robot, Sensor
from snakesense.model.rotations import matrix_from_euler_deg, matrix_from_quaternion
from snakesense.sources.serialport import DEFAULT_BAUD, PortSpec, SerialSource, parse_serial_uri
from snakesense.sources import SourceError, open_source
from snakesense.io.wt901capture import (MAGIC, CaptureError, Wt901CaptureReader, Wt901CaptureWriter, open_capture,
                                     packet_starts)
from wt901sim import SimulatedWt901, encode, raw_angle

QUANTUM_DEG = 180.0 / 32768.0
WAIT_S = 10.0  # upper bound of every wait for something to happen


def ramp(t):
    """Angles that change every period (yaw +0.2 deg per 10 ms), so a sample tells which period it is."""
    return (30.0 * math.sin(t), -20.0, -170.0 + 20.0 * t)


@pytest.fixture
def sims(tmp_path):
    made = []

    def make(name="ttyWT0", start=True, **kwargs):
        sim = SimulatedWt901(tmp_path / name, **kwargs)
        made.append(sim)
        return sim.start() if start else sim

    yield make
    for sim in made:
        sim.stop()


def read_until(source, done, limit_s=WAIT_S):
    """Read samples until done(samples) or limit_s; returns them."""
    samples = []
    deadline = time.monotonic() + limit_s
    while time.monotonic() < deadline and not done(samples):
        samples += source.read(0.05)
    return samples


def wait_for(condition, limit_s=WAIT_S, source=None):
    deadline = time.monotonic() + limit_s
    while time.monotonic() < deadline:
        if condition():
            return True
        if source is not None:
            source.read(0.05)  # keep consuming, as a user of the source would
        else:
            time.sleep(0.02)
    return condition()


def align(received, sent):
    """Index in ``sent`` at which the received angle sequence starts (matching yaw within a quantum)."""
    first = received[0]
    for k, s in enumerate(sent):
        if all(abs(a - b) <= QUANTUM_DEG for a, b in zip(first, s)):
            return k
    raise AssertionError(f"first sample {first} is not among the {len(sent)} sent angles")


def euler(samples, platform=None):
    return [s for s in samples if s.kind == "euler" and (platform is None or s.platform == platform)]


# ---- URIs ----

ROBOT = Robot(modules=3)


@pytest.mark.parametrize("uri, expected", [
    ("serial:/dev/ttyUSB0", [PortSpec("/dev/ttyUSB0", DEFAULT_BAUD, 0)]),
    ("serial:/dev/ttyUSB0,/dev/ttyUSB1@9600", [PortSpec("/dev/ttyUSB0", 115200, 0), PortSpec("/dev/ttyUSB1", 9600, 1)]),
    ("serial:a,b,@9600", [PortSpec("a", 9600, 0), PortSpec("b", 9600, 1)]),
    ("serial:@230400,a@9600,b", [PortSpec("a", 9600, 0), PortSpec("b", 230400, 1)]),
    ("serial:COM3, COM4", [PortSpec("COM3", 115200, 0), PortSpec("COM4", 115200, 1)]),
    ("serial:loop://", [PortSpec("loop://", 115200, 0)]),
])
def test_uri_syntax(uri, expected):
    assert parse_serial_uri(uri, ROBOT) == expected


def test_baud_option_is_the_default_and_the_uri_wins():
    assert parse_serial_uri("serial:a,b@57600", ROBOT, baud=9600) == [PortSpec("a", 9600, 0), PortSpec("b", 57600, 1)]
    assert parse_serial_uri("serial:a,@460800", ROBOT, baud=9600) == [PortSpec("a", 460800, 0)]


@pytest.mark.parametrize("uri, message", [
    ("serial:a,,b", "empty port name"),
    ("serial:a@fast", "baud rate must be a positive integer, got 'fast'"),
    ("serial:a@0", "baud rate must be a positive integer, got '0'"),
    ("serial:a,@9600,@4800", "default baud rate '@4800' is given twice"),
    ("serial:@9600", "no serial port given"),
    ("serial:a,b,a", "port 'a' is given twice"),
    ("serial:a,b,c,d,e", "5 ports but the robot has 4 sensors (platforms 0..3)"),
])
def test_bad_uris_name_the_part(uri, message):
    with pytest.raises(SourceError) as info:
        parse_serial_uri(uri, ROBOT)
    assert str(info.value).startswith(uri + ": ") and message in str(info.value), str(info.value)


def test_ports_map_through_the_robot_file(tmp_path):
    robot = Robot(modules=1, sensors=(Sensor(0, 0, port="/dev/ttyB"), Sensor(1, 1, port=str(tmp_path / "ttyA"))))
    assert parse_serial_uri("serial:" + str(tmp_path / "ttyA") + ",/dev/ttyB", robot) == [
        PortSpec(str(tmp_path / "ttyA"), DEFAULT_BAUD, 1), PortSpec("/dev/ttyB", DEFAULT_BAUD, 0)]
    # the same file under another name (a symbolic link) is the same port
    (tmp_path / "ttyA").touch()
    (tmp_path / "alias").symlink_to(tmp_path / "ttyA")
    assert parse_serial_uri("serial:" + str(tmp_path / "alias"), robot)[0].platform == 1
    with pytest.raises(SourceError, match=r"port '/dev/ttyC' is not one of the robot's \[\[sensors\]\] ports"):
        parse_serial_uri("serial:/dev/ttyC", robot)


def test_open_source_makes_a_serial_source(sims):
    sim = sims(rate_hz=100, angles_deg=(1, 2, 3))
    with open_source(f"serial:{sim.link}", ROBOT, baud=9600) as source:
        assert isinstance(source, SerialSource)
        assert source.specs == [PortSpec(str(sim.link), 9600, 0)]
        assert euler(read_until(source, lambda s: len(euler(s)) >= 3))


def test_a_port_that_cannot_be_opened(tmp_path):
    with pytest.raises(SourceError, match=f"cannot open {tmp_path / 'nothing'}"):
        SerialSource(f"serial:{tmp_path / 'nothing'}", ROBOT)


# ---- live data from the simulated sensor ----

def test_angles_at_100_hz(sims):
    sim = sims(rate_hz=100, angles_deg=ramp, quaternion=True)
    with SerialSource(f"serial:{sim.link}", ROBOT) as source:
        samples = read_until(source, lambda s: len(euler(s)) >= 150)
        counters = source.counters
    angles = euler(samples)
    assert len(angles) >= 150
    assert {s.platform for s in samples} == {0} and {s.counter for s in samples} == {None}
    sent = list(sim.sent_angles_deg)
    k = align([s.values for s in angles], sent)
    got = np.array([s.values for s in angles])
    np.testing.assert_allclose(got, np.array(sent[k : k + len(angles)]), atol=QUANTUM_DEG / 2 + 1e-12, rtol=0)
    # about the right rate (only a sanity bound: the machine may be busy)
    t = np.array([s.t_s for s in angles])
    assert np.all(np.diff(t) >= 0)
    rate_hz = (len(t) - 1) / (t[-1] - t[0])
    assert 30 < rate_hz < 300, rate_hz
    # quaternions: unit, and the same rotation as the angles of the same period
    quats = [s for s in samples if s.kind == "quaternion"]
    assert len(quats) >= len(angles) - 1
    for e, q in zip(angles[:50], quats[:50]):
        assert abs(np.linalg.norm(q.values) - 1) < 1e-3
        np.testing.assert_allclose(matrix_from_quaternion(np.array(q.values)),
                                   matrix_from_euler_deg(np.array(e.values)), atol=2e-4)
    assert counters["checksum_errors"] == 0 and counters["disconnects"] == 0
    assert counters["packets"] >= counters["samples"] >= len(samples)


def test_gyro_and_accel_samples(sims):
    sim = sims(rate_hz=100, angles_deg=(5, 6, 7), gyro=True, accel=True)
    with SerialSource(f"serial:{sim.link}", ROBOT) as source:
        samples = read_until(source, lambda s: {"gyro", "accel", "euler"} <= {x.kind for x in s})
    accel = next(s for s in samples if s.kind == "accel")
    gyro = next(s for s in samples if s.kind == "gyro")
    assert accel.values == (0.0, 0.0, 1.0)  # the simulator sends 1 g on z
    assert gyro.values == (0.0, 0.0, 0.0)
    assert len(accel.values) == len(gyro.values) == 3


def test_unplug_marks_it_disconnected_and_replug_is_picked_up(sims):
    sim = sims(rate_hz=100, angles_deg=ramp)
    with SerialSource(f"serial:{sim.link}", ROBOT, reopen_interval_s=0.1) as source:
        assert euler(read_until(source, lambda s: len(euler(s)) >= 10))
        sim.unplug()
        assert wait_for(lambda: source.counters["ports_disconnected"] == 1, source=source)
        status = source.port_status()[0]
        assert not status.connected and status.disconnects == 1 and status.last_error
        # the source keeps running: reads return (nothing) without raising
        for _ in range(3):
            assert source.read(0.05) == []
        assert source.counters["reconnects"] == 0
        sim.replug()
        after = read_until(source, lambda s: len(euler(s)) >= 10)
        assert len(euler(after)) >= 10
        counters = source.counters
        assert counters["reconnects"] == 1 and counters["disconnects"] == 1
        assert counters["ports_disconnected"] == 0 and source.port_status()[0].connected
        sent = list(sim.sent_angles_deg)
        k = align([s.values for s in euler(after)], sent)
        np.testing.assert_allclose([s.values for s in euler(after)], sent[k : k + len(euler(after))],
                                   atol=QUANTUM_DEG / 2 + 1e-12, rtol=0)


def test_unplugged_twice(sims):
    sim = sims(rate_hz=100, angles_deg=(1, 1, 1))
    with SerialSource(f"serial:{sim.link}", ROBOT, reopen_interval_s=0.1) as source:
        for n in (1, 2):
            sim.unplug()
            assert wait_for(lambda: source.counters["disconnects"] == n, source=source)
            sim.replug()
            assert wait_for(lambda: source.counters["reconnects"] == n, source=source)
        assert euler(read_until(source, lambda s: len(euler(s)) >= 5))


def test_missing_ok_waits_for_the_port(sims):
    sim = sims(rate_hz=100, angles_deg=(3, 2, 1), start=False)
    with SerialSource(f"serial:{sim.link}", ROBOT, missing_ok=True, reopen_interval_s=0.1) as source:
        assert source.counters["ports_disconnected"] == 1 and source.read(0.05) == []
        sim.start()
        samples = euler(read_until(source, lambda s: len(euler(s)) >= 3))
        assert samples and samples[0].values == pytest.approx((3, 2, 1), abs=QUANTUM_DEG)
        assert source.counters["ports_disconnected"] == 0


def test_two_ports_mapped_by_the_robot_file(sims):
    a = sims("ttyA", rate_hz=100, angles_deg=(10, 0, 0))
    b = sims("ttyB", rate_hz=50, angles_deg=(0, 0, -176.33))
    robot = Robot(modules=2, sensors=(Sensor(0, port=str(b.link)), Sensor(1), Sensor(2, port=str(a.link))))
    with SerialSource(f"serial:{a.link},{b.link}", robot) as source:
        samples = read_until(source, lambda s: len(euler(s, 0)) >= 5 and len(euler(s, 2)) >= 5)
        assert [p.platform for p in source.port_status()] == [2, 0]
    assert {s.platform for s in samples} == {0, 2}
    assert all(s.values == pytest.approx((10, 0, 0), abs=QUANTUM_DEG) for s in euler(samples, 2))
    assert all(s.values == pytest.approx((0, 0, -176.33), abs=QUANTUM_DEG) for s in euler(samples, 0))


def test_two_ports_in_order_without_robot_ports(sims):
    a = sims("ttyA", rate_hz=100, angles_deg=(1, 0, 0))
    b = sims("ttyB", rate_hz=100, angles_deg=(2, 0, 0))
    with SerialSource(f"serial:{a.link},{b.link}", ROBOT) as source:
        samples = read_until(source, lambda s: len(euler(s, 0)) >= 3 and len(euler(s, 1)) >= 3)
        a.unplug()  # one port gone: the other goes on
        assert wait_for(lambda: source.counters["ports_disconnected"] == 1, source=source)
        later = read_until(source, lambda s: len(euler(s, 1)) >= 10)
    assert euler(samples, 0)[0].values[0] == pytest.approx(1, abs=QUANTUM_DEG)
    assert euler(samples, 1)[0].values[0] == pytest.approx(2, abs=QUANTUM_DEG)
    assert len(euler(later, 1)) >= 10


def test_garbage_and_bad_checksums_are_counted(sims):
    sim = sims(rate_hz=100, angles_deg=(12, -34, 56))
    garbage = bytes(range(0x56, 0x56 + 40))  # no 0x55 in it
    bad = bytearray(encode(0x53, (1000, 2000, 3000, 0)))
    bad[-1] ^= 0xFF
    with SerialSource(f"serial:{sim.link}", ROBOT) as source:
        read_until(source, lambda s: len(euler(s)) >= 5)
        before = source.counters
        sim.inject(garbage + bytes(bad) + garbage + bytes(bad))
        assert wait_for(lambda: source.counters["checksum_errors"] - before["checksum_errors"] >= 2, source=source)
        after_samples = euler(read_until(source, lambda s: len(euler(s)) >= 5))
        after = source.counters
    assert after["checksum_errors"] - before["checksum_errors"] == 2
    assert after["bytes_skipped"] - before["bytes_skipped"] >= 2 * len(garbage)
    # the good packets around the garbage are decoded, the corrupted ones never are
    assert all(s.values == pytest.approx((12, -34, 56), abs=QUANTUM_DEG) for s in after_samples)


def test_read_returns_within_its_timeout_when_nothing_comes(sims):
    sim = sims(rate_hz=100, angles_deg=(0, 0, 0), start=False)
    sim.respond = False
    sim.start()
    with SerialSource(f"serial:{sim.link}", ROBOT) as source:
        start = time.monotonic()
        assert source.read(0.2) == []
        assert source.read(0) == []
        assert time.monotonic() - start < 5  # a sanity bound, not a measurement


def test_close_stops_threads_and_is_idempotent(sims):
    sim = sims(rate_hz=100, angles_deg=(0, 0, 0))
    source = SerialSource(f"serial:{sim.link}", ROBOT)
    read_until(source, lambda s: len(s) >= 3)
    source.close()
    source.close()
    assert source.closed and source.read(1.0) == []
    assert list(source) == []
    assert not [t for t in threading.enumerate() if t.name == f"snakesense serial {sim.link}"]
    # the port is free again: another source can open it
    with SerialSource(f"serial:{sim.link}", ROBOT) as again:
        assert read_until(again, lambda s: len(s) >= 3)


def test_iteration_yields_samples(sims):
    sim = sims(rate_hz=100, angles_deg=(0, 0, 0))
    with SerialSource(f"serial:{sim.link}", ROBOT) as source:
        taken = []
        for sample in source:
            taken.append(sample)
            if len(taken) == 5:
                break
    assert len(taken) == 5 and all(s.kind == "euler" for s in taken)


def test_record_to_a_capture_and_replay_it(sims, tmp_path):
    sim = sims(rate_hz=100, angles_deg=ramp, quaternion=True)
    capture = tmp_path / "bench.wt901"
    with SerialSource(f"serial:{sim.link}", ROBOT, record_to=capture) as source:
        live = read_until(source, lambda s: len(euler(s)) >= 50)
        sim.inject(b"\x01\x02\x03")
        live += read_until(source, lambda s: len(euler(s)) >= 10)
    counters = source.counters
    reader = open_capture(capture)
    records = list(reader)
    assert reader.kind == "capture" and reader.truncated == 0 and reader.records == len(records)
    assert {platform for _, platform, _ in records} == {0}
    assert sum(len(data) for _, _, data in records) == counters["bytes_read"]
    assert [t for t, _, _ in records] == sorted(t for t, _, _ in records)
    with open_source(f"replay:{capture}", ROBOT, fast=True) as replay:
        replayed = []
        while not replay.ended:
            replayed += replay.read(1.0)
        replay_counters = replay.counters
    # the capture holds every chunk read, also those whose samples were still queued at close
    assert len(replayed) == counters["samples"] >= len(live)
    assert [(s.t_s, s.kind, s.values) for s in replayed[: len(live)]] == [(s.t_s, s.kind, s.values) for s in live]
    assert replay_counters["bytes_skipped"] == counters["bytes_skipped"] >= 3


def test_recording_that_fails_stops_but_the_source_goes_on(sims, tmp_path):
    sim = sims(rate_hz=100, angles_deg=(1, 2, 3))
    with SerialSource(f"serial:{sim.link}", ROBOT, record_to=tmp_path / "c.wt901") as source:
        read_until(source, lambda s: len(s) >= 3)
        assert source.counters["record_errors"] == 0
        source._capture.close()  # as if the file could no longer be written
        after = read_until(source, lambda s: len(s) >= 10)
        assert len(after) >= 10 and source.counters["record_errors"] == 1
        assert "c.wt901" in source.record_error and "closed" in source.record_error


# ---- WT901 capture files ----

def test_capture_round_trip(tmp_path):
    path = tmp_path / "c.wt901"
    chunks = [(0.5, 0, b"abc"), (0.25, 3, b""), (1e9, 255, bytes(range(256)) * 300)]  # one > 65535 bytes
    with Wt901CaptureWriter(path) as writer:
        for chunk in chunks:
            writer.write(*chunk)
    assert path.read_bytes().startswith(MAGIC)
    assert writer.records == 4  # the long chunk is split
    records = list(open_capture(path))
    assert records[:2] == chunks[:2]
    assert records[2][0] == records[3][0] == 1e9 and records[2][1] == records[3][1] == 255
    assert len(records[2][2]) == 65535 and records[2][2] + records[3][2] == chunks[2][2]


def test_capture_is_readable_while_written(tmp_path):
    path = tmp_path / "c.wt901"
    writer = Wt901CaptureWriter(path)
    writer.write(1.0, 1, b"xyz")
    assert list(open_capture(path)) == [(1.0, 1, b"xyz")]  # flushed record by record
    writer.close()
    writer.close()
    with pytest.raises(ValueError, match="closed"):
        writer.write(2.0, 1, b"")


def test_truncated_last_record_is_counted_and_skipped(tmp_path):
    path = tmp_path / "c.wt901"
    with Wt901CaptureWriter(path) as writer:
        writer.write(1.0, 0, b"first")
        writer.write(2.0, 1, b"second record")
    data = path.read_bytes()
    last = len(data) - (8 + 1 + 2 + len(b"second record"))
    for cut in range(last + 1, len(data)):  # every cut inside the last record
        (tmp_path / "cut.wt901").write_bytes(data[:cut])
        reader = open_capture(tmp_path / "cut.wt901")
        assert list(reader) == [(1.0, 0, b"first")], cut
        assert reader.truncated == 1 and reader.records == 1
    reader = open_capture(path)
    assert len(list(reader)) == 2 and reader.truncated == 0


def test_empty_capture_and_bad_records(tmp_path):
    path = tmp_path / "c.wt901"
    path.write_bytes(MAGIC)
    assert list(open_capture(path)) == []
    path.write_bytes(MAGIC + struct.pack("<dBH", math.nan, 0, 2) + b"ab" + struct.pack("<dBH", 3.0, 1, 1) + b"c")
    reader = open_capture(path)
    assert list(reader) == [(3.0, 1, b"c")] and reader.bad_records == 1


@pytest.mark.parametrize("content, message", [
    (b"SNAKESENSE-WT901 2\n", "version '2' is not supported"),
    (b"SNAKESENSE-WT9", "truncated WT901 capture header"),
    (b"\x55\x53" + bytes(9), "not a WT901 capture"),
    (b"", "not a WT901 capture"),
])
def test_not_a_capture(tmp_path, content, message):
    path = tmp_path / "x.wt901"
    path.write_bytes(content)
    with pytest.raises(CaptureError, match=message) as info:
        open_capture(path)
    assert str(info.value).startswith(str(path))


def period(k):
    return encode(0x51, (k, 0, 2048, 0)) + encode(0x53, (raw_angle(k * 0.5), 0, 0, 0)) + encode(0x59, (32767, 0, 0, 0))


@pytest.mark.parametrize("block_bytes", [5, 11, 64, 1 << 20])
def test_raw_bin_file_times_from_packet_order(tmp_path, block_bytes):
    garbage = b"\x00\x55\x01"
    stream = b"\x10\x20" + b"".join(period(k) + (garbage if k % 3 == 0 else b"") for k in range(200))
    path = tmp_path / "one.bin"
    path.write_bytes(stream)
    reader = Wt901CaptureReader(path, raw_rate_hz=50.0, block_bytes=block_bytes)
    records = list(reader)
    assert reader.kind == "raw" and b"".join(r[2] for r in records) == stream
    assert {r[1] for r in records} == {0}
    times = sorted({r[0] for r in records})
    assert times == pytest.approx([k / 50.0 for k in range(200)])
    # each period's bytes hold its own packets: the angle packet of period k says k * 0.5 deg
    from snakesense import _core

    parser = _core.Wt901Parser()
    for t_s, _, data in records:
        types, words = parser.feed(data)
        for packet_type, w in zip(types.tolist(), words.tolist()):
            if packet_type == 0x53:
                assert w[0] * 180 / 32768 == pytest.approx(t_s * 50 * 0.5, abs=QUANTUM_DEG)
    assert parser.packets == 600


def test_raw_bin_needs_a_rate_and_other_suffixes_need_the_magic(tmp_path):
    (tmp_path / "a.bin").write_bytes(period(0))
    with pytest.raises(ValueError, match="raw_rate_hz must be a positive number"):
        Wt901CaptureReader(tmp_path / "a.bin", raw_rate_hz=0)
    (tmp_path / "a.dat").write_bytes(period(0))
    with pytest.raises(CaptureError, match=r"must be named \*\.bin"):
        open_capture(tmp_path / "a.dat")


def test_packet_starts_skips_false_candidates():
    good = encode(0x53, (1, 2, 3, 4))
    buffer = np.frombuffer(b"\x55\x53\x00" + good + good[:7] + good, np.uint8)
    starts, types = packet_starts(buffer)
    assert starts.tolist() == [3, 3 + 11 + 7] and types.tolist() == [0x53, 0x53]


def test_raw_bin_of_the_testdata_capture(testdata_dir):
    # testdata/wt901/one_sensor_100hz.bin: angle + quaternion at 100 Hz with noise, a cut packet
    # and a corrupted checksum; its CSV gives every good packet's send time.
    import csv

    from snakesense import _core

    name = testdata_dir / "wt901" / "one_sensor_100hz"
    with open(name.with_suffix(".csv"), newline="") as f:
        expected = [(float(r["t_s"]), int(r["type"]), tuple(int(r[f"w{k}"]) for k in range(4)))
                    for r in csv.DictReader(f)]
    reader = open_capture(name.with_suffix(".bin"), raw_rate_hz=100.0)
    parser = _core.Wt901Parser()
    got = []
    for t_s, platform, data in reader:
        assert platform == 0
        types, words = parser.feed(data)
        got += [(t_s, t, tuple(w)) for t, w in zip(types.tolist(), words.tolist())]
    assert [g[1:] for g in got] == [e[1:] for e in expected]
    np.testing.assert_allclose([g[0] for g in got], [e[0] for e in expected], atol=1e-9, rtol=0)
    # and as a replay source: the same angles at the same times
    robot = Robot(modules=1)
    with open_source(f"replay:{name.with_suffix('.bin')}", robot, fast=True) as replay:
        samples = []
        while not replay.ended:
            samples += replay.read(1.0)
    angles = [(s.t_s, s.values) for s in samples if s.kind == "euler"]
    want = [(t, tuple(v * 180 / 32768 for v in w[:3])) for t, ty, w in expected if ty == 0x53]
    assert len(angles) == len(want) == 1000
    np.testing.assert_allclose([a[0] for a in angles], [w[0] for w in want], atol=1e-9, rtol=0)
    assert [a[1] for a in angles] == [w[1] for w in want]
