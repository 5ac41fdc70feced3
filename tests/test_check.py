"""The commissioning check (snakesense.calibration.check, `snakesense check`): every planted mistake of a
simulated first run (fixed seeds) is found and named with its fix, and clean data of three different
robots gives no finding."""

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

from snakesense import Robot, Sensor, Tool
from snakesense.calibration.check import check, cube_rotations, describe_turn
from snakesense.calibration.recording import Recording
from snakesense.model.rotations import euler_deg_from_matrix, matrix_from_euler_deg
from snakesense.sim.sensors import load_profile
from snakesense.sim.simulate import simulate, write_angles

ROBOT_TOML = """\
name = "check-n4"
modules = 4
d1_mm = 30.0
d2_mm = 30.0
[tool]
xyz_mm = [0, 0, 50]
"""

N4 = Robot(modules=4, d1_mm=30.0, d2_mm=30.0, tool=Tool((0, 0, 50), (0, 0, 0)), name="check-n4")
N2 = Robot(modules=2, d1_mm=20.0, d2_mm=35.0, joint_order="xy", joint_limit_deg=60.0, name="check-n2",
           tool=Tool((10, 0, 40), (0, 0, 30)),
           sensors=(Sensor(0, node=7), Sensor(1, node=3, rpy_deg=(0.0, 0.0, 90.0)), Sensor(2, can_id=0x50)))
N8 = Robot(modules=8, d1_mm=25.0, d2_mm=25.0, joint_limit_deg=45.0, name="check-n8")


def euler_of(robot, seed, motion="random", seconds=20.0, **profile):
    sim = simulate(robot, motion=motion, seconds=seconds, seed=seed,
                   profile=dataclasses.replace(load_profile(None), **profile))
    return sim.angles_table(100.0)


def recording(t_s, euler):
    return Recording(t_s, matrix_from_euler_deg(euler), euler, np.zeros(euler.shape[:2], dtype=bool), "first-run.csv")


@pytest.fixture(scope="module")
def clean_n4():
    return euler_of(N4, 51, mounting_misalignment_max_deg=2.0)


@pytest.mark.parametrize("robot, seed, motion, profile", [
    (N4, 51, "random", dict(mounting_misalignment_max_deg=2.0)),
    (N2, 52, "arbitrary", dict(mounting_misalignment_max_deg=3.0, base_rpy_deg=(0.0, 90.0, 10.0))),
    (N8, 53, "random", dict(mounting_misalignment_max_deg=3.0, heading_bias_max_deg=1.0)),
], ids=["n4-yx", "n2-xy-sideways-declared-mount", "n8-yx-limit45"])
def test_no_finding_on_clean_data(robot, seed, motion, profile):
    result = check(robot, recording(*euler_of(robot, seed, motion, **profile)))
    assert result.ok, [f.message for f in result.findings]
    assert result.after == result.before


def test_swapped_sensors_are_found_with_the_fix(clean_n4):
    t_s, euler = clean_n4
    for p, q in [(1, 3), (2, 3), (0, 1)]:
        swapped = euler.copy()
        swapped[:, [p, q]] = swapped[:, [q, p]]
        result = check(N4, recording(t_s, swapped))
        assert [(f.kind, f.platforms) for f in result.findings] == [("swap", (p, q))], [f.message for f in result.findings]
        f = result.findings[0]
        assert f"P{p} (node {p}) and P{q} (node {q}) are in each other's place" in f.message
        assert f"platform = {p}\nnode = {q}\n" in f.fix and f"platform = {q}\nnode = {p}\n" in f.fix
        assert f.fix.count("\n[[sensors]]\nplatform = ") == 5  # all of them: with [[sensors]] every platform needs one
        assert f.evidence["unexplained_twist_after_deg"] < 0.5 < f.evidence["unexplained_twist_before_deg"]


def test_the_wrong_joint_order_is_found(clean_n4):
    result = check(dataclasses.replace(N4, joint_order="xy"), recording(*clean_n4))
    assert [f.kind for f in result.findings] == ["joint_order"]
    assert result.findings[0].fix == 'joint_order = "yx"' and 'not "xy"' in result.findings[0].message


@pytest.mark.parametrize("platform, rpy", [(2, (0, 0, 90)), (2, (180, 0, 0)), (0, (0, 180, 0)), (4, (90, 0, 0)),
                                           (1, (0, -90, 0)), (3, (0, 0, 180)), (0, (0, 0, -90)), (4, (90, 0, 90))])
def test_a_sensor_turned_by_a_multiple_of_90_deg_is_found(clean_n4, platform, rpy):
    t_s, euler = clean_n4
    m = matrix_from_euler_deg(euler)
    turn = matrix_from_euler_deg(np.array(rpy, dtype=float))
    m[:, platform] = m[:, platform] @ turn  # the sensor turned on its platform: platform_from_sensor = turn
    result = check(N4, recording(t_s, euler_deg_from_matrix(m)))
    assert [(f.kind, f.platforms) for f in result.findings] == [("mounting", (platform,))], \
        [f.message for f in result.findings]
    f = result.findings[0]
    assert np.allclose(matrix_from_euler_deg(np.array(f.evidence["rpy_deg"])), turn, atol=1e-6)
    assert f"platform = {platform}\nnode = {platform}\nrpy_deg = [" in f.fix


def test_a_frozen_sensor_is_found_and_the_rest_still_checked(clean_n4):
    t_s, euler = clean_n4
    frozen = euler.copy()
    frozen[:, 3] = frozen[0, 3]
    result = check(N4, recording(t_s, frozen))
    assert [(f.kind, f.platforms) for f in result.findings] == [("frozen", (3,))]
    assert "repeat exactly in 100 % of the frames" in result.findings[0].message
    # a sensor that sends noise but does not turn (fallen off its platform)
    loose = euler.copy()
    loose[:, 2] = loose[0, 2] + np.random.default_rng(1).normal(scale=0.05, size=loose[:, 2].shape)
    result = check(N4, recording(t_s, loose))
    assert [(f.kind, f.platforms) for f in result.findings] == [("frozen", (2,))]
    assert "while P1 below it turned by" in result.findings[0].message
    # and a swap elsewhere is still found
    both = frozen.copy()
    both[:, [0, 1]] = both[:, [1, 0]]
    kinds = [(f.kind, f.platforms) for f in check(N4, recording(t_s, both)).findings]
    assert kinds == [("frozen", (3,)), ("swap", (0, 1))]


def xyz_angles(m):
    """Angles (a, b, c) with m = Rx(a) Ry(b) Rz(c), degrees."""
    b = np.arcsin(np.clip(m[..., 0, 2], -1, 1))
    a = np.arctan2(-m[..., 1, 2], m[..., 2, 2])
    c = np.arctan2(-m[..., 0, 1], m[..., 0, 0])
    return np.degrees(np.stack([a, b, c], axis=-1))


@pytest.mark.parametrize("convention", ["xyz", "inverse", "radians"])
def test_euler_angles_of_another_convention_are_found(clean_n4, convention):
    t_s, euler = clean_n4
    m = matrix_from_euler_deg(euler)
    data = {"xyz": lambda: xyz_angles(m), "inverse": lambda: euler_deg_from_matrix(np.swapaxes(m, -1, -2)),
            "radians": lambda: np.radians(euler)}[convention]()
    result = check(N4, recording(t_s, data))
    assert [f.kind for f in result.findings] == ["convention"], [f.message for f in result.findings]
    assert result.findings[0].evidence["convention"] == convention
    assert result.findings[0].fix.startswith("no robot file change")


def test_too_little_motion_is_noted_not_found():
    robot = dataclasses.replace(N4, joint_limit_deg=8.0)
    result = check(robot, recording(*euler_of(robot, 54, seconds=10.0)))
    assert result.ok and any("moved by only" in n for n in result.notes)


def test_cube_rotations():
    turns = cube_rotations()
    assert len(turns) == 24 and np.allclose(turns[0], np.eye(3))
    assert len({describe_turn(c) for c in turns[1:]}) == 23
    assert describe_turn(matrix_from_euler_deg(np.array([0.0, 0.0, 90.0]))) == "90 deg about z"
    assert describe_turn(matrix_from_euler_deg(np.array([180.0, 0.0, 0.0]))) == "180 deg about x"


def test_cli_check_exit_status_and_json(tmp_path, robot_file, clean_n4):
    t_s, euler = clean_n4
    good, bad = tmp_path / "good.csv", tmp_path / "bad.csv"
    write_angles(good, N4, t_s, euler)
    swapped = euler.copy()
    swapped[:, [2, 4]] = swapped[:, [4, 2]]
    write_angles(bad, N4, t_s, swapped)

    def run(*args):
        return subprocess.run([sys.executable, "-m", "snakesense", "check", str(robot_file), *args],
                              capture_output=True, text=True, timeout=300, cwd=tmp_path)

    r = run("--input", str(good))
    assert r.returncode == 0 and "everything fits the robot file" in r.stderr, r.stderr
    r = run("--input", str(bad))
    assert r.returncode == 1 and "finding 1 (swap): the sensors of P2 (node 2) and P4 (node 4)" in r.stderr
    r = run("--input", str(bad), "--json")
    doc = json.loads(r.stdout)
    assert r.returncode == 1 and doc["ok"] is False and doc["findings"][0]["kind"] == "swap"
    assert doc["findings"][0]["platforms"] == [2, 4] and "[[sensors]]" in doc["findings"][0]["fix"]
    r = run("--input", str(tmp_path / "none.csv"))
    assert r.returncode == 2 and "angles file not found" in r.stderr
