"""The README's and the docs' commands run as written, so that a doc that drifts from the code
fails CI (every Markdown file git tracks; DEVELOPERS.md, "The docs test", has the same rule).

Which blocks
- A fenced block tagged ``sh``, ``bash`` or ``shell`` is run by bash, one tagged ``python`` by
  .venv/bin/python. A block of commands that must not run is preceded by the line
  ``<!-- docs-test: skip: REASON -->``: few, each with its reason. Other tags do not run:
  ``text`` for transcripts (``$ `` prompts) and synopses (PLACEHOLDERS), ``toml``, ``json``, ``c``...
- A command anywhere else (an indented block, an untagged fence or one of another shell-like tag
  such as ``console``, a ``text`` block that is neither a transcript nor a synopsis) is an
  error: it would drift unseen.

How they run
- From the root of a fresh copy of the tracked files, one copy per Markdown file: its blocks run
  in order, each in a new ``bash -euo pipefail`` (or Python), so a block may use the files an
  earlier one wrote but not its shell (a new terminal). ``.venv`` is the checkout's, linked; its
  bin directory is not on PATH, as on a fresh machine.
- Hardware, and commands that run until Ctrl-C, are swapped for the simulator (``swap``):
  1. ``can:INTERFACE:CHANNEL[@BITRATE]`` of any interface but ``virtual`` -> ``replay:BUS.blf``,
     a CAN log of the simulated examples/python-n4.toml (``snakesense simulate ... -o BUS.blf``);
  2. ``/dev/ttyUSBk``, ``/dev/ttyACMk`` -> the k-th pseudo-terminal of ``snakesense simulate
     examples/python-n4.toml --to serial``, started before the block and stopped after it;
  3. ``snakesense run|demo|sensors|record|view`` without ``--seconds`` get ``--seconds 2``;
  4. ``--port N`` -> a free port (N in the rest of the block, as in a URL, too); ``run``,
     ``demo`` and ``view`` without ``--port`` get one; ``--host ADDR`` -> ``--host 127.0.0.1`` (loopback only);
     ``BROWSER=true``, so ``--open`` opens nothing;
  5. ``make TARGET`` -> ``make -n TARGET``: ``make test`` is what runs this test, the other
     targets rebuild the .venv it runs in; what they run is in blocks of its own;
  6. a server started in the background (``CMD &``) is waited for until it prints an http:// URL;
     a server in the foreground (``npm run dev``, ``npm run mock``) runs until it prints its URL
     and is then stopped. Whatever a block started is stopped when the block ends.
"""

from __future__ import annotations

import os
import re
import selectors
import shutil
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import pytest

ROOT = Path(__file__).resolve().parents[1]
VENV_BIN = ROOT / ".venv" / "bin"
ROBOT = "examples/python-n4.toml"   # the robot of the stand-ins (rules 1 and 2)
SECONDS = "2"                       # rule 3
BUS_SECONDS = "3"                   # the stand-in CAN log's length (rule 1)
BLOCK_TIMEOUT_S = 300.0

LANGUAGES = {"sh": "shell", "bash": "shell", "shell": "shell", "python": "python"}
FENCE = re.compile(r"^(?P<indent> {0,3})(?P<fence>`{3,}|~{3,})\s*(?P<tag>[^\s`]*)")
SKIP = re.compile(r"^\s*<!--\s*docs-test:\s*skip\b:?\s*(?P<reason>.*?)\s*-->\s*$")
COMMAND = re.compile(
    r"^\s*(\$\s|(\./)?\.venv/bin/|snakesense\s|make\b|cmake\s|ctest\s|npm\s|npx\s|node\s|cd\s|python3?\s|"
    r"[A-Z][A-Z0-9_]*=\S*\s|(\./)?(examples|bench|testdata|tools|core|firmware|web)/\S+\.(sh|py|mjs)\b|"
    r"from\s+[\w.]+\s+import\s|import\s+\w)")
DATA_LANGUAGES = {"toml", "json", "yaml", "ini", "csv", "c", "cpp", "typescript", "ts", "javascript", "js", "html",
                  "css", "cmake"}  # blocks of these hold no commands (``node = 0`` is TOML)
PLACEHOLDER = re.compile(r"\b[A-Z][A-Z0-9_]{2,}\b")

HARDWARE_CAN = re.compile(r"\bcan:(?!virtual:)[A-Za-z][A-Za-z0-9_]*:[^\s,'\"()]+")
SERIAL_PORT = re.compile(r"/dev/tty(?:USB|ACM)(\d+)")
LONG_RUNNING = re.compile(r"(?:^|\s)(?:\S*/)?snakesense\s+(run|demo|sensors|record|view)\b")
PORT = re.compile(r"--port(\s+|=)(\d+)")
HOST = re.compile(r"--host(\s+|=)\S+")
FOREGROUND_SERVER = re.compile(r"^\s*npm\s+run\s+(dev|mock)\b")


# ---- reading the blocks ----

@dataclass
class Block:
    doc: str          # the Markdown file, relative to the repository
    line: int         # the line of its opening fence
    language: str     # "shell", "python", or the tag of a block that does not run
    text: str
    skip: str | None = None  # the reason it does not run, from its skip marker

    @property
    def where(self) -> str:
        return f"{self.doc}:{self.line}"

    @property
    def runs(self) -> bool:
        return self.language in ("shell", "python") and self.skip is None


def read_blocks(text: str, doc: str) -> tuple[list[Block], list[str]]:
    """The fenced blocks of a Markdown text, and its problems: a command outside a sh/python block,
    a skip marker without a reason or not right before a sh/python block, a fence left open."""
    blocks: list[Block] = []
    problems: list[str] = []
    lines = text.splitlines()
    skip: tuple[int, str] | None = None
    i = 0
    previous_blank = True
    while i < len(lines):
        line = lines[i]
        marker = SKIP.match(line)
        if marker:
            if not marker["reason"]:
                problems.append(f"{doc}:{i + 1}: a skip marker needs its reason: <!-- docs-test: skip: WHY -->")
            skip = (i + 1, marker["reason"])
            i += 1
            continue
        fence = FENCE.match(line)
        if fence:
            tag = fence["tag"].lower()
            language = LANGUAGES.get(tag, tag)
            closing = re.compile(rf"^ {{0,3}}{re.escape(fence['fence'][0])}{{{len(fence['fence'])},}}\s*$")
            body: list[str] = []
            j = i + 1
            while j < len(lines) and not closing.match(lines[j]):
                body.append(lines[j][len(fence["indent"]):] if lines[j].startswith(fence["indent"]) else lines[j])
                j += 1
            if j == len(lines):
                problems.append(f"{doc}:{i + 1}: the fence is never closed")
            block = Block(doc, i + 1, language, "\n".join(body) + "\n")
            if skip is not None:
                if language not in ("shell", "python"):
                    problems.append(f"{doc}:{skip[0]}: a skip marker belongs right before a sh or python block")
                block.skip = skip[1] or "(no reason)"
                skip = None
            commands = [b for b in body if COMMAND.match(b)]
            if commands and not block.runs and block.skip is None and tag not in DATA_LANGUAGES and not (
                    language == "text" and _transcript_or_synopsis(body)):
                problems.append(f"{doc}:{i + 1}: commands in a{f' {tag}' if tag else 'n untagged'} block "
                                f"({commands[0].strip()!r}): tag it sh, or mark why it does not run")
            blocks.append(block)
            i = j + 1
            previous_blank = False
            continue
        if skip is not None and line.strip():
            problems.append(f"{doc}:{skip[0]}: a skip marker belongs right before a sh or python block")
            skip = None
        if previous_blank and (line.startswith("    ") or line.startswith("\t")):  # an indented code block
            while i < len(lines) and (lines[i].startswith(("    ", "\t")) or not lines[i].strip()):
                if COMMAND.match(lines[i]):
                    problems.append(f"{doc}:{i + 1}: a command in an indented block ({lines[i].strip()!r}): "
                                    f"put it in a ```sh block")
                i += 1
            previous_blank = True
            continue
        previous_blank = not line.strip()
        i += 1
    if skip is not None:
        problems.append(f"{doc}:{skip[0]}: a skip marker belongs right before a sh or python block")
    return blocks, problems


def _transcript_or_synopsis(body: list[str]) -> bool:
    """A text block may hold commands when it shows a session ($ prompts) or a synopsis (PLACEHOLDERS)."""
    return any(b.lstrip().startswith("$ ") for b in body) or all(
        PLACEHOLDER.search(b) for b in body if COMMAND.match(b))


def markdown_files(root: Path = ROOT) -> list[str]:
    """The Markdown files git tracks, relative to ``root``."""
    return sorted(name for name in tracked_files(root) if name.endswith(".md"))


# ---- the swap rule ----

@dataclass
class StandIns:
    """What the swapped commands use: the CAN log, the serial ports (on first use), free ports."""

    bus_log: Path
    serial_ports: Callable[[], list[str]] = lambda: []
    free_port: Callable[[], int] = lambda: _free_port()
    ports: dict[str, str] = field(default_factory=dict)  # a doc's fixed port -> the free one used


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _split_comment(line: str) -> tuple[str, str]:
    """(code, comment) of a shell line: the comment starts at a # after a blank, outside quotes."""
    quote = None
    for k, ch in enumerate(line):
        if quote:
            quote = None if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch == "#" and (k == 0 or line[k - 1].isspace()):
            return line[:k].rstrip(), "  " + line[k:]
    return line.rstrip(), ""


def _logical_lines(text: str) -> list[str]:
    """The block's lines with backslash continuations joined."""
    out: list[str] = []
    pending = ""
    for line in text.splitlines():
        if line.rstrip().endswith("\\"):
            pending += line.rstrip()[:-1].rstrip() + " "
            continue
        out.append(pending + line.strip() if pending else line)
        pending = ""
    if pending:
        out.append(pending)
    return out


def _swap_devices(text: str, stand_ins: StandIns) -> str:
    """Rules 1 and 2 (shell and Python)."""
    text = HARDWARE_CAN.sub(f"replay:{stand_ins.bus_log}", text)
    if SERIAL_PORT.search(text):
        ports = stand_ins.serial_ports()

        def port(m: re.Match) -> str:
            k = int(m[1])
            if k >= len(ports):
                raise ValueError(f"{m[0]}: the simulated robot has {len(ports)} sensors")
            return ports[k]

        text = SERIAL_PORT.sub(port, text)
    return text


def _swap_command(code: str, stand_ins: StandIns) -> str:
    """Rules 3 to 6 on one command (the part of a line between &&, ||, ; and |)."""
    stripped = code.strip()
    if not stripped:
        return code
    background = stripped.endswith("&") and not stripped.endswith("&&")
    if background:
        stripped = stripped[:-1].rstrip()
    if re.match(r"make(\s|$)", stripped):
        stripped = "make -n" + stripped[4:]

    def free(m: re.Match) -> str:
        number = m[2]
        if number == "0":
            return m[0]
        stand_ins.ports.setdefault(number, str(stand_ins.free_port()))
        return f"--port{m[1]}{stand_ins.ports[number]}"

    stripped = PORT.sub(free, stripped)
    stripped = HOST.sub(lambda m: f"--host{m[1]}127.0.0.1", stripped)
    long_running = LONG_RUNNING.search(stripped)
    if long_running:
        if "--seconds" not in stripped:
            stripped += f" --seconds {SECONDS}"
        if long_running[1] in ("run", "demo", "view") and "--port" not in stripped:
            stripped += f" --port {stand_ins.free_port()}"
    if background:
        return f"docs_background {stripped}"
    if FOREGROUND_SERVER.match(stripped):
        return f"docs_until_url {stripped}"
    return stripped


def swap(block: Block, stand_ins: StandIns) -> str:
    """The block as it runs: the swap rule applied (module docstring)."""
    text = _swap_devices(block.text, stand_ins)
    if block.language == "python":
        return text
    lines = []
    for line in _logical_lines(text):
        code, comment = _split_comment(line)
        parts = re.split(r"(\s*(?:&&|\|\||;|(?<![|&])\|(?![|&]))\s*)", code)
        code = "".join(part if k % 2 else _swap_command(part, stand_ins) for k, part in enumerate(parts))
        lines.append(code + comment)
    text = "\n".join(lines) + "\n"
    for fixed, free in stand_ins.ports.items():  # the same port in URLs of the block
        text = re.sub(rf"(?<=:){fixed}\b", free, text)
    return text


PRELUDE = r"""set -euo pipefail
docs_pids=""
trap 'for p in $docs_pids; do kill -TERM -- "-$p" 2>/dev/null || true; done' EXIT
docs_wait_url() {  # LOG PID: wait until LOG shows an http:// URL; fail if PID ends first or after 60 s
  for _ in $(seq 600); do
    if grep -q 'http://' "$1"; then return 0; fi
    if ! kill -0 "$2" 2>/dev/null; then echo "docs-test: '$3' ended before printing its URL:"; cat "$1"; return 1; fi
    sleep 0.1
  done
  echo "docs-test: no URL from '$3' in 60 s:"; cat "$1"; return 1
}
docs_background() {  # rule 6: CMD & -> started in its own group, waited for, stopped at the end
  local log; log=$(mktemp)
  setsid "$@" >"$log" 2>&1 &
  docs_pids="$docs_pids $!"
  docs_wait_url "$log" $! "$*"
}
docs_until_url() {  # rule 6: a server in the foreground runs until it prints its URL
  local log pid; log=$(mktemp)
  setsid "$@" >"$log" 2>&1 &
  pid=$!
  docs_wait_url "$log" $pid "$*" || return 1
  cat "$log"
  kill -TERM -- "-$pid" 2>/dev/null || true
  wait $pid 2>/dev/null || true
}
"""


# ---- running ----

def tracked_files(root: Path = ROOT) -> list[str]:
    """The files git tracks in ``root`` (as they are in the working tree), relative to it."""
    out = subprocess.run(["git", "ls-files", "-z"], cwd=root, capture_output=True, check=True).stdout
    return [name for name in out.decode().split("\0") if name and (root / name).is_file()]


def make_workspace(directory: Path, root: Path = ROOT) -> Path:
    """A fresh copy of the files git tracks in ``root``, with root's .venv linked in."""
    for name in tracked_files(root):
        source = root / name
        target = directory / name
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(source, target)
    (directory / ".venv").symlink_to(root / ".venv", target_is_directory=True)
    return directory


def block_environment() -> dict[str, str]:
    """The environment of a fresh terminal: the .venv not activated, no browser, no colours."""
    env = {k: v for k, v in os.environ.items() if k not in ("VIRTUAL_ENV", "PYTHONPATH", "PYTHONHOME")}
    venvs = {str(VENV_BIN), str(Path(sys.prefix) / "bin")}
    env["PATH"] = os.pathsep.join(p for p in env.get("PATH", os.defpath).split(os.pathsep) if p not in venvs)
    env.update(BROWSER="true", NO_COLOR="1", FORCE_COLOR="0", PYTHONUNBUFFERED="1")
    return env


@dataclass
class Outcome:
    block: Block
    script: str
    returncode: int
    output: str
    seconds: float

    @property
    def ok(self) -> bool:
        return self.returncode == 0

    def report(self) -> str:
        tail = "\n".join(self.output.splitlines()[-40:])
        return (f"--- {self.block.where} ({self.block.language}) exited {self.returncode} after {self.seconds:.1f} s; "
                f"as run:\n{self.script}--- its output (end):\n{tail}\n")


def run_block(block: Block, workspace: Path, stand_ins: StandIns, scratch: Path,
              timeout_s: float = BLOCK_TIMEOUT_S) -> Outcome:
    """Run one block in ``workspace`` (rules in the module docstring); ``scratch`` holds its script."""
    start = time.monotonic()
    serial: list[subprocess.Popen] = []

    def serial_ports() -> list[str]:
        proc, ports = start_serial_simulator(workspace)
        serial.append(proc)
        return ports

    stand_ins.serial_ports = serial_ports
    stand_ins.ports = {}
    try:
        try:
            script = swap(block, stand_ins)
        except (ValueError, OSError) as e:
            return Outcome(block, block.text, -1, f"docs-test: cannot swap the hardware: {e}", 0.0)
        path = scratch / f"block-{block.line}.{'py' if block.language == 'python' else 'sh'}"
        path.write_text(script if block.language == "python" else PRELUDE + script)
        argv = [str(VENV_BIN / "python"), str(path)] if block.language == "python" else ["bash", str(path)]
        proc = subprocess.Popen(argv, cwd=workspace, env=block_environment(), stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, text=True, start_new_session=True)
        try:
            output, _ = proc.communicate(timeout=timeout_s)
            returncode = proc.returncode
        except subprocess.TimeoutExpired:
            _kill_group(proc.pid, signal.SIGKILL)
            output, _ = proc.communicate()
            output += f"\ndocs-test: killed after {timeout_s:g} s"
            returncode = -9
        _kill_group(proc.pid, signal.SIGTERM)  # anything the block left behind
        return Outcome(block, script, returncode, output, time.monotonic() - start)
    finally:
        for p in serial:
            p.send_signal(signal.SIGTERM)
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def _kill_group(pid: int, sig: int) -> None:
    try:
        os.killpg(pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


def start_serial_simulator(workspace: Path, timeout_s: float = 60.0) -> tuple[subprocess.Popen, list[str]]:
    """Rule 2: ``snakesense simulate ROBOT --to serial``; returns it and the pseudo-terminals it prints."""
    proc = subprocess.Popen([str(VENV_BIN / "snakesense"), "simulate", ROBOT, "--seconds", "600", "--to", "serial"],
                            cwd=workspace, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, start_new_session=True)
    printed = b""
    deadline = time.monotonic() + timeout_s
    with selectors.DefaultSelector() as sel:  # os.read: a buffered readline would hide lines from select
        sel.register(proc.stdout, selectors.EVENT_READ)
        while time.monotonic() < deadline and b"source: serial:" not in printed.rpartition(b"\n")[0]:
            if not sel.select(timeout=max(0.0, deadline - time.monotonic())):
                break
            chunk = os.read(proc.stdout.fileno(), 65536)
            if not chunk:
                break
            printed += chunk
    ports = re.findall(r"^\s+P\d+ (\S+) -> ", printed.decode(), flags=re.M)
    if ports and b"source: serial:" in printed:
        return proc, ports
    proc.kill()
    proc.wait()
    raise OSError("the serial simulator printed no ports")


def run_doc(doc: str, root: Path, workspace: Path, stand_ins: StandIns, scratch: Path) -> list[Outcome]:
    """Every block of ``doc`` that runs, in order, in one workspace."""
    blocks, _ = read_blocks((root / doc).read_text(encoding="utf-8"), doc)
    return [run_block(b, workspace, stand_ins, scratch) for b in blocks if b.runs]


@pytest.fixture(scope="session")
def bus_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Rule 1's CAN log: the simulated examples/python-n4.toml, as its nodes would send it."""
    path = tmp_path_factory.mktemp("bus") / "bus.blf"
    subprocess.run([str(VENV_BIN / "snakesense"), "simulate", ROBOT, "--seconds", BUS_SECONDS, "-o", str(path),
                    "--quiet"], cwd=ROOT, check=True, timeout=120)
    return path


def _docs_with_blocks() -> list[str]:
    return [d for d in markdown_files() if any(b.runs for b in read_blocks((ROOT / d).read_text(), d)[0])]


# ---- the docs ----

def test_every_command_in_the_docs_is_in_a_block_that_runs_or_says_why_not():
    problems, skipped = [], []
    for doc in markdown_files():
        blocks, found = read_blocks((ROOT / doc).read_text(encoding="utf-8"), doc)
        problems += found
        skipped += [f"{b.where}: {b.skip}" for b in blocks if b.skip]
    assert not problems, "\n".join(problems)
    assert len(skipped) <= 3, "keep the blocks that do not run few:\n" + "\n".join(skipped)


def test_every_source_is_in_the_sources_table_of_the_formats():
    """docs/formats.md's table of --source has a row for every scheme of sources.SOURCES."""
    from snakesense.sources import SOURCES

    text = (ROOT / "docs" / "formats.md").read_text(encoding="utf-8")
    table = text[text.index("## Sources (`--source`)"):].split("\n## ", 1)[0]
    rows = re.findall(r"^\| `([a-z]+)[:\[`]", table, flags=re.M)
    assert sorted(rows) == sorted(SOURCES), rows


@pytest.mark.parametrize("doc", _docs_with_blocks())
def test_the_commands_of_the_doc_run_as_written(doc, tmp_path, bus_log):
    workspace = make_workspace(tmp_path / "clone")
    scratch = tmp_path / "scripts"
    scratch.mkdir()
    outcomes = run_doc(doc, ROOT, workspace, StandIns(bus_log), scratch)
    failed = [o for o in outcomes if not o.ok]
    assert outcomes
    assert not failed, "\n".join(o.report() for o in failed)
    changed = [name for name in tracked_files() if (workspace / name).read_bytes() != (ROOT / name).read_bytes()]
    assert not changed, f"the commands of {doc} changed tracked files (a generator must rewrite them identically): " \
                        f"{', '.join(changed)}"


# ---- the machinery: a broken block fails, a good one passes, the swaps ----

PLANTED = """\
# A planted doc

```sh
.venv/bin/snakesense shape examples/python-n4.toml examples/python-n4-motion.csv -o shape.csv
```

```sh
snakesense shape examples/python-n4.toml examples/python-n4-motion.csv -o shape2.csv   # the venv not active
```

```sh
.venv/bin/snakesense convert capture.blf --robot robot.toml -o angles.csv    # files a clone does not have
```

```sh
false
.venv/bin/snakesense --version     # the failure above still fails the block
```

```sh
false | true
```

```python
import snakesense
snakesense.Robot.from_toml("examples/no-such-robot.toml")
```

```sh
.venv/bin/snakesense sensors --source can:socketcan:can0 --robot examples/python-n4.toml   # swapped: runs
test -s shape.csv                   # what the first block wrote is there
```
"""


@pytest.fixture
def planted(tmp_path):
    root = tmp_path / "planted"
    root.mkdir()
    (root / "PLANTED.md").write_text(PLANTED)
    return root


def test_a_broken_command_fails_its_block_and_a_good_one_passes(planted, tmp_path, bus_log):
    workspace = make_workspace(tmp_path / "clone")
    (tmp_path / "scripts").mkdir()
    outcomes = run_doc("PLANTED.md", planted, workspace, StandIns(bus_log), tmp_path / "scripts")
    assert [o.ok for o in outcomes] == [True, False, False, False, False, False, True], \
        "\n".join(o.report() for o in outcomes)
    assert outcomes[1].returncode == 127 and "snakesense: command not found" in outcomes[1].output
    assert "robot.toml" in outcomes[2].output or "capture.blf" in outcomes[2].output
    assert "no-such-robot.toml" in outcomes[5].output
    assert "sensors" in outcomes[6].output and str(bus_log) in outcomes[6].script


def test_read_blocks_finds_the_blocks_their_skips_and_stray_commands():
    text = """\
Intro.

```sh
make demo
```

<!-- docs-test: skip: needs the robot on the bench -->
```python
print(1)
```

```text
$ snakesense run robot.toml --source can:socketcan:can0
snakesense: serving the viewer at http://127.0.0.1:8080/
```

```text
snakesense validate hil ROBOT.toml --input ANGLES.csv
```

```toml
modules = 4
```

    .venv/bin/snakesense shape a.toml b.csv -o c.csv

```
snakesense urdf examples/python-n4.toml -o x.urdf
```

```console
.venv/bin/snakesense urdf examples/python-n4.toml -o x.urdf
```

```text
.venv/bin/snakesense urdf examples/python-n4.toml -o x.urdf
```

<!-- docs-test: skip -->
```sh
true
```

<!-- docs-test: skip: a reason, but no block follows -->
Some words.
"""
    blocks, problems = read_blocks(text, "X.md")
    assert [(b.line, b.language, b.runs) for b in blocks] == [
        (3, "shell", True), (8, "python", False), (12, "text", False), (17, "text", False), (21, "toml", False),
        (27, "", False), (31, "console", False), (35, "text", False), (40, "shell", False)]
    assert blocks[0].text == "make demo\n" and blocks[1].skip == "needs the robot on the bench"
    assert [p.split(":")[1] for p in problems] == ["25", "27", "31", "35", "39", "44"], problems
    assert "indented" in problems[0] and "untagged" in problems[1] and "console block" in problems[2]
    assert "text block" in problems[3] and "needs its reason" in problems[4] and "belongs right before" in problems[5]


def test_the_swap_rule(bus_log):
    ports = iter([9101, 9102, 9103, 9104])
    stand_ins = StandIns(bus_log, serial_ports=lambda: ["/tmp/p0", "/tmp/p1"], free_port=lambda: next(ports))
    block = Block("X.md", 1, "shell", """\
make test   # runs the tests
.venv/bin/snakesense shape examples/python-n4.toml examples/python-n4-motion.csv -o shape.csv
.venv/bin/snakesense run examples/python-n4.toml --source can:socketcan:can0 --record run1/ --open  # live
.venv/bin/snakesense sensors --source can:pcan:PCAN_USBBUS1@1M --seconds 5
.venv/bin/snakesense run examples/python-n4.toml --source serial:/dev/ttyUSB0,/dev/ttyUSB1 --host 0.0.0.0 --port 9000
.venv/bin/snakesense record --source can:virtual:bench -o capture.log
node e2e/mock_server.mjs --modules 10 --port 8181 &
node e2e/viewer.e2e.mjs --url http://127.0.0.1:8181/ \\
    --perf-s 10
cd web && npm run dev
""")
    lines = swap(block, stand_ins).splitlines()
    replay = f"--source replay:{bus_log}"
    assert lines[0] == "make -n test  # runs the tests"
    assert lines[1] == block.text.splitlines()[1]
    assert lines[2] == (f".venv/bin/snakesense run examples/python-n4.toml {replay} --record run1/ --open "
                        f"--seconds 2 --port 9101  # live")
    assert lines[3] == f".venv/bin/snakesense sensors {replay} --seconds 5"
    assert lines[4] == (".venv/bin/snakesense run examples/python-n4.toml --source serial:/tmp/p0,/tmp/p1 "
                        "--host 127.0.0.1 --port 9102 --seconds 2")
    assert lines[5] == ".venv/bin/snakesense record --source can:virtual:bench -o capture.log --seconds 2"
    assert lines[6] == "docs_background node e2e/mock_server.mjs --modules 10 --port 9103"
    assert lines[7] == "node e2e/viewer.e2e.mjs --url http://127.0.0.1:9103/ --perf-s 10"
    assert lines[8] == "cd web && docs_until_url npm run dev"
