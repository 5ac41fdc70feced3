"""The snakesense CAN protocol: the C codec against the DBC, and the can: source (snakesense.sources)."""

import ctypes
import importlib.resources
import importlib.util
import os
import shutil
import subprocess
import sys
import textwrap
import threading
import time
import uuid

import can
import cantools
import numpy as np
import pytest
from can.interfaces.udp_multicast import UdpMulticastBus

from snakesense import Robot, Sensor, _core
from snakesense.sources import (DEG_PER_LSB, DPS_PER_LSB, G_PER_LSB, QUATERNION_PER_LSB, STATUS_CHECKSUM_ERRORS,
                                STATUS_SENSOR_TIMEOUT, Sample, SourceError, open_source)
from snakesense.sources.can import CanDecoder, CanSource, dbc_file, parse_can_uri

KIND_FIRST_ID = {"euler": 0x100, "quaternion": 0x140, "gyro": 0x180, "accel": 0x1C0}
SCALE = {"euler": DEG_PER_LSB, "quaternion": QUATERNION_PER_LSB, "gyro": DPS_PER_LSB, "accel": G_PER_LSB}
SIGNALS = {"euler": ("roll_deg", "pitch_deg", "yaw_deg"), "quaternion": ("qw", "qx", "qy", "qz"),
           "gyro": ("rate_x_dps", "rate_y_dps", "rate_z_dps"), "accel": ("accel_x_g", "accel_y_g", "accel_z_g")}
WAIT_S = 10.0  # upper bound of every wait for frames to arrive


@pytest.fixture(scope="module")
def dbc_path():
    path = importlib.resources.files("snakesense") / "data" / "snakesense.dbc"  # shipped as package data
    assert path.is_file() and path == dbc_file()
    return path


@pytest.fixture(scope="module")
def db(dbc_path):
    return cantools.database.load_file(str(dbc_path), strict=True)


# ---- the DBC: cantools decodes exactly what the C code encodes ----

def test_shipped_dbc_is_what_the_generator_writes(repo_root, dbc_path):
    spec = importlib.util.spec_from_file_location("make_dbc", repo_root / "tools/make_dbc.py")
    make_dbc = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(make_dbc)
    assert dbc_path.read_text(encoding="ascii") == make_dbc.dbc_text()


def test_dbc_has_one_message_per_kind_and_node(db):
    ids = sorted(m.frame_id for m in db.messages)
    assert ids == list(range(0x100, 0x200))
    for m in db.messages:
        kind = next(k for k, first in KIND_FIRST_ID.items() if first <= m.frame_id < first + 64)
        node = m.frame_id - KIND_FIRST_ID[kind]
        assert m.name == f"{kind}_node{node}" and m.length == 8 and not m.is_extended_frame
        assert m.senders == [f"NODE_{node}"]
        names = [s.name for s in m.signals]
        assert names == list(SIGNALS[kind]) + ([] if kind == "quaternion" else ["counter", "status"])
        for s in m.signals[: len(SIGNALS[kind])]:
            assert (s.length, s.is_signed, s.byte_order, s.scale) == (16, True, "little_endian", SCALE[kind])
    assert db.dbc.attributes["Baudrate"].value == 1_000_000
    assert db.get_message_by_frame_id(0x105).get_signal_by_name("roll_deg").unit == "deg"


def _raw_cases(words, rng):
    fixed = [[-32768] * words, [32767] * words, [0] * words, [-1, 1, -32768, 32767][:words],
             [32767, -32768, 0, -1][:words], [256, -256, 255, -255][:words]]
    return fixed + rng.integers(-32768, 32768, (40, words)).tolist()


@pytest.mark.parametrize("kind", KIND_FIRST_ID)
def test_cantools_decodes_what_the_c_code_encodes(db, kind):
    rng = np.random.default_rng(7)
    words = 4 if kind == "quaternion" else 3
    checked = 0
    tails = ((0, 0),) if kind == "quaternion" else \
        ((0, 0), (1, STATUS_SENSOR_TIMEOUT), (127, 2), (128, 4), (255, 7), (254, 255))
    for node in (0, 1, 2, 31, 32, 62, 63):
        for raw in _raw_cases(words, rng):
            for counter, status in tails:
                can_id, data = _core.can_pack(kind, node, raw, counter, status)
                assert can_id == KIND_FIRST_ID[kind] + node and len(data) == 8
                message = db.get_message_by_frame_id(can_id)
                assert message.name == f"{kind}_node{node}"
                unscaled = db.decode_message(can_id, data, scaling=False)
                scaled = db.decode_message(can_id, data, scaling=True)
                names = SIGNALS[kind]
                assert [unscaled[n] for n in names] == raw
                assert [scaled[n] for n in names] == [r * SCALE[kind] for r in raw]
                if kind != "quaternion":
                    assert (unscaled["counter"], unscaled["status"]) == (counter, status)
                    values = dict(zip(names, raw), counter=counter, status=status)
                else:
                    values = dict(zip(names, raw))
                assert db.encode_message(can_id, values, scaling=False) == data  # and the other way round
                checked += 1
    assert checked == 7 * 46 * len(tails)


def test_c_unpack_inverts_pack_and_rejects_what_is_not_ours():
    for kind, first in KIND_FIRST_ID.items():
        raw = [-32768, 12345, 32767, -1][: 4 if kind == "quaternion" else 3]
        can_id, data = _core.can_pack(kind, 63, raw, *((0, 0) if kind == "quaternion" else (200, 5)))
        got = _core.can_unpack(can_id, data)
        assert got[:3] == (kind, 63, tuple(raw))
        assert got[3:] == ((0, 0) if kind == "quaternion" else (200, 5))
    with pytest.raises(ValueError, match="unknown CAN id 0x200"):
        _core.can_unpack(0x200, bytes(8))
    with pytest.raises(ValueError, match="DLC 6, expected 8"):
        _core.can_unpack(0x105, bytes(6))
    with pytest.raises(ValueError):
        _core.can_pack("euler", 64, [0, 0, 0])


# ---- decoding frames into Samples ----

def mapped_robot():
    """3 modules; P0 is node 10, P1 node 3, P2 a WitMotion CAN sensor on id 0x050, P3 node 0."""
    return Robot(modules=3, sensors=(Sensor(0, node=10), Sensor(1, node=3), Sensor(2, can_id=0x050),
                                     Sensor(3, node=0)))


def witmotion(packet_type, words):
    return bytes([0x55, packet_type]) + np.asarray(words, "<i2").tobytes()


def good_frames():
    """(id, data, expected Sample fields without t_s) for every kind, mapping and WitMotion type."""
    out = []
    for node, platform in ((10, 0), (3, 1), (0, 3)):
        for k, kind in enumerate(KIND_FIRST_ID):
            raw = [1000 * node - 32768, 7 * k - 3, 32767 - node, -node][: 4 if kind == "quaternion" else 3]
            quaternion = kind == "quaternion"
            counter = None if quaternion else (17 + k + node) % 256
            status = STATUS_CHECKSUM_ERRORS if node == 3 and not quaternion else 0
            can_id, data = _core.can_pack(kind, node, raw, counter or 0, status)
            out.append((can_id, data, (platform, kind, tuple(r * SCALE[kind] for r in raw), counter, status)))
    for packet_type, kind in ((0x53, "euler"), (0x52, "gyro"), (0x51, "accel")):
        words = [-32768, 16384, 32767]
        out.append((0x050, witmotion(packet_type, words), (2, kind, tuple(w * SCALE[kind] for w in words), None, 0)))
    return out


def sample_fields(s):
    return (s.platform, s.kind, s.values, s.counter, s.status)


def test_decoder_maps_nodes_and_witmotion_ids_to_platforms():
    counters = {}
    decoder = CanDecoder(mapped_robot(), counters)
    out = []
    frames = good_frames()
    for k, (can_id, data, _) in enumerate(frames):
        decoder.decode(can_id, data, 0.5 * k, out)
    assert [sample_fields(s) for s in out] == [f for _, _, f in frames]
    assert [s.t_s for s in out] == [0.5 * k for k in range(len(frames))]
    assert all(isinstance(s, Sample) for s in out)
    assert counters == dict(frames=len(frames), samples=len(frames), unknown_ids=0, bad_dlc=0, node_beyond_robot=0)
    assert out[0].values[0] == -125.068359375  # (10000 - 32768) * 180 / 32768 exactly


def test_bad_frames_are_counted_never_raised():
    counters = {}
    decoder = CanDecoder(mapped_robot(), counters)
    out = []
    e = _core.can_pack("euler", 3, [1, 2, 3], 0, 0)[1]
    bad = [
        (0x7FF, e, {}, "unknown_ids"), (0x0FF, e, {}, "unknown_ids"), (0x200, e, {}, "unknown_ids"),
        (0x000, b"", {}, "unknown_ids"),
        (0x103, e[:6], {}, "bad_dlc"), (0x143, b"", {}, "bad_dlc"), (0x1FF, e[:7], {}, "bad_dlc"),
        (0x128, e, {}, "node_beyond_robot"), (0x1C0 + 63, e, {}, "node_beyond_robot"),
        (0x103, e, {"extended": True}, "extended_ids"), (0x103, b"", {"remote": True}, "remote_frames"),
        (0, b"", {"error": True}, "error_frames"),
        (0x050, e, {}, "witmotion_bad"), (0x050, witmotion(0x53, [1, 2, 3])[:6], {}, "witmotion_bad"),
        (0x050, witmotion(0x54, [1, 2, 3]), {}, "witmotion_other"),
    ]
    for can_id, data, flags, _ in bad:
        decoder.decode(can_id, data, 0.0, out, **flags)
    assert out == []
    expected = {}
    for *_, key in bad:
        expected[key] = expected.get(key, 0) + 1
    assert {k: v for k, v in counters.items() if v and k != "frames"} == expected
    assert counters["frames"] == len(bad) and counters["samples"] == 0
    assert decoder.unknown_id_counts == {0x7FF: 1, 0x0FF: 1, 0x200: 1, 0x000: 1}


def test_random_frames_never_crash_and_every_frame_is_accounted_for():
    rng = np.random.default_rng(11)
    counters = {}
    decoder = CanDecoder(mapped_robot(), counters)
    out = []
    for _ in range(20000):
        can_id = int(rng.choice([rng.integers(0, 0x800), rng.integers(0x100, 0x200), 0x050]))
        data = rng.integers(0, 256, int(rng.choice([8, 8, 8, rng.integers(0, 9)])), dtype=np.uint8).tobytes()
        decoder.decode(can_id, data, 0.0, out)
    assert counters["frames"] == 20000
    assert counters["samples"] == len(out) > 0
    assert sum(v for k, v in counters.items() if k not in ("frames", "samples")) + len(out) == 20000
    assert counters["unknown_ids"] and counters["bad_dlc"] and counters["node_beyond_robot"]
    assert len(decoder.unknown_id_counts) <= CanDecoder.MAX_UNKNOWN_IDS_KEPT


# ---- URIs ----

@pytest.mark.parametrize("uri, expected", [
    ("can:socketcan:can0", ("socketcan", "can0", None)),
    ("can:pcan:PCAN_USBBUS1@500k", ("pcan", "PCAN_USBBUS1", 500_000)),
    ("can:kvaser:0@1M", ("kvaser", "0", 1_000_000)),
    ("can:slcan:/dev/ttyACM0@1000000", ("slcan", "/dev/ttyACM0", 1_000_000)),
    ("can:udp_multicast:ff15:7079:7468:6f6e:6465:6d6f:6d63:6173",
     ("udp_multicast", "ff15:7079:7468:6f6e:6465:6d6f:6d63:6173", None)),
    ("can:virtual:bench@125k", ("virtual", "bench", 125_000)),
])
def test_parse_can_uri(uri, expected):
    assert parse_can_uri(uri) == expected


@pytest.mark.parametrize("uri, message", [
    ("can:", "missing INTERFACE"),
    ("can:socketcan", "missing CHANNEL"),
    ("can:socketcan:", "missing CHANNEL"),
    ("can:socketcan:@1M", "missing CHANNEL"),
    ("can:nosuchbus:0", "unknown CAN interface 'nosuchbus'"),
    ("can:pcan:PCAN_USBBUS1@fast", "bit rate 'fast' is not a number"),
    ("can:pcan:PCAN_USBBUS1@0", "bit rate must be > 0"),
])
def test_bad_can_uris_name_the_wrong_part(uri, message):
    with pytest.raises(SourceError, match=message):
        parse_can_uri(uri)
    with pytest.raises(ValueError, match=message):
        open_source(uri, mapped_robot())


@pytest.mark.parametrize("uri, message", [
    ("sim:nosuch", "sim"), ("", "non-empty"), ("tcp:1.2.3.4", "unknown source"),
    ("replay:", "missing FILE"), ("serial:", "missing PORT"), ("/dev/ttyUSB0", "unknown source"),
])
def test_bad_source_uris(uri, message):
    with pytest.raises(SourceError, match=message):
        open_source(uri, mapped_robot())


def test_fast_is_for_replays_only():
    with pytest.raises(SourceError, match="fast applies to replay"):
        open_source(f"can:virtual:{uuid.uuid4().hex}", mapped_robot(), fast=True)


def test_a_bus_that_cannot_be_opened_is_a_source_error():
    with pytest.raises(SourceError, match=r"can:socketcan:nosuch0: cannot open the CAN bus"):
        open_source("can:socketcan:nosuch0", mapped_robot())


# ---- the virtual bus, end to end in one process ----

def read_until(source, count, wait_s=WAIT_S):
    samples = []
    deadline = time.monotonic() + wait_s
    while len(samples) < count and time.monotonic() < deadline:
        samples += source.read(0.05)
    return samples


def test_virtual_bus_end_to_end():
    channel = f"test-{uuid.uuid4().hex}"
    robot = mapped_robot()
    frames = good_frames()
    noise = [(0x7FF, b"\x01\x02"), (0x101, b"\x00" * 5), (0x12A, bytes(8))]  # unknown, bad DLC, node 42
    with can.Bus(interface="virtual", channel=channel) as sender, open_source(f"can:virtual:{channel}", robot) as src:
        assert isinstance(src, CanSource) and src.realtime and not src.ended
        t0 = time.monotonic()
        for can_id, data in noise + [(i, d) for i, d, _ in frames]:
            sender.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
        samples = read_until(src, len(frames))
        assert [sample_fields(s) for s in samples] == [f for _, _, f in frames]
        assert all(t0 - 1e-3 <= s.t_s <= time.monotonic() for s in samples)  # arrival on the monotonic clock
        assert src.read(0.0) == []
        assert {k: src.counters[k] for k in ("unknown_ids", "bad_dlc", "node_beyond_robot")} == \
            dict(unknown_ids=1, bad_dlc=1, node_beyond_robot=1)
        assert src.counters["frames"] == len(frames) + 3
    assert src.closed
    src.close()  # idempotent
    assert src.read(0.1) == []


def test_sample_times_are_the_bus_receive_timestamps_on_the_monotonic_clock():
    channel = f"test-{uuid.uuid4().hex}"
    _, data = _core.can_pack("euler", 1, [1, 2, 3], 0, 0)
    with can.Bus(interface="virtual", channel=channel, preserve_timestamps=True) as sender, \
            open_source(f"can:virtual:{channel}", Robot(modules=1)) as src:
        sent_mono = time.monotonic()
        sender.send(can.Message(timestamp=time.time() - 0.3, arbitration_id=0x101, data=data, is_extended_id=False))
        sender.send(can.Message(timestamp=12.5, arbitration_id=0x101, data=data, is_extended_id=False))  # not wall time
        time.sleep(0.01)
        before_read = time.monotonic()
        samples = read_until(src, 2)
        assert len(samples) == 2
        assert samples[0].t_s == pytest.approx(sent_mono - 0.3, abs=0.05)  # received 0.3 s ago, says the bus
        assert before_read <= samples[1].t_s <= time.monotonic()  # no usable timestamp: when read took it


def test_iterating_a_can_source_yields_samples_until_closed():
    channel = f"test-{uuid.uuid4().hex}"
    robot = Robot(modules=1)
    with can.Bus(interface="virtual", channel=channel) as sender:
        src = open_source(f"can:virtual:{channel}", robot)
        for k in range(5):
            sender.send(can.Message(arbitration_id=0x101, data=_core.can_pack("euler", 1, [k, 0, 0], k)[1],
                                    is_extended_id=False))
        got = []
        for s in src:
            got.append(s.counter)
            if len(got) == 5:
                src.close()
        assert got == [0, 1, 2, 3, 4]


def test_read_timeout_is_bounded_on_a_silent_bus():
    with open_source(f"can:virtual:{uuid.uuid4().hex}", Robot(modules=1)) as src:
        t0 = time.monotonic()
        assert src.read(0.05) == []
        assert src.read(0.0) == []
        assert time.monotonic() - t0 < 5.0  # a generous bound: read must return, not hang


# ---- udp_multicast across two processes, on loopback only ----

CLONE_NEWNET = 0x40000000
GROUP = UdpMulticastBus.DEFAULT_GROUP_IPv4  # python-can's default IPv4 group

SENDER = textwrap.dedent("""
    import sys, can
    from snakesense import _core
    bus = can.Bus(interface="udp_multicast", channel=sys.argv[1])
    print("ready", flush=True)
    sys.stdin.readline()
    for k in range(int(sys.argv[2])):
        for node in range(4):
            can_id, data = _core.can_pack("euler", node, [100 * node + k, -k, 32767 - k], k % 256, node & 1)
            bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
    bus.send(can.Message(arbitration_id=0x7FF, data=b"x", is_extended_id=False))
    bus.shutdown()
    print("sent", flush=True)
""")


def in_private_network(function):
    """Run ``function`` in a thread moved into a new network namespace with only loopback up
    (multicast routed to lo), so that no packet leaves the machine. Sockets it opens and
    processes it starts live there. Skips the test where namespaces are not allowed."""
    if shutil.which("ip") is None or not sys.platform.startswith("linux"):
        pytest.skip("needs Linux and iproute2 (ip) for a private network namespace")
    result = {}

    def run():
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.unshare(CLONE_NEWNET) != 0:
            result["skip"] = f"cannot create a network namespace: {os.strerror(ctypes.get_errno())}"
            return
        try:
            for cmd in (["ip", "link", "set", "lo", "up", "multicast", "on"],
                        ["ip", "route", "add", "224.0.0.0/4", "dev", "lo"]):
                subprocess.run(cmd, check=True, capture_output=True, timeout=10)
            result["value"] = function()
        except BaseException as e:  # noqa: BLE001 - handed to the test's thread
            result["error"] = e

    thread = threading.Thread(target=run)
    thread.start()
    thread.join(60)
    if "skip" in result:
        pytest.skip(result["skip"])
    if "error" in result:
        raise result["error"]
    return result["value"]


def test_udp_multicast_across_two_processes(tmp_path):
    robot = Robot(modules=3)
    count = 50

    def start():
        src = open_source(f"can:udp_multicast:{GROUP}", robot)
        sender = subprocess.Popen([sys.executable, "-c", SENDER, GROUP, str(count)], stdin=subprocess.PIPE,
                                  stdout=subprocess.PIPE, text=True)
        return src, sender

    src, sender = in_private_network(start)
    try:
        assert sender.stdout.readline().strip() == "ready"
        sender.stdin.write("go\n")
        sender.stdin.flush()
        samples = read_until(src, 4 * count)
        assert sender.wait(WAIT_S) == 0
        samples += src.read(0.2)  # and the unknown frame after them
        expected = [(node, "euler", tuple(v * DEG_PER_LSB for v in (100 * node + k, -k, 32767 - k)), k, node & 1)
                    for k in range(count) for node in range(4)]
        assert [sample_fields(s) for s in samples] == expected
        assert src.counters["unknown_ids"] == 1
    finally:
        src.close()
        if sender.poll() is None:
            sender.kill()
            sender.wait(WAIT_S)
