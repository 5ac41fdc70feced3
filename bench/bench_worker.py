"""A timing worker for bench/run.py: one build of snakesense in its own interpreter.

    python bench/bench_worker.py PACKAGE [PATH]

imports PACKAGE (``snakesense`` for this tree, ``snakesense_base`` for the baseline that
run.py builds from an older commit into PATH) and answers JSON commands, one per line on
stdin, with one JSON line on stdout. Two builds cannot share a process (both register the
same extension types), so run.py keeps one worker per build alive and alternates between
them repeat by repeat, as it does between ours and the peers.

Commands (n = modules; the robot is bench/run.py's: d1 = d2 = 25 mm, order yx, tool 40 mm):
  {"cmd": "calibrate", "n": 20, "alloc": false, "target_s": 0.05}  -> {"calls": N}
  {"cmd": "frame", "n": 20, "alloc": false, "calls": N}             -> {"seconds": s, "g_xyz_mm": [..]}
  {"cmd": "batch", "n": 20, "path": "E.npy", "threads": 1}          -> {"seconds": s}
  {"cmd": "save", "n": 20, "path": "E.npy", "to": "out.npz"}        -> {} (the batch's outputs, for comparing builds)
  {"cmd": "quit"}
"""

from __future__ import annotations

import importlib
import json
import sys
import time
import timeit

import numpy as np


def frame_deg(n: int) -> np.ndarray:
    """bench/run.py's bench_frame (the frame bench_core.c builds too)."""
    i = np.arange(n + 1, dtype=float)
    return np.stack([10.0 + 3.0 * i, -15.0 + 2.0 * i, 120.0 + 7.0 * i], axis=-1)


def main() -> int:
    package = sys.argv[1]
    if len(sys.argv) > 2:
        sys.path.insert(0, sys.argv[2])
    pkg = importlib.import_module(package)
    robots: dict[int, object] = {}
    batches: dict[tuple[int, str], tuple[np.ndarray, object]] = {}

    def robot(n: int):
        if n not in robots:
            robots[n] = pkg.Robot(modules=n, d1_mm=25.0, d2_mm=25.0, joint_order="yx", tool=pkg.Tool((0.0, 0.0, 40.0)))
        return robots[n]

    def batch_data(n: int, path: str):
        if (n, path) not in batches:
            euler = np.load(path)
            batches[(n, path)] = (euler, robot(n).empty_shape(euler.shape[0]))
        return batches[(n, path)]

    def timer(n: int, alloc: bool) -> timeit.Timer:
        r, e = robot(n), frame_deg(n)
        out = r.empty_shape()
        r.shape(e, out=out)  # warm
        stmt = "shape(e)" if alloc else "shape(e, out=out)"
        return timeit.Timer(stmt, globals={"shape": r.shape, "e": e, "out": out})

    for line in sys.stdin:
        msg = json.loads(line)
        cmd, reply = msg["cmd"], {}
        if cmd == "quit":
            break
        if cmd == "calibrate":
            t = timer(msg["n"], msg["alloc"])
            number, elapsed = t.autorange()
            reply = {"calls": max(1, int(number * msg["target_s"] / elapsed))}
        elif cmd == "frame":
            t = timer(msg["n"], msg["alloc"])
            reply = {"seconds": t.timeit(msg["calls"]),
                     "g_xyz_mm": robot(msg["n"]).shape(frame_deg(msg["n"])).g_xyz_mm.tolist()}
        elif cmd == "batch":
            euler, out = batch_data(msg["n"], msg["path"])
            start = time.perf_counter()
            robot(msg["n"]).shape(euler, out=out, threads=msg["threads"])
            reply = {"seconds": time.perf_counter() - start}
        elif cmd == "save":
            euler, out = batch_data(msg["n"], msg["path"])
            robot(msg["n"]).shape(euler, out=out, threads=0)
            np.savez(msg["to"], **{k: getattr(out, k) for k in ("joint_deg", "twist_deg", "xyz_mm", "p0_from_body",
                                                                 "rpy_deg")})
        else:
            reply = {"error": f"unknown command {cmd!r}"}
        print(json.dumps(reply), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
