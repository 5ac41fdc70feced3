"""The chain estimator (issue 11): accuracy against the direct method and qmt's headingCorrection
on the simulated WT901 network, and its speed in C and from Python.

    .venv/bin/python bench/bench_chain.py             # everything (a few minutes)
    .venv/bin/python bench/bench_chain.py --no-qmt    # without qmt (the slowest part)
    .venv/bin/python bench/bench_chain.py --quick     # fewer timing repeats

Scenarios (fixed seeds): n = 10, d1 = d2 = 25 mm, tool 40 mm along z, snakesense.sim's
"random" motion with the joint limit at 48 deg (peaks drawn up to 85 % of it; 34.7 deg reached with
this seed), 20 s, sensors sampled at 100 Hz all at the same instants (phase 0, no jitter, no
latency: the comparison is of orientation errors, not of timing), WT901 errors: tilt 0.05 deg,
heading 0.3 deg, a per-sensor heading bias drawn in +-1 deg, quantisation to the WT901's words.
  (a) noise only, base (1.5, -2, 35) deg;  (b) (a) plus magnetic disturbances on three sensors;
  (c) the base pitched 70 deg;  (d) noise-free;  (e) (a) through the magnetometer-free modes.
G's error is against the virtual robot (Pinocchio) at the sample instants. Results:
bench/results/chain.md and chain.json (git-ignored).
"""

from __future__ import annotations

import argparse
import itertools
import subprocess
import sys
import time
import timeit
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from run import BUILD, C_FLAGS, REPO, machine_info, recording, write_results  # noqa: E402

from snakesense import Robot, Tool, _core  # noqa: E402
from snakesense.sim.motion import make_motion  # noqa: E402
from snakesense.sim.sensors import Disturbance, SensorNetwork, SensorProfile  # noqa: E402
from snakesense.sim.virtual import (VirtualRobot, quaternion_from_rotation, rotation_from_quaternion,
                                    rotation_from_rpy_deg)  # noqa: E402

SEED = 11
SECONDS = 20.0
RATE_HZ = 100.0
JOINT_LIMIT_DEG = 48.0
UPRIGHT_BASE = (1.5, -2.0, 35.0)
WALL_BASE = (1.5, 70.0, 35.0)
# Three sensors, heading errors peaking at 15, 20 and 25 deg for several seconds (0.5 s ramps).
DISTURBANCES = (Disturbance((3,), 3.0, 5.0, 15.0, 0.5), Disturbance((6,), 7.0, 5.0, 20.0, 0.5),
                Disturbance((9,), 12.5, 6.0, 25.0, 0.5))
FLAG_CHECK_DEG = 6.0  # disturbances at least this large (twice the 3 deg robust threshold) must be flagged
TIMING_MODULES = (10, 20, 50)


def bench_robot(n: int = 10) -> Robot:
    return Robot(modules=n, d1_mm=25.0, d2_mm=25.0, joint_order="yx", tool=Tool((0.0, 0.0, 40.0)),
                 joint_limit_deg=JOINT_LIMIT_DEG, name=f"chain-n{n}")


def wt901(base_rpy_deg, disturbances=()) -> SensorProfile:
    return SensorProfile().with_changes(
        tilt_noise_deg=0.05, heading_noise_deg=0.3, heading_bias_max_deg=1.0, base_rpy_deg=tuple(base_rpy_deg),
        phase_offset_ms=(), sample_jitter_ms=0.0, latency_ms=0.0, latency_jitter_ms=0.0,
        disturbances=tuple(disturbances), source="bench_chain")


def simulate(robot: Robot, profile: SensorProfile, virtual: VirtualRobot) -> dict:
    t_s, joint_deg = make_motion(robot, "random", seconds=SECONDS, rate_hz=1000.0, seed=SEED)
    rec = SensorNetwork(robot, profile, seed=SEED).simulate(t_s, joint_deg)
    t_sample = rec.sample_t_s[:, 0]
    truth_joint = np.stack([np.interp(t_sample, t_s, joint_deg[:, j, a]) for j in range(robot.modules)
                            for a in range(2)], axis=-1).reshape(len(t_sample), robot.modules, 2)
    truth_g = virtual.forward(truth_joint)["xyz_mm"][:, -1, :]
    return {"t_s": t_sample, "euler_deg": np.ascontiguousarray(rec.euler_deg), "truth_joint": truth_joint,
            "truth_g": truth_g, "disturbance_deg": rec.disturbance_deg, "peak_joint_deg": float(np.abs(joint_deg).max()),
            "true_world_from_sensor": rec.true_world_from_sensor}


def chain(robot: Robot, euler_deg: np.ndarray, **settings) -> tuple[np.ndarray, object, float]:
    est = _core.ChainEstimator(robot._kin, tilt_accuracy_deg=0.05, heading_accuracy_deg=1.0,
                               joint_limit_deg=robot.joint_limit_deg, **settings)
    out = robot.empty_shape(len(euler_deg))
    health = _core.ChainHealthBuffer(robot.modules, len(euler_deg))
    start = time.perf_counter()
    est.estimate(euler_deg, out._storage, health)
    return out.g_xyz_mm.copy(), health, time.perf_counter() - start


def direct(robot: Robot, euler_deg: np.ndarray) -> np.ndarray:
    return robot.shape(euler_deg, threads=1).g_xyz_mm.copy()


# ---------------------------------------------------------------- qmt.headingCorrection, joint by joint

def qmt_joint_by_joint(robot: Robot, sim: dict) -> tuple[np.ndarray, float]:
    """qmt.headingCorrection on each pair of neighbouring sensors (2-DoF joint, its default 'euler'
    constraint): it corrects the upper sensor's heading into the lower one's frame; the joint angles
    are then those of the nearest U-joint rotation (as `direct`), and G through the kinematics.
    Angular rates (qmt's stillness detection) from the true motion."""
    import qmt

    n, euler = robot.modules, sim["euler_deg"]
    frames = len(euler)
    t = np.arange(frames) / RATE_HZ
    quat = quaternion_from_rotation(rotation_from_rpy_deg(euler))  # (T, n+1, 4) w, x, y, z
    true = sim["true_world_from_sensor"]
    rel = np.einsum("tiba,tibc->tiac", true[:-1], true[1:])  # R_k^T R_(k+1)
    angle = np.arccos(np.clip((np.trace(rel, axis1=-2, axis2=-1) - 1) / 2, -1, 1))
    axis = np.stack([rel[..., 2, 1] - rel[..., 1, 2], rel[..., 0, 2] - rel[..., 2, 0], rel[..., 1, 0] - rel[..., 0, 1]],
                    axis=-1)
    scale = np.where(angle > 1e-12, angle / np.maximum(2 * np.sin(angle), 1e-300), 0.5)
    gyr = np.concatenate([axis * scale[..., None] * RATE_HZ, np.zeros((1, n + 1, 3))])  # rad/s in the body
    joint_axes = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])  # "yx": y of the lower body, then x of the upper
    pair = Robot(modules=1, d1_mm=0.0, d2_mm=0.0)
    joints = np.empty((frames, n, 2))
    start = time.perf_counter()
    for j in range(n):
        q2corr = qmt.headingCorrection(gyr[:, j], gyr[:, j + 1], quat[:, j], quat[:, j + 1], t, joint_axes, None)[0]
        mats = np.stack([rotation_from_quaternion(quat[:, j]), rotation_from_quaternion(q2corr)], axis=1)
        joints[:, j] = pair.shape_from_matrix(np.ascontiguousarray(mats)).joint_deg[:, 0]
    elapsed = time.perf_counter() - start
    return robot.forward(joints).g_xyz_mm.copy(), elapsed


# ---------------------------------------------------------------- accuracy

def mae(g: np.ndarray, truth: np.ndarray) -> np.ndarray:
    return np.abs(g - truth).mean(axis=0)


def flag_report(health, disturbance_deg: np.ndarray) -> dict:
    flagged = np.asarray(health.distrusted, dtype=bool)
    disturbed = np.abs(disturbance_deg) > 0
    strong = np.abs(disturbance_deg) >= FLAG_CHECK_DEG
    flagged_levels = np.abs(disturbance_deg)[flagged & disturbed]
    return {
        "false_flags": int((flagged & ~disturbed).sum()),
        "strong_samples": int(strong.sum()), "strong_missed": int((strong & ~flagged).sum()),
        "disturbed_samples": int(disturbed.sum()), "disturbed_flagged": int((disturbed & flagged).sum()),
        "smallest_flagged_deg": float(flagged_levels.min()) if flagged_levels.size else None,
        "flagged_sensors": sorted(int(i) for i in np.nonzero(flagged.any(axis=0))[0]),
    }


def accuracy(use_qmt: bool) -> dict:
    robot, virtual = bench_robot(), None
    virtual = VirtualRobot(robot)
    scenarios = {
        "a": ("noise only", wt901(UPRIGHT_BASE)),
        "b": ("+ disturbance on sensors 3, 6, 9", wt901(UPRIGHT_BASE, DISTURBANCES)),
        "c": ("base pitched 70 deg", wt901(WALL_BASE)),
        "d": ("noise-free", SensorProfile.ideal(base_rpy_deg=UPRIGHT_BASE)),
    }
    results = {}
    for key, (title, profile) in scenarios.items():
        sim = simulate(robot, profile, virtual)
        truth = sim["truth_g"]
        g_direct = direct(robot, sim["euler_deg"])
        g_chain, health, chain_s = chain(robot, sim["euler_deg"])
        row = {"title": title, "frames": len(truth), "peak_joint_deg": sim["peak_joint_deg"],
               "direct_mae_mm": mae(g_direct, truth), "chain_mae_mm": mae(g_chain, truth),
               "chain_max_vs_direct_mm": float(np.abs(g_chain - g_direct).max()),
               "chain_iterations_mean": float(np.mean(health.iterations)),
               "chain_iterations_max": int(np.max(health.iterations)),
               "chain_unconverged": int((~np.asarray(health.converged)).sum()),
               "chain_unobservable_frames": int(np.asarray(health.unobservable).any(axis=1).sum()),
               "chain_s": chain_s}
        if key == "b":
            row["flags"] = flag_report(health, sim["disturbance_deg"])
            row["huber_mae_mm"] = mae(chain(robot, sim["euler_deg"], loss="huber")[0], truth)
            row["huber_flags"] = flag_report(chain(robot, sim["euler_deg"], loss="huber")[1], sim["disturbance_deg"])
        if key == "a":
            for mode in ("none", "base"):
                g_free, h_free, _ = chain(robot, sim["euler_deg"], heading=mode)
                results[f"e_{mode}"] = {
                    "title": f"(a) data, magnetometer-free: heading={mode}", "frames": len(truth),
                    "direct_mae_mm": row["direct_mae_mm"], "chain_mae_mm": mae(g_free, truth),
                    "chain_iterations_mean": float(np.mean(h_free.iterations)),
                    "chain_iterations_max": int(np.max(h_free.iterations)),
                    "chain_unconverged": int((~np.asarray(h_free.converged)).sum()),
                    "chain_unobservable_frames": int(np.asarray(h_free.unobservable).any(axis=1).sum()),
                    "min_normal_elevation_deg": float(np.min(h_free.normal_elevation_deg))}
        if use_qmt and key in ("a", "b", "c"):
            g_qmt, qmt_s = qmt_joint_by_joint(robot, sim)
            row["qmt_mae_mm"] = mae(g_qmt, truth)
            row["qmt_us_per_frame_joint"] = 1e6 * qmt_s / (len(truth) * robot.modules)
        row["chain_us_per_frame_batch"] = 1e6 * chain_s / len(truth)
        results[key] = row
        print(f"bench_chain: ({key}) {title}: direct {np.round(row['direct_mae_mm'], 4)} chain "
              f"{np.round(row['chain_mae_mm'], 4)} mm", flush=True)
    return results


def targets(res: dict) -> list[tuple[str, bool, str]]:
    a, b, c, d = res["a"], res["b"], res["c"], res["d"]
    out = []
    ra = a["chain_mae_mm"] / a["direct_mae_mm"]
    out.append(("(a) chain MAE <= 0.35 x direct, every axis", bool((ra <= 0.35).all()), f"ratios {np.round(ra, 3)}"))
    rb = b["chain_mae_mm"] / b["direct_mae_mm"]
    out.append(("(b) chain MAE <= 0.6 mm, every axis", bool((b["chain_mae_mm"] <= 0.6).all()),
                f"{np.round(b['chain_mae_mm'], 3)} mm"))
    out.append(("(b) chain MAE <= 0.1 x direct, every axis", bool((rb <= 0.1).all()), f"ratios {np.round(rb, 3)}"))
    fl = b["flags"]
    out.append(("(b) exactly the disturbed sensors flagged while disturbed",
                fl["false_flags"] == 0 and fl["strong_missed"] == 0 and fl["flagged_sensors"] == [3, 6, 9],
                f"false flags {fl['false_flags']}, missed {fl['strong_missed']} of {fl['strong_samples']} samples "
                f">= {FLAG_CHECK_DEG:g} deg, flagged sensors {fl['flagged_sensors']}, smallest disturbance flagged "
                f"{fl['smallest_flagged_deg']} deg"))
    out.append(("(c) chain better than direct, every axis", bool((c["chain_mae_mm"] < c["direct_mae_mm"]).all()),
                f"ratios {np.round(c['chain_mae_mm'] / c['direct_mae_mm'], 3)}"))
    out.append(("(d) noise-free: chain equals direct to 1e-6 mm", d["chain_max_vs_direct_mm"] <= 1e-6,
                f"max {d['chain_max_vs_direct_mm']:.3g} mm"))
    for mode in ("none", "base"):
        e = res[f"e_{mode}"]
        r = e["chain_mae_mm"] / e["direct_mae_mm"]
        out.append((f"(e) heading={mode}: MAE <= 0.35 x direct, every axis", bool((r <= 0.35).all()),
                    f"ratios {np.round(r, 3)}"))
    return out


# ---------------------------------------------------------------- speed

def noisy_recording(n: int, frames: int) -> np.ndarray:
    rng = np.random.default_rng(SEED)
    e = recording(n, frames, seed=SEED)
    e[..., :2] += rng.normal(0, 0.05, e[..., :2].shape)
    e[..., 2] += rng.normal(0, 0.3, e[..., 2].shape) + rng.uniform(-1, 1, (1, n + 1))
    return np.ascontiguousarray(e)


def build_c() -> Path:
    BUILD.mkdir(parents=True, exist_ok=True)
    exe = BUILD / "bench_chain"
    sources = [str(REPO / "bench" / "bench_chain.c")] + sorted(str(p) for p in (REPO / "core" / "src").glob("*.c"))
    subprocess.run(["cc", *C_FLAGS, "-I", str(REPO / "core" / "include"), *sources, "-lm", "-o", str(exe)], check=True)
    return exe


def speed(repeats: int, frames: int) -> dict:
    exe = build_c()
    out = {}
    for n in TIMING_MODULES:
        robot = bench_robot(n)
        e = noisy_recording(n, frames)
        path = BUILD / f"chain_frames_n{n}.f64"
        e.tofile(path)
        text = subprocess.run([str(exe), str(n), str(path), str(frames), str(repeats)], check=True,
                              capture_output=True, text=True).stdout
        c = {}
        for line in text.strip().splitlines():
            key, value = line.split(" ", 1)
            c.setdefault(key, []).append(value)
        c_chain = [float(v) / 1000 for v in c["chain_ns_per_frame"]]
        c_direct = [float(v) / 1000 for v in c["direct_ns_per_frame"]]
        c_dense = [float(v) / 1000 for v in c["dense_ns_per_iteration"]]
        # Python, one frame per call, frames in order (the live path: preallocated out and health)
        est = _core.ChainEstimator(robot._kin, joint_limit_deg=robot.joint_limit_deg)
        one, health = robot.empty_shape(), _core.ChainHealthBuffer(n, -1)
        frames_list = [np.ascontiguousarray(f) for f in e]
        cycle = itertools.cycle(frames_list)
        env = {"est": est, "one": one._storage, "health": health, "cycle": cycle, "robot": robot,
               "out": robot.empty_shape()}
        py_chain, py_direct = [], []
        for _ in range(repeats):
            est.reset()
            py_chain.append(1e6 * min(timeit.repeat("est.estimate(next(cycle), one, health)", globals=env,
                                                    number=frames, repeat=1)) / frames)
            py_direct.append(1e6 * min(timeit.repeat("robot.shape(next(cycle), out=out)", globals=env,
                                                     number=frames, repeat=1)) / frames)
        check = robot.empty_shape(frames)
        est.reset()
        est.estimate(e, check._storage)
        g_c = np.array(c["g_xyz_mm"][0].split(), dtype=float)
        out[n] = {"c_chain_us": min(c_chain), "c_direct_us": min(c_direct), "c_dense_iteration_us": min(c_dense),
                  "iterations_mean": float(c["iterations_mean"][0]), "py_chain_us": min(py_chain),
                  "py_direct_us": min(py_direct), "c_equals_python_mm": float(np.abs(g_c - check.g_xyz_mm[-1]).max())}
        print(f"bench_chain: n = {n}: C chain {min(c_chain):.2f} us/frame, direct {min(c_direct):.2f}, "
              f"dense iteration {min(c_dense):.2f}; Python chain {min(py_chain):.2f} us", flush=True)
    return out


# ---------------------------------------------------------------- report

def fmt(v) -> str:
    return " / ".join(f"{x:.3f}" for x in v)


def markdown(res: dict, spd: dict, checks: list, use_qmt: bool) -> str:
    lines = ["## Accuracy: G mean absolute error per axis x / y / z, mm (n = 10, 20 s at 100 Hz, seed %d)" % SEED, "",
             "| scenario | direct | chain | chain/direct | qmt joint by joint | chain iterations mean (max) | "
             "unobservable frames |", "|---|---|---|---|---|---|---|"]
    for key in ("a", "b", "c", "d", "e_none", "e_base"):
        r = res[key]
        ratio = np.asarray(r["chain_mae_mm"]) / np.maximum(np.asarray(r["direct_mae_mm"]), 1e-300)
        q = fmt(r["qmt_mae_mm"]) if "qmt_mae_mm" in r else "-"
        lines.append(f"| ({key}) {r['title']} | {fmt(r['direct_mae_mm'])} | {fmt(r['chain_mae_mm'])} | "
                     f"{fmt(ratio)} | {q} | {r['chain_iterations_mean']:.2f} ({r['chain_iterations_max']}) | "
                     f"{r['chain_unobservable_frames']} |")
    b = res["b"]
    lines += ["", f"(b) with the Huber loss instead of Cauchy: chain {fmt(b['huber_mae_mm'])} mm; flags "
              f"{b['huber_flags']}", "", "## Targets", ""]
    lines += [f"- {'PASS' if ok else 'FAIL'} {name}: {detail}" for name, ok, detail in checks]
    lines += ["", "## Time per frame, microseconds (best of repeats)", "",
              "| n | C chain | C direct | C one dense GN solve (O(n^3)) | chain iterations mean | Python chain "
              "(estimate, one frame) | Python direct (shape, out=) | qmt joint by joint (per frame, all joints) |",
              "|---|---|---|---|---|---|---|---|"]
    q_us = res["a"].get("qmt_us_per_frame_joint")
    for n, s in spd.items():
        qcell = f"{q_us * n:.1f} (n = {n}: {q_us:.1f} per joint, measured at n = 10)" if q_us else "-"
        lines.append(f"| {n} | {s['c_chain_us']:.2f} | {s['c_direct_us']:.2f} | {s['c_dense_iteration_us']:.2f} | "
                     f"{s['iterations_mean']:.2f} | {s['py_chain_us']:.2f} | {s['py_direct_us']:.2f} | {qcell} |")
    lines += ["", f"Peak joint angle in the motion: {res['a']['peak_joint_deg']:.1f} deg. qmt: "
              f"{'qmt.headingCorrection 0.2.4 (windowTime 8 s, offline)' if use_qmt else 'not run'}."]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--no-qmt", action="store_true", help="skip qmt.headingCorrection")
    ap.add_argument("--quick", action="store_true", help="fewer timing repeats")
    ap.add_argument("--no-speed", action="store_true", help="skip the timings")
    args = ap.parse_args(argv)
    use_qmt = not args.no_qmt
    res = accuracy(use_qmt)
    checks = targets(res)
    spd = {} if args.no_speed else speed(3 if args.quick else 7, 1000 if args.quick else 2000)
    text = markdown(res, spd, checks, use_qmt)
    print("\n" + text)
    write_results("chain", text, {"accuracy": res, "speed": spd, "targets": checks,
                                  "machine": machine_info(None)})
    return 0 if all(ok for _, ok, _ in checks) else 1


if __name__ == "__main__":
    sys.exit(main())
