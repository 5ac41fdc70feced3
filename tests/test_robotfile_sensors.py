"""The robot file's [[sensors]] table: defaults, mapping, mounting, and errors naming table and key."""

import textwrap

import numpy as np
import pytest

from snakesense import Robot, RobotFileError, Sensor
from snakesense.model.rotations import matrix_from_euler_deg

BASE = """\
name = "arm"
modules = 2
d1_mm = 20.0
d2_mm = 30
"""


def write(tmp_path, text):
    path = tmp_path / "robot.toml"
    path.write_text(textwrap.dedent(text))
    return path


def load(tmp_path, text):
    return Robot.from_toml(write(tmp_path, BASE + text))


def error_of(tmp_path, text):
    path = write(tmp_path, BASE + text)
    with pytest.raises(RobotFileError) as info:
        Robot.from_toml(path)
    message = str(info.value)
    assert message.startswith(f"{path}: "), message
    return message


def sensors_text(*tables):
    return "".join("[[sensors]]\n" + "".join(f"{k} = {v}\n" for k, v in t.items()) for t in tables)


def test_without_the_table_sensor_i_is_node_i_on_platform_i(tmp_path):
    robot = load(tmp_path, "")
    assert robot.sensors == tuple(Sensor(i, node=i) for i in range(3))
    assert robot.sensor_count == 3


def test_full_table_in_any_order(tmp_path):
    robot = load(tmp_path, sensors_text(
        {"platform": 2, "node": 7, "port": '"/dev/ttyUSB2"', "rpy_deg": "[0, 0, 90]"},
        {"platform": 0, "can_id": "0x50"},
        {"platform": 1, "node": 0x3F, "port": '"COM4"', "can_id": 0x51},
    ))
    assert robot.sensors == (
        Sensor(0, node=0, can_id=0x50),
        Sensor(1, node=63, port="COM4", can_id=0x51),
        Sensor(2, node=7, port="/dev/ttyUSB2", rpy_deg=(0.0, 0.0, 90.0)),
    )


def test_node_defaults_to_the_platform(tmp_path):
    robot = load(tmp_path, sensors_text({"platform": 0, "port": '"a"'}, {"platform": 1, "port": '"b"'},
                                        {"platform": 2, "port": '"c"'}))
    assert [s.node for s in robot.sensors] == [0, 1, 2]
    assert [s.port for s in robot.sensors] == ["a", "b", "c"]


def test_swapped_nodes(tmp_path):
    robot = load(tmp_path, sensors_text({"platform": 0, "node": 1}, {"platform": 1, "node": 0}, {"platform": 2}))
    assert [s.node for s in robot.sensors] == [1, 0, 2]


def test_mounting_rotation_reaches_the_core(tmp_path):
    # Platform 1's sensor is mounted turned 90 deg about z: it reads yaw + 90 when the robot is straight.
    robot = load(tmp_path, sensors_text({"platform": 0}, {"platform": 1, "rpy_deg": "[0, 0, 90]"}, {"platform": 2}))
    euler = np.zeros((3, 3))
    euler[1] = (0, 0, 90)
    shape = robot.shape(euler)
    np.testing.assert_allclose(shape.joint_deg, 0, atol=1e-9)
    np.testing.assert_allclose(shape.twist_deg, 0, atol=1e-9)
    np.testing.assert_allclose(shape.p0_from_body[0], matrix_from_euler_deg(np.zeros(3)), atol=1e-12)
    square = load(tmp_path, "")
    assert abs(square.shape(euler).twist_deg[0]) == pytest.approx(90, abs=1e-9)


@pytest.mark.parametrize("tables, expected", [
    ([{"platform": 0}, {"platform": 2}], "[[sensors]]: no table for platform 1; with [[sensors]] every platform 0..2"),
    ([{"platform": 1}], "no table for platforms 0, 2"),
])
def test_every_platform_is_needed(tmp_path, tables, expected):
    assert expected in error_of(tmp_path, sensors_text(*tables))


def test_duplicate_platform(tmp_path):
    message = error_of(tmp_path, sensors_text({"platform": 0}, {"platform": 1}, {"platform": 1, "node": 5}))
    assert "[[sensors]] 3: platform 1 is already given by [[sensors]] 2" in message


def test_duplicate_node_names_both_tables(tmp_path):
    message = error_of(tmp_path, sensors_text({"platform": 0, "node": 9}, {"platform": 1, "node": 9}, {"platform": 2}))
    assert "[[sensors]] 2 (platform 1): node 9 is already used by [[sensors]] 1 (platform 0)" in message


def test_explicit_node_colliding_with_a_default_one(tmp_path):
    message = error_of(tmp_path, sensors_text({"platform": 0}, {"platform": 1}, {"platform": 2, "node": 1}))
    assert "[[sensors]] 3 (platform 2): node 1 is already used by [[sensors]] 2 (platform 1)" in message
    message = error_of(tmp_path, sensors_text({"platform": 2, "node": 1}, {"platform": 1}, {"platform": 0}))
    assert "[[sensors]] 2 (platform 1): node 1 (the default: the platform) is already used by [[sensors]] 1" in message


def test_duplicate_port_and_can_id(tmp_path):
    message = error_of(tmp_path, sensors_text({"platform": 0, "port": '"/dev/ttyUSB0"'}, {"platform": 1},
                                              {"platform": 2, "port": '"/dev/ttyUSB0"'}))
    assert "[[sensors]] 3 (platform 2): port '/dev/ttyUSB0' is already used by [[sensors]] 1 (platform 0)" in message
    message = error_of(tmp_path, sensors_text({"platform": 0, "can_id": 0x50}, {"platform": 1, "can_id": 0x50},
                                              {"platform": 2}))
    assert "[[sensors]] 2 (platform 1): can_id 0x050 is already used by [[sensors]] 1 (platform 0)" in message


def test_unknown_key_names_the_table(tmp_path):
    message = error_of(tmp_path, sensors_text({"platform": 0}, {"platform": 1, "rpy": "[0, 0, 0]"}, {"platform": 2}))
    assert "[[sensors]] 2: unknown key 'rpy'" in message and "did you mean 'rpy_deg'" in message


def test_missing_platform(tmp_path):
    assert "[[sensors]] 1: missing key 'platform'" in error_of(tmp_path, sensors_text({"node": 1}))


@pytest.mark.parametrize("key, value, expected", [
    ("platform", "3", "key 'platform' must be an integer 0..2 (modules = 2), got 3"),
    ("platform", "-1", "key 'platform' must be an integer 0..2"),
    ("platform", '"1"', "key 'platform' must be an integer 0..2 (modules = 2), got a string '1'"),
    ("platform", "true", "key 'platform' must be an integer 0..2 (modules = 2), got a boolean True"),
    ("platform", "1.0", "key 'platform' must be an integer 0..2 (modules = 2), got 1.0"),
    ("node", "64", "key 'node' must be an integer 0..63 (snakesense CAN node id), got 64"),
    ("node", "-2", "key 'node' must be an integer 0..63"),
    ("can_id", "0x800", "key 'can_id' must be an integer 0..2047"),
    ("can_id", "0x105", "key 'can_id' 0x105 is in 0x100..0x1FF, the snakesense protocol's own ids"),
    ("port", "3", "key 'port' must be a non-empty string (a serial port), got 3"),
    ("port", '""', "key 'port' must be a non-empty string"),
    ("rpy_deg", "[0, 90]", "key 'rpy_deg' must be an array of 3 numbers (degrees)"),
    ("rpy_deg", "[0, 0, nan]", "key 'rpy_deg' must be an array of 3 numbers"),
])
def test_bad_values(tmp_path, key, value, expected):
    table = {"platform": 1, key: value}
    message = error_of(tmp_path, sensors_text({"platform": 0}, table, {"platform": 2}))
    assert f"[[sensors]] 2: {expected}" in message, message


@pytest.mark.parametrize("text", ["[sensors]\nplatform = 0\n", "sensors = 3\n", "sensors = [1, 2]\n"])
def test_sensors_must_be_an_array_of_tables(tmp_path, text):
    assert "key 'sensors' must be an array of tables, written [[sensors]]" in error_of(tmp_path, text)


def test_empty_array_names_every_platform(tmp_path):
    assert "no table for platforms 0, 1, 2" in error_of(tmp_path, "sensors = []\n")


def test_from_dict_and_robot_from_toml_agree(tmp_path):
    data = {"modules": 1, "d1_mm": 5, "d2_mm": 6,
            "sensors": [{"platform": 1, "port": "/dev/b"}, {"platform": 0, "port": "/dev/a", "rpy_deg": [1, 2, 3]}]}
    robot = Robot.from_dict(data)
    assert robot.sensors == (Sensor(0, 0, "/dev/a", None, (1.0, 2.0, 3.0)), Sensor(1, 1, "/dev/b"))
    assert robot == Robot(modules=1, d1_mm=5, d2_mm=6, name="robot", sensors=robot.sensors)
