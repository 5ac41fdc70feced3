"""snakesense live benchmark: latency from sample arrival to WebSocket send, and the server's CPU.

    .venv/bin/python bench/bench_live.py             # 3 runs of 20 s per scenario (about 4 minutes)
    .venv/bin/python bench/bench_live.py --quick     # 1 run of 10 s per scenario

At n = 20 modules (21 sensors) and 100 Hz, `snakesense run` (runcmd.live: the pipeline, the
server, no status line) runs in a child process on a replayed recording, with one WebSocket
client, an aiohttp client in a third process that parses every frame as a browser would.
After the client is connected and a warm-up, the child measures over a window:

- arrival -> send: for every frame, from the newest sample's arrival (on the source's clock)
  to the frame's bytes handed to the client's socket (the server's own figure, the one the
  /api/status reports), p50 / p99 / max;
- arrival -> result: the same to the estimate being ready (the frame's latency_ms);
- cycle: the pipeline's work per frame (estimate, outputs, recording);
- CPU: user + system time of the whole child process (all threads) over the window, as a
  percentage of one core;
- overruns, ticks skipped, frames the client received.

Scenarios: "csv": an angles CSV at 100 Hz (all 21 sensors in each row: the samples arrive on
the pipeline's ticks, so the latency is the pipeline's own); "can": a candump log of the
simulated WT901 network (snakesense.sim: random phase per sensor, 0.1 ms sample jitter,
1.2 ms latency with 0.2 ms jitter), so the newest sample arrives at any time before a tick
and the wait for the tick is part of the latency; "csv binary", "can binary": those runs with
the client on /ws?encoding=binary (the viewer's frames, docs/api.md: the server then encodes the
binary frame only, not the JSON); "csv+record": the csv run with --record;
"csv chain", "can chain": those runs with --estimator chain (the chain estimator, its health in
every frame's JSON), side by side with direct in the same run of this script.
Targets: arrival -> send p99 <= 2 ms, CPU <= 15 % of one core. Every run is in the table with
the machine's 1-minute load average at its end (other work on the machine shows in the
tails), then the median per scenario. Writes bench/results/live.md
(git-ignored: numbers belong to a machine and a day).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from common import serve_with_client  # bench/common.py, beside this file

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "bench" / "results"
MODULES, RATE_HZ = 20, 100.0
TARGET_P99_MS, TARGET_CPU = 2.0, 15.0

CLIENT = r"""
import asyncio, json, struct, sys, time
import aiohttp
import numpy as np

async def main(url, seconds):
    frames = 0
    end = time.monotonic() + seconds
    async with aiohttp.ClientSession() as session:
        async with session.ws_connect(url) as ws:
            while time.monotonic() < end:
                try:
                    msg = await asyncio.wait_for(ws.receive(), end - time.monotonic())
                except asyncio.TimeoutError:
                    break
                if msg.type == aiohttp.WSMsgType.BINARY:  # docs/api.md, "Binary frames": read as typed arrays
                    n = struct.unpack_from("<H", msg.data, 6)[0]
                    np.frombuffer(msg.data, "<f8", 10 * n + 7, 40)  # joints, poses, ages, twists
                elif msg.type == aiohttp.WSMsgType.TEXT:
                    json.loads(msg.data)
                else:
                    break
                frames += 1
    print(frames, flush=True)

asyncio.run(main(sys.argv[1], float(sys.argv[2])))
"""


# ---- recordings ----

def write_robot(path: Path) -> None:
    path.write_text(f'name = "bench-n{MODULES}"\nmodules = {MODULES}\nd1_mm = 25.0\nd2_mm = 25.0\n'
                    '[tool]\nxyz_mm = [0, 0, 40]\n')


def write_csv(path: Path, robot, seconds: float) -> None:
    """An angles CSV at 100 Hz: the simulated network resampled as the assembler would."""
    from snakesense.io.csv import angles_header, format_csv_rows
    from snakesense.sim.motion import make_motion
    from snakesense.sim.sensors import SensorNetwork, load_profile

    t_s, joint_deg = make_motion(robot, "random", seconds, 1000.0, seed=5)
    rec = SensorNetwork(robot, load_profile(None), seed=5).simulate(t_s, joint_deg)
    t_frames, euler = rec.to_angles_table(RATE_HZ)
    ok = np.isfinite(euler).all(axis=(1, 2))
    table = np.column_stack([t_frames[ok] + 1000.0, euler[ok].reshape(int(ok.sum()), -1)])
    with open(path, "wb") as f:
        f.write((",".join(angles_header(robot)) + "\n").encode())
        f.write(format_csv_rows(table, trim_first_column=True))


def write_can_log(path: Path, robot, seconds: float) -> None:
    """A candump log of the simulated network: every sample as a snakesense CAN frame at its arrival time."""
    import can

    from snakesense import _core
    from snakesense.sim.live import raw_words
    from snakesense.sim.motion import make_motion
    from snakesense.sim.sensors import SensorNetwork, load_profile

    t_s, joint_deg = make_motion(robot, "random", seconds, 1000.0, seed=6)
    rec = SensorNetwork(robot, load_profile(None), seed=6).simulate(t_s, joint_deg)
    writer = can.CanutilsLogWriter(str(path), channel="can0")
    try:
        for s in rec.samples():
            can_id, data = _core.can_pack(s.kind, s.platform, raw_words(s.kind, s.values), (s.counter or 0) & 0xFF,
                                          s.status)
            writer.on_message_received(can.Message(timestamp=1000.0 + s.t_s, arbitration_id=can_id, data=data,
                                                   is_extended_id=False, channel="can0"))
    finally:
        writer.stop()


# ---- the child: `snakesense run` with a measuring thread ----

def child(robot_file: str, source: str, seconds: float, warmup: float, out_json: str, estimator: str,
          record: str | None) -> None:
    from snakesense import Robot
    from snakesense.live.pipeline import Window
    from snakesense.cli.run import run_live

    robot = Robot.from_toml(robot_file)

    def measure(pipeline, server) -> None:
        deadline = time.monotonic() + 30.0
        while not server._clients and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(warmup)
        stats = pipeline.stats
        stats.latency_ms = Window(1 << 17)
        stats.cycle_ms = Window(1 << 17)
        server.send_latency_ms = window = Window(1 << 17)
        start = (time.monotonic(), resource.getrusage(resource.RUSAGE_SELF), stats.frames, stats.overruns,
                 stats.skipped, server.frames_sent)
        time.sleep(seconds)
        end = (time.monotonic(), resource.getrusage(resource.RUSAGE_SELF), stats.frames, stats.overruns,
               stats.skipped, server.frames_sent)
        wall = end[0] - start[0]
        cpu = (end[1].ru_utime + end[1].ru_stime) - (start[1].ru_utime + start[1].ru_stime)
        doc = {
            "wall_s": wall, "cpu_s": cpu, "frames": end[2] - start[2], "overruns": end[3] - start[3],
            "skipped": end[4] - start[4], "frames_sent": end[5] - start[5],
            "send_ms": window.values().tolist(), "result_ms": stats.latency_ms.values().tolist(),
            "cycle_ms": stats.cycle_ms.values().tolist(), "max_rss_kb": end[1].ru_maxrss,
            "load_1min": os.getloadavg()[0],
        }
        Path(out_json).write_text(json.dumps(doc))
        os.kill(os.getpid(), signal.SIGTERM)  # a clean stop, like Ctrl-C

    def on_started(pipeline, server) -> None:
        threading.Thread(target=measure, args=(pipeline, server), daemon=True).start()

    run_live(robot, source, port=0, quiet=True, seconds=warmup + seconds + 60.0, record=record, on_started=on_started,
             estimator=estimator)


# ---- the parent ----

def run_scenario(name: str, robot_file: Path, source: str, seconds: float, warmup: float, tmp: Path,
                 record: bool = False, estimator: str = "direct", encoding: str = "json") -> dict:
    out_json = tmp / f"{name}.json".replace(" ", "-")
    cmd = [sys.executable, __file__, "--child", str(robot_file), source, str(seconds), str(warmup), str(out_json),
           estimator]
    if record:
        cmd.append(str(tmp / f"rec-{name}".replace(" ", "-")))
    server = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    client_out = serve_with_client(server, lambda url: [sys.executable, "-c", CLIENT, url + f"ws?encoding={encoding}",
                                                        str(warmup + seconds + 30)],
                                   f"{name}: the server", warmup + seconds + 90, 30)
    doc = json.loads(out_json.read_text())
    doc["client_frames"] = int(client_out.split()[0])
    doc["name"] = name
    doc["source"] = source.split(":")[0] + ":" + Path(source.split(":", 1)[1]).name
    return doc


def pct(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else float("nan")


def row(d: dict) -> list[str]:
    send, result, cycle = d["send_ms"], d["result_ms"], d["cycle_ms"]
    cpu = 100.0 * d["cpu_s"] / d["wall_s"]
    return [f"{d['name']} #{d['repeat']}", f"{d['load_1min']:.2f}", f"{d['frames'] / d['wall_s']:.1f}",
            f"{pct(send, 50):.3f}", f"{pct(send, 99):.3f}",
            f"{max(send):.2f}", f"{pct(result, 50):.3f}", f"{pct(result, 99):.3f}", f"{pct(cycle, 50):.3f}",
            f"{pct(cycle, 99):.3f}", f"{cpu:.1f}", str(d["overruns"]), str(d["skipped"]),
            f"{d['frames_sent']}/{d['frames']}", str(d["client_frames"])]


HEADER = ["scenario", "load avg", "rate Hz", "arrival->send p50 ms", "p99 ms", "max ms", "arrival->result p50 ms", "p99 ms",
          "cycle p50 ms", "p99 ms", "CPU % of a core", "overruns", "skipped", "sent/frames", "client got"]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="10 s windows instead of 30 s")
    parser.add_argument("--seconds", type=float, help="measurement window per run (s)")
    parser.add_argument("--repeats", type=int, help="runs per scenario (default 3, --quick 1)")
    parser.add_argument("--child", nargs="+", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        robot_file, source, seconds, warmup, out_json, estimator, *record = args.child
        child(robot_file, source, float(seconds), float(warmup), out_json, estimator, record[0] if record else None)
        return 0
    from snakesense import Robot

    seconds = args.seconds or (10.0 if args.quick else 20.0)
    repeats = args.repeats or (1 if args.quick else 3)
    warmup = 3.0
    with tempfile.TemporaryDirectory(prefix="bench-live-") as tmp_name:
        tmp = Path(tmp_name)
        robot_file = tmp / "robot.toml"
        write_robot(robot_file)
        robot = Robot.from_toml(robot_file)
        length = warmup + seconds + 40.0  # the replay outlasts the run (client connection, warm-up, margins)
        print(f"bench_live: writing {length:.0f} s recordings of n = {MODULES} ...", flush=True)
        write_csv(tmp / "angles.csv", robot, length)
        write_can_log(tmp / "sim.log", robot, length)
        results = []
        load_before = os.getloadavg()
        csv, log = f"replay:{tmp / 'angles.csv'}", f"replay:{tmp / 'sim.log'}"
        scenarios = (("csv", csv, False, "direct", "json"), ("csv binary", csv, False, "direct", "binary"),
                     ("can", log, False, "direct", "json"), ("can binary", log, False, "direct", "binary"),
                     ("csv+record", csv, True, "direct", "json"),
                     ("csv chain", csv, False, "chain", "json"), ("can chain", log, False, "chain", "json"))
        for repeat in range(1, repeats + 1):
            for name, source, record, estimator, encoding in scenarios:
                print(f"bench_live: {name} #{repeat}: {warmup:g} s warm-up, {seconds:g} s window ...", flush=True)
                d = run_scenario(f"{name}-{repeat}", robot_file, source, seconds, warmup, tmp, record, estimator,
                                 encoding)
                d.update(name=name, repeat=repeat)
                results.append(d)
        load_after = os.getloadavg()
    lines = [f"# Live pipeline and server: n = {MODULES}, {RATE_HZ:g} Hz", "",
             f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python "
             f"{platform.python_version()}, {platform.system()} {platform.release()}; "
             f"{seconds:g} s window after {warmup:g} s warm-up, one WebSocket client in another process. "
             f"Load average (1 min) {load_before[0]:.2f} before, {load_after[0]:.2f} after: other work on the "
             "machine shows in the tails.", "",
             "| " + " | ".join(HEADER) + " |", "|" + "---|" * len(HEADER)]
    lines += ["| " + " | ".join(row(d)) + " |" for d in results]
    lines += ["", f"Targets: arrival -> send p99 <= {TARGET_P99_MS:g} ms, CPU <= {TARGET_CPU:g} % of one core.",
              "csv: samples arrive on the ticks (the pipeline's own latency); can: the simulated network's "
              "random sensor phases (the wait for the tick included); binary: the client reads /ws?encoding=binary (the viewer's "
              "frames: the server then encodes the binary frame only); csv+record: with --record; chain: --estimator chain. "
              "load avg: the 1-minute load "
              "average at the end of the run (2 cores).", ""]
    lines.append(f"Median over the {repeats} run(s) of each scenario:")
    lines.append("")
    for name, *_ in scenarios:
        runs = [d for d in results if d["name"] == name]
        send_p99 = float(np.median([pct(d["send_ms"], 99) for d in runs]))
        send_p50 = float(np.median([pct(d["send_ms"], 50) for d in runs]))
        cpu = float(np.median([100.0 * d["cpu_s"] / d["wall_s"] for d in runs]))
        lines.append(f"- {name}: arrival -> send p50 {send_p50:.3f} ms, p99 {send_p99:.3f} ms "
                     f"({'meets' if send_p99 <= TARGET_P99_MS else 'misses'} the target); CPU {cpu:.1f} % of a core "
                     f"({'meets' if cpu <= TARGET_CPU else 'misses'} the target)")
    text = "\n".join(lines) + "\n"
    print(text)
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "live.md").write_text(text)
    print(f"bench_live: wrote {RESULTS / 'live.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
