"""``snakesense validate hil``: the HIL comparison, accuracy against truth, the report (snakesense.validate)."""

import base64
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from snakesense import Robot
from snakesense.cli import main
from snakesense.io.csv import ShapeWriter, angles_header, format_csv_rows, quaternion_columns, shape_columns
from snakesense.sim.motion import make_motion
from snakesense.sim.virtual import VirtualRobot, quaternion_from_rotation, rotation_from_rpy_deg, rpy_deg_from_rotation
from snakesense.validate import hil as validate
from snakesense.validate import report as report_module

# Pinocchio (the virtual model) and matplotlib (the figures) are needed: no skipping, CI must run these.

DOCS = Path(__file__).resolve().parents[1] / "docs" / "validation.md"

ROBOT_TOML = """\
name = "hil-n4"
modules = 4
d1_mm = 30.0
d2_mm = 34.0
joint_order = "yx"
joint_limit_deg = 60.0
[tool]
xyz_mm = [10, -5, 40]
rpy_deg = [0, 20, 10]
[[module]]
d1_mm = 22.0
[[module]]
d2_mm = 41.0
"""

SECONDS, RATE_HZ = 4.0, 50.0
BASE_RPY_DEG = (3.0, -2.0, 35.0)  # the base platform P0 in the world: tilted and yawed


def true_motion(robot, seed=3):
    """t_s (T,), true joint angles (T, n, 2) and world_from_Pi (T, n+1, 3, 3) of a simulated motion."""
    t_s, joint_deg = make_motion(robot, "random", SECONDS, RATE_HZ, seed)
    world = rotation_from_rpy_deg(np.array(BASE_RPY_DEG)) @ VirtualRobot(robot).platform_rotations(joint_deg)
    return np.asarray(t_s), np.asarray(joint_deg), world


def write_angles(path, robot, t_s, world, kind="euler"):
    """An ANGLES.csv of exact (noise-free) sensor orientations, every value with 17 digits."""
    if kind == "euler":
        header, values = angles_header(robot), rpy_deg_from_rotation(world).reshape(len(t_s), -1)
    else:
        header, values = ["t_s"] + quaternion_columns(robot), quaternion_from_rotation(world).reshape(len(t_s), -1)
    rows = np.column_stack([t_s, values])
    path.write_text(",".join(header) + "\n" + "\n".join(",".join("%.17g" % v for v in row) for row in rows) + "\n")
    return path


def shape_rows(t_s, joint_deg, xyz_mm, rpy_deg):
    frames, n = joint_deg.shape[:2]
    poses = np.concatenate([xyz_mm, rpy_deg], axis=-1).reshape(frames, -1)
    return np.column_stack([t_s, joint_deg.reshape(frames, 2 * n), poses])


def write_shape(path, robot, table):
    """A SHAPE.csv without the twist columns (as written before they were added): still read."""
    path.write_text(",".join(shape_columns(robot, twist=False)) + "\n"
                    + format_csv_rows(table, trim_first_column=True).decode())
    return path


def truth_table(robot, t_s, joint_deg):
    fk = VirtualRobot(robot).forward(joint_deg)
    return shape_rows(t_s, joint_deg, fk["xyz_mm"], fk["rpy_deg"])


def read_table(path):
    return np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def run_hil(robot_file, angles, report, *extra):
    return main(["validate", "hil", str(robot_file), "--input", str(angles), "--report", str(report), "--quiet",
                 *map(str, extra)])


def load(report):
    return json.loads((Path(report) / "report.json").read_text())


def all_errors(comparison):
    """Every max error of a comparison: {(name, quantity): value}."""
    out = {}
    for r in comparison["joints"]:
        for q in ("theta_x_deg", "theta_y_deg"):
            out[(f"j{r['joint']}", q)] = r[q]["max"]
    for r in comparison["bodies"]:
        for q in ("x_mm", "y_mm", "z_mm", "distance_mm", "roll_deg", "pitch_deg", "yaw_deg", "rotation_deg"):
            out[(r["body"], q)] = r[q]["max"]
    return out


# ---- the HIL check ----

@pytest.mark.parametrize("kind", ["euler", "quaternion"])
def test_noise_free_algorithm_and_virtual_model_agree_to_1e_9(tmp_path, robot_file, robot, kind):
    t_s, joint_deg, world = true_motion(robot)
    angles = write_angles(tmp_path / "angles.csv", robot, t_s, world, kind)
    assert run_hil(robot_file, angles, tmp_path / "report", "--check") == 0
    r = load(tmp_path / "report")
    assert r["inputs"]["angles_kind"] == kind
    assert r["frames"]["rows"] == {"input": len(t_s), "compared": len(t_s)}
    errors = all_errors(r["hil"])
    assert len(errors) == 4 * 2 + 5 * 8
    worst = max(errors.items(), key=lambda kv: kv[1])
    assert worst[1] < 1e-9, worst
    s = r["hil"]["summary"]
    for key in ("max_joint_error_deg", "max_position_error_mm", "max_distance_mm", "max_euler_error_deg",
                "max_rotation_error_deg"):
        assert 0 <= s[key]["value"] < 1e-9
    assert r["hil"]["agreement"]["within_tolerance"] is True
    # the ranges are those of the virtual model's signals: here the true motion's
    fk = VirtualRobot(robot).forward(joint_deg)
    p4 = r["hil"]["bodies"][3]
    assert p4["body"] == "p4"
    for a, axis in enumerate("xyz"):
        assert p4[f"{axis}_mm"]["range"] == pytest.approx(np.ptp(fk["xyz_mm"][:, 3, a]), abs=1e-9)
    assert r["hil"]["joints"][1]["theta_y_deg"]["range"] == pytest.approx(np.ptp(joint_deg[:, 1, 1]), abs=1e-9)


def injected_shape(tmp_path, robot_file, robot, angles, joint, delta_deg):
    """The algorithm's SHAPE.csv with joint ``joint``'s theta_x offset by delta_deg, poses recomputed."""
    assert main(["shape", str(robot_file), str(angles), "-o", str(tmp_path / "algorithm.csv"), "--quiet"]) == 0
    table = read_table(tmp_path / "algorithm.csv")
    n = robot.modules
    joint_deg = table[:, 1 : 1 + 2 * n].reshape(len(table), n, 2).copy()
    joint_deg[:, joint - 1, 0] += delta_deg
    shape = robot.forward(joint_deg)
    path = tmp_path / "injected.csv"
    with open(path, "wb") as f:
        ShapeWriter(f, robot).write(table[:, 0], shape)
    return path


def rotate_about(axis, angle_rad, v):
    """Rodrigues: rotate vectors v (T, 3) about unit axes (T, 3) by angle_rad."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return v * c + np.cross(axis, v) * s + axis * np.sum(axis * v, axis=1, keepdims=True) * (1 - c)


def test_injected_joint_offset_is_named_with_the_position_errors_the_geometry_gives(tmp_path, robot_file, robot):
    t_s, joint_deg, world = true_motion(robot)
    angles = write_angles(tmp_path / "angles.csv", robot, t_s, world)
    k, delta = 2, 1.0
    shape = injected_shape(tmp_path, robot_file, robot, angles, k, delta)
    assert run_hil(robot_file, angles, tmp_path / "report", "--shape", shape) == 0
    r = load(tmp_path / "report")
    hil = r["hil"]
    assert r["algorithm"]["source"] == "shape_csv"
    assert hil["summary"]["max_joint_error_deg"]["joint"] == k
    assert hil["summary"]["max_joint_error_deg"]["quantity"] == "theta_x_deg"
    jk = hil["joints"][k - 1]["theta_x_deg"]
    assert jk["max"] == pytest.approx(delta, abs=1e-6)
    assert jk["mae"] == pytest.approx(delta, abs=1e-6)
    assert jk["mean"] == pytest.approx(delta, abs=1e-6)
    for j, row in enumerate(hil["joints"], 1):
        for q in ("theta_x_deg", "theta_y_deg"):
            if (j, q) != (k, "theta_x_deg"):
                assert row[q]["max"] < 1e-6, (j, q)

    # Expected: everything after joint k turns by delta about joint k's x axis through its centre.
    # In P0: centre C = P(k-1) + d1_k z(P(k-1)), axis a = R_P(k-1) Ry(theta_y) e_x ("yx").
    virtual = VirtualRobot(robot)
    ref = virtual.forward(joint_deg)
    rot_below = ref["p0_from_body"][:, k - 2]
    centre = ref["xyz_mm"][:, k - 2] + robot.d1_mm[k - 1] * rot_below[:, :, 2]
    ty = np.radians(joint_deg[:, k - 1, 1])
    ry_ex = np.stack([np.cos(ty), np.zeros_like(ty), -np.sin(ty)], axis=1)
    axis = np.einsum("tij,tj->ti", rot_below, ry_ex)
    for b, body in enumerate(hil["bodies"]):
        assert body["body"] == (f"p{b + 1}" if b < robot.modules else "g")
        if b < k - 1:  # below the joint: untouched
            assert max(body[q]["max"] for q in ("x_mm", "y_mm", "z_mm", "rotation_deg")) < 1e-6, body["body"]
            continue
        arm = ref["xyz_mm"][:, b] - centre
        expected = rotate_about(axis, math.radians(delta), arm) - arm
        for a, q in enumerate(("x_mm", "y_mm", "z_mm")):
            e = expected[:, a]
            assert body[q]["mean"] == pytest.approx(e.mean(), abs=1e-5), (body["body"], q)
            assert body[q]["mae"] == pytest.approx(np.abs(e).mean(), abs=1e-5), (body["body"], q)
            assert body[q]["max"] == pytest.approx(np.abs(e).max(), abs=1e-5), (body["body"], q)
        # |dP| = 2 sin(delta/2) * distance from the axis
        lever = np.linalg.norm(np.cross(axis, arm), axis=1)
        assert body["distance_mm"]["max"] == pytest.approx(2 * math.sin(math.radians(delta) / 2) * lever.max(), abs=1e-5)
        assert body["distance_mm"]["max"] > 0.1  # a real lever arm: the check above is not 0 == 0
        assert body["rotation_deg"]["max"] == pytest.approx(delta, abs=1e-5)
        assert body["rotation_deg"]["mae"] == pytest.approx(delta, abs=1e-5)
    assert r["hil"]["agreement"]["within_tolerance"] is False
    assert run_hil(robot_file, angles, tmp_path / "report2", "--shape", shape, "--check") == 1


def test_a_recordings_shape_csv_with_twist_and_status_columns_is_read(tmp_path, robot_file, robot):
    """shape.csv of `snakesense run --record`: SHAPE.csv's columns with the twist, and a text status last."""
    t_s, _, world = true_motion(robot)
    angles = write_angles(tmp_path / "angles.csv", robot, t_s, world)
    assert main(["shape", str(robot_file), str(angles), "-o", str(tmp_path / "all.csv"), "--quiet"]) == 0
    lines = (tmp_path / "all.csv").read_text().splitlines()
    assert lines[0].split(",")[-robot.modules:] == [f"j{j}_twist_deg" for j in range(1, robot.modules + 1)]
    status = ["status"] + ["ok" if k % 7 else "degraded:P1+P3" for k in range(len(lines) - 1)]
    (tmp_path / "rec.csv").write_text("\n".join(f"{line},{s}" for line, s in zip(lines, status)) + "\n")
    assert run_hil(robot_file, angles, tmp_path / "report", "--shape", tmp_path / "rec.csv") == 0
    assert max(all_errors(load(tmp_path / "report")["hil"]).values()) < 1e-6


def test_shape_at_a_lower_rate_is_matched_by_time(tmp_path, robot_file, robot):
    """A SHAPE.csv from an MCU running at a fifth of the sensor rate (the paper: 20 Hz of 100 Hz)."""
    t_s, _, world = true_motion(robot)
    angles = write_angles(tmp_path / "angles.csv", robot, t_s, world)
    assert main(["shape", str(robot_file), str(angles), "-o", str(tmp_path / "all.csv"), "--quiet"]) == 0
    lines = (tmp_path / "all.csv").read_text().splitlines()
    (tmp_path / "mcu.csv").write_text("\n".join([lines[0]] + lines[1::5]) + "\n")
    assert run_hil(robot_file, angles, tmp_path / "report", "--shape", tmp_path / "mcu.csv") == 0
    r = load(tmp_path / "report")
    rows = len(lines[1::5])
    assert r["frames"]["rows"] == {"input": len(t_s), "compared": rows, "shape": rows}
    assert r["frames"]["t_first_s"] == pytest.approx(t_s[0])
    assert max(all_errors(r["hil"]).values()) < 1e-6  # SHAPE.csv's 6 decimals


# ---- accuracy against truth ----

def test_truth_statistics_against_known_truth(tmp_path, robot_file, robot):
    t_s, joint_deg, world = true_motion(robot)
    angles = write_angles(tmp_path / "angles.csv", robot, t_s, world)
    truth = truth_table(robot, t_s, joint_deg)
    columns = shape_columns(robot, twist=False)
    shifted = truth.copy()
    shifted[:, columns.index("p3_x_mm")] += 2.0          # the estimate is 2 mm short in P3 x
    shifted[:, columns.index("j1_y_deg")] -= 0.25        # and 0.25 deg over in joint 1 theta_y
    shifted[:, columns.index("g_yaw_deg")] += 359.5      # and -359.5 = +0.5 deg in G's yaw: wrapped
    write_shape(tmp_path / "truth.csv", robot, shifted)
    assert run_hil(robot_file, angles, tmp_path / "report", "--truth", tmp_path / "truth.csv") == 0
    r = load(tmp_path / "report")
    acc = r["accuracy"]
    assert (acc["subject"], acc["reference"]) == ("snakesense", "truth")
    assert r["frames"]["rows"] == {"input": len(t_s), "compared": len(t_s), "truth": len(t_s)}
    p3x = acc["bodies"][2]["x_mm"]
    assert (p3x["mean"], p3x["mae"], p3x["max"], p3x["rmse"]) == pytest.approx((-2.0, 2.0, 2.0, 2.0), abs=1e-6)
    assert p3x["range"] == pytest.approx(np.ptp(truth[:, columns.index("p3_x_mm")]), abs=2e-6)
    j1y = acc["joints"][0]["theta_y_deg"]
    assert (j1y["mean"], j1y["mae"], j1y["max"]) == pytest.approx((0.25, 0.25, 0.25), abs=1e-6)
    gyaw = acc["bodies"][-1]["yaw_deg"]
    assert (gyaw["mean"], gyaw["mae"], gyaw["max"]) == pytest.approx((0.5, 0.5, 0.5), abs=1e-6)
    true_yaw = truth[:, columns.index("g_yaw_deg")]
    assert 0 < gyaw["range"] < 180 and np.ptp(true_yaw) < 180  # no wrap in this motion: the plain max - min
    assert gyaw["range"] == pytest.approx(np.ptp(true_yaw), abs=1e-6)
    others = {key: v for key, v in all_errors(acc).items()
              if key not in {("p3", "x_mm"), ("p3", "distance_mm"), ("j1", "theta_y_deg"), ("g", "yaw_deg"),
                             ("g", "rotation_deg")}}
    assert max(others.values()) < 2e-6  # truth written with 6 decimals
    assert acc["summary"]["max_position_error_mm"] == {"value": pytest.approx(2.0, abs=1e-6), "body": "p3",
                                                       "quantity": "x_mm"}
    assert max(all_errors(r["hil"]).values()) < 1e-9  # the HIL side does not see the truth


def test_noisy_wt901_data_accuracy_matches_an_independent_computation(tmp_path, robot_file, robot):
    """Real-looking sensors (the WT901 profile): the report's accuracy numbers are the plain MAE/max/range."""
    from snakesense.sim.sensors import SensorNetwork, load_profile

    t_s, joint_deg = make_motion(robot, "random", SECONDS, 100.0, 5)
    recording = SensorNetwork(robot, load_profile(None), seed=5).simulate(t_s, joint_deg)
    tick_s, euler_deg = recording.to_angles_table(RATE_HZ)
    tick_s, euler_deg = np.asarray(tick_s), np.asarray(euler_deg)
    angles = tmp_path / "angles.csv"
    rows = np.column_stack([tick_s, euler_deg.reshape(len(tick_s), -1)])
    angles.write_text(",".join(angles_header(robot)) + "\n" + "\n".join(",".join("%.17g" % v for v in row)
                                                                         for row in rows) + "\n")
    true_at_ticks = np.stack([np.interp(tick_s, t_s, joint_deg[:, j, a]) for j in range(robot.modules)
                              for a in range(2)], axis=1).reshape(len(tick_s), robot.modules, 2)
    write_shape(tmp_path / "truth.csv", robot, truth_table(robot, tick_s, true_at_ticks))
    assert run_hil(robot_file, angles, tmp_path / "report", "--truth", tmp_path / "truth.csv") == 0
    r = load(tmp_path / "report")
    assert max(all_errors(r["hil"]).values()) < 1e-9  # noise or not, both sides read the same data
    estimate = robot.shape(euler_deg)
    truth = read_table(tmp_path / "truth.csv")
    columns = shape_columns(robot)
    for j in range(robot.modules):
        e = estimate.joint_deg[:, j, 0] - truth[:, columns.index(f"j{j + 1}_x_deg")]
        got = r["accuracy"]["joints"][j]["theta_x_deg"]
        assert got["mae"] == pytest.approx(np.abs(e).mean(), abs=1e-9)
        assert got["max"] == pytest.approx(np.abs(e).max(), abs=1e-9)
    e = estimate.g_xyz_mm[:, 2] - truth[:, columns.index("g_z_mm")]
    g = r["accuracy"]["bodies"][-1]["z_mm"]
    assert (g["mae"], g["max"], g["rmse"]) == pytest.approx(
        (np.abs(e).mean(), np.abs(e).max(), np.sqrt(np.mean(e ** 2))), abs=1e-9)
    assert g["range"] == pytest.approx(np.ptp(truth[:, columns.index("g_z_mm")]), abs=1e-9)
    assert r["accuracy"]["summary"]["max_joint_error_deg"]["value"] > 0.01  # the noise is visible


# ---- the report files ----

def json_keys(value, out=None):
    out = set() if out is None else out
    if isinstance(value, dict):
        for k, v in value.items():
            out.add(k)
            json_keys(v, out)
    elif isinstance(value, list):
        for v in value:
            json_keys(v, out)
    return out


@pytest.fixture(scope="module")
def full_report(tmp_path_factory):
    """One report with --truth, shared by the tests of the report's files."""
    tmp_path = tmp_path_factory.mktemp("full")
    robot_file = tmp_path / "robot.toml"
    robot_file.write_text(ROBOT_TOML)
    robot = Robot.from_toml(robot_file)
    t_s, joint_deg, world = true_motion(robot)
    angles = write_angles(tmp_path / "angles.csv", robot, t_s, world)
    write_shape(tmp_path / "truth.csv", robot, truth_table(robot, t_s, joint_deg))
    assert run_hil(robot_file, angles, tmp_path / "report", "--truth", tmp_path / "truth.csv") == 0
    return tmp_path / "report"


def test_report_json_keys_are_documented(full_report):
    r = load(full_report)
    assert r["schema"] == validate.SCHEMA
    for key in ("schema", "snakesense_version", "command", "robot", "inputs", "frames", "algorithm",
                "virtual_model", "hil", "accuracy", "figures"):
        assert key in r
    assert r["command"][:3] == ["snakesense", "validate", "hil"]
    docs = DOCS.read_text()
    documented = set(re.findall(r"`([a-z0-9_]+)`", docs))
    missing = sorted(json_keys(r) - documented)
    assert not missing, f"report.json keys not documented in docs/validation.md: {missing}"
    assert validate.SCHEMA in docs


def test_figures_are_valid_images(full_report):
    import matplotlib.image

    figures = load(full_report)["figures"]
    assert set(figures) == {"hil", "accuracy"}
    names = [name for group in figures.values() for name in group.values()]
    assert len(names) == 8
    for name in names:
        image = matplotlib.image.imread(full_report / name)
        assert image.shape[0] >= 400 and image.shape[1] >= 600, name
        assert float(np.std(image[..., :3])) > 0.01, name  # not a blank canvas
    assert sorted(p.name for p in full_report.iterdir()) == sorted(names + ["report.html", "report.json"])


def test_report_html_is_self_contained(full_report):
    page = (full_report / "report.html").read_text()
    r = load(full_report)
    assert not re.search(r"https?://", page)
    assert not re.search(r"<(script|link|iframe)\b", page)
    assert not re.search(r"""src\s*=\s*["'](?!data:)""", page)
    assert page.count("<table") == 1 + 2 * 3  # inputs, then joints/positions/orientations per comparison
    images = re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', page)
    files = [full_report / name for group in r["figures"].values() for name in group.values()]
    assert [base64.b64decode(i) for i in images] == [f.read_bytes() for f in files]
    # the tables carry the report's numbers
    p4x = r["hil"]["bodies"][3]["x_mm"]
    assert f"<td>{report_module._num(p4x['range'], 'range')}</td>" in page
    acc_j2 = r["accuracy"]["joints"][1]["theta_x_deg"]["max"]
    assert f"<td>{report_module._num(acc_j2)}</td>" in page


def test_envelope_keeps_peaks():
    t = np.linspace(0, 100, 1_000_001)
    y = np.sin(t) * 1e-3
    y[123457] = 5.0
    y[876543] = -7.0
    tt, yy = report_module.envelope(t, y, 4000)
    assert len(tt) <= 4000 and np.all(np.diff(tt) >= 0)
    assert yy.max() == 5.0 and yy.min() == -7.0


# ---- errors: exit 2, a clear message, nothing written ----

def test_errors_exit_2_and_write_nothing(tmp_path, robot_file, robot, capsys):
    t_s, joint_deg, world = true_motion(robot)
    angles = write_angles(tmp_path / "angles.csv", robot, t_s, world)
    report = tmp_path / "out" / "report"
    truth = truth_table(robot, t_s, joint_deg)

    def fails(input_path, *extra, expect):
        capsys.readouterr()
        assert run_hil(robot_file, input_path, report, *extra) == 2
        err = capsys.readouterr().err
        assert re.search(expect, err), err
        assert not report.exists()
        assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())

    fails(tmp_path / "nope.csv", expect=r"nope\.csv: angles file not found")
    fails(angles, "--truth", tmp_path / "nope.csv", expect=r"nope\.csv: --truth file not found")
    header = ",".join(shape_columns(robot, twist=False))
    body = format_csv_rows(truth, trim_first_column=True).decode().splitlines()
    bad = tmp_path / "bad.csv"
    cells = body[2].split(",")
    cells[7] = "abc"
    bad.write_text("\n".join([header, body[0], body[1], ",".join(cells)] + body[3:]) + "\n")
    fails(angles, "--truth", bad,
          expect=rf"bad\.csv:4: column '{shape_columns(robot)[7]}' \(column 8\): 'abc' is not a number")
    cells[7] = "nan"
    bad.write_text("\n".join([header, body[0], ",".join(cells)] + body[3:]) + "\n")
    fails(angles, "--shape", bad, expect=r"bad\.csv:3: column .*'nan' is not a finite number")
    bad.write_text("\n".join([header, body[0], body[1] + ",1"] + body[2:]) + "\n")
    fails(angles, "--truth", bad, expect=r"bad\.csv:3: the row has \d+ cells, the header \d+")
    bad.write_text(header.replace(",p2_y_mm", "") + "\n")
    fails(angles, "--truth", bad, expect=r"bad\.csv:1: missing column 'p2_y_mm'")
    bad.write_text(header + "\n")
    fails(angles, "--truth", bad, expect=r"bad\.csv: no data rows")
    bad.write_text("")
    fails(angles, "--shape", bad, expect=r"bad\.csv: empty --shape file")
    bad.write_text(header + ",j5_x_deg,j5_y_deg\n")
    fails(angles, "--truth", bad, expect=r"columns for 5 joints .* has 4 modules")
    later = truth.copy()
    later[:, 0] += 1000.0
    write_shape(bad, robot, later)
    fails(angles, "--truth", bad, expect=r"no frame has the same t_s in every file")
    dup = truth.copy()
    dup[3, 0] = dup[2, 0]
    write_shape(bad, robot, dup)
    fails(angles, "--truth", bad, expect=rf"bad\.csv: t_s {dup[2, 0]:g} appears 2 times")
    lines = angles.read_text().splitlines()
    lines[1] = lines[1].replace(",", ",x", 1)
    (tmp_path / "angles_bad.csv").write_text("\n".join(lines) + "\n")
    fails(tmp_path / "angles_bad.csv", expect=r"angles_bad\.csv:2: column 's0_roll_deg'")
    other = tmp_path / "other.toml"
    other.write_text(ROBOT_TOML.replace("modules = 4", "modules = 3").split("[[module]]")[0])
    capsys.readouterr()
    assert main(["validate", "hil", str(other), "--input", str(angles), "--report", str(report), "--quiet"]) == 2
    assert "5 sensors" in capsys.readouterr().err
    assert main(["validate", "hil", str(tmp_path / "none.toml"), "--input", str(angles), "--report", str(report),
                 "--quiet"]) == 2
    assert "none.toml" in capsys.readouterr().err
    other.write_text(ROBOT_TOML.replace("d1_mm = 30.0", "d1_mm = -1"))
    assert main(["validate", "hil", str(other), "--input", str(angles), "--report", str(report), "--quiet"]) == 2
    assert "d1_mm" in capsys.readouterr().err
    assert not report.exists()


def test_report_target_rules(tmp_path, robot_file, robot, capsys, monkeypatch):
    t_s, _, world = true_motion(robot)
    angles = write_angles(tmp_path / "angles.csv", robot, t_s, world)
    a_file = tmp_path / "file.txt"
    a_file.write_text("keep")
    assert run_hil(robot_file, angles, a_file) == 2
    assert "is not a directory" in capsys.readouterr().err and a_file.read_text() == "keep"
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "mine.txt").write_text("keep")
    assert run_hil(robot_file, angles, busy) == 2
    assert "holds 'mine.txt', which is not part of a report" in capsys.readouterr().err
    assert [p.name for p in busy.iterdir()] == ["mine.txt"]
    inner = tmp_path / "inner"
    inner.mkdir()
    (inner / "angles.csv").write_bytes(angles.read_bytes())
    assert run_hil(robot_file, inner / "angles.csv", inner) == 2
    assert "is inside --report" in capsys.readouterr().err
    assert [p.name for p in inner.iterdir()] == ["angles.csv"]
    (tmp_path / "empty").mkdir()
    assert run_hil(robot_file, angles, tmp_path / "empty") == 0

    # a previous report is replaced as a whole; a failure while writing leaves it as it was
    report = tmp_path / "deep" / "er" / "report"
    assert run_hil(robot_file, angles, report) == 0
    first = (report / "report.json").read_text()
    (report / "accuracy_g.png").write_bytes(b"a figure of an earlier run with --truth")
    assert run_hil(robot_file, angles, report) == 0
    assert not (report / "accuracy_g.png").exists() and (report / "report.json").read_text() == first

    def broken(*args, **kwargs):
        raise OSError(28, "No space left on device", "fig.png")

    monkeypatch.setattr(report_module, "write_figures", broken)
    before = {p.name: p.read_bytes() for p in report.iterdir()}
    assert run_hil(robot_file, angles, report) == 2
    assert "No space left on device" in capsys.readouterr().err
    assert {p.name: p.read_bytes() for p in report.iterdir()} == before
    assert sorted(p.name for p in report.parent.iterdir()) == ["report"]  # no temporary directories left


def test_command_line_help_and_usage(capsys):
    with pytest.raises(SystemExit) as e:
        main(["validate", "hil", "--help"])
    assert e.value.code == 0
    text = capsys.readouterr().out
    for word in ("--input", "--truth", "--shape", "--report", "--check", "report.json", "Figs. 8-11"):
        assert word in text
    with pytest.raises(SystemExit) as e:
        main(["validate", "hil", "robot.toml", "--report", "x"])  # no --input
    assert e.value.code == 2
    with pytest.raises(SystemExit) as e:
        main(["validate"])
    assert e.value.code == 2


# ---- orientation errors: rotation angle, wrapping, ranges ----

def test_wrap_deg_is_half_open_at_minus_180_and_exact_for_small_differences():
    from snakesense.model.rotations import wrap_deg

    d = np.array([180.0, -180.0, 540.0, -540.0, 190.0, -190.0, 359.5, -359.5, 0.0, 1e-14, -3e-15, 179.999])
    want = np.array([180.0, 180.0, 180.0, 180.0, -170.0, 170.0, -0.5, 0.5, 0.0, 1e-14, -3e-15, 179.999])
    got = wrap_deg(d)
    assert np.all((got > -180.0) & (got <= 180.0))
    assert got[:2].tolist() == [180.0, 180.0]
    assert got[8:].tolist() == want[8:].tolist()  # exactly: rounding errors of 1e-14 are not quantised
    assert got == pytest.approx(want, abs=1e-12)
    assert validate.wrap_deg is wrap_deg


def test_angle_range_is_the_shortest_arc_holding_every_value():
    assert validate.angle_range_deg(np.array([170.0, 175.0, -175.0, -170.0])) == pytest.approx(20.0)
    assert validate.angle_range_deg(np.array([-30.0, 10.0, 45.0])) == pytest.approx(75.0)
    assert validate.angle_range_deg(np.array([12.5, 12.5])) == 0.0
    turning = np.linspace(-180.0, 605.7, 5000)          # an unwrapped roll that turned 785.7 deg
    wrapped = validate.wrap_deg(turning)
    assert np.ptp(np.unwrap(wrapped, period=360.0)) == pytest.approx(785.7)  # what version 1 reported
    assert 359.0 < validate.angle_range_deg(wrapped) <= 360.0


def gimbal_series(label, pitch_deg, twist_deg):
    """One body at pitch ``pitch_deg`` whose orientation is turned by ``twist_deg`` about its own z axis."""
    from snakesense.model.rotations import euler_deg_from_matrix, matrix_from_euler_deg

    frames = len(pitch_deg)
    base = matrix_from_euler_deg(np.stack([np.full(frames, 10.0), pitch_deg, np.full(frames, -40.0)], axis=-1))
    turn = matrix_from_euler_deg(np.stack([np.zeros(frames), np.zeros(frames), twist_deg], axis=-1))
    m = (base @ turn)[:, None].repeat(2, axis=1)  # P1 and G
    return validate.Series(label, np.zeros((frames, 1, 2)), np.zeros((frames, 2, 3)), euler_deg_from_matrix(m), m)


def test_headline_is_the_rotation_angle_not_a_gimbal_lock_euler_artefact():
    t_s = np.arange(50) / 50.0
    pitch = np.linspace(60.0, 89.8, 50)                 # towards gimbal lock
    truth = gimbal_series("truth", pitch, np.zeros(50))
    estimate = gimbal_series("estimate", pitch, np.full(50, 2.0))   # 2 deg off, everywhere
    c = validate.compare(estimate, truth, t_s, 1)
    s = c["summary"]
    assert s["max_rotation_error_deg"]["value"] == pytest.approx(2.0, abs=1e-9)
    assert s["max_euler_error_deg"]["value"] > 20.0     # roll and yaw of a 2 deg turn near pitch 90
    assert s["max_euler_error_deg"]["reference_pitch_deg"] == pytest.approx(89.8, abs=1e-6)
    line = validate.summary_lines({"accuracy": c})[0]
    assert "max orientation error 2 deg (P1, rotation angle)" in line, line
    assert f"{s['max_euler_error_deg']['value']:.3g}" not in line
    page = report_module._summary(c)
    assert "largest orientation error: <b>2 deg</b> on P1" in page and "near gimbal lock" in page


# ---- the figures answer their questions ----

def wrapping_series(label, frames, turn_deg):
    """One platform (and G) whose yaw turns through +-180 deg, turned by ``turn_deg`` about its own x axis."""
    from snakesense.model.rotations import euler_deg_from_matrix, matrix_from_euler_deg

    yaw = validate.wrap_deg(np.linspace(120.0, 260.0, frames))
    base = matrix_from_euler_deg(np.stack([np.full(frames, 5.0), np.full(frames, 20.0), yaw], axis=-1))
    m = (base @ matrix_from_euler_deg(np.array([turn_deg, 0.0, 0.0])))[:, None].repeat(2, axis=1)
    joint = np.stack([np.linspace(-10, 10, frames), np.full(frames, 3.0 + turn_deg)], axis=-1)[:, None]
    xyz = np.stack([np.zeros(frames), np.zeros(frames), np.full(frames, 50.0 + turn_deg)], axis=-1)[:, None]
    return validate.Series(label, joint, xyz.repeat(2, axis=1), euler_deg_from_matrix(m), m)


@pytest.mark.parametrize("turn_deg", [1e-12, 0.5])   # HIL-sized and accuracy-sized differences
def test_figures_show_both_curves_wrapped_angles_log_errors_and_the_rotation_angle(turn_deg):
    import matplotlib.pyplot as plt

    frames = 900
    t_s = np.arange(frames) / 100.0
    ref, subject = wrapping_series("virtual model", frames, 0.0), wrapping_series("snakesense", frames, turn_deg)
    c = validate.compare(subject, ref, t_s, 1)
    c["agreement"] = validate.agreement(c, 1e-6, 1e-6)
    fig = report_module.make_figure("orientations", "hil", t_s, subject, ref, c)
    try:
        axes = {ax.get_label(): ax for ax in fig.axes}
        # row 1: no line jumps across the plot where the yaw wraps; reference thick and pale under a thin line
        yaw = axes["signal:yaw_deg"]
        assert len(yaw.lines) == 2
        for line in yaw.lines:
            y = np.asarray(line.get_ydata(), dtype=float)
            steps = np.abs(np.diff(y))
            assert np.nanmax(steps) < 10.0, "a wrap streak from +180 to -180"
            assert np.isnan(y).any()  # the line is broken where the yaw wraps
        ref_line, subject_line = yaw.lines
        assert ref_line.get_linewidth() >= 3 * subject_line.get_linewidth()
        assert ref_line.get_alpha() < 0.5 and ref_line.get_zorder() < subject_line.get_zorder()
        # row 2: errors on a log scale; the rotation angle beside roll, pitch, yaw
        for key in ("roll_deg", "pitch_deg", "yaw_deg", "rotation_deg"):
            assert axes[f"error:{key}"].get_yscale() == "log", key
        rotation = np.asarray(axes["error:rotation_deg"].lines[0].get_ydata(), dtype=float)
        # independently: the angle of ref^T subject from its trace
        rt = np.einsum("tji,tjk->tik", ref.p0_from_body[:, 0], subject.p0_from_body[:, 0])
        angle = np.degrees(np.arccos(np.clip((np.trace(rt, axis1=1, axis2=2) - 1) / 2, -1, 1)))
        assert np.nanmax(rotation) == pytest.approx(turn_deg, rel=1e-3 if turn_deg > 1e-6 else 0.5)
        if turn_deg > 1e-6:
            assert np.nanmax(rotation) == pytest.approx(angle.max(), rel=1e-6)
        lo, hi = axes["error:rotation_deg"].get_ylim()
        assert lo < np.nanmin(rotation) and np.nanmax(rotation) < hi and hi / lo >= 100
        # row 3: MAE and max bars of report.json's numbers, and the --check tolerance
        bars = axes["bars:rotation_deg"]
        heights = [p.get_height() for p in bars.patches]
        assert heights == pytest.approx([c["bodies"][0]["rotation_deg"]["mae"], c["bodies"][1]["rotation_deg"]["mae"],
                                         c["bodies"][0]["rotation_deg"]["max"], c["bodies"][1]["rotation_deg"]["max"]])
        assert any(np.allclose(line.get_ydata(), 1e-6) for line in bars.lines)
    finally:
        plt.close(fig)


def test_figures_draw_at_most_five_curves_over_time_and_every_joint_in_the_bars():
    import matplotlib.pyplot as plt

    robot = Robot(20, 20.0, 20.0, joint_limit_deg=40.0)
    t_s, joint_deg = make_motion(robot, "random", 2.0, 50.0, 1)
    truth = robot.forward(joint_deg)
    estimate = robot.forward(joint_deg + 0.2)
    series = [validate.Series(label, s.joint_deg.copy(), s.xyz_mm.copy(), s.rpy_deg.copy(), s.p0_from_body.copy())
              for label, s in (("estimate", estimate), ("truth", truth))]
    c = validate.compare(*series, np.asarray(t_s), robot.modules)
    fig = report_module.make_figure("joints", "accuracy", np.asarray(t_s), *series, c)
    try:
        axes = {ax.get_label(): ax for ax in fig.axes}
        assert len(axes["signal:theta_x_deg"].lines) == 2 * 5
        assert len(axes["error:theta_x_deg"].lines) == 5
        assert len(axes["bars:theta_x_deg"].patches) == 2 * 20
        assert [t.get_text() for t in axes["bars:theta_x_deg"].get_xticklabels()] == [str(j) for j in range(1, 21)]
        assert "joint 1, joint 6, joint 11, joint 15, joint 20 of the 20 joints" in fig._suptitle.get_text()
    finally:
        plt.close(fig)
