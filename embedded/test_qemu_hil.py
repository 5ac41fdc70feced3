"""The paper's HIL with the algorithm on the emulated MCU (docs/embedded.md, issue 13).

A noise-free simulated recording of a 20-module robot (`snakesense simulate`, ideal sensors) is
streamed through the HIL firmware in QEMU (snakesense.validate.target_qemu), which computes every frame in
single precision; the shapes must match snakesense's double-precision host result to
0.01 mm and 0.01 deg (MAE of every body's position and orientation component). The double
firmware must match it to 1e-9, and bad input must get error replies, never a crash.

    make embedded                                   # builds the firmware, then runs this file
    .venv/bin/python -m pytest -q embedded/test_qemu_hil.py

Needs the firmware built (build/embedded/arm/hil_firmware_*.elf), qemu-system-arm and snakesense
installed in the Python running this (`make install`). Writes build/embedded/hil.json, which
embedded/report.py puts into build/embedded/report.json.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import snakesense
from snakesense.validate import target_qemu as qemu_hil

N = 20
SECONDS = 5.0
ROBOT_TOML = """\
name = "hil-n20"
modules = 20
d1_mm = 18.0
d2_mm = 22.0
joint_order = "yx"
joint_limit_deg = 45.0
[tool]
xyz_mm = [0, 0, 30]
rpy_deg = [0, 0, 0]
"""
# Perfect sensors (docs/simulation.md): no noise, bias, quantisation, jitter, latency or loss.
IDEAL_PROFILE = """\
name = "ideal"
quantise = false
tilt_noise_deg = 0.0
heading_noise_deg = 0.0
heading_bias_max_deg = 0.0
mounting_misalignment_max_deg = 0.0
phase_offset_ms = []
sample_jitter_ms = 0.0
latency_ms = 0.0
latency_jitter_ms = 0.0
dropout_probability = 0.0
"""
LIMIT_MM, LIMIT_DEG = 0.01, 0.01  # issue 13: position MAE <= 0.01 mm, orientation MAE <= 0.01 deg
REPORT = qemu_hil.REPO / "build" / "embedded" / "hil.json"


def snakesense_command() -> list[str]:
    exe = Path(sys.executable).with_name("snakesense")
    if exe.exists():
        return [str(exe)]
    found = shutil.which("snakesense")
    if found is None:
        pytest.fail("the snakesense command is not installed next to this Python (make install)")
    return [found]


def read_angles(path: Path, n: int) -> np.ndarray:
    header = path.read_text().split("\n", 1)[0].split(",")
    names = [f"s{i}_{a}_deg" for i in range(n + 1) for a in ("roll", "pitch", "yaw")]
    table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return table[:, [header.index(c) for c in names]].reshape(len(table), n + 1, 3)


def wrap_deg(d: np.ndarray) -> np.ndarray:
    return (d + 180.0) % 360.0 - 180.0


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("hil")
    (tmp / "robot.toml").write_text(ROBOT_TOML)
    (tmp / "ideal.toml").write_text(IDEAL_PROFILE)
    cmd = snakesense_command() + ["simulate", str(tmp / "robot.toml"), "--motion", "random", "--seconds",
                                  str(SECONDS), "--rate", "100", "--seed", "1", "--profile", str(tmp / "ideal.toml"),
                                  "-o", str(tmp / "angles.csv"), "--quiet"]
    subprocess.run(cmd, check=True)
    robot = snakesense.Robot.from_toml(tmp / "robot.toml")
    return robot, read_angles(tmp / "angles.csv", N)


def test_float_firmware_matches_the_double_host_result(recording):
    robot, euler = recording
    host = robot.shape(euler)
    mcu = qemu_hil.run_on_qemu(robot, euler)
    assert mcu.precision == "float" and "float" in mcu.build
    assert (mcu.status == 0).all(), f"frames with a non-zero status: {np.flatnonzero(mcu.status)[:10]}"

    d_xyz = np.abs(mcu.xyz_mm - host.xyz_mm)                       # (T, n+1, 3)
    d_rpy = np.abs(wrap_deg(mcu.rpy_deg - host.rpy_deg))
    d_joint = np.abs(wrap_deg(mcu.joint_deg - host.joint_deg))
    mae_xyz = d_xyz.mean(axis=0)                                   # per body and axis
    mae_rpy = d_rpy.mean(axis=0)
    pitch = np.abs(host.rpy_deg[..., 1])
    result = {
        "target": mcu.target, "precision": mcu.precision, "build": mcu.build,
        "recording": f"snakesense simulate --motion random --seconds {SECONDS} --rate 100 --seed 1, ideal sensors",
        "modules": N, "frames": len(euler), "wall_s": round(mcu.wall_s, 2),
        "position_mae_mm": {"all": float(d_xyz.mean()), "worst_body_axis": float(mae_xyz.max()),
                            "g": [float(x) for x in mae_xyz[-1]]},
        "orientation_mae_deg": {"all": float(d_rpy.mean()), "worst_body_axis": float(mae_rpy.max()),
                                "g": [float(x) for x in mae_rpy[-1]]},
        "joint_mae_deg": float(d_joint.mean()),
        "max_abs": {"position_mm": float(d_xyz.max()), "orientation_deg": float(d_rpy.max()),
                    "joint_deg": float(d_joint.max())},
        "largest_platform_pitch_deg": float(pitch.max()),
        "limits": {"position_mae_mm": LIMIT_MM, "orientation_mae_deg": LIMIT_DEG},
        "paper_n4": {"position_mae_mm": [0.0028, 0.0116], "orientation_mae_deg": [0.29, 0.40]},
    }
    REPORT.parent.mkdir(parents=True, exist_ok=True)
    REPORT.write_text(json.dumps(result, indent=2) + "\n")
    assert mae_xyz.max() <= LIMIT_MM, result["position_mae_mm"]
    assert mae_rpy.max() <= LIMIT_DEG, result["orientation_mae_deg"]
    assert d_joint.mean() <= LIMIT_DEG


def test_double_firmware_equals_the_host(recording):
    robot, euler = recording
    frames = euler[:40]
    host = robot.shape(frames)
    mcu = qemu_hil.run_on_qemu(robot, frames, precision="double")
    assert mcu.precision == "double"
    assert np.abs(mcu.xyz_mm - host.xyz_mm).max() < 1e-9
    assert np.abs(wrap_deg(mcu.rpy_deg - host.rpy_deg)).max() < 1e-9
    assert np.abs(wrap_deg(mcu.joint_deg - host.joint_deg)).max() < 1e-9
    assert np.abs(mcu.twist_deg - host.twist_deg).max() < 1e-9


def test_mounting_module_lengths_and_joint_order_reach_the_firmware():
    robot = {"modules": 3, "joint_order": "xy", "d1_mm": [10.0, 0.0, 30.0], "d2_mm": [15.0, 20.0, 5.0],
             "tool_xyz_mm": [5.0, -3.0, 40.0], "tool_rpy_deg": [10.0, -20.0, 30.0],
             "mounting_rpy_deg": [[0, 0, 0], [0, 0, 90], [180, 0, 0], [5, 10, -15]]}
    host = snakesense.Robot(modules=3, joint_order="xy", d1_mm=[10.0, 0.0, 30.0], d2_mm=[15.0, 20.0, 5.0],
                            tool=snakesense.Tool((5.0, -3.0, 40.0), (10.0, -20.0, 30.0)),
                            sensors=tuple(snakesense.Sensor(platform=i, rpy_deg=tuple(m))
                                          for i, m in enumerate(robot["mounting_rpy_deg"])))
    euler = np.random.default_rng(5).uniform(-60, 60, (20, 4, 3))
    mcu = qemu_hil.run_on_qemu(robot, euler, precision="double")
    ref = host.shape(euler)
    assert np.abs(mcu.xyz_mm - ref.xyz_mm).max() < 1e-9
    assert np.abs(wrap_deg(mcu.joint_deg - ref.joint_deg)).max() < 1e-9
    mcu_robot = qemu_hil.run_on_qemu(host, euler, precision="double")  # the same from a snakesense.Robot
    assert np.abs(mcu_robot.xyz_mm - ref.xyz_mm).max() < 1e-9


def test_a_bad_frame_is_reported_and_the_next_one_computed(recording):
    robot, euler = recording
    frames = euler[:4].copy()
    frames[1, 7, 2] = np.nan
    frames[2, 0, 0] = np.inf
    mcu = qemu_hil.run_on_qemu(robot, frames)
    assert list(mcu.status) == [0, 2, 2, 0]        # SS_ERROR_NOT_FINITE
    assert np.isnan(mcu.xyz_mm[1]).all() and np.isfinite(mcu.xyz_mm[3]).all()


def test_a_robot_the_core_refuses_is_a_clear_error():
    robot = {"modules": 2, "d1_mm": [10.0, -1.0], "d2_mm": 10.0}
    with pytest.raises(qemu_hil.ConfigRejected, match="ss_robot_set_module 2: value out of range"):
        qemu_hil.run_on_qemu(robot, np.zeros((1, 3, 3)))
    with pytest.raises(qemu_hil.ConfigRejected, match="ss_robot_initialise: input is NaN"):
        qemu_hil.run_on_qemu({"modules": 2, "d1_mm": math.nan, "d2_mm": 10.0}, np.zeros((1, 3, 3)))
    with pytest.raises(qemu_hil.ConfigRejected, match="at most 64"):
        qemu_hil.run_on_qemu({"modules": 65, "d1_mm": 1.0, "d2_mm": 1.0}, np.zeros((1, 66, 3)))


def test_the_firmware_answers_bad_messages_and_keeps_working():
    link = qemu_hil._Link(qemu_hil.default_image(), "qemu-system-arm", icount=False)
    try:
        assert link.receive(10)[0] == "h"
        link.send(b"\x00garbage\xffSx")                                        # no sync: skipped
        link.send(qemu_hil.encode(b"F", struct.pack("<I", 0) + bytes(12)))     # a frame before a robot
        assert link.receive(10) == ("e", bytes([4, ord("F"), 0, 0]))
        bad = bytearray(qemu_hil.encode(b"H", b""))
        bad[-1] ^= 0xFF
        link.send(bytes(bad))                                                  # wrong CRC
        assert link.receive(10) == ("e", bytes([1, ord("H"), 0, 0]))
        link.send(qemu_hil.encode(b"Z", b"1234"))                              # unknown type
        assert link.receive(10) == ("e", bytes([2, ord("Z"), 0, 0]))
        link.send(b"SSC" + struct.pack("<H", 65000))                           # longer than any message
        assert link.receive(10) == ("e", bytes([5, ord("C"), 0, 0]))
        link.send(qemu_hil.encode(b"C", bytes([1, 0, 0, 0]) + bytes(7)))       # config of the wrong length
        assert link.receive(10) == ("c", bytes([1, 4, 0, 0]))
        link.send(qemu_hil.encode(b"C", bytes([1, 0, 0, 0]) + np.array([25, 25, 0, 0, 0, 0, 0, 0], "<f4").tobytes()))
        assert link.receive(10) == ("c", bytes([0, 0, 0, 0]))
        link.send(qemu_hil.encode(b"F", struct.pack("<I", 9) + bytes(8)))      # a frame of the wrong length
        assert link.receive(10) == ("e", bytes([3, ord("F"), 0, 0]))
        link.send(qemu_hil.encode(b"F", struct.pack("<I", 9) + np.zeros(6, "<f4").tobytes()))
        kind, reply = link.receive(10)
        assert kind == "s" and struct.unpack_from("<IB", reply) == (9, 0)
        assert np.allclose(np.frombuffer(reply, "<f4", offset=12)[3:6], [0, 0, 50])  # P1 at d1 + d2 above P0
        link.send(qemu_hil.encode(b"H", b""))
        assert link.receive(10)[0] == "h"
    finally:
        link.close()


def test_clear_errors_for_missing_pieces(tmp_path):
    robot = {"modules": 1, "d1_mm": 10.0, "d2_mm": 10.0}
    with pytest.raises(qemu_hil.ImageNotFound, match="make embedded"):
        qemu_hil.run_on_qemu(robot, np.zeros((1, 2, 3)), image=tmp_path / "missing.elf")
    with pytest.raises(qemu_hil.QemuNotFound, match="apt-get install qemu-system-arm"):
        qemu_hil.run_on_qemu(robot, np.zeros((1, 2, 3)), qemu=str(tmp_path / "no-qemu"))
    with pytest.raises(ValueError, match=r"\(T, 2, 3\)"):
        qemu_hil.run_on_qemu(robot, np.zeros((5, 3, 3)))
    # an image that is not the HIL firmware: it prints through semihosting and exits
    other = qemu_hil.IMAGE_DIR / "size_baseline_float_O2.elf"
    with pytest.raises(qemu_hil.QemuExited, match="exited before replying .*feature baseline"):
        qemu_hil.run_on_qemu(robot, np.zeros((1, 2, 3)), image=other)
    # a "QEMU" that never answers
    silent = tmp_path / "silent-qemu"
    silent.write_text("#!/bin/sh\nexec sleep 30\n")
    silent.chmod(0o755)
    with pytest.raises(qemu_hil.QemuTimeout, match="no reply from the firmware within 1 s"):
        qemu_hil.run_on_qemu(robot, np.zeros((1, 2, 3)), qemu=str(silent), image=qemu_hil.default_image(),
                             timeout_s=1.0)
