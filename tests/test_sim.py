"""The simulator: virtual robot (Pinocchio), motions, WT901 sensor model and the sim source.

The central check is the paper's HIL comparison: snakesense's core and the independent
virtual model, fed the same simulated sensor data, agree to 1e-9 mm and 1e-9 deg.
Statistical checks use tolerances derived from the sample size (5 standard errors).
"""

from __future__ import annotations

import math
import time
from dataclasses import fields

import numpy as np
import pinocchio as pin
import pytest

from snakesense import Robot, Sensor, Tool
from snakesense.io.csv import format_csv_rows, shape_columns, shape_table
from snakesense.sim.motion import MOTION_KINDS, MotionError, make_motion, motion_function, read_joint_csv
from snakesense.sim.sensors import (Disturbance, DropoutEpisode, ProfileError, SensorNetwork, SensorProfile,
                                    load_profile, quantise_angle_deg, quantise_quaternion)
from snakesense.sim.source import SimSource
from snakesense.sim.virtual import (VirtualRobot, axis_rotation, jlog3, log3, nearest_ujoint,
                                    quaternion_from_rotation, rotation_from_quaternion, rotation_from_rpy_deg,
                                    rpy_deg_from_rotation)
from snakesense.sources import (DEG_PER_LSB, QUATERNION_PER_LSB, FrameAssembler, Source, SourceError, frames,
                                open_source)

TOL_MM = 1e-9
TOL_DEG = 1e-9
Z = 5.0  # standard errors allowed in the statistical checks


def wrap_deg(a):
    return (np.asarray(a) + 180.0) % 360.0 - 180.0


def make_robot(n: int, order: str = "yx", mounted: bool = True) -> Robot:
    """A robot with per-module lengths, a rotated tool and (mounted) sensors mounted askew."""
    rng = np.random.default_rng(n * 10 + (order == "xy"))
    sensors = ()
    if mounted:
        sensors = tuple(Sensor(i, node=i, rpy_deg=tuple(rng.uniform(-20, 20, 3))) for i in range(n + 1))
    return Robot(n, d1_mm=list(rng.uniform(15, 40, n)), d2_mm=list(rng.uniform(15, 40, n)), joint_order=order,
                 tool=Tool((3.0, -2.0, 40.0), (5.0, -10.0, 30.0)), name=f"test-n{n}-{order}", sensors=sensors)


class ListSource(Source):
    """A fast replay of a list of samples (what frames() needs of a non-real-time source)."""

    realtime = False

    def __init__(self, samples):
        super().__init__("list")
        self._samples = list(samples)
        self._pos = 0
        self._last = math.nan

    def now_s(self):
        return self._last

    def read(self, timeout_s):
        out = self._samples[self._pos:self._pos + 1000]
        self._pos += len(out)
        if self._pos >= len(self._samples):
            self.ended = True
        if out:
            self._last = out[-1].t_s
        return out


# ---------------------------------------------------------------------------
# The HIL check: virtual model vs snakesense's core on the same sensor data
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("n", [4, 20])
@pytest.mark.parametrize("order", ["yx", "xy"])
@pytest.mark.parametrize("profile", ["ideal", "wt901"])
def test_virtual_robot_and_core_agree_on_simulated_sensors(n, order, profile):
    robot = make_robot(n, order)
    seconds = 10.0 if n == 4 else 4.0
    t_s, joint_deg = make_motion(robot, "arbitrary", seconds, 1000.0, seed=n)
    prof = SensorProfile.ideal() if profile == "ideal" else load_profile(None)
    rec = SensorNetwork(robot, prof, seed=3).simulate(t_s, joint_deg)
    t_frames, euler = rec.to_angles_table(100.0)
    assert len(t_frames) >= seconds * 100 - 2
    core = robot.shape(euler)
    virtual = VirtualRobot(robot).shape_from_euler(euler)
    assert np.abs(core.joint_deg - virtual["joint_deg"]).max() < TOL_DEG
    assert np.abs(core.twist_deg - virtual["twist_deg"]).max() < TOL_DEG
    assert np.abs(core.xyz_mm - virtual["xyz_mm"]).max() < TOL_MM
    assert np.abs(core.p0_from_body - virtual["p0_from_body"]).max() < 1e-12
    assert np.abs(wrap_deg(core.rpy_deg - virtual["rpy_deg"])).max() < TOL_DEG
    if profile == "wt901":  # real noise: the shapes differ from the truth, the two algorithms do not
        assert np.abs(core.twist_deg).max() > 0.1


@pytest.mark.parametrize("n", [4, 20])
@pytest.mark.parametrize("order", ["yx", "xy"])
def test_virtual_forward_kinematics_agrees_with_the_core(n, order):
    robot = make_robot(n, order)
    joint_deg = np.random.default_rng(n).uniform(-85, 85, (300, n, 2))
    core = robot.forward(joint_deg)
    virtual = VirtualRobot(robot)
    out = virtual.forward(joint_deg)
    assert np.abs(core.xyz_mm - out["xyz_mm"]).max() < TOL_MM
    assert np.abs(core.p0_from_body - out["p0_from_body"]).max() < 1e-12
    assert np.abs(wrap_deg(core.rpy_deg - out["rpy_deg"])).max() < TOL_DEG
    single = virtual.forward(joint_deg[7])
    assert single["xyz_mm"].shape == (n + 1, 3) and np.array_equal(single["xyz_mm"], out["xyz_mm"][7])


@pytest.mark.parametrize("order", ["yx", "xy"])
def test_ideal_sensors_give_back_the_true_joint_angles(order):
    """Noise-free sensors sampled on the motion's grid: both algorithms read the true joints."""
    robot = make_robot(4, order)
    t_s, joint_deg = make_motion(robot, "random", 5.0, 100.0, seed=8)
    rec = SensorNetwork(robot, SensorProfile.ideal(), seed=1).simulate(t_s, joint_deg)
    k = rec.k
    assert np.array_equal(rec.sample_t_s, np.broadcast_to(t_s[k][:, None], rec.sample_t_s.shape))
    truth = joint_deg[k]
    virtual = VirtualRobot(robot).joint_angles_from_sensors(rotation_from_rpy_deg(rec.euler_deg))
    assert np.abs(virtual - truth).max() < TOL_DEG
    assert np.abs(robot.shape(rec.euler_deg).joint_deg - truth).max() < TOL_DEG
    assert np.abs(VirtualRobot(robot).joint_angles_from_sensors(rec.true_world_from_sensor) - truth).max() < TOL_DEG


def test_platform_rotations_are_pinocchios():
    robot = make_robot(6, "xy")
    virtual = VirtualRobot(robot)
    joint_deg = np.random.default_rng(2).uniform(-90, 90, (50, 6, 2))
    rot = virtual.platform_rotations(joint_deg)
    model, data = virtual.model, virtual.model.createData()
    for t in range(len(joint_deg)):
        pin.forwardKinematics(model, data, virtual.q(joint_deg[t]))
        pin.updateFramePlacements(model, data)
        for i in range(7):
            assert np.abs(data.oMf[model.getFrameId(f"p{i}")].rotation - rot[t, i]).max() < 1e-14
    for i in range(7):
        assert np.abs(virtual.platform_rotation(joint_deg, i) - rot[:, i]).max() < 1e-14
    assert np.array_equal(rot[:, 0], np.broadcast_to(np.eye(3), (50, 3, 3)))


# ---------------------------------------------------------------------------
# The independent nearest-U-joint projection
# ---------------------------------------------------------------------------

def twisted(joint_deg, twist_deg, order):
    rx = axis_rotation("x", np.radians(joint_deg[..., 0]))
    ry = axis_rotation("y", np.radians(joint_deg[..., 1]))
    rz = axis_rotation("z", np.radians(twist_deg))
    return ry @ rz @ rx if order == "yx" else rx @ rz @ ry


@pytest.mark.parametrize("order", ["yx", "xy"])
@pytest.mark.parametrize("twist_max", [0.0, 1.0, 30.0, 80.0])
def test_nearest_ujoint_agrees_with_the_core(order, twist_max):
    rng = np.random.default_rng(int(twist_max) + 7)
    t, n = 400, 4
    joint_deg = rng.uniform(-89, 89, (t, n, 2))
    twist_deg = rng.uniform(-twist_max, twist_max, (t, n))
    rel = twisted(joint_deg, twist_deg, order)
    got, got_twist = nearest_ujoint(rel, order)
    assert np.abs(got - joint_deg).max() < TOL_DEG
    assert np.abs(got_twist - twist_deg).max() < TOL_DEG
    # the core on the same rotations, as a chain of platforms from a tilted base
    world = np.empty((t, n + 1, 3, 3))
    world[:, 0] = rotation_from_rpy_deg([4.0, -3.0, 50.0])
    for j in range(n):
        world[:, j + 1] = world[:, j] @ rel[:, j]
    robot = Robot(n, joint_order=order)
    core = robot.shape_from_matrix(world)
    virtual = VirtualRobot(robot)
    mine, mine_twist = virtual.joint_angles_from_sensors(world, return_twist=True)
    assert np.abs(core.joint_deg - mine).max() < TOL_DEG
    assert np.abs(core.twist_deg - mine_twist).max() < TOL_DEG


def test_nearest_ujoint_is_the_geodesic_minimum():
    """No U-joint rotation near the answer is closer to R_rel (the projection really minimises)."""
    rng = np.random.default_rng(5)
    rel = twisted(rng.uniform(-60, 60, (50, 2)), rng.uniform(-20, 20, 50), "yx")
    joint, twist = nearest_ujoint(rel, "yx")
    best = np.linalg.norm(log3(np.swapaxes(twisted(joint, np.zeros(50), "yx"), -1, -2) @ rel), axis=-1)
    assert np.abs(np.degrees(best) - np.abs(twist)).max() < 1e-9
    for d in ([1e-4, 0], [0, 1e-4], [-1e-4, 0], [0, -1e-4], [1e-4, -1e-4]):
        other = twisted(joint + np.array(d), np.zeros(50), "yx")
        assert (np.linalg.norm(log3(np.swapaxes(other, -1, -2) @ rel), axis=-1) >= best - 1e-15).all()


def test_log3_and_jlog3_are_pinocchios():
    rng = np.random.default_rng(3)
    axes = rng.normal(size=(300, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate([rng.uniform(0, math.pi - 1e-3, 290), [0.0, 1e-9, 1e-5, 1e-3, 0.5, 1.0, 2.0, 3.0,
                                                                    math.pi - 1e-4, math.pi - 1e-7]])
    mats = np.stack([pin.exp3(a * w) for a, w in zip(angles, axes)])
    mine_log, mine_j = log3(mats), jlog3(mats)
    for k, m in enumerate(mats):
        assert np.abs(mine_log[k] - pin.log3(m)).max() < 1e-9
        if angles[k] < math.pi - 1e-3:
            assert np.abs(mine_j[k] - pin.Jlog3(m)).max() < 1e-9


def test_rotation_conversions_round_trip():
    rng = np.random.default_rng(4)
    rpy = np.stack([rng.uniform(-179, 179, 500), rng.uniform(-89, 89, 500), rng.uniform(-179, 179, 500)], -1)
    m = rotation_from_rpy_deg(rpy)
    assert np.abs(rpy_deg_from_rotation(m) - rpy).max() < 1e-10
    for k in range(0, 500, 50):
        assert np.abs(m[k] - pin.rpy.rpyToMatrix(*np.radians(rpy[k]))).max() < 1e-14
    q = quaternion_from_rotation(m)
    assert (q[:, 0] >= 0).all() and np.abs(np.linalg.norm(q, axis=1) - 1).max() < 1e-15
    assert np.abs(rotation_from_quaternion(q) - m).max() < 1e-14
    for k in range(0, 500, 50):
        pq = pin.Quaternion(m[k])
        assert np.abs(np.abs(q[k] @ np.array([pq.w, pq.x, pq.y, pq.z])) - 1) < 1e-14


# ---------------------------------------------------------------------------
# Motions
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("kind", [k for k in MOTION_KINDS if k != "csv"])
def test_motions_stay_within_limits_and_are_deterministic(kind):
    robot = Robot(5, joint_limit_deg=60.0)
    t_s, joint_deg = make_motion(robot, kind, 20.0, 100.0, seed=4)
    assert t_s.shape == (2001,) and joint_deg.shape == (2001, 5, 2)
    assert np.array_equal(t_s, np.arange(2001) / 100.0)
    assert np.abs(joint_deg).max() <= 60.0
    t2, j2 = make_motion(robot, kind, 20.0, 100.0, seed=4)
    assert np.array_equal(joint_deg, j2)
    _, j3 = make_motion(robot, kind, 20.0, 100.0, seed=5)
    if kind in ("random", "arbitrary"):
        assert not np.array_equal(joint_deg, j3)
        assert np.abs(joint_deg).max() > 0.3 * 60.0            # it moves, not a little
        assert np.abs(np.diff(joint_deg, axis=0)).max() < 3.0   # and smoothly: < 300 deg/s
    elif kind == "still":
        assert not joint_deg.any()
    else:  # sweep: one axis at a time, each axis once
        assert ((joint_deg.reshape(len(t_s), -1) != 0).sum(axis=1) <= 1).all()
        peak = np.abs(joint_deg).max(axis=0)
        assert np.allclose(peak, 0.9 * 60.0, rtol=1e-3)


def test_arbitrary_motion_covers_the_workspace():
    robot = Robot(4)
    _, joint_deg = make_motion(robot, "arbitrary", 120.0, 50.0, seed=1)
    for j in range(4):
        for a in range(2):
            v = joint_deg[:, j, a]
            assert v.min() < -0.3 * 90 and v.max() > 0.3 * 90  # both directions on every axis


def test_still_prefix_and_fade_in():
    robot = Robot(3)
    t_s, joint_deg = make_motion(robot, "random", 10.0, 100.0, seed=2, still_s=2.0)
    assert t_s[-1] == pytest.approx(12.0)
    assert not joint_deg[t_s <= 2.0].any()
    assert np.abs(np.diff(joint_deg, axis=0)).max() < 2.0  # no jump where the motion starts
    plain = motion_function(robot, "random", 2, 10.0)
    later = t_s >= 3.0  # after the one-second fade the motion is the plain one, delayed
    assert np.abs(joint_deg[later] - plain.joint_deg(t_s[later] - 2.0)).max() < 1e-12


def test_endless_motions():
    robot = Robot(2)
    for kind in ("random", "arbitrary", "sweep", "still"):
        m = motion_function(robot, kind, seed=1)
        assert m.duration_s is None
        j = m.joint_deg(np.array([0.0, 100.0, 1000.0]))
        assert j.shape == (3, 2, 2) and np.abs(j).max() <= 90.0
        assert np.array_equal(j, motion_function(robot, kind, seed=1).joint_deg(np.array([0.0, 100.0, 1000.0])))


def test_csv_motion_plays_a_shape_file(tmp_path):
    robot = Robot(3)
    t_s, joint_deg = make_motion(robot, "random", 4.0, 50.0, seed=6)
    shape = robot.forward(joint_deg)
    path = tmp_path / "truth.csv"
    path.write_bytes((",".join(shape_columns(robot)) + "\n").encode()
                     + format_csv_rows(shape_table(t_s + 7.0, shape), trim_first_column=True))
    t2, j2 = make_motion(robot, "csv", None, 50.0, csv_path=path)
    assert np.allclose(t2, t_s) and np.abs(j2 - joint_deg).max() <= 5e-7  # 6 decimals in the file
    t3, j3 = make_motion(robot, "csv", 2.0, 100.0, csv_path=path, still_s=1.0)
    assert t3[-1] == pytest.approx(3.0) and not j3[t3 <= 1.0].any()
    with pytest.raises(MotionError, match="lasts 4 s, less than the 5 s"):
        make_motion(robot, "csv", 5.0, 100.0, csv_path=path)


@pytest.mark.parametrize("text, message", [
    ("t_s,j1_x_deg,j1_y_deg\n0,1,2\n1,2,3\n", r"x.csv:1: missing column 'j2_x_deg'"),
    ("t_s,j1_x_deg,j1_y_deg,j2_x_deg,j2_y_deg\n0,1,2,3,4\n1,2,abc,4,5\n",
     r"x.csv:3: column 'j1_y_deg' \(column 3\): 'abc' is not a finite number"),
    ("t_s,j1_x_deg,j1_y_deg,j2_x_deg,j2_y_deg\n0,1,2,3,4\n1,2,3,,5\n",
     r"x.csv:3: column 'j2_x_deg' \(column 4\): '' is empty"),
    ("t_s,j1_x_deg,j1_y_deg,j2_x_deg,j2_y_deg\n0,1,2,3,4\n1,2,3,95,5\n",
     r"x.csv:3: column 'j2_x_deg' \(column 4\): 95 deg is beyond the joint limit \+-90"),
    ("t_s,j1_x_deg,j1_y_deg,j2_x_deg,j2_y_deg\n0,1,2,3,4\n\n0,2,3,4,5\n",
     r"x.csv:4: column 't_s' \(column 1\): 0 does not come after 0 on line 2"),
    ("t_s,j1_x_deg,j1_y_deg,j2_x_deg,j2_y_deg\n0,1,2,3,4\n1,2,3\n", r"x.csv:3: the row has 3 cells, the header 5"),
    ("t_s,j1_x_deg,j1_y_deg,j2_x_deg,j2_y_deg\n0,1,2,3,4\n", r"x.csv: 1 data rows"),
    ("", r"x.csv:1: empty header"),
    ("t_s,j1_x_deg,j1_y_deg,j2_x_deg,j2_y_deg,j3_x_deg\n0,1,2,3,4,5\n1,1,2,3,4,5\n",
     r"x.csv:1: column 'j3_x_deg': robot 'robot' has only 2 modules"),
    ("t_s,j1_x_deg,j1_y_deg,j2_x_deg,j2_y_deg,t_s\n", r"x.csv:1: column 't_s' appears twice"),
])
def test_csv_motion_errors_name_file_line_and_column(tmp_path, text, message):
    path = tmp_path / "x.csv"
    path.write_text(text)
    with pytest.raises(MotionError, match=message):
        read_joint_csv(path, Robot(2))


def test_motion_argument_errors(tmp_path):
    robot = Robot(2)
    with pytest.raises(MotionError, match="unknown motion 'wiggle'"):
        make_motion(robot, "wiggle", 1.0, 100.0)
    with pytest.raises(MotionError, match="needs seconds"):
        make_motion(robot, "random", None, 100.0)
    with pytest.raises(MotionError, match="csv_path goes with"):
        make_motion(robot, "random", 1.0, 100.0, csv_path="x.csv")
    with pytest.raises(MotionError, match="not found"):
        make_motion(robot, "csv", None, 100.0, csv_path=tmp_path / "none.csv")


# ---------------------------------------------------------------------------
# The sensor model
# ---------------------------------------------------------------------------

def long_recording(profile, seconds=60.0, n=4, seed=11, robot=None):
    robot = robot or Robot(n)
    t_s, joint_deg = make_motion(robot, "random", seconds, 200.0, seed=seed)
    return SensorNetwork(robot, profile, seed=seed).simulate(t_s, joint_deg)


def angle_errors(rec):
    err = rec.euler_deg - rec.true_euler_deg
    return wrap_deg(err)


def check_mean_std(x, mean, std, quantum=0.0):
    """x's mean and std match within Z standard errors (Gaussian; quantisation adds q^2/12)."""
    x = np.asarray(x, dtype=float).ravel()
    n = len(x)
    sd = math.sqrt(std * std + quantum * quantum / 12.0)
    assert abs(x.mean() - mean) < Z * sd / math.sqrt(n) + 1e-12, (x.mean(), mean)
    assert abs(x.std() - sd) < Z * sd / math.sqrt(2 * n) + 1e-12, (x.std(), sd)


def test_default_profile_is_the_wt901_datasheet():
    p = load_profile(None)
    assert p == SensorProfile()
    assert (p.rate_hz, p.tilt_noise_deg, p.heading_noise_deg, p.quantise) == (100.0, 0.05, 1.0, True)


def test_noise_statistics_match_the_profile():
    rec = long_recording(load_profile(None))
    err = angle_errors(rec)
    assert err.shape[0] * err.shape[1] == 6000 * 5
    check_mean_std(err[..., 0], 0.0, 0.05, DEG_PER_LSB)   # roll: tilt noise
    check_mean_std(err[..., 1], 0.0, 0.05, DEG_PER_LSB)   # pitch: tilt noise
    check_mean_std(err[..., 2], 0.0, 1.0, DEG_PER_LSB)    # yaw: heading noise
    for i in range(5):  # and per sensor
        check_mean_std(err[:, i, 2], 0.0, 1.0, DEG_PER_LSB)
    # no correlation between the axes beyond sampling error
    r = np.corrcoef(err[..., 0].ravel(), err[..., 2].ravel())[0, 1]
    assert abs(r) < Z / math.sqrt(err[..., 0].size)


def test_quantisation_is_the_wt901s_int16():
    rec = long_recording(load_profile(None).with_changes(quaternion=True), seconds=10.0)
    raw = rec.euler_deg * (32768.0 / 180.0)
    assert np.array_equal(raw, np.rint(raw)) and np.abs(raw).max() <= 32768
    assert np.array_equal(rec.euler_raw.astype(float) * DEG_PER_LSB, rec.euler_deg)
    assert rec.euler_raw.dtype == np.int16 and rec.quaternion_raw.dtype == np.int16
    assert np.array_equal(rec.quaternion_raw * QUATERNION_PER_LSB, rec.quaternion)
    assert np.abs(np.linalg.norm(rec.quaternion, axis=-1) - 1).max() < 4 / 32768
    # the quaternion is the same (noisy) orientation as the Euler angles, to quantisation
    d = log3(np.swapaxes(rotation_from_rpy_deg(rec.euler_deg), -1, -2) @ rotation_from_quaternion(rec.quaternion))
    assert np.degrees(np.linalg.norm(d, axis=-1)).max() < 0.02
    assert quantise_angle_deg(np.array([180.0, -180.0, 179.99, 0.0027, -0.0028])).tolist() == [-32768, -32768, 32766,
                                                                                                 0, -1]
    assert quantise_angle_deg(np.array([90.0, -90.0]), periodic=False).tolist() == [16384, -16384]
    assert quantise_quaternion(np.array([1.0, -1.0, 0.5])).tolist() == [32767, -32768, 16384]


def test_unquantised_profile_and_ideal_sensor():
    rec = long_recording(SensorProfile.ideal(), seconds=5.0)
    assert rec.euler_raw is None
    assert np.abs(angle_errors(rec)).max() < 1e-9
    assert np.array_equal(rec.arrival_t_s, rec.sample_t_s) and rec.present.all()


def test_heading_bias_given_and_drawn():
    bias = [0.0, 2.0, -1.5, 0.5, 3.0]
    rec = long_recording(load_profile(None).with_changes(heading_bias_deg=tuple(bias)), seconds=30.0)
    err = angle_errors(rec)
    for i, b in enumerate(bias):
        check_mean_std(err[:, i, 2], b, 1.0, DEG_PER_LSB)
    check_mean_std(err[..., 0], 0.0, 0.05, DEG_PER_LSB)  # tilt untouched
    drawn = SensorNetwork(Robot(4), load_profile(None).with_changes(heading_bias_max_deg=2.0), seed=1)
    assert np.abs(drawn.heading_bias_deg).max() <= 2.0 and len(set(drawn.heading_bias_deg.tolist())) == 5


def test_phase_offsets_jitter_and_latency():
    period = 0.01
    exact = SensorProfile.ideal(phase_offset_ms=None)  # random phases, nothing else
    rec = long_recording(exact, seconds=10.0)
    phases = rec.sample_t_s - rec.k[:, None] * period
    assert np.abs(phases - rec.phase_offset_s[None, :]).max() < 1e-12
    assert (rec.phase_offset_s >= 0).all() and (rec.phase_offset_s < period).all()
    assert len(set(rec.phase_offset_s.tolist())) == 5
    given = long_recording(SensorProfile.ideal(phase_offset_ms=(0.0, 1.0, 2.5, 5.0, 9.0)), seconds=2.0)
    assert np.allclose(given.phase_offset_s, [0, 0.001, 0.0025, 0.005, 0.009], atol=0, rtol=0)

    profile = load_profile(None).with_changes(sample_jitter_ms=0.3, latency_ms=3.0, latency_jitter_ms=0.5)
    rec = long_recording(profile, seconds=60.0)
    nominal = rec.k[:, None] * period + rec.phase_offset_s[None, :]
    check_mean_std((rec.sample_t_s - nominal) * 1000.0, 0.0, 0.3)
    check_mean_std((rec.arrival_t_s - rec.sample_t_s) * 1000.0, 3.0, 0.5)
    assert (np.diff(rec.arrival_t_s, axis=0) > 0).all()  # each sensor's samples arrive in order


def test_arrivals_stay_in_order_with_large_latency_jitter():
    profile = SensorProfile.ideal(latency_ms=5.0, latency_jitter_ms=8.0)
    rec = long_recording(profile, seconds=5.0)
    assert (np.diff(rec.arrival_t_s, axis=0) >= 0).all() and (rec.arrival_t_s >= rec.sample_t_s).all()


def test_dropouts_random_and_episodes_reach_the_assembler():
    p = 0.05
    profile = load_profile(None).with_changes(dropout_probability=p,
                                              dropouts=(DropoutEpisode((1, 3), 10.0, 0.5),))
    robot = Robot(4)
    rec = long_recording(profile, seconds=60.0, robot=robot)
    inside = (rec.sample_t_s >= 10.0) & (rec.sample_t_s < 10.5)
    assert not rec.present[:, [1, 3]][inside[:, [1, 3]]].any()
    outside = ~inside
    outside[:, [0, 2, 4]] = True
    lost = ~rec.present[outside]
    assert abs(lost.mean() - p) < Z * math.sqrt(p * (1 - p) / lost.size)
    assembler = FrameAssembler(robot, max_age_ms=1000.0)
    for _ in frames(ListSource(rec.samples()), assembler):
        pass
    last_present = [np.flatnonzero(rec.present[:, i])[-1] for i in range(5)]
    expected = [int((~rec.present[: last_present[i] + 1, i]).sum()) for i in range(5)]  # gaps before the last
    assert assembler.drops.tolist() == expected
    assert expected[1] >= 50 and expected[3] >= 50


def test_magnetic_disturbance_episodes():
    episodes = (Disturbance((2,), 2.0, 1.5, 10.0), Disturbance((0, 4), 5.0, 2.0, -20.0, ramp_s=0.5))
    robot = Robot(4)
    rec = long_recording(SensorProfile.ideal(phase_offset_ms=None, disturbances=episodes), seconds=8.0, robot=robot)
    err = angle_errors(rec)
    t = rec.sample_t_s
    in2 = (t[:, 2] >= 2.0) & (t[:, 2] < 3.5)
    assert np.abs(err[in2, 2, 2] - 10.0).max() < 1e-9 and np.abs(err[~in2, 2, 2]).max() < 1e-9
    assert np.abs(err[..., :2]).max() < 1e-9 and np.abs(err[:, [1, 3], 2]).max() < 1e-9
    for s in (0, 4):
        rel = t[:, s] - 5.0
        expected = np.where((rel >= 0) & (rel < 2.0), -20.0 * np.clip(np.minimum(rel, 2.0 - rel) / 0.5, 0, 1), 0)
        assert np.abs(err[:, s, 2] - expected).max() < 1e-9
        assert np.abs(expected).max() == pytest.approx(20.0, abs=0.5)
    assert np.array_equal(rec.disturbance_deg[:, 2], np.where(in2, 10.0, 0.0))
    # the shape sees it as twist of the joints next to the disturbed sensor, nowhere else
    t_s, joint_deg = make_motion(robot, "random", 8.0, 200.0, seed=11)
    clean = SensorNetwork(robot, SensorProfile.ideal(disturbances=episodes[:1]), seed=1).simulate(t_s, joint_deg)
    twist = robot.shape(clean.euler_deg).twist_deg
    inside = (clean.sample_t_s[:, 2] >= 2.0) & (clean.sample_t_s[:, 2] < 3.5)
    assert np.abs(twist[inside][:, [1, 2]]).max() > 1.0
    assert np.abs(twist[~inside]).max() < 1e-9 and np.abs(twist[:, [0, 3]]).max() < 1e-9


def test_mounting_misalignment_and_base_orientation():
    robot = Robot(3)
    profile = SensorProfile.ideal(mounting_misalignment_max_deg=3.0)
    base = rotation_from_rpy_deg([10.0, -5.0, 120.0])
    t_s, joint_deg = make_motion(robot, "random", 3.0, 100.0, seed=2)
    net = SensorNetwork(robot, profile, seed=4, world_from_base=base)
    rec = net.simulate(t_s, joint_deg)
    mis = rec.mounting_rpy_deg
    assert np.abs(mis).max() <= 3.0 and np.abs(mis).max() > 1.0
    assert np.abs(rec.true_world_from_sensor[:, 0] - base @ rotation_from_rpy_deg(mis[0])).max() < 1e-14
    truth = joint_deg[rec.k]
    unaware = robot.shape(rec.euler_deg).joint_deg
    assert np.abs(unaware - truth).max() > 0.5  # an unknown misalignment is a joint error
    aware = Robot(3, sensors=tuple(Sensor(i, node=i, rpy_deg=tuple(mis[i])) for i in range(4)))
    assert np.abs(aware.shape(rec.euler_deg).joint_deg - truth).max() < TOL_DEG
    assert np.abs(VirtualRobot(aware).joint_angles_from_sensors(rotation_from_rpy_deg(rec.euler_deg)) - truth).max() \
        < TOL_DEG
    # a mounting the robot file declares is part of the truth too
    declared = make_robot(3)
    rec2 = SensorNetwork(declared, SensorProfile.ideal(), seed=4).simulate(t_s, joint_deg)
    assert np.abs(declared.shape(rec2.euler_deg).joint_deg - truth).max() < TOL_DEG


def test_same_seed_same_bytes_different_seed_different():
    robot = Robot(4)
    profile = load_profile(None).with_changes(quaternion=True, dropout_probability=0.01, heading_bias_max_deg=1.0,
                                              mounting_misalignment_max_deg=1.0)
    t_s, joint_deg = make_motion(robot, "arbitrary", 10.0, 500.0, seed=1)
    a = SensorNetwork(robot, profile, seed=42).simulate(t_s, joint_deg)
    b = SensorNetwork(robot, profile, seed=42).simulate(t_s, joint_deg)
    c = SensorNetwork(robot, profile, seed=43).simulate(t_s, joint_deg)
    arrays = [f.name for f in fields(a) if isinstance(getattr(a, f.name), np.ndarray)]
    assert len(arrays) >= 14
    for name in arrays:
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    for name in ("sample_t_s", "arrival_t_s", "euler_deg", "quaternion", "present", "phase_offset_s"):
        assert not np.array_equal(getattr(a, name), getattr(c, name)), name

    def angles_bytes(rec):
        t, e = rec.to_angles_table(100.0)
        return format_csv_rows(np.column_stack([t, e.reshape(len(t), -1)]), trim_first_column=True)

    assert angles_bytes(a) == angles_bytes(b) != angles_bytes(c)
    assert list(a.samples()) == list(b.samples())


def test_cutting_the_motion_into_pieces_gives_the_same_samples():
    robot = Robot(3)
    t_s, joint_deg = make_motion(robot, "random", 6.0, 1000.0, seed=3)
    whole = SensorNetwork(robot, None, seed=9).simulate(t_s, joint_deg)
    net = SensorNetwork(robot, None, seed=9)
    cuts = [0, 1000, 1010, 1015, 4003, 4004, len(t_s) - 1]  # also between sensor periods (10 ms)
    parts = [net.simulate(t_s[a:b + 1], joint_deg[a:b + 1]) for a, b in zip(cuts, cuts[1:])]
    for name in ("k", "sample_t_s", "arrival_t_s", "euler_deg", "counter", "present"):
        assert np.array_equal(np.concatenate([getattr(p, name) for p in parts]), getattr(whole, name)), name
    with pytest.raises(ValueError, match="previous call ended at 6 s: consecutive calls must continue the motion"):
        net.simulate(t_s[10:20] + 100.0, joint_deg[10:20])


def test_angles_table_is_what_the_assembler_builds():
    robot = Robot(4)
    profile = load_profile(None).with_changes(dropout_probability=0.02, latency_jitter_ms=1.0)
    rec = long_recording(profile, seconds=5.0, robot=robot)
    t_table, euler_table = rec.to_angles_table(100.0)
    built = [f for f in frames(ListSource(rec.samples()), FrameAssembler(robot, 100.0, max_age_ms=1e6))
             if not any(s == "missing" for s in f.state)]
    assert len(built) == len(t_table) > 400
    assert np.array_equal(np.array([f.t_s for f in built]), t_table)
    assert np.array_equal(np.stack([f.euler_deg for f in built]), euler_table)


def test_samples_are_in_arrival_order_with_counters():
    rec = long_recording(load_profile(None).with_changes(quaternion=True, dropout_probability=0.1), seconds=3.0)
    samples = list(rec.samples())
    assert len(samples) == 2 * int(rec.present.sum())
    t = [s.t_s for s in samples]
    assert t == sorted(t)
    euler = [s for s in samples if s.kind == "euler"]
    assert all(0 <= s.counter <= 255 and s.status == 0 for s in euler)
    for q, e in zip(samples[1::2], samples[0::2]):
        assert q.kind == "quaternion" and e.kind == "euler" and q.t_s == e.t_s and q.platform == e.platform
    first = [s for s in euler if s.platform == 2][:5]
    k2 = rec.k[rec.present[:, 2]][:5]
    assert [s.counter for s in first] == (k2 % 256).tolist()


# ---------------------------------------------------------------------------
# Profiles
# ---------------------------------------------------------------------------

def test_profile_file_overrides_and_episodes(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text('tilt_noise_deg = 0.1\nphase_offset_ms = [0, 1, 2]\nquaternion = true\n'
                    '[[disturbance]]\nsensors = [1]\nstart_s = 1.0\nduration_s = 2\nheading_error_deg = 5\n'
                    '[[dropout]]\nsensors = [0, 2]\nstart_s = 0.5\nduration_s = 0.25\n')
    p = load_profile(path)
    assert p.tilt_noise_deg == 0.1 and p.heading_noise_deg == 1.0 and p.quaternion
    assert p.phase_offset_ms == (0.0, 1.0, 2.0)
    assert p.disturbances == (Disturbance((1,), 1.0, 2.0, 5.0, 0.0),)
    assert p.dropouts == (DropoutEpisode((0, 2), 0.5, 0.25),)
    SensorNetwork(Robot(2), p)
    path.write_text("phase_offset_ms = []\n")
    assert load_profile(path).phase_offset_ms == () and not SensorNetwork(Robot(4), load_profile(path)).phase_offset_s.any()
    path.write_text('tilt_noise_deg = 0.1\nphase_offset_ms = [0, 1, 2]\n')
    p = load_profile(path)
    with pytest.raises(ProfileError, match=r"p.toml: phase_offset_ms has 3 entries but robot 'robot' has 5"):
        SensorNetwork(Robot(4), p)


@pytest.mark.parametrize("text, message", [
    ("tilt_noise = 1", r"unknown key 'tilt_noise'"),
    ("tilt_noise_deg = -1", r"tilt_noise_deg must be >= 0"),
    ("rate_hz = 0", r"rate_hz must be > 0"),
    ("quantise = 1", r"quantise must be true or false"),
    ("heading_noise_deg = true", r"heading_noise_deg must be a finite number"),
    ("dropout_probability = 1.0", r"dropout_probability must be in \[0, 1\)"),
    ("base_rpy_deg = [1, 2]", r"base_rpy_deg must be 3 numbers"),
    ("phase_offset_ms = 'later'", r"phase_offset_ms must be \"random\" or one number"),
    ("mounting_rpy_deg = [[1, 2, 3], [4, 5]]", r"mounting_rpy_deg\[1\] must be 3 numbers"),
    ("[[disturbance]]\nsensors = [1]\nstart_s = 1\nduration_s = 1", r"\[\[disturbance\]\] 1: missing key 'heading_error_deg'"),
    ("[[dropout]]\nsensors = []\nstart_s = 1\nduration_s = 1", r"\[\[dropout\]\] 1: sensors must be a non-empty list"),
    ("[[dropout]]\nsensors = [1]\nstart_s = 1\nduration_s = 1\nsize = 3", r"\[\[dropout\]\] 1: unknown key 'size'"),
    ("rate_hz = ", r"not valid TOML"),
])
def test_profile_errors_name_file_and_key(tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text + "\n")
    with pytest.raises(ProfileError, match=r"bad.toml: .*" + message):
        load_profile(path)


def test_profile_sensor_numbers_are_checked_against_the_robot():
    p = SensorProfile(disturbances=(Disturbance((5,), 0.0, 1.0, 3.0),))
    with pytest.raises(ProfileError, match=r"\[\[disturbance\]\] sensors \[5\]: robot 'robot' has platforms 0..4"):
        SensorNetwork(Robot(4), p)
    with pytest.raises(ProfileError, match="not found"):
        load_profile("/nonexistent/profile.toml")


# ---------------------------------------------------------------------------
# The sim source
# ---------------------------------------------------------------------------

def test_sim_source_fast_through_the_assembler():
    robot = Robot(4)
    with open_source("sim:arbitrary", robot, fast=True, seed=2, seconds=3.0) as source:
        assert isinstance(source, SimSource) and not source.realtime
        built = list(frames(source, FrameAssembler(robot)))
        assert source.ended
    assert len(built) == pytest.approx(300, abs=2)
    good = [f for f in built if not f.degraded]
    assert len(good) >= 295
    raw = np.stack([f.euler_deg for f in good]) * (32768 / 180)
    assert np.array_equal(raw, np.rint(raw))
    assert source.counters["samples"] == 5 * 300 and source.counters["dropped"] == 0
    # the same samples as one simulation of the whole motion on the same 1 kHz truth grid
    motion = motion_function(robot, "arbitrary", 2, 3.0)
    t_s = np.arange(3001) / 1000.0
    rec = SensorNetwork(robot, None, seed=2).simulate(t_s, motion.joint_deg(t_s))
    with open_source("sim:arbitrary", robot, fast=True, seed=2, seconds=3.0) as source:
        got = [s for s in source]
    want = list(rec.samples())
    assert [(s.platform, s.counter) for s in got] == [(s.platform, s.counter) for s in want]
    assert max(abs(a.t_s - b.t_s) for a, b in zip(got, want)) < 1e-9
    assert max(max(abs(x - y) for x, y in zip(a.values, b.values)) for a, b in zip(got, want)) <= DEG_PER_LSB


def test_sim_source_real_time():
    robot = Robot(2)
    source = open_source("sim", robot, seed=1, seconds=0.6)
    assert source.realtime
    start = time.monotonic()
    delivered = []
    reads = []
    while not source.ended:
        t = time.monotonic()
        got = source.read(0.05)
        reads.append(time.monotonic() - t)
        now = time.monotonic()
        for s in got:
            assert s.t_s <= now + 1e-6  # never before it is due
        delivered += got
        assert time.monotonic() - start < 30, "the sim source did not end"
    assert time.monotonic() - start >= 0.6 - 0.02   # real time: not faster than the motion
    assert max(reads) < 0.05 + 1.0                   # a generous bound: read never waits much past its timeout
    assert len(delivered) == 3 * 60
    assert source.read(0.1) == [] and source.counters["samples"] == 180
    source.close()

    assembler = FrameAssembler(robot, 50.0)
    with open_source("sim:sweep", robot, seed=1, seconds=0.5) as source:
        built = list(frames(source, assembler))
    assert 1 <= len(built) <= 26 and source.ended  # 50 Hz ticks for 0.5 s, fewer on a loaded machine
    assert assembler.samples.tolist() == [50, 50, 50] and assembler.drops.tolist() == [0, 0, 0]


def test_sim_source_gives_every_sample_when_chunks_arrive_interleaved():
    """With 11 sensors at random phases the first arrivals of a chunk can come before the last
    of the previous one (the chunks are merged): every sample is still given once, in arrival
    order. (The merge once replaced the deque under the reader: a fast run then ended after
    1.5 s of samples, a real-time one gave duplicates.)"""
    from snakesense.sim.demo import demo_profile, demo_robot

    robot = demo_robot()
    profile = demo_profile(load_profile(None), robot)
    with SimSource(robot, profile=profile, seed=0, fast=True, seconds=3.0) as source:
        got = list(source)
    assert source.ended and len(got) == source.counters["samples"] == 11 * 300
    t = [s.t_s for s in got]
    assert t == sorted(t)
    for p in range(11):
        assert [s.counter for s in got if s.platform == p] == [k % 256 for k in range(300)]


class SimulationThreads:
    """Wraps a SimSource's network.simulate: records the thread of every call, optionally slowly."""

    def __init__(self, source: SimSource, delay_s: float = 0.0):
        self.threads: list[str] = []
        simulate = source.network.simulate

        def slow_simulate(t_s, joint_deg):
            import threading

            self.threads.append(threading.current_thread().name)
            time.sleep(delay_s)
            return simulate(t_s, joint_deg)

        source.network.simulate = slow_simulate


def test_sim_source_real_time_simulates_ahead_in_a_thread_and_gives_the_fast_samples():
    """In real time the network is simulated ahead of the clock by a producer thread (read only
    hands out what is due, so making a chunk never delays a frame), and the samples are those of
    fast=True: the same values and counters, the arrival times shifted by the clock's start."""
    import threading

    robot = Robot(2)
    with SimSource(robot, motion="arbitrary", seed=4, fast=True, seconds=1.2) as source:
        want = list(source)
    source = SimSource(robot, motion="arbitrary", seed=4, seconds=1.2)
    calls = SimulationThreads(source)
    got = []
    while not source.ended:
        got += source.read(0.05)
    source.close()
    start = source._clock0
    assert len(got) == len(want) == 3 * 120
    assert [(s.platform, s.kind, s.values, s.counter) for s in got] == \
        [(s.platform, s.kind, s.values, s.counter) for s in want]
    assert max(abs((g.t_s - start) - w.t_s) for g, w in zip(got, want)) < 1e-9
    # the first second before the clock started, the rest in the producer thread, none in read
    assert calls.threads[:4] == [threading.current_thread().name] * 4
    assert calls.threads[4:] == ["snakesense-sim"] and len(calls.threads) == 5
    assert source.counters["behind_ms"] == 0


def test_a_simulation_that_falls_behind_holds_its_clock_and_no_sensor_goes_stale():
    """A machine too slow for the simulation (here each 0.25 s chunk takes 0.4 s): the source's
    clock waits for the samples instead of running ahead of them, so the frames built on it never
    show a stale sensor; the time lost is in behind_ms (and the frames driver's ticks)."""
    robot = Robot(2)
    source = SimSource(robot, motion="sweep", seed=1, seconds=2.0, ahead_s=0.25)
    calls = SimulationThreads(source, delay_s=0.4)
    start = time.monotonic()
    built = list(frames(source, FrameAssembler(robot, rate_hz=50.0, max_age_ms=30.0)))
    wall = time.monotonic() - start
    source.close()
    assert source.ended and "snakesense-sim" in calls.threads
    assert wall > 2.0 + 0.5  # slower than real time ...
    heard = [f for f in built if "missing" not in f.state]
    # ... and never stale (of 100 ticks, 18 heard once on a machine loaded by other work: ticks skipped)
    assert len(heard) >= 10 and all(f.state == ("ok",) * 3 for f in heard)
    assert max(float(np.max(f.age_ms)) for f in heard) <= 30.0
    assert source.counters["behind_ms"] >= 100


def test_sim_source_with_csv_motion_and_a_profile(tmp_path):
    robot = Robot(2)
    path = tmp_path / "j.csv"
    path.write_text("t_s,j1_x_deg,j1_y_deg,j2_x_deg,j2_y_deg\n0,0,0,0,0\n0.5,10,0,0,20\n1,0,0,0,0\n")
    profile = tmp_path / "p.toml"
    profile.write_text("dropout_probability = 0.2\nquaternion = true\n")
    with open_source(f"sim:csv:{path}", robot, fast=True, profile=profile, seed=3) as source:
        samples = list(source)
    assert source.ended and source.duration_s == pytest.approx(1.0)
    assert {s.kind for s in samples} == {"euler", "quaternion"}
    assert source.counters["dropped"] > 0
    assert len([s for s in samples if s.kind == "euler"]) == 3 * 100 - source.counters["dropped"]


@pytest.mark.parametrize("uri, opts, message", [
    ("sim:wiggle", {}, r"unknown motion 'wiggle'"),
    ("sim:csv", {}, r"missing FILE in sim:csv:FILE"),
    ("sim:sweep:x", {}, r"takes no argument"),
    ("sim", {"speed": 2}, r"unknown option 'speed'"),
    ("sim:csv:/nonexistent.csv", {}, r"not found"),
    ("sim", {"profile": "/nonexistent.toml"}, r"sensor profile not found"),
    ("simulator", {}, r"unknown source"),
])
def test_sim_uri_errors(uri, opts, message):
    with pytest.raises(SourceError, match=message):
        open_source(uri, Robot(2), **opts)


def test_sim_source_needs_a_robot():
    with pytest.raises(SourceError, match="needs a robot"):
        open_source("sim", None)
