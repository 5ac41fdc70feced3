"""The command line and its CSV reading and writing (snakesense.cli, snakesense.io.csv)."""

import importlib.util
import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from snakesense import Robot
from snakesense.cli import main
from snakesense.estimators import reference
from snakesense.estimators.files import run_shape
from snakesense.io.atomic import atomic_output
from snakesense.io.csv import CsvError, angles_header, format_csv_rows, quaternion_columns, read_angles, shape_columns

ROBOT_TOML = """\
name = "test-n3"
modules = 3
d1_mm = 20.0
d2_mm = 30.0
[tool]
xyz_mm = [5, 0, 40]
rpy_deg = [0, 15, 0]
[[module]]
d1_mm = 12.5
"""


def sensor_angles(modules, frames, seed=0):
    """t_s (T,) and WT901 Euler angles (T, n+1, 3) of a random pose sequence."""
    rng = np.random.default_rng(seed)
    joint_deg = rng.uniform(-50, 50, (frames, modules, 2))
    world = np.empty((frames, modules + 1, 3, 3))
    world[:, 0] = reference.matrix_from_euler_deg(rng.uniform(-30, 30, (frames, 3)))
    joints = reference.joint_matrix(joint_deg, "yx")
    for j in range(modules):
        world[:, j + 1] = world[:, j] @ joints[:, j]
    return np.arange(frames) * 0.01, reference.euler_deg_from_matrix(world), world


def write_csv(path, header, rows):
    """Write header and rows (lists of cells: numbers are written with %.17g, strings as they are)."""
    lines = [",".join(header)]
    for row in rows:
        lines.append(",".join(c if isinstance(c, str) else "%.17g" % c for c in row))
    path.write_text("\n".join(lines) + "\n")
    return path


def euler_rows(t_s, euler_deg):
    return np.column_stack([t_s, euler_deg.reshape(len(t_s), -1)]).tolist()


@pytest.fixture
def angles(tmp_path, robot):
    """An ANGLES.csv of 50 frames for ``robot`` and the values in it."""
    t_s, euler_deg, world = sensor_angles(robot.modules, 50)
    path = write_csv(tmp_path / "angles.csv", angles_header(robot), euler_rows(t_s, euler_deg))
    return path, t_s, euler_deg, world


def run(argv, capsys):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def load_shape(path):
    with open(path) as f:
        header = f.readline().strip().split(",")
    return header, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def expected_table(robot, t_s, euler_deg):
    s = robot.shape(euler_deg)
    n, frames = robot.modules, len(t_s)
    poses = np.concatenate([s.xyz_mm, s.rpy_deg], axis=2).reshape(frames, 6 * (n + 1))
    return np.column_stack([t_s, s.joint_deg.reshape(frames, 2 * n), poses, s.twist_deg])


# ---- shape ----

def test_shape_matches_robot_shape(tmp_path, robot_file, robot, angles, capsys):
    path, t_s, euler_deg, _ = angles
    out = tmp_path / "shape.csv"
    rc, stdout, stderr = run(["shape", robot_file, path, "-o", out], capsys)
    assert rc == 0, stderr
    header, table = load_shape(out)
    assert header == shape_columns(robot)
    assert len(header) == 1 + 2 * 3 + 6 * 4 + 3 and header[:3] == ["t_s", "j1_x_deg", "j1_y_deg"]
    assert header[25:31] == ["g_x_mm", "g_y_mm", "g_z_mm", "g_roll_deg", "g_pitch_deg", "g_yaw_deg"]
    assert header[31:] == ["j1_twist_deg", "j2_twist_deg", "j3_twist_deg"]  # appended: the columns before keep
    # their places for readers that go by position
    np.testing.assert_allclose(table, expected_table(robot, t_s, euler_deg), rtol=0, atol=5.1e-7)
    assert "50 rows" in stderr and "max |twist|" in stderr and "joint" in stderr
    assert stdout == ""


def test_shape_quiet_prints_nothing(tmp_path, robot_file, angles, capsys):
    rc, stdout, stderr = run(["shape", robot_file, angles[0], "-o", tmp_path / "s.csv", "--quiet", "--threads", "2"],
                             capsys)
    assert (rc, stdout, stderr) == (0, "", "")


def test_summary_reports_the_largest_twist(tmp_path, robot_file, robot, angles, capsys):
    path, t_s, euler_deg, world = angles
    twisted = world.copy()
    rel = world[17, 1].T @ world[17, 2]  # joint 2 in frame 17: Ry(ty) Rx(tx)
    (tx, ty), _ = reference.joint_from_matrix(rel, "yx")
    ry, rz, rx = (reference.matrix_from_euler_deg(np.array(rpy)) for rpy in ([0, ty, 0], [0, 0, -7.5], [tx, 0, 0]))
    twisted[17, 2] = world[17, 1] @ ry @ rz @ rx  # now Ry(ty) Rz(-7.5) Rx(tx)
    twisted[17, 3] = twisted[17, 2] @ (world[17, 2].T @ world[17, 3])
    write_csv(path, angles_header(robot), euler_rows(t_s, reference.euler_deg_from_matrix(twisted)))
    rc, _, stderr = run(["shape", robot_file, path, "-o", tmp_path / "s.csv"], capsys)
    assert rc == 0
    assert "max |twist| 7.500 deg on joint 2 (t_s 0.17)" in stderr
    header, table = load_shape(tmp_path / "s.csv")
    np.testing.assert_allclose(table[17, 3:5], [tx, ty], atol=1e-6)  # the U-joint part is unchanged
    twist = table[:, [header.index(f"j{j}_twist_deg") for j in (1, 2, 3)]]
    assert twist[17, 1] == pytest.approx(-7.5, abs=1e-6)  # the twist is in the file, per joint and frame
    assert np.abs(np.delete(twist, 17, axis=0)).max() < 1e-6 and abs(twist[17, 0]) < 1e-6


def test_columns_in_any_order_with_extra_columns(tmp_path, robot_file, robot, angles, capsys):
    path, t_s, euler_deg, _ = angles
    assert run(["shape", robot_file, path, "-o", tmp_path / "a.csv", "--quiet"], capsys)[0] == 0
    header = angles_header(robot) + ["note", "s0_temperature_c", "s9_roll"]
    rows = [r + ["x", 21.5, 1.0] for r in euler_rows(t_s, euler_deg)]
    order = np.random.default_rng(3).permutation(len(header))
    shuffled = write_csv(tmp_path / "shuffled.csv", [header[i] for i in order], [[r[i] for i in order] for r in rows])
    assert run(["shape", robot_file, shuffled, "-o", tmp_path / "b.csv", "--quiet"], capsys)[0] == 0
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()


def _wxyz_from_matrix(m):
    """Unit quaternions (w, x, y, z) of rotation matrices (..., 3, 3), by the largest-component method."""
    m = np.asarray(m)
    q = np.empty(m.shape[:-2] + (4,))
    tr = np.trace(m, axis1=-2, axis2=-1)
    for idx in np.ndindex(m.shape[:-2]):
        r, t = m[idx], tr[idx]
        if t > 0:
            s = 2 * np.sqrt(1 + t)
            q[idx] = [s / 4, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
        else:
            i = int(np.argmax(np.diag(r)))
            j, k = (i + 1) % 3, (i + 2) % 3
            s = 2 * np.sqrt(1 + r[i, i] - r[j, j] - r[k, k])
            v = np.empty(4)
            v[0] = (r[k, j] - r[j, k]) / s
            v[1 + i] = s / 4
            v[1 + j] = (r[j, i] + r[i, j]) / s
            v[1 + k] = (r[k, i] + r[i, k]) / s
            q[idx] = v
    return q


def test_quaternion_input_equals_euler_input(tmp_path, robot_file, robot, angles, capsys):
    path, t_s, euler_deg, world = angles
    wxyz = _wxyz_from_matrix(world)
    np.testing.assert_allclose(reference.matrix_from_quaternion(wxyz), world, atol=1e-12)
    header = ["t_s"] + quaternion_columns(robot) + ["s0_temp_c"]
    rows = np.column_stack([t_s, wxyz.reshape(len(t_s), -1), np.full(len(t_s), 20.0)]).tolist()
    qpath = write_csv(tmp_path / "quat.csv", header, rows)
    with read_angles(qpath, robot) as reader:
        assert reader.kind == "quaternion"
    assert run(["shape", robot_file, qpath, "-o", tmp_path / "q.csv", "--quiet"], capsys)[0] == 0
    assert run(["shape", robot_file, path, "-o", tmp_path / "e.csv", "--quiet"], capsys)[0] == 0
    _, from_quaternion = load_shape(tmp_path / "q.csv")
    _, from_euler = load_shape(tmp_path / "e.csv")
    np.testing.assert_allclose(from_quaternion, from_euler, rtol=0, atol=2.1e-6)


def test_euler_columns_win_when_both_are_present(tmp_path, robot):
    header = ["t_s"] + quaternion_columns(robot) + angles_header(robot)[1:]
    path = write_csv(tmp_path / "both.csv", header, [[0.0] * len(header)])
    with read_angles(path, robot) as reader:
        assert reader.kind == "euler" and reader.columns == angles_header(robot)


def test_header_only_gives_header_only_output(tmp_path, robot_file, robot, capsys):
    path = write_csv(tmp_path / "empty.csv", angles_header(robot), [])
    out = tmp_path / "s.csv"
    assert run(["shape", robot_file, path, "-o", out], capsys)[0] == 0
    assert out.read_text() == ",".join(shape_columns(robot)) + "\n"


def test_blank_lines_are_skipped_and_lines_still_counted(tmp_path, robot, angles):
    path, t_s, euler_deg, _ = angles
    lines = path.read_text().splitlines(keepends=True)
    lines.insert(3, "\n")
    lines.insert(10, "   \n")
    lines[20] = lines[20].replace(",", ",abc,", 1).rsplit(",", 1)[0] + "\n"  # file line 21, column 2
    path.write_text("".join(lines) + "\n\n")
    with pytest.raises(CsvError, match=rf"^{path}:21: column 's0_roll_deg' \(column 2\): 'abc' is not a number$"):
        list(read_angles(path, robot, chunk_rows=8))
    del lines[20]
    path.write_text("".join(lines) + "\n\n")
    with read_angles(path, robot, chunk_rows=8) as reader:
        chunks = list(reader)
    got = np.concatenate([c.t_s for c in chunks])
    np.testing.assert_array_equal(got, np.delete(t_s, 17))
    lines_seen = np.concatenate([c.line for c in chunks])
    assert lines_seen[:3].tolist() == [2, 3, 5] and lines_seen[8] == 12


def test_chunks_concatenate_to_the_whole_file(tmp_path, robot, angles):
    path, t_s, euler_deg, _ = angles
    with read_angles(path, robot, chunk_rows=7) as reader:
        chunks = list(reader)
        assert reader.rows_total_estimate == 50
    assert [len(c) for c in chunks] == [7] * 7 + [1]
    np.testing.assert_array_equal(np.concatenate([c.t_s for c in chunks]), t_s)
    np.testing.assert_array_equal(np.concatenate([c.angles for c in chunks]), euler_deg)
    np.testing.assert_array_equal(np.concatenate([c.line for c in chunks]), np.arange(2, 52))
    assert all(c.angles.flags.c_contiguous and c.angles.shape[1:] == (4, 3) for c in chunks)


# ---- bad input: exit 2, a message naming line and column (or key), no output ----

def _replace_cell(text, line, column, value):
    lines = text.splitlines()
    cells = lines[line - 1].split(",")
    cells[column - 1] = value
    lines[line - 1] = ",".join(cells)
    return "\n".join(lines) + "\n"


def _drop_column(text, name):
    lines = [ln.split(",") for ln in text.splitlines()]
    c = lines[0].index(name)
    return "\n".join(",".join(cells[:c] + cells[c + 1:]) for cells in lines) + "\n"


def _sensors_header(count):
    return ["t_s"] + [f"s{i}_{a}_deg" for i in range(count) for a in ("roll", "pitch", "yaw")]


BAD_INPUTS = {
    "missing column": (lambda text: _drop_column(text, "s2_pitch_deg"), ":1: missing column 's2_pitch_deg'"),
    "missing t_s": (lambda text: _drop_column(text, "t_s"), ":1: missing column 't_s'"),
    "too many sensors": (lambda text: ",".join(_sensors_header(6)) + "\n" + ",".join(["0"] * 19) + "\n",
                         ":1: the file has columns for 6 sensors (s0..s5) but robot 'test-n3' with 3 modules "
                         "needs 4 sensors (s0..s3)"),
    "too few sensors": (lambda text: ",".join(_sensors_header(3)) + "\n" + ",".join(["0"] * 10) + "\n",
                        ":1: the file has columns for 3 sensors (s0..s2) but robot 'test-n3' with 3 modules "
                        "needs 4 sensors"),
    "non-numeric cell": (lambda text: _replace_cell(text, 7, 6, "abc"),
                         ":7: column 's1_pitch_deg' (column 6): 'abc' is not a number"),
    "empty cell": (lambda text: _replace_cell(text, 31, 13, ""),
                   ":31: column 's3_yaw_deg' (column 13): '' is empty; a number is expected"),
    "NaN cell": (lambda text: _replace_cell(text, 12, 2, "nan"),
                 ":12: column 's0_roll_deg' (column 2): 'nan' is not a finite number"),
    "inf time": (lambda text: _replace_cell(text, 40, 1, "-inf"),
                 ":40: column 't_s' (column 1): '-inf' is not a finite number"),
    "short row": (lambda text: "\n".join(ln if k != 9 else ln.rsplit(",", 3)[0]
                                         for k, ln in enumerate(text.splitlines())) + "\n",
                  ":10: column 's3_roll_deg' (column 11): missing; the row has 10 cells, the header 13"),
    "long row": (lambda text: text.replace("\n", ",1\n", 5).replace(",1\n", "\n", 4),
                 ":5: the row has 14 cells, the header 13"),
    "empty file": (lambda text: "", ": empty file; expected a header line such as 't_s,s0_roll_deg,s0_pitch_deg"),
    "duplicate column": (lambda text: text.replace("s1_yaw_deg", "s0_yaw_deg", 1),
                         ":1: column 's0_yaw_deg' appears twice (columns 4 and 7)"),
}


@pytest.mark.parametrize("case", BAD_INPUTS)
@pytest.mark.parametrize("existing_output", [False, True])
def test_bad_angles_exit_2_and_leave_no_output(tmp_path, robot_file, angles, capsys, case, existing_output):
    path = angles[0]
    mutate, message = BAD_INPUTS[case]
    path.write_text(mutate(path.read_text()))
    out = tmp_path / "out" / "shape.csv"
    out.parent.mkdir()
    if existing_output:
        out.write_text("previous result\n")
    rc, stdout, stderr = run(["shape", robot_file, path, "-o", out], capsys)
    assert rc == 2
    assert stderr.startswith(f"snakesense: error: {path}{message}"), stderr
    assert "Traceback" not in stderr and stderr.count("\n") == 1
    assert os.listdir(out.parent) == (["shape.csv"] if existing_output else [])
    if existing_output:
        assert out.read_text() == "previous result\n"


def test_error_after_many_rows_leaves_no_output(tmp_path, robot, angles):
    path = angles[0]
    path.write_text(_replace_cell(path.read_text(), 48, 3, "1.2.3"))
    out = tmp_path / "o" / "shape.csv"
    out.parent.mkdir()
    with pytest.raises(CsvError, match=r":48: column 's0_pitch_deg' \(column 3\): '1.2.3' is not a number"):
        run_shape(robot, path, out, chunk_rows=5)  # 9 chunks written before the bad one
    assert os.listdir(out.parent) == []


def test_bad_quaternion_names_line_and_sensor(tmp_path, robot_file, robot, capsys):
    header = ["t_s"] + quaternion_columns(robot)
    rows = [[0.01 * k] + [1, 0, 0, 0] * 4 for k in range(5)]
    rows[3][1 + 4 * 2: 1 + 4 * 3] = [0.5, 0, 0, 0]
    path = write_csv(tmp_path / "q.csv", header, rows)
    rc, _, stderr = run(["shape", robot_file, path, "-o", tmp_path / "s.csv"], capsys)
    assert rc == 2
    assert f"{path}:5: columns 's2_qw'..'s2_qz': quaternion of sensor 2 has norm 0.5" in stderr
    assert not (tmp_path / "s.csv").exists()


def test_missing_quaternion_column_is_named(tmp_path, robot):
    header = ["t_s"] + [c for c in quaternion_columns(robot) if c != "s3_qy"]
    path = write_csv(tmp_path / "q.csv", header, [])
    with pytest.raises(CsvError, match=r":1: missing column 's3_qy'$"):
        read_angles(path, robot)


def test_missing_robot_file(tmp_path, angles, capsys):
    rc, _, stderr = run(["shape", tmp_path / "nope.toml", angles[0], "-o", tmp_path / "s.csv"], capsys)
    assert rc == 2 and stderr == f"snakesense: error: {tmp_path / 'nope.toml'}: robot file not found\n"
    assert not (tmp_path / "s.csv").exists()


def test_bad_robot_file_names_the_key(tmp_path, angles, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("modules = 3\nd1_mm = 20\nd2_mm = -30\n")
    rc, _, stderr = run(["shape", bad, angles[0], "-o", tmp_path / "s.csv"], capsys)
    assert rc == 2 and f"{bad}: key 'd2_mm' must be a number >= 0 mm, got -30" in stderr


def test_missing_angles_file(tmp_path, robot_file, capsys):
    rc, _, stderr = run(["shape", robot_file, tmp_path / "none.csv", "-o", tmp_path / "s.csv"], capsys)
    assert rc == 2 and stderr == f"snakesense: error: {tmp_path / 'none.csv'}: angles file not found\n"


def test_output_directory_missing(tmp_path, robot_file, angles, capsys):
    out = tmp_path / "no" / "such" / "s.csv"
    rc, _, stderr = run(["shape", robot_file, angles[0], "-o", out], capsys)
    assert rc == 2 and stderr == f"snakesense: error: {out}: No such file or directory\n"


def test_output_must_not_overwrite_the_input(robot_file, angles, capsys):
    before = angles[0].read_bytes()
    rc, _, stderr = run(["shape", robot_file, angles[0], "-o", angles[0]], capsys)
    assert rc == 2 and "would overwrite the input" in stderr
    assert angles[0].read_bytes() == before


# ---- SHAPE.csv formatting and atomic output ----

def test_format_csv_rows_matches_printf():
    rng = np.random.default_rng(5)
    values = rng.uniform(-1, 1, (3000, 9)) * rng.choice([1e-5, 1, 1e3, 1e5, 1e9], (3000, 9))
    values[0, :7] = [0.0, -0.0, -1e-7, 123.0, -2.5, 0.9999996, -1.0000004]
    text = format_csv_rows(values).decode()
    rows = [line.split(",") for line in text.splitlines()]
    assert text.endswith("\n") and len(rows) == 3000 and all(len(r) == 9 for r in rows)
    assert rows[0][:7] == ["0.000000", "0.000000", "0.000000", "123.000000", "-2.500000", "1.000000", "-1.000000"]
    for row, cells in zip(values.tolist(), rows):
        printf = ["%.6f" % v for v in row]
        assert cells == [c if c != "-0.000000" else "0.000000" for c in printf]


def test_format_csv_rows_trims_the_time_column_and_handles_huge_values():
    values = np.array([[0.0, 1.0], [0.01, -2.0], [12.5, 3.0], [1.000001, 4.0], [-0.25, 1e12], [7, np.nan]])
    text = format_csv_rows(values, trim_first_column=True).decode()
    assert text.splitlines() == ["0.0,1.000000", "0.01,-2.000000", "12.5,3.000000", "1.000001,4.000000",
                                 "-0.25,1000000000000.000000", "7.0,nan"]


def test_atomic_output_replaces_only_on_success(tmp_path):
    target = tmp_path / "out.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_output(target) as f:
            f.write(b"half")
            raise RuntimeError("boom")
    assert target.read_text() == "old" and os.listdir(tmp_path) == ["out.txt"]
    with atomic_output(target, "w") as f:
        f.write("new")
        assert target.read_text() == "old"
    assert target.read_text() == "new" and os.listdir(tmp_path) == ["out.txt"]
    umask = os.umask(0)
    os.umask(umask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~umask


# ---- urdf, demo, help ----

def test_urdf(tmp_path, robot_file, robot, capsys):
    out = tmp_path / "robot.urdf"
    rc, stdout, stderr = run(["urdf", robot_file, "-o", out], capsys)
    assert (rc, stdout, stderr) == (0, "", "")
    root = ET.parse(out).getroot()
    assert root.tag == "robot" and root.get("name") == "test-n3"
    revolute = [j for j in root.iter("joint") if j.get("type") == "revolute"]
    assert len(revolute) == 2 * robot.modules
    links = {link.get("name") for link in root.iter("link")}
    assert {f"p{j}" for j in range(robot.modules + 1)} | {"g"} <= links
    rc, stdout, _ = run(["urdf", robot_file, "-o", "-"], capsys)
    assert rc == 0 and stdout == out.read_text()


def test_urdf_bad_robot_leaves_no_file(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("modules = 3\nd1_mm = 20\n")
    rc, _, stderr = run(["urdf", bad, "-o", tmp_path / "r.urdf"], capsys)
    assert rc == 2 and "missing key 'd2_mm'" in stderr and not (tmp_path / "r.urdf").exists()


def test_example_motion_recovers_its_joint_angles(repo_root):
    """The example CSV, through the pipeline, gives back the generator's joint angles within the sensor noise."""
    spec = importlib.util.spec_from_file_location("make_motion", repo_root / "examples" / "make_motion.py")
    make_motion = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(make_motion)
    truth = make_motion.motion()
    robot = Robot.from_toml(repo_root / "examples" / "python-n4.toml")
    with read_angles(repo_root / "examples" / "python-n4-motion.csv", robot) as reader:
        chunks = list(reader)
    t_s = np.concatenate([c.t_s for c in chunks])
    np.testing.assert_allclose(t_s, truth["t_s"], atol=1e-9)
    error = np.abs(robot.shape(np.concatenate([c.angles for c in chunks])).joint_deg - truth["joint_deg"])
    assert error.mean() < 0.3 and error.max() < 3.0
    assert np.abs(truth["joint_deg"]).max() > 20  # a real movement, not a still robot


def test_help_explains_units_and_points_to_the_docs(capsys):
    for argv in ([], ["shape"], ["urdf"], ["demo"], ["record"], ["convert"], ["sensors"]):
        with pytest.raises(SystemExit) as info:
            main(argv + ["--help"])
        assert info.value.code == 0
        text = capsys.readouterr().out
        assert "docs/conventions.md" in text and "docs/formats.md" in text and "mm" in text


@pytest.mark.parametrize("command", ["run", "sensors", "record"])
def test_the_source_help_names_every_registered_source(command, capsys):
    """--source of every command that takes one lists each scheme of sources.SOURCES (sim included)."""
    from snakesense.cli import build_parser
    from snakesense.sources import SOURCES

    sub = next(a for a in build_parser()._actions if a.dest == "command").choices[command]
    source = next(a for a in sub._actions if a.dest == "source")
    with pytest.raises(SystemExit):
        main([command, "--help"])
    text = capsys.readouterr().out
    for scheme in SOURCES:
        assert f"{scheme}:" in source.help or f"{scheme}[:" in source.help, (scheme, source.help)
        assert f"\n  {scheme}" in text, (scheme, text)  # its line in the sources table


def test_version(capsys):
    import snakesense

    with pytest.raises(SystemExit):
        main(["--version"])
    assert capsys.readouterr().out.strip() == f"snakesense {snakesense.__version__}"


def test_installed_entry_point():
    exe = Path(sys.executable).parent / "snakesense"
    result = subprocess.run([str(exe), "--help"], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert "usage: snakesense" in result.stdout and "shape" in result.stdout and "docs/formats.md" in result.stdout
