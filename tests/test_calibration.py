"""Calibration (snakesense.calibration: reference, motion, recording; snakesense.model.calibration: the
file): the reference-pose and free-motion methods on simulated robots with planted mounting errors
(fixed seeds), the stillness check, excitation, the calibration file and its use (shape, the API)."""

import dataclasses
import subprocess
import sys

import numpy as np
import pytest

from snakesense import Robot, Tool
from snakesense.calibration import (ExcitationError, StillnessError, free_motion, read_recording, reference_pose,
                                    write_calibration)
from snakesense.calibration import so3
from snakesense.calibration.recording import Recording, parse_span
from snakesense.model.calibration import Calibration, CalibrationError, SensorCalibration, read_calibration
from snakesense.model.rotations import euler_deg_from_matrix, matrix_from_euler_deg
from snakesense.sim.sensors import load_profile
from snakesense.sim.simulate import simulate, write_angles

ROBOT_TOML = """\
name = "cal-n4"
modules = 4
d1_mm = 30.0
d2_mm = 30.0
[tool]
xyz_mm = [0, 0, 50]
"""


def acceptance_robot(limit_deg=90.0, **kw):
    return Robot(modules=4, d1_mm=30.0, d2_mm=30.0, tool=Tool((0, 0, 50), (0, 0, 0)), name="cal-n4",
                 joint_limit_deg=limit_deg, **kw)


def run(robot, *, seconds, still_s, seed, motion="random", **profile):
    """A simulated run: (Recording of the angles table, truth Shape, true platform_from_sensor (n+1, 3, 3));
    seconds=0: only the still pose, for still_s."""
    if seconds == 0:
        motion, seconds, still_s = "still", still_s, 0.0
    sim = simulate(robot, motion=motion, seconds=seconds, seed=seed, still_s=still_s,
                   profile=dataclasses.replace(load_profile(None), **profile))
    t_s, euler = sim.angles_table(100.0)
    rec = Recording(t_s, matrix_from_euler_deg(euler), euler, np.zeros(euler.shape[:2], dtype=bool), "sim")
    return rec, sim.truth(t_s), sim.network.platform_from_sensor


def aligned(robot, mountings):
    """The robot with these platform_from_sensor mountings (the truth, for an aligned robot)."""
    rpy = euler_deg_from_matrix(mountings)
    return dataclasses.replace(robot, sensors=tuple(dataclasses.replace(s, rpy_deg=tuple(rpy[s.platform]))
                                                    for s in robot.sensors))


def mounting_errors_deg(cal, truth):
    """(n+1,) rotation angle between each estimated and true mounting."""
    est = matrix_from_euler_deg(np.array([s.rpy_deg for s in cal.sensors]))
    return so3.angle_deg(np.swapaxes(est, -1, -2) @ truth)


def g_mae(robot, rec, truth, frames=slice(None)):
    g = robot.shape_from_matrix(np.ascontiguousarray(rec.world_from_sensor @ np.swapaxes(
        matrix_from_euler_deg(np.array([s.rpy_deg for s in robot.sensors])), -1, -2)[None])).g_xyz_mm
    return np.abs(g - truth.g_xyz_mm)[frames].mean(axis=0)


# ---- SO(3) ----

def test_chordal_mean_log_and_exp():
    rng = np.random.default_rng(3)
    v = rng.normal(size=(50, 3))
    v *= (rng.uniform(0, np.pi, 50) / np.linalg.norm(v, axis=1))[:, None]
    assert np.allclose(so3.log3(so3.exp3(v)), v, atol=1e-9)
    half_turns = so3.exp3(np.array([[np.pi, 0, 0], [0, 0, -np.pi]]))
    assert np.allclose(so3.exp3(so3.log3(half_turns)), half_turns, atol=1e-9)
    center = so3.exp3(np.array([0.3, -1.0, 2.0]))
    spread = so3.exp3(rng.normal(scale=0.02, size=(2000, 3))) @ center
    assert so3.angle_deg(so3.chordal_mean(spread).T @ center) < 0.1  # 0.02 rad / sqrt(2000) ~ 0.03 deg
    # a mean of Euler angles across the +-180 deg yaw wrap is nonsense; the chordal mean is not
    eul = np.array([[0.0, 0.0, 179.0], [0.0, 0.0, -179.0]])
    mean = euler_deg_from_matrix(so3.chordal_mean(matrix_from_euler_deg(eul)))
    assert abs(abs(mean[2]) - 180.0) < 1e-9 and abs(eul[:, 2].mean()) == 0.0


# ---- reference pose ----

@pytest.mark.parametrize("error_deg, seed", [(2.0, 11), (5.0, 12)])
def test_reference_pose_recovers_the_mountings_within_the_noise(error_deg, seed):
    robot = acceptance_robot()
    rec, truth, true_mounting = run(robot, seconds=0.0, still_s=3.0, seed=seed, mounting_misalignment_max_deg=error_deg)
    cal = reference_pose(robot, rec.window(0.0, 3.0))
    # the base sensor defines P0: the truth seen from the base sensor's frame
    relative = true_mounting[0].T[None] @ true_mounting
    est = matrix_from_euler_deg(np.array([s.rpy_deg for s in cal.sensors]))
    err = so3.log3(est @ np.swapaxes(relative, -1, -2))  # in P0's axes, rad
    err_deg = np.degrees(err)
    sigma = np.array([s.uncertainty_deg for s in cal.sensors])
    assert np.abs(err_deg[0]).max() < 1e-9
    # tilt directions are held to the WT901's 0.05 deg / sqrt(300): far inside 0.1 deg
    assert np.abs(err_deg[1:, :2]).max() < 0.03
    # the heading direction carries the 1 deg heading noise: 1.4 deg / sqrt(300) = 0.08 deg per sensor;
    # the predicted 1-sigma says so, and the errors are within 4 of it
    assert 0.05 < sigma[1:, 2].min() and sigma[1:, 2].max() < 0.1
    assert np.all(np.abs(err_deg[1:, 2]) < 4 * sigma[1:, 2])
    assert cal.method == "reference" and cal.base == "sensor" and cal.frames == len(rec.window(0.0, 3.0))


def test_reference_pose_brings_g_to_the_level_of_an_aligned_robot():
    robot = acceptance_robot()
    # the base sensor square (the reference pose cannot see its own mounting: docs/calibration.md)
    mounting = np.random.default_rng(5).uniform(-2, 2, size=(5, 3))
    mounting[0] = 0.0
    rec, truth, true_mounting = run(robot, seconds=20.0, still_s=3.0, seed=5, mounting_rpy_deg=tuple(map(tuple, mounting)))
    cal = reference_pose(robot, rec.window(0.5, 3.0))
    motion = rec.t_s >= rec.t_s[0] + 3.0
    uncalibrated = g_mae(robot, rec, truth, motion)
    calibrated = g_mae(robot.with_calibration(cal), rec, truth, motion)
    ideal = g_mae(aligned(robot, true_mounting), rec, truth, motion)
    assert uncalibrated.max() > 2.0
    assert np.all(calibrated <= ideal * 1.1 + 0.05), (uncalibrated, calibrated, ideal)


def test_a_moving_robot_is_refused_with_the_sensor_named():
    robot = acceptance_robot()
    rec, _, _ = run(robot, seconds=10.0, still_s=3.0, seed=6)
    with pytest.raises(StillnessError, match=r"not still in the still window 2\.00:6\.00 s: P4 tilt spread [0-9.]+ deg"):
        reference_pose(robot, rec.window(2.0, 6.0))
    # the still part passes, a tighter limit than the WT901's own noise does not
    reference_pose(robot, rec.window(0.0, 2.9))
    with pytest.raises(StillnessError, match=r"heading spread"):
        reference_pose(robot, rec.window(0.0, 2.9), max_heading_spread_deg=0.5)


def test_level_base_takes_the_base_tilt_into_its_sensor_mounting():
    robot = acceptance_robot()
    rec, _, true_mounting = run(robot, seconds=0.0, still_s=3.0, seed=7, base_rpy_deg=(0.0, 0.0, 20.0),
                                mounting_misalignment_max_deg=2.0)
    cal = reference_pose(robot, rec, level_base=True)
    est = matrix_from_euler_deg(np.array([s.rpy_deg for s in cal.sensors]))
    err = np.degrees(so3.log3(est @ np.swapaxes(true_mounting, -1, -2)))
    # with the base level, every sensor's tilt is its own; the heading stays that of the base sensor
    assert np.abs(err[:, :2]).max() < 0.03
    assert np.abs(err[:, 2] - err[0, 2]).max() < 0.4 and cal.base == "level"


def test_a_stale_sensor_is_refused():
    robot = acceptance_robot()
    rec, _, _ = run(robot, seconds=0.0, still_s=2.0, seed=8)
    stale = rec.stale.copy()
    stale[:, 3] = True
    with pytest.raises(ValueError, match="sensor P3 was stale"):
        reference_pose(robot, dataclasses.replace(rec, stale=stale))


# ---- free motion ----

def gauge_free_errors(cal, true_mounting, joint_order="yx"):
    """Per sensor errors (deg, platform axes) after taking out what motion alone cannot see."""
    est = matrix_from_euler_deg(np.array([s.rpy_deg for s in cal.sensors]))
    return np.degrees(so3.log3(est @ np.swapaxes(true_mounting, -1, -2)))


def test_free_motion_recovers_every_observable_direction():
    robot = acceptance_robot()
    # mounting errors in every direction motion sees; the base square about y and z and the last
    # sensor square about x (what free motion takes from the robot file without a reference)
    rng = np.random.default_rng(21)
    mounting = rng.uniform(-3, 3, size=(5, 3))
    mounting[0, 1:] = 0.0
    mounting[4, 0] = 0.0
    rec, truth, true_mounting = run(robot, seconds=30.0, still_s=0.0, seed=21, mounting_rpy_deg=tuple(map(tuple, mounting)))
    cal, report = free_motion(robot, rec)
    err = gauge_free_errors(cal, true_mounting)
    assert np.abs(err).max() <= 0.3, err
    assert np.all(report.uncertainty_deg <= 0.3)
    # the twist residual drops to that of the true mountings (the noise)
    noise = so3.rms(so3.joints(rec.world_from_sensor, true_mounting, "yx")[1])
    assert so3.rms(report.twist_rms_before_deg) > 1.3 * so3.rms(noise)
    assert np.allclose(report.twist_rms_after_deg, noise, rtol=0.03)
    assert [k for _, _, k in report.fixed] == ["joint1", "jointn"]  # big bends: the heading is measured
    assert len(cal.assumptions) == 2 and "mm" in cal.assumptions[0]
    # 1 deg about joint 1's axis moves G by at most its distance from the joint (straight: 260 mm) * 1 deg
    assert 0.9 < report.cost_mm_per_deg["joint1"] / (np.radians(1) * (30 + 3 * 60 + 50)) <= 1.0


def test_free_motion_with_a_reference_stretch_measures_the_rest():
    robot = acceptance_robot()
    rec, truth, true_mounting = run(robot, seconds=30.0, still_s=3.0, seed=22, mounting_misalignment_max_deg=2.0)
    cal, report = free_motion(robot, rec.window(3.0, None), rec.window(1.0, 2.0))
    err = gauge_free_errors(cal, true_mounting)
    assert np.abs(err).max() <= 0.3, err
    assert report.fixed == [] and cal.assumptions == () and cal.reference_s == pytest.approx((1.0, 2.0), abs=0.011)
    # it also uses the motion: G is closer to the aligned robot's than with the reference pose alone
    motion = rec.t_s >= rec.t_s[0] + 3.0
    ideal = aligned(robot, true_mounting)
    g_ideal = ideal.shape(rec.euler_deg).g_xyz_mm
    moving = np.abs(robot.with_calibration(cal).shape(rec.euler_deg).g_xyz_mm - g_ideal)[motion].mean(axis=0)
    still = np.abs(robot.with_calibration(reference_pose(robot, rec.window(0.5, 3.0))).shape(rec.euler_deg).g_xyz_mm
                   - g_ideal)[motion].mean(axis=0)
    assert moving.max() < still.max()


def test_too_little_motion_is_an_excitation_error_naming_the_direction():
    robot = acceptance_robot(limit_deg=10.0)
    rec, _, _ = run(robot, seconds=10.0, still_s=0.0, seed=23)
    with pytest.raises(ExcitationError, match=r"did not excite enough axes.*P\d about its [xyz] axis to \+-[0-9.]+ deg"
                                              r".*barely moved: joint \d theta_[xy]"):
        free_motion(robot, rec)


def test_a_reference_stretch_that_moves_is_refused():
    robot = acceptance_robot()
    rec, _, _ = run(robot, seconds=10.0, still_s=1.0, seed=24)
    with pytest.raises(StillnessError, match="reference stretch"):
        free_motion(robot, rec.window(1.0, None), rec.window(0.5, 4.0))


def test_free_motion_with_xy_joints():
    robot = acceptance_robot(joint_order="xy")
    rng = np.random.default_rng(25)
    mounting = rng.uniform(-3, 3, size=(5, 3))
    mounting[0, [0, 2]] = 0.0  # "xy": joint 1's lower axis is x, joint n's upper axis is y
    mounting[4, 1] = 0.0
    rec, _, true_mounting = run(robot, seconds=30.0, still_s=0.0, seed=25, mounting_rpy_deg=tuple(map(tuple, mounting)))
    cal, report = free_motion(robot, rec)
    assert np.abs(gauge_free_errors(cal, true_mounting)).max() <= 0.3
    assert [(p, a) for p, a, _ in report.fixed] == [(0, 0), (4, 1)]


# ---- the file ----

def test_calibration_file_round_trip_and_robot_check(tmp_path):
    robot = acceptance_robot()
    rec, _, _ = run(robot, seconds=0.0, still_s=2.0, seed=31, mounting_misalignment_max_deg=2.0)
    cal = reference_pose(robot, rec, input_name="still.csv")
    path = tmp_path / "cal.toml"
    write_calibration(cal, path)
    back = read_calibration(path)
    assert dataclasses.replace(back, source=cal.source) == cal
    assert back.to_toml() == path.read_text()
    calibrated = robot.with_calibration(path)
    assert [s.rpy_deg for s in calibrated.sensors] == [s.rpy_deg for s in cal.sensors]
    assert calibrated.with_calibration(path) == calibrated
    for other in (dataclasses.replace(robot, name="other"), acceptance_robot(joint_order="xy"),
                  Robot(modules=3, name="cal-n4")):
        with pytest.raises(CalibrationError, match=r"cal\.toml: made for robot 'cal-n4' \(4 modules, joint_order "
                                                   r"\"yx\"\), not for robot"):
            other.with_calibration(path)


@pytest.mark.parametrize("edit, message", [
    (lambda t: t.replace('format = "snakesense-calibration"', 'format = "x"'), "not a calibration file"),
    (lambda t: t.replace("version = 1", "version = 2"), "version 2 is not supported"),
    (lambda t: t.replace('method = "reference"', 'method = "rods"'), "key 'method' must be"),
    (lambda t: t.replace("rpy_deg = [0.0, 0.0, 0.0]", "rpy_deg = [0.0, 0.0]", 1), r"\[\[sensor\]\] 1: key 'rpy_deg'"),
    (lambda t: t.replace("platform = 1\n", "platform = 0\n", 1), r"\[\[sensor\]\] 2: platform 0 is already given"),
    (lambda t: t.replace("platform = 1\n", "platform = 7\n", 1), r"key 'platform' must be an integer 0..4"),
    (lambda t: t + "colour = 1\n", "unknown key 'colour'"),
    (lambda t: t.replace("modules = 4", "modules = true"), "key 'modules' must be an integer"),
    (lambda t: t + "\n[[[", "TOML syntax error"),
])
def test_a_bad_calibration_file_is_named(tmp_path, edit, message):
    robot = acceptance_robot()
    rec, _, _ = run(robot, seconds=0.0, still_s=1.0, seed=32)
    path = tmp_path / "c.toml"
    path.write_text(edit(reference_pose(robot, rec).to_toml()))
    with pytest.raises(CalibrationError, match=message):
        read_calibration(path)


def test_a_calibration_may_cover_some_sensors():
    robot = acceptance_robot()
    cal = Calibration(robot="cal-n4", modules=4, joint_order="yx", method="reference",
                      sensors=(SensorCalibration(2, (0.0, 0.0, 90.0)),))
    calibrated = robot.with_calibration(cal)
    assert [s.rpy_deg for s in calibrated.sensors] == [(0.0, 0.0, 0.0)] * 2 + [(0.0, 0.0, 90.0)] + [(0.0, 0.0, 0.0)] * 2


# ---- inputs and the command line ----

def test_parse_span():
    assert parse_span("0.5:3") == (0.5, 3.0) and parse_span(":3") == (None, 3.0) and parse_span("2:") == (2.0, None)
    for bad in ("3", "3:1", "a:b", "-1:2", "nan:1"):
        with pytest.raises(ValueError, match="START:END"):
            parse_span(bad)


def cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "snakesense", *map(str, args)], cwd=cwd, capture_output=True,
                          text=True, timeout=300)


def test_cli_calibrate_shape_and_validate(tmp_path, robot_file):
    robot = Robot.from_toml(robot_file)
    sim = simulate(robot, motion="random", seconds=20.0, seed=41, still_s=3.0,
                   profile=dataclasses.replace(load_profile(None), mounting_misalignment_max_deg=2.0))
    t_s, euler = sim.angles_table(100.0)
    angles = tmp_path / "angles.csv"
    write_angles(angles, robot, t_s, euler)
    r = cli("calibrate", robot_file, "--input", angles, "--window", "0.5:3", "-o", "ref.toml", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "wrote ref.toml" in r.stderr and "joint 4: read in the window before" in r.stderr
    r = cli("calibrate", robot_file, "--input", angles, "--method", "motion", "--window", "3:", "--reference", "1:2",
            "-o", "motion.toml", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert read_calibration(tmp_path / "motion.toml").reference_s == pytest.approx((1.0, 2.0), abs=0.011)
    r = cli("calibrate", robot_file, "--input", angles, "--method", "motion", "--window", "3:", "-o", "m.toml",
            cwd=tmp_path)
    assert r.returncode == 0 and "assumption: sensor P0 is taken as square" in r.stderr
    # a moving "still" window: exit 2, the sensor named, no file
    r = cli("calibrate", robot_file, "--input", angles, "--window", "2:8", "-o", "bad.toml", cwd=tmp_path)
    assert r.returncode == 2 and "not still" in r.stderr and "P4 tilt spread" in r.stderr
    assert not (tmp_path / "bad.toml").exists()
    # applied by shape: the calibrated file differs from the plain one, and equals the API's
    assert cli("shape", robot_file, angles, "-o", "plain.csv", "--quiet", cwd=tmp_path).returncode == 0
    r = cli("shape", robot_file, angles, "--calibration", "ref.toml", "-o", "cal.csv", "--quiet", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    def g_columns(name):  # SHAPE.csv's columns by name (docs/formats.md)
        table = np.genfromtxt(tmp_path / name, delimiter=",", names=True)
        return np.stack([table["g_x_mm"], table["g_y_mm"], table["g_z_mm"]], axis=1)

    plain, calibrated = g_columns("plain.csv"), g_columns("cal.csv")
    expected = robot.with_calibration(tmp_path / "ref.toml").shape(euler).g_xyz_mm
    assert np.abs(calibrated - expected).max() < 1e-4 and np.abs(plain - expected).max() > 1.0
    # and by validate hil, on both sides
    r = cli("validate", "hil", robot_file, "--input", angles, "--calibration", "ref.toml", "--report", "rep",
            "--check", "--quiet", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    # a file for another robot: exit 2 naming both
    other = tmp_path / "other.toml"
    other.write_text(ROBOT_TOML.replace("cal-n4", "other"))
    r = cli("shape", other, angles, "--calibration", "ref.toml", "-o", "x.csv", cwd=tmp_path)
    assert r.returncode == 2 and "made for robot 'cal-n4'" in r.stderr and "not for robot 'other'" in r.stderr
    assert not (tmp_path / "x.csv").exists()


def test_a_can_log_calibrates_like_its_angles(tmp_path, robot_file):
    """FILE may be a capture: a candump log of the simulated network reads (assembled at 100 Hz)
    like the angles table the simulator builds, and calibrates the same."""
    import can

    from snakesense.sim.live import can_frame, can_routes

    robot = Robot.from_toml(robot_file)
    sim = simulate(robot, motion="still", seconds=3.0, seed=42,
                   profile=dataclasses.replace(load_profile(None), mounting_misalignment_max_deg=2.0))
    log = tmp_path / "capture.log"
    routes = can_routes(robot)
    writer = can.Logger(log)
    for sample in sim.samples():
        can_id, data = can_frame(sample, routes)
        writer.on_message_received(can.Message(timestamp=sample.t_s, arbitration_id=can_id, data=data,
                                               is_extended_id=False, channel="can0"))
    writer.stop()
    from_log = read_recording(log, robot)
    t_s, euler = sim.angles_table(100.0)
    assert len(from_log) == len(t_s) and np.abs(from_log.euler_deg - euler).max() <= 180 / 32768 + 1e-9
    r = cli("calibrate", robot_file, "--input", f"replay:{log}", "-o", "log.toml", "--quiet", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    expected = reference_pose(robot, Recording(t_s, matrix_from_euler_deg(euler), euler,
                                                np.zeros(euler.shape[:2], dtype=bool), "sim"))
    got = read_calibration(tmp_path / "log.toml")
    assert np.abs(np.array([s.rpy_deg for s in got.sensors]) - np.array([s.rpy_deg for s in expected.sensors])).max() < 0.01


def test_cli_input_errors(tmp_path, robot_file):
    for args, message in [
        ([], "give either --input FILE or --source SRC"),
        (["--input", "a.csv", "--source", "sim"], "give either"),
        (["--source", "sim"], "--source needs --seconds"),
        (["--input", "a.csv", "--seconds", "3"], "--seconds goes with --source"),
        (["--input", "a.csv", "--window", "3:1"], "--window must be START:END"),
        (["--input", "a.csv", "--method", "motion", "--level-base"], "--level-base is for the reference-pose"),
        (["--input", "a.csv", "--reference", "1:2"], "--reference is for --method motion"),
        (["--input", "missing.csv"], "missing.csv: angles file not found"),
    ]:
        r = cli("calibrate", robot_file, *args, "-o", "c.toml", cwd=tmp_path)
        assert r.returncode == 2 and message in r.stderr, (args, r.stderr)
        assert not (tmp_path / "c.toml").exists()


def test_cli_calibrate_live_from_a_source(tmp_path, robot_file):
    r = cli("calibrate", robot_file, "--source", "sim:still", "--seconds", "1", "-o", "live.toml", "--quiet",
            cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    cal = read_calibration(tmp_path / "live.toml")
    # one second of frames on the source's clock (a loaded machine may skip ticks: not counted here)
    assert cal.input == "sim:still" and cal.method == "reference" and cal.frames > 20
    assert 1.0 <= cal.window_t_s[1] - cal.window_t_s[0] < 1.1
