"""MCAP and Parquet files (snakesense.io.mcap, snakesense.io.foxglove, snakesense.io.parquet,
snakesense.io.framejson): read back by the mcap library and by our replay, Foxglove's schemas,
Parquet equal to CSV."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

mcap = pytest.importorskip("mcap")
pa = pytest.importorskip("pyarrow")
pytest.importorskip("foxglove")

from mcap.reader import make_reader  # noqa: E402

from snakesense import Robot  # noqa: E402
from snakesense.io.csv import CsvError, read_angles  # noqa: E402
from snakesense.io.foxglove import display_urdf, frame_ids  # noqa: E402
from snakesense.io.framejson import FRAME_SCHEMA  # noqa: E402
from snakesense.io.mcap import McapError, mcap_frames, mcap_metadata, mcap_sample_batches, write_angles_mcap  # noqa: E402
from snakesense.io.parquet import (angles_from_arrow, angles_to_arrow, read_angles_parquet, shape_to_arrow,  # noqa: E402
                                   write_angles_parquet)
from snakesense.sources import Sample, open_source  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
ROBOT = REPO / "examples" / "python-n4.toml"
MOTION = REPO / "examples" / "python-n4-motion.csv"


def snakesense(*args) -> None:
    subprocess.run([sys.executable, "-m", "snakesense", *map(str, args)], check=True, timeout=120)


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot.from_toml(ROBOT)


@pytest.fixture(scope="module")
def motion(robot):
    with read_angles(MOTION, robot) as reader:
        chunk = next(iter(reader))
    return chunk.t_s[:300], chunk.angles[:300]


@pytest.fixture(scope="module")
def angles_mcap(tmp_path_factory, robot, motion) -> Path:
    path = tmp_path_factory.mktemp("mcap") / "angles.mcap"
    write_angles_mcap(path, robot, *motion)
    return path


def summary(path: Path):
    with open(path, "rb") as f:
        reader = make_reader(f)
        s = reader.get_summary()
        attachments = {a.name: a for a in reader.iter_attachments()}
        messages = [(s.schemas.get(c.schema_id), c, m) for _, c, m in reader.iter_messages()]
    return s, attachments, messages


def test_mcap_read_back_by_the_mcap_library(angles_mcap, robot, motion):
    s, attachments, messages = summary(angles_mcap)
    channels = {c.topic: (c.message_encoding, s.schemas[c.schema_id].name, s.schemas[c.schema_id].encoding)
                for c in s.channels.values()}
    assert channels == {"/tf": ("protobuf", "foxglove.FrameTransforms", "protobuf"),
                        "/robot_description": ("json", "std_msgs/String", "jsonschema"),
                        "/snakesense/shape": ("json", "snakesense.Frame", "jsonschema"),
                        "/snakesense/samples": ("snakesense.samples/1", "snakesense.Samples", "")}
    counts = {t: 0 for t in channels}
    for _, c, _ in messages:
        counts[c.topic] += 1
    assert counts == {"/tf": 300, "/snakesense/shape": 300, "/snakesense/samples": 300, "/robot_description": 1}
    assert attachments["robot.urdf"].data.decode() == robot.to_urdf()
    assert mcap_metadata(angles_mcap)["robot"] == robot
    log_times = [m.log_time for _, c, m in messages if c.topic == "/snakesense/shape"]
    assert log_times == [round(t * 1e9) for t in motion[0]]


def test_mcap_samples_exact_and_replayed(angles_mcap, robot, motion):
    t_s, angles = motion
    batches = list(mcap_sample_batches(angles_mcap))
    got = np.array([[r[3] for r in b.records] for b in batches])
    assert np.array_equal(got, angles) and np.array_equal([b.records[0][0] for b in batches], t_s)
    with open_source(f"replay:{angles_mcap}", robot, fast=True) as source:
        replayed = [s for s in source]
    expected = [Sample(float(t), i, "euler", tuple(a), None, 0) for t, row in zip(t_s.tolist(), angles.tolist())
                for i, a in enumerate(row)]
    assert replayed == expected


def test_record_mcap_then_run_equals_the_original(tmp_path):
    short = tmp_path / "short.csv"
    short.write_text("\n".join(MOTION.read_text().splitlines()[:201]) + "\n")
    said = subprocess.run([sys.executable, "-m", "snakesense", "record", "--source", f"replay:{short}", "--robot",
                           ROBOT, "-o", tmp_path / "cap.mcap", "--fast"], capture_output=True, text=True, timeout=120)
    assert said.returncode == 0 and "recorded 1000 samples in" in said.stderr, said.stderr  # 200 rows of 5 sensors
    for name, src in (("from_mcap", tmp_path / "cap.mcap"), ("from_csv", short)):
        snakesense("run", ROBOT, "--source", f"replay:{src}", "--fast", "--no-server", "--quiet", "--record",
                   tmp_path / name)
    assert (tmp_path / "from_mcap" / "shape.csv").read_bytes() == (tmp_path / "from_csv" / "shape.csv").read_bytes()
    snakesense("convert", tmp_path / "cap.mcap", "--robot", ROBOT, "-o", tmp_path / "angles.csv", "--quiet")
    converted = np.loadtxt(tmp_path / "angles.csv", delimiter=",", skiprows=1)
    original = np.loadtxt(short, delimiter=",", skiprows=1)
    # a frame for every row, assembled at 100 Hz (the input has no age columns: each sample's age is 0 there)
    assert converted.shape == (200, 21) and original.shape == (200, 16)
    np.testing.assert_allclose(converted[:, :16], original, rtol=0, atol=5e-7)
    np.testing.assert_array_equal(converted[:, 16:], 0.0)


def test_tf_is_foxglove_frame_transforms_and_composes_to_the_shape(angles_mcap, robot, motion):
    from foxglove.messages import FrameTransforms
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    s, _, messages = summary(angles_mcap)
    tf = [(schema, m) for schema, c, m in messages if c.topic == "/tf"]
    schema = tf[0][0]
    assert schema.data == FrameTransforms.get_schema().data  # Foxglove's own descriptor
    files = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
    pool = descriptor_pool.DescriptorPool()
    for fd in files.file:
        pool.Add(fd)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName("foxglove.FrameTransforms"))
    shape = robot.shape(motion[1])
    names = frame_ids(robot)
    for k in (0, 150, 299):
        msg = cls.FromString(tf[k][1].data)
        assert [(t.parent_frame_id, t.child_frame_id) for t in msg.transforms] == list(zip(names[:-2] + [names[-2]],
                                                                                           names[1:]))
        stamp = msg.transforms[0].timestamp
        assert stamp.seconds * 10**9 + stamp.nanos == round(motion[0][k] * 1e9)
        poses = {"p0": (np.eye(3), np.zeros(3))}
        for body, t in enumerate(msg.transforms):
            x, y, z, w = t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w
            q = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                          [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                          [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
            r, p = poses[t.parent_frame_id]
            poses[t.child_frame_id] = (r @ q, p + r @ [t.translation.x, t.translation.y, t.translation.z])
            np.testing.assert_allclose(poses[t.child_frame_id][0], shape.p0_from_body[k, body], atol=1e-12)
            np.testing.assert_allclose(poses[t.child_frame_id][1] * 1000, shape.xyz_mm[k, body], atol=1e-9)


def test_shape_channel_validates_against_the_frame_schema(angles_mcap, robot):
    jsonschema = pytest.importorskip("jsonschema")
    jsonschema.Draft202012Validator.check_schema(FRAME_SCHEMA)
    validator = jsonschema.Draft202012Validator(FRAME_SCHEMA)
    s, _, messages = summary(angles_mcap)
    schema = next(sc for sc, c, _ in messages if c.topic == "/snakesense/shape")
    assert json.loads(schema.data) == FRAME_SCHEMA
    frames = list(mcap_frames(angles_mcap))
    for doc in frames[:50]:
        validator.validate(doc)
    with pytest.raises(jsonschema.ValidationError):
        validator.validate({**frames[0], "sensors": [{"platform": 0, "age_ms": 0, "status": "bad", "twist_deg": None}]})
    description = next(m for _, c, m in messages if c.topic == "/robot_description")
    urdf = json.loads(description.data)["data"]
    assert urdf == display_urdf(robot)
    import xml.etree.ElementTree as ET

    root = ET.fromstring(urdf)
    assert [link.get("name") for link in root.iter("link")] == frame_ids(robot)
    assert {(j.find("parent").get("link"), j.find("child").get("link")) for j in root.iter("joint")} == set(
        zip(frame_ids(robot)[:-2] + [frame_ids(robot)[-2]], frame_ids(robot)[1:]))
    assert all(link.find("visual") is not None for link in root.iter("link"))


def test_mcap_garbage_is_a_clear_error(tmp_path, robot):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap at all")
    with pytest.raises(McapError, match="bad.mcap"):
        list(mcap_sample_batches(bad))
    result = subprocess.run([sys.executable, "-m", "snakesense", "convert", bad, "--robot", ROBOT, "-o",
                             tmp_path / "a.csv"], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and "bad.mcap" in result.stderr and not (tmp_path / "a.csv").exists()


def test_parquet_round_trip_equals_csv(tmp_path, robot, motion):
    t_s, angles = motion
    write_angles_parquet(tmp_path / "angles.parquet", robot, t_s, angles)
    snakesense("shape", ROBOT, tmp_path / "angles.parquet", "-o", tmp_path / "shape.parquet", "--quiet")
    snakesense("shape", ROBOT, tmp_path / "angles.parquet", "-o", tmp_path / "shape.csv", "--quiet")
    import pyarrow.parquet as pq

    table = pq.read_table(tmp_path / "shape.parquet")
    with open(tmp_path / "shape.csv") as f:
        rows = list(csv.reader(f))
    assert table.column_names == rows[0] and table.column_names[0] == "t_s"
    assert all(field.type == pa.float64() for field in table.schema)
    exact = shape_to_arrow(t_s, robot.shape(angles))
    assert table.equals(exact)  # float64, not rounded: the very numbers of robot.shape
    csv_values = np.array(rows[1:], dtype=np.float64)
    np.testing.assert_allclose(np.column_stack([c.to_numpy() for c in table.columns]), csv_values, atol=5e-7, rtol=0)
    back_t, back_angles, kind = angles_from_arrow(pq.read_table(tmp_path / "angles.parquet"), robot)
    assert kind == "euler" and np.array_equal(back_t, t_s) and np.array_equal(back_angles, angles)
    assert angles_to_arrow(robot, t_s, angles).equals(pq.read_table(tmp_path / "angles.parquet"))


def test_parquet_bad_input_names_the_cell(tmp_path, robot, motion):
    import pyarrow.parquet as pq

    t_s, angles = motion
    table = angles_to_arrow(robot, t_s, angles)
    column = table["s2_pitch_deg"].to_pylist()
    column[7] = None
    pq.write_table(table.set_column(table.column_names.index("s2_pitch_deg"), "s2_pitch_deg", pa.array(column)),
                   tmp_path / "nulls.parquet")
    with pytest.raises(CsvError, match=r"nulls.parquet: row 8: column 's2_pitch_deg' is null"):
        list(read_angles_parquet(tmp_path / "nulls.parquet", robot))
    pq.write_table(table.drop(["s4_yaw_deg"]), tmp_path / "short.parquet")
    with pytest.raises(CsvError, match="missing column 's4_yaw_deg'"):
        read_angles_parquet(tmp_path / "short.parquet", robot)


# ---- the chain estimator's health in Parquet and MCAP; the frame schema's optional parts ----

def planted_health(modules: int, frames: int):
    """A ChainHealth of ``frames`` frames with every case: a distrusted sensor, two at once, a sensor left out
    (NaN residual), an unobservable joint, a fit that did not converge."""
    from snakesense.estimators.chain import ChainHealth

    rng = np.random.default_rng(5)
    h = ChainHealth(modules, frames)
    h.iterations[:] = rng.integers(1, 11, frames)
    h.converged[:] = True
    h.converged[3] = False
    h.at_limit_count[:] = 0
    h.at_limit_count[4] = 2
    h.cost[:] = rng.uniform(0, 5, frames)
    h.heading_residual_deg[:] = rng.normal(0, 1, (frames, modules + 1))
    h.heading_residual_deg[2, 3] = np.nan
    h.distrusted[:] = False
    h.distrusted[1, 2] = True
    h.distrusted[5, [1, 3]] = True
    h.unobservable[:] = False
    h.unobservable[6, 0] = True
    return h


def test_parquet_chain_columns_are_the_csvs(tmp_path, robot, motion):
    import io

    import pyarrow.parquet as pq
    from snakesense.io.csv import ShapeWriter, chain_columns
    from snakesense.io.parquet import ShapeParquetWriter

    t_s, angles = motion[0][:10], motion[1][:10]
    shape, health = robot.shape(angles), planted_health(robot.modules, 10)
    text = io.BytesIO()
    ShapeWriter(text, robot, chain=True).write(t_s, shape, health)
    writer = ShapeParquetWriter(tmp_path / "s.parquet", robot, chain=True)
    writer.write(t_s, shape, health)
    writer.close()
    table = pq.read_table(tmp_path / "s.parquet")
    rows = list(csv.reader(io.StringIO(text.getvalue().decode())))
    assert table.column_names == rows[0] and rows[0][-len(chain_columns(robot)):] == chain_columns(robot)
    assert table.equals(shape_to_arrow(t_s, shape, health))
    for k, name in enumerate(rows[0]):
        column = table[name]
        assert column.type == (pa.string() if name == "chain_distrusted" else pa.float64()), name
        for value, cell in zip(column.to_pylist(), (r[k] for r in rows[1:])):
            if name == "chain_distrusted":
                assert value == cell
            elif value is None:
                assert cell == "", (name, cell)  # a sensor left out: null in Parquet, empty in the CSV
            else:
                assert abs(value - float(cell)) <= 5e-7, (name, value, cell)
    assert table["chain_distrusted"].to_pylist()[:6] == ["", "P2", "", "", "", "P1+P3"]
    assert table["s3_heading_residual_deg"].null_count == 1


def test_shape_with_chain_to_parquet_and_mcap_equals_the_csv(tmp_path, robot, motion):
    import pyarrow.parquet as pq

    angles = tmp_path / "angles.csv"
    angles.write_text("\n".join(MOTION.read_text().splitlines()[:101]) + "\n")
    for suffix in ("csv", "parquet", "mcap"):
        snakesense("shape", ROBOT, angles, "--estimator", "chain", "-o", tmp_path / f"shape.{suffix}", "--quiet")
    table = pq.read_table(tmp_path / "shape.parquet")
    with open(tmp_path / "shape.csv") as f:
        rows = list(csv.reader(f))
    assert table.column_names == rows[0] and "chain_cost" in rows[0]
    numeric = [k for k, name in enumerate(rows[0]) if name != "chain_distrusted"]
    values = np.array([[float(r[k]) if r[k] else np.nan for k in numeric] for r in rows[1:]])
    got = np.column_stack([table[rows[0][k]].to_numpy(zero_copy_only=False) for k in numeric]).astype(float)
    np.testing.assert_allclose(got, values, atol=5e-7, rtol=0)
    frames = list(mcap_frames(tmp_path / "shape.mcap"))
    k = rows[0].index("chain_iterations")
    assert [f["chain"]["iterations"] for f in frames] == [int(r[k]) for r in rows[1:]]
    k = rows[0].index("s2_heading_residual_deg")
    assert [f["sensors"][2]["heading_residual_deg"] for f in frames] == [float(r[k]) for r in rows[1:]]


def test_the_frame_schema_takes_the_chain_run_s_and_a_calibrations_progress(robot, motion):
    jsonschema = pytest.importorskip("jsonschema")
    from snakesense.estimators.chain import ChainHealth
    from snakesense.io.framejson import FrameEncoder

    validator = jsonschema.Draft202012Validator(FRAME_SCHEMA)
    shape = robot.shape(motion[1][0])
    health = ChainHealth(robot.modules)
    health.invalidate()
    encoder = FrameEncoder(robot.modules)
    progress = {"state": "hold still", "done_s": 1.2, "total_s": 3.0}
    doc = json.loads(encoder.encode_parts(1.5, 7, shape, np.zeros(5), ("ok",) * 5, 0.25, False, run_s=0.5,
                                          health=health, calibration=progress))
    assert doc["run_s"] == 0.5 and doc["calibration"] == progress and doc["chain"]["cost"] is None
    validator.validate(doc)
    for bad in ({**doc, "run_s": "soon"}, {**doc, "calibration": {"state": "hold still"}},
                {**doc, "chain": {**doc["chain"], "converged": 1}}):
        with pytest.raises(jsonschema.ValidationError):
            validator.validate(bad)


def test_simulate_writes_angles_as_parquet_and_mcap(tmp_path, robot):
    import pyarrow.parquet as pq

    for suffix in ("csv", "parquet", "mcap"):
        snakesense("simulate", ROBOT, "--seconds", "2", "--seed", "3", "-o", tmp_path / f"angles.{suffix}", "--quiet")
    table = pq.read_table(tmp_path / "angles.parquet")
    values = np.column_stack([c.to_numpy() for c in table.columns])
    text = np.loadtxt(tmp_path / "angles.csv", delimiter=",", skiprows=1)
    assert table.column_names == (tmp_path / "angles.csv").read_text().splitlines()[0].split(",")
    np.testing.assert_allclose(values, text, atol=5e-7 + 1e-12, rtol=0)  # the CSV's rows, not rounded
    batches = list(mcap_sample_batches(tmp_path / "angles.mcap"))
    euler = values[:, 1:1 + 3 * robot.sensor_count].reshape(len(values), -1, 3)  # the age columns after them
    assert np.array_equal([[r[3] for r in b.records] for b in batches], euler)
    assert [b.records[0][0] for b in batches] == values[:, 0].tolist()
    assert len(list(mcap_frames(tmp_path / "angles.mcap"))) == len(values)


def test_a_live_run_logs_mcap_and_serves_foxglove(tmp_path, robot):
    """run --record DIR --mcap --foxglove: the banner says where; a Foxglove client is offered the channels
    and gets the frames; DIR/run.mcap holds the recording's frames and samples."""
    import asyncio
    import select
    import struct

    import aiohttp

    short = tmp_path / "short.csv"
    short.write_text("\n".join(MOTION.read_text().splitlines()[:301]) + "\n")
    proc = subprocess.Popen([sys.executable, "-m", "snakesense", "run", ROBOT, "--source", f"replay:{short}",
                             "--no-server", "--record", tmp_path / "rec", "--mcap", "--foxglove", "0",
                             "--seconds", "6"], stderr=subprocess.PIPE)
    banner = b""
    try:
        while b"Ctrl-C to stop" not in banner:
            assert proc.poll() is None and select.select([proc.stderr], [], [], 20)[0], banner
            banner += os.read(proc.stderr.fileno(), 65536)
        text = banner.decode()
        assert f"recording to {tmp_path / 'rec' / 'run.mcap'} too" in text
        url = text.split("serving Foxglove at ", 1)[1].split()[0]
        assert url.startswith("ws://127.0.0.1:")

        async def client() -> tuple[set, bytes]:
            async with aiohttp.ClientSession() as http, http.ws_connect(url, protocols=["foxglove.sdk.v1", "foxglove.websocket.v1"]) as ws:
                channels: dict = {}
                while "/snakesense/shape" not in channels:
                    msg = await asyncio.wait_for(ws.receive(), 10)
                    if msg.type == aiohttp.WSMsgType.TEXT and json.loads(msg.data).get("op") == "advertise":
                        channels.update({c["topic"]: c for c in json.loads(msg.data)["channels"]})
                await ws.send_str(json.dumps({"op": "subscribe", "subscriptions": [
                    {"id": 1, "channelId": channels["/snakesense/shape"]["id"]}]}))
                while True:
                    msg = await asyncio.wait_for(ws.receive(), 10)
                    if msg.type == aiohttp.WSMsgType.BINARY and msg.data[0] == 1:  # message data
                        assert struct.unpack_from("<I", msg.data, 1)[0] == 1
                        return set(channels), msg.data[13:]

        topics, payload = asyncio.run(client())
        assert topics >= {"/tf", "/robot_description", "/snakesense/shape", "/snakesense/samples"}
        frame = json.loads(payload)
        assert len(frame["joints_deg"]) == robot.modules and frame["run_s"] is not None
        assert proc.wait(30) == 0  # the replay's end (or --seconds)
    finally:
        proc.kill()
        proc.wait(30)
    with open(tmp_path / "rec" / "shape.csv") as f:
        rows = list(csv.DictReader(f))
    frames = list(mcap_frames(tmp_path / "rec" / "run.mcap"))
    by_t = {f["t_s"]: f for f in frames}
    assert len(rows) > 50 and all(float(r["g_z_mm"]) == by_t[float(r["t_s"])]["g"]["xyz_mm"][2] for r in rows)
    assert sum(len(b.records) for b in mcap_sample_batches(tmp_path / "rec" / "run.mcap")) >= 5 * len(rows)
