"""Sensor timing (snakesense.model.resample, docs/timing.md): every sensor's orientation interpolated
to the frame's time from its samples before and after, in one piece and over chunks; the si_age_ms
columns of ANGLES.csv (simulate, convert, run --record); `shape --interpolate` and
`calibrate --interpolate`; the errors of a file without ages or out of time order."""

import subprocess
import sys

import numpy as np
import pytest

from snakesense import Robot, Tool
from snakesense.calibration import read_recording
from snakesense.estimators import make_estimator
from snakesense.estimators.files import aligned_chunks, run_shape
from snakesense.io.csv import CsvError, age_columns, angles_header, read_angles
from snakesense.model.resample import SampleAligner, align, quaternions_of
from snakesense.model.rotations import (euler_deg_from_matrix, matrix_from_quaternion, quaternion_from_euler_deg,
                                        rotation_angle_deg)
from snakesense.sim.sensors import load_profile
from snakesense.sim.simulate import simulate

CLI = [sys.executable, "-m", "snakesense"]


def robot_n4():
    return Robot(modules=4, d1_mm=30.0, d2_mm=30.0, tool=Tool((0, 0, 50), (0, 0, 0)), name="timing-n4")


def table(sim, rate_hz=100.0):
    parts = list(sim.angle_chunks_with_ages(rate_hz))
    return tuple(np.concatenate([p[k] for p in parts]) for k in range(3))


@pytest.fixture(scope="module")
def moving():
    """30 s of +-90 deg random motion, WT901 sensors (free-running, 1 deg heading noise)."""
    robot = robot_n4()
    sim = simulate(robot, motion="random", seconds=30.0, seed=4)
    t_s, euler, age_ms = table(sim)
    return robot, sim, t_s, euler, age_ms


def test_rows_carry_each_sensors_age_since_its_latest_arrival(moving):
    robot, sim, t_s, euler, age_ms = moving
    t2, e2 = sim.angles_table(100.0)
    assert np.array_equal(t2, t_s) and np.array_equal(e2, euler)
    assert age_ms.shape == (len(t_s), robot.sensor_count)
    assert np.all(age_ms >= 0) and np.all(age_ms < 20.0)  # 100 Hz sensors: a period, a late sample at most
    rec = sim.recording  # each row's sample arrived age_ms before it: one of the sensor's arrivals
    for i in range(robot.sensor_count):
        arrivals = rec.arrival_t_s[rec.present[:, i], i]
        k = np.searchsorted(arrivals, t_s - age_ms[:, i] * 1e-3 - 1e-9)
        np.testing.assert_allclose(arrivals[k], t_s - age_ms[:, i] * 1e-3, atol=1e-9)


def test_interpolated_orientations_are_nearer_the_truth_and_the_shape_too(moving):
    """Against the true G at the frames' times: the chain estimator's error falls by more than half;
    the direct estimator's by a quarter at least (its heading noise stays)."""
    robot, sim, t_s, euler, age_ms = moving
    truth = sim.truth(t_s).xyz_mm[:, -1]
    aligned, ready, interpolated = align(t_s, quaternions_of(euler, "euler"), age_ms, latency_ms=1.2)
    assert ready == len(t_s) and interpolated.mean() > 0.99
    for name, factor in (("chain", 0.5), ("direct", 0.75)):
        latest = make_estimator(name, robot).estimate_batch(euler, "euler")[0].xyz_mm[:, -1]
        now = make_estimator(name, robot).estimate_batch(aligned, "quaternion")[0].xyz_mm[:, -1]
        before, after = np.abs(latest - truth).mean(), np.abs(now - truth).mean()
        assert after < factor * before, (name, before, after)


def test_a_steady_turn_is_interpolated_exactly():
    """One sensor turning at 90 deg/s about z, sampled every 10 ms at a 3.7 ms phase, frames every
    10 ms: the interpolated yaw is the true yaw at each frame's time (latency given or not)."""
    for latency_ms in (0.0, 1.5):
        sample_t = 0.0037 + 0.01 * np.arange(200)
        arrival = sample_t + latency_ms * 1e-3
        frames_t = 0.02 + 0.01 * np.arange(195)
        latest = np.searchsorted(arrival, frames_t, side="right") - 1
        yaw = 90.0 * sample_t[latest]
        euler = np.zeros((len(frames_t), 1, 3))
        euler[:, 0, 2] = yaw
        age_ms = ((frames_t - arrival[latest]) * 1000.0)[:, None]
        out, ready, interpolated = align(frames_t, quaternions_of(euler, "euler"), age_ms, latency_ms=latency_ms)
        got = euler_deg_from_matrix(matrix_from_quaternion(out))[:, 0, 2]
        # the last row's next sample comes after the last row: none to interpolate to
        assert ready == len(frames_t) and interpolated[:-1].all() and not interpolated[-1]
        np.testing.assert_allclose(got[:-1], 90.0 * frames_t[:-1], atol=1e-9)
        assert np.abs(yaw - 90.0 * frames_t).max() > 0.5  # the latest samples were up to 0.9 deg behind


@pytest.mark.parametrize("chunk", [1, 7, 100, 5000])
def test_chunks_give_every_row_once_in_order_and_the_same_values(moving, chunk):
    robot, _, t_s, euler, age_ms = moving
    t_s, euler, age_ms = t_s[:1200], euler[:1200], age_ms[:1200]
    whole, _, _ = align(t_s, quaternions_of(euler, "euler"), age_ms, latency_ms=1.2)
    aligner = SampleAligner(robot.sensor_count, latency_ms=1.2)
    given = []
    for k in range(0, len(t_s), chunk):
        given += list(aligner.push(t_s[k:k + chunk], euler[k:k + chunk], "euler", age_ms[k:k + chunk]))
    given += list(aligner.flush())
    index = np.concatenate([g[2] for g in given])
    assert np.array_equal(index, np.arange(len(t_s)))
    assert np.array_equal(np.concatenate([g[0] for g in given]), t_s)
    np.testing.assert_array_equal(np.concatenate([g[1] for g in given]), whole)
    assert aligner.rows == len(t_s)


def test_a_gap_longer_than_max_gap_is_not_bridged(tmp_path):
    """A sensor silent for 0.5 s: the frames in the silence keep its last sample (no interpolation
    across the gap), the others are interpolated; rows in = rows out."""
    robot = robot_n4()
    (tmp_path / "p.toml").write_text("[[dropout]]\nsensors = [2]\nstart_s = 2.0\nduration_s = 0.5\n")
    sim = simulate(robot, motion="random", seconds=4.0, seed=2, profile=load_profile(tmp_path / "p.toml"))
    t_s, euler, age_ms = table(sim)
    q = quaternions_of(euler, "euler")
    out, ready, interpolated = align(t_s, q, age_ms)
    silent = age_ms[:, 2] > 50.0
    assert silent.sum() > 30
    assert not interpolated[silent, 2].any()
    np.testing.assert_array_equal(out[silent, 2], q[silent, 2])
    assert interpolated[~silent, 2].mean() > 0.95 and interpolated[:, [0, 1, 3, 4]].mean() > 0.99


def test_rows_wait_for_the_samples_after_them_and_the_end_keeps_the_latest():
    """A streamed row is given only when every sensor's next sample is in; at the end (flush) the rows
    with no sample after them keep the latest."""
    t = 0.01 * np.arange(1, 6)
    euler = np.zeros((5, 1, 3))
    euler[:, 0, 2] = [0.0, 1.0, 2.0, 3.0, 4.0]
    age = np.full((5, 1), 4.0)  # each sample arrived 4 ms before its frame
    aligner = SampleAligner(1)
    got = list(aligner.push(t, euler, "euler", age))
    assert len(got) == 1 and len(got[0][0]) == 4  # the last row waits for a sample after it
    rest = list(aligner.flush())
    assert len(rest) == 1 and list(rest[0][2]) == [4]
    yaw = euler_deg_from_matrix(matrix_from_quaternion(np.concatenate([got[0][1], rest[0][1]])))[:, 0, 2]
    np.testing.assert_allclose(yaw, [0.4, 1.4, 2.4, 3.4, 4.0], atol=1e-9)


def test_quaternion_rows_interpolate_the_same(moving):
    robot, _, t_s, euler, age_ms = moving
    q = quaternion_from_euler_deg(euler[:500])
    a, _, _ = align(t_s[:500], quaternions_of(euler[:500], "euler"), age_ms[:500])
    b, _, _ = align(t_s[:500], quaternions_of(-q, "quaternion"), age_ms[:500])
    assert rotation_angle_deg(matrix_from_quaternion(a), matrix_from_quaternion(b)).max() < 1e-9


def test_align_names_the_shapes_it_expects():
    with pytest.raises(ValueError, match=r"expected t_s \(T,\), wxyz \(T, b, 4\) and age_ms \(T, b\)"):
        align(np.zeros(3), np.zeros((3, 2, 4)), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="latency_ms must be a number >= 0"):
        SampleAligner(2, latency_ms=-1)


# ---- files and the command line ----

@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("timing")
    robot = d / "robot.toml"
    robot.write_text('name = "timing-n4"\nmodules = 4\nd1_mm = 30.0\nd2_mm = 30.0\n[tool]\nxyz_mm = [0, 0, 50]\n')
    subprocess.run(CLI + ["simulate", str(robot), "--motion", "random", "--seconds", "6", "--seed", "3", "-o",
                          str(d / "angles.csv"), "--truth", str(d / "truth.csv"), "--quiet"], check=True)
    return d, robot


def _g(path):
    a = np.genfromtxt(path, delimiter=",", names=True)
    return a["t_s"], np.stack([a["g_x_mm"], a["g_y_mm"], a["g_z_mm"]], axis=1)


def test_simulate_writes_the_age_columns_and_shape_interpolate_uses_them(files):
    d, robot = files
    header = (d / "angles.csv").read_text().splitlines()[0].split(",")
    r = Robot.from_toml(robot)
    assert header == angles_header(r, ages=True) and header[-r.sensor_count:] == age_columns(r)
    for extra in ([], ["--interpolate", "--latency-ms", "1.2"]):
        out = d / f"shape{len(extra)}.csv"
        subprocess.run(CLI + ["shape", str(robot), str(d / "angles.csv"), "-o", str(out), "--estimator", "chain",
                              "--quiet"] + extra, check=True)
    t0, g0 = _g(d / "shape0.csv")
    t1, g1 = _g(d / "shape3.csv")
    tt, gt = _g(d / "truth.csv")
    assert np.array_equal(t0, t1) and np.array_equal(t0, tt)
    assert np.abs(g1 - gt).mean() < 0.6 * np.abs(g0 - gt).mean()


def test_run_shape_in_small_chunks_equals_one_chunk(files, tmp_path):
    d, robot = files
    r = Robot.from_toml(robot)
    outs = []
    for rows in (13, 100000):
        out = tmp_path / f"s{rows}.csv"
        run_shape(r, d / "angles.csv", out, chunk_rows=rows, interpolate=True, latency_ms=1.2)
        outs.append(out.read_bytes())
    assert outs[0] == outs[1]


def test_a_file_without_ages_cannot_be_interpolated(files, tmp_path):
    d, robot = files
    lines = (d / "angles.csv").read_text().splitlines()
    keep = len(lines[0].split(",")) - Robot.from_toml(robot).sensor_count
    plain = tmp_path / "plain.csv"
    plain.write_text("\n".join(",".join(line.split(",")[:keep]) for line in lines[:50]) + "\n")
    p = subprocess.run(CLI + ["shape", str(robot), str(plain), "-o", str(tmp_path / "s.csv"), "--interpolate"],
                       capture_output=True, text=True)
    assert p.returncode == 2 and "needs the sample ages, the columns s0_age_ms .. s4_age_ms" in p.stderr
    assert str(plain) in p.stderr and not (tmp_path / "s.csv").exists()
    p = subprocess.run(CLI + ["calibrate", str(robot), "--input", str(plain), "--interpolate", "-o",
                              str(tmp_path / "c.toml")], capture_output=True, text=True)
    assert p.returncode == 2 and "needs the sample ages" in p.stderr and not (tmp_path / "c.toml").exists()
    for command in (["shape", str(robot), str(plain), "-o", str(tmp_path / "s.csv")],
                    ["calibrate", str(robot), "--input", str(plain), "-o", str(tmp_path / "c.toml")]):
        p = subprocess.run(CLI + command + ["--latency-ms", "1.2"], capture_output=True, text=True)
        assert p.returncode == 2 and "--latency-ms goes with --interpolate" in p.stderr


def test_some_age_columns_missing_is_an_error_naming_one(files, tmp_path):
    d, robot = files
    lines = (d / "angles.csv").read_text().splitlines()
    partial = tmp_path / "partial.csv"
    partial.write_text("\n".join(",".join(line.split(",")[:-1]) for line in lines[:20]) + "\n")
    with pytest.raises(CsvError, match=r"partial.csv:1: missing column 's4_age_ms' \(the age columns"):
        read_angles(partial, Robot.from_toml(robot))


def test_rows_out_of_time_order_are_refused_with_their_line(files, tmp_path):
    d, robot = files
    lines = (d / "angles.csv").read_text().splitlines()[:40]
    lines[30], lines[31] = lines[31], lines[30]
    swapped = tmp_path / "swapped.csv"
    swapped.write_text("\n".join(lines) + "\n")
    r = Robot.from_toml(robot)
    with read_angles(swapped, r, ages=True) as reader, pytest.raises(CsvError, match=r"swapped.csv:32: t_s .* does not come "
                                                                           r"after the row before"):
        list(aligned_chunks(reader, r))


def test_calibrate_and_read_recording_interpolate_csv_and_can_logs_alike(files, tmp_path):
    """read_recording(interpolate=True): an ANGLES.csv by its age columns, a CAN log of the same run by
    its arrival times; the two agree (the same samples), and differ from the latest samples."""
    d, robot = files
    r = Robot.from_toml(robot)
    log = tmp_path / "capture.log"
    subprocess.run(CLI + ["simulate", str(robot), "--motion", "random", "--seconds", "6", "--seed", "3", "-o",
                          str(log), "--quiet"], check=True)
    csv = read_recording(d / "angles.csv", r, interpolate=True)
    can = read_recording(log, r, interpolate=True)
    plain = read_recording(d / "angles.csv", r)
    n = min(len(csv), len(can))
    common_t = np.intersect1d(np.round(csv.t_s, 6), np.round(can.t_s, 6))
    assert len(common_t) > 0.95 * n
    a = csv.world_from_sensor[np.isin(np.round(csv.t_s, 6), common_t)]
    b = can.world_from_sensor[np.isin(np.round(can.t_s, 6), common_t)]
    assert np.median(rotation_angle_deg(a, b)) < 0.01
    assert np.median(rotation_angle_deg(csv.world_from_sensor, plain.world_from_sensor)) > 0.1
    p = subprocess.run(CLI + ["calibrate", str(robot), "--input", str(d / "angles.csv"), "--window", "0:1",
                              "--interpolate", "--latency-ms", "1.2", "-o", str(tmp_path / "c.toml"), "--quiet"],
                       capture_output=True, text=True)
    # the robot moves from the start: the still check refuses it, naming a sensor (interpolation changes nothing there)
    assert p.returncode == 2 and "P" in p.stderr and not (tmp_path / "c.toml").exists()


def test_quaternions_round_trip_every_rotation_and_slerp_follows_the_shorter_arc():
    from snakesense.model.rotations import matrix_from_euler_deg, quaternion_from_matrix, slerp

    rng = np.random.default_rng(5)
    e = np.column_stack([rng.uniform(-180, 180, 2000), rng.uniform(-90, 90, 2000), rng.uniform(-180, 180, 2000)])
    e[:6] = [[180, 0, 0], [0, 0, 180], [0, 90, 0], [180, 0, 180], [90, 0, 180], [0, 0, 0]]  # 180 deg turns, lock
    m = matrix_from_euler_deg(e)
    q = quaternion_from_matrix(m)
    assert np.all(q[:, 0] >= 0) and np.abs(matrix_from_quaternion(q) - m).max() < 1e-12
    assert np.abs(matrix_from_quaternion(quaternion_from_euler_deg(e)) - m).max() < 1e-12
    # from yaw 170 to yaw -170 is 20 deg through 180, not 340 deg back through 0, whatever the signs
    a, b = quaternion_from_euler_deg(np.array([0, 0, 170.0])), -quaternion_from_euler_deg(np.array([0, 0, -170.0]))
    mid = euler_deg_from_matrix(matrix_from_quaternion(slerp(a, b, np.array(0.25))))
    np.testing.assert_allclose(np.abs(mid), [0, 0, 175.0], atol=1e-9)


def test_parquet_rows_carry_the_ages_and_interpolate_like_the_csv(files, tmp_path):
    d, robot = files
    pq_path = tmp_path / "angles.parquet"
    subprocess.run(CLI + ["simulate", str(robot), "--motion", "random", "--seconds", "6", "--seed", "3", "-o",
                          str(pq_path), "--quiet"], check=True)
    r = Robot.from_toml(robot)
    out = []
    for src in (d / "angles.csv", pq_path):
        run_shape(r, src, tmp_path / f"{src.suffix[1:]}.csv", interpolate=True, latency_ms=1.2)
        out.append(np.loadtxt(tmp_path / f"{src.suffix[1:]}.csv", delimiter=",", skiprows=1))
    np.testing.assert_allclose(out[0], out[1], atol=2e-5, rtol=0)  # the CSV's angles have 6 decimals


def test_validate_hil_interpolates_both_sides_when_asked(files, tmp_path):
    """validate hil --interpolate: the report says so, and the estimate is nearer the truth (chain);
    with --shape (computed elsewhere) it is refused."""
    import json

    d, robot = files
    mae = {}
    for name, extra in (("latest", []), ("interpolated", ["--interpolate", "--latency-ms", "1.2"])):
        subprocess.run(CLI + ["validate", "hil", str(robot), "--input", str(d / "angles.csv"), "--truth",
                              str(d / "truth.csv"), "--estimator", "chain", "--report", str(tmp_path / name),
                              "--quiet"] + extra, check=True)
        report = json.loads((tmp_path / name / "report.json").read_text())
        g = next(b for b in report["accuracy"]["bodies"] if b["body"] == "g")
        mae[name] = sum(g[f"{a}_mm"]["mae"] for a in "xyz")
        assert report["inputs"]["interpolated"] == ({"latency_ms": 1.2} if extra else None)
        assert ("--interpolate" in report["command"]) == bool(extra)
    assert mae["interpolated"] < 0.6 * mae["latest"], mae
    p = subprocess.run(CLI + ["validate", "hil", str(robot), "--input", str(d / "angles.csv"), "--shape",
                              str(d / "truth.csv"), "--interpolate", "--report", str(tmp_path / "x")],
                       capture_output=True, text=True)
    assert p.returncode == 2 and "--interpolate changes the input of the shape computed here" in p.stderr


def test_the_tracker_validations_g_comes_from_interpolated_orientations_when_asked(files):
    from snakesense.validate.tracker import robot_g

    d, robot = files
    r = Robot.from_toml(robot)
    truth = np.loadtxt(d / "truth.csv", delimiter=",", skiprows=1)
    g_true = truth[:, [shape_col(d, name) for name in ("g_x_mm", "g_y_mm", "g_z_mm")]]
    errors = {}
    for interpolate in (False, True):
        g, about = robot_g(r, input_path=str(d / "angles.csv"), estimator="chain", interpolate=interpolate,
                           latency_ms=1.2)
        assert (about["interpolated"] is not None) == interpolate
        errors[interpolate] = np.abs(g.xyz_mm - g_true).mean()
    assert errors[True] < 0.6 * errors[False], errors


def shape_col(d, name):
    return (d / "truth.csv").read_text().splitlines()[0].split(",").index(name)


def test_the_ages_are_read_only_when_asked(files):
    d, robot = files
    r = Robot.from_toml(robot)
    with read_angles(d / "angles.csv", r) as plain, read_angles(d / "angles.csv", r, ages=True) as timed:
        a, b = next(iter(plain)), next(iter(timed))
        assert plain.has_ages and timed.has_ages and a.age_ms is None and b.age_ms.shape == (len(b), r.sensor_count)
        assert np.array_equal(a.angles, b.angles) and plain.columns == timed.columns[:-r.sensor_count]
