"""The WT901 protocol from Python: the C parser and encoder through the binding, the command
frames, and ``snakesense wt901`` against a simulated sensor that obeys (or ignores) them."""

from __future__ import annotations

import argparse
import io
import random
import re
import struct

import numpy as np
import pytest

from snakesense import _core
from snakesense.cli import wt901 as wt901_cli
from snakesense.sources import wt901_setup as wt901_tool
from wt901sim import SimulatedWt901, encode, quaternion_wxyz, raw_angle

QUANTUM_DEG = 180.0 / 32768.0
TYPES = (0x50, 0x51, 0x52, 0x53, 0x54, 0x59)


def feed_all(parser, data, split=None):
    """Feed data (in pieces at the offsets in ``split``) and return all packets as (type, words)."""
    cuts = [0] + list(split or []) + [len(data)]
    out = []
    for a, b in zip(cuts, cuts[1:]):
        types, words = parser.feed(data[a:b])
        assert types.dtype == np.uint8 and words.dtype == np.int16 and words.shape == (len(types), 4)
        out += [(t, tuple(w)) for t, w in zip(types.tolist(), words.tolist())]
    return out


# ---- the parser and encoder ----

def test_datasheet_example_yaw():
    # Datasheet 5.1.4 worked example: YawH YawL = 0x82 0x9C -> (short)0x829C / 32768 * 180 = -176.33 deg.
    packet = bytes([0x55, 0x53, 0, 0, 0, 0, 0x9C, 0x82, 0, 0])
    packet += bytes([sum(packet) & 0xFF])
    parser = _core.Wt901Parser()
    [(packet_type, words)] = feed_all(parser, packet)
    assert packet_type == 0x53 and words[2] == -32100 == struct.unpack("<h", b"\x9c\x82")[0]
    assert round(words[2] * 180 / 32768, 2) == -176.33
    assert parser.packets == 1 and parser.checksum_errors == 0 and parser.bytes_skipped == 0


@pytest.mark.parametrize("packet_type", TYPES)
def test_every_packet_type_and_the_encoder(packet_type):
    rng = random.Random(packet_type)
    for _ in range(50):
        words = tuple(rng.randint(-32768, 32767) for _ in range(4))
        packet = _core.wt901_encode(packet_type, list(words))
        assert packet == encode(packet_type, words)  # the C encoder agrees with the Python one
        assert feed_all(_core.Wt901Parser(), packet) == [(packet_type, words)]


def test_unknown_types_are_returned_and_counted():
    parser = _core.Wt901Parser()
    assert feed_all(parser, encode(0x5F, (1, 2, 3, 4))) == [(0x5F, (1, 2, 3, 4))]
    assert parser.unknown_types == 1 and parser.packets == 1


def stream_of(n, seed=0):
    rng = random.Random(seed)
    packets = [(rng.choice(TYPES), tuple(rng.randint(-32768, 32767) for _ in range(4))) for _ in range(n)]
    return packets, b"".join(encode(t, w) for t, w in packets)


def test_split_reads_at_every_byte_boundary():
    packets, data = stream_of(5)
    for cut in range(len(data) + 1):
        assert feed_all(_core.Wt901Parser(), data, [cut]) == packets, cut
    for a in range(0, len(data), 3):  # and in three pieces
        for b in range(a, len(data), 5):
            assert feed_all(_core.Wt901Parser(), data, [a, b]) == packets


def test_byte_by_byte():
    packets, data = stream_of(20, seed=1)
    parser = _core.Wt901Parser()
    assert feed_all(parser, data, range(1, len(data))) == packets
    assert parser.packets == 20


def test_garbage_between_packets():
    rng = random.Random(7)
    packets, out = [], bytearray()
    skipped = 0
    for _ in range(200):
        garbage = bytes(rng.choice([b for b in range(256) if b != 0x55]) for _ in range(rng.randint(0, 30)))
        t, w = rng.choice(TYPES), tuple(rng.randint(-32768, 32767) for _ in range(4))
        out += garbage + encode(t, w)
        skipped += len(garbage)
        packets.append((t, w))
    parser = _core.Wt901Parser()
    assert feed_all(parser, bytes(out), range(0, len(out), 64)) == packets
    assert parser.bytes_skipped == skipped and parser.checksum_errors == 0


def test_corrupted_checksums_and_cut_packets():
    good = encode(0x53, (100, 200, 300, 0))
    bad = bytearray(good)
    bad[-1] ^= 0x01
    cut = good[:6]  # a packet cut short on the wire, then a whole one
    parser = _core.Wt901Parser()
    got = feed_all(parser, bytes(bad) + good + cut + good + bytes(bad))
    assert got == [(0x53, (100, 200, 300, 0))] * 2
    assert parser.checksum_errors == 3  # two corrupted, one cut short
    parser.reset()
    assert (parser.packets, parser.bytes_skipped, parser.checksum_errors) == (0, 0, 0)


def test_feed_takes_bytes_like_objects():
    packet = encode(0x53, (1, 2, 3, 4))
    for data in (packet, bytearray(packet), memoryview(packet), np.frombuffer(packet, np.uint8)):
        assert feed_all(_core.Wt901Parser(), data) == [(0x53, (1, 2, 3, 4))]
    with pytest.raises(TypeError, match="bytes-like"):
        _core.Wt901Parser().feed("text")
    assert feed_all(_core.Wt901Parser(), b"") == []


def test_angle_quantisation():
    for deg in np.linspace(-179.99, 179.99, 1001):
        assert abs(raw_angle(deg) * 180 / 32768 - deg) <= QUANTUM_DEG / 2 + 1e-12
    w, x, y, z = quaternion_wxyz(10, 20, 30)
    assert w * w + x * x + y * y + z * z == pytest.approx(1)


# ---- command frames ----

@pytest.mark.parametrize("frame, expected", [
    (wt901_tool.unlock_command(), "ff aa 69 88 b5"),
    (wt901_tool.save_command(), "ff aa 00 00 00"),
    (wt901_tool.rate_command(100), "ff aa 03 09 00"),
    (wt901_tool.rate_command(200), "ff aa 03 0b 00"),
    (wt901_tool.rate_command(10), "ff aa 03 06 00"),
    (wt901_tool.rate_command(0.2), "ff aa 03 01 00"),
    (wt901_tool.calibration_command(wt901_tool.CALSW_ACCEL), "ff aa 01 01 00"),
    (wt901_tool.calibration_command(wt901_tool.CALSW_MAG), "ff aa 01 07 00"),
    (wt901_tool.calibration_command(wt901_tool.CALSW_ZERO_YAW), "ff aa 01 04 00"),
    (wt901_tool.calibration_command(wt901_tool.CALSW_NORMAL), "ff aa 01 00 00"),
    (wt901_tool.content_command([0x53, 0x59]), "ff aa 02 08 02"),
    (wt901_tool.content_command([0x51, 0x52, 0x53, 0x54]), "ff aa 02 1e 00"),  # the factory default
])
def test_command_frames(frame, expected):
    assert frame.hex(" ") == expected


def test_bad_command_values():
    with pytest.raises(ValueError, match="no output rate 7 Hz; it has 0.2, 0.5, 1, 2, 5, 10, 20, 50, 100, 200"):
        wt901_tool.rate_command(7)
    with pytest.raises(ValueError, match="no output rate 125 Hz"):  # 0x0A: WT931 only
        wt901_tool.rate_command(125)
    with pytest.raises(ValueError, match="packet type 0x60"):
        wt901_tool.content_command([0x60])


# ---- snakesense wt901 against the simulated sensor ----

@pytest.fixture
def parser():
    p = argparse.ArgumentParser(prog="snakesense")
    sub = p.add_subparsers(dest="command", required=True)
    wt901_cli.register(sub)
    return p


@pytest.fixture
def sensor(tmp_path):
    sims = []

    def make(**kwargs):
        kwargs.setdefault("rate_hz", 10)
        kwargs.setdefault("angles_deg", (1.0, -2.0, 50.0))
        before_start = {key: kwargs.pop(key) for key in ("respond", "obey", "rsw", "noise") if key in kwargs}
        sim = SimulatedWt901(tmp_path / "ttyWT", **kwargs)
        for key, value in before_start.items():
            setattr(sim, key, value)
        sims.append(sim)
        return sim.start()

    yield make
    for sim in sims:
        sim.stop()


def run(parser, *argv):
    argv = [str(a) for a in argv]
    if "--wait" not in argv:
        argv[1:1] = ["--wait", "0.4"]  # shorter looks at the stream than the default 1 s
    args = parser.parse_args(["wt901", *argv])
    return args.func(args)


UNLOCK = (0x69, 0xB588, True)
SAVE = (0x00, 0x0000, True)


@pytest.mark.parametrize("rate_hz, code", [(100, 0x09), (200, 0x0B), (50, 0x08)])
def test_set_rate(parser, sensor, capsys, rate_hz, code):
    sim = sensor(rate_hz=10)
    assert run(parser, sim.link, "set-rate", rate_hz) == 0
    assert sim.rate_hz == rate_hz
    assert sim.commands == [UNLOCK, (0x03, code, True), UNLOCK, SAVE]
    err = capsys.readouterr().err
    before = float(re.search(r"sensor sends at ([0-9.]+) Hz; setting", err).group(1))
    after = float(re.search(r"ok: the sensor now sends at ([0-9.]+) Hz", err).group(1))
    assert before == pytest.approx(10, rel=0.2) and after == pytest.approx(rate_hz, rel=0.2)


def test_set_rate_down_to_a_slow_rate(parser, sensor):
    sim = sensor(rate_hz=100)
    assert run(parser, sim.link, "set-rate", 5, "--wait", 0.5) == 0  # options also after COMMAND
    assert sim.rate_hz == 5


def test_set_rate_on_a_sensor_that_ignores_commands(parser, sensor, capsys):
    sim = sensor(rate_hz=10, obey=False)
    assert run(parser, sim.link, "set-rate", 100) == 2
    err = capsys.readouterr().err
    measured = re.search(r"after set-rate: the sensor sends at ([0-9.]+) Hz, not 100 Hz", err)
    assert measured and float(measured.group(1)) == pytest.approx(10, rel=0.2) and "locked" in err
    assert [c[:2] for c in sim.commands] == [(0x69, 0xB588), (0x03, 0x09), (0x69, 0xB588), (0x00, 0)]


def test_silent_sensor_gets_no_commands(parser, sensor, capsys):
    sim = sensor(respond=False)
    assert run(parser, sim.link, "save") == 2
    assert "before save: no valid WT901 packets (0 bytes in 0.4 s" in capsys.readouterr().err
    assert sim.commands == []


def test_garbage_only_is_not_a_sensor(parser, sensor, capsys):
    # no packets, only noise: what a wrong baud rate looks like
    sim = sensor(rsw=0, noise=bytes([0x55, 0x53]) + bytes(9) + b"\x00\x01")
    assert run(parser, sim.link, "zero-yaw") == 2
    err = capsys.readouterr().err
    assert "before zero-yaw: no valid WT901 packets" in err and "check the port, the baud rate (--baud)" in err
    assert " 0 checksum errors" not in err and sim.commands == []


def test_calibrate_accel(parser, sensor, capsys):
    sim = sensor()
    assert run(parser, sim.link, "calibrate-accel", "--hold", 0.2) == 0
    assert sim.commands == [UNLOCK, (0x01, 1, True), UNLOCK, (0x01, 0, True), UNLOCK, SAVE]
    assert sim.calsw == 0 and sim.saves == 1
    assert "keep the sensor level and still" in capsys.readouterr().err


def test_calibrate_mag_prompts_between_start_and_stop(parser, sensor, capsys, monkeypatch):
    sim = sensor()

    class Operator(io.StringIO):
        """Answers the prompt; checks that calibration is running when it is asked."""

        seen_calsw = None

        def readline(self, *args):
            Operator.seen_calsw = sim.calsw
            return super().readline(*args)

    monkeypatch.setattr("sys.stdin", Operator("\n"))
    assert run(parser, sim.link, "calibrate-mag") == 0
    assert Operator.seen_calsw == 7  # the sensor was calibrating while the operator turned it
    assert sim.commands == [UNLOCK, (0x01, 7, True), UNLOCK, (0x01, 0, True), UNLOCK, SAVE]
    err = capsys.readouterr().err
    assert "turn the sensor slowly about all axes, press Enter when done" in err
    assert "ok: magnetometer calibrated and saved" in err


def test_calibrate_mag_without_an_answer_stops_and_does_not_save(parser, sensor, capsys, monkeypatch):
    sim = sensor()
    monkeypatch.setattr("sys.stdin", io.StringIO(""))
    assert run(parser, sim.link, "calibrate-mag") == 2
    assert sim.commands == [UNLOCK, (0x01, 7, True), UNLOCK, (0x01, 0, True)]
    assert sim.calsw == 0 and sim.saves == 0
    assert "calibration stopped and not saved" in capsys.readouterr().err


def test_zero_yaw(parser, sensor, capsys):
    sim = sensor(angles_deg=(1.0, -2.0, 50.0))
    assert run(parser, sim.link, "zero-yaw") == 0
    assert sim.commands == [UNLOCK, (0x01, 4, True), UNLOCK, (0x01, 0, True), UNLOCK, SAVE]
    assert sim.angles_at(0)[2] == pytest.approx(0)
    assert "ok: yaw reads 0.00 deg; saved" in capsys.readouterr().err


def test_zero_yaw_that_did_not_happen(parser, sensor, capsys):
    sim = sensor(angles_deg=(0, 0, 50.0), obey=False)
    assert run(parser, sim.link, "zero-yaw") == 2
    assert "after zero-yaw: yaw reads 50.00 deg, not ~0" in capsys.readouterr().err


def test_save(parser, sensor):
    sim = sensor()
    assert run(parser, sim.link, "save") == 0
    assert sim.commands == [UNLOCK, SAVE] and sim.saves == 1


def test_wrong_baud_rate_option_is_used(parser, sensor, monkeypatch):
    sim = sensor()
    opened = []
    real = wt901_tool.open_port
    monkeypatch.setattr(wt901_cli, "open_port", lambda port, baud: opened.append(baud) or real(port, baud))
    assert run(parser, sim.link, "--baud", 9600, "save") == 0
    assert run(parser, sim.link, "save", "--baud", 230400) == 0
    assert run(parser, sim.link, "save") == 0
    assert opened == [9600, 230400, wt901_tool.DEFAULT_BAUD]


def test_missing_port(parser, tmp_path, capsys):
    assert run(parser, tmp_path / "nope", "save") == 2
    assert f"{tmp_path / 'nope'}: cannot open" in capsys.readouterr().err


@pytest.mark.parametrize("argv, message", [
    (["set-rate", "7"], "the WT901 has no output rate 7 Hz"),
    (["set-rate", "fast"], "not a number: 'fast'"),
    (["calibrate-accel", "--hold", "0"], "must be a number of seconds > 0"),
    (["--baud", "x", "save"], "must be a positive integer, got 'x'"),
    (["reboot"], "invalid choice: 'reboot'"),
])
def test_bad_arguments(parser, capsys, argv, message):
    with pytest.raises(SystemExit) as info:
        parser.parse_args(["wt901", "/dev/ttyUSB0", *argv])
    assert info.value.code == 2 and message in capsys.readouterr().err


def test_help_cites_the_datasheet(parser, capsys):
    with pytest.raises(SystemExit):
        parser.parse_args(["wt901", "--help"])
    out = capsys.readouterr().out
    assert "datasheet v20-0702" in out and "5.2.9" in out and "FF AA 69 88 B5" in out


# ---- the shared captures in testdata/wt901 (built without snakesense's encoder) ----

def captures(testdata_dir):
    import csv

    with open(testdata_dir / "wt901" / "captures.csv", newline="") as f:
        return list(csv.DictReader(f))


def expected_packets(path):
    import csv

    with open(path, newline="") as f:
        return [(int(r["type"]), tuple(int(r[f"w{k}"]) for k in range(4))) for r in csv.DictReader(f)]


@pytest.mark.parametrize("name", ["one_sensor_100hz", "all_types_10hz"])
def test_testdata_captures_in_any_split(testdata_dir, name):
    [row] = [r for r in captures(testdata_dir) if r["name"] == name]
    data = (testdata_dir / "wt901" / f"{name}.bin").read_bytes()
    expected = expected_packets(testdata_dir / "wt901" / f"{name}.csv")
    assert len(data) == int(row["bytes"]) and len(expected) == int(row["packets"])
    rng = random.Random(3)
    for splits in ([], sorted(rng.sample(range(len(data)), 50)), list(range(1, len(data), 7))):
        parser = _core.Wt901Parser()
        assert feed_all(parser, data, splits) == expected
        assert (parser.packets, parser.bytes_skipped, parser.checksum_errors, parser.unknown_types) == \
            tuple(int(row[k]) for k in ("packets", "bytes_skipped", "checksum_errors", "unknown_types"))
