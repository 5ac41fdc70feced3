"""snakesense over Zenoh and into files: what publishing, subscribing and logging cost (docs/distributed.md).

    .venv/bin/python bench/bench_distributed.py                 # everything, 3 rounds (about 25 minutes)
    .venv/bin/python bench/bench_distributed.py --quick         # every part once, short (under a minute)
    .venv/bin/python bench/bench_distributed.py --only latency,cpu --repeats 5
    .venv/bin/python bench/bench_distributed.py --render bench/results/distributed.json   # the tables again

n = 20 modules (21 sensors) at 100 Hz, on loopback only (explicit tcp/127.0.0.1 endpoints, multicast
scouting off). The robot is `snakesense run --source replay:ANGLES.csv --no-server --publish zenoh` in a
child process (an angles CSV replayed in real time: 21 samples every 10 ms).

- latency: this process subscribes to snakesense/ROBOT/shape; per frame, the frame's result ready
  time (the frame's attachment, the publisher's CLOCK_MONOTONIC, shared on one machine) -> the
  subscriber's callback: p50 / p99 / max; the samples' batches likewise from their attachment (sent). Also with a
  second subscriber whose callback sleeps 50 ms per frame (a slow subscriber), and the publisher's own
  pipeline latency (arrival -> result p50 / p99, from its summary) next to a run without --publish.
- cpu: user + system CPU of the child over its whole run, % of one core: no publishing, publishing with
  no subscriber, publishing to one subscriber.
- robots: 10 publishers at once (10 robots of n = 20), one subscriber to snakesense/*/shape: over a window
  in which all of them run, frames per second received in all, the fewest and most per robot, lost frames
  (sequence gaps) and latency p50 / p99.
- files: a 1-hour recording at 100 Hz (360,000 frames of n = 20) written by the writers of angles and
  shape: CSV (the recorder's and `shape`'s formatting), Parquet (zstd; AnglesParquetWriter and
  ShapeParquetWriter) and MCAP (zstd; a sample batch, a frame document and /tf per frame: McapLog); the
  writers' own seconds (the shape is computed beforehand, untimed) and the files' size.

The machine may be shared: every part runs --repeats rounds, the cases interleaved within each round
(so that other load hits them alike), and reports the best round and the median. Writes
bench/results/distributed.md and .json (git-ignored: numbers belong to a machine and a day).
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import os
import re
import resource
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Callable

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "bench"))

from common import cpu_model  # noqa: E402
from snakesense import Robot  # noqa: E402
from snakesense.io.samples import decode_samples  # noqa: E402
from snakesense.sources.zenoh import ZenohOptions, release_session, shared_session  # noqa: E402

N = 20
RATE_HZ = 100.0
SLOW_S = 0.05        # the slow subscriber's time per frame
START_S = 1.0        # a publisher is given this long to listen before a subscriber connects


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
              connect: int | None = None, seconds: float) -> subprocess.Popen:
    args = [sys.executable, "-m", "snakesense", "run", str(robot), "--source", f"replay:{csv}", "--no-server",
            "--seconds", str(seconds), "--zenoh-config", str(conf),
            "--zenoh-listen", f"tcp/127.0.0.1:{listen or 0}"]
    if publish:
        args += ["--publish", "zenoh"]
    if connect is not None:
        args += ["--zenoh-connect", f"tcp/127.0.0.1:{connect}"]
    return subprocess.Popen(args, stderr=subprocess.PIPE, text=True)


def child_cpu(proc: subprocess.Popen, timeout: float) -> tuple[float, float, str]:
    """(cpu seconds, wall seconds, stderr) of a child from now to its exit (the only child running)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.monotonic()
    _, err = proc.communicate(timeout=timeout)
    wall = time.monotonic() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise RuntimeError(f"the publisher failed ({proc.returncode}): {err[-2000:]}")
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), wall, err


def percentiles(values: list[float]) -> dict:
    if not values:
        return {"p50": float("nan"), "p99": float("nan"), "max": float("nan"), "count": 0}
    p50, p99 = np.percentile(values, [50, 99])
    return {"p50": float(p50), "p99": float(p99), "max": float(max(values)), "count": len(values)}


def pipeline_figures(stderr: str) -> dict:
    """The publisher's own figures from its summary line (snakesense run)."""
    line = next((l for l in reversed(stderr.splitlines()) if " frames in " in l), "")
    m = re.search(r"(\d+) frames in ([\d.]+) s \(([\d.]+) Hz.*latency p50 ([\d.]+) p99 ([\d.]+) ms", line)
    if not m:
        raise RuntimeError(f"no summary in the publisher's output: {stderr[-1000:]}")
    over = re.search(r"(\d+) overruns", line)
    skipped = re.search(r"(\d+) ticks skipped", line)
    return {"frames": int(m[1]), "rate_hz": float(m[3]), "p50": float(m[4]), "p99": float(m[5]),
            "overruns": int(over[1]) if over else 0, "skipped": int(skipped[1]) if skipped else 0}


class Subscriber:
    """Frames (and sample batches) of snakesense/KEY/... received in this process between ``start`` and
    ``end`` (time.monotonic()), with their latency; a slow one sleeps ``slow_s`` in every callback."""

    def __init__(self, session, key: str, *, start: float, end: float = float("inf"), slow_s: float = 0.0,
                 samples: bool = False):
        self.latency_ms: list[float] = []
        self.samples_ms: list[float] = []
        self.frames: dict[str, list[int]] = {}
        self.arrivals: dict[str, list[tuple[float, int, float]]] = {}  # key -> (arrival, seq, latency ms)
        self.slow_s = slow_s
        self.start, self.end = start, end
        self._lock = threading.Lock()
        self.subs = [session.declare_subscriber(f"snakesense/{key}/shape", self._frame)]
        if samples:
            self.subs.append(session.declare_subscriber(f"snakesense/{key}/samples", self._samples))

    def _frame(self, sample) -> None:
        now = time.monotonic()
        if self.start <= now <= self.end:
            data = sample.payload.to_bytes()
            ready = struct.unpack("<d", sample.attachment.to_bytes())[0]
            k = data.index(b'"seq":')
            seq = int(data[k + 6:data.index(b",", k)])
            key = str(sample.key_expr)
            with self._lock:
                self.latency_ms.append((now - ready) * 1000)
                self.frames.setdefault(key, []).append(seq)
                self.arrivals.setdefault(key, []).append((now, seq, (now - ready) * 1000))
        if self.slow_s:
            time.sleep(self.slow_s)

    def _samples(self, sample) -> None:
        now = time.monotonic()
        if self.start <= now <= self.end:
            batch = decode_samples(sample.payload.to_bytes())
            if batch.records:  # sent: the attachment, the publisher's CLOCK_MONOTONIC (sent_s is the replay's clock)
                self.samples_ms.append((now - struct.unpack("<d", sample.attachment.to_bytes())[0]) * 1000)

    def close(self) -> None:
        for s in self.subs:
            s.undeclare()


def session_for(conf: Path, *, listen: int | None = None, connect: int | None = None):
    return shared_session(ZenohOptions(str(conf), connect=() if connect is None else (f"tcp/127.0.0.1:{connect}",),
                                       listen=(f"tcp/127.0.0.1:{listen or free_port()}",)))


# ---- the parts: one round each; main() interleaves and repeats ----

LATENCY_CASES = ("one subscriber", "one subscriber + a slow one (50 ms per frame, its own session)",
                 "no --publish (baseline)")


def latency_round(tmp: Path, csv: Path, robot: Path, seconds: float, warmup_s: float) -> dict:
    conf = tmp / "loopback.json5"
    out = {}
    for case in LATENCY_CASES:
        if case.startswith("no --publish"):
            _, _, err = child_cpu(publisher(robot, csv, conf, publish=False, seconds=seconds), seconds + 60)
            out[case] = {"pipeline": pipeline_figures(err)}
            continue
        port = free_port()
        proc = publisher(robot, csv, conf, publish=True, listen=port, seconds=seconds)
        time.sleep(START_S)
        sessions = [session_for(conf, connect=port) for _ in range(2 if "slow" in case else 1)]
        start = time.monotonic() + warmup_s
        subs = [Subscriber(sessions[0], "r0", start=start, samples=True)]
        if len(sessions) > 1:
            subs.append(Subscriber(sessions[1], "r0", start=start, slow_s=SLOW_S))
        _, _, err = child_cpu(proc, seconds + 60)
        time.sleep(0.3)
        for s in subs:
            s.close()
        for session in sessions:
            release_session(session)
        out[case] = {"frames": percentiles(subs[0].latency_ms), "samples": percentiles(subs[0].samples_ms),
                     "pipeline": pipeline_figures(err)}
    return out


CPU_CASES = ("no --publish", "--publish zenoh, no subscriber", "--publish zenoh, one subscriber")


def cpu_round(tmp: Path, csv: Path, robot: Path, seconds: float) -> dict:
    conf = tmp / "loopback.json5"
    out = {}
    for case in CPU_CASES:
        session = sub = port = None
        if "one subscriber" in case:
            port = free_port()
            session = session_for(conf, listen=port)
            sub = Subscriber(session, "r0", start=0.0)
        proc = publisher(robot, csv, conf, publish=case.startswith("--publish"), connect=port, seconds=seconds)
        cpu, wall, _ = child_cpu(proc, seconds + 60)
        if sub is not None:
            sub.close()
            release_session(session)
        out[case] = {"cpu_pct": 100 * cpu / wall, "wall_s": wall,
                     "frames_received": sum(len(v) for v in sub.frames.values()) if sub else None}
    return out


def robots_round(tmp: Path, csv: Path, robots: dict, seconds: float) -> dict:
    """All publishers at once; measured over the window in which every one of them runs: from the last one's
    first frame (+ 0.5 s) to the first one's last frame (- 0.5 s)."""
    conf = tmp / "loopback.json5"
    port = free_port()
    session = session_for(conf, listen=port)
    sub = Subscriber(session, "*", start=0.0)
    procs = [publisher(path, csv, conf, publish=True, connect=port, seconds=seconds) for path in robots.values()]
    errors = []
    for p in procs:
        _, err = p.communicate(timeout=seconds + 120)
        if p.returncode != 0:
            errors.append(err[-1000:])
    time.sleep(0.3)
    sub.close()
    release_session(session)
    if errors:
        raise RuntimeError(f"{len(errors)} publishers failed: {errors[0]}")
    keys = [f"snakesense/{name}/shape" for name in robots]
    got = {k: sub.arrivals.get(k, []) for k in keys}
    start = max(v[0][0] for v in got.values() if v) + 0.5
    end = min(v[-1][0] for v in got.values() if v) - 0.5
    window = {k: [x for x in v if start <= x[0] <= end] for k, v in got.items()}
    per = [len(v) for v in window.values()]
    lost = sum(int(np.sum(np.diff([x[1] for x in v]) - 1)) for v in window.values() if len(v) > 1)
    return {"robots": len(robots), "robots_received": sum(1 for v in got.values() if v), "window_s": end - start,
            "frames_per_s": sum(per) / (end - start), "per_robot_min": min(per), "per_robot_max": max(per),
            "lost": lost, "latency": percentiles([x[2] for v in window.values() for x in v])}


FILE_WRITERS = ("CSV (angles.csv + shape.csv)", "Parquet (angles + shape, zstd)",
                "MCAP (zstd: samples, frames, /tf)")
CHUNK = 20000


def file_inputs(frames: int) -> list[tuple[np.ndarray, np.ndarray, object]]:
    """The recording in chunks: (t_s, angles (T, n+1, 3), shape), made before any writer is timed."""
    robot = Robot(N, name="r")
    rng = np.random.default_rng(1)
    t_all = np.arange(frames) / RATE_HZ
    chunks = []
    for k in range(0, frames, CHUNK):
        t = t_all[k:k + CHUNK]
        angles = np.round(rng.uniform(-30, 30, (len(t), N + 1, 3)), 4)
        chunks.append((t, angles, robot.shape(angles)))
    return chunks


def files_round(tmp: Path, chunks: list) -> dict:
    from snakesense.io.csv import ShapeWriter, angles_header, format_csv_rows
    from snakesense.io.mcap import McapLog
    from snakesense.io.parquet import AnglesParquetWriter, ShapeParquetWriter

    robot = Robot(N, name="r")
    frames = sum(len(c[0]) for c in chunks)
    out = {}
    for name in FILE_WRITERS:
        target = tmp / name.split()[0].lower()
        target.mkdir(exist_ok=True)
        start = time.perf_counter()
        if name.startswith("CSV"):
            with open(target / "angles.csv", "wb") as fa, open(target / "shape.csv", "wb") as fs:
                fa.write((",".join(angles_header(robot)) + "\n").encode())
                shapes = ShapeWriter(fs, robot)
                for t, angles, shape in chunks:
                    fa.write(format_csv_rows(np.column_stack([t, angles.reshape(len(t), -1)]), True))
                    shapes.write(t, shape)
        elif name.startswith("Parquet"):
            angles_w = AnglesParquetWriter(target / "angles.parquet", robot)
            shape_w = ShapeParquetWriter(target / "shape.parquet", robot)
            for t, angles, shape in chunks:
                angles_w.write(t, angles)
                shape_w.write(t, shape)
            angles_w.close()
            shape_w.close()
        else:
            with McapLog(robot, target / "run.mcap") as log:
                for t, angles, shape in chunks:
                    log.write_table(t, angles, shape)
        seconds = time.perf_counter() - start
        size = sum(f.stat().st_size for f in target.iterdir())
        out[name] = {"seconds": seconds, "frames_per_s": frames / seconds, "mb": size / 1e6}
        for f in target.iterdir():
            f.unlink()
    return out


# ---- rounds, best and median ----

def best_median(values: list[float], decimals: int, best: Callable = min) -> str:
    """``best (median)`` of the rounds' values, with ``decimals`` (0: a count)."""
    values = [v for v in values if v == v]
    if not values:
        return "-"
    return f"{best(values):,.{decimals}f} ({float(np.median(values)):,.{decimals}f})"


def latency_table(rounds: list[dict]) -> list[str]:
    lines = ["## Latency at 100 Hz, n = 20, two processes", "",
             "Best round (median of the rounds in parentheses), ms; a round's figures are over its frames after the "
             "warm-up.", "",
             "| case | result ready -> received p50 | p99 | max | sample batch sent -> received p50 / p99 "
             "| publisher's pipeline arrival -> result p50 / p99 | publisher's overruns / skipped ticks, by round |",
             "|---|---|---|---|---|---|---|"]
    for case in LATENCY_CASES:
        rs = [r[case] for r in rounds]
        pipe = [r["pipeline"] for r in rs]
        pipeline = f"{best_median([p['p50'] for p in pipe], 2)} / {best_median([p['p99'] for p in pipe], 2)}"
        flaws = ", ".join(f"{p['overruns']} / {p['skipped']}" for p in pipe)
        if "frames" in rs[0]:
            f, s = [r["frames"] for r in rs], [r["samples"] for r in rs]
            lines.append(f"| {case} ({int(np.median([x['count'] for x in f]))} frames a round) | "
                         f"{best_median([x['p50'] for x in f], 2)} | {best_median([x['p99'] for x in f], 2)} | "
                         f"{best_median([x['max'] for x in f], 1)} | {best_median([x['p50'] for x in s], 2)} / "
                         f"{best_median([x['p99'] for x in s], 2)} | {pipeline} | {flaws} |")
        else:
            lines.append(f"| {case} | - | - | - | - | {pipeline} | {flaws} |")
    return lines + [""]


def cpu_table(rounds: list[dict]) -> list[str]:
    lines = ["## CPU of the robot's process (n = 20, 100 Hz, replay), % of one core over its whole run", "",
             "| case | CPU %: best (median) | wall s (median) |", "|---|---|---|"]
    for case in CPU_CASES:
        rs = [r[case] for r in rounds]
        lines.append(f"| {case} | {best_median([r['cpu_pct'] for r in rs], 1)} | "
                     f"{float(np.median([r['wall_s'] for r in rs])):.1f} |")
    return lines + [""]


def robots_table(rounds: list[dict], cores: int) -> list[str]:
    r0 = rounds[0]
    lines = [f"## {r0['robots']} robots (n = 20, 100 Hz each) on one machine, one subscriber to snakesense/*/shape",
             "",
             f"Over the window in which all of them run ({min(r['window_s'] for r in rounds):.1f} s or more); the "
             f"{r0['robots']} publishers and the subscriber share {cores} cores. Best round (median).", "",
             "| robots received | frames/s in all | frames per robot in the window, fewest / most | lost (seq gaps) "
             "| latency p50 ms | p99 ms |", "|---|---|---|---|---|---|",
             f"| {min(r['robots_received'] for r in rounds)} of {r0['robots']} | "
             f"{best_median([r['frames_per_s'] for r in rounds], 1, max)} | "
             f"{best_median([r['per_robot_min'] for r in rounds], 0, max)} / "
             f"{best_median([r['per_robot_max'] for r in rounds], 0, max)} | "
             f"{best_median([r['lost'] for r in rounds], 0)} | {best_median([r['latency']['p50'] for r in rounds], 2)} | "
             f"{best_median([r['latency']['p99'] for r in rounds], 2)} |", ""]
    return lines


def files_table(rounds: list[dict], frames: int) -> list[str]:
    hours = frames / RATE_HZ / 3600
    csv_s = [r[FILE_WRITERS[0]]["seconds"] for r in rounds]
    lines = [f"## Writing a {hours:g}-hour recording at 100 Hz, n = 20 ({frames:,} frames): angles and shape", "",
             "The writers' own time (the shape computed beforehand); best round (median).", "",
             "| writer | seconds | frames/s | time / the CSV writer's (same round) | MB |", "|---|---|---|---|---|"]
    for name in FILE_WRITERS:
        secs = [r[name]["seconds"] for r in rounds]
        ratio = [s / c for s, c in zip(secs, csv_s)]  # side by side in one round
        lines.append(f"| {name} | {best_median(secs, 1)} | {best_median([frames / s for s in secs], 0, max)} | "
                     f"{best_median(ratio, 2)} | {rounds[0][name]['mb']:.0f} |")
    return lines + [""]


def render(results: dict) -> str:
    """The markdown tables of a run (``results``: what main() measured, as saved in distributed.json)."""
    meta = results["meta"]
    out = ["# snakesense distributed benchmark", "",
           f"{meta['date']}; {meta['cpu']}, {meta['cores']} cores; eclipse-zenoh {meta['zenoh']}; {meta['repeats']} "
           f"rounds, live runs of {meta['seconds']:g} s; load average {min(results['load']):.2f} to "
           f"{max(results['load']):.2f} (1 minute, at the start of each part's round)", ""]
    for part, rounds in results["rounds"].items():
        if part == "latency":
            out += latency_table(rounds)
        elif part == "cpu":
            out += cpu_table(rounds)
        elif part == "robots":
            out += robots_table(rounds, meta["cores"])
        else:
            out += files_table(rounds, meta["frames"])
    return "\n".join(out) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", default="latency,cpu,robots,files", help="parts, comma-separated")
    parser.add_argument("--repeats", type=int, default=3, help="rounds of every part (default 3)")
    parser.add_argument("--seconds", type=float, default=20.0, help="length of each live run (default 20)")
    parser.add_argument("--robots", type=int, default=10, help="robots at once (default 10)")
    parser.add_argument("--hours", type=float, default=1.0, help="length of the files' recording (default 1)")
    parser.add_argument("--quick", action="store_true", help="one round, 3 s runs, 3 robots, a 36 s recording: "
                        "every part's code in under a minute")
    parser.add_argument("--render", metavar="JSON", help="only print the tables of a saved run (distributed.json)")
    args = parser.parse_args()
    if args.render:
        print(render(json.loads(Path(args.render).read_text())), end="")
        return 0
    if args.quick:
        args.repeats, args.seconds, args.robots, args.hours = 1, 3.0, 3, 0.01
    warmup_s = min(2.0, args.seconds / 3)
    parts = [p for p in ("latency", "cpu", "robots", "files") if p in args.only.split(",")]
    frames = int(round(args.hours * 3600 * RATE_HZ))
    meta = {"date": time.strftime("%Y-%m-%d %H:%M"), "cpu": cpu_model(), "cores": os.cpu_count(),
            "zenoh": importlib.metadata.version("eclipse-zenoh"), "repeats": args.repeats, "seconds": args.seconds,
            "frames": frames}
    results: dict = {"meta": meta, "rounds": {p: [] for p in parts}, "load": []}
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        names = [f"r{k}" for k in range(max(1, args.robots))]
        csv, robots = make_inputs(tmp, args.seconds + 10, names)
        chunks = file_inputs(frames) if "files" in parts else []
        for k in range(args.repeats):
            for part in parts:  # the parts interleaved round by round, the cases within each part
                results["load"].append(os.getloadavg()[0])
                if part == "latency":
                    r = latency_round(tmp, csv, robots["r0"], args.seconds, warmup_s)
                elif part == "cpu":
                    r = cpu_round(tmp, csv, robots["r0"], args.seconds)
                elif part == "robots":
                    r = robots_round(tmp, csv, robots, args.seconds)
                else:
                    r = files_round(tmp, chunks)
                results["rounds"][part].append(r)
                print(f"round {k + 1}/{args.repeats} {part}: done (load {os.getloadavg()[0]:.2f})", file=sys.stderr,
                      flush=True)
    text = render(results)
    results_dir = ROOT / "bench" / "results"
    results_dir.mkdir(exist_ok=True)
    (results_dir / "distributed.md").write_text(text)
    (results_dir / "distributed.json").write_text(json.dumps(results, indent=1))
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
