"""snakesense demo benchmark: does `snakesense demo` hold 100 Hz, with no stale sensor, on a busy machine?

    .venv/bin/python bench/bench_demo.py             # 20 s per run, every scenario (about 4 minutes)
    .venv/bin/python bench/bench_demo.py --quick     # 10 s per run
    .venv/bin/python bench/bench_demo.py --no-viewer # without the headless-Chromium scenarios

`snakesense demo` (the 10-module robot on the simulated WT901 network, 11 sensors at 100 Hz, the
server on a free port, no status line) runs in a child process; after a 4 s warm-up a pipeline
output counts over the window: frames and their rate, overruns and ticks skipped (the
pipeline's own counters), degraded frames, frames with a stale sensor, and the largest sensor
age of any frame (the age of the oldest sensor at each frame: p99 and max). Side by side in one
run, interleaved:

- source: "ahead" = the simulated network made ahead of time by its thread (SimSource, the
  default), "in read" = each 0.25 s chunk made inside read() when it is due (``ahead_s=0``,
  how the demo ran before);
- load: "idle" (whatever else the machine runs: see the load average), "1 core busy" (a
  process spinning on one core, `while True: pass`, for the whole run), and "1 core busy +
  viewer" (also the viewer open in headless Chromium, software WebGL, e2e/watch.mjs).

Target: with one core busy, "ahead" holds 100 Hz (>= 99 Hz over the window) with no frame
showing a stale sensor. Writes bench/results/demo.md and demo.json (git-ignored: numbers
belong to a machine and a day).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from common import REPO, WEB, cpu_model, viewer_missing, viewer_url  # bench/common.py, beside this file

RESULTS = REPO / "bench" / "results"
WATCH = WEB / "e2e" / "watch.mjs"
RATE_HZ = 100.0
TARGET_HZ = 99.0
SOURCES = {"ahead": None, "in read": 0.0}   # SimSource ahead_s: default (the thread) or 0


# ---- the child: `snakesense demo` with a measuring output ----

class Measure:
    """A pipeline output: per frame in the window, the oldest sensor's age and the states."""

    def __init__(self, pipeline, start_s: float, end_s: float):
        self.pipeline = pipeline
        self.start_s, self.end_s = start_s, end_s
        self.max_age_ms: list[float] = []
        self.ready_s: list[float] = []
        self.degraded = self.stale = 0
        self.at_start: tuple[int, int] | None = None
        self.at_end: tuple[int, int] | None = None

    def on_result(self, result) -> None:
        if result.ready_s < self.start_s:
            return
        stats = self.pipeline.stats
        if self.at_start is None:
            self.at_start = (stats.overruns, stats.skipped)
        if result.ready_s > self.end_s:
            if self.at_end is None:
                self.at_end = (stats.overruns, stats.skipped)
            return
        frame = result.frame
        self.max_age_ms.append(float(np.nanmax(frame.age_ms)))
        self.ready_s.append(result.ready_s)
        self.degraded += frame.degraded
        self.stale += "stale" in frame.state

    def close(self) -> None:
        pass


def child(ahead: str, seconds: float, warmup: float, out_json: str) -> None:
    import resource

    from snakesense.cli.run import run_live
    from snakesense.sim.demo import demo_robot, demo_source

    robot = demo_robot()
    source = demo_source(robot, ahead_s=None if ahead == "none" else float(ahead))
    measure: list[Measure] = []

    def on_started(pipeline, server) -> None:
        now = time.monotonic()
        m = Measure(pipeline, now + warmup, now + warmup + seconds)
        measure.append(m)
        pipeline.outputs.append(m)

    cpu0 = resource.getrusage(resource.RUSAGE_SELF)
    run = run_live(robot, source, port=0, quiet=True, seconds=warmup + seconds + 0.5, on_started=on_started,
                   title="snakesense demo")
    cpu1 = resource.getrusage(resource.RUSAGE_SELF)
    m = measure[0]
    end = m.at_end or (run.stats.overruns, run.stats.skipped)
    ages = np.array(m.max_age_ms)
    span = m.ready_s[-1] - m.ready_s[0] if len(m.ready_s) > 1 else float("nan")
    doc = {
        "frames": len(ages), "rate_hz": (len(ages) - 1) / span, "overruns": end[0] - m.at_start[0],
        "skipped": end[1] - m.at_start[1], "degraded": m.degraded, "stale_frames": m.stale,
        "age_p99_ms": float(np.percentile(ages, 99)), "age_max_ms": float(ages.max()),
        "behind_ms": int(source.counters.get("behind_ms", 0)),
        "cpu_percent": 100.0 * ((cpu1.ru_utime + cpu1.ru_stime) - (cpu0.ru_utime + cpu0.ru_stime)) / run.stats.seconds,
        "load_1min": os.getloadavg()[0],
    }
    Path(out_json).write_text(json.dumps(doc))


# ---- the parent ----

def spinner() -> subprocess.Popen:
    """One core busy: a process that spins until killed."""
    return subprocess.Popen([sys.executable, "-c", "while True: pass"], stdin=subprocess.DEVNULL)


def run_scenario(source: str, load: str, seconds: float, warmup: float, tmp: Path) -> dict:
    out_json = tmp / "run.json"
    out_json.unlink(missing_ok=True)
    ahead = "none" if SOURCES[source] is None else str(SOURCES[source])
    procs: list[subprocess.Popen] = []
    watch = None
    try:
        if load != "idle":
            procs.append(spinner())
        demo = subprocess.Popen([sys.executable, __file__, "--child", ahead, str(seconds), str(warmup), str(out_json)],
                                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        procs.append(demo)
        url, data = viewer_url(demo, "the demo")
        if load.endswith("viewer"):
            watch = subprocess.Popen(["node", str(WATCH), "--url", url, "--seconds", str(warmup + seconds - 2)],
                                     cwd=WEB, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True)
        rest = demo.communicate(timeout=warmup + seconds + 60)[1]
        if demo.returncode != 0:
            raise RuntimeError(f"the demo exited with {demo.returncode}: {(data + rest).decode(errors='replace')}")
        doc = json.loads(out_json.read_text())
        if watch is not None:
            out, err = watch.communicate(timeout=60)
            lines = [line for line in out.splitlines() if line.startswith("RESULT ")]
            doc["viewer"] = json.loads(lines[-1][7:]) if lines else {"ok": False, "error": err[-500:]}
    finally:
        for p in procs + ([watch] if watch is not None else []):
            if p.poll() is None:
                p.kill()
                p.wait(10)
    doc.update(source=source, load=load)
    return doc


HEADER = ["source", "load", "load avg", "frames", "rate Hz", "overruns", "skipped", "degraded", "stale frames",
          "oldest sensor p99 ms", "max ms", "sim behind ms", "CPU % of a core", "viewer frames/s, fps"]


def row(d: dict) -> list[str]:
    v = d.get("viewer")
    viewer = "" if v is None else (f"{v['frames_received_per_s']:.0f}, {v['raf_per_s']:.0f}" if v.get("ok")
                                   else f"failed: {v.get('error', '')[:40]}")
    behind = "" if d["source"] == "in read" else str(d["behind_ms"])
    return [d["source"], d["load"], f"{d['load_1min']:.2f}", str(d["frames"]), f"{d['rate_hz']:.1f}",
            str(d["overruns"]), str(d["skipped"]), str(d["degraded"]), str(d["stale_frames"]),
            f"{d['age_p99_ms']:.1f}", f"{d['age_max_ms']:.1f}", behind, f"{d['cpu_percent']:.0f}", viewer]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="10 s windows instead of 20 s")
    parser.add_argument("--seconds", type=float, help="measurement window per run (s)")
    parser.add_argument("--repeats", type=int, default=1, help="rounds of every scenario (default 1)")
    parser.add_argument("--no-viewer", action="store_true", help="skip the scenarios with the viewer open")
    parser.add_argument("--child", nargs=4, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        ahead, seconds, warmup, out_json = args.child
        child(ahead, float(seconds), float(warmup), out_json)
        return 0
    seconds = args.seconds or (10.0 if args.quick else 20.0)
    warmup = 4.0
    loads = ["idle", "1 core busy"]
    viewer_note = ""
    if not args.no_viewer:
        missing = viewer_missing()
        if missing is None:
            loads.append("1 core busy + viewer")
        else:
            viewer_note = f" (no viewer scenario: {missing})"
    results = []
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="bench-demo-") as tmp_name:
        for repeat in range(args.repeats):
            for load in loads:
                for source in SOURCES:  # interleaved: the two sources side by side under the same load
                    print(f"bench_demo: {source}, {load}: {warmup:g} s warm-up, {seconds:g} s window ...", flush=True)
                    d = run_scenario(source, load, seconds, warmup, Path(tmp_name))
                    d["repeat"] = repeat + 1
                    results.append(d)
                    print("  " + " | ".join(row(d)), flush=True)
    load_after = os.getloadavg()
    lines = [f"# `snakesense demo` on a busy machine: 10 modules, 11 simulated sensors, {RATE_HZ:g} Hz", "",
             f"Machine: {cpu_model()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
             f"{platform.system()} {platform.release()}; {seconds:g} s window after {warmup:g} s warm-up per run. "
             f"Load average (1 min) {load_before[0]:.2f} before, {load_after[0]:.2f} after{viewer_note}.", "",
             "| " + " | ".join(HEADER) + " |", "|" + "---|" * len(HEADER)]
    lines += ["| " + " | ".join(row(d)) + " |" for d in results]
    lines += ["", "source: ahead = simulated ahead of time by its thread (now), in read = each chunk made inside "
              "read() when due (before). oldest sensor: the age of the oldest sensor at each frame (stale above "
              "50 ms). sim behind: the longest the simulated clock waited for its thread. load avg: the machine's "
              "1-minute load average at the end of the run (other work on the machine counts too).", ""]
    for d in results:
        if d["source"] != "ahead" or d["load"] == "idle":
            continue
        line = f"- ahead, {d['load']} (#{d['repeat']}): {d['rate_hz']:.1f} Hz, {d['stale_frames']} frames with a stale sensor"
        if d["load"] == "1 core busy":
            ok = d["rate_hz"] >= TARGET_HZ and d["stale_frames"] == 0
            line += f": {'meets' if ok else 'misses'} the target (>= {TARGET_HZ:g} Hz, no stale sensor)"
        else:
            line += " (no rate target: the browser's software rendering wants the other core)"
        lines.append(line)
    text = "\n".join(lines) + "\n"
    print(text)
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "demo.md").write_text(text)
    (RESULTS / "demo.json").write_text(json.dumps({"seconds": seconds, "warmup_s": warmup, "runs": results}, indent=1))
    print(f"bench_demo: wrote {RESULTS / 'demo.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
