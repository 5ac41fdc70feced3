"""The chain estimator (snakesense.estimators.chain, the core's ss_chain through _core.ChainEstimator):
the acceptance scenarios of issue 11 on the simulated WT901 network, the live path (frames, missing
and stale sensors, health in /api/frame and recordings), SHAPE.csv's health columns through
``snakesense shape --estimator chain``, the binding's errors and the robot file's settings.

The scenarios are the issue's (snakesense.sim.scenarios): n = 10, d1 = d2 = 25 mm, tool 40 mm,
snakesense.sim's "random" motion with the joint limit at 48 deg (peak 34.7 deg with seed 11), 20 s
at 100 Hz, WT901 errors tilt 0.05 deg, heading 0.3 deg plus a per-sensor heading bias in +-1 deg,
int16 quantisation, the sensors sampling at the same instants (docs/estimators.md, "Measured").
The whole 20 s are used: simulating and estimating one scenario takes about 0.4 s.
"""

import json
import re
import tomllib

import numpy as np
import pytest

from snakesense import FrameAssembler, Robot, Sensor, Tool, _core
from snakesense.cli import main
from snakesense.estimators import ChainEstimator, ChainHealth, DirectEstimator, make_estimator
from snakesense.estimators.chain import profile_accuracies
from snakesense.estimators.files import run_shape
from snakesense.io.csv import angles_header, chain_columns, format_csv_rows, shape_columns
from snakesense.live.pipeline import Pipeline, Result
from snakesense.live.server import FrameEncoder, encode_frame, frame_message
from snakesense.model import EstimatorSettings, RobotFileError
from snakesense.sim.scenarios import (DISTURBANCES, SECONDS, UPRIGHT_BASE, WALL_BASE, simulate_study, study_profile,
                                      study_robot)
from snakesense.sim.sensors import Disturbance, DropoutEpisode, SensorProfile
from snakesense.sources import Sample, open_source
# docs/estimators.md: a sensor disturbed by twice the robust threshold (2 x 3 x 1 deg) or more is flagged
FLAG_DEG = 6.0
ROBOT_TOML = 'name = "chain-n4"\nmodules = 4\nd1_mm = 25.0\nd2_mm = 25.0\n[tool]\nxyz_mm = [0, 0, 40]\n'


def simulate(robot, profile, seconds=SECONDS):
    """The sensors' Euler angles (T, n+1, 3) at their sample instants, the true G there, the recording."""
    run = simulate_study(robot, profile, seconds)
    return run.euler_deg, robot.forward(run.truth_joint_deg).g_xyz_mm.copy(), run.recording


def mae(g, truth):
    return np.abs(g - truth).mean(axis=0)


@pytest.fixture(scope="module")
def robot10():
    return study_robot()


@pytest.fixture(scope="module")
def noise_only(robot10):
    return simulate(robot10, study_profile(UPRIGHT_BASE))


# ---- the acceptance scenarios of issue 11 ----

def test_a_noise_only_chain_g_error_is_at_most_0_35_of_direct_per_axis(robot10, noise_only):
    euler, truth, _ = noise_only
    direct, _ = DirectEstimator(robot10).estimate_batch(euler)
    chain, health = ChainEstimator(robot10).estimate_batch(euler)
    ratio = mae(chain.g_xyz_mm, truth) / mae(direct.g_xyz_mm, truth)
    assert (ratio <= 0.35).all(), ratio  # measured 0.314 / 0.219 / 0.220
    assert not health.distrusted.any()
    assert health.converged.mean() > 0.99


def test_b_disturbed_sensors_are_outvoted_and_exactly_they_are_flagged_while_disturbed(robot10):
    euler, truth, rec = simulate(robot10, study_profile(UPRIGHT_BASE, DISTURBANCES))
    direct, _ = DirectEstimator(robot10).estimate_batch(euler)
    chain, health = ChainEstimator(robot10).estimate_batch(euler)
    e_chain, e_direct = mae(chain.g_xyz_mm, truth), mae(direct.g_xyz_mm, truth)
    assert (e_chain <= 0.6).all(), e_chain  # measured 0.332 / 0.363 / 0.138 mm
    assert (e_chain <= 0.1 * e_direct).all(), e_chain / e_direct  # measured 0.068 / 0.041 / 0.058
    disturbance = np.abs(rec.disturbance_deg)
    flagged = health.distrusted
    assert sorted(np.flatnonzero(flagged.any(axis=0))) == [3, 6, 9]
    assert not (flagged & (disturbance == 0)).any()          # never an undisturbed sample
    strong = disturbance >= FLAG_DEG
    assert strong.sum() > 1000 and flagged[strong].all()     # every sample disturbed by 6 deg or more
    residual = health.heading_residual_deg[strong]
    assert np.abs(np.abs(residual) - disturbance[strong]).max() < 2.0  # the residual shows the disturbance


def test_c_base_pitched_70_deg_chain_beats_direct_on_every_axis(robot10):
    euler, truth, _ = simulate(robot10, study_profile(WALL_BASE))
    direct, _ = DirectEstimator(robot10).estimate_batch(euler)
    chain, health = ChainEstimator(robot10).estimate_batch(euler)
    e_chain, e_direct = mae(chain.g_xyz_mm, truth), mae(direct.g_xyz_mm, truth)
    assert (e_chain < e_direct).all(), e_chain / e_direct  # measured 0.568 / 0.231 / 0.338
    assert health.unobservable.any()  # a wall-mounted robot: joints with their cross-piece normal near horizontal


def test_d_noise_free_chain_equals_direct_to_1e_6_mm(robot10):
    euler, truth, _ = simulate(robot10, SensorProfile.ideal(base_rpy_deg=UPRIGHT_BASE))
    direct, _ = DirectEstimator(robot10).estimate_batch(euler)
    chain, health = ChainEstimator(robot10).estimate_batch(euler)
    assert np.abs(chain.xyz_mm - direct.xyz_mm).max() <= 1e-6  # measured 8e-13 mm
    assert np.abs(chain.g_xyz_mm - truth).max() <= 1e-6
    assert np.abs(chain.twist_deg).max() < 1e-6 and health.cost.max() < 1e-9


@pytest.mark.parametrize("heading", ["none", "base"])
def test_e_magnetometer_free_on_an_upright_base_meets_the_noise_only_target(robot10, noise_only, heading):
    euler, truth, _ = noise_only
    direct, _ = DirectEstimator(robot10).estimate_batch(euler)
    chain, health = ChainEstimator(robot10, heading=heading).estimate_batch(euler)
    ratio = mae(chain.g_xyz_mm, truth) / mae(direct.g_xyz_mm, truth)
    assert (ratio <= 0.35).all(), ratio  # measured 0.315 / 0.219 / 0.220
    assert not health.distrusted.any()  # no heading used to distrust (base: one, never outvoted)
    assert health.converged.all()


def test_a_magnetometer_free_fit_does_not_see_the_headings_at_all(robot10, noise_only):
    euler, _, _ = noise_only
    turned = euler.copy()
    turned[:, 1:, 2] += np.linspace(-30, 30, robot10.modules)  # every heading but the base's wrong by up to 30 deg
    none = ChainEstimator(robot10, heading="none").estimate_batch(euler)[0]
    none_turned = ChainEstimator(robot10, heading="none").estimate_batch(turned)[0]
    base_turned = ChainEstimator(robot10, heading="base").estimate_batch(turned)[0]
    assert np.abs(none_turned.xyz_mm - none.xyz_mm).max() < 1e-6
    assert np.abs(base_turned.xyz_mm - none.xyz_mm).max() < 1e-6  # base: the azimuth in the world, not the shape


# ---- the live path ----

def frames_of(robot, t_s, euler, states=None):
    """Frames as the assembler builds them: every sensor's sample at t_s (or none where ``states`` says
    "missing"; "stale": its last sample stays, older than max_age)."""
    assembler = FrameAssembler(robot, 100.0, 50.0)
    for k, t in enumerate(t_s):
        for i in range(robot.sensor_count):
            state = "ok" if states is None else states(k, i)
            if state == "ok":
                assembler.add(Sample(float(t), i, "euler", tuple(euler[k, i]), None, 0))
        yield assembler.frame(float(t))


def test_frame_by_frame_equals_the_batch_with_its_warm_start(robot10, noise_only):
    euler, _, _ = noise_only
    euler = euler[:300]
    batch, batch_health = ChainEstimator(robot10).estimate_batch(euler)
    chain = ChainEstimator(robot10)
    out = robot10.empty_shape()
    assert chain.health.frames is None
    for k, frame in enumerate(frames_of(robot10, np.arange(len(euler)) * 0.01, euler)):
        chain.estimate(frame, out)
        np.testing.assert_array_equal(out.xyz_mm, batch.xyz_mm[k])
        np.testing.assert_array_equal(out.twist_deg, batch.twist_deg[k])
        assert chain.health.iterations == batch_health.iterations[k]
        assert chain.health.cost == batch_health.cost[k]
    chain.reset()
    assert not chain.started


def test_a_stale_sensor_is_left_out_and_the_chain_spans_the_gap_where_direct_uses_old_angles(robot10):
    """A dropout of sensor 5 for 0.5 s: direct computes from its stale angles, the chain leaves them out."""
    euler, truth, _ = simulate(robot10, study_profile(UPRIGHT_BASE), seconds=4.0)
    t_s = np.arange(len(euler)) * 0.01
    gone = (t_s >= 2.0) & (t_s < 2.5)
    states = lambda k, i: "stale" if gone[k] and i == 5 else "ok"  # noqa: E731
    chain, direct = ChainEstimator(robot10), DirectEstimator(robot10)
    g_chain, g_direct, dropped, stale = [], [], [], []
    shape = robot10.empty_shape()
    for frame in frames_of(robot10, t_s, euler, states):
        g_chain.append(chain.estimate(frame, shape).g_xyz_mm.copy())
        dropped.append(chain.health.dropped.copy())
        stale.append(frame.state[5] == "stale")
        g_direct.append(direct.estimate(frame, shape).g_xyz_mm.copy())
    g_chain, g_direct, dropped, stale = np.array(g_chain), np.array(g_direct), np.array(dropped), np.array(stale)
    assert 40 <= stale.sum() <= 46  # 0.5 s less the 50 ms before a sensor is stale (max_age_ms)
    assert (dropped[:, 5] == stale).all() and not dropped[:, np.arange(11) != 5].any()
    e_chain = np.linalg.norm(g_chain[stale] - truth[stale], axis=1)
    e_direct = np.linalg.norm(g_direct[stale] - truth[stale], axis=1)
    assert np.isfinite(e_chain).all()
    assert e_chain.mean() < 0.4 * e_direct.mean(), (e_chain.mean(), e_direct.mean())  # measured 2.7 and 9.3 mm


def test_a_missing_sensor_masks_what_depends_on_it_as_direct_does_and_the_rest_is_fitted(robot10, noise_only):
    euler, truth, _ = noise_only
    euler = euler[:200]
    t_s = np.arange(len(euler)) * 0.01
    states = lambda k, i: "missing" if k < 100 and i == 7 else "ok"  # noqa: E731  sensor 7 heard from frame 100
    chain = ChainEstimator(robot10)
    out, direct_out = robot10.empty_shape(), robot10.empty_shape()
    direct = DirectEstimator(robot10)
    for k, frame in enumerate(frames_of(robot10, t_s, euler, states)):
        chain.estimate(frame, out)
        direct.estimate(frame, direct_out)
        np.testing.assert_array_equal(np.isnan(out.joint_deg), np.isnan(direct_out.joint_deg))
        np.testing.assert_array_equal(np.isnan(out.xyz_mm), np.isnan(direct_out.xyz_mm))
        if k < 100:
            assert chain.health.dropped[7] and np.isnan(out.joint_deg[6:8]).all() and np.isnan(out.g_xyz_mm).all()
            assert np.isfinite(out.xyz_mm[:6]).all()  # P1..P6 below the missing sensor
        else:
            assert not chain.health.dropped.any() and np.isfinite(out.buffer).all()
    assert np.abs(out.g_xyz_mm - truth[199]).max() < 2.0  # back on track once the sensor is heard
    nothing = next(frames_of(robot10, [0.0], euler, lambda k, i: "missing"))
    chain.estimate(nothing, out)
    assert np.isnan(out.buffer).all() and np.isnan(chain.health.cost) and chain.health.dropped.all()


def test_live_pipeline_at_100_hz_with_chain_serves_and_records_its_health(tmp_path):
    robot = Robot(modules=4, d1_mm=25.0, d2_mm=25.0, tool=Tool((0.0, 0.0, 40.0)), joint_limit_deg=60.0)
    profile = SensorProfile().with_changes(
        heading_noise_deg=0.3, disturbances=(Disturbance((2,), 0.8, 1.0, 25.0),),
        dropouts=(DropoutEpisode((3,), 1.2, 0.3),))
    results = []
    encoder = FrameEncoder(robot.modules)

    class Keep:
        def on_result(self, result):
            doc = json.loads(encoder.encode(result))
            assert doc == json.loads(encode_frame(frame_message(result)))
            results.append((result.frame.state, result.health.distrusted.copy(), result.health.dropped.copy(),
                            doc))

        def close(self):
            pass

    with open_source("sim", robot, profile=profile, seed=3, seconds=2.0) as source:
        pipeline = Pipeline(robot, source, rate_hz=100.0, estimator="chain", outputs=[Keep()])
        assert isinstance(pipeline.estimator, ChainEstimator)
        pipeline.start_recording(tmp_path / "rec")
        stats = pipeline.run(seconds=30.0)
        pipeline.close()
    assert stats.ended == "source ended" and stats.frames >= 120  # 2 s at 100 Hz on a loaded machine
    docs = [d for _, _, _, d in results]
    assert all("chain" in d and "heading_residual_deg" in d["sensors"][0] for d in docs)
    t = np.array([d["t_s"] for d in docs]) - docs[0]["t_s"]
    distrusted = np.array([r[1] for r in results])
    assert distrusted[(t > 1.0) & (t < 1.7), 2].mean() > 0.9 and not distrusted[:, [0, 1, 3, 4]].any()
    stale = np.array([s[3] == "stale" for s, _, _, _ in results])
    left_out = np.array([s[3] != "ok" for s, _, _, _ in results])  # stale, or missing (not heard yet: a loaded machine)
    dropped = np.array([r[2] for r in results])
    assert stale.sum() > 10 and (dropped[:, 3] == left_out).all()
    assert all(np.isfinite(d["g"]["xyz_mm"]).all() for d, s in zip(docs, stale) if s)
    header = (tmp_path / "rec" / "shape.csv").read_text().splitlines()[0].split(",")
    assert header == shape_columns(robot) + chain_columns(robot) + ["status"]
    rows = [line.split(",") for line in (tmp_path / "rec" / "shape.csv").read_text().splitlines()[1:]]
    k = header.index("chain_distrusted")
    assert {r[k] for r in rows} == {"", "P2"}
    stale_rows = [r for r in rows if r[-1] == "degraded:P3"]
    assert stale_rows and all(r[header.index("s3_heading_residual_deg")] == "" for r in stale_rows)


# ---- files: snakesense shape --estimator chain ----

def test_shape_command_with_chain_writes_its_health_columns(tmp_path, robot10):
    euler, _, rec = simulate(robot10, study_profile(UPRIGHT_BASE, DISTURBANCES[2:]), seconds=16.0)
    robot_file = tmp_path / "robot.toml"
    robot_file.write_text('modules = 10\nd1_mm = 25.0\nd2_mm = 25.0\njoint_limit_deg = 48.0\n'
                          '[tool]\nxyz_mm = [0, 0, 40]\n')
    t_s = np.arange(len(euler)) * 0.01
    angles = tmp_path / "angles.csv"
    angles.write_bytes((",".join(angles_header(robot10)) + "\n").encode()
                       + format_csv_rows(np.column_stack([t_s, euler.reshape(len(t_s), -1)]), trim_first_column=True))
    out = tmp_path / "shape.csv"
    assert main(["shape", str(robot_file), str(angles), "-o", str(out), "--estimator", "chain", "--quiet"]) == 0
    lines = out.read_text().splitlines()
    header = lines[0].split(",")
    assert header == shape_columns(robot10) + chain_columns(robot10)
    rows = [line.split(",") for line in lines[1:]]
    assert len(rows) == len(t_s)
    # in chunks of rows, warm-started across them: the same as one batch
    chunked = tmp_path / "chunked.csv"
    run_shape(Robot.from_toml(robot_file), angles, chunked, estimator="chain", chunk_rows=333)
    assert chunked.read_text() == out.read_text()
    table = np.array([[float(c) for c in r[:len(shape_columns(robot10))]] for r in rows])
    rounded = np.loadtxt(angles, delimiter=",", skiprows=1)[:, 1:].reshape(euler.shape)  # as the file has them
    reference, health = ChainEstimator(Robot.from_toml(robot_file)).estimate_batch(rounded)
    g = table[:, [header.index(f"g_{a}_mm") for a in "xyz"]]
    assert np.abs(g - reference.g_xyz_mm).max() < 1e-5  # 6 decimals
    k = header.index("chain_distrusted")
    flagged = np.array([r[k] == "P9" for r in rows])
    assert {r[k] for r in rows} == {"", "P9"}
    np.testing.assert_array_equal(flagged, health.distrusted[:, 9])
    assert flagged[np.abs(rec.disturbance_deg[:, 9]) >= FLAG_DEG].all()
    iterations = np.array([int(r[header.index("chain_iterations")]) for r in rows])
    np.testing.assert_array_equal(iterations, health.iterations)
    residual = np.array([float(r[header.index("s9_heading_residual_deg")]) for r in rows])
    np.testing.assert_allclose(residual, health.heading_residual_deg[:, 9], atol=1e-6)
    assert main(["shape", str(robot_file), str(angles), "-o", str(tmp_path / "x.csv"), "--heading", "none"]) == 2
    assert main(["shape", str(robot_file), str(angles), "-o", str(tmp_path / "x.csv"), "--estimator", "chian"]) == 2
    assert not (tmp_path / "x.csv").exists()


# ---- settings ----

def test_accuracies_come_from_the_sensor_profile_then_the_robot_file_then_the_arguments():
    assert profile_accuracies() == {"tilt_accuracy_deg": 0.05, "heading_accuracy_deg": 1.0}  # the WT901 datasheet
    text = ROBOT_TOML + ('[estimator]\nheading = "base"\nheading_accuracy_deg = 2.0\nloss = "huber"\n'
                         + "".join(f"[[sensors]]\nplatform = {i}\n" for i in range(4))
                         + '[[sensors]]\nplatform = 4\ntilt_accuracy_deg = 0.2\nheading_accuracy_deg = 8.0\n')
    robot = Robot.from_dict(tomllib.loads(text))
    assert robot.estimator == EstimatorSettings(heading="base", heading_accuracy_deg=2.0, loss="huber")
    chain = ChainEstimator(robot)
    assert chain.settings["heading"] == "base" and chain.settings["loss"] == "huber"
    assert chain.settings["tilt_accuracy_deg"] == 0.05 and chain.settings["joint_limit_deg"] == 90.0
    np.testing.assert_array_equal(chain.heading_accuracy_deg, [2, 2, 2, 2, 8])
    np.testing.assert_array_equal(chain.tilt_accuracy_deg, [0.05, 0.05, 0.05, 0.05, 0.2])
    chain = ChainEstimator(robot, heading="none", heading_accuracy_deg=0.5)
    assert chain.settings["heading"] == "none"
    np.testing.assert_array_equal(chain.heading_accuracy_deg, [0.5, 0.5, 0.5, 0.5, 8])  # the sensor's own wins


def test_a_sensor_given_a_worse_heading_is_trusted_within_its_own_accuracy(robot10):
    euler, _, _ = simulate(robot10, study_profile(UPRIGHT_BASE, DISTURBANCES[:1]), seconds=6.0)
    robot = Robot(modules=10, d1_mm=25.0, d2_mm=25.0, tool=Tool((0.0, 0.0, 40.0)), joint_limit_deg=48.0,
                  sensors=tuple(Sensor(i, node=i, heading_accuracy_deg=10.0 if i == 3 else None) for i in range(11)))
    _, default = ChainEstimator(robot10).estimate_batch(euler)
    _, own = ChainEstimator(robot).estimate_batch(euler)
    assert default.distrusted[:, 3].any() and not own.distrusted.any()  # 15 deg < 3 x 10 deg


@pytest.mark.parametrize("table, message", [
    ('[estimator]\nheading = "magnetic"\n', r"\[estimator\]: key 'heading' must be one of \"all\", \"base\", \"none\""),
    ("[estimator]\ntilt_accuracy_deg = 0\n", r"\[estimator\]: key 'tilt_accuracy_deg' must be a number > 0 degrees"),
    ('[estimator]\nheadng = "none"\n', r"\[estimator\]: unknown key 'headng' .*did you mean 'heading'"),
    ('[estimator]\nloss = "l2"\n', r"\[estimator\]: key 'loss' must be one of \"cauchy\", \"huber\""),
    ("[estimator]\nmax_iterations = 0\n", r"\[estimator\]: key 'max_iterations' must be an integer 1\.\.1000"),
    ("[estimator]\nunobservable_elevation_deg = 95\n", r"key 'unobservable_elevation_deg' must be a number in \[0, 90\]"),
    ("estimator = 3\n", "key 'estimator' must be a table"),
    ("".join(f"[[sensors]]\nplatform = {i}\n" for i in range(4)) + "[[sensors]]\nplatform = 4\nheading_accuracy_deg = -1\n",
     r"\[\[sensors\]\] 5: key 'heading_accuracy_deg' must be a number > 0 degrees"),
])
def test_bad_estimator_settings_in_a_robot_file_name_the_file_and_key(tmp_path, table, message):
    path = tmp_path / "bad.toml"
    path.write_text(table + ROBOT_TOML if table.startswith("estimator =") else ROBOT_TOML + table)
    with pytest.raises(RobotFileError) as e:
        Robot.from_toml(path)
    assert str(e.value).startswith(f"{path}: ") and re.search(message, str(e.value)), str(e.value)


def test_options_name_what_is_wrong():
    robot = Robot(modules=3)
    with pytest.raises(ValueError, match="heading must be one of 'all', 'base', 'none'"):
        ChainEstimator(robot, heading="compass")
    with pytest.raises(ValueError, match="the direct estimator has no options"):
        make_estimator("direct", robot, heading="none")
    assert isinstance(make_estimator("direct", robot, heading=None), DirectEstimator)
    with pytest.raises(ValueError, match="heading_accuracy_deg must be a finite number > 0"):
        ChainEstimator(robot, heading_accuracy_deg=0.0)


# ---- the binding ----

def test_the_binding_names_the_expected_shape_of_every_input():
    robot = Robot(modules=3)
    est = _core.ChainEstimator(robot._kin)
    one, batch = robot.empty_shape(), robot.empty_shape(5)
    good = np.zeros((4, 3))
    cases = [
        (lambda: est.estimate(np.zeros((3, 3)), one._storage), r"euler_deg must have shape \(4, 3\) or \(T, 4, 3\) "
                                                               r"for a robot with 3 modules; got \(3, 3\)"),
        (lambda: est.estimate_quaternion(np.zeros((4, 3)), one._storage), r"wxyz must have shape \(4, 4\) or \(T, 4, 4\)"),
        (lambda: est.estimate_matrix(np.zeros((4, 3)), one._storage), r"world_from_platform must have shape \(4, 3, 3\)"),
        (lambda: est.estimate(np.zeros((5, 4, 3)), one._storage), r"out must be robot.empty_shape\(5\)"),
        (lambda: est.estimate(good, batch._storage), r"out must be robot.empty_shape\(\)"),
        (lambda: est.estimate(good, Robot(modules=2).empty_shape()._storage), "out was made for a robot with 2 modules"),
        (lambda: est.estimate(good, one._storage, _core.ChainHealthBuffer(3, 5)), r"health must be ChainHealthBuffer\(3, -1\)"),
        (lambda: est.set_state(np.eye(2), np.zeros((3, 2))), r"world_from_p0 must have shape \(3, 3\)"),
        (lambda: est.set_state(np.eye(3), np.zeros(6)), r"joint_deg must have shape \(3, 2\) for a robot with 3 modules; got \(6,\)"),
        (lambda: est.residuals(np.zeros((3, 3, 3)), np.eye(3), np.zeros((3, 2))), r"world_from_platform must have shape \(4, 3, 3\)"),
        (lambda: est.set_sensors_used(np.ones(3, dtype=bool)), r"used must have shape \(4,\)"),
        (lambda: est.set_sensors_used(np.zeros(4, dtype=bool)), "at least one sensor must be used"),
        (lambda: est.set_sensor_accuracy(4, 0.05, 1.0), r"sensor must be 0..3, got 4"),
        (lambda: est.set_sensor_accuracy(1, 0.05, 0.0), "sensor 1: accuracies must be finite and > 0 deg"),
    ]
    for call, message in cases:
        with pytest.raises(ValueError, match=message):
            call()
    bad = np.zeros((5, 4, 3))
    bad[2, 1, 0] = np.nan
    with pytest.raises(ValueError, match=r"euler_deg\[2, 1\] \(sensor 1\) is not finite"):
        est.estimate(bad, batch._storage)
    with pytest.raises(ValueError, match="heading must be"):
        _core.ChainEstimator(robot._kin, heading="north")
    with pytest.raises(ValueError, match="chain estimator settings"):
        _core.ChainEstimator(robot._kin, max_iterations=0)


def test_health_buffer_views_and_a_dropped_sensors_nan_input():
    robot = Robot(modules=3)
    health = ChainHealth(3, 7)
    assert health.distrusted.shape == (7, 4) and health.distrusted.dtype == bool
    assert health.unobservable.shape == (7, 3) and health.world_from_p0.shape == (7, 3, 3)
    one = ChainHealth(3)
    assert one.iterations.shape == () and one.heading_residual_deg.shape == (4,)
    est = _core.ChainEstimator(robot._kin)
    angles = np.array([[1.0, 2.0, 30.0], [5.0, 3.0, 31.0], [np.nan] * 3, [9.0, 1.0, 29.0]])
    with pytest.raises(ValueError, match=r"euler_deg\[2\] \(sensor 2\) is not finite"):
        est.estimate(angles, robot.empty_shape()._storage)
    est.set_sensors_used(np.array([True, True, False, True]))
    out = robot.empty_shape()
    est.estimate(angles, out._storage, one._buffer)
    assert np.isfinite(out.buffer).all() and one.dropped.tolist() == [False, False, True, False]
