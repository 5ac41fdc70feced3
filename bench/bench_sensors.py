"""snakesense sensor-codec benchmark: WT901 parse throughput and CAN decode rate.

    .venv/bin/python bench/bench_sensors.py            # full run
    .venv/bin/python bench/bench_sensors.py --quick    # fewer repeats, smaller inputs

Measures, on the same 10 MB WT901 byte stream (angle + quaternion packets, as a sensor at
100 Hz sends them; and a noisy copy with garbage bursts holding 0x55 bytes):
  - C: ss_wt901_parse in a loop (bench/bench_wt901.c, built here with the package's flags);
  - Python: snakesense._core.Wt901Parser.feed on the whole stream in one call, and in 4 KiB
    reads (a serial port's), and the cost of one 100 Hz sample (22 bytes) per call;
and snakesense CAN frames decoded per second from Python: _core.can_unpack one frame per
call, and _core.can_unpack_many on arrays; the frame assembler's added latency and the CPU
of a live 21-node bus read through CanSource (python-can virtual bus), and the rate of
`snakesense convert` on a candump log. The best repeat is the headline, the median
follows. Before timing it checks that C and Python decode the same packets. Writes
bench/results/sensors.md (git-ignored: numbers belong to a machine and a day).

run(quick) returns the results as a dict, for bench/run.py to call.
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from snakesense import _core

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "bench" / "results"
BUILD = REPO / "build" / "bench"
# The package build's flags for the core (CMake Release + interprocedural optimisation, PIC), as bench/run.py.
C_FLAGS = ["-std=c99", "-O3", "-DNDEBUG", "-flto=auto", "-fno-fat-lto-objects", "-fPIC"]
NODES, RATE_HZ = 21, 100


def wt901_stream(n_bytes: int, noisy: bool, seed: int = 3) -> bytes:
    """Angle and quaternion packets alternately (random words); noisy: after every 100th
    packet a 50-byte garbage burst, one byte in five 0x55 (about 4% of the stream)."""
    rng = np.random.default_rng(seed)
    count = n_bytes // 11
    words = rng.integers(-32768, 32768, (count, 4)).astype("<i2")
    pk = np.empty((count, 11), dtype=np.uint8)
    pk[:, 0] = 0x55
    pk[:, 1] = np.where(np.arange(count) % 2 == 0, 0x53, 0x59)
    pk[:, 2:10] = words.view(np.uint8).reshape(count, 8)
    pk[:, 10] = pk[:, :10].sum(axis=1, dtype=np.uint32) & 0xFF
    if not noisy:
        return pk.tobytes()
    parts = []
    for first in range(0, count, 100):
        parts.append(pk[first:first + 100].tobytes())
        junk = rng.integers(0, 256, 50, dtype=np.uint8)
        junk[rng.random(50) < 0.2] = 0x55
        parts.append(junk.tobytes())
    return b"".join(parts)[:n_bytes]


def build_c() -> Path:
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if cc is None:
        sys.exit("bench_sensors: no C compiler (cc) found")
    BUILD.mkdir(parents=True, exist_ok=True)
    exe = BUILD / "bench_wt901"
    sources = [REPO / "bench" / "bench_wt901.c", REPO / "core" / "src" / "ss_wt901.c", REPO / "core" / "src" / "ss_types.c"]
    subprocess.run([cc, *C_FLAGS, "-I", str(REPO / "core" / "include"), *map(str, sources), "-o", str(exe)], check=True)
    return exe


def run_c(exe: Path, stream_file: Path, repeats: int) -> dict:
    out = subprocess.run([str(exe), str(stream_file), str(repeats)], check=True, capture_output=True, text=True).stdout
    rates = [float(line.split()[1]) for line in out.splitlines() if line.startswith("mb_per_s ")]
    info = dict(line.split(" ", 1) for line in out.splitlines() if not line.startswith("mb_per_s "))
    return {"mb_per_s": rates, **{k: int(v) for k, v in info.items()}}


def best_median(values: list[float]) -> tuple[float, float]:
    return max(values), statistics.median(values)


def python_feed(stream: bytes, repeats: int, chunk: int | None) -> tuple[list[float], _core.Wt901Parser, int]:
    rates, packets = [], 0
    view = memoryview(stream)
    for _ in range(repeats):
        parser = _core.Wt901Parser()
        start = time.perf_counter()
        if chunk is None:
            types, words = parser.feed(stream)
            packets, word_sum = len(types), int(words.sum(dtype=np.int64))
        else:
            packets = 0
            for at in range(0, len(stream), chunk):
                types, _ = parser.feed(view[at:at + chunk])
                packets += len(types)
            word_sum = None
        rates.append(len(stream) / 1e6 / (time.perf_counter() - start))
    return rates, parser, (packets, word_sum)


def sample_feed_us(repeats: int) -> list[float]:
    """One 100 Hz sample of one sensor (angle + quaternion, 22 bytes) per feed call."""
    sample = _core.wt901_encode(0x53, [100, -200, 3000, 0]) + _core.wt901_encode(0x59, [32000, 10, -10, 5])
    parser = _core.Wt901Parser()
    calls = 20000
    out = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(calls):
            parser.feed(sample)
        out.append((time.perf_counter() - start) / calls * 1e6)
    return out


def can_frames(count: int) -> tuple[list[tuple[int, bytes]], np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(5)
    frames = []
    for i in range(count):
        kind = ("euler", "quaternion", "gyro", "accel")[i % 4]
        raw = [int(x) for x in rng.integers(-32768, 32768, 4 if kind == "quaternion" else 3)]
        frames.append(_core.can_pack(kind, i % NODES, raw, *(() if kind == "quaternion" else (i % 256, 0))))
    ids = np.array([f[0] for f in frames], dtype=np.uint32)
    dlc = np.full(count, 8, dtype=np.uint8)
    data = np.frombuffer(b"".join(f[1] for f in frames), dtype=np.uint8).reshape(count, 8).copy()
    return frames, ids, dlc, data


def can_rates(per_frame_count: int, many_count: int, repeats: int) -> dict:
    frames, _, _, _ = can_frames(per_frame_count)
    unpack = _core.can_unpack
    single = []
    for _ in range(repeats):
        start = time.perf_counter()
        for can_id, data in frames:
            unpack(can_id, data)
        single.append(per_frame_count / (time.perf_counter() - start))
    _, ids, dlc, data = can_frames(min(many_count, 100_000))
    reps = -(-many_count // len(ids))
    ids, dlc, data = np.tile(ids, reps)[:many_count], np.tile(dlc, reps)[:many_count], np.tile(data, (reps, 1))[:many_count]
    many = []
    for _ in range(repeats):
        start = time.perf_counter()
        ok = _core.can_unpack_many(ids, dlc, data)[0]
        many.append(many_count / (time.perf_counter() - start))
    if not ok.all():
        sys.exit("bench_sensors: can_unpack_many rejected frames made by can_pack")
    # the two agree (checked outside the timing)
    got = _core.can_unpack_many(ids[:1000], dlc[:1000], data[:1000])
    for i in range(1000):
        kind, node, raw, counter, status = unpack(int(ids[i]), data[i].tobytes())
        if (_core.CAN_KINDS[got[1][i]], got[2][i], tuple(got[3][i][:len(raw)]), got[4][i]) != (kind, node, raw, counter):
            sys.exit(f"bench_sensors: can_unpack and can_unpack_many disagree on frame {i}")
    return {"per_frame": single, "many": many, "per_frame_count": per_frame_count, "many_count": many_count}


# ---- the frame assembler (snakesense.sources.assembler; added by the "can" helper) ----

def assembler_latency(seconds: float) -> dict:
    """NODES nodes at RATE_HZ on a python-can virtual bus, each on its own random phase (a
    sender thread), read by a CanSource and assembled at RATE_HZ by snakesense.sources.assembler.frames
    in this thread. Per frame, for each sensor whose newest sample is new: the latency the
    assembler adds (the frame's time minus that sample's arrival, Sample.t_s: its age in the
    frame) and the time from the send to the frame (the yaw word carries the sample number);
    how late each frame is on its tick schedule; the CPU time of the receiving thread."""
    import threading
    import uuid

    import can

    from snakesense import Robot
    from snakesense.sources.assembler import FrameAssembler, frames
    from snakesense.sources import DEG_PER_LSB, open_source

    robot = Robot(modules=NODES - 1)
    channel = f"bench-{uuid.uuid4().hex}"
    count = int(seconds * RATE_HZ)
    phase_s = np.random.default_rng(9).uniform(0, 1 / RATE_HZ, NODES)
    events = sorted((k / RATE_HZ + phase_s[node], k, node) for k in range(count) for node in range(NODES))
    messages = {(k, node): can.Message(arbitration_id=i, data=d, is_extended_id=False)
                for _, k, node in events
                for i, d in [_core.can_pack("euler", node, [node, -node, k], k % 256, 0)]}
    sent_at = np.full((count, NODES), np.nan)

    def send(bus) -> None:
        t0 = time.monotonic() + 0.2
        for t, k, node in events:
            delay = t0 + t - time.monotonic()
            if delay > 2e-4:
                time.sleep(delay)
            sent_at[k, node] = time.monotonic()
            bus.send(messages[k, node])

    added_ms, end_to_end_ms, frame_t = [], [], []
    with can.Bus(interface="virtual", channel=channel) as bus, open_source(f"can:virtual:{channel}", robot) as source:
        sender = threading.Thread(target=send, args=(bus,))
        assembler = FrameAssembler(robot, RATE_HZ)
        seen = np.zeros(NODES, dtype=np.int64)
        nodes = np.arange(NODES)
        sender.start()
        cpu0, wall0 = time.thread_time(), time.monotonic()
        for frame in frames(source, assembler):
            frame_t.append(frame.t_s)
            new = assembler.samples > seen
            if new.any():
                seen = assembler.samples.copy()
                added_ms.extend(frame.age_ms[new].tolist())
                k = np.rint(frame.euler_deg[new, 2] / DEG_PER_LSB).astype(int)
                end_to_end_ms.extend(((frame.t_s - sent_at[k, nodes[new]]) * 1000.0).tolist())
            if (not sender.is_alive() and seen.min() >= count) or time.monotonic() - wall0 > seconds + 10:
                break
        cpu, wall = time.thread_time() - cpu0, time.monotonic() - wall0
        sender.join()
    period = 1 / RATE_HZ
    ft = np.array(frame_t) - frame_t[0]
    late_ms = (ft - np.rint(ft / period) * period) * 1000.0  # on the schedule of the first frame
    pct = (lambda a: {q: float(np.percentile(a, q)) for q in (50, 90, 99, 100)})
    return {"seconds": seconds, "frames": len(frame_t), "samples_measured": len(added_ms),
            "samples_not_newest": int(count * NODES - len(added_ms)),
            "added_ms": pct(added_ms), "added_mean_ms": float(np.mean(added_ms)),
            "end_to_end_ms": pct(end_to_end_ms), "frame_late_ms": pct(np.abs(late_ms)),
            "cpu_percent": 100.0 * cpu / wall, "frames_per_s_on_bus": NODES * RATE_HZ,
            "stage_us": receive_stage_costs()}


def receive_stage_costs(frames_count: int = 21000, repeats: int = 5) -> dict:
    """Per-frame CPU of the receive path without thread hand-offs (best of ``repeats``): python-can's
    recv from a filled virtual-bus queue, CanDecoder.decode_message, FrameAssembler.add; FrameAssembler.frame."""
    import uuid

    import can

    from snakesense import Robot
    from snakesense.sources.assembler import FrameAssembler
    from snakesense.sources.can import CanDecoder

    robot = Robot(modules=NODES - 1)
    msgs = [can.Message(arbitration_id=i, data=d, is_extended_id=False)
            for k in range(frames_count // NODES) for node in range(NODES)
            for i, d in [_core.can_pack("euler", node, [node, -node, k], k % 256, 0)]]
    n = len(msgs)
    best = {"recv": np.inf, "decode": np.inf, "add": np.inf, "frame": np.inf}
    for _ in range(repeats):
        channel = uuid.uuid4().hex
        with can.Bus(interface="virtual", channel=channel) as tx, can.Bus(interface="virtual", channel=channel) as rx:
            for m in msgs:
                tx.send(m)
            start = time.perf_counter()
            got = [rx.recv(0.0) for _ in range(n)]
            best["recv"] = min(best["recv"], (time.perf_counter() - start) / n * 1e6)
        decoder, samples = CanDecoder(robot, {}), []
        start = time.perf_counter()
        for m in got:
            decoder.decode_message(m, 1.0, samples)
        best["decode"] = min(best["decode"], (time.perf_counter() - start) / n * 1e6)
        assembler = FrameAssembler(robot, RATE_HZ)
        start = time.perf_counter()
        for smp in samples:
            assembler.add(smp)
        best["add"] = min(best["add"], (time.perf_counter() - start) / n * 1e6)
        start = time.perf_counter()
        for k in range(1000):
            assembler.frame(2.0 + k / RATE_HZ)
        best["frame"] = min(best["frame"], (time.perf_counter() - start) / 1000 * 1e6)
    return best


def convert_rate(seconds: float, repeats: int) -> dict:
    """`snakesense convert` of a candump .log of NODES nodes at RATE_HZ for ``seconds``: CAN frames per second."""
    import tempfile

    import can

    from snakesense import Robot
    from snakesense.sources.capture import convert

    robot = Robot(modules=NODES - 1)
    count = int(seconds * RATE_HZ)
    with tempfile.TemporaryDirectory() as folder:
        log = Path(folder) / "capture.log"
        writer = can.Logger(str(log))
        for k in range(count):
            for node in range(NODES):
                i, d = _core.can_pack("euler", node, [node, -node, k % 32768], k % 256, 0)
                writer.on_message_received(can.Message(timestamp=1000.0 + k / RATE_HZ + node * 1e-4, arbitration_id=i,
                                                       data=d, is_extended_id=False))
        writer.stop()
        rates, rows, size = [], 0, log.stat().st_size
        for _ in range(repeats):
            start = time.perf_counter()
            rows = convert(log, robot, Path(folder) / "angles.csv").rows
            rates.append(count * NODES / (time.perf_counter() - start))
    return {"frames": count * NODES, "rows": rows, "bytes": size, "frames_per_s": rates}


def machine() -> dict:
    from common import cpu_model  # bench/common.py, beside this file

    cpu = cpu_model()
    cc = os.environ.get("CC") or shutil.which("cc") or "cc"
    version = subprocess.run([cc, "--version"], capture_output=True, text=True).stdout.splitlines()
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(), "numpy": np.__version__,
            "cc": version[0] if version else cc}


def run(quick: bool = False) -> dict:
    size = 2_000_000 if quick else 10_000_000
    repeats = 3 if quick else 7
    exe = build_c()
    results: dict = {"machine": machine(), "stream_bytes": size, "repeats": repeats, "streams": {}}
    for name, noisy in (("clean", False), ("noisy", True)):
        stream = wt901_stream(size, noisy)
        path = BUILD / f"wt901_{name}.bin"
        path.write_bytes(stream)
        c = run_c(exe, path, repeats)
        py_rates, parser, (packets, word_sum) = python_feed(stream, repeats, None)
        if (packets, word_sum, parser.bytes_skipped, parser.checksum_errors) != (
                c["packets"], c["word_sum"], c["bytes_skipped"], c["checksum_errors"]):
            sys.exit(f"bench_sensors: {name}: C and Python disagree: C {c}, Python {packets} packets, "
                     f"word sum {word_sum}, skipped {parser.bytes_skipped}, errors {parser.checksum_errors}")
        chunked, _, _ = python_feed(stream, repeats, 4096)
        results["streams"][name] = {"c_mb_per_s": c["mb_per_s"], "python_mb_per_s": py_rates,
                                    "python_4k_mb_per_s": chunked, "packets": c["packets"],
                                    "bytes_skipped": c["bytes_skipped"], "checksum_errors": c["checksum_errors"]}
    results["sample_feed_us"] = sample_feed_us(repeats)
    results["can"] = can_rates(20_000 if quick else 200_000, 200_000 if quick else 1_000_000, repeats)
    results["assembler"] = assembler_latency(3.0 if quick else 20.0)
    results["convert"] = convert_rate(10.0 if quick else 60.0, repeats)
    return results


def markdown(r: dict) -> str:
    m = r["machine"]
    lines = [
        "# Sensor codecs benchmark",
        "",
        f"Machine: {m['cpu']} ({m['cores']} cores), Python {m['python']}, numpy {m['numpy']}, {m['cc']}.",
        f"Best of {r['repeats']} repeats, median in parentheses. 1 MB = 10^6 bytes.",
        "",
        f"## WT901 parse throughput ({r['stream_bytes'] / 1e6:.0f} MB stream)",
        "",
        "| stream | packets | skipped bytes | C MB/s | Python feed(all) MB/s | Python feed(4 KiB reads) MB/s |",
        "|---|---|---|---|---|---|",
    ]
    for name, s in r["streams"].items():
        c, py, py4 = best_median(s["c_mb_per_s"]), best_median(s["python_mb_per_s"]), best_median(s["python_4k_mb_per_s"])
        lines.append(f"| {name} | {s['packets']:,} | {s['bytes_skipped']:,} | {c[0]:.0f} ({c[1]:.0f}) | "
                     f"{py[0]:.0f} ({py[1]:.0f}) | {py4[0]:.0f} ({py4[1]:.0f}) |")
    us = min(r["sample_feed_us"]), statistics.median(r["sample_feed_us"])
    lines += [
        "",
        f"One sensor sample per call (angle + quaternion, 22 bytes): {us[0]:.2f} µs ({us[1]:.2f}) per `feed`.",
        "",
        "## CAN frames decoded per second from Python",
        "",
        "| call | frames | frames/s | µs per frame |",
        "|---|---|---|---|",
    ]
    can = r["can"]
    for label, key, count in (("`can_unpack(id, data)` per frame", "per_frame", can["per_frame_count"]),
                              ("`can_unpack_many(ids, dlc, data)`", "many", can["many_count"])):
        best, med = best_median(can[key])
        lines.append(f"| {label} | {count:,} | {best:,.0f} ({med:,.0f}) | {1e6 / best:.3f} ({1e6 / med:.3f}) |")
    per_frame_s = 1.0 / max(can["per_frame"])
    euler = NODES * RATE_HZ
    lines += [
        "",
        f"Decoding budget for {NODES} nodes at {RATE_HZ} Hz: Euler only {euler:,} frames/s -> "
        f"{100 * euler * per_frame_s:.2f}% of one core with `can_unpack` per frame; Euler + quaternion "
        f"{2 * euler:,} frames/s -> {200 * euler * per_frame_s:.2f}% (target: under 5%). This is the decode "
        "call alone; python-can's own receive path is not included.",
        "",
    ]
    a, cv = r["assembler"], r["convert"]
    q = (lambda d: f"{d[50]:.2f} / {d[90]:.2f} / {d[99]:.2f} / {d[100]:.2f}")
    st = a["stage_us"]
    budget = NODES * RATE_HZ * (st["recv"] + st["decode"] + st["add"]) + RATE_HZ * st["frame"]
    best, med = best_median(cv["frames_per_s"])
    lines += [
        f"## Frame assembler: {NODES} nodes at {RATE_HZ} Hz, frames at {RATE_HZ} Hz",
        "",
        f"A sender thread puts {a['frames_per_s_on_bus']:,} Euler frames/s on a python-can virtual bus for "
        f"{a['seconds']:g} s, each node on its own random phase; `CanSource` + `FrameAssembler` + `frames()` "
        f"read them in the main thread ({a['frames']:,} frames; {a['samples_measured']:,} samples measured as the "
        f"newest of their sensor in a frame, {a['samples_not_newest']} overtaken by a newer one first).",
        "",
        "| ms | median / p90 / p99 / max |",
        "|---|---|",
        f"| added by the assembler: sample arrival -> the frame holding it | {q(a['added_ms'])} "
        f"(mean {a['added_mean_ms']:.2f}) |",
        f"| send on the bus -> the frame holding it (the sender's clock) | {q(a['end_to_end_ms'])} |",
        f"| frame built after its tick (schedule of the first frame) | {q(a['frame_late_ms'])} |",
        "",
        f"The added latency is the wait for the next tick, uniform over one period ({1000 / RATE_HZ:g} ms) for "
        "unsynchronised nodes, plus how late the frame is built. A sample's arrival is the bus's receive "
        "timestamp (on the virtual bus: when it was sent), so the two rows differ only by clock readings.",
        "",
        f"CPU: the receiving thread used **{a['cpu_percent']:.1f}% of one core** (python-can receive, decode, "
        f"assemble, {RATE_HZ:g} frames/s, and the wake-ups and GIL hand-offs with the sender thread in the "
        f"same process). The same work without hand-offs (best of 5): recv {st['recv']:.2f} + decode {st['decode']:.2f} + "
        f"add {st['add']:.2f} µs per CAN frame, {st['frame']:.1f} µs per assembled frame -> "
        f"**{100 * budget / 1e6:.2f}% of one core** at {NODES} nodes x {RATE_HZ:g} Hz.",
        "",
        f"`snakesense convert` of a candump .log ({cv['frames']:,} frames, {cv['bytes'] / 1e6:.1f} MB, "
        f"{cv['rows']:,} rows): {best:,.0f} ({med:,.0f}) CAN frames/s.",
        "",
    ]
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats, smaller inputs")
    args = ap.parse_args()
    r = run(args.quick)
    text = markdown(r)
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "sensors.md").write_text(text)
    print(text)
    print(f"written: {RESULTS / 'sensors.md'}")


if __name__ == "__main__":
    main()
