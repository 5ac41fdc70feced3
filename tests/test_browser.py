"""The viewer end to end: `snakesense run` on a replayed recording, the page in real headless
Chromium (Debian's /usr/bin/chromium driven by playwright-core, web/e2e/viewer.e2e.mjs).

The node script opens the page, waits for live frames, presses Calibrate (the server's reply
is shown), pauses, reads the G pose the page shows (data attributes at full precision) and
compares it with GET /api/frame of the same seq (within 0.01 mm), saves a screenshot to
build/e2e/, resumes; one test restarts the server under the page (it must reconnect by
itself), one binds a non-local address (the page must pass its token on). Chromium runs with
--disable-gpu (WebGL on SwiftShader): the 3D pane must never be blank (it says what it waits
for while /api/robot is held back, then the page's screenshot of it has drawn pixels; a lost
WebGL context is said and drawn again while paused), G and all it can reach must stay in view,
the time shown must be the run's. Two tests run `snakesense demo` (10 modules): with WebGL
(build/e2e/demo.png) and in a Chromium that cannot start WebGL (the pane says why, the
numbers update).

Needs the built viewer (web/ -> src/snakesense/live/static/, `make web`) and web/node_modules
(`npm ci` in web/). Skipped only when Chromium is not installed (CI installs it).
"""

from __future__ import annotations

import json
import os
import queue
import re
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
WEB = ROOT / "web"
SCRIPT = WEB / "e2e" / "viewer.e2e.mjs"
STATIC_INDEX = ROOT / "src" / "snakesense" / "live" / "static" / "index.html"
CHROMIUM = Path(os.environ.get("SNAKESENSE_CHROMIUM", "/usr/bin/chromium"))
SCREENSHOTS = ROOT / "build" / "e2e"
ROBOT = ROOT / "examples" / "python-n4.toml"
MOTION = ROOT / "examples" / "python-n4-motion.csv"  # 20 s at 100 Hz
TIMEOUT_S = 90.0

pytestmark = pytest.mark.skipif(not CHROMIUM.exists(), reason=f"{CHROMIUM} is missing: apt-get install chromium")

URL_LINE = re.compile(r"serving the viewer at (http://\S+)")


@pytest.fixture(scope="module")
def run_cmd() -> list[str]:
    """`snakesense run` from this interpreter's environment."""
    return [sys.executable, "-m", "snakesense", "run"]


@pytest.fixture(scope="module")
def node() -> str:
    path = shutil.which("node")
    assert path, "node is not on PATH (the viewer's build and this test need Node.js >= 20.19)"
    assert (WEB / "node_modules" / "playwright-core").is_dir(), "web/node_modules is missing: run `make web` (npm ci)"
    assert STATIC_INDEX.exists(), f"the viewer is not built ({STATIC_INDEX} missing): run `make web`"
    return path


@pytest.fixture(scope="module")
def long_recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The example recording three times in a row (60 s): a real-time replay outlasts the test."""
    lines = MOTION.read_text().splitlines()
    header, rows = lines[0], lines[1:]
    assert header.startswith("t_s,")
    period_s = 2 * float(rows[-1].split(",", 1)[0]) - float(rows[-2].split(",", 1)[0])
    out = [header]
    for k in range(3):
        for row in rows:
            t, rest = row.split(",", 1)
            out.append(f"{float(t) + k * period_s:.2f},{rest}")
    path = tmp_path_factory.mktemp("replay") / "motion-60s.csv"
    path.write_text("\n".join(out) + "\n")
    return path


class RunProcess:
    """`snakesense run ROBOT --source replay:FILE` in real time (recording None: `snakesense demo`),
    on a given or a free port."""

    def __init__(self, run_cmd: list[str], recording: Path | None, cwd: Path, host: str = "127.0.0.1", port: int = 0):
        what = [*run_cmd, str(ROBOT), "--source", f"replay:{recording}"] if recording is not None else \
            [sys.executable, "-m", "snakesense", "demo"]
        cmd = [*what, "--host", host, "--port", str(port), "--quiet"]
        # cwd: where the viewer's Record button makes its recordings
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=cwd)
        self.output: list[str] = []
        lines: queue.Queue[str | None] = queue.Queue()

        def pump() -> None:
            assert self.proc.stdout is not None
            for line in self.proc.stdout:
                self.output.append(line)
                lines.put(line)
            lines.put(None)

        threading.Thread(target=pump, daemon=True).start()
        deadline = time.monotonic() + 30.0
        while True:
            try:
                line = lines.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                line = None
            if line is None:
                self.stop()
                raise AssertionError("snakesense run printed no address:\n" + "".join(self.output))
            if m := URL_LINE.search(line):
                self.url = m.group(1)
                self.port = int(re.search(r":(\d+)/", self.url).group(1))
                return

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5)


def run_e2e(node: str, url: str, *args: str, on_restart=None) -> dict:
    """Run the node script; answer its RESTART with on_restart(); return its RESULT."""
    proc = subprocess.Popen([node, str(SCRIPT), "--url", url, "--timeout-s", "45", *args], cwd=WEB,
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    stderr: list[str] = []
    threading.Thread(target=lambda: stderr.extend(proc.stderr), daemon=True).start()
    timer = threading.Timer(TIMEOUT_S, proc.kill)
    timer.start()
    result = None
    try:
        for line in proc.stdout:
            if line.strip() == "RESTART":
                assert on_restart is not None, "the script asked for a restart nobody handles"
                on_restart()
                proc.stdin.write("RESTARTED\n")
                proc.stdin.flush()
            elif line.startswith("RESULT "):
                result = json.loads(line[len("RESULT "):])
        proc.wait(timeout=30)
    finally:
        timer.cancel()
        if proc.poll() is None:
            proc.kill()
    log = "".join(stderr)
    assert result is not None, f"no RESULT from {SCRIPT.name} (exit {proc.returncode}):\n{log}"
    assert result["ok"] and proc.returncode == 0, f"{result.get('error')}\npage link: {result.get('link')}\n{log}"
    return result


def test_viewer_shows_the_servers_frames_and_reconnects(node: str, run_cmd: list[str], long_recording: Path,
                                                         tmp_path: Path) -> None:
    server = RunProcess(run_cmd, long_recording, tmp_path)
    servers = [server]

    def restart() -> None:
        old = servers[-1]
        old.stop()
        assert old.proc.returncode == 0, "".join(old.output)
        servers.append(RunProcess(run_cmd, long_recording, tmp_path, port=old.port))  # the same address: the page's

    try:
        screenshot = SCREENSHOTS / "viewer.png"
        result = run_e2e(node, server.url, "--screenshot", str(screenshot), "--restart", "--slow-robot-ms", "1500",
                         on_restart=restart)
    finally:
        for s in servers:
            s.stop()
    names = [c["name"] for c in result["checks"]]
    assert "reconnected by itself after the server restarted" in names
    # the 3D pane under --disable-gpu: a message before the robot, then drawn pixels; a lost context said and redrawn
    assert {"before the robot comes, the 3D pane says what it waits for", "a lost WebGL context is said in the pane",
            "restored while paused, the 3D pane is drawn again"} <= set(names)
    assert result["early"]["status"].startswith("waiting for the robot") and result["ink"]["fraction"] > 0.01
    assert result["reach"]["ok"] and result["time"]["flags"].startswith("run ")
    g = result["g"]
    assert g["max_diff_mm"] <= 0.01 and g["max_diff_deg"] <= 0.01
    # the robot of python-n4.toml: G is about 4 * 50 + 40 mm from P0 and moves
    assert 100.0 < sum(v * v for v in g["api_xyz_mm"]) ** 0.5 <= 240.0 + 1e-6
    assert screenshot.stat().st_size > 10_000
    # the Record button's recording: both files, a header and the rows recorded
    start, stop = result["record"]["start"], result["record"]["stop"]
    directory = Path(re.search(r"dir (\S+?)[,)]", start).group(1))
    rows = int(re.search(r"rows (\d+)", stop).group(1))
    assert directory.parent == tmp_path and rows > 0, (start, stop)
    for name in ("angles.csv", "shape.csv"):
        lines = (directory / name).read_text().splitlines()
        assert lines[0].startswith("t_s,") and len(lines) == rows + 1, (name, len(lines), rows)


def test_viewer_passes_the_token_on_a_non_local_bind(node: str, run_cmd: list[str], long_recording: Path,
                                                      tmp_path: Path) -> None:
    server = RunProcess(run_cmd, long_recording, tmp_path, host="0.0.0.0")
    try:
        assert "?token=" in server.url, server.url
        result = run_e2e(node, server.url, "--expect-token", "--screenshot", str(SCREENSHOTS / "viewer-token.png"))
    finally:
        server.stop()
    assert any(c["name"] == "the page passes its token on to /api and /ws" for c in result["checks"])


def test_the_robot_picker_of_snakesense_view_switches_robots(node: str, long_recording: Path, tmp_path: Path) -> None:
    """`snakesense view` with two robots on Zenoh (loopback only, scouting off): the page's robot picker
    lists both, and choosing the other brings the page back live on it (its name, its 2 joints)."""
    zenoh = pytest.importorskip("zenoh")  # noqa: F841
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        zport = s.getsockname()[1]
    conf = ROOT / "examples" / "zenoh-loopback.json5"
    beta = tmp_path / "beta.toml"
    beta.write_text('name = "beta"\nmodules = 2\nd1_mm = 20.0\nd2_mm = 20.0\n')
    snakesense = [sys.executable, "-m", "snakesense"]
    network = ["--zenoh-config", str(conf)]
    procs = [subprocess.Popen([*snakesense, "run", str(ROBOT), "--source", f"replay:{long_recording}", "--no-server",
                               "--quiet", "--publish", "zenoh", *network, "--zenoh-listen", f"tcp/127.0.0.1:{zport}"]),
             subprocess.Popen([*snakesense, "run", str(beta), "--source", "sim", "--no-server", "--quiet", "--publish",
                               "zenoh", *network, "--zenoh-connect", f"tcp/127.0.0.1:{zport}"])]
    viewer = subprocess.Popen([*snakesense, "view", "python-n4", "--port", "0", *network, "--zenoh-connect",
                               f"tcp/127.0.0.1:{zport}"], stderr=subprocess.PIPE, text=True)
    procs.append(viewer)
    try:
        url = None
        for line in viewer.stderr:
            if m := URL_LINE.search(line):
                url = m.group(1)
                break
        assert url, "snakesense view printed no address"
        result = run_e2e(node, url, "--pick-robot", "beta")
    finally:
        for p in procs:
            p.send_signal(signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                p.kill()
    assert result["pick"]["before"]["name"].startswith("python-n4 ") and result["pick"]["after"]["joints"] == 2


def test_the_demo_in_the_viewer_stays_in_view_and_shows_the_runs_time(node: str, run_cmd: list[str],
                                                                       tmp_path: Path) -> None:
    """`snakesense demo` (10 modules, random motion): G and everything it can reach stay in the
    default view while it moves (5 s of G), the time shown is since the run started although the
    frames' t_s is the machine's monotonic clock; the screenshot is build/e2e/demo.png."""
    server = RunProcess(run_cmd, None, tmp_path)
    try:
        result = run_e2e(node, server.url, "--watch-s", "5", "--screenshot", str(SCREENSHOTS / "demo.png"))
    finally:
        server.stop()
    reach, time_shown = result["reach"], result["time"]
    assert reach["ok"] and reach["g_samples"] >= 20 and reach["reach_mm"] == pytest.approx(630.0)
    assert time_shown["run_s"] < 90.0 < time_shown["t_s"] or time_shown["run_s"] < time_shown["t_s"] - 1.0
    assert re.match(r"run \d+\.\d s · seq \d+", time_shown["flags"]), time_shown


def test_without_webgl_the_pane_says_why_and_the_numbers_update(node: str, run_cmd: list[str], tmp_path: Path) -> None:
    """A Chromium that cannot start WebGL at all (--disable-gpu --disable-software-rasterizer):
    the 3D pane says so and why, and the numbers beside it still update."""
    server = RunProcess(run_cmd, None, tmp_path)
    try:
        result = run_e2e(node, server.url, "--no-webgl", "--screenshot", str(SCREENSHOTS / "demo-no-webgl.png"))
    finally:
        server.stop()
    names = [c["name"] for c in result["checks"]]
    assert "without WebGL the 3D pane says why" in names and "without WebGL the numbers still update" in names
