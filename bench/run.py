"""snakesense benchmark: one command, every measurement (see bench/README.md).

    .venv/bin/python bench/run.py            # full run: n = 4, 10, 20, 50 and the CLI
    .venv/bin/python bench/run.py --quick    # fewer repeats, smaller batches and recording
    .venv/bin/python bench/run.py --cli      # only the CLI timing
    .venv/bin/python bench/run.py --no-sensors  # skip the sensor network (bench/bench_sensors.py)
    .venv/bin/python bench/run.py --baseline REF  # "before" = the core and package at REF (default main;
                                                  # --quick: none)

For each n: per-frame latency of robot.shape(e, out=out) and of the allocating robot.shape(e)
from Python, of the C core (bench/bench_core.c, built here with the package's flags), of
Pinocchio's forwardKinematics + updateFramePlacements on the exported URDF, and batch
throughput (module-frames per second) of robot.shape(E) with 1 and all threads and of the
numpy peer snakesense.estimators.reference.shape_from_euler. "Before" is the same measured
on a build of the baseline commit (C: bench_core.c against its core; Python: its package, built once
into build/bench/baseline-SHA/), "after" on this tree, in the same run. Each build runs in
its own timing worker (bench/bench_worker.py); all of them and the peers alternate repeat
by repeat so that drift hits all alike; the headline is the best repeat, the median follows
in parentheses. Results: bench/results/core.md and core.json (git-ignored).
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
# The package build's flags for the core (CMake Release + interprocedural optimisation, PIC, and
# core/CMakeLists.txt's -fno-math-errno -fno-trapping-math, without which the pipeline's loops
# do not vectorise, and -ffp-contract=off).
C_FLAGS = ["-std=c99", "-O3", "-DNDEBUG", "-flto=auto", "-fno-fat-lto-objects", "-fPIC", "-fno-math-errno",
           "-fno-trapping-math", "-ffp-contract=off"]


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


def c_compiler() -> str:
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if cc is None:
        sys.exit("bench: no C compiler (cc) found")
    return cc


def build_c(core: Path = REPO / "core", exe: Path = BUILD / "bench_core") -> tuple[Path, list[str]]:
    """bench_core.c against the core at `core` (this tree's, or a baseline's), with C_FLAGS."""
    exe.parent.mkdir(parents=True, exist_ok=True)
    sources = [str(REPO / "bench" / "bench_core.c")] + sorted(str(p) for p in (core / "src").glob("*.c"))
    cmd = [c_compiler(), *C_FLAGS, "-I", str(core / "include"), *sources, "-lm", "-o", str(exe)]
    subprocess.run(cmd, check=True)
    return exe, cmd


# ---------------------------------------------------------------- the baseline ("before")


def git(*args: str, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(["git", "-C", str(REPO), *args], check=True, capture_output=True, **kw)


def build_baseline(ref: str) -> dict | None:
    """The core and the package at `ref`, built once into build/bench/baseline-SHA/ (reused after):
    bench_core against its core, and its package installed as snakesense_base (a name of its own,
    so that this tree's editable install cannot shadow it) for bench_worker.py."""
    try:
        sha = git("rev-parse", "--verify", f"{ref}^{{commit}}", text=True).stdout.strip()
    except (subprocess.CalledProcessError, FileNotFoundError):
        print(f"bench: note: no baseline: {ref} is not a commit here (not a git checkout?); "
              "the 'before' columns stay empty", flush=True)
        return None
    root = BUILD / f"baseline-{sha[:12]}"
    src, site = root / "src", root / "site"
    if not (src / "core").is_dir():
        src.mkdir(parents=True, exist_ok=True)
        tar = git("archive", "--format=tar", sha).stdout
        subprocess.run(["tar", "-x", "-C", str(src)], input=tar, check=True)
    exe, _ = build_c(src / "core", root / "bench_core")
    if not (site / "snakesense_base").is_dir():
        print(f"bench: building the baseline package at {ref} ({sha[:12]}) into {site.relative_to(REPO)} ...",
              flush=True)
        staging = root / "site-staging"
        shutil.rmtree(staging, ignore_errors=True)
        subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation",
                        "--target", str(staging), str(src)], check=True)
        site.mkdir(parents=True, exist_ok=True)
        (staging / "snakesense").rename(site / "snakesense_base")
        shutil.rmtree(staging, ignore_errors=True)
    return {"ref": ref, "sha": sha, "c_exe": exe, "site": site}


class Worker:
    """One build of the package in its own interpreter (bench/bench_worker.py), asked over pipes."""

    def __init__(self, package: str, path: Path | None = None):
        cmd = [sys.executable, str(REPO / "bench" / "bench_worker.py"), package] + ([str(path)] if path else [])
        self.name = package
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)

    def ask(self, **msg) -> dict:
        self.proc.stdin.write(json.dumps(msg) + "\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            sys.exit(f"bench: the {self.name} worker died (exit {self.proc.wait()}) on {msg}")
        reply = json.loads(line)
        if "error" in reply:
            sys.exit(f"bench: the {self.name} worker: {reply['error']}")
        return reply

    def close(self) -> None:
        if self.proc.poll() is None:
            self.ask_quit()

    def ask_quit(self) -> None:
        self.proc.stdin.write(json.dumps({"cmd": "quit"}) + "\n")
        self.proc.stdin.flush()
        self.proc.wait(timeout=30)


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


def per_frame(n: int, exes: dict[str, Path], workers: dict[str, Worker], repeats: int, target_s: float) -> dict:
    """exes and workers: "after" (this tree) and, if there is a baseline, "before"."""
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

    peer, peer_n = calibrated_timer("fk(model, data, q); ufp(model, data)",
                                    {"fk": pin.forwardKinematics, "ufp": pin.updateFramePlacements,
                                     "model": model, "data": data, "q": q}, target_s)
    calls = {(build, alloc): w.ask(cmd="calibrate", n=n, alloc=alloc, target_s=target_s)["calls"]
             for build, w in workers.items() for alloc in (False, True)}
    c_iterations = {build: max(1000, int(target_s * 1e9 / max(run_c(exe, n, 10000)[0], 1.0)))
                    for build, exe in exes.items()}
    times: dict[str, list[float]] = {"pinocchio_us": []}
    g: dict[str, np.ndarray] = {}
    for _ in range(repeats):  # interleaved: each build's Python calls, Pinocchio, each build's C, ...
        for build, w in workers.items():
            for alloc in (False, True):
                k = calls[(build, alloc)]
                reply = w.ask(cmd="frame", n=n, alloc=alloc, calls=k)
                times.setdefault(f"python{'_alloc' if alloc else ''}_{build}_us", []).append(reply["seconds"] / k * 1e6)
                g[f"python_{build}"] = np.array(reply["g_xyz_mm"])
        times["pinocchio_us"].append(peer.timeit(peer_n) / peer_n * 1e6)
        for build, exe in exes.items():
            ns, g[f"c_{build}"] = run_c(exe, n, c_iterations[build])
            times.setdefault(f"c_{build}_us", []).append(ns / 1000.0)
    for key, value in g.items():  # every build, C and Python, computes the same G
        if not np.allclose(value, out.g_xyz_mm, rtol=0, atol=1e-9):
            sys.exit(f"bench: n={n}: {key}'s G {value} differs from this process's {out.g_xyz_mm}")
    result = {key: stats(v) for key, v in times.items()}
    result.update({"calls_per_repeat": {"pinocchio": peer_n, **{f"python_{b}{'_alloc' if a else ''}": c
                                                                for (b, a), c in calls.items()},
                                        **{f"c_{b}": c for b, c in c_iterations.items()}},
                   "pinocchio_nq": model.nq, "pinocchio_frames": len(model.frames)})
    return result


# ---------------------------------------------------------------- batch throughput


def batch(n: int, frames: int, repeats: int, workers: dict[str, Worker], tmp: Path) -> dict:
    robot = bench_robot(n)
    euler = recording(n, frames, seed=n)
    path = tmp / f"euler-n{n}.npy"
    np.save(path, euler)
    geometry = (robot.d1_mm, robot.d2_mm, robot.joint_order, robot.tool.xyz_mm, robot.tool.rpy_deg)
    # Same data, same answers (checked once, outside the timing): numpy and every build to 1e-9;
    # and how far this tree's results are from the baseline's, field by field.
    peer_result = ref.shape_from_euler(euler, *geometry)
    results = {}
    for build, w in workers.items():
        w.ask(cmd="save", n=n, path=str(path), to=str(tmp / f"{build}.npz"))
        results[build] = np.load(tmp / f"{build}.npz")
        for key in ("joint_deg", "xyz_mm"):
            err = np.max(np.abs(peer_result[key] - results[build][key]))
            if err > 1e-9:
                sys.exit(f"bench: n={n}: numpy and ours ({build}) differ in {key} by {err}")
    del peer_result
    difference = {}
    if "before" in results:
        for key in ("joint_deg", "twist_deg", "xyz_mm", "p0_from_body", "rpy_deg"):
            d = np.abs(results["after"][key] - results["before"][key])
            if key == "rpy_deg":
                d = np.minimum(d, np.abs(d - 360.0))  # roll or yaw at +-180
            difference[key] = float(np.max(d))
    runs = {f"ours_{build}_{label}": (lambda w=w, t=threads: w.ask(cmd="batch", n=n, path=str(path), threads=t)["seconds"])
            for build, w in workers.items() for label, threads in (("1_thread", 1), ("all_threads", 0))}

    def numpy_run() -> float:
        start = time.perf_counter()
        ref.shape_from_euler(euler, *geometry)
        return time.perf_counter() - start

    runs["numpy"] = numpy_run  # the builds' outputs are paged in already ("save")
    seconds: dict[str, list[float]] = {name: [] for name in runs}
    for _ in range(repeats):  # interleaved
        for name, run in runs.items():
            seconds[name].append(run())
    result = {}
    for name, s in seconds.items():
        result[name] = {"seconds": stats(s), "module_frames_per_s": frames * n / min(s),
                        "module_frames_per_s_median": frames * n / statistics.median(s)}
    return {"throughput": result, "max_abs_difference_after_vs_before": difference}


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


# How a build's command line runs: this tree's through its installed entry point; the baseline's
# (installed as snakesense_base into its site directory by build_baseline) through the same main().
BASE_MAIN = "import sys; sys.path.insert(0, sys.argv.pop(1)); from snakesense_base.cli import main; sys.exit(main())"


def cli_command(build: str, baseline: dict | None) -> list[str]:
    if build == "after":
        return [str(Path(sys.executable).with_name("snakesense"))]
    return [sys.executable, "-c", BASE_MAIN, str(baseline["site"])]


# A small launcher in between: a child forked from this (large) process would carry its resident
# memory into ru_maxrss (Linux keeps the high-water mark across fork and exec), so a fresh
# interpreter forks the command, waits for it with os.wait4 and prints seconds, peak RSS and status.
LAUNCHER = """
import json, os, subprocess, sys, time
with open(sys.argv[1], "wb") as err:
    start = time.perf_counter()
    proc = subprocess.Popen(sys.argv[2:], stdout=subprocess.DEVNULL, stderr=err)
    _, status, usage = os.wait4(proc.pid, 0)
    seconds = time.perf_counter() - start
print(json.dumps({"seconds": seconds, "maxrss_kb": usage.ru_maxrss, "status": os.waitstatus_to_exitcode(status)}))
"""


def measured_run(cmd: list[str]) -> tuple[float, float, str]:
    """Run cmd as a child of a small launcher: (wall seconds, its peak RSS in MB from os.wait4, stderr);
    exits on failure."""
    with tempfile.NamedTemporaryFile(prefix="snakesense-bench-", suffix=".err") as err:
        done = subprocess.run([sys.executable, "-c", LAUNCHER, err.name, *cmd], capture_output=True, text=True,
                              check=True)
        result = json.loads(done.stdout)
        stderr = Path(err.name).read_text(errors="replace")
    if result["status"] != 0:
        sys.exit(f"bench: {' '.join(cmd)} exited with {result['status']}:\n{stderr}")
    return result["seconds"], result["maxrss_kb"] / 1024.0, stderr  # ru_maxrss: KB on Linux


def file_digest(path: Path) -> str:
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 22), b""):
            h.update(block)
    return h.hexdigest()


def cli_timing(rows: int, repeats: int, baseline: dict | None, n: int = 20,
               simulate_s: tuple[float, float] = (60.0, 1800.0)) -> dict:
    """`snakesense shape` on a generated recording (seconds, peak RSS) and `snakesense simulate` of a short
    and a long run (seconds, peak RSS), for this tree ("after") and the baseline ("before"), repeats
    interleaved build by build; the outputs of the two builds are compared byte for byte."""
    exe = Path(sys.executable).with_name("snakesense")
    if not exe.exists():
        sys.exit(f"bench: {exe} not found (is snakesense installed in this environment?)")
    builds = ["after"] + (["before"] if baseline is not None else [])
    with tempfile.TemporaryDirectory(prefix="snakesense-bench-") as tmp:
        tmp = Path(tmp)
        robot_toml, angles = tmp / "robot.toml", tmp / "angles.csv"
        robot_toml.write_text(f'name = "bench-n{n}"\nmodules = {n}\nd1_mm = 25.0\nd2_mm = 25.0\n'
                              '[tool]\nxyz_mm = [0, 0, 40]\n')
        print(f"bench: writing a {rows / 360000:.2g}-hour recording ({rows} rows, n = {n}) ...", flush=True)
        write_angles_csv(angles, n, rows)
        shape = {b: {"seconds": [], "peak_rss_mb": []} for b in builds}
        digests = {}
        for r in range(repeats):
            for b in builds:
                out = tmp / f"shape-{b}.csv"
                out.unlink(missing_ok=True)
                print(f"bench: shape, {b}, repeat {r + 1}/{repeats} ...", flush=True)
                sec, rss, _ = measured_run(cli_command(b, baseline) + ["shape", str(robot_toml), str(angles), "-o",
                                                                      str(out), "--quiet"])
                shape[b]["seconds"].append(sec)
                shape[b]["peak_rss_mb"].append(rss)
                if r == 0:
                    with open(out) as f:
                        written = sum(1 for _ in f) - 1
                    if written != rows:
                        sys.exit(f"bench: the {b} CLI wrote {written} rows, expected {rows}")
                    digests[b] = file_digest(out)
                out.unlink()
        startup = {b: [] for b in builds}
        for _ in range(3):  # the interpreter and import cost inside each run above
            for b in builds:
                startup[b].append(measured_run(cli_command(b, baseline) + ["--version"])[0])
        simulate = {b: {} for b in builds}
        sim_digests = {}
        for seconds in simulate_s:
            for b in builds:
                out = tmp / f"sim-{b}.csv"
                print(f"bench: simulate --seconds {seconds:g}, {b} ...", flush=True)
                sec, rss, _ = measured_run(cli_command(b, baseline) + ["simulate", str(robot_toml), "--seconds",
                                                                      f"{seconds:g}", "-o", str(out), "--quiet"])
                simulate[b][f"{seconds:g}"] = {"seconds": sec, "peak_rss_mb": rss}
                if seconds == simulate_s[0]:
                    sim_digests[b] = file_digest(out)
                out.unlink()
        result = {"modules": n, "rows": rows, "input_mb": angles.stat().st_size / 1e6,
                  "builds": builds, "baseline": None if baseline is None else {"ref": baseline["ref"],
                                                                               "sha": baseline["sha"]},
                  "shape": {b: {"seconds": stats(v["seconds"]), "peak_rss_mb": max(v["peak_rss_mb"]),
                                "peak_rss_mb_repeats": v["peak_rss_mb"]} for b, v in shape.items()},
                  "startup_seconds": {b: stats(v) for b, v in startup.items()},
                  "simulate": simulate, "simulate_seconds": list(simulate_s),
                  "shape_output_identical": len(set(digests.values())) == 1 if len(digests) > 1 else None,
                  "simulate_output_identical": len(set(sim_digests.values())) == 1 if len(sim_digests) > 1 else None,
                  "command": "snakesense shape robot.toml angles.csv -o shape.csv --quiet; "
                             "snakesense simulate robot.toml --seconds S -o angles.csv --quiet"}
        return result


# ---------------------------------------------------------------- report


def cpu_flags(wanted: tuple[str, ...] = ("sse2", "avx", "avx2", "fma", "avx512f", "avx512dq", "avx512vl",
                                          "avx512bw")) -> list[str]:
    """Which of the SIMD extensions the core's variants care about this CPU reports."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                have = set(line.split(":", 1)[1].split())
                return [f for f in wanted if f in have]
    except OSError:
        pass
    return []


def machine_info(c_cmd: list[str] | None) -> dict:
    cpu = cpu_model()
    info = {
        "cpu": cpu, "cpu_simd_flags": cpu_flags(), "core_simd_variant": getattr(snakesense._core, "SIMD", None),
        "cores_logical": os.cpu_count(),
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


def stat_cell(d: dict, key: str, digits: int = 2) -> str:
    return cell(d[key]["min"], d[key]["median"], digits) if key in d else "–"


def ratio(d: dict, num: str, den: str, digits: int = 2, suffix: str = "") -> str:
    return f"{d[num]['min'] / d[den]['min']:.{digits}f}{suffix}" if num in d and den in d else "–"


def frame_table(rows: list[dict]) -> str:
    lines = ["| n | Python µs before | Python µs after | after/Pinocchio | alloc µs before | alloc µs after "
             "| alloc after/Pinocchio | Pinocchio µs | C µs before | C µs after | C before/after |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        f = r["per_frame"]
        lines.append(
            f"| {r['n']} | {stat_cell(f, 'python_before_us')} | {stat_cell(f, 'python_after_us')} "
            f"| {ratio(f, 'python_after_us', 'pinocchio_us')} | {stat_cell(f, 'python_alloc_before_us')} "
            f"| {stat_cell(f, 'python_alloc_after_us')} | {ratio(f, 'python_alloc_after_us', 'pinocchio_us')} "
            f"| {stat_cell(f, 'pinocchio_us')} | {stat_cell(f, 'c_before_us', 3)} | {stat_cell(f, 'c_after_us', 3)} "
            f"| {ratio(f, 'c_before_us', 'c_after_us', 2, 'x')} |")
    return "\n".join(lines)


def batch_table(rows: list[dict], threads_all: int) -> str:
    lines = [f"| n | before 1 thread | after 1 thread | before {threads_all} threads | after {threads_all} threads "
             f"| numpy | after/numpy 1 thread | after/numpy {threads_all} threads | before/numpy 1 thread "
             "| max \\|after − before\\| |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        t = r["batch"]["throughput"]

        def mfs(key: str, digits: int = 2) -> str:
            return cell(t[key]["module_frames_per_s"] / 1e6, t[key]["module_frames_per_s_median"] / 1e6,
                        digits) if key in t else "–"

        def speedup(key: str) -> str:
            return f"{t[key]['module_frames_per_s'] / t['numpy']['module_frames_per_s']:.1f}x" if key in t else "–"

        diff = r["batch"]["max_abs_difference_after_vs_before"]
        lines.append(
            f"| {r['n']} | {mfs('ours_before_1_thread')} | {mfs('ours_after_1_thread')} "
            f"| {mfs('ours_before_all_threads')} | {mfs('ours_after_all_threads')} | {mfs('numpy', 3)} "
            f"| {speedup('ours_after_1_thread')} | {speedup('ours_after_all_threads')} "
            f"| {speedup('ours_before_1_thread')} | {max(diff.values()):.2g} |" if diff else
            f"| {r['n']} | – | {mfs('ours_after_1_thread')} | – | {mfs('ours_after_all_threads')} | {mfs('numpy', 3)} "
            f"| {speedup('ours_after_1_thread')} | {speedup('ours_after_all_threads')} | – | – |")
    return "\n".join(lines)


def targets(rows: list[dict]) -> str:
    """Issue 15's targets 1 and 2 at n = 20, from the best repeats of this run."""
    r = next((r for r in rows if r["n"] == 20), None)
    if r is None:
        return ""
    f, t = r["per_frame"], r["batch"]["throughput"]
    checks = [("robot.shape(e, out=out) <= 0.5x Pinocchio", f["python_after_us"]["min"] / f["pinocchio_us"]["min"], 0.5,
               "x", False),
              ("robot.shape(e) <= 1.0x Pinocchio", f["python_alloc_after_us"]["min"] / f["pinocchio_us"]["min"], 1.0,
               "x", False),
              ("batch, 1 thread >= 25x numpy",
               t["ours_after_1_thread"]["module_frames_per_s"] / t["numpy"]["module_frames_per_s"], 25.0, "x", True)]
    if "c_before_us" in f:
        checks.insert(0, ("C <= 1/3 of before", f["c_after_us"]["min"] / f["c_before_us"]["min"], 1 / 3, "", False))
    parts = [f"{what}: {value:.2f}{unit} ({'met' if (value >= bound if higher else value <= bound) else 'NOT met'})"
             for what, value, bound, unit, higher in checks]
    return "Targets at n = 20 (issue 15, best repeats): " + "; ".join(parts) + "."


def legend(batch_frames: int, threads_all: int, repeats: int, batch_repeats: int, baseline: dict | None) -> str:
    before = (f"before = {baseline['ref']} ({baseline['sha'][:12]}), built here side by side with the same flags"
              if baseline else "no baseline (--baseline none)")
    return (f"{before}; after = this tree. Per frame: best of {repeats} interleaved repeats (median in "
            "parentheses), microseconds per call; Python = robot.shape(e, out=out) with out preallocated, alloc = "
            "robot.shape(e) (a new Shape per call), both sensor Euler angles -> joint angles and all poses; "
            "C = ss_shape_from_euler (bench/bench_core.c); Pinocchio = forwardKinematics + updateFramePlacements "
            "(joint angles -> poses). Ratios are of best repeats. "
            f"Batch: T = {batch_frames} frames, best of {batch_repeats} interleaved repeats (median), "
            f"millions of module-frames per second; {threads_all} threads = threads=0 (all cores); "
            "numpy = snakesense.estimators.reference.shape_from_euler; last column: the largest difference "
            "between after's and before's outputs on the batch (degrees, mm, matrix entries).")


def cli_markdown(cli: dict) -> str:
    hours = cli["rows"] / 360000
    short, long_ = (f"{x:g}" for x in cli["simulate_seconds"])
    rows = ["| build | shape: s (best of %d, median) | shape: peak RSS MB | start-up s | simulate %s s: s, MB | "
            "simulate %s s: s, MB | simulate RSS ratio |" % (len(cli["shape"]["after"]["seconds"]["repeats"]), short,
                                                             long_),
            "|---|---|---|---|---|---|---|"]
    for b in cli["builds"]:
        s, sim = cli["shape"][b], cli["simulate"][b]
        ratio = sim[long_]["peak_rss_mb"] / sim[short]["peak_rss_mb"]
        name = b if b == "after" else f"before ({cli['baseline']['ref']}, {cli['baseline']['sha'][:12]})"
        rows.append(f"| {name} | {s['seconds']['min']:.2f} ({s['seconds']['median']:.2f}) | {s['peak_rss_mb']:.0f} | "
                    f"{cli['startup_seconds'][b]['min']:.2f} | {sim[short]['seconds']:.1f}, "
                    f"{sim[short]['peak_rss_mb']:.0f} | {sim[long_]['seconds']:.1f}, {sim[long_]['peak_rss_mb']:.0f} | "
                    f"{ratio:.2f} |")
    after = cli["shape"]["after"]
    sim = cli["simulate"]["after"]
    ratio = sim[long_]["peak_rss_mb"] / sim[short]["peak_rss_mb"]
    met = (after["seconds"]["min"] <= 4.0, after["peak_rss_mb"] < 300.0, abs(ratio - 1.0) <= 0.30)
    same = ""
    if cli["shape_output_identical"] is not None:
        same = (f" The outputs of the two builds are {'byte for byte the same' if cli['shape_output_identical'] else 'DIFFERENT'}"
                f" (shape) and {'the same' if cli['simulate_output_identical'] else 'DIFFERENT'} (simulate {short} s).")
    return ("\n".join(rows) + "\n\n"
            f"`snakesense shape` on a {hours:.2g}-hour recording ({cli['rows']} rows at 100 Hz, n = {cli['modules']}, "
            f"{cli['input_mb']:.0f} MB in) as a subprocess, start-up included (`snakesense --version` alone: the "
            f"start-up column); peak RSS from os.wait4; `snakesense simulate` of {short} s and {long_} s at n = "
            f"{cli['modules']} to ANGLES.csv.{same} Targets (issue 15, 1-hour file): shape <= 4 s "
            f"{'met' if met[0] else 'NOT met'} ({after['seconds']['min']:.2f} s), peak RSS < 300 MB "
            f"{'met' if met[1] else 'NOT met'} ({after['peak_rss_mb']:.0f} MB), simulate {short} s vs {long_} s "
            f"peak RSS within 30% {'met' if met[2] else 'NOT met'} (ratio {ratio:.2f}).")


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
    ap.add_argument("--baseline", metavar="REF",
                    help="git commit for the 'before' columns, built side by side (default: main, with --quick "
                         "none; none: skip)")
    args = ap.parse_args(argv)
    repeats, target_s = (5, 0.02) if args.quick else (15, 0.05)
    batch_frames, batch_repeats = (10_000, 3) if args.quick else (100_000, 7)
    cli_rows, cli_repeats = (36_000, 1) if args.quick else (360_000, 3)
    threads_all = os.cpu_count() or 1
    openblas = {k: v for k, v in os.environ.items() if k.startswith("OPENBLAS")}
    if openblas:
        print(f"bench: note: {' '.join(f'{k}={v}' for k, v in openblas.items())} is set (affects numpy's BLAS calls)")

    simulate_s = (60.0, 180.0) if args.quick else (60.0, 1800.0)
    if args.cli:
        ref = args.baseline or ("none" if args.quick else "main")
        baseline = None if ref.lower() == "none" else build_baseline(ref)
        cli = cli_timing(cli_rows, cli_repeats, baseline, simulate_s=simulate_s)
        md = cli_markdown(cli)
        print(md)
        write_results("cli", md, {"machine": machine_info(None), "quick": args.quick, "cli": cli})
        return 0

    exe, c_cmd = build_c()
    print(f"bench: built {exe.relative_to(REPO)}: {' '.join(Path(c).name if c.endswith('.c') else c for c in c_cmd)}")
    ref = args.baseline or ("none" if args.quick else "main")
    baseline = None if ref.lower() == "none" else build_baseline(ref)
    exes = {"after": exe}
    workers = {"after": Worker("snakesense")}
    if baseline is not None:
        print(f"bench: before = {baseline['ref']} ({baseline['sha'][:12]})", flush=True)
        exes["before"] = baseline["c_exe"]
        workers["before"] = Worker("snakesense_base", baseline["site"])
    rows = []
    try:
        with tempfile.TemporaryDirectory(prefix="snakesense-bench-") as tmp:
            for n in MODULES:
                print(f"bench: n = {n} ...", flush=True)
                f = per_frame(n, exes, workers, repeats, target_s)
                b = batch(n, batch_frames, batch_repeats, workers, Path(tmp))
                rows.append({"n": n, "per_frame": f, "batch": b})
    finally:
        for w in workers.values():
            w.close()
    cpu = (f"Machine: {cpu_model()}, {os.cpu_count()} logical cores; SIMD flags: {' '.join(cpu_flags()) or 'none'}; "
           f"the core's pipeline runs its {getattr(snakesense._core, 'SIMD', 'portable')} variant here.")
    md = "\n\n".join([frame_table(rows), batch_table(rows, threads_all), targets(rows),
                       legend(batch_frames, threads_all, repeats, batch_repeats, baseline), cpu])
    data = {"machine": machine_info(c_cmd), "quick": args.quick,
            "settings": {"modules": list(MODULES), "repeats": repeats, "target_seconds_per_repeat": target_s,
                         "batch_frames": batch_frames, "batch_repeats": batch_repeats, "threads_all": threads_all,
                         "robot": "d1 = d2 = 25 mm, joint order yx, tool (0, 0, 40) mm",
                         "c_build": " ".join(c_cmd),
                         "baseline": None if baseline is None else {"ref": baseline["ref"], "sha": baseline["sha"]}},
            "results": rows}
    if not args.no_cli:
        data["cli"] = cli_timing(cli_rows, cli_repeats, baseline, simulate_s=simulate_s)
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
