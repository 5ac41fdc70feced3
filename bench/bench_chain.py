"""The chain estimator (issue 11): accuracy against the direct method and qmt's headingCorrection
on the simulated WT901 network, and its speed in C and from Python.

    .venv/bin/python bench/bench_chain.py             # everything (a few minutes)
    .venv/bin/python bench/bench_chain.py --no-qmt    # without qmt (the slowest part)
    .venv/bin/python bench/bench_chain.py --quick     # fewer timing repeats

Scenarios (fixed seeds; snakesense.sim.scenarios): n = 10, d1 = d2 = 25 mm, tool 40 mm along z,
snakesense.sim's "random" motion with the joint limit at 48 deg (peaks drawn up to 85 % of it;
34.7 deg reached with this seed), 20 s, sensors sampled at 100 Hz all at the same instants (phase 0,
no jitter, no latency: the comparison is of orientation errors, not of timing), WT901 errors: tilt
0.05 deg, heading 0.3 deg, a per-sensor heading bias drawn in +-1 deg, quantisation to the WT901's words.
  (a) noise only, base (1.5, -2, 35) deg;  (b) (a) plus magnetic disturbances on three sensors;
  (c) the base pitched 70 deg;  (d) noise-free;  (e) (a) through the magnetometer-free modes;
  (f) (a) with the WT901's own timing (random phases, jitter, latency: the frames the assembler
      builds), with and without the chain's motion allowance (skew_frames);
  (g) as (f) on the shipped defaults: the robot file's joint limit (90 deg: the motion reaches
      55 deg, fast) and the WT901 profile (heading noise 1 deg, no bias): the demo's setting.
G's error is against the virtual robot (Pinocchio) at the sample instants (f: at the frames'
ticks). Results: bench/results/chain.md and chain.json (git-ignored).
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

from snakesense import FrameAssembler, Robot, Sample, _core  # noqa: E402
from snakesense.estimators import ChainEstimator, DirectEstimator  # noqa: E402
from snakesense.sim.scenarios import (DISTURBANCES, SEED, UPRIGHT_BASE, WALL_BASE, simulate_study,  # noqa: E402
                                      study_profile, study_robot)
from snakesense.sim.sensors import SensorProfile  # noqa: E402
from snakesense.sim.virtual import (VirtualRobot, quaternion_from_rotation, rotation_from_quaternion,  # noqa: E402
                                    rotation_from_rpy_deg)

RATE_HZ = 100.0
FLAG_CHECK_DEG = 6.0  # disturbances at least this large (twice the 3 deg robust threshold) must be flagged
TIMING_MODULES = (10, 20, 50)
bench_robot = study_robot


def simulate(robot: Robot, profile: SensorProfile, virtual: VirtualRobot) -> dict:
    run = simulate_study(robot, profile)
    rec = run.recording
    truth_g = virtual.forward(run.truth_joint_deg)["xyz_mm"][:, -1, :]
    return {"t_s": run.t_s, "euler_deg": run.euler_deg, "truth_joint": run.truth_joint_deg,
            "truth_g": truth_g, "disturbance_deg": rec.disturbance_deg,
            "peak_joint_deg": float(np.abs(run.truth_joint_deg).max()),
            "true_world_from_sensor": rec.true_world_from_sensor}


def simulate_frames(robot: Robot, virtual: VirtualRobot, profile: SensorProfile) -> dict:
    """(f), (g): an unsynchronised network, framed at 100 Hz as the assembler builds frames, truth at the ticks."""
    run = simulate_study(robot, profile)
    t_frames, euler = run.recording.to_angles_table(RATE_HZ)
    n = robot.modules
    truth = np.stack([np.interp(t_frames, run.t_s, run.truth_joint_deg[:, j, a]) for j in range(n) for a in range(2)],
                     axis=-1).reshape(len(t_frames), n, 2)
    return {"euler_deg": np.ascontiguousarray(euler), "truth_g": virtual.forward(truth)["xyz_mm"][:, -1, :],
            "peak_joint_deg": float(np.abs(truth).max())}


def chain(robot: Robot, euler_deg: np.ndarray, **settings) -> tuple[np.ndarray, object, float]:
    est = ChainEstimator(robot, tilt_accuracy_deg=0.05, heading_accuracy_deg=1.0, **settings)
    start = time.perf_counter()
    shape, health = est.estimate_batch(euler_deg, threads=1)
    return shape.g_xyz_mm.copy(), health, time.perf_counter() - start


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
        "a": ("noise only", study_profile(UPRIGHT_BASE)),
        "b": ("+ disturbance on sensors 3, 6, 9", study_profile(UPRIGHT_BASE, DISTURBANCES)),
        "c": ("base pitched 70 deg", study_profile(WALL_BASE)),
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
    default_robot = Robot(modules=10, d1_mm=25.0, d2_mm=25.0, tool=robot.tool, name="chain-n10-defaults")
    for key, title, r, profile in (
            ("f", "(a) with the WT901's timing (random phases)", robot,
             study_profile(UPRIGHT_BASE, unsynchronised=True)),
            ("g", "the defaults: joint limit 90 deg, WT901 profile", default_robot, SensorProfile())):
        results.update(framed(r, VirtualRobot(r) if r is not robot else virtual, profile, key, title))
    return results


def framed(robot: Robot, virtual: VirtualRobot, profile: SensorProfile, key: str, title: str) -> dict:
    """(f), (g): direct and chain with and without the motion allowance on assembled frames."""
    results = {}
    sim = simulate_frames(robot, virtual, profile)
    truth = sim["truth_g"]
    g_direct = direct(robot, sim["euler_deg"])
    for name, skew in ((key, None), (key + "_0", 0.0)):
        g_chain, health, _ = chain(robot, sim["euler_deg"], skew_frames=skew)
        allowance = "no motion allowance (skew_frames 0)" if skew == 0.0 else "skew_frames 1/sqrt(12)"
        r = results[name] = {
            "title": f"{title}, {allowance}", "frames": len(truth), "direct_mae_mm": mae(g_direct, truth),
            "chain_mae_mm": mae(g_chain, truth),
            "direct_max_mm": float(np.linalg.norm(g_direct - truth, axis=1).max()),
            "chain_max_mm": float(np.linalg.norm(g_chain - truth, axis=1).max()),
            "chain_iterations_mean": float(np.mean(health.iterations)),
            "chain_iterations_max": int(np.max(health.iterations)),
            "chain_unconverged": int((~np.asarray(health.converged)).sum()),
            "chain_unobservable_frames": int(np.asarray(health.unobservable).any(axis=1).sum()),
            "peak_joint_deg": sim["peak_joint_deg"]}
        print(f"bench_chain: ({name}) {r['title']}: direct {np.round(r['direct_mae_mm'], 4)} chain "
              f"{np.round(r['chain_mae_mm'], 4)} mm; largest G error {r['direct_max_mm']:.2f} and "
              f"{r['chain_max_mm']:.2f} mm", flush=True)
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


def assembled_frames(robot: Robot, euler: np.ndarray) -> list:
    """The frames a FrameAssembler builds when every sensor's sample k arrives just before tick k."""
    assembler = FrameAssembler(robot, RATE_HZ)
    frames = []
    for k, angles in enumerate(euler.tolist()):
        t = k / RATE_HZ
        for i, a in enumerate(angles):
            assembler.add(Sample(t - 0.001, i, "euler", tuple(a), None, 0))
        frames.append(assembler.frame(t))
    return frames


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
        # the estimators of the live pipeline, on the assembler's Frames (snakesense.estimators)
        env["frames"] = itertools.cycle(assembled_frames(robot, e))
        env["chain"], env["direct"] = ChainEstimator(robot), DirectEstimator(robot)
        py_chain, py_direct, live_chain, live_direct = [], [], [], []
        for _ in range(repeats):
            est.reset()
            env["chain"].reset()
            py_chain.append(1e6 * min(timeit.repeat("est.estimate(next(cycle), one, health)", globals=env,
                                                    number=frames, repeat=1)) / frames)
            py_direct.append(1e6 * min(timeit.repeat("robot.shape(next(cycle), out=out)", globals=env,
                                                     number=frames, repeat=1)) / frames)
            live_chain.append(1e6 * min(timeit.repeat("chain.estimate(next(frames), out)", globals=env,
                                                      number=frames, repeat=1)) / frames)
            live_direct.append(1e6 * min(timeit.repeat("direct.estimate(next(frames), out)", globals=env,
                                                       number=frames, repeat=1)) / frames)
        check = robot.empty_shape(frames)
        est.reset()
        est.estimate(e, check._storage)
        g_c = np.array(c["g_xyz_mm"][0].split(), dtype=float)
        out[n] = {"c_chain_us": min(c_chain), "c_direct_us": min(c_direct), "c_dense_iteration_us": min(c_dense),
                  "iterations_mean": float(c["iterations_mean"][0]), "py_chain_us": min(py_chain),
                  "py_direct_us": min(py_direct), "live_chain_us": min(live_chain), "live_direct_us": min(live_direct),
                  "c_equals_python_mm": float(np.abs(g_c - check.g_xyz_mm[-1]).max())}
        print(f"bench_chain: n = {n}: C chain {min(c_chain):.2f} us/frame, direct {min(c_direct):.2f}, "
              f"dense iteration {min(c_dense):.2f}; Python chain {min(py_chain):.2f} us, ChainEstimator.estimate "
              f"{min(live_chain):.2f}, DirectEstimator.estimate {min(live_direct):.2f}", flush=True)
    return out


# ---------------------------------------------------------------- report

def fmt(v) -> str:
    return " / ".join(f"{x:.3f}" for x in v)


def markdown(res: dict, spd: dict, checks: list, use_qmt: bool) -> str:
    lines = ["## Accuracy: G mean absolute error per axis x / y / z, mm (n = 10, 20 s at 100 Hz, seed %d)" % SEED, "",
             "| scenario | direct | chain | chain/direct | qmt joint by joint | chain iterations mean (max) | "
             "unobservable frames |", "|---|---|---|---|---|---|---|"]
    for key in ("a", "b", "c", "d", "e_none", "e_base", "f", "f_0", "g", "g_0"):
        r = res[key]
        ratio = np.asarray(r["chain_mae_mm"]) / np.maximum(np.asarray(r["direct_mae_mm"]), 1e-300)
        q = fmt(r["qmt_mae_mm"]) if "qmt_mae_mm" in r else "-"
        lines.append(f"| ({key}) {r['title']} | {fmt(r['direct_mae_mm'])} | {fmt(r['chain_mae_mm'])} | "
                     f"{fmt(ratio)} | {q} | {r['chain_iterations_mean']:.2f} ({r['chain_iterations_max']}) | "
                     f"{r['chain_unobservable_frames']} |")
    lines += [""] + ["(%s): peak joint angle %.1f deg; largest G error (distance) over the frames: direct %.2f mm, "
                     "chain %.2f mm with the motion allowance, %.2f mm without; frames not converged in 10 "
                     "iterations %d and %d." % (k, res[k]["peak_joint_deg"], res[k]["direct_max_mm"],
                                                res[k]["chain_max_mm"], res[k + "_0"]["chain_max_mm"],
                                                res[k]["chain_unconverged"], res[k + "_0"]["chain_unconverged"])
                     for k in ("f", "g")]
    b = res["b"]
    lines += ["", f"(b) with the Huber loss instead of Cauchy: chain {fmt(b['huber_mae_mm'])} mm; flags "
              f"{b['huber_flags']}", "", "## Targets", ""]
    lines += [f"- {'PASS' if ok else 'FAIL'} {name}: {detail}" for name, ok, detail in checks]
    lines += ["", "## Time per frame, microseconds (best of repeats)", "",
              "| n | C chain | C direct | C one dense GN solve (O(n^3)) | chain iterations mean | Python chain "
              "(_core estimate, one frame) | Python direct (shape, out=) | ChainEstimator.estimate(frame) | "
              "DirectEstimator.estimate(frame) | qmt joint by joint (per frame, all joints) |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    q_us = res["a"].get("qmt_us_per_frame_joint")
    for n, s in spd.items():
        qcell = f"{q_us * n:.1f} (n = {n}: {q_us:.1f} per joint, measured at n = 10)" if q_us else "-"
        lines.append(f"| {n} | {s['c_chain_us']:.2f} | {s['c_direct_us']:.2f} | {s['c_dense_iteration_us']:.2f} | "
                     f"{s['iterations_mean']:.2f} | {s['py_chain_us']:.2f} | {s['py_direct_us']:.2f} | "
                     f"{s['live_chain_us']:.2f} | {s['live_direct_us']:.2f} | {qcell} |")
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
