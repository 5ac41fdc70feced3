"""What the benchmark scripts share (bench/run.py runs them all; each also runs alone)."""

from __future__ import annotations

import os
import platform
import re
import select
import shutil
import subprocess
import time
from pathlib import Path
from typing import Callable


REPO = Path(__file__).resolve().parents[1]
WEB = REPO / "web"
CHROMIUM = Path(os.environ.get("SNAKESENSE_CHROMIUM", "/usr/bin/chromium"))


def viewer_missing() -> str | None:
    """What a benchmark with the viewer in headless Chromium lacks (None: nothing)."""
    if CHROMIUM.exists() and shutil.which("node") and (WEB / "node_modules" / "playwright-core").is_dir():
        return None
    return f"needs {CHROMIUM}, node and web/node_modules (make web)"


def cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo, else platform.processor()."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def viewer_url(proc: subprocess.Popen, what: str, timeout_s: float = 60.0) -> tuple[str, bytes]:
    """The viewer's address that `snakesense run` / `demo` (proc, stderr a binary pipe) prints at
    start, and the bytes read so far; RuntimeError with its output if it ends or takes too long."""
    fd, data, url = proc.stderr.fileno(), b"", None
    deadline = time.monotonic() + timeout_s
    while url is None and time.monotonic() < deadline and proc.poll() is None:
        if select.select([fd], [], [], 0.1)[0]:
            data += os.read(fd, 65536)
            m = re.search(rb"serving the viewer at (http://[^\s]+/)", data)
            url = m and m.group(1).decode()
    if url is None:
        raise RuntimeError(f"{what} did not start: {data.decode(errors='replace')}")
    return url, data


def serve_with_client(server: subprocess.Popen, client_cmd: Callable[[str], list[str]], what: str,
                      timeout_s: float, client_timeout_s: float = 60.0) -> str:
    """Wait for the viewer's address of `server` (a `snakesense run`, stderr a binary pipe), start the
    client (``client_cmd(url)``, stdout a text pipe), wait for the server's exit, then the client's;
    RuntimeError with the output of whichever failed. The client's stdout; both are killed if left."""
    client = None
    try:
        url, data = viewer_url(server, what)
        client = subprocess.Popen(client_cmd(url), stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True)
        rest = server.communicate(timeout=timeout_s)[1]
        if server.returncode != 0:
            raise RuntimeError(f"{what} exited with {server.returncode}: {(data + rest).decode()[-4000:]}")
        client_out, client_err = client.communicate(timeout=client_timeout_s)
        if client.returncode != 0:
            raise RuntimeError(f"{what}: the client failed: {client_err[-4000:]}")
    finally:
        for p in (server, client):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait(10)
    return client_out
