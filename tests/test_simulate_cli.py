"""``snakesense simulate`` to files (snakesense.sim.simulate): formats, seeds, accuracy, errors."""

import numpy as np
import pytest

from snakesense.cli import main
from snakesense.io.csv import angles_header, shape_columns
from snakesense.sim.simulate import simulate
from snakesense.sources import DEG_PER_LSB

ROBOT_TOML = """\
name = "test-n3"
modules = 3
d1_mm = 20.0
d2_mm = 30.0
joint_limit_deg = 60.0
[tool]
xyz_mm = [5, 0, 40]
rpy_deg = [0, 15, 0]
[[module]]
d1_mm = 12.5
"""

# Every error source of the sensor model off; QUIET keeps the int16 quantisation, IDEAL drops it too.
QUIET_PROFILE = """\
tilt_noise_deg = 0.0
heading_noise_deg = 0.0
heading_bias_max_deg = 0.0
mounting_misalignment_max_deg = 0.0
phase_offset_ms = []
sample_jitter_ms = 0.0
latency_ms = 0.0
latency_jitter_ms = 0.0
dropout_probability = 0.0
quantise = true
"""
IDEAL_PROFILE = QUIET_PROFILE.replace("quantise = true", "quantise = false")


def read_csv(path):
    """(header list, float table (rows, columns))."""
    with open(path) as f:
        header = f.readline().rstrip("\n").split(",")
    table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return header, table


def run_simulate(robot_file, tmp_path, *extra, name="a"):
    angles, truth = tmp_path / f"{name}_angles.csv", tmp_path / f"{name}_truth.csv"
    assert main(["simulate", str(robot_file), "-o", str(angles), "--truth", str(truth), "--quiet", *extra]) == 0
    return angles, truth


def shape_of(robot_file, angles, tmp_path):
    out = tmp_path / (angles.stem + "_shape.csv")
    assert main(["shape", str(robot_file), str(angles), "-o", str(out), "--quiet"]) == 0
    return read_csv(out)


def joint_and_position_errors(robot, estimate, truth):
    """(joint angle errors (T, 2n) deg, position errors (T, 3(n+1)) mm) of two SHAPE.csv tables."""
    (h1, s), (h2, t) = estimate, truth
    assert h1 == h2 == shape_columns(robot)
    assert np.array_equal(s[:, 0], t[:, 0])
    joints = [c for c, name in enumerate(h1) if name.startswith("j") and not name.endswith("_twist_deg")]
    positions = [c for c, name in enumerate(h1) if name.endswith("_mm")]
    return s[:, joints] - t[:, joints], s[:, positions] - t[:, positions]


# ---- files ----

def test_angles_and_truth_files_share_their_times_at_the_rate_asked(robot_file, robot, tmp_path, capsys):
    angles, truth = tmp_path / "angles.csv", tmp_path / "truth.csv"
    assert main(["simulate", str(robot_file), "--seconds", "4", "--rate", "50", "--motion", "arbitrary",
                 "--seed", "2", "-o", str(angles), "--truth", str(truth)]) == 0
    summary = capsys.readouterr().err
    assert "4 sensors" in summary and str(angles) in summary and str(truth) in summary
    ha, a = read_csv(angles)
    ht, t = read_csv(truth)
    assert ha == angles_header(robot, ages=True) and ht == shape_columns(robot)
    assert len(a) == len(t) and abs(len(a) - 4 * 50) <= 1
    assert np.array_equal(a[:, 0], t[:, 0])
    assert np.allclose(np.diff(a[:, 0]), 1 / 50, atol=2e-6)  # t_s has 6 decimals
    raw = a[:, 1:1 + 3 * robot.sensor_count] / DEG_PER_LSB  # the WT901's int16 words, written with 6 decimals
    assert np.abs(raw - np.rint(raw)).max() < 1e-3
    assert np.abs(t[:, 1:7]).max() <= robot.joint_limit_deg
    assert np.ptp(t[:, 1:7], axis=0).min() > 1.0  # the joints move


def test_truth_poses_are_the_forward_kinematics_of_its_joint_angles(robot_file, robot, tmp_path):
    _, truth = run_simulate(robot_file, tmp_path, "--seconds", "3", "--motion", "random", "--seed", "4")
    _, t = read_csv(truth)
    n = robot.modules
    core = robot.forward(t[:, 1 : 1 + 2 * n].reshape(len(t), n, 2))  # snakesense's own kinematics
    poses = t[:, 1 + 2 * n : 1 + 2 * n + 6 * (n + 1)].reshape(len(t), n + 1, 6)
    assert np.abs(poses[:, :, :3] - core.xyz_mm).max() < 1e-5
    assert np.abs(poses[:, :, 3:] - core.rpy_deg).max() < 1e-5
    header, _ = read_csv(truth)
    assert header[-n:] == [f"j{j}_twist_deg" for j in range(1, n + 1)]
    assert np.array_equal(t[:, -n:], np.zeros((len(t), n)))  # a true U-joint has no twist: 0, written as 0.000000


def test_the_same_seed_gives_identical_files_and_another_seed_does_not(robot_file, tmp_path):
    args = ["--seconds", "2", "--motion", "random", "--still", "0.5"]
    a1, t1 = run_simulate(robot_file, tmp_path, *args, "--seed", "7", name="first")
    a2, t2 = run_simulate(robot_file, tmp_path, *args, "--seed", "7", name="again")
    a3, t3 = run_simulate(robot_file, tmp_path, *args, "--seed", "8", name="other")
    assert a1.read_bytes() == a2.read_bytes() and t1.read_bytes() == t2.read_bytes()
    assert a1.read_bytes() != a3.read_bytes() and t1.read_bytes() != t3.read_bytes()


def test_still_holds_the_calibration_pose_first(robot_file, tmp_path):
    _, truth = run_simulate(robot_file, tmp_path, "--seconds", "3", "--still", "1", "--seed", "1")
    _, t = read_csv(truth)
    still, moving = t[:, 0] < 1.0, t[:, 0] > 2.0
    assert still.sum() > 90 and np.all(t[still, 1:7] == 0)
    assert np.abs(t[moving, 1:7]).max() > 1.0


def test_a_truth_file_plays_back_as_a_csv_motion(robot_file, tmp_path):
    _, first = run_simulate(robot_file, tmp_path, "--seconds", "3", "--motion", "sweep", name="first")
    _, replay = run_simulate(robot_file, tmp_path, "--motion-csv", str(first), name="replay")
    _, t1 = read_csv(first)
    _, t2 = read_csv(replay)
    assert len(t2) > 250
    # the CSV motion starts at the file's first row and interpolates its rows linearly; times are
    # written with 6 decimals: the first row's time is off by up to 5e-7 s, at the sweep's speed
    # (0.9 * 60 deg * 2 pi per 0.5 s: 680 deg/s) up to 3.4e-4 deg
    for c in range(1, 7):
        expected = np.interp(t2[:, 0] + t1[0, 0], t1[:, 0], t1[:, c])
        assert np.abs(t2[:, c] - expected).max() < 1e-3


# ---- through `snakesense shape`: the estimate against the truth ----

@pytest.mark.parametrize("motion", ["random", "arbitrary", "sweep"])
def test_shape_of_simulated_angles_is_within_the_noise_of_the_truth(robot_file, robot, tmp_path, motion):
    angles, truth = run_simulate(robot_file, tmp_path, "--seconds", "10", "--motion", motion, "--seed", "3")
    joint_err, pos_err = joint_and_position_errors(robot, shape_of(robot_file, angles, tmp_path), read_csv(truth))
    rms = np.sqrt(np.mean(joint_err ** 2))
    # WT901 profile: 0.05 deg tilt and 1 deg heading noise, and each row's samples up to a period
    # (10 ms) plus the latency older than its t_s; measured 0.3-0.8 deg over seeds and motions
    assert 0.1 < rms < 1.5
    assert np.sqrt(np.mean(pos_err ** 2)) < 3.0


@pytest.mark.parametrize("motion", ["random", "arbitrary"])
def test_noise_free_quantised_sensors_give_the_truth_within_the_quantum(robot_file, robot, tmp_path, motion):
    profile = tmp_path / "quiet.toml"
    profile.write_text(QUIET_PROFILE)
    angles, truth = run_simulate(robot_file, tmp_path, "--seconds", "10", "--motion", motion, "--seed", "5",
                                 "--profile", str(profile))
    joint_err, pos_err = joint_and_position_errors(robot, shape_of(robot_file, angles, tmp_path), read_csv(truth))
    quantum = DEG_PER_LSB
    # each joint angle comes from the six Euler angles of two sensors, each rounded by at most half a
    # quantum: errors stay below 3 quanta, their RMS below the quantum (uniform rounding: about 0.4)
    assert np.abs(joint_err).max() < 3 * quantum
    assert np.sqrt(np.mean(joint_err ** 2)) < 0.6 * quantum
    assert np.abs(pos_err).max() < 0.1
    assert np.abs(joint_err).max() > 1e-4  # the quantisation is there


def test_ideal_sensors_give_the_truth_to_the_csv_precision(robot_file, robot, tmp_path):
    profile = tmp_path / "ideal.toml"
    profile.write_text(IDEAL_PROFILE)
    angles, truth = run_simulate(robot_file, tmp_path, "--seconds", "5", "--motion", "arbitrary", "--seed", "6",
                                 "--profile", str(profile))
    joint_err, pos_err = joint_and_position_errors(robot, shape_of(robot_file, angles, tmp_path), read_csv(truth))
    assert np.abs(joint_err).max() < 2e-5  # 6 decimals in both files
    assert np.abs(pos_err).max() < 2e-5


def test_the_files_are_what_the_simulation_api_gives(robot_file, robot, tmp_path):
    angles, truth = run_simulate(robot_file, tmp_path, "--seconds", "2", "--seed", "9", "--rate", "40")
    sim = simulate(robot, seconds=2, seed=9)
    t_s, euler, age_ms = (np.concatenate(c) for c in zip(*sim.angle_chunks_with_ages(40)))
    _, a = read_csv(angles)
    k = 1 + euler[0].size
    assert np.abs(a[:, 0] - t_s).max() < 1e-6 and np.abs(a[:, 1:k] - euler.reshape(len(t_s), -1)).max() < 1e-6
    assert np.abs(a[:, k:] - age_ms).max() < 1e-6
    _, t = read_csv(truth)
    assert np.abs(t[:, 1:7] - sim.motion.joint_deg(t_s).reshape(len(t_s), -1)).max() < 1e-6


# ---- errors: exit status 2, a message naming the culprit, no file written ----

BAD_ROBOT = 'name = "x"\nd1_mm = 20.0\nd2_mm = 20.0\n'  # modules missing
BAD_MOTION_CSV = "t_s,j1_x_deg,j1_y_deg,j2_x_deg,j2_y_deg,j3_x_deg,j3_y_deg\n0,0,0,0,0,0,0\n0.1,0,abc,0,0,0,0\n"


@pytest.mark.parametrize("case, extra, message", [
    ("bad robot", ["ROBOT=bad_robot.toml"], "modules"),
    ("missing robot", ["ROBOT=nowhere.toml"], "nowhere.toml"),
    ("bad profile key", ["--profile", "profile_key.toml"], "unknown key 'tilt_noise'"),
    ("bad profile value", ["--profile", "profile_value.toml"], "heading_noise_deg must be >= 0"),
    ("profile episode beyond the robot", ["--profile", "profile_episode.toml"], "[[dropout]]"),
    ("missing profile", ["--profile", "nowhere.toml"], "sensor profile not found"),
    ("bad motion csv", ["--motion-csv", "motion.csv"], "motion.csv:3: column 'j1_y_deg'"),
    ("csv motion without its file", ["--motion", "csv"], "--motion-csv"),
    ("csv file with another motion", ["--motion", "random", "--motion-csv", "motion.csv"], "--motion csv"),
    ("bad --to", ["--to", "tcp:localhost"], "--to 'tcp:localhost'"),
    ("bad CAN interface", ["--to", "can:nosuchbus:x"], "unknown CAN interface 'nosuchbus'"),
    ("CAN without channel", ["--to", "can:virtual"], "missing CHANNEL"),
    ("CAN bus that cannot be opened", ["--to", "can:socketcan:ssnope0"], "cannot open the CAN bus"),
    ("same output twice", ["--truth", "angles.csv"], "same file"),
    ("output in a missing directory", ["--truth", "nodir/truth.csv"], "no such directory"),
    ("output over the robot file", ["--truth", "robot.toml"], "overwrite an input"),
    ("output of no known format", ["-o", "angles.txt"], "no output format for '.txt'"),
])
def test_errors_exit_2_and_write_nothing(tmp_path, capsys, case, extra, message):
    (tmp_path / "robot.toml").write_text(ROBOT_TOML)
    (tmp_path / "bad_robot.toml").write_text(BAD_ROBOT)
    (tmp_path / "profile_key.toml").write_text("tilt_noise = 0.1\n")
    (tmp_path / "profile_value.toml").write_text("heading_noise_deg = -1.0\n")
    (tmp_path / "profile_episode.toml").write_text("[[dropout]]\nsensors = [9]\nstart_s = 0.5\nduration_s = 0.1\n")
    (tmp_path / "motion.csv").write_text(BAD_MOTION_CSV)
    (tmp_path / "angles.csv").write_text("old angles\n")  # an existing output stays as it was
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    robot = next((e.split("=", 1)[1] for e in extra if e.startswith("ROBOT=")), "robot.toml")
    extra = [str(tmp_path / e) if e.endswith((".toml", ".csv")) else e for e in extra if not e.startswith("ROBOT=")]
    args = ["simulate", str(tmp_path / robot), "--seconds", "1", "-o", str(tmp_path / "angles.csv")]
    if "--truth" not in extra:
        args += ["--truth", str(tmp_path / "truth.csv")]
    assert main(args + extra) == 2, case
    err = capsys.readouterr().err
    assert "error" in err and message in err, err
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before  # no new, changed or temporary file


def test_nothing_to_do_is_an_error(robot_file, capsys):
    assert main(["simulate", str(robot_file)]) == 2
    assert "nothing to do" in capsys.readouterr().err


@pytest.mark.parametrize("option, value", [("--seconds", "0"), ("--rate", "-5"), ("--seed", "-1"),
                                           ("--still", "abc"), ("--motion", "wiggle")])
def test_bad_option_values_exit_2(robot_file, tmp_path, option, value):
    with pytest.raises(SystemExit) as e:
        main(["simulate", str(robot_file), "-o", str(tmp_path / "a.csv"), option, value])
    assert e.value.code == 2
    assert not (tmp_path / "a.csv").exists()


def test_angles_rows_are_what_convert_builds_from_the_same_samples(robot_file, robot, tmp_path):
    """-o angles.csv holds the rows `snakesense convert` assembles from a CAN log of the samples."""
    import can

    from snakesense.sim.live import can_frame, can_routes

    profile = tmp_path / "lossy.toml"
    profile.write_text("dropout_probability = 0.05\n[[dropout]]\nsensors = [2]\nstart_s = 1.0\nduration_s = 0.4\n")
    angles = tmp_path / "angles.csv"
    assert main(["simulate", str(robot_file), "--seconds", "4", "--seed", "12", "--profile", str(profile),
                 "-o", str(angles), "--quiet"]) == 0
    sim = simulate(robot, seconds=4, seed=12, profile=profile)
    assert sim.recording.dropped > 40
    log = tmp_path / "sim.log"
    routes = can_routes(robot)
    with can.Logger(str(log)) as logger:
        for sample in sim.samples():
            can_id, data = can_frame(sample, routes)
            logger(can.Message(timestamp=sample.t_s, arbitration_id=can_id, data=data, is_extended_id=False,
                               channel="can0"))
    converted = tmp_path / "converted.csv"
    assert main(["convert", str(log), "--robot", str(robot_file), "-o", str(converted), "--quiet"]) == 0
    ha, a = read_csv(angles)
    hc, c = read_csv(converted)
    assert ha == hc and a.shape == c.shape and len(a) > 390
    k = len(ha) - robot.sensor_count  # the age columns last: ms, from times the log keeps to 1 us
    assert np.abs(a[:, :k] - c[:, :k]).max() < 2e-6 and np.abs(a[:, k:] - c[:, k:]).max() < 2e-3


# ---- CAN logs: -o capture.blf (.log, .asc, .trc) ----

CAN_LOG_SUFFIXES = (".blf", ".log", ".asc", ".trc")
LOSSY_QUATERNION_PROFILE = "quaternion = true\ndropout_probability = 0.05\n"


@pytest.mark.parametrize("suffix", CAN_LOG_SUFFIXES)
def test_a_can_log_holds_every_sample_as_its_nodes_frame_at_its_arrival_time(robot_file, robot, tmp_path, suffix):
    import can

    from snakesense.sim.live import can_frame, can_routes

    profile = tmp_path / "lossy.toml"
    profile.write_text(LOSSY_QUATERNION_PROFILE)
    log = tmp_path / f"capture{suffix}"
    assert main(["simulate", str(robot_file), "--seconds", "2", "--seed", "3", "--profile", str(profile),
                 "-o", str(log), "--quiet"]) == 0
    sim = simulate(robot, seconds=2, seed=3, profile=profile)
    routes = can_routes(robot)
    expected = [(s.t_s, *can_frame(s, routes)) for s in sim.samples()]
    got = [(m.timestamp, m.arbitration_id, bytes(m.data)) for m in can.LogReader(str(log))]
    assert sim.recording.dropped > 0 and len(expected) > 1500  # Euler and quaternion frames, some lost
    assert [g[1:] for g in got] == [e[1:] for e in expected]
    assert {hex(g[1] & ~0x3F) for g in got} == {"0x100", "0x140"}
    # the simulation's clock (0 at the start), to the microsecond of the text formats
    assert np.abs(np.array([g[0] for g in got]) - [e[0] for e in expected]).max() < 1.1e-6


@pytest.mark.parametrize("suffix", CAN_LOG_SUFFIXES)
def test_a_can_log_converts_to_the_angles_csv_of_the_same_simulation(robot_file, tmp_path, suffix):
    """convert on -o capture.X gives -o angles.csv: same rows, same t_s (so --truth matches it). Euler
    frames only: the assembler takes a quaternion when it comes, angles.csv the Euler angles."""
    profile = tmp_path / "lossy.toml"
    profile.write_text("dropout_probability = 0.05\n")
    common = ["simulate", str(robot_file), "--seconds", "3", "--seed", "7", "--profile", str(profile), "--quiet"]
    angles, log, truth = tmp_path / "angles.csv", tmp_path / f"capture{suffix}", tmp_path / "truth.csv"
    assert main(common + ["-o", str(angles)]) == 0
    assert main(common + ["-o", str(log), "--truth", str(truth)]) == 0
    converted = tmp_path / "converted.csv"
    assert main(["convert", str(log), "--robot", str(robot_file), "-o", str(converted), "--quiet"]) == 0
    ha, a = read_csv(angles)
    hc, c = read_csv(converted)
    ht, t = read_csv(truth)
    assert ha == hc and a.shape == c.shape and len(a) > 290
    k = len(ha) - sum(h.endswith("_age_ms") for h in ha)  # the age columns last: ms, from times kept to 1 us
    assert np.abs(a[:, :k] - c[:, :k]).max() < 1.1e-6 and np.abs(a[:, k:] - c[:, k:]).max() < 2e-3
    assert np.array_equal(np.round(c[:, 0], 6), np.round(t[:, 0], 6))


@pytest.mark.parametrize("suffix", CAN_LOG_SUFFIXES)
def test_the_same_seed_gives_the_same_can_log(robot_file, tmp_path, suffix):
    paths = []
    for name, seed in (("a", "5"), ("b", "5"), ("c", "6")):
        path = tmp_path / name / f"capture{suffix}"  # same name: the .trc header names its file
        path.parent.mkdir()
        assert main(["simulate", str(robot_file), "--seconds", "1", "--seed", seed, "-o", str(path), "--quiet"]) == 0
        paths.append(path)

    def content(path):  # .asc: python-can writes the time of writing on the first line
        data = path.read_bytes()
        return data.split(b"\n", 1)[1] if suffix == ".asc" else data.replace(str(path).encode(), b"PATH")

    a, b, c = (content(p) for p in paths)
    assert a == b and a != c
