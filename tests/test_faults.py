"""Faults during a live run (snakesense.live.session.live with --record and the server): a sensor
silent for 2 s, a node that reboots, CAN error frames and malformed frames, a serial sensor unplugged
and plugged back, replay files cut short, random bytes as a WT901 capture (issue 15, target 6).

Each case runs the live pipeline in this process (python-can's ``virtual`` bus, a pty pair for serial,
replay files in tmp_path) and checks: the run ends as asked (no exception, no hang: every run has a
deadline), the recording holds every frame computed (rows = frames with every sensor heard, same
t_s, the status column of each row naming the frame's stale sensors) and parses, and the health
(the recording's status column, /api/frame's sensor states, /api/status's counters and sensors) says
what happened while the fault lasted and recovers when it ends. What each flag means during each
fault: docs/can.md#faults-and-health.

Times: a 2-core shared machine, so the stale threshold is 150 ms (not 50) and the checks leave
0.25 s around each fault's edges; nothing here asserts a speed.
"""

from __future__ import annotations

import csv
import json
import math
import struct
import threading
import time
import urllib.error
import urllib.request
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import can
import numpy as np
import pytest

from snakesense import Robot, _core
from snakesense.io.csv import frame_status, read_angles
from snakesense.live.session import live
from snakesense.sources import DEG_PER_LSB, STATUS_SENSOR_TIMEOUT
from snakesense.sources.can import CanSource

MAX_AGE_MS = 150.0
RATE_HZ = 100.0
EDGE_S = 0.25          # rows this close to a fault's start or end are not judged
GUARD_S = 20.0         # no run may last longer than this (a hang fails the test instead of blocking CI)
ROBOT = Robot(modules=2)  # sensors P0..P2 on CAN nodes 0..2


def angles_deg(node: int, t_s: float) -> tuple[float, float, float]:
    return (20.0 * math.sin(1.3 * t_s + node), 10.0 * math.cos(0.7 * t_s + node), 30.0 * math.sin(0.2 * t_s) + node)


# ---- what a run saw: every result, /api/frame and /api/status while it ran ----

class Collect:
    """A pipeline output keeping every frame it is given (the frames are new objects every cycle)."""

    def __init__(self):
        self.frames = []

    def on_result(self, result):
        self.frames.append(result.frame)

    def close(self):
        pass


class Poller:
    """GETs /api/frame and /api/status every 40 ms while the run goes: (monotonic, frame, status)."""

    def __init__(self):
        self.docs: list[tuple[float, dict | None, dict]] = []
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.base = ""

    def start(self, base_url: str) -> None:
        self.base = base_url
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def get(self, path: str) -> dict | None:
        try:
            with urllib.request.urlopen(self.base + path, timeout=0.5) as r:
                return json.loads(r.read())
        except urllib.error.HTTPError as e:  # /api/frame: 503 before the first frame
            return None if e.code == 503 else {"error": e.code}
        except OSError:  # the server has stopped (the run is over)
            return {"error": "no server"}

    def _run(self) -> None:
        while not self._stop.wait(0.04):
            t = time.monotonic()
            frame, status = self.get("api/frame"), self.get("api/status")
            if "error" not in (frame or {}) and "error" not in status:
                self.docs.append((t, frame, status))

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5)


@dataclass
class Run:
    frames: list
    docs: list
    final_status: dict
    directory: Path
    stats: object
    source: object
    robot: Robot
    t0: float = math.nan   # the fault plan's time 0 (monotonic)


def run_live(tmp_path: Path, source, seconds: float | None, robot: Robot = ROBOT,
             on_started: Callable | None = None, fast: bool = False) -> Run:
    """live() on ``source`` with --record and the server, polled; stops ``seconds`` after the run has
    started (on_started), or when a replay ends; never runs longer than GUARD_S."""
    collect, poller = Collect(), Poller()
    stop, hung = threading.Event(), threading.Event()
    guard = threading.Timer(GUARD_S, lambda: (hung.set(), stop.set()))
    guard.start()
    directory = tmp_path / "rec"
    final: dict = {}
    t0 = [math.nan]

    def started(pipeline, server):
        poller.start(server.base_url)
        t0[0] = time.monotonic()
        if seconds is not None:
            timer = threading.Timer(seconds, stop.set)
            timer.daemon = True
            timer.start()
        if on_started is not None:
            on_started()

    def ended(pipeline, server):
        final.update(poller.get("api/status"))
        stop.set()

    try:
        run = live(robot, source, rate_hz=RATE_HZ, max_age_ms=MAX_AGE_MS, record=str(directory), port=0, fast=fast,
                   stop=stop, outputs=[collect], on_started=started, on_source_ended=ended)
    finally:
        guard.cancel()
        poller.stop()
    assert not hung.is_set(), f"the run did not end within {GUARD_S} s"
    if not final and poller.docs:
        final = poller.docs[-1][2]
    return Run(collect.frames, poller.docs, final, directory, run.stats, source, robot, t0[0])


def read_recording(directory: Path, robot: Robot = ROBOT) -> tuple[np.ndarray, list[str]]:
    """The recording's t_s and status column, checked to parse: angles.csv through read_angles,
    shape.csv row by row (every cell a number but the last), the status columns of both equal."""
    with read_angles(directory / "angles.csv", robot) as reader:
        chunks = list(reader)
    t_s = np.concatenate([c.t_s for c in chunks]) if chunks else np.empty(0)
    statuses = []
    for name in ("angles.csv", "shape.csv"):
        with open(directory / name, newline="") as f:
            rows = list(csv.reader(f))
        header, body = rows[0], rows[1:]
        assert header[-1] == "status"
        for k, row in enumerate(body):
            assert len(row) == len(header), f"{name}:{k + 2}: {len(row)} cells, the header {len(header)}"
            for cell in row[:-1]:
                assert cell == "" or math.isfinite(float(cell)), f"{name}:{k + 2}: {cell!r}"
        statuses.append([row[-1] for row in body])
    assert statuses[0] == statuses[1]
    return t_s, statuses[0]


def check_complete(run: Run) -> tuple[np.ndarray, list[str]]:
    """Every frame computed with every sensor heard is a row, in order, with its own status."""
    t_s, status = read_recording(run.directory, run.robot)
    recorded = [f for f in run.frames if "missing" not in f.state]
    assert len(t_s) == len(recorded) > 0
    np.testing.assert_allclose(t_s, [f.t_s for f in recorded], rtol=0, atol=1e-6)  # 6 decimals
    assert status == [frame_status(f.state) for f in recorded]
    assert run.stats.frames == len(run.frames)
    return t_s, status


def judged(t: float, window: tuple[float, float]) -> str:
    """'in', 'out' or '' (too close to an edge to judge) for a time relative to the fault plan."""
    a, b = window
    if a + EDGE_S <= t <= b - 0.05:
        return "in"
    if t < a - 0.05 or t > b + EDGE_S:
        return "out"
    return ""


def check_flags(run: Run, platform: int, window: tuple[float, float]) -> None:
    """The sensor of ``platform`` is flagged stale while the fault lasts and fresh again after it:
    in the recording's status column, in the frames and in /api/frame."""
    t_s, status = check_complete(run)
    rel = t_s - run.t0
    inside = [s for t, s in zip(rel, status) if judged(t, window) == "in"]
    after = [s for t, s in zip(rel, status) if t > window[1] + EDGE_S]
    assert inside and all(f"P{platform}" in s.partition(":")[2].split("+") for s in inside), inside
    assert after and recovered(after, "ok")
    # a fault of one sensor flags that one: the others are as fresh as before and after
    others = [s for t, s in zip(rel, status) if judged(t, window) == "out" and s != "ok"]
    assert len(others) <= 0.05 * len(status), others
    # /api/frame says so too: stale while the fault lasts, ok after
    api = [(t - run.t0, doc["sensors"][platform]["status"]) for t, doc, _ in run.docs if doc is not None]
    assert any(s == "stale" for t, s in api if judged(t, window) == "in")
    assert recovered([s for t, s in api if t > window[1] + EDGE_S], "ok")


def recovered(after: list, good) -> bool:
    """Whether what came after a fault is good again: most of it, and some of its last five (a late
    thread on a busy machine may make a sensor look stale for a moment)."""
    return len(after) > 0 and after.count(good) >= 0.8 * len(after) and good in after[-5:]


def status_over(run: Run, window: tuple[float, float]) -> tuple[list[dict], list[dict]]:
    """The /api/status documents polled inside the fault window and after it."""
    inside = [s for t, _, s in run.docs if judged(t - run.t0, window) == "in"]
    after = [s for t, _, s in run.docs if t - run.t0 > window[1] + EDGE_S]
    return inside, after


# ---- CAN nodes on a virtual bus ----

@dataclass
class NodePlan:
    """What the nodes do when (seconds from the start): ``silent`` (the node's WT901 is silent: the node
    sends its timeout frame every 100 ms, docs/can.md), ``off`` (the node sends nothing), ``reboot_at``
    (the node restarts: its counter begins again at 0), ``burst`` (a callable returning extra
    messages, called once at ``burst_at``); ``counter0``: the nodes' first counter."""

    silent: dict[int, tuple[float, float]] = field(default_factory=dict)
    off: dict[int, tuple[float, float]] = field(default_factory=dict)
    reboot_at: dict[int, float] = field(default_factory=dict)
    burst_at: float = math.inf
    burst: Callable[[], list] | None = None
    counter0: int = 0


class CanNodes:
    """Nodes 0..n sending snakesense Euler frames at 100 Hz on a virtual bus, following a NodePlan."""

    def __init__(self, channel: str, plan: NodePlan, nodes: int = ROBOT.sensor_count):
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.plan = plan
        self.nodes = nodes
        self.counter = [plan.counter0] * nodes  # the next sample's counter
        self.last_counter = [255] * nodes  # of the last real sample (255: none yet, as the firmware)
        self.sent_samples = [0] * nodes
        self.burst_sent = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self.t0 = math.nan

    def start(self) -> None:
        self.t0 = time.monotonic()
        self._thread.start()

    def _send(self, can_id: int, data: bytes) -> None:
        self.bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))

    def _run(self) -> None:
        plan, k = self.plan, 0
        rebooted = set()
        burst_done = False
        while not self._stop.is_set():
            t = k / RATE_HZ
            delay = self.t0 + t - time.monotonic()
            if delay > 0 and self._stop.wait(delay):
                return
            for node in range(self.nodes):
                if node in plan.reboot_at and t >= plan.reboot_at[node] and node not in rebooted:
                    rebooted.add(node)
                    self.counter[node], self.last_counter[node] = 0, 255
                a, b = plan.off.get(node, (math.inf, math.inf))
                if a <= t < b:  # its samples are lost: the counter goes on
                    self.counter[node] = (self.counter[node] + 1) & 0xFF
                    continue
                a, b = plan.silent.get(node, (math.inf, math.inf))
                if a <= t < b:
                    if round((t - a) * RATE_HZ) % 10 == 9:  # a timeout frame every 100 ms, after 100 ms
                        self._send(*_core.can_pack("euler", node, [0, 0, 0], self.last_counter[node],
                                                   STATUS_SENSOR_TIMEOUT))
                    continue
                raw = [round(v / DEG_PER_LSB) for v in angles_deg(node, t)]
                self._send(*_core.can_pack("euler", node, raw, self.counter[node], 0))
                self.last_counter[node] = self.counter[node]
                self.counter[node] = (self.counter[node] + 1) & 0xFF
                self.sent_samples[node] += 1
            if t >= plan.burst_at and not burst_done and plan.burst is not None:
                burst_done = True
                for msg in plan.burst():
                    self.bus.send(msg)
                    self.burst_sent += 1
            k += 1

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(5)
        self.bus.shutdown()


def malformed_burst() -> list:
    """Error frames, wrong DLCs on snakesense ids, unknown ids with garbage, a node the robot does not
    have, remote and extended frames: 100 of each kind (600 in one burst)."""
    rng = np.random.default_rng(7)
    out = []
    for k in range(100):
        out.append(can.Message(is_error_frame=True, arbitration_id=0x20000080, data=b"\x00" * 8,
                               is_extended_id=True))
        dlc = int(rng.integers(0, 8))  # 0..7: not 8
        out.append(can.Message(arbitration_id=0x100 + k % 3, data=rng.bytes(dlc), is_extended_id=False))
        out.append(can.Message(arbitration_id=int(rng.choice([0x050, 0x7FF, 0x200 + k, 0x0A0])),
                               data=rng.bytes(int(rng.integers(0, 9))), is_extended_id=False))
        out.append(can.Message(arbitration_id=0x100 + 40, data=rng.bytes(8), is_extended_id=False))  # node 40
        out.append(can.Message(arbitration_id=0x101, is_remote_frame=True, dlc=8, is_extended_id=False))
        out.append(can.Message(arbitration_id=0x1ABCDE, data=rng.bytes(8), is_extended_id=True))
    return out


def can_run(tmp_path: Path, plan: NodePlan, seconds: float) -> tuple[Run, CanNodes]:
    channel = uuid.uuid4().hex
    source = CanSource(f"can:virtual:{channel}", ROBOT)
    nodes = CanNodes(channel, plan)
    try:
        run = run_live(tmp_path, source, seconds, on_started=nodes.start)
    finally:
        nodes.stop()
    run.t0 = nodes.t0
    return run, nodes


def test_a_sensor_silent_for_2_s_is_stale_meanwhile_and_fresh_again_after(tmp_path):
    window = (0.6, 2.6)
    run, nodes = can_run(tmp_path, NodePlan(silent={1: window}), seconds=3.3)
    check_flags(run, 1, window)
    last = run.frames[-1]
    # the timeout frames are no measurement: no drop, no duplicate, and they were seen
    assert last.sensors[1].drops == 0 and last.sensors[1].duplicates == 0
    inside, after = status_over(run, window)
    assert any(s["sensors"][1]["state"] == "stale" and "timeout" in s["sensors"][1]["status"] for s in inside)
    assert recovered([(s["sensors"][1]["state"], s["sensors"][1]["status"]) for s in after], ("ok", []))
    assert after[-1]["sensors"][1]["drops"] == 0 and after[-1]["sensors"][1]["timeout_frames"] >= 15
    assert run.stats.ended == "stopped"  # by the test, after its seconds


def test_a_node_off_for_1_s_counts_its_lost_samples_as_drops(tmp_path):
    """The other side of the reboot check: a node that was off (nothing sent, its counter going on)
    lost samples, and its counter gap says how many, also when the counter comes back as 0 (the
    node is off from counter 156 for 100 samples), which is not a restart."""
    window = (0.56, 1.56)
    run, nodes = can_run(tmp_path, NodePlan(off={1: window}, counter0=100), seconds=2.1)
    check_flags(run, 1, window)
    last = run.frames[-1].sensors[1]
    assert last.drops == 100 and last.restarts == 0


@pytest.mark.parametrize("silent_after_boot", [False, True], ids=["sending", "sensor-not-up-yet"])
def test_a_node_that_reboots_is_a_restart_not_a_huge_gap(tmp_path, silent_after_boot):
    """Node 1 stops for 0.5 s and starts again with its counter from 0, after 100 samples (the gap
    would read 155 lost samples); or, its WT901 not sending yet, first with timeout frames with the
    counter 255 (no sample since it started) for 0.3 s."""
    window = (1.0, 1.8 if silent_after_boot else 1.5)
    plan = NodePlan(off={1: (1.0, 1.5)}, reboot_at={1: 1.5}, silent={1: (1.5, 1.8)} if silent_after_boot else {})
    run, nodes = can_run(tmp_path, plan, seconds=window[1] + 0.7)
    check_flags(run, 1, window)
    last = run.frames[-1].sensors[1]
    assert last.restarts == 1 and last.drops == 0 and last.duplicates == 0
    assert last.timeout_frames == (3 if silent_after_boot else 0)
    api = run.final_status["sensors"][1]
    assert api["restarts"] == 1 and api["drops"] == 0
    from snakesense.cli.sensors import sensors_table  # snakesense sensors shows it too: drops, restart

    rows = [line.split() for line in sensors_table(run.frames[-1], ROBOT, run.source, 0.0)[2:5]]
    assert [row[-4:-2] for row in rows] == [["0", "0"], ["0", "1"], ["0", "0"]]
    assert all(s.restarts == 0 and s.drops == 0 for p, s in enumerate(run.frames[-1].sensors) if p != 1)


def test_error_frames_and_a_burst_of_malformed_frames_are_counted_and_change_nothing_else(tmp_path):
    plan = NodePlan(burst_at=0.8, burst=malformed_burst)
    run, nodes = can_run(tmp_path, plan, seconds=1.8)
    t_s, status = check_complete(run)
    assert nodes.burst_sent == 600
    counters = run.final_status["source_counters"]
    assert counters["error_frames"] == 100 and counters["bad_dlc"] == 100 and counters["node_beyond_robot"] == 100
    assert counters["remote_frames"] == 100 and counters["extended_ids"] == 100 and counters["unknown_ids"] == 100
    accounted = ("samples", "error_frames", "bad_dlc", "node_beyond_robot", "remote_frames", "extended_ids",
                 "unknown_ids")
    assert counters["frames"] == sum(counters[k] for k in accounted)
    # not a sample lost or made up: no drops, every sensor fresh (allowing the rare late thread)
    assert all(s.drops == 0 and s.restarts == 0 for s in run.frames[-1].sensors)
    assert status.count("ok") >= 0.95 * len(status) and recovered(status, "ok")
    assert recovered([[x["state"] for x in s["sensors"]] for _, _, s in run.docs], ["ok"] * 3)



class FailingBus:
    """A python-can bus whose receive fails while ``failing`` is set, as socketcan's does while its
    interface is down (CanOperationError: Network is down)."""

    def __init__(self, bus):
        self.bus = bus
        self.failing = threading.Event()
        self.failures = 0

    def recv(self, timeout=None):
        if self.failing.is_set():
            self.failures += 1
            raise can.CanOperationError("Error receiving: Network is down [Error Code 100]")
        return self.bus.recv(timeout=timeout)

    def shutdown(self):
        self.bus.shutdown()


def test_a_bus_that_fails_to_receive_for_a_while_is_counted_and_read_again(tmp_path):
    channel = uuid.uuid4().hex
    source = CanSource(f"can:virtual:{channel}", ROBOT)
    source.bus = failing = FailingBus(source.bus)
    nodes = CanNodes(channel, NodePlan())
    window = (0.6, 1.2)
    timers = [threading.Timer(window[0], failing.failing.set), threading.Timer(window[1], failing.failing.clear)]

    def started():
        nodes.start()
        for timer in timers:
            timer.start()

    try:
        run = run_live(tmp_path, source, 1.9, on_started=started)
    finally:
        nodes.stop()
    run.t0 = nodes.t0
    t_s, status = check_complete(run)
    rel = t_s - run.t0
    inside = [s for t, s in zip(rel, status) if judged(t, window) == "in"]
    after = [s for t, s in zip(rel, status) if t > window[1] + EDGE_S]
    assert inside and set(inside) == {"degraded:P0+P1+P2"} and recovered(after, "ok")
    assert failing.failures > 0 and run.final_status["source_counters"]["bus_errors"] == failing.failures
    inside_api, after_api = status_over(run, window)
    assert inside_api and all("Network is down" in s["bus_error"] for s in inside_api)
    assert after_api and all(s["bus_error"] is None for s in after_api) and run.final_status["ports"] is None
    assert recovered([[x["state"] for x in s["sensors"]] for s in after_api], ["ok"] * 3)


# ---- the counter of a sensor through faults, in simulated time (the assembler alone) ----

def counter_samples(script: list[tuple]) -> list:
    """Euler samples of platform 0 from a script of (what, seconds): "send" at 100 Hz with the counter
    going on, "lose" (the counter goes on, nothing arrives), "silent" (timeout frames every 100 ms with
    the last counter), "off" (nothing), "reboot" (the counter begins again; timeout frames say 255)."""
    from snakesense.sources import Sample

    out, t, counter, last = [], 10.0, 0, 255
    for what, seconds in script:
        steps = round(seconds * RATE_HZ)
        if what == "reboot":
            counter, last = 0, 255
            continue
        for k in range(steps):
            t += 1 / RATE_HZ
            if what == "send":
                out.append(Sample(t, 0, "euler", (1.0, 2.0, 3.0), counter, 0))
                last, counter = counter, (counter + 1) & 0xFF
            elif what == "lose":
                counter = (counter + 1) & 0xFF
            elif what == "silent" and k % 10 == 9:
                out.append(Sample(t, 0, "euler", (0.0, 0.0, 0.0), last, STATUS_SENSOR_TIMEOUT))
    return out


@pytest.mark.parametrize("script, drops, restarts", [
    ([("send", 3.0)], 0, 0),                                                     # wraps 255 -> 0: no gap
    ([("send", 1.0), ("lose", 0.3), ("send", 1.0)], 30, 0),
    ([("send", 1.0), ("off", 0.3), ("reboot", 0), ("send", 1.0)], 0, 1),
    ([("send", 1.0), ("off", 0.3), ("reboot", 0), ("silent", 0.5), ("send", 1.0)], 0, 1),  # timeout frames: 255
    # a silence with timeout frames does not skew the sensor's interval: 100 samples lost from counter 156
    # (the counter comes back as 0) after it are lost samples, not a restart
    ([("send", 1.0), ("silent", 2.0), ("send", 0.56), ("lose", 1.0), ("send", 0.5)], 100, 0),
    ([("send", 1.0), ("silent", 2.0), ("send", 0.2), ("off", 0.3), ("reboot", 0), ("send", 0.5)], 0, 1),
    ([("send", 1.0), ("off", 5.0), ("reboot", 0), ("send", 0.5)], 0, 1),
    # after 1260 periods (12.6 s) the time says too little of the wrapped counter: the gap it shows is drops
    ([("send", 1.0), ("off", 13.0), ("reboot", 0), ("send", 0.5)], 156, 0),
], ids=["wrap", "lost", "reboot", "reboot-silent", "lost-after-silence", "reboot-after-silence", "reboot-5s",
        "reboot-13s"])
def test_the_counter_tells_lost_samples_from_a_reboot(script, drops, restarts):
    from snakesense.sources import FrameAssembler

    assembler = FrameAssembler(ROBOT, RATE_HZ, MAX_AGE_MS)
    samples = counter_samples(script)
    assembler.add_many(samples)
    s = assembler.frame(samples[-1].t_s).sensors[0]
    assert (s.drops, s.restarts, s.duplicates) == (drops, restarts, 0)
    assert s.timeout_frames == sum(x.status == STATUS_SENSOR_TIMEOUT for x in samples)

# ---- a serial sensor unplugged and plugged back ----

def test_a_serial_sensor_unplugged_and_plugged_back_is_reconnected(tmp_path):
    """Two WT901s on pty pairs; the second is unplugged (its pty closed, its path gone) for 1 s and
    plugged back (a new pty behind the same path): the source reopens it (every 0.1 s here)."""
    from snakesense.sources.serialport import SerialSource
    from wt901sim import SimulatedWt901

    robot = Robot(modules=1)
    sims = [SimulatedWt901(tmp_path / f"ttyWT{k}", rate_hz=100, angles_deg=lambda t, k=k: angles_deg(k, t))
            for k in range(2)]
    window = (0.6, 1.6)
    for sim in sims:
        sim.start()
    try:
        source = SerialSource(f"serial:{sims[0].link},{sims[1].link}", robot, reopen_interval_s=0.1)
        t_unplug = threading.Timer(window[0], sims[1].unplug)
        t_replug = threading.Timer(window[1], sims[1].replug)

        def started():
            t_unplug.start()
            t_replug.start()

        run = run_live(tmp_path, source, 2.3, robot=robot, on_started=started)
    finally:
        for sim in sims:
            sim.stop()
    check_flags(run, 1, window)
    inside, after = status_over(run, window)
    assert inside and all(s["source_counters"]["ports_disconnected"] == 1 for s in inside)
    assert all(not s["ports"][1]["connected"] and s["ports"][1]["last_error"] and s["ports"][0]["connected"]
               for s in inside)
    assert [p["connected"] for p in run.final_status["ports"]] == [True, True]
    assert run.final_status["ports"][1]["reconnects"] == 1 and run.final_status["bus_error"] is None
    counters = run.final_status["source_counters"]
    assert counters["ports_disconnected"] == 0 and counters["disconnects"] == 1 and counters["reconnects"] == 1
    assert recovered([s["sensors"][1]["state"] for s in after], "ok")


# ---- replay files cut short ----

REPLAY_ROWS = 1500  # 15 s at 100 Hz: the MCAP file has two chunks (about 1000 rows each) and a part
TEXT = (".csv", ".log", ".asc", ".trc")


def write_recording(path: Path) -> None:
    """The same 15 s of three sensors in the format of ``path``'s suffix (WT901 packets, CAN frames,
    angles rows, MCAP samples)."""
    from snakesense.io.canlog import write_can_log
    from snakesense.io.csv import angles_header
    from snakesense.io.mcap import write_angles_mcap
    from snakesense.io.wt901capture import Wt901CaptureWriter
    from wt901sim import encode, raw_angle

    t_s = 50.0 + np.arange(REPLAY_ROWS) / RATE_HZ
    euler = np.array([[angles_deg(p, t) for p in range(ROBOT.sensor_count)] for t in t_s])
    suffix = path.suffix
    if suffix == ".csv":
        np.savetxt(path, np.column_stack([t_s, euler.reshape(len(t_s), -1)]), delimiter=",", fmt="%.6f",
                   header=",".join(angles_header(ROBOT)), comments="")
    elif suffix == ".mcap":
        write_angles_mcap(path, ROBOT, t_s, euler)
    elif suffix == ".wt901":
        with Wt901CaptureWriter(path) as w:
            for t, e in zip(t_s, euler):
                for p, (roll, pitch, yaw) in enumerate(e):
                    w.write(t, p, encode(0x53, [raw_angle(roll), raw_angle(pitch), raw_angle(yaw), 0]))
    else:
        frames = [(t + p * 1e-5, *_core.can_pack("euler", p, [round(v / DEG_PER_LSB) for v in e[p]], k % 256, 0))
                  for k, (t, e) in enumerate(zip(t_s, euler)) for p in range(ROBOT.sensor_count)]
        with open(path, "wb") as f:
            write_can_log(f, suffix, frames, start_s=0.0)


def cut_inside_a_record(data: bytes, suffix: str) -> int:
    """Where to cut a file of that format, about 60 % in, inside a record."""
    if suffix in TEXT:
        return data.index(b"\n", int(0.6 * len(data))) + 10  # 9 characters into a line
    if suffix == ".wt901":
        from snakesense.io.wt901capture import MAGIC

        record = 8 + 1 + 2 + 11
        return len(MAGIC) + record * int(0.6 * (len(data) - len(MAGIC)) / record) + 5
    return int(0.6 * len(data))  # .blf: inside a compressed container; .mcap: inside a chunk


def replayed_samples(path: Path) -> int:
    from snakesense.sources import open_source

    with open_source(f"replay:{path}", ROBOT, fast=True) as source:
        return sum(1 for _ in source)


@pytest.mark.parametrize("suffix", [".csv", ".log", ".asc", ".trc", ".blf", ".mcap", ".wt901"])
@pytest.mark.parametrize("cut", [True, False], ids=["cut", "whole"])
def test_a_replay_file_cut_inside_a_record_ends_the_replay_and_says_so(tmp_path, suffix, cut):
    whole = tmp_path / f"whole{suffix}"
    write_recording(whole)
    data = whole.read_bytes()
    path = tmp_path / f"replay{suffix}"
    at = cut_inside_a_record(data, suffix) if cut else len(data)
    path.write_bytes(data[:at])
    run = run_live(tmp_path, f"replay:{path}", None, fast=True)
    assert run.stats.ended == "source ended"
    t_s, status = check_complete(run)
    assert set(status) == {"ok"}  # a cut is no stale sensor
    samples = sum(s.samples for s in run.frames[-1].sensors)
    if not cut:
        assert samples == REPLAY_ROWS * ROBOT.sensor_count
    elif suffix in TEXT or suffix == ".wt901":  # every whole record before the cut, not the cut one
        before = data[:data.rindex(b"\n", 0, at) + 1] if suffix in TEXT else data[:at - 5]
        (tmp_path / f"before{suffix}").write_bytes(before)
        assert samples == replayed_samples(tmp_path / f"before{suffix}") > 0.5 * REPLAY_ROWS * ROBOT.sensor_count
    else:  # .blf and .mcap: what came before the compressed block that is cut
        assert 0.3 * REPLAY_ROWS * ROBOT.sensor_count < samples < REPLAY_ROWS * ROBOT.sensor_count
    flag = "decode_errors" if suffix in (".log", ".asc", ".trc", ".blf") else "truncated"
    assert run.final_status["source_ended"] is True
    assert run.final_status["source_counters"][flag] == int(cut)
    assert run.final_status["source_counters"].get("time_jumps", 0) == 0


# ---- random bytes as a WT901 capture ----

RANDOM_MB = 100


@pytest.fixture(scope="module")
def random_bytes(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("random") / "random.bin"
    path.write_bytes(np.random.default_rng(15).bytes(RANDOM_MB << 20))
    return path


@pytest.mark.parametrize("form", ["raw", "capture"])
def test_100_mb_of_random_bytes_as_a_wt901_capture(tmp_path, random_bytes, form):
    """As one sensor's raw byte stream (.bin), and after the capture's magic line (.wt901: records of
    random times, platforms and lengths): replayed whole, every byte accounted for, nothing recorded
    from it that is not a frame. (It takes about a second: the C parser and numpy do the bytes.)"""
    from snakesense.io.wt901capture import MAGIC

    if form == "raw":
        path = random_bytes
    else:
        path = tmp_path / "random.wt901"
        with open(path, "wb") as f:
            f.write(MAGIC)
            f.write(random_bytes.read_bytes())
    robot = Robot(modules=1)
    run = run_live(tmp_path, f"replay:{path}", None, robot=robot, fast=True)
    assert run.stats.ended == "source ended"
    # the recording parses and holds a row per frame with both sensors heard (few: random packets)
    recorded = [f for f in run.frames if "missing" not in f.state]
    assert len(read_recording(run.directory, robot)[0]) == len(recorded)
    counters = run.final_status["source_counters"]
    assert counters["checksum_errors"] > 0 and counters["bytes_skipped"] > 0
    if form == "raw":  # every byte is a packet or skipped (but the last few, less than a packet)
        assert 0 <= (RANDOM_MB << 20) - 11 * counters["packets"] - counters["bytes_skipped"] < 11
    else:
        assert counters["platform_beyond_robot"] > 0.9 * (RANDOM_MB << 20) / 32768  # random platforms: 2 of 256 ours
        assert counters["truncated"] == 1  # the last random length runs past the end


def test_random_bytes_without_the_magic_are_refused_before_anything_is_written(tmp_path):
    from snakesense.io.wt901capture import CaptureError

    path = tmp_path / "random.wt901"
    path.write_bytes(np.random.default_rng(1).bytes(1 << 16))
    with pytest.raises(CaptureError, match="not a WT901 capture"):
        live(ROBOT, f"replay:{path}", record=str(tmp_path / "rec"), serve=False)
    assert not (tmp_path / "rec").exists()


def test_garbage_times_in_a_capture_neither_hang_a_replay_nor_make_hours_of_frames(tmp_path):
    """A capture of 1.5 s whose every 15th record has a random time (random float64 bits: 1e-200,
    -6e13, 2e274, ...): the replay puts those at the time before them and goes on."""
    from snakesense.io.wt901capture import MAGIC
    from wt901sim import encode

    robot = Robot(modules=1)
    rng = np.random.default_rng(3)
    body, t = bytearray(MAGIC), 100.0
    for k in range(150):
        packet = encode(0x53, [10 * k, -10 * k, 0, 0])
        bad = k % 15 == 7
        t_s = struct.unpack("<d", rng.bytes(8))[0] if bad else t
        t += 0 if bad else 0.01
        for p in range(2):  # a record per sensor, with the same time
            body += struct.pack("<dBH", t_s, p, len(packet)) + packet
    path = tmp_path / "garbage.wt901"
    path.write_bytes(bytes(body))
    for fast in (True, False):
        run = run_live(tmp_path / ("fast" if fast else "realtime"), f"replay:{path}", None, robot=robot, fast=fast)
        assert run.stats.ended == "source ended"
        counters = run.final_status["source_counters"]
        assert counters["time_jumps"] == 10 - counters["bad_records"] // 2 and counters["packets"] == 300
        t_s, status = check_complete(run)
        # 2.9 s of frames on the file's clock (fast) or the wall clock (real time), not the jumps' hours
        if fast:
            assert len(run.frames) <= 150 and 100.0 <= t_s.min() and t_s.max() <= 101.5
        else:
            assert len(run.frames) <= 190
        assert sum(s.samples for s in run.frames[-1].sensors) == 300 - counters["bad_records"]


def test_a_recording_whose_clock_jumps_goes_on_from_before_the_jump(tmp_path):
    """Two recordings in one candump log, the second 14 hours later: replayed as one (in real time
    it does not wait 14 hours; fast, it does not make 5 million frames of the gap)."""
    from snakesense.io.canlog import write_can_log
    from snakesense.sources import open_source

    frames = [(t0 + k / RATE_HZ + p * 1e-5, *_core.can_pack("euler", p, [100 * k, 0, 0], k % 256, 0))
              for t0 in (100.0, 50_000.0) for k in range(100) for p in range(ROBOT.sensor_count)]
    path = tmp_path / "two.log"
    with open(path, "wb") as f:
        write_can_log(f, ".log", frames)
    with open_source(f"replay:{path}", ROBOT, fast=True) as source:
        t_s = np.array([s.t_s for s in source])
        assert source.counters["time_jumps"] == 1
    assert len(t_s) == 600 and 0 <= np.diff(t_s).min() and np.diff(t_s).max() < 0.011
    assert t_s[0] == 100.0 and t_s[-1] == pytest.approx(100.0 + 1.98, abs=1e-4)
    run = run_live(tmp_path, f"replay:{path}", None, fast=False)
    assert run.stats.ended == "source ended" and run.final_status["source_counters"]["time_jumps"] == 1
    t_rec, status = check_complete(run)
    assert 150 <= len(t_rec) <= 205 and status.count("ok") >= 0.9 * len(status)


@pytest.mark.parametrize("cut", [True, False], ids=["cut", "whole"])
def test_snakesense_run_on_a_cut_replay_exits_0_and_its_summary_names_the_fault(tmp_path, capsys, cut):
    from snakesense.cli import main

    robot_file = tmp_path / "robot.toml"
    robot_file.write_text('name = "faults"\nmodules = 2\nd1_mm = 25.0\nd2_mm = 30.0\n')
    whole = tmp_path / "whole.csv"
    write_recording(whole)
    data = whole.read_bytes()
    path = tmp_path / "replay.csv"
    path.write_bytes(data[:cut_inside_a_record(data, ".csv")] if cut else data)
    rc = main(["run", str(robot_file), "--source", f"replay:{path}", "--record", str(tmp_path / "rec"), "--no-server",
               "--fast"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    summary = err.strip().splitlines()[-1]  # the banner and the summary go to stderr
    assert summary.endswith("; faults: truncated 1") if cut else "faults:" not in summary
    rows = len(read_recording(tmp_path / "rec", Robot.from_toml(robot_file))[0])
    assert f"recorded {rows} rows" in summary and (rows < REPLAY_ROWS if cut else rows == REPLAY_ROWS)
