"""snakesense benchmark: one command, every measurement (see bench/README.md).

    .venv/bin/python bench/run.py            # full run: n = 4, 10, 20, 50 and the CLI
    .venv/bin/python bench/run.py --quick    # fewer repeats, smaller batches and recording
    .venv/bin/python bench/run.py --cli      # only the CLI timing
    .venv/bin/python bench/run.py --no-sensors  # skip the sensor network (bench/bench_sensors.py)

For each n: per-frame latency of robot.shape(e, out=out) from Python, of the C core
(bench/bench_core.c, built here with the package's flags), of Pinocchio's
forwardKinematics + updateFramePlacements on the exported URDF, and batch throughput
(module-frames per second) of robot.shape(E) with 1 and all threads and of the numpy
peer snakesense.estimators.reference.shape_from_euler. Ours and the peers alternate repeat by
repeat so that drift hits all of them; the headline is the best repeat, the median
follows in parentheses. Results: bench/results/core.md and core.json (git-ignored).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import timeit
from pathlib import Path

import numpy as np
import pinocchio as pin

import snakesense
from snakesense import Robot, Tool
from snakesense.estimators import reference as ref
from snakesense.model.urdf import urdf_joint_names

from common import cpu_model  # bench/common.py, beside this file

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "bench" / "results"
BUILD = REPO / "build" / "bench"
MODULES = (4, 10, 20, 50)
# The package build's flags for the core (CMake Release + interprocedural optimisation, PIC).
C_FLAGS = ["-std=c99", "-O3", "-DNDEBUG", "-flto=auto", "-fno-fat-lto-objects", "-fPIC"]


def bench_robot(n: int) -> Robot:
    return Robot(modules=n, d1_mm=25.0, d2_mm=25.0, joint_order="yx", tool=Tool((0.0, 0.0, 40.0)))


def bench_frame(n: int) -> np.ndarray:
    """The single frame timed per call; bench_core.c builds the same one."""
    i = np.arange(n + 1, dtype=float)
    return np.stack([10.0 + 3.0 * i, -15.0 + 2.0 * i, 120.0 + 7.0 * i], axis=-1)


def recording(n: int, frames: int, rate_hz: float = 100.0, seed: int = 0, first: int = 0) -> np.ndarray:
    """Sensor Euler angles (frames, n+1, 3) of a robot bending smoothly on a slowly turning base,
    from the numpy reference: joint angles -> world_from_Pi = world_from_P0 * p0_from_Pi -> ZYX."""
    rng = np.random.default_rng(seed)
    amp, freq, phase = rng.uniform(10, 40, (n, 2)), rng.uniform(0.05, 0.5, (n, 2)), rng.uniform(0, 2 * np.pi, (n, 2))
    t = (first + np.arange(frames)) / rate_hz
    joint = amp * np.sin(2 * np.pi * freq * t[:, None, None] + phase)  # (T, n, 2)
    base = np.stack([5 * np.sin(0.1 * t), 5 * np.cos(0.13 * t), 2.0 * t], axis=-1)  # roll, pitch, yaw deg
    world = ref.matrix_from_euler_deg(base)
    joints = ref.joint_matrix(joint, "yx")
    euler = np.empty((frames, n + 1, 3))
    euler[:, 0] = ref.euler_deg_from_matrix(world)
    for j in range(n):
        world = world @ joints[:, j]
        euler[:, j + 1] = ref.euler_deg_from_matrix(world)
    return euler


def stats(values: list[float]) -> dict:
    return {"min": min(values), "median": statistics.median(values), "repeats": values}


# ---------------------------------------------------------------- the C core


def build_c() -> tuple[Path, list[str]]:
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if cc is None:
        sys.exit("bench: no C compiler (cc) found")
    BUILD.mkdir(parents=True, exist_ok=True)
    exe = BUILD / "bench_core"
    sources = [str(REPO / "bench" / "bench_core.c")] + sorted(str(p) for p in (REPO / "core" / "src").glob("*.c"))
    cmd = [cc, *C_FLAGS, "-I", str(REPO / "core" / "include"), *sources, "-lm", "-o", str(exe)]
    subprocess.run(cmd, check=True)
    return exe, cmd


def run_c(exe: Path, n: int, iterations: int) -> tuple[float, np.ndarray]:
    """One timed repeat of `iterations` frames: (ns per frame, G's position)."""
    out = subprocess.run([str(exe), str(n), str(iterations), "1"], check=True, capture_output=True, text=True).stdout
    lines = dict(line.split(" ", 1) for line in out.strip().splitlines())
    return float(lines["ns_per_frame"]), np.array(lines["g_xyz_mm"].split(), dtype=float)


# ---------------------------------------------------------------- per-frame latency


def calibrated_timer(stmt: str, env: dict, target_s: float) -> tuple[timeit.Timer, int]:
    timer = timeit.Timer(stmt, globals=env)
    number, elapsed = timer.autorange()
    return timer, max(1, int(number * target_s / elapsed))


def per_frame(n: int, exe: Path, repeats: int, target_s: float) -> dict:
    robot = bench_robot(n)
    e = bench_frame(n)
    out = robot.empty_shape()
    robot.shape(e, out=out)

    model = pin.buildModelFromXML(robot.to_urdf())
    data = model.createData()
    q = np.zeros(model.nq)
    for name in urdf_joint_names(robot):  # the same configuration: our joint angles, in Pinocchio's q order
        j, axis = int(name[1:].split("_")[0]), name[-1]
        q[model.idx_qs[model.getJointId(name)]] = np.radians(out.joint_deg[j - 1, "xy".index(axis)])
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    g_pin = data.oMf[model.getFrameId("g")].translation * 1000.0
    if not np.allclose(g_pin, out.g_xyz_mm, rtol=0, atol=1e-9):
        sys.exit(f"bench: n={n}: Pinocchio's G {g_pin} differs from ours {out.g_xyz_mm}")

    ours, ours_n = calibrated_timer("shape(e, out=out)", {"shape": robot.shape, "e": e, "out": out}, target_s)
    peer, peer_n = calibrated_timer("fk(model, data, q); ufp(model, data)",
                                    {"fk": pin.forwardKinematics, "ufp": pin.updateFramePlacements,
                                     "model": model, "data": data, "q": q}, target_s)
    c_iterations = max(1000, int(target_s * 1e9 / max(run_c(exe, n, 10000)[0], 1.0)))
    py_us, pin_us, c_us = [], [], []
    for _ in range(repeats):  # interleaved: ours, Pinocchio, C, ours, ...
        py_us.append(ours.timeit(ours_n) / ours_n * 1e6)
        pin_us.append(peer.timeit(peer_n) / peer_n * 1e6)
        ns, g_c = run_c(exe, n, c_iterations)
        c_us.append(ns / 1000.0)
    if not np.allclose(g_c, out.g_xyz_mm, rtol=0, atol=1e-9):
        sys.exit(f"bench: n={n}: the C benchmark's G {g_c} differs from Python's {out.g_xyz_mm}")
    return {"python_us": stats(py_us), "c_us": stats(c_us), "pinocchio_us": stats(pin_us),
            "calls_per_repeat": {"python": ours_n, "c": c_iterations, "pinocchio": peer_n},
            "pinocchio_nq": model.nq, "pinocchio_frames": len(model.frames)}


# ---------------------------------------------------------------- batch throughput


def batch(n: int, frames: int, repeats: int) -> dict:
    robot = bench_robot(n)
    euler = recording(n, frames, seed=n)
    out = robot.empty_shape(frames)
    geometry = (robot.d1_mm, robot.d2_mm, robot.joint_order, robot.tool.xyz_mm, robot.tool.rpy_deg)
    # Same data, same answers (checked once, outside the timing).
    robot.shape(euler, out=out, threads=0)
    peer_result = ref.shape_from_euler(euler, *geometry)
    for key in ("joint_deg", "xyz_mm"):
        err = np.max(np.abs(peer_result[key] - getattr(out, key)))
        if err > 1e-9:
            sys.exit(f"bench: n={n}: numpy and ours differ in {key} by {err}")
    del peer_result
    runs = {
        "ours_1_thread": lambda: robot.shape(euler, out=out, threads=1),
        "ours_all_threads": lambda: robot.shape(euler, out=out, threads=0),
        "numpy": lambda: ref.shape_from_euler(euler, *geometry),
    }
    seconds: dict[str, list[float]] = {name: [] for name in runs}
    for _ in range(repeats):  # interleaved
        for name, run in runs.items():
            start = time.perf_counter()
            run()
            seconds[name].append(time.perf_counter() - start)
    result = {}
    for name, s in seconds.items():
        result[name] = {"seconds": stats(s), "module_frames_per_s": frames * n / min(s),
                        "module_frames_per_s_median": frames * n / statistics.median(s)}
    return result


# ---------------------------------------------------------------- the CLI


def write_angles_csv(path: Path, n: int, rows: int, chunk: int = 36_000) -> None:
    header = ["t_s"] + [f"s{i}_{a}_deg" for i in range(n + 1) for a in ("roll", "pitch", "yaw")]
    fmt = ",".join(["%.2f"] + ["%.4f"] * (3 * (n + 1)))
    with open(path, "w") as f:
        f.write(",".join(header) + "\n")
        for first in range(0, rows, chunk):
            count = min(chunk, rows - first)
            euler = recording(n, count, seed=7, first=first)
            t = (first + np.arange(count)) / 100.0
            np.savetxt(f, np.column_stack([t, euler.reshape(count, -1)]), fmt=fmt)


def cli_timing(rows: int, repeats: int, n: int = 20) -> dict:
    exe = Path(sys.executable).with_name("snakesense")
    if not exe.exists():
        sys.exit(f"bench: {exe} not found (is snakesense installed in this environment?)")
    with tempfile.TemporaryDirectory(prefix="snakesense-bench-") as tmp:
        tmp = Path(tmp)
        robot_toml, angles, shape = tmp / "robot.toml", tmp / "angles.csv", tmp / "shape.csv"
        robot_toml.write_text(f'name = "bench-n{n}"\nmodules = {n}\nd1_mm = 25.0\nd2_mm = 25.0\n'
                              '[tool]\nxyz_mm = [0, 0, 40]\n')
        print(f"bench: writing a {rows / 360000:.2g}-hour recording ({rows} rows, n = {n}) ...", flush=True)
        write_angles_csv(angles, n, rows)
        cmd = [str(exe), "shape", str(robot_toml), str(angles), "-o", str(shape), "--quiet"]
        seconds = []
        for _ in range(repeats):
            shape.unlink(missing_ok=True)
            start = time.perf_counter()
            proc = subprocess.run(cmd, capture_output=True, text=True)
            seconds.append(time.perf_counter() - start)
            if proc.returncode != 0:
                sys.exit(f"bench: {' '.join(cmd)} exited with {proc.returncode}:\n{proc.stderr}")
        startup = []
        for _ in range(3):  # the interpreter and import cost inside each run above
            start = time.perf_counter()
            subprocess.run([str(exe), "--version"], check=True, capture_output=True)
            startup.append(time.perf_counter() - start)
        with open(shape) as f:
            written = sum(1 for _ in f) - 1
        if written != rows:
            sys.exit(f"bench: the CLI wrote {written} rows, expected {rows}")
        return {"modules": n, "rows": rows, "input_mb": angles.stat().st_size / 1e6,
                "output_mb": shape.stat().st_size / 1e6, "seconds": stats(seconds),
                "startup_seconds": stats(startup),
                "command": "snakesense shape robot.toml angles.csv -o shape.csv --quiet"}


# ---------------------------------------------------------------- report


def machine_info(c_cmd: list[str] | None) -> dict:
    cpu = cpu_model()
    info = {
        "cpu": cpu, "cores_logical": os.cpu_count(),
        "cores_usable": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
        "machine": platform.machine(), "system": platform.platform(), "python": platform.python_version(),
        "numpy": np.__version__, "pinocchio": pin.__version__, "snakesense": snakesense.__version__,
        "openblas_env": {k: v for k, v in os.environ.items() if k.startswith("OPENBLAS")},
        "time": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    if c_cmd is not None:
        version = subprocess.run([c_cmd[0], "--version"], capture_output=True, text=True).stdout.splitlines()
        info["c_compiler"] = version[0] if version else c_cmd[0]
        info["c_flags"] = " ".join(C_FLAGS)
    return info


def cell(best: float, median: float, digits: int = 2) -> str:
    return f"{best:.{digits}f} ({median:.{digits}f})"


def table(rows: list[dict], threads_all: int) -> str:
    lines = [
        "| n | ours Python µs | ours C µs | Pinocchio µs | ours/Pinocchio (time) | batch ours 1 thread "
        f"| batch ours {threads_all} threads | numpy batch | ours/numpy 1 thread | ours/numpy {threads_all} threads |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        f, b = r["per_frame"], r["batch"]
        mfs = {k: (v["module_frames_per_s"] / 1e6, v["module_frames_per_s_median"] / 1e6) for k, v in b.items()}
        lines.append(
            f"| {r['n']} | {cell(f['python_us']['min'], f['python_us']['median'])} "
            f"| {cell(f['c_us']['min'], f['c_us']['median'], 3)} "
            f"| {cell(f['pinocchio_us']['min'], f['pinocchio_us']['median'])} "
            f"| {r['ratio_ours_over_pinocchio']:.2f} "
            f"| {cell(*mfs['ours_1_thread'])} | {cell(*mfs['ours_all_threads'])} | {cell(*mfs['numpy'], 3)} "
            f"| {r['speedup_vs_numpy_1_thread']:.1f}x | {r['speedup_vs_numpy_all_threads']:.1f}x |")
    return "\n".join(lines)


def legend(batch_frames: int, threads_all: int, repeats: int, batch_repeats: int) -> str:
    return (f"Per frame: best of {repeats} interleaved repeats (median in parentheses), microseconds per call; "
            "ours = robot.shape(e, out=out) (sensor Euler angles -> joint angles and all poses), "
            "C = ss_shape_from_euler (bench/bench_core.c), Pinocchio = forwardKinematics + "
            "updateFramePlacements (joint angles -> poses). ours/Pinocchio = Python time ratio, target <= 1.0 "
            f"at n = 20. Batch: T = {batch_frames} frames, best of {batch_repeats} interleaved repeats (median), "
            f"millions of module-frames per second; {threads_all} threads = threads=0 (all cores); "
            "numpy = snakesense.estimators.reference.shape_from_euler; ours/numpy = throughput ratio, target >= 10x.")


def cli_markdown(cli: dict) -> str:
    s = cli["seconds"]
    return (f"`snakesense shape` on a {cli['rows'] / 360000:.2g}-hour recording ({cli['rows']} rows at 100 Hz, "
            f"n = {cli['modules']}, {cli['input_mb']:.0f} MB in, {cli['output_mb']:.0f} MB out): "
            f"{s['min']:.2f} s best of {len(s['repeats'])} (median {s['median']:.2f} s), "
            f"{cli['rows'] / s['min']:.0f} rows/s, as a subprocess; that includes start-up "
            f"(`snakesense --version`: {cli['startup_seconds']['min']:.2f} s).")


def _json_default(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def write_results(name: str, markdown: str, data: dict) -> None:
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / f"{name}.md").write_text(markdown + "\n")
    (RESULTS / f"{name}.json").write_text(json.dumps(data, indent=2, default=_json_default) + "\n")
    print(f"\nbench: wrote {RESULTS / f'{name}.md'} and {RESULTS / f'{name}.json'}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats, T = 10,000, a 6-minute CLI recording")
    ap.add_argument("--cli", action="store_true", help="only time the CLI on the generated recording")
    ap.add_argument("--no-cli", action="store_true", help="skip the CLI timing")
    ap.add_argument("--no-sensors", action="store_true", help="skip the sensor-network benchmark (bench_sensors.py)")
    args = ap.parse_args(argv)
    repeats, target_s = (5, 0.02) if args.quick else (15, 0.05)
    batch_frames, batch_repeats = (10_000, 3) if args.quick else (100_000, 7)
    cli_rows, cli_repeats = (36_000, 1) if args.quick else (360_000, 3)
    threads_all = os.cpu_count() or 1
    openblas = {k: v for k, v in os.environ.items() if k.startswith("OPENBLAS")}
    if openblas:
        print(f"bench: note: {' '.join(f'{k}={v}' for k, v in openblas.items())} is set (affects numpy's BLAS calls)")

    if args.cli:
        cli = cli_timing(cli_rows, cli_repeats)
        md = cli_markdown(cli)
        print(md)
        write_results("cli", md, {"machine": machine_info(None), "quick": args.quick, "cli": cli})
        return 0

    exe, c_cmd = build_c()
    print(f"bench: built {exe.relative_to(REPO)}: {' '.join(Path(c).name if c.endswith('.c') else c for c in c_cmd)}")
    rows = []
    for n in MODULES:
        print(f"bench: n = {n} ...", flush=True)
        f = per_frame(n, exe, repeats, target_s)
        b = batch(n, batch_frames, batch_repeats)
        ours1, ours_all, peer = (b[k]["module_frames_per_s"] for k in ("ours_1_thread", "ours_all_threads", "numpy"))
        rows.append({"n": n, "per_frame": f, "batch": b,
                     "ratio_ours_over_pinocchio": f["python_us"]["min"] / f["pinocchio_us"]["min"],
                     "speedup_vs_numpy_1_thread": ours1 / peer, "speedup_vs_numpy_all_threads": ours_all / peer})
    md = "\n\n".join([table(rows, threads_all), legend(batch_frames, threads_all, repeats, batch_repeats)])
    data = {"machine": machine_info(c_cmd), "quick": args.quick,
            "settings": {"modules": list(MODULES), "repeats": repeats, "target_seconds_per_repeat": target_s,
                         "batch_frames": batch_frames, "batch_repeats": batch_repeats, "threads_all": threads_all,
                         "robot": "d1 = d2 = 25 mm, joint order yx, tool (0, 0, 40) mm",
                         "c_build": " ".join(c_cmd)},
            "results": rows}
    if not args.no_cli:
        data["cli"] = cli_timing(cli_rows, cli_repeats)
        md += "\n\n" + cli_markdown(data["cli"])
    print()
    print(md)
    write_results("core", md, data)
    if not args.no_sensors:
        import bench_sensors  # bench/ is on sys.path when run as bench/run.py

        print("bench: the sensor network (bench/bench_sensors.py) ...", flush=True)
        sensors = bench_sensors.run(args.quick)
        sensors_md = bench_sensors.markdown(sensors)
        print(sensors_md)
        write_results("sensors", sensors_md, sensors)
    return 0


if __name__ == "__main__":
    sys.exit(main())
