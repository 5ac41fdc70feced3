"""``snakesense validate tracker`` and the simulated Patriot: time alignment, registration, metrics against
ground truth, gaps, drift, the report and the command line (snakesense.validate.tracker, snakesense.sim.tracker)."""

import base64
import json
import re
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from snakesense import Robot
from snakesense.cli import main
from snakesense.io.tracker import read_tracker
from snakesense.sim.simulate import simulate, write_angles
from snakesense.sim.tracker import load_tracker_profile, simulate_tracker, write_tracker
from snakesense.validate import hil
from snakesense.validate.tracker import (METRIC_KEYS, REPORT_FILES, align_and_register, metrics, robot_g,
                                         validate_tracker)

ROBOT_TOML = """\
name = "tracker-n4"
modules = 4
d1_mm = 33.0
d2_mm = 33.0
joint_order = "yx"
joint_limit_deg = 30.0
[tool]
xyz_mm = [0, 0, 15]
rpy_deg = [0, 0, 0]
"""
NOISE_FREE = "position_noise_mm = 0.0\nangle_noise_deg = 0.0\n"
LATENCY_S = 0.037


class Case:
    """A simulated recording (WT901 network, fixed seed) and its Patriot file."""

    def __init__(self, directory: Path, profile_text: str = "", seconds: float = 30.0, seed: int = 1, **sim_options):
        directory.mkdir(parents=True, exist_ok=True)
        self.dir = directory
        self.robot_path = directory / "robot.toml"
        self.robot_path.write_text(ROBOT_TOML)
        self.robot = Robot.from_toml(self.robot_path)
        self.sim = simulate(self.robot, motion=sim_options.pop("motion", "arbitrary"), seconds=seconds, seed=seed,
                            **sim_options)
        self.t_s, self.euler = self.sim.angles_table(100.0)
        self.angles = directory / "angles.csv"
        write_angles(self.angles, self.robot, self.t_s, self.euler)
        profile = directory / "patriot.toml"
        profile.write_text(profile_text)
        self.model = load_tracker_profile(profile)
        self.record = simulate_tracker(self.sim, self.model)
        self.patriot = directory / "patriot.txt"
        write_tracker(self.patriot, self.record, self.model)

    def lag_s(self) -> float:
        """How late the ANGLES.csv rows are on the truth: the mean age of the sensor samples they hold."""
        rec, ages = self.sim.recording, []
        for i in range(self.robot.sensor_count):
            present = rec.present[:, i]
            arrival, sample = rec.arrival_t_s[present, i], rec.sample_t_s[present, i]
            ages.append(self.t_s - sample[np.searchsorted(arrival, self.t_s, side="right") - 1])
        return float(np.mean(ages))

    def truth_errors(self, t_s: np.ndarray) -> np.ndarray:
        """(T, 6) the estimate's errors of G against the truth at the rows t_s: x, y, z mm, roll, pitch, yaw deg.
        The truth is taken lag_s() earlier: a constant delay is the clocks' business, not the pose's."""
        rows = np.searchsorted(self.t_s, t_s - 1e-6)  # ANGLES.csv keeps 6 decimals of t_s
        assert np.allclose(self.t_s[rows], t_s, rtol=0, atol=1e-6)
        est = hil.run_algorithm(self.robot, self.euler[rows], "euler")
        fk = self.sim.network.virtual.forward(self.sim.motion.joint_deg(t_s - self.lag_s()))
        return np.concatenate([est.xyz_mm[:, -1] - fk["xyz_mm"][:, -1],
                               hil.wrap_deg(est.rpy_deg[:, -1] - fk["rpy_deg"][:, -1])], axis=1)

    def validate(self, **options):
        g, _ = robot_g(self.robot, input_path=str(self.angles))
        rec = read_tracker(self.patriot, "patriot", units=self.model.units, rate_hz=options.pop("rate_hz", None))
        fit, alignment, comp = align_and_register(g, rec, **options)
        return fit, alignment, comp, metrics(comp)


def rotation_deg(a, b):
    return float(np.degrees(np.linalg.norm(Rotation.from_matrix(a[:3, :3].T @ b[:3, :3]).as_rotvec())))


def assert_registration(fit, model, mm=0.5, deg=0.2):
    for key in ("tracker_from_base", "probe_from_g"):
        got, true = getattr(fit, key), getattr(model, key)
        assert np.linalg.norm(got[:3, 3] - true[:3, 3]) < mm, key
        assert rotation_deg(got, true) < deg, key


@pytest.fixture(scope="module")
def main_case(tmp_path_factory):
    """The issue's scenario: 37 ms latency, the source 300 mm from P0 and turned 30 deg, a 20 mm probe offset
    (the shipped Patriot profile), the datasheet noise, run through the command line."""
    case = Case(tmp_path_factory.mktemp("main"), seconds=40.0)
    assert case.model.latency_ms == 37.0 and case.model.probe_from_g[2, 3] == -20.0
    assert np.isclose(np.linalg.norm(case.model.tracker_from_base[:3, 3]), 300.0, atol=1e-3)
    assert np.isclose(rotation_deg(np.eye(4), case.model.tracker_from_base), 30.0)
    report = case.dir / "report"
    code = main(["validate", "tracker", str(case.robot_path), "--input", str(case.angles), "--tracker",
                 str(case.patriot), "--format", "patriot", "--units", "cm", "--report", str(report), "--quiet"])
    assert code == 0
    return case, report, json.loads((report / "report.json").read_text())


def test_latency_and_registration_are_recovered(main_case):
    case, _, result = main_case
    lag = case.lag_s()
    assert 0.004 < lag < 0.009  # the rows hold samples about half a period (5 ms) + 1.2 ms old
    assert abs(result["time_offset_s"] - (LATENCY_S - lag)) < 0.005
    assert result["clock_drift_ppm"] is None  # 40 s: no drift estimated
    reg = result["registration"]
    for key in ("tracker_from_base", "probe_from_g"):
        true = getattr(case.model, key)
        got = np.eye(4)
        got[:3, :3] = Rotation.from_euler("ZYX", reg[key]["rpy_deg"][::-1], degrees=True).as_matrix()
        got[:3, 3] = reg[key]["xyz_mm"]
        assert np.linalg.norm(got[:3, 3] - true[:3, 3]) < 0.5, key
        assert rotation_deg(got, true) < 0.2, key
    assert reg["estimated"] and reg["conditioning"]["weakest_sensitivity"] > 0.1
    assert result["warnings"] == []


def test_metrics_against_ground_truth_with_tracker_noise(main_case):
    """With the Patriot's noise the reported error is snakesense's error and the tracker's together:
    per position axis RMSE^2 exceeds the truth's by at most twice the noise's variance, and the MAE is
    within 5% of the truth's where snakesense's error is well above the tracker's noise."""
    case, _, result = main_case
    fit, _, comp, _ = case.validate()
    assert np.isclose(fit.offset_s, result["time_offset_s"], atol=1e-9)
    truth = case.truth_errors(comp.t_s)
    for a, key in enumerate(METRIC_KEYS):
        m = result["metrics"][key]
        rmse_truth = float(np.sqrt(np.mean(truth[:, a] ** 2)))
        if key.endswith("_mm"):
            assert 0.0 <= m["rmse"] ** 2 - rmse_truth ** 2 < 2 * case.model.position_noise_mm ** 2, key
        else:
            assert m["mae"] == pytest.approx(np.mean(np.abs(truth[:, a])), rel=0.05), key
    assert result["metrics"]["g_x_mm"]["mae"] == pytest.approx(np.mean(np.abs(truth[:, 0])), rel=0.05)
    assert result["metrics"]["g_y_mm"]["mae"] == pytest.approx(np.mean(np.abs(truth[:, 1])), rel=0.05)
    ranges = np.ptp(comp.tracker_xyz, axis=0)
    assert [result["metrics"][k]["range"] for k in METRIC_KEYS[:3]] == pytest.approx(ranges)


def test_metrics_equal_ground_truth_with_an_exact_tracker(tmp_path):
    case = Case(tmp_path, NOISE_FREE, seconds=30.0, seed=2)
    fit, _, comp, m = case.validate()
    assert_registration(fit, case.model)
    truth = case.truth_errors(comp.t_s)
    for a, key in enumerate(METRIC_KEYS):
        assert m[key]["mae"] == pytest.approx(np.mean(np.abs(truth[:, a])), rel=0.05), key
        assert m[key]["rmse"] == pytest.approx(np.sqrt(np.mean(truth[:, a] ** 2)), rel=0.05), key


def test_dropouts_do_not_bias_the_metrics(tmp_path):
    starts = (3.0, 7.2, 11.0, 15.5, 20.0, 24.0)
    gaps = "".join(f"[[dropout]]\nstart_s = {s}\nduration_s = 0.5\n" for s in starts)
    case = Case(tmp_path, NOISE_FREE + gaps, seconds=30.0, seed=3)
    rec = read_tracker(case.patriot, "patriot", units="cm")
    assert rec.frame_gaps == 6 * 30  # 0.5 s at 60 Hz, six times
    fit, alignment, comp, m = case.validate()
    assert len(alignment["gaps"]) == 6
    assert_registration(fit, case.model)
    assert abs(fit.offset_s - (LATENCY_S - case.lag_s())) < 0.005
    true_start = np.array(starts)  # no compared row within 0.1 s of a gap (on the true clock)
    t_true = comp.t_s - case.lag_s()
    assert not np.any((t_true[:, None] > true_start - 0.08) & (t_true[:, None] < true_start + 0.58))
    truth = case.truth_errors(comp.t_s)
    for a, key in enumerate(METRIC_KEYS):
        assert m[key]["mae"] == pytest.approx(np.mean(np.abs(truth[:, a])), rel=0.05), key


def test_drift_and_an_unrelated_clock_on_a_long_recording(tmp_path):
    case = Case(tmp_path, NOISE_FREE + "clock_offset_s = 12.3\nclock_drift_ppm = 150.0\n", seconds=130.0, seed=4)
    fit, alignment, _, _ = case.validate()
    assert alignment["drift_estimated"] and len(alignment["windows"]) >= 3
    assert fit.drift_ppm == pytest.approx(150.0, abs=15.0)
    expected = 12.3 + LATENCY_S + 150e-6 * (fit.t_ref_s - case.lag_s()) - case.lag_s()
    assert abs(fit.offset_s - expected) < 0.005
    assert_registration(fit, case.model)


def test_records_without_timestamps_use_the_rate(tmp_path):
    case = Case(tmp_path, "timestamps = false\nframe_count = false\n", seconds=25.0, seed=5)
    assert len(case.patriot.read_text().splitlines()[1].split()) == 7
    fit, _, _, _ = case.validate(rate_hz=60.0)
    # record k is stamped k / 60 s; it holds the pose at true_t_s[0] + k / 60
    assert abs(fit.offset_s - (-case.record.true_t_s[0] - case.lag_s())) < 0.005
    assert_registration(fit, case.model)


def test_a_wrong_tool_offset_is_absorbed_by_the_registration(tmp_path):
    """docs/validation.md: registration cannot see a wrong [tool] offset; probe_from_g takes it up."""
    case = Case(tmp_path, NOISE_FREE, seconds=25.0, seed=6)
    right = case.validate()
    wrong_path = tmp_path / "wrong_tool.toml"
    wrong_path.write_text(ROBOT_TOML.replace("xyz_mm = [0, 0, 15]", "xyz_mm = [5, 0, 25]"))
    g, _ = robot_g(Robot.from_toml(wrong_path), input_path=str(case.angles))
    fit, _, comp = align_and_register(g, read_tracker(case.patriot, "patriot", units="cm"))
    m = metrics(comp)
    for key in METRIC_KEYS[3:]:  # the orientation of Pn and of G does not depend on the tool's translation
        assert m[key]["mae"] == pytest.approx(right[3][key]["mae"], rel=0.02), key
    for key in METRIC_KEYS[:3]:  # the point named by the wrong tool is 11 mm from G, yet no such error shows
        assert m[key]["mae"] < 2.0 * right[3][key]["mae"] < 2.0, key
    # G_wrong = G_true . T (T: the tool's error, [5, 0, 10] mm), so probe_from_g = the true one . T
    np.testing.assert_allclose(fit.probe_from_g[:3, 3] - case.model.probe_from_g[:3, 3], [5.0, 0.0, 10.0], atol=0.3)


def test_too_little_motion_is_warned_about(tmp_path):
    t = np.arange(0.0, 20.0001, 0.01)
    columns = ",".join(f"j{j}_{a}_deg" for j in range(1, 5) for a in "xy")
    rows = [f"{v:.3f}," + ",".join(["%.6f" % (3.0 * np.sin(2 * np.pi * 0.3 * v))] + ["0"] * 7) for v in t]
    motion = tmp_path / "one_axis.csv"
    motion.write_text(f"t_s,{columns}\n" + "\n".join(rows) + "\n")
    case = Case(tmp_path, NOISE_FREE, seconds=None, seed=7, motion="csv", motion_csv=motion)
    result = validate_tracker(str(case.robot_path), str(case.patriot), "patriot", str(tmp_path / "report"),
                              input_path=str(case.angles), units="cm")
    assert result["registration"]["conditioning"]["weakest_sensitivity"] < 0.01
    assert any("too small to determine the registration" in w for w in result["warnings"])
    assert any("hardly determined" in w for w in result["warnings"])


def test_given_registration_and_time_offset(main_case, tmp_path):
    case, _, result = main_case
    reg = tmp_path / "measured.toml"
    lines = []
    for key in ("tracker_from_base", "probe_from_g"):
        m = getattr(case.model, key)
        rpy = Rotation.from_matrix(m[:3, :3]).as_euler("ZYX", degrees=True)[::-1]
        lines += [f"[{key}]", f"xyz_mm = [{', '.join(repr(float(v)) for v in m[:3, 3])}]",
                  f"rpy_deg = [{', '.join(repr(float(v)) for v in rpy)}]"]
    reg.write_text("\n".join(lines) + "\n")
    out = validate_tracker(str(case.robot_path), str(case.patriot), "patriot", str(tmp_path / "r1"),
                           input_path=str(case.angles), units="cm", registration_path=str(reg))
    assert not out["registration"]["estimated"] and out["registration"]["conditioning"] is None
    np.testing.assert_allclose(out["registration"]["probe_from_g"]["xyz_mm"], [0, 0, -20], atol=1e-9)
    assert abs(out["time_offset_s"] - result["time_offset_s"]) < 0.002  # the offset is still fitted
    both = validate_tracker(str(case.robot_path), str(case.patriot), "patriot", str(tmp_path / "r2"),
                            input_path=str(case.angles), units="cm", registration_path=str(reg), time_offset_s=0.031)
    assert both["time_offset_s"] == 0.031 and both["time_alignment"]["method"].startswith("given")
    for key in METRIC_KEYS:  # measured values and the fit see the same errors
        assert both["metrics"][key]["mae"] == pytest.approx(result["metrics"][key]["mae"], rel=0.1), key


def test_shape_csv_gives_the_same_report(main_case, tmp_path):
    case, _, result = main_case
    shape = tmp_path / "shape.csv"
    assert main(["shape", str(case.robot_path), str(case.angles), "-o", str(shape), "--quiet"]) == 0
    out = validate_tracker(str(case.robot_path), str(case.patriot), "patriot", str(tmp_path / "r"),
                           shape_path=str(shape), units="cm")
    assert out["inputs"]["snakesense"]["source"] == "shape_csv"
    for key in METRIC_KEYS:
        assert out["metrics"][key]["mae"] == pytest.approx(result["metrics"][key]["mae"], rel=1e-3, abs=1e-5), key


def test_report_files_json_and_html(main_case):
    case, report, result = main_case
    assert sorted(p.name for p in report.iterdir()) == sorted(REPORT_FILES)
    assert result["schema"] == "snakesense-validate-tracker/1"
    for key in METRIC_KEYS:
        assert set(result["metrics"][key]) >= {"mae", "rmse", "max", "range"}
    for key in ("tracker_from_base", "probe_from_g"):
        assert set(result["registration"][key]) == {"xyz_mm", "rpy_deg"}
    assert set(result["registration"]["residual"]) >= {"position_rms_mm", "rotation_rms_deg"}
    page = (report / "report.html").read_text()
    assert not re.search(r"(src|href)=\"(http|//)", page) and "<script" not in page
    embedded = re.findall(r'src="data:image/png;base64,([^"]+)"', page)
    assert sorted(base64.b64decode(e) for e in embedded) == sorted((report / n).read_bytes() for n in
                                                                  result["figures"].values())
    assert "The MAE obtained for G<sub>x</sub>" in page and "at a range of" in page


def test_every_report_key_is_documented(main_case):
    _, _, result = main_case
    doc = (Path(__file__).resolve().parents[1] / "docs" / "validation.md").read_text()
    section = doc[doc.index("## Validation against an external tracker"):]
    keys = set(result) | set(result["registration"]) | set(result["time_alignment"]) | set(result["frames"])
    keys |= set(result["registration"]["conditioning"]) | set(result["inputs"]["tracker"])
    missing = sorted(k for k in keys if f"`{k}`" not in section)
    assert not missing, missing


def test_bad_input_exits_2_and_writes_nothing(main_case, tmp_path, capsys):
    case, _, _ = main_case
    broken = tmp_path / "broken.txt"
    lines = case.patriot.read_text().splitlines()
    broken.write_text("\n".join(lines[:50] + [lines[50][:25]] + lines[51:]) + "\n")
    report = tmp_path / "report"
    base = ["validate", "tracker", str(case.robot_path), "--input", str(case.angles), "--report", str(report)]
    assert main(base + ["--tracker", str(broken), "--format", "patriot", "--units", "cm"]) == 2
    assert re.search(r"broken\.txt:51: \d fields, but the records before have 9", capsys.readouterr().err)
    assert main(base + ["--tracker", str(case.patriot), "--format", "patriot"]) == 2
    assert "--units in or --units cm" in capsys.readouterr().err
    assert main(base + ["--tracker", str(case.patriot), "--format", "patriot", "--units", "cm", "--calibration",
                        str(case.robot_path)]) == 2
    assert "unknown key 'name'" in capsys.readouterr().err  # a robot file is not a calibration file
    assert main(base + ["--tracker", str(case.patriot), "--format", "patriot", "--units", "cm", "--estimator",
                        "kalman"]) == 2
    assert "unknown estimator 'kalman'" in capsys.readouterr().err
    assert not report.exists() and not list(tmp_path.glob(".report*"))


def test_simulate_writes_the_tracker_file_reproducibly(tmp_path, capsys):
    robot = tmp_path / "robot.toml"
    robot.write_text(ROBOT_TOML)
    args = ["simulate", str(robot), "--seconds", "5", "--motion", "arbitrary", "--seed", "3", "--quiet"]
    assert main(args + ["--tracker", str(tmp_path / "a.txt")]) == 0
    assert main(args + ["-o", str(tmp_path / "angles.csv"), "--tracker", str(tmp_path / "b.txt")]) == 0
    assert (tmp_path / "a.txt").read_bytes() == (tmp_path / "b.txt").read_bytes()  # its own random stream
    rec = read_tracker(tmp_path / "a.txt", "patriot", units="cm")
    assert len(rec) == 300 and np.allclose(np.diff(rec.t_s), 1 / 60, atol=1.1e-3)
    bad = tmp_path / "bad.toml"
    bad.write_text("latency_ms = -1\nwhatever = 2\n")
    assert main(args + ["-o", str(tmp_path / "c.csv"), "--tracker", str(tmp_path / "c.txt"), "--tracker-profile",
                        str(bad)]) == 2
    assert "unknown key 'whatever'" in capsys.readouterr().err
    assert not (tmp_path / "c.csv").exists() and not (tmp_path / "c.txt").exists()


def test_an_estimator_gets_one_frame_per_row(tmp_path):
    """--estimator other than direct runs the registry's estimator frame by frame: checked with direct itself."""
    from snakesense.validate.tracker import _estimate_rows

    robot_path = tmp_path / "robot.toml"
    robot_path.write_text(ROBOT_TOML)
    robot = Robot.from_toml(robot_path)
    sim = simulate(robot, motion="random", seconds=2.0, seed=8)
    t_s, euler = sim.angles_table(100.0)
    batch = hil.run_algorithm(robot, euler, "euler")
    rows = _estimate_rows(robot, t_s, euler, "euler", "direct")
    np.testing.assert_allclose(rows.xyz_mm, batch.xyz_mm, atol=1e-12)
    np.testing.assert_allclose(rows.p0_from_body, batch.p0_from_body, atol=1e-12)


def test_a_calibration_file_is_applied_to_the_estimate(main_case, tmp_path):
    """--calibration turns the sensors' mountings before the estimate, as in `shape`."""
    from snakesense.calibration import write_calibration
    from snakesense.model.calibration import Calibration, SensorCalibration

    case, _, _ = main_case
    robot = Robot.from_toml(case.robot_path)
    reports = {}
    for name, last_deg in (("square", 0.0), ("turned", 3.0)):
        sensors = tuple(SensorCalibration(platform=p, rpy_deg=(0.0, last_deg if p == robot.modules else 0.0, 0.0))
                        for p in range(robot.sensor_count))
        cal = Calibration(robot=robot.name, modules=robot.modules, joint_order=robot.joint_order, method="reference",
                          sensors=sensors)
        write_calibration(cal, tmp_path / f"{name}.toml")
        reports[name] = validate_tracker(str(case.robot_path), str(case.patriot), "patriot", str(tmp_path / name),
                                         input_path=str(case.angles), units="cm",
                                         calibration_path=str(tmp_path / f"{name}.toml"))
    plain = validate_tracker(str(case.robot_path), str(case.patriot), "patriot", str(tmp_path / "plain"),
                             input_path=str(case.angles), units="cm")
    assert reports["square"]["metrics"] == plain["metrics"]
    assert reports["turned"]["metrics"] != plain["metrics"]
    assert reports["square"]["inputs"]["calibration"] == str(tmp_path / "square.toml")
