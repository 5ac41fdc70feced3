"""snakesense soak: a live run for minutes or hours, its memory, its recording and its latency over time.

    .venv/bin/python bench/bench_soak.py --minutes 60     # issue 15's soak (an hour and a minute)
    .venv/bin/python bench/bench_soak.py --minutes 5      # the one `make bench` runs

The run is `snakesense run ROBOT --source sim --record DIR --publish zenoh` (n = 20, 100 Hz; the
command's own code, runcmd.run_live with setup_extras, in a child process) for a warm-up and then
``--minutes`` more. Zenoh is on explicit loopback endpoints with scouting off
(examples/zenoh-loopback.json5, --zenoh-listen tcp/127.0.0.1:PORT). A client in a third process
reads every frame of /ws (``--encoding``, default binary) and subscribes to snakesense/ROBOT/shape
on Zenoh, connected to the run's endpoint, so that the frames do go out on both.

A thread in the child writes, every ``--interval`` seconds, its resident set (VmRSS of
/proc/self/status), the 1-minute load average, the pipeline's counters and the latencies of the
frames since the last line (arrival -> WebSocket send, the server's figure; arrival -> result, the
pipeline's) to files in the run's directory: nothing of the run's history is kept in its memory.
At the end the recording's rows are counted.

Reports (bench/results/soak.json and soak.md):
- RSS growth after the warm-up: the last sample minus the first after the warm-up (also the
  largest, and the slope of a least-squares line in MB per hour); target <= 5 MB;
- no frame lost from the recording: rows of shape.csv and angles.csv = frames computed, less the
  frames with a sensor never heard yet (which the recorder leaves out by design, counted);
- latency drift: arrival -> send p99 over the last 10 minutes within 20 % of the first 10
  (|last / first - 1| <= 0.2); with --minutes under 30 the first and last third of the run;
- frames the WebSocket client and the Zenoh subscriber got (a client that is slow for a moment
  gets the newest frame: those in between are counted as dropped, by the server).

``--tracemalloc``: also trace Python's allocations in the child and write the 25 largest growths
between the end of the warm-up and the end (by line) to the report: where memory goes if it grows
(tracing costs time per allocation: the latencies of such a run are not the figures).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from common import cpu_model, serve_with_client  # bench/common.py, beside this file

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "bench" / "results"
MODULES, RATE_HZ = 20, 100.0
TARGET_RSS_MB, TARGET_DRIFT = 5.0, 0.20
RING = 1 << 13  # latencies kept between two samples in the child (an interval of up to 80 s at 100 Hz)

CLIENT = r"""
import asyncio, json, struct, sys, threading, time
import aiohttp

url, encoding, zenoh_conf, zenoh_connect, robot = sys.argv[1:6]
got = {"ws": 0, "ws_gaps": 0, "zenoh": 0, "bytes": 0}
lock = threading.Lock()

def on_zenoh(sample):
    with lock:
        got["zenoh"] += 1

session = None
if zenoh_connect:
    from snakesense.sources.zenoh import ZenohOptions, release_session, shared_session
    session = shared_session(ZenohOptions(zenoh_conf, connect=(zenoh_connect,), listen=("tcp/127.0.0.1:0",)))
    sub = session.declare_subscriber(f"snakesense/{robot}/shape", on_zenoh)

async def main():
    last = None
    async with aiohttp.ClientSession() as http:
        async with http.ws_connect(url + "ws?encoding=" + encoding, max_msg_size=0) as ws:
            async for msg in ws:
                if msg.type == aiohttp.WSMsgType.BINARY:
                    seq = struct.unpack_from("<Q", msg.data, 8)[0]   # docs/api.md: the binary frame's header
                elif msg.type == aiohttp.WSMsgType.TEXT:
                    doc = json.loads(msg.data)
                    if "seq" not in doc:
                        continue  # a command's reply
                    seq = doc["seq"]
                else:
                    break
                got["ws"] += 1
                got["bytes"] += len(msg.data)
                if last is not None and seq != last + 1:
                    got["ws_gaps"] += 1
                last = seq

asyncio.run(main())
if session is not None:
    sub.undeclare()
    release_session(session)
print(json.dumps(got), flush=True)
"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def rss_kb() -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    return 0


# ---- the child: snakesense run with a sampling thread ----

class Sampler:
    """The child's sampling thread (module docstring): a JSON line per interval to samples.jsonl,
    the interval's latencies appended to send_ms.f64 and result_ms.f64 (float64)."""

    def __init__(self, out: Path, interval_s: float, warmup_s: float, trace: bool):
        self.out, self.interval_s, self.warmup_s, self.trace = out, interval_s, warmup_s, trace
        self.stop = threading.Event()
        self.snapshot = None
        self.thread: threading.Thread | None = None

    def started(self, pipeline, server) -> None:
        from snakesense.live.pipeline import Window

        self.pipeline, self.server = pipeline, server
        server.send_latency_ms = Window(RING)
        pipeline.stats.latency_ms = Window(RING)
        self.thread = threading.Thread(target=self._run, name="soak-sampler", daemon=True)
        self.thread.start()

    @staticmethod
    def _new(window, seen: int) -> np.ndarray:
        """The values added to a Window since it had ``seen`` in all (it keeps the last RING)."""
        k = min(window.count - seen, RING)
        idx = (window._next - k + np.arange(k)) % RING
        return window._values[idx]

    def _run(self) -> None:
        import tracemalloc

        stats, server = self.pipeline.stats, self.server
        t0 = time.monotonic()
        seen_send = seen_result = 0
        files = [open(self.out / name, "ab") for name in ("send_ms.f64", "result_ms.f64")]
        lines = open(self.out / "samples.jsonl", "a")
        try:
            while True:
                stopping = self.stop.wait(self.interval_s)
                send = self._new(server.send_latency_ms, seen_send)
                result = self._new(stats.latency_ms, seen_result)
                seen_send, seen_result = server.send_latency_ms.count, stats.latency_ms.count
                send.tofile(files[0])
                result.tofile(files[1])
                recorder = self.pipeline.recorder
                now = time.monotonic()
                lines.write(json.dumps({
                    "t_s": now - t0, "rss_kb": rss_kb(), "load_1min": os.getloadavg()[0], "frames": stats.frames,
                    "overruns": stats.overruns, "skipped": stats.skipped, "sent": server.frames_sent,
                    "dropped": server.frames_dropped + sum(c.dropped for c in list(server._clients)),
                    "clients": len(server._clients), "rows": recorder.rows if recorder else None,
                    "send_n": int(len(send)), "result_n": int(len(result))}) + "\n")
                lines.flush()
                for f in files:
                    f.flush()
                if self.trace and self.snapshot is None and now - t0 >= self.warmup_s:
                    self.snapshot = tracemalloc.take_snapshot()
                if stopping:
                    break
        finally:
            for f in files:
                f.close()
            lines.close()

    def close(self) -> None:
        self.stop.set()
        if self.thread is not None:
            self.thread.join(30)


def child(out: str, warmup_s: float, seconds: float, interval_s: float, zenoh_conf: str, zenoh_port: int,
          trace: bool) -> None:
    import tracemalloc

    if trace:
        tracemalloc.start(8)
    from snakesense import Robot
    from snakesense.cli.run import run_live
    from snakesense.live.extras import setup_extras
    from snakesense.sources.zenoh import ZenohOptions

    out_dir = Path(out)
    robot_file = out_dir / "robot.toml"
    robot_file.write_text(f'name = "soak"\nmodules = {MODULES}\nd1_mm = 25.0\nd2_mm = 25.0\n'
                          '[tool]\nxyz_mm = [0, 0, 40]\n')
    robot = Robot.from_toml(robot_file)
    record = str(out_dir / "rec")
    options = ZenohOptions(zenoh_conf, (), (f"tcp/127.0.0.1:{zenoh_port}",))
    extras = setup_extras(robot, "sim", publish="zenoh", zenoh=options, record=record, rate_hz=RATE_HZ)
    sampler = Sampler(out_dir, interval_s, warmup_s, trace)

    def started(pipeline, server) -> None:
        extras.started(pipeline, server)
        sampler.started(pipeline, server)

    try:
        run = run_live(robot, extras.source, rate_hz=RATE_HZ, record=record, port=0, quiet=True,
                       seconds=warmup_s + seconds, outputs=extras.outputs, on_started=started, banner=extras.banner)
    finally:
        sampler.close()
        extras.close()
    top = []
    if trace and sampler.snapshot is not None:
        diff = tracemalloc.take_snapshot().compare_to(sampler.snapshot, "lineno")
        top = [{"where": str(d.traceback[0]), "size_diff_kb": d.size_diff / 1024, "count_diff": d.count_diff}
               for d in diff[:25]]
    stats, rec = run.stats, run.recording
    (out_dir / "final.json").write_text(json.dumps({
        "frames": stats.frames, "degraded": stats.degraded, "overruns": stats.overruns, "skipped": stats.skipped,
        "ended": stats.ended, "rows": rec.rows if rec else None,
        "skipped_missing": rec.skipped_missing if rec else None,
        "source_counters": {k: int(v) for k, v in run.pipeline.source.counters.items()},
        "tracemalloc_top": top}))


# ---- the parent ----

def count_rows(path: Path) -> int:
    """Data rows of a recording's CSV (its lines less the header)."""
    with open(path, "rb") as f:
        lines = sum(chunk.count(b"\n") for chunk in iter(lambda: f.read(1 << 20), b""))
    return lines - 1


def soak(minutes: float, warmup_s: float, interval_s: float, encoding: str, trace: bool, tmp: Path,
         output: str = "soak") -> dict:
    seconds = minutes * 60.0
    port = free_port()
    conf = REPO / "examples" / "zenoh-loopback.json5"
    cmd = [sys.executable, __file__, "--child", str(tmp), str(warmup_s), str(seconds), str(interval_s), str(conf),
           str(port)] + (["trace"] if trace else [])
    server = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    client_out = serve_with_client(server, lambda url: [sys.executable, "-c", CLIENT, url, encoding, str(conf),
                                                        f"tcp/127.0.0.1:{port}", "soak"],
                                   "the soak run", warmup_s + seconds + 300)
    final = json.loads((tmp / "final.json").read_text())
    samples = [json.loads(line) for line in (tmp / "samples.jsonl").read_text().splitlines()]
    send = np.fromfile(tmp / "send_ms.f64")
    result = np.fromfile(tmp / "result_ms.f64")
    rows = {name: count_rows(tmp / "rec" / name) for name in ("angles.csv", "shape.csv")}
    raw = RESULTS / f"{output}-raw"  # the series, for another look (git-ignored like the rest)
    raw.mkdir(parents=True, exist_ok=True)
    for name in ("samples.jsonl", "send_ms.f64", "result_ms.f64", "final.json"):
        shutil.copyfile(tmp / name, raw / name)
    return analyse(minutes, warmup_s, interval_s, encoding, trace, samples, send, result, final, rows,
                   json.loads(client_out.strip().splitlines()[-1]))


def analyse(minutes: float, warmup_s: float, interval_s: float, encoding: str, trace: bool, samples: list[dict],
            send: np.ndarray, result: np.ndarray, final: dict, rows: dict, client: dict) -> dict:
    t = np.array([s["t_s"] for s in samples])
    rss_mb = np.array([s["rss_kb"] for s in samples]) / 1024.0
    after = t >= warmup_s
    base = int(np.argmax(after))
    growth = float(rss_mb[-1] - rss_mb[base])
    slope = float(np.polyfit(t[after] / 3600.0, rss_mb[after], 1)[0]) if after.sum() >= 3 else float("nan")
    # each latency belongs to the interval of the line that wrote it
    t_of = lambda key: np.repeat(t, [s[key] for s in samples])  # noqa: E731
    t_send, t_result = t_of("send_n"), t_of("result_n")
    end = float(t[-1])
    window_s = 600.0 if minutes >= 30 else minutes * 60.0 / 3.0
    first = (t_send >= warmup_s) & (t_send < warmup_s + window_s)
    last = t_send > end - window_s
    first_r = (t_result >= warmup_s) & (t_result < warmup_s + window_s)
    last_r = t_result > end - window_s

    def p(v: np.ndarray, q: float) -> float:
        return float(np.percentile(v, q)) if len(v) else float("nan")

    p99_first, p99_last = p(send[first], 99), p(send[last], 99)
    drift = p99_last / p99_first - 1.0
    frames = final["frames"]
    expected_rows = frames - (final["skipped_missing"] or 0)
    per_minute = []
    for m0 in np.arange(0.0, end, 60.0):
        sel = (t_send > m0) & (t_send <= m0 + 60.0)
        sel_result = (t_result > m0) & (t_result <= m0 + 60.0)
        sel_rss = (t > m0) & (t <= m0 + 60.0)
        if sel.any():
            per_minute.append({"minute": int(m0 // 60) + 1, "send_p50_ms": p(send[sel], 50),
                               "send_p99_ms": p(send[sel], 99), "send_max_ms": float(send[sel].max()),
                               "result_p50_ms": p(result[sel_result], 50), "result_p99_ms": p(result[sel_result], 99),
                               "rss_mb": float(rss_mb[sel_rss].max()) if sel_rss.any() else float("nan"),
                               "load_1min": float(max(s["load_1min"] for s, k in zip(samples, sel_rss) if k))
                               if sel_rss.any() else float("nan")})
    return {
        "minutes": minutes, "warmup_s": warmup_s, "interval_s": interval_s, "encoding": encoding,
        "tracemalloc": trace, "window_s": window_s, "run_s": end,
        "rss_mb": {"start": float(rss_mb[0]), "after_warmup": float(rss_mb[base]), "end": float(rss_mb[-1]),
                   "max_after_warmup": float(rss_mb[after].max()), "growth": growth,
                   "max_growth": float(rss_mb[after].max() - rss_mb[base]), "slope_mb_per_h": slope},
        "frames": frames, "rows": rows, "expected_rows": expected_rows,
        "skipped_missing": final["skipped_missing"], "recorder_rows": final["rows"],
        "overruns": final["overruns"], "skipped": final["skipped"], "degraded": final["degraded"],
        "sent": samples[-1]["sent"], "dropped": samples[-1]["dropped"], "client": client,
        "source_counters": final["source_counters"],
        "send_ms": {"first": {"p50": p(send[first], 50), "p99": p99_first, "n": int(first.sum())},
                    "last": {"p50": p(send[last], 50), "p99": p99_last, "n": int(last.sum())},
                    "all": {"p50": p(send, 50), "p99": p(send, 99), "max": float(send.max()) if len(send) else None}},
        "result_ms": {"first": {"p50": p(result[first_r], 50), "p99": p(result[first_r], 99)},
                      "last": {"p50": p(result[last_r], 50), "p99": p(result[last_r], 99)},
                      "all": {"p50": p(result, 50), "p99": p(result, 99)}},
        "drift": drift,
        "load_1min": {"min": min(s["load_1min"] for s in samples), "max": max(s["load_1min"] for s in samples),
                      "mean": float(np.mean([s["load_1min"] for s in samples]))},
        "per_minute": per_minute,
        "tracemalloc_top": final["tracemalloc_top"],
        "targets": {"rss_growth": growth <= TARGET_RSS_MB,
                    "no_frame_lost": rows["shape.csv"] == expected_rows == rows["angles.csv"],
                    "latency_drift": abs(drift) <= TARGET_DRIFT},
    }


def render(d: dict, meta: dict) -> str:
    ok = lambda b: "meets" if b else "MISSES"  # noqa: E731
    tg, rss, s = d["targets"], d["rss_mb"], d["send_ms"]
    w = d["window_s"] / 60.0
    windows = ("the first and last 10 minutes" if d["minutes"] >= 30 else
               f"the first and last third of the run ({w:.3g} minutes each: the run is shorter than 30 minutes)")
    lines = [
        f"# Soak: n = {MODULES}, {RATE_HZ:g} Hz, {d['minutes']:g} minutes", "",
        f"{meta['date']}; {meta['cpu']}, {meta['cores']} cores, Python {meta['python']}, {meta['system']}; "
        f"`snakesense run --source sim --record DIR --publish zenoh` (loopback endpoints, scouting off), "
        f"one WebSocket client ({d['encoding']} frames) and one Zenoh subscriber in another process; "
        f"{d['warmup_s']:g} s warm-up, then {d['minutes']:g} minutes, sampled every {d['interval_s']:g} s. "
        f"Load average (1 min) over the run: {d['load_1min']['min']:.2f} to {d['load_1min']['max']:.2f} "
        f"(mean {d['load_1min']['mean']:.2f}) on a shared machine."
        + (" tracemalloc on: latencies are not representative." if d["tracemalloc"] else ""), "",
        "| target | measured | |", "|---|---|---|",
        f"| RSS growth after warm-up <= {TARGET_RSS_MB:g} MB | {rss['growth']:+.2f} MB ({rss['after_warmup']:.1f} -> "
        f"{rss['end']:.1f} MB; largest {rss['max_growth']:+.2f} MB; slope {rss['slope_mb_per_h']:+.2f} MB/h) "
        f"| {ok(tg['rss_growth'])} |",
        f"| rows in the recording = frames computed | shape.csv {d['rows']['shape.csv']}, angles.csv "
        f"{d['rows']['angles.csv']}; frames {d['frames']} less {d['skipped_missing']} with a sensor never heard = "
        f"{d['expected_rows']} | {ok(tg['no_frame_lost'])} |",
        f"| arrival -> WebSocket p99, last window within {100 * TARGET_DRIFT:g} % of the first | first "
        f"{s['first']['p99']:.3f} ms, last {s['last']['p99']:.3f} ms ({100 * d['drift']:+.1f} %) | "
        f"{ok(tg['latency_drift'])} |", "",
        f"p50 of the first and last windows: arrival -> send {s['first']['p50']:.3f} and {s['last']['p50']:.3f} ms, "
        f"arrival -> result {d['result_ms']['first']['p50']:.3f} and {d['result_ms']['last']['p50']:.3f} ms "
        f"(p99 {d['result_ms']['first']['p99']:.3f} and {d['result_ms']['last']['p99']:.3f} ms).", "",
        f"Windows: {windows}. Whole run: arrival -> send p50 {s['all']['p50']:.3f} ms, p99 {s['all']['p99']:.3f} ms, "
        f"max {s['all']['max']:.2f} ms; arrival -> result p50 {d['result_ms']['all']['p50']:.3f} ms, p99 "
        f"{d['result_ms']['all']['p99']:.3f} ms. Overruns {d['overruns']}, ticks skipped {d['skipped']}, "
        f"degraded frames {d['degraded']}. WebSocket: {d['sent']} sent, {d['dropped']} dropped to a slow client; "
        f"the client got {d['client']['ws']} ({d['client']['ws_gaps']} gaps in seq), the Zenoh subscriber "
        f"{d['client']['zenoh']}.", "",
        "| minute | arrival -> send p50 ms | p99 ms | max ms | arrival -> result p50 ms | p99 ms | RSS MB | load |",
        "|---|---|---|---|---|---|---|---|"]
    lines += [f"| {m['minute']} | {m['send_p50_ms']:.3f} | {m['send_p99_ms']:.3f} | {m['send_max_ms']:.2f} | "
              f"{m['result_p50_ms']:.3f} | {m['result_p99_ms']:.3f} | {m['rss_mb']:.1f} | {m['load_1min']:.2f} |"
              for m in d["per_minute"]]
    if d["tracemalloc_top"]:
        lines += ["", "tracemalloc, end minus end of warm-up (largest growths):", "",
                  "| where | KB | blocks |", "|---|---|---|"]
        lines += [f"| {x['where']} | {x['size_diff_kb']:+.1f} | {x['count_diff']:+d} |" for x in d["tracemalloc_top"]]
    return "\n".join(lines) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--minutes", type=float, default=5.0, help="minutes after the warm-up (default 5)")
    parser.add_argument("--warmup", type=float, help="warm-up seconds (default 60, or a tenth of a shorter run)")
    parser.add_argument("--interval", type=float, default=5.0, help="seconds between samples (default 5)")
    parser.add_argument("--encoding", choices=("binary", "json"), default="binary",
                        help="the WebSocket client's frames (default binary, as the viewer's)")
    parser.add_argument("--tracemalloc", action="store_true", help="trace Python's allocations (module docstring)")
    parser.add_argument("--check", action="store_true", help="exit status 1 when a target is missed")
    parser.add_argument("--output", default="soak", help="bench/results/NAME.json and .md (default soak)")
    parser.add_argument("--child", nargs="+", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        out, warmup, seconds, interval, conf, port, *trace = args.child
        child(out, float(warmup), float(seconds), float(interval), conf, int(port), bool(trace))
        return 0
    warmup = args.warmup if args.warmup is not None else min(60.0, args.minutes * 6.0)
    print(f"bench_soak: {warmup:g} s warm-up and {args.minutes:g} minutes of n = {MODULES} at {RATE_HZ:g} Hz ...",
          flush=True)
    with tempfile.TemporaryDirectory(prefix="bench-soak-") as tmp:
        d = soak(args.minutes, warmup, args.interval, args.encoding, args.tracemalloc, Path(tmp), args.output)
    meta = {"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "cpu": cpu_model(), "cores": os.cpu_count(),
            "python": platform.python_version(), "system": f"{platform.system()} {platform.release()}"}
    d["machine"] = meta
    text = render(d, meta)
    print(text)
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / f"{args.output}.json").write_text(json.dumps(d, indent=1))
    (RESULTS / f"{args.output}.md").write_text(text)
    print(f"bench_soak: wrote {RESULTS / args.output}.json and .md")
    return 1 if args.check and not all(d["targets"].values()) else 0


if __name__ == "__main__":
    sys.exit(main())
