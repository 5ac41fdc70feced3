"""Robot description files: what loads, and that every error names the file and the key."""

import textwrap

import numpy as np
import pytest

from snakesense import Robot, RobotFileError, _core

GOOD = """\
name = "arm"
modules = 3
d1_mm = 20.0
d2_mm = 30
"""


def write(tmp_path, text, name="robot.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def error_of(tmp_path, text, name="robot.toml"):
    path = write(tmp_path, text, name)
    with pytest.raises(RobotFileError) as info:
        Robot.from_toml(path)
    message = str(info.value)
    assert message.startswith(f"{path}: "), message
    return message


def test_minimal_file_and_defaults(tmp_path):
    robot = Robot.from_toml(write(tmp_path, "modules = 2\nd1_mm = 10\nd2_mm = 15.5\n", "my-snake.toml"))
    assert robot.name == "my-snake"  # the file stem
    assert robot.modules == 2
    assert robot.d1_mm == (10.0, 10.0) and robot.d2_mm == (15.5, 15.5)
    assert robot.joint_order == "yx" and robot.joint_limit_deg == 90.0
    assert robot.tool.xyz_mm == (0.0, 0.0, 0.0) and robot.tool.rpy_deg == (0.0, 0.0, 0.0)


def test_full_file(tmp_path):
    robot = Robot.from_toml(write(tmp_path, GOOD + """\
        joint_order = "xy"
        joint_limit_deg = 120
        [tool]
        xyz_mm = [1, 2, 40.5]
        rpy_deg = [0, 10, -5]
        """))
    assert robot.name == "arm" and robot.modules == 3 and robot.joint_order == "xy"
    assert robot.joint_limit_deg == 120.0
    assert robot.tool.xyz_mm == (1.0, 2.0, 40.5) and robot.tool.rpy_deg == (0.0, 10.0, -5.0)
    straight = robot.forward(np.zeros((3, 2)))
    np.testing.assert_allclose(straight.g_xyz_mm, [1, 2, 3 * 50 + 40.5], atol=1e-12)


def test_per_module_override(tmp_path):
    robot = Robot.from_toml(write(tmp_path, GOOD + """\
        [[module]]
        d1_mm = 31.0
        [[module]]
        [[module]]
        d2_mm = 7
        """))
    assert robot.d1_mm == (31.0, 20.0, 20.0)
    assert robot.d2_mm == (30.0, 30.0, 7.0)
    straight = robot.forward(np.zeros((3, 2)))
    np.testing.assert_allclose(straight.platform_xyz_mm[:, 2], [61, 111, 138], atol=1e-12)


def test_fewer_module_tables_than_modules_is_fine(tmp_path):
    robot = Robot.from_toml(write(tmp_path, GOOD + "[[module]]\nd2_mm = 1\n"))
    assert robot.d2_mm == (1.0, 30.0, 30.0)


def test_the_example_robot(repo_root):
    robot = Robot.from_toml(repo_root / "examples" / "python-n4.toml")
    assert (robot.name, robot.modules, robot.joint_order) == ("python-n4", 4, "yx")
    assert robot.d1_mm == (25.0,) * 4 and robot.d2_mm == (25.0,) * 4
    assert robot.tool.xyz_mm == (0.0, 0.0, 40.0)


@pytest.mark.parametrize("text, key", [
    ("d1_mm = 1\nd2_mm = 1\n", "missing key 'modules'"),
    ("modules = 2\nd2_mm = 1\n", "missing key 'd1_mm'"),
    ("modules = 2\nd1_mm = 1\n", "missing key 'd2_mm'"),
])
def test_missing_required_key(tmp_path, text, key):
    assert key in error_of(tmp_path, text)


def test_unknown_top_level_key(tmp_path):
    message = error_of(tmp_path, GOOD + "d3_mm = 4\n")
    assert "unknown key 'd3_mm'" in message and "known:" in message and "d1_mm" in message


def test_unknown_key_in_tool(tmp_path):
    message = error_of(tmp_path, GOOD + "[tool]\nxyz_mm = [0, 0, 1]\nrpy = [0, 0, 0]\n")
    assert "[tool]: unknown key 'rpy'" in message and "did you mean 'rpy_deg'" in message


def test_unknown_key_in_module(tmp_path):
    message = error_of(tmp_path, GOOD + "[[module]]\n[[module]]\nd1 = 3\n")
    assert "[[module]] 2: unknown key 'd1'" in message


@pytest.mark.parametrize("value, shown", [
    ('"four"', "a string 'four'"),
    ("4.5", "4.5"),
    ("true", "a boolean True"),
    ("0", "0"),
    (str(_core.MAX_MODULES + 1), str(_core.MAX_MODULES + 1)),
    ("[4]", "an array [4]"),
])
def test_modules_must_be_an_integer_in_range(tmp_path, value, shown):
    message = error_of(tmp_path, f"modules = {value}\nd1_mm = 1\nd2_mm = 1\n")
    assert f"key 'modules' must be an integer 1..{_core.MAX_MODULES}, got {shown}" in message


@pytest.mark.parametrize("value, shown", [
    ("-3", "-3"), ('"25"', "a string '25'"), ("true", "a boolean True"), ("nan", "nan"), ("inf", "inf"),
])
def test_lengths_must_be_numbers_at_least_zero(tmp_path, value, shown):
    message = error_of(tmp_path, f"modules = 2\nd1_mm = {value}\nd2_mm = 1\n")
    assert f"key 'd1_mm' must be a number >= 0 mm, got {shown}" in message


def test_zero_length_is_allowed(tmp_path):
    assert Robot.from_toml(write(tmp_path, "modules = 1\nd1_mm = 0\nd2_mm = 0.0\n")).d1_mm == (0.0,)


def test_bad_length_in_module_table_names_the_module(tmp_path):
    message = error_of(tmp_path, GOOD + "[[module]]\n[[module]]\n[[module]]\nd2_mm = -1.5\n")
    assert "[[module]] 3: key 'd2_mm' must be a number >= 0 mm, got -1.5" in message


def test_too_many_module_tables(tmp_path):
    message = error_of(tmp_path, GOOD + "[[module]]\n" * 4)
    assert "4 [[module]] tables but modules = 3" in message


def test_module_written_as_a_single_table(tmp_path):
    assert "key 'module' must be an array of tables" in error_of(tmp_path, GOOD + "[module]\nd1_mm = 2\n")


@pytest.mark.parametrize("value", ['"zyx"', '"YX"', "1"])
def test_bad_joint_order(tmp_path, value):
    assert "key 'joint_order' must be \"yx\"" in error_of(tmp_path, GOOD + f"joint_order = {value}\n")


@pytest.mark.parametrize("value", ["0", "-10", "181", "true", '"90"'])
def test_bad_joint_limit(tmp_path, value):
    assert "key 'joint_limit_deg' must be a number in (0, 180]" in error_of(tmp_path, GOOD + f"joint_limit_deg = {value}\n")


@pytest.mark.parametrize("line, key", [
    ("xyz_mm = [0, 40]", "xyz_mm"),
    ("xyz_mm = [0, 0, 40, 1]", "xyz_mm"),
    ('xyz_mm = [0, 0, "40"]', "xyz_mm"),
    ("rpy_deg = [0, 0, true]", "rpy_deg"),
    ("rpy_deg = 5", "rpy_deg"),
])
def test_bad_tool_vector(tmp_path, line, key):
    message = error_of(tmp_path, GOOD + f"[tool]\n{line}\n")
    assert f"[tool]: key '{key}' must be an array of 3 numbers" in message


def test_tool_must_be_a_table(tmp_path):
    assert "key 'tool' must be a table" in error_of(tmp_path, GOOD + "tool = [0, 0, 40]\n")



# ---- URDF-only keys: [geometry], joint_effort_nm, joint_velocity_deg_s ----

def test_geometry_defaults_and_keys(tmp_path):
    from snakesense import Geometry

    plain = Robot.from_toml(write(tmp_path, GOOD))
    assert plain.geometry == Geometry() and plain.geometry.platform_radius_mm == 20.0
    assert (plain.joint_effort_nm, plain.joint_velocity_deg_s) == (2.0, 360.0)
    robot = Robot.from_toml(write(tmp_path, GOOD + """\
        joint_effort_nm = 4.5
        joint_velocity_deg_s = 90
        [geometry]
        platform_radius_mm = 35
        platform_thickness_mm = 6.5
        link_radius_mm = 2
        joint_block_mm = 15
        g_radius_mm = 3
        platform_mass_kg = 0.12
        joint_mass_kg = 0.02
        """))
    assert robot.geometry == Geometry(35.0, 6.5, 2.0, 15.0, 3.0, 0.12, 0.02)
    assert (robot.joint_effort_nm, robot.joint_velocity_deg_s) == (4.5, 90.0)
    assert robot.forward(np.zeros((3, 2))).g_xyz_mm == pytest.approx(plain.forward(np.zeros((3, 2))).g_xyz_mm)


@pytest.mark.parametrize("line, expect", [
    ("platform_radius_mm = 0", "[geometry]: key 'platform_radius_mm' must be a number > 0 mm, got 0"),
    ("joint_block_mm = -3", "[geometry]: key 'joint_block_mm' must be a number > 0 mm, got -3"),
    ("platform_mass_kg = true", "[geometry]: key 'platform_mass_kg' must be a number > 0 kg, got a boolean True"),
    ('link_radius_mm = "3"', "[geometry]: key 'link_radius_mm' must be a number > 0 mm, got a string '3'"),
    ("joint_mass_kg = inf", "[geometry]: key 'joint_mass_kg' must be a number > 0 kg, got inf"),
    ("platform_radius = 30", "[geometry]: unknown key 'platform_radius' (known: platform_radius_mm, "),
])
def test_bad_geometry_key_names_file_table_and_key(tmp_path, line, expect):
    message = error_of(tmp_path, GOOD + f"[geometry]\n{line}\n")
    assert expect in message, message
    if "unknown" in expect:
        assert message.endswith("did you mean 'platform_radius_mm'?")


@pytest.mark.parametrize("text, expect", [
    ("geometry = 3\n", "key 'geometry' must be a table [geometry], got int"),
    ("joint_effort_nm = 0\n", "key 'joint_effort_nm' must be a number > 0 N m, got 0"),
    ("joint_velocity_deg_s = -1\n", "key 'joint_velocity_deg_s' must be a number > 0 deg/s, got -1"),
])
def test_bad_urdf_limits_and_geometry_table(tmp_path, text, expect):
    assert expect in error_of(tmp_path, GOOD + text)


def test_bad_name(tmp_path):
    assert "key 'name' must be a non-empty string" in error_of(tmp_path, "name = 3\nmodules = 1\nd1_mm = 1\nd2_mm = 1\n")


def test_toml_syntax_error_names_line_and_column(tmp_path):
    message = error_of(tmp_path, "modules = 4\nd1_mm = 25\nd2_mm 25\n")
    assert "TOML syntax error" in message and "line 3" in message and "column" in message


def test_missing_file(tmp_path):
    path = tmp_path / "nope.toml"
    with pytest.raises(RobotFileError, match=f"^{path}: robot file not found$"):
        Robot.from_toml(path)


def test_directory_instead_of_file(tmp_path):
    with pytest.raises(RobotFileError, match="is a directory"):
        Robot.from_toml(tmp_path)


def test_not_utf8(tmp_path):
    path = tmp_path / "robot.toml"
    path.write_bytes(b"name = \"\xff\"\nmodules = 1\n")
    with pytest.raises(RobotFileError, match=f"^{path}: "):
        Robot.from_toml(path)


def test_robot_from_dict_names_its_source():
    robot = Robot.from_dict({"modules": 1, "d1_mm": 5, "d2_mm": 6})
    assert robot.name == "robot" and robot.d2_mm == (6.0,)
    with pytest.raises(RobotFileError, match=r"^cfg: key 'd2_mm' must be a number >= 0 mm, got -1$"):
        Robot.from_dict({"modules": 1, "d1_mm": 5, "d2_mm": -1}, source="cfg")


def test_robot_file_error_is_a_value_error():
    assert issubclass(RobotFileError, ValueError)
