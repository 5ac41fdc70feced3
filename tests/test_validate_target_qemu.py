"""``snakesense validate hil --target qemu``: the algorithm on the emulated MCU (snakesense.validate.target_qemu,
snakesense.validate.hil; docs/validation.md, "The algorithm on the MCU").

Needs qemu-system-arm and the HIL firmware images of `make embedded` (build/embedded/arm): without them
these tests are skipped, saying what is missing, except with SNAKESENSE_HIL=required in the environment
(`make embedded HIL=required`, as in CI), where a missing piece fails them.
"""

from __future__ import annotations

import json
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from snakesense import Robot
from snakesense.cli import main
from snakesense.validate import hil as validate
from snakesense.validate import target_qemu
from test_simulate_cli import IDEAL_PROFILE  # perfect sensors
from test_validate import json_keys  # the report's keys, as test_validate checks the host's

ROOT = Path(__file__).resolve().parents[1]
PAPER_ROBOT = ROOT / "examples" / "paper_hil" / "robot.toml"
FLOAT_IMAGE = target_qemu.default_image("float")
MAX8_IMAGE = target_qemu.IMAGE_DIR / "hil_firmware_float_O2_max8.elf"
LIMIT_MM, LIMIT_DEG = 0.01, 0.01  # issue 13, noise-free n = 20: position MAE <= 0.01 mm, orientation MAE <= 0.01 deg
N20_ROBOT = ROOT / "testdata" / "cases" / "n20_yx" / "robot.toml"  # 20 modules, 840 mm of chain and tool


def need(*images: Path, qemu: bool = True) -> None:
    """Skip (fail with SNAKESENSE_HIL=required) unless qemu-system-arm and the images are there."""
    missing = []
    if qemu and shutil.which(target_qemu.QEMU) is None:
        missing.append(f"{target_qemu.QEMU} (apt-get install qemu-system-arm)")
    missing += [f"{image} (make embedded)" for image in images if not image.is_file()]
    if missing:
        message = "the QEMU HIL target needs " + " and ".join(missing)
        if os.environ.get("SNAKESENSE_HIL") == "required":
            pytest.fail(message + "; SNAKESENSE_HIL=required")
        pytest.skip(message)


def hil(robot, angles, report, *extra) -> int:
    return main(["validate", "hil", str(robot), "--input", str(angles), "--report", str(report), "--quiet",
                 *map(str, extra)])


def load(report: Path) -> dict:
    return json.loads((report / "report.json").read_text())


def worst_mae(comparison: dict, quantities: tuple[str, ...]) -> float:
    return max(body[q]["mae"] for body in comparison["bodies"] for q in quantities)


POSITION, ORIENTATION = ("x_mm", "y_mm", "z_mm"), ("roll_deg", "pitch_deg", "yaw_deg")


@pytest.fixture(scope="module")
def paper_recording(tmp_path_factory):
    """5 s of the paper's n = 4 prototype read by WT901s (noisy), with the truth."""
    tmp = tmp_path_factory.mktemp("paper")
    assert main(["simulate", str(PAPER_ROBOT), "--motion", "arbitrary", "--seconds", "5", "--rate", "100", "--seed",
                 "1", "-o", str(tmp / "angles.csv"), "--truth", str(tmp / "truth.csv"), "--quiet"]) == 0
    return tmp


@pytest.fixture(scope="module")
def n20_recording(tmp_path_factory):
    """10 s of a 20-module robot read by perfect sensors, with the truth."""
    tmp = tmp_path_factory.mktemp("n20")
    (tmp / "ideal.toml").write_text(IDEAL_PROFILE)
    assert main(["simulate", str(N20_ROBOT), "--motion", "random", "--seconds", "10", "--rate", "100",
                 "--seed", "1", "--profile", str(tmp / "ideal.toml"), "-o", str(tmp / "angles.csv"), "--truth",
                 str(tmp / "truth.csv"), "--quiet"]) == 0
    return tmp


def test_the_paper_robot_on_the_target_end_to_end(paper_recording, tmp_path):
    need(FLOAT_IMAGE)
    rec = paper_recording
    angles, truth = rec / "angles.csv", rec / "truth.csv"
    assert hil(PAPER_ROBOT, angles, tmp_path / "q", "--truth", truth, "--target", "qemu", "--check") == 0
    assert hil(PAPER_ROBOT, angles, tmp_path / "h", "--truth", truth) == 0
    q, h = load(tmp_path / "q"), load(tmp_path / "h")

    a = q["algorithm"]
    assert a["source"] == "target" and a["target"] == "qemu-netduinoplus2 (STM32F405, Cortex-M4F)"
    assert a["precision"] == "float32" and a["estimator"] == "direct" and a["shape_csv"] == "shape.csv"
    assert a["image"] == str(FLOAT_IMAGE) and a["build"].startswith("snakesense float -O2")
    assert a["frames"] == q["frames"]["rows"]["compared"] == 500
    assert h["algorithm"]["target"] == "host" and h["algorithm"]["precision"] == "float64"
    assert "--target" in q["command"] and q["command"][q["command"].index("--target") + 1] == "qemu"

    documented = set(re.findall(r"`([a-z0-9_]+)`", (ROOT / "docs" / "validation.md").read_text()))
    assert not sorted(json_keys(q) - documented), "report.json keys not documented in docs/validation.md"

    # the same comparisons, figures and report as on the host
    assert q["figures"] == h["figures"]
    assert [sorted(b) for b in q["hil"]["bodies"]] == [sorted(b) for b in h["hil"]["bodies"]]
    assert sorted(q["hil"]["summary"]) == sorted(h["hil"]["summary"])
    assert q["hil"]["subject"] == "snakesense on the target (float32)"
    # float32: far from the host's 1e-13, well within the float target's defaults, and the tolerance says why
    agreement = q["hil"]["agreement"]
    tol_mm, tol_deg, basis = validate.target_tolerances(Robot.from_toml(PAPER_ROBOT), "float32")
    assert (agreement["tolerance_mm"], agreement["tolerance_deg"], agreement["tolerance_basis"]) == (tol_mm, tol_deg, basis)
    assert basis.startswith("default for float32") and agreement["within_tolerance"]
    s = q["hil"]["summary"]
    assert 1e-8 < s["max_position_error_mm"]["value"] < tol_mm / 4
    assert 1e-8 < s["max_rotation_error_deg"]["value"] < tol_deg / 4
    assert h["hil"]["summary"]["max_position_error_mm"]["value"] < 1e-11
    assert h["hil"]["agreement"]["tolerance_basis"] == "default for double precision"
    # against the truth the WT901's noise dominates, so both are about as accurate
    for quantities in (POSITION, ORIENTATION):
        assert worst_mae(q["accuracy"], quantities) == pytest.approx(worst_mae(h["accuracy"], quantities), rel=1e-3)

    # DIR/shape.csv is a SHAPE.csv of the target's output: it reads back with --shape
    shape_csv = tmp_path / "q" / "shape.csv"
    header = shape_csv.read_text().split("\n", 1)[0].split(",")
    assert header[-4:] == [f"j{j}_twist_deg" for j in range(1, 5)]
    assert hil(PAPER_ROBOT, angles, tmp_path / "s", "--shape", shape_csv) == 0
    s_back = load(tmp_path / "s")["hil"]["summary"]
    for key in ("max_position_error_mm", "max_joint_error_deg", "max_euler_error_deg"):
        assert s_back[key]["value"] == pytest.approx(s[key]["value"], abs=2e-6)  # SHAPE.csv's 6 decimals


def test_twenty_modules_noise_free_meet_the_float_target(n20_recording, tmp_path):
    need(FLOAT_IMAGE)
    rec = n20_recording
    assert hil(N20_ROBOT, rec / "angles.csv", tmp_path / "q", "--truth", rec / "truth.csv",
               "--target", "qemu", "--check") == 0
    q = load(tmp_path / "q")
    assert q["frames"]["rows"]["compared"] == 999
    for key in ("hil", "accuracy"):  # against the virtual model and against the truth
        assert worst_mae(q[key], POSITION) <= LIMIT_MM
        assert worst_mae(q[key], ORIENTATION) <= LIMIT_DEG
        assert worst_mae(q[key], ("rotation_deg",)) <= LIMIT_DEG
    # single precision shows: the errors are rounding of float32, not of double
    assert q["hil"]["summary"]["max_position_error_mm"]["value"] > 1e-5
    table = np.loadtxt(tmp_path / "q" / "shape.csv", delimiter=",", skiprows=1)
    assert table.shape == (999, 1 + 2 * 20 + 6 * 21 + 20)


def test_a_robot_the_firmware_cannot_take(paper_recording, n20_recording, tmp_path, capsys):
    need(MAX8_IMAGE)
    rec = n20_recording
    report = tmp_path / "r"
    assert hil(N20_ROBOT, rec / "angles.csv", report, "--target", "qemu", "--image", MAX8_IMAGE) == 2
    assert "--target qemu: robot has 20 modules, the firmware at most 8 (SS_MAX_MODULES)" in capsys.readouterr().err
    assert not report.exists()
    # the same firmware takes the n = 4 robot
    assert hil(PAPER_ROBOT, paper_recording / "angles.csv", report, "--target", "qemu", "--image", MAX8_IMAGE) == 0
    assert "at most 8 modules" in load(report)["algorithm"]["build"]


def test_a_missing_image_or_qemu_is_a_clear_error(paper_recording, tmp_path, capsys, monkeypatch):
    rec = paper_recording
    report = tmp_path / "r"
    need()  # qemu only: the image is looked for after it
    assert hil(PAPER_ROBOT, rec / "angles.csv", report, "--target", "qemu", "--image", tmp_path / "none.elf") == 2
    err = capsys.readouterr().err
    assert f"{tmp_path / 'none.elf'} not found: build the HIL firmware with `make embedded`" in err
    assert not report.exists()
    monkeypatch.setenv("PATH", str(tmp_path))  # no qemu-system-arm on it
    assert hil(PAPER_ROBOT, rec / "angles.csv", report, "--target", "qemu") == 2
    assert "qemu-system-arm not found: install QEMU (Debian: apt-get install qemu-system-arm)" in capsys.readouterr().err
    assert not report.exists()


def test_qemu_dying_mid_run_is_an_error_and_leaves_the_previous_report(paper_recording, n20_recording, tmp_path,
                                                                        capsys, monkeypatch):
    need(FLOAT_IMAGE)
    report = tmp_path / "r"
    assert hil(PAPER_ROBOT, paper_recording / "angles.csv", report) == 0  # a previous report
    before = (report / "report.json").read_bytes()
    fake = tmp_path / "bin" / target_qemu.QEMU
    fake.parent.mkdir()
    fake.write_text(f"#!/bin/sh\nexec timeout -s KILL 1.5 {shutil.which(target_qemu.QEMU)} \"$@\"\n")
    fake.chmod(0o755)
    monkeypatch.setenv("PATH", f"{fake.parent}{os.pathsep}{os.environ['PATH']}")
    rec = n20_recording
    assert hil(N20_ROBOT, rec / "angles.csv", report, "--target", "qemu") == 2
    err = capsys.readouterr().err
    # killed between frames or while a frame is sent: either way the message says after how many and why
    assert "--target qemu: after " in err
    assert re.search(r" of 999 frames: QEMU exited (before replying|while sending)", err), err
    assert (report / "report.json").read_bytes() == before  # as it was
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bin", "r"]  # no temporary directory left


def test_what_the_target_cannot_run_is_refused_before_any_work(paper_recording, tmp_path, capsys):
    rec = paper_recording
    report = tmp_path / "r"
    assert hil(PAPER_ROBOT, rec / "angles.csv", report, "--target", "qemu", "--estimator", "chain") == 2
    assert "--target qemu runs the direct estimator" in capsys.readouterr().err
    assert hil(PAPER_ROBOT, rec / "angles.csv", report, "--target", "qemu", "--shape", rec / "truth.csv") == 2
    assert "one or the other" in capsys.readouterr().err
    assert hil(PAPER_ROBOT, rec / "angles.csv", report, "--image", FLOAT_IMAGE) == 2
    assert "--image is the firmware of --target qemu" in capsys.readouterr().err
    assert not report.exists()


def test_quaternion_input_is_refused(tmp_path, capsys):
    need(FLOAT_IMAGE)
    robot = Robot.from_toml(PAPER_ROBOT)
    names = ["t_s"] + [f"s{i}_{c}" for i in range(robot.sensor_count) for c in ("qw", "qx", "qy", "qz")]
    rows = [[0.01 * k] + [1.0, 0.0, 0.0, 0.0] * robot.sensor_count for k in range(3)]
    (tmp_path / "q.csv").write_text(",".join(names) + "\n" + "\n".join(",".join(map(str, r)) for r in rows) + "\n")
    assert hil(PAPER_ROBOT, tmp_path / "q.csv", tmp_path / "r", "--target", "qemu") == 2
    assert "takes the WT901's Euler angles" in capsys.readouterr().err


def test_the_float_tolerances_follow_the_chain():
    short = Robot(modules=4, d1_mm=33.0, d2_mm=33.0)
    long = Robot(modules=20, d1_mm=18.0, d2_mm=22.0)
    mm4, deg4, _ = validate.target_tolerances(short, "float32")
    mm20, deg20, why = validate.target_tolerances(long, "float32")
    eps = float(np.finfo(np.float32).eps)
    assert deg4 == pytest.approx(validate.TARGET_TOLERANCE_FACTOR * 4 * eps * 180.0)
    assert deg20 == pytest.approx(5 * deg4)
    assert mm4 == pytest.approx(np.radians(deg4) * 4 * 66.0)
    assert mm20 == pytest.approx(np.radians(deg20) * 20 * 40.0)
    assert "n = 20" in why and "800 mm" in why
    assert validate.target_tolerances(long, "float64")[:2] == (validate.DEFAULT_TOLERANCE_MM,
                                                                validate.DEFAULT_TOLERANCE_DEG)


def test_euler_angles_are_checked_as_far_as_they_are_defined():
    def series(rpy):
        rpy = np.asarray(rpy, dtype=float).reshape(1, 1, 3)
        return validate.Series("s", np.zeros((1, 1, 2)), np.zeros((1, 1, 3)), rpy, np.zeros((1, 1, 3, 3)))

    tol = 1e-4
    ref = series([30.0, 89.9, 40.0])  # cos(pitch) = 0.00175: roll and yaw defined to about 1/570 of the turn
    assert validate.euler_within(series([30.05, 89.9, 39.95]), ref, tol)         # 0.05 deg * 0.00175 < 1e-4
    assert not validate.euler_within(series([30.1, 89.9, 39.9]), ref, tol)       # 0.1 deg * 0.00175 > 1e-4
    assert not validate.euler_within(series([30.0, 89.9002, 40.0]), ref, tol)    # pitch: no allowance
    level = series([30.0, 0.0, 40.0])
    assert not validate.euler_within(series([30.0002, 0.0, 40.0]), level, tol)
    assert validate.euler_within(series([30.00005, 0.0, -320.00005]), level, tol)  # yaw wraps
