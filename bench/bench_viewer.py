"""snakesense viewer benchmark: the viewer's script time per frame with JSON against binary frames.

    .venv/bin/python bench/bench_viewer.py             # 3 rounds of 10 s per encoding (about 2 minutes)
    .venv/bin/python bench/bench_viewer.py --quick     # 1 round of 5 s

`snakesense run` of a robot of n = 50 modules on the simulated WT901 network (`--source sim`,
100 Hz, no status line) serves the viewer; web/e2e/handler.mjs opens it in headless Chromium
(Debian's, software WebGL) with ``?encoding=json`` and then ``?encoding=binary``, in turn, one
page at a time, for every round. For each message of the window the page measures the time in
its /ws message handler with performance.now() (web/src/connection.ts: the decode, JSON.parse and
the check or binary.ts's decode, and the frame event that feeds G's trail and plot), in a page
made cross-origin isolated so that the clock resolves 5 us (Chromium's 100 us otherwise). Beside
it the work per animation frame (scene update and render, the same code for both encodings).

Target (issue 15): binary <= 0.5x JSON at n = 50, mean of the script time per frame; the ratio is
taken per round (the pages of a round are a few seconds apart) and the best and median given.
Writes bench/results/viewer.md and viewer.json (git-ignored: numbers belong to a machine and a day).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from common import CHROMIUM, REPO, WEB, cpu_model, viewer_missing, viewer_url  # bench/common.py, beside this file

RESULTS = REPO / "bench" / "results"
HANDLER = WEB / "e2e" / "handler.mjs"
MODULES = 50
TARGET_RATIO = 0.5


def stats(values: list[float]) -> dict:
    v = np.asarray(values) * 1000.0  # us
    return {"n": int(len(v)), "mean_us": float(v.mean()), "p50_us": float(np.percentile(v, 50)),
            "p99_us": float(np.percentile(v, 99))}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="1 round of 5 s")
    parser.add_argument("--rounds", type=int, help="rounds (default 3, --quick 1)")
    parser.add_argument("--seconds", type=float, help="window per page (default 10, --quick 5)")
    args = parser.parse_args()
    missing = viewer_missing()
    if missing:
        print(f"bench_viewer: {missing}", file=sys.stderr)
        return 2
    rounds = args.rounds or (1 if args.quick else 3)
    seconds = args.seconds or (5.0 if args.quick else 10.0)
    warmup = 3.0
    total = rounds * 2 * (seconds + warmup + 15) + 60
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="bench-viewer-") as tmp:
        robot = Path(tmp) / "robot.toml"
        robot.write_text(f'name = "bench-n{MODULES}"\nmodules = {MODULES}\nd1_mm = 25.0\nd2_mm = 25.0\n'
                         '[tool]\nxyz_mm = [0, 0, 40]\n')
        server = subprocess.Popen([sys.executable, "-m", "snakesense", "run", str(robot), "--source", "sim",
                                   "--port", "0", "--quiet", "--seconds", str(total)], stdin=subprocess.DEVNULL,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        print(f"bench_viewer: n = {MODULES}, {rounds} round(s) of {seconds:g} s per encoding ...", flush=True)
        try:
            url, _ = viewer_url(server, "the viewer's run")
            client = subprocess.run(["node", str(HANDLER), "--url", url, "--rounds", str(rounds), "--seconds",
                                     str(seconds), "--warmup-s", str(warmup)], capture_output=True, text=True,
                                    timeout=total)
        finally:
            server.send_signal(signal.SIGTERM)  # a clean stop, like Ctrl-C
            try:
                server.wait(30)
            except subprocess.TimeoutExpired:
                server.kill()
                server.wait(10)
        out = client.stdout
        if not out.strip():
            raise RuntimeError(f"bench_viewer: the page script said nothing: {client.stderr[-2000:]}")
    load_after = os.getloadavg()
    result = json.loads(out.strip().splitlines()[-1].removeprefix("RESULT "))
    if not result.get("ok"):
        raise RuntimeError(f"bench_viewer: the page failed: {result.get('error')}")
    rows, ratios = [], []
    for k, rnd in enumerate(result["rounds"], 1):
        js, bn = stats(rnd["json"]["handler_ms"]), stats(rnd["binary"]["handler_ms"])
        ratio = bn["mean_us"] / js["mean_us"]
        ratios.append(ratio)
        work = {e: float(np.mean(rnd[e]["work_ms"])) if rnd[e]["work_ms"] else float("nan") for e in ("json", "binary")}
        rows.append({"round": k, "json": js, "binary": bn, "ratio": ratio, "work_ms": work,
                     "rate_hz": {e: len(rnd[e]["handler_ms"]) / rnd[e]["seconds"] for e in ("json", "binary")},
                     "isolated": all(rnd[e]["isolated"] for e in ("json", "binary")),
                     "errors": rnd["json"]["errors"] + rnd["binary"]["errors"]})
    renderer = result["rounds"][0]["json"]["renderer"]
    best, median = min(ratios), float(np.median(ratios))
    meta = {"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "cpu": cpu_model(), "cores": os.cpu_count(),
            "python": platform.python_version(), "system": f"{platform.system()} {platform.release()}",
            "chromium": subprocess.run([str(CHROMIUM), "--version"], capture_output=True, text=True).stdout.strip(),
            "renderer": renderer, "load_before": load_before[0], "load_after": load_after[0]}
    lines = [f"# Viewer: script time per frame, JSON and binary frames, n = {MODULES}", "",
             f"{meta['date']}; {meta['cpu']}, {meta['cores']} cores; {meta['chromium']} headless, {renderer}; "
             f"`snakesense run --source sim` at 100 Hz; {rounds} round(s), each {seconds:g} s with ?encoding=json, "
             f"then {seconds:g} s with ?encoding=binary, after {warmup:g} s warm-up each. Load average (1 min) "
             f"{load_before[0]:.2f} before, {load_after[0]:.2f} after (2 cores, shared).", "",
             "Method: performance.now() around the page's /ws message handler (decode or JSON.parse + check, and "
             "the frame event), every message of the window; the page cross-origin isolated (5 us clock). "
             "Work per animation frame: scene update + render (the same code for both).", "",
             "| round | JSON mean us | p50 | p99 | binary mean us | p50 | p99 | binary/JSON (mean) | frames/s JSON, binary "
             "| work per animation frame ms JSON, binary |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        j, b = r["json"], r["binary"]
        lines.append(f"| {r['round']} | {j['mean_us']:.1f} | {j['p50_us']:.1f} | {j['p99_us']:.1f} | {b['mean_us']:.1f} | "
                     f"{b['p50_us']:.1f} | {b['p99_us']:.1f} | {r['ratio']:.3f} | {r['rate_hz']['json']:.1f}, "
                     f"{r['rate_hz']['binary']:.1f} | {r['work_ms']['json']:.2f}, {r['work_ms']['binary']:.2f} |")
    verdict = "meets" if best <= TARGET_RATIO else "misses"
    lines += ["", f"binary/JSON script time per frame: best {best:.3f}, median {median:.3f} of {rounds} round(s) "
              f"(target <= {TARGET_RATIO:g}: {verdict} it)."]
    if not all(r["isolated"] for r in rows):
        lines.append("WARNING: a page was not cross-origin isolated: its clock resolved 100 us.")
    text = "\n".join(lines) + "\n"
    print(text)
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "viewer.md").write_text(text)
    (RESULTS / "viewer.json").write_text(json.dumps({"machine": meta, "rounds": rows, "best": best, "median": median},
                                                    indent=1))
    print(f"bench_viewer: wrote {RESULTS / 'viewer.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
