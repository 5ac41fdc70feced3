"""snakesense over Zenoh and into files: what publishing, subscribing and logging cost (docs/distributed.md).

    .venv/bin/python bench/bench_distributed.py            # everything (about 6 minutes)
    .venv/bin/python bench/bench_distributed.py --only latency,cpu,robots,files --seconds 20

n = 20 modules (21 sensors) at 100 Hz, on loopback only (explicit tcp/127.0.0.1 endpoints, multicast
scouting off). The robot is `snakesense run --source replay:ANGLES.csv --no-server --publish zenoh`
in a child process (an angles CSV replayed in real time: 21 samples every 10 ms).

- latency: this process subscribes to snakesense/ROBOT/shape; per frame, the frame's result ready
  time (the frame's attachment, the publisher's CLOCK_MONOTONIC, shared on one machine) -> the
  subscriber's callback: p50 / p99 / max; the samples' batches likewise from their sent_s. Also with a
  second subscriber whose callback sleeps 50 ms per frame (a slow subscriber), and the publisher's own
  pipeline figures (arrival -> result p50/p99, cycle p99, overruns) with and without --publish.
- cpu: user + system CPU of the child over the run, % of one core: no publishing, publishing with no
  subscriber, publishing to one subscriber.
- robots: 10 publishers at once (10 robots of n = 20), one subscriber to snakesense/*/shape: frames per
  second received in all, per robot, lost frames (sequence gaps), latency p50 / p99.
- files: a 1-hour recording at 100 Hz (360,000 frames of n = 20): the writers of SHAPE + ANGLES as CSV
  (the recorder's), Parquet (zstd) and MCAP (zstd; samples, frame documents and /tf), seconds and MB.

Writes bench/results/distributed.md (git-ignored: numbers belong to a machine and a day).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from snakesense import Robot  # noqa: E402
from snakesense.io.samples import decode_samples  # noqa: E402
from snakesense.sources.zenoh import ZenohOptions, release_session, shared_session  # noqa: E402

N = 20
RATE_HZ = 100.0


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def make_inputs(tmp: Path, seconds: float, names: list[str]) -> tuple[Path, dict[str, Path]]:
    """A loopback Zenoh configuration, robot files and a smooth random angles CSV of `seconds`."""
    (tmp / "loopback.json5").write_text("{ scouting: { multicast: { enabled: false } } }\n")
    robots = {}
    for name in names:
        robots[name] = tmp / f"{name}.toml"
        robots[name].write_text(f'name = "{name}"\nmodules = {N}\nd1_mm = 25.0\nd2_mm = 25.0\n')
    rows = int(seconds * RATE_HZ)
    t = np.arange(rows) / RATE_HZ
    rng = np.random.default_rng(0)
    phase = rng.uniform(0, 2 * np.pi, (N + 1, 3))
    angles = 20 * np.sin(2 * np.pi * 0.2 * t[:, None, None] + phase[None])
    header = "t_s," + ",".join(f"s{i}_{a}_deg" for i in range(N + 1) for a in ("roll", "pitch", "yaw"))
    body = "\n".join(",".join([f"{tt:.2f}"] + [f"{v:.4f}" for v in row.ravel()]) for tt, row in zip(t, angles))
    (tmp / "angles.csv").write_text(header + "\n" + body + "\n")
    return tmp / "angles.csv", robots


def publisher(robot: Path, csv: Path, conf: Path, *, publish: bool, listen: int | None = None,
              connect: int | None = None, seconds: float, record: Path | None = None) -> subprocess.Popen:
    args = [sys.executable, "-m", "snakesense", "run", str(robot), "--source", f"replay:{csv}", "--no-server",
            "--seconds", str(seconds), "--zenoh-config", str(conf),
            "--zenoh-listen", f"tcp/127.0.0.1:{listen or 0}"]
    if publish:
        args += ["--publish", "zenoh"]
    if connect is not None:
        args += ["--zenoh-connect", f"tcp/127.0.0.1:{connect}"]
    return subprocess.Popen(args, stderr=subprocess.PIPE, text=True)


def child_cpu(proc: subprocess.Popen, timeout: float) -> tuple[float, float, str]:
    """(cpu seconds, wall seconds, stderr) of a child from start to exit."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.monotonic()
    _, err = proc.communicate(timeout=timeout)
    wall = time.monotonic() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), wall, err


def pct(values: list[float]) -> str:
    if not values:
        return "-"
    p50, p99 = np.percentile(values, [50, 99])
    return f"{p50:.3f} / {p99:.3f} / {max(values):.3f}"


def summary_line(stderr: str) -> str:
    lines = [l for l in stderr.splitlines() if " frames in " in l]
    return lines[-1].removeprefix("snakesense: ") if lines else stderr.strip()[-200:]


class Subscriber:
    """Frames (and sample batches) of snakesense/KEY received in this process, with their latency."""

    def __init__(self, session, key: str, *, slow_s: float = 0.0, samples: bool = False, warmup_s: float = 2.0):
        self.latency_ms: list[float] = []
        self.samples_ms: list[float] = []
        self.frames: dict[str, list[int]] = {}
        self.slow_s = slow_s
        self._since = time.monotonic() + warmup_s
        self._lock = threading.Lock()
        self.subs = [session.declare_subscriber(f"snakesense/{key}/shape", self._frame)]
        if samples:
            self.subs.append(session.declare_subscriber(f"snakesense/{key}/samples", self._samples))

    def _frame(self, sample) -> None:
        now = time.monotonic()
        data = sample.payload.to_bytes()
        if now >= self._since:
            ready = struct.unpack("<d", sample.attachment.to_bytes())[0]
            seq = int(data[data.index(b'"seq":') + 6:data.index(b",", data.index(b'"seq":'))])
            with self._lock:
                self.latency_ms.append((now - ready) * 1000)
                self.frames.setdefault(str(sample.key_expr), []).append(seq)
        if self.slow_s:
            time.sleep(self.slow_s)

    def _samples(self, sample) -> None:
        now = time.monotonic()
        batch = decode_samples(sample.payload.to_bytes())
        if now >= self._since and batch.records:
            self.samples_ms.append((now - batch.sent_s) * 1000)

    def close(self) -> None:
        for s in self.subs:
            s.undeclare()


def bench_latency(tmp: Path, csv: Path, robots: dict, seconds: float, out: list[str]) -> None:
    conf = tmp / "loopback.json5"
    robot = robots["r0"]
    out += ["## Latency at 100 Hz, n = 20, two processes", "",
            "| case | result ready -> received, ms p50 / p99 / max | sample batch sent -> received, ms "
            "p50 / p99 / max | publisher's pipeline (its summary) |", "|---|---|---|---|"]
    for case in ("one subscriber", "one subscriber + a slow one (50 ms per frame, its own session)"):
        port = free_port()
        proc = publisher(robot, csv, conf, publish=True, listen=port, seconds=seconds)
        time.sleep(1.0)
        sessions = [shared_session(ZenohOptions(str(conf), connect=(f"tcp/127.0.0.1:{port}",),
                                                listen=(f"tcp/127.0.0.1:{free_port()}",))) for _ in range(2)]
        sub = Subscriber(sessions[0], "r0", samples=True)
        slow = Subscriber(sessions[1], "r0", slow_s=0.05) if "slow" in case else None
        _, _, err = child_cpu(proc, seconds + 60)
        time.sleep(0.3)
        sub.close()
        if slow:
            slow.close()
        for session in sessions:
            release_session(session)
        out.append(f"| {case} | {pct(sub.latency_ms)} ({len(sub.latency_ms)} frames) | {pct(sub.samples_ms)} | "
                   f"{summary_line(err)} |")
    proc = publisher(robot, csv, conf, publish=False, seconds=seconds)
    _, _, err = child_cpu(proc, seconds + 60)
    out.append(f"| no --publish (baseline) | - | - | {summary_line(err)} |")
    out.append("")


def bench_cpu(tmp: Path, csv: Path, robots: dict, seconds: float, out: list[str]) -> None:
    conf = tmp / "loopback.json5"
    out += ["## CPU of the robot's process (n = 20, 100 Hz, replay), % of one core over the whole run", "",
            "| case | CPU % | wall s |", "|---|---|---|"]
    for case in ("no --publish", "--publish zenoh, no subscriber", "--publish zenoh, one subscriber"):
        session = sub = None
        port = None
        if "one subscriber" in case:
            port = free_port()
            session = shared_session(ZenohOptions(str(conf), listen=(f"tcp/127.0.0.1:{port}",)))
            sub = Subscriber(session, "r0")
        proc = publisher(robots["r0"], csv, conf, publish="publish" in case and "no --" not in case,
                         connect=port, seconds=seconds)
        cpu, wall, _ = child_cpu(proc, seconds + 60)
        if sub:
            sub.close()
            release_session(session)
        out.append(f"| {case} | {100 * cpu / wall:.1f} | {wall:.1f} |")
    out.append("")


def bench_robots(tmp: Path, csv: Path, robots: dict, seconds: float, out: list[str]) -> None:
    conf = tmp / "loopback.json5"
    port = free_port()
    session = shared_session(ZenohOptions(str(conf), listen=(f"tcp/127.0.0.1:{port}",)))
    sub = Subscriber(session, "*", warmup_s=4.0)
    procs = [publisher(path, csv, conf, publish=True, connect=port, seconds=seconds) for path in robots.values()]
    t0 = time.monotonic()
    for p in procs:
        p.communicate(timeout=seconds + 120)
    span = time.monotonic() - t0 - 4.0
    time.sleep(0.3)
    sub.close()
    release_session(session)
    total = sum(len(v) for v in sub.frames.values())
    lost = sum(int(np.sum(np.diff(v) - 1)) for v in sub.frames.values() if len(v) > 1)
    per = [len(v) for v in sub.frames.values()]
    out += [f"## {len(robots)} robots (n = 20, 100 Hz each) on one machine, one subscriber to snakesense/*/shape", "",
            "| robots received | frames/s in all | frames per robot (min..max) | lost (seq gaps) | latency ms "
            "p50 / p99 / max |", "|---|---|---|---|---|",
            f"| {len(sub.frames)} | {total / span:.0f} | {min(per)}..{max(per)} | {lost} | {pct(sub.latency_ms)} |",
            f"\n(measured over the {span:.1f} s after a 4 s start-up; the 10 publishers and the subscriber share "
            f"{os.cpu_count()} cores)", ""]


def bench_files(tmp: Path, out: list[str], hours: float) -> None:
    from snakesense.io.csv import ShapeWriter, angles_header, format_csv_rows
    from snakesense.io.mcap import McapLog
    from snakesense.io.parquet import ShapeParquetWriter, write_angles_parquet

    robot = Robot(N, name="r")
    frames = int(hours * 3600 * RATE_HZ)
    chunk = 20000
    rng = np.random.default_rng(1)
    t_all = np.arange(frames) / RATE_HZ
    out += [f"## Writing a {hours:g}-hour recording at 100 Hz, n = 20 ({frames:,} frames): angles and shape", "",
            "| writer | seconds | frames/s | MB |", "|---|---|---|---|"]
    results = {}
    for name in ("CSV (angles.csv + shape.csv)", "Parquet (angles + shape, zstd)", "MCAP (zstd: samples, frames, /tf)"):
        target = tmp / name.split()[0].lower()
        target.mkdir(exist_ok=True)
        elapsed = 0.0
        writer_a = writer_s = log = None
        for k in range(0, frames, chunk):
            t = t_all[k:k + chunk]
            angles = rng.uniform(-30, 30, (len(t), N + 1, 3))
            shape = robot.shape(angles)  # not timed: the writers' work only
            start = time.perf_counter()
            if name.startswith("CSV"):
                if writer_s is None:
                    writer_a = open(target / "angles.csv", "wb")
                    writer_a.write((",".join(angles_header(robot)) + "\n").encode())
                    writer_s = ShapeWriter(open(target / "shape.csv", "wb"), robot)
                writer_a.write(format_csv_rows(np.column_stack([t, angles.reshape(len(t), -1)]), True))
                writer_s.write(t, shape)
            elif name.startswith("Parquet"):
                if writer_s is None:
                    writer_s = ShapeParquetWriter(target / "shape.parquet", robot)
                    writer_a = []
                writer_s.write(t, shape)
                write_angles_parquet(target / f"angles-{k // chunk:05d}.parquet", robot, t, angles)
            else:
                if log is None:
                    log = McapLog(robot, target / "run.mcap")
                log.write_table(t, angles, shape)
            elapsed += time.perf_counter() - start
        start = time.perf_counter()
        if name.startswith("CSV"):
            writer_a.close()
            writer_s.file.close()
        elif name.startswith("Parquet"):
            writer_s.close()
        else:
            log.close()
        elapsed += time.perf_counter() - start
        size = sum(f.stat().st_size for f in target.iterdir()) / 1e6
        results[name] = elapsed
        out.append(f"| {name} | {elapsed:.1f} | {frames / elapsed:,.0f} | {size:.0f} |")
        for f in target.iterdir():
            f.unlink()
    out.append("")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", default="latency,cpu,robots,files")
    parser.add_argument("--seconds", type=float, default=20.0, help="length of each live run")
    parser.add_argument("--hours", type=float, default=1.0, help="length of the recording of the files bench")
    args = parser.parse_args()
    parts = set(args.only.split(","))
    out = ["# snakesense distributed benchmark", "",
           f"{time.strftime('%Y-%m-%d %H:%M')}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}; "
           f"eclipse-zenoh {__import__('zenoh').__version__ if hasattr(__import__('zenoh'), '__version__') else ''}",
           ""]
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        names = [f"r{k}" for k in range(10)]
        csv, robots = make_inputs(tmp, args.seconds + 10, names)
        if "latency" in parts:
            bench_latency(tmp, csv, robots, args.seconds, out)
            print("\n".join(out), flush=True)
        if "cpu" in parts:
            bench_cpu(tmp, csv, robots, args.seconds, out)
        if "robots" in parts:
            bench_robots(tmp, csv, robots, args.seconds, out)
        if "files" in parts:
            bench_files(tmp, out, args.hours)
    text = "\n".join(out) + "\n"
    results = ROOT / "bench" / "results"
    results.mkdir(exist_ok=True)
    (results / "distributed.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
