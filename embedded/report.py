#!/usr/bin/env python3
"""Run the embedded images under QEMU and write build/embedded/report.json (docs/embedded.md).

    python3 embedded/report.py [--build build/embedded] [--jobs 2]

Needs the images built by `make embedded` (build/embedded/arm, build/embedded/avr),
qemu-system-arm, arm-none-eabi-{nm,objdump} and avr-size; standard library only, no virtual
environment. It
  1. runs the core's C tests on the emulated Cortex-M4F (mps2-an386, testdata/ read through
     semihosting) in every target build, and collects passed/failed and the largest errors;
  2. reads the feature images' linker maps (flash and static RAM of the direct pipeline, the
     WT901 and CAN codecs, per library) and runs them for their caller-owned state and stack;
  3. counts the instructions of one frame at n = 4, 10, 20 (benchmark image, netduinoplus2), for
     the direct pipeline and, once core/src/ss_chain.c exists, the chain estimator: over every
     frame with -icount shift=0 and SysTick, and exactly over two frames per case with QEMU's
     per-instruction execution log, whose instruction mix gives the cycle estimate;
  4. reads the node firmware's (AT90CAN128) and the HIL firmware's sizes;
  5. merges build/embedded/hil.json if the HIL test wrote one, checks the targets, prints a
     summary and exits 1 if a test failed or a target was missed.
"""

from __future__ import annotations

import argparse
import collections
import concurrent.futures
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

BUILDS = ("float_Os", "float_O2", "double_Os", "double_O2")
TEST_BUILDS = ("float_Os", "float_O2", "double_O2")
FEATURES = ("direct", "wt901", "can")
CPU_HZ = 168_000_000          # the STM32F405/407 at its maximum clock; QEMU netduinoplus2's SYSCLK
ICOUNT_NS_PER_INSN = 1        # -icount shift=0
TRACE_FIRST, TRACE_COUNT = 1, 2   # frames traced per case (frame 0 is the straight robot)
TARGET_DIRECT_N20_FLOAT = 40_000  # instructions per frame, issue 13
TARGET_CHAIN_N20_FLOAT_US = 5_000  # us per frame at 168 MHz, issue 13 ("100 Hz with room to spare")
CHAIN_TARGET_FATAL = True          # the chain under 5 ms at n = 20 (float): 1.6-1.8 ms since its stop rule was fixed
QEMU_TIMEOUT_S = 600


class ReportError(Exception):
    pass


def tool(name: str) -> str:
    path = shutil.which(name)
    if path is None:
        raise ReportError(f"{name} not found (apt-get install gcc-arm-none-eabi qemu-system-arm gcc-avr)")
    return path


def qemu(machine: str, elf: Path, args: list[str] = (), extra: list[str] = (), timeout: float = QEMU_TIMEOUT_S,
         log: str | None = None) -> subprocess.CompletedProcess:
    """Run an image with semihosting; its console output (stdout and stderr) comes back in .stdout."""
    semi = "enable=on,target=native" + "".join(f",arg={a}" for a in (elf.name, *args))
    cmd = [tool("qemu-system-arm"), "-M", machine, "-display", "none", "-monitor", "none", "-serial", "none",
           "-semihosting-config", semi, "-kernel", str(elf), *extra]
    if log is not None:
        cmd += ["-singlestep", "-d", "exec,nochain", "-D", log]
    try:
        return subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        raise ReportError(f"{elf.name}: no exit within {timeout:.0f} s under QEMU") from None


# ---------------------------------------------------------------- 1. tests on the target

INFO = re.compile(r"^info \[(\w+)\] (\S+)\s+(\S+)\s+joint (\S+)\s+twist (\S+)\s+xyz (\S+) mm\s+rpy (\S+) tol\s+matrix (\S+)")
SUMMARY = re.compile(r"^(\d+) passed, (\d+) failed$")


def run_test(arm: Path, program: str, build: str) -> dict:
    elf = arm / f"{program}_{build}.elf"
    if not elf.exists():
        raise ReportError(f"{elf} is missing: build it first (make embedded)")
    r = qemu("mps2-an386", elf)
    lines = r.stdout.splitlines()
    summary = [SUMMARY.match(l) for l in lines if SUMMARY.match(l)]
    out = {"exit_code": r.returncode, "passed": int(summary[-1][1]) if summary else 0,
           "failed": int(summary[-1][2]) if summary else None,
           "failures": [l for l in lines if l.startswith("FAIL")][:20]}
    if not summary:
        out["failures"].append(f"no 'N passed, N failed' line; last output: {lines[-3:]}")
    cases = []
    for l in lines:
        m = INFO.match(l)
        if m:
            cases.append({"case": m[2], "path": m[3], "joint_deg": float(m[4]), "twist_deg": float(m[5]),
                          "xyz_mm": float(m[6]), "rpy_tolerance_units": float(m[7]), "matrix": float(m[8])})
    out["cases"] = cases
    return out


def vectors_summary(tests: dict) -> dict:
    """passed, failed, and per build the largest errors of the testdata cases (test_core's info lines)."""
    builds = {}
    passed = failed = 0
    for build, programs in tests.items():
        largest = {}
        for key in ("joint_deg", "twist_deg", "xyz_mm", "rpy_tolerance_units", "matrix"):
            rows = programs["test_core"]["cases"] if "test_core" in programs else []
            if rows:
                worst = max(rows, key=lambda c: c[key])
                largest[key] = {"value": worst[key], "case": worst["case"], "path": worst["path"]}
        for p in programs.values():
            passed += p["passed"]
            failed += p["failed"] if p["failed"] is not None else 1
        builds[build] = {"programs": {k: {x: v[x] for x in ("passed", "failed", "exit_code", "failures")}
                                      for k, v in programs.items()}, "largest_errors": largest}
    return {"machine": "qemu-system-arm -M mps2-an386 (Cortex-M4F), testdata/ read through semihosting",
            "programs": "every core/tests/test_*.c, unchanged (largest errors: test_core.c's testdata cases)",
            "tolerance": ("float builds: core/tests/test_core.c case_tolerances(): joint angles and twist "
                          "64 FLT_EPSILON rad (4.4e-4 deg); body orientation (n+1) * 16 FLT_EPSILON rad "
                          "(roll and yaw divided by cos(pitch)); positions (n+1) * 16 FLT_EPSILON * chain "
                          "length + 1e-4 mm; double builds: 1e-9 mm and deg"),
            "passed": passed, "failed": failed, "builds": builds}


# ---------------------------------------------------------------- 2. linker maps

FLASH_SECTIONS = {".isr_vector", ".text", ".ARM.exidx", ".init_array", ".fini_array", ".data", ".rodata",
                  ".progmem", ".trampolines", ".vectors"}
RAM_SECTIONS = {".data", ".bss", ".noinit"}
INPUT = re.compile(r"^ (\S+)?\s+0x([0-9a-f]+)\s+0x([0-9a-f]+)\s+(\S.*)$")


def library_of(path: str) -> str:
    name = Path(path.split("(")[0]).name
    if name.startswith("libss_core_"):
        return "core"
    if name in ("libm.a", "libc_nano.a", "libc.a", "libgcc.a", "libnosys.a") or name.startswith("libm"):
        return name.split(".")[0].replace("libc_nano", "libc")
    if "startup.c" in path:
        return "startup"
    return name[:-4] if name.endswith(".obj") else name  # an object of the program: its source file


def read_map(path: Path) -> dict:
    """Bytes per (output section, library) from a GNU ld map file."""
    text = path.read_text().splitlines()
    try:
        start = text.index("Linker script and memory map")
    except ValueError:
        raise ReportError(f"{path}: not a GNU ld map file") from None
    sizes: dict = collections.defaultdict(int)
    section = None
    pending = None
    for line in text[start + 1:]:
        if line and not line[0].isspace():
            section = line.split()[0]
            pending = None
            continue
        if line.startswith(" *fill*"):
            parts = line.split()
            if len(parts) >= 3 and section:
                sizes[(section, "fill")] += int(parts[2], 16)
            continue
        m = INPUT.match(line)
        if m and (m[1] or pending):
            if section and not m[4].startswith("0x"):
                sizes[(section, library_of(m[4]))] += int(m[3], 16)
            pending = None
        elif re.match(r"^ \S+$", line):
            pending = line.strip()
    return sizes


def flash_ram(sizes: dict, libraries: set[str] | None = None) -> tuple[int, int, dict]:
    def want(lib: str) -> bool:
        return libraries is None or lib in libraries
    flash = sum(v for (s, lib), v in sizes.items() if s in FLASH_SECTIONS and want(lib))
    ram = sum(v for (s, lib), v in sizes.items() if s in RAM_SECTIONS and want(lib))
    by_lib: dict = collections.defaultdict(lambda: {"flash": 0, "ram": 0})
    for (s, lib), v in sizes.items():
        if want(lib):
            if s in FLASH_SECTIONS:
                by_lib[lib]["flash"] += v
            if s in RAM_SECTIONS:
                by_lib[lib]["ram"] += v
    return flash, ram, dict(by_lib)


FEATURE_LINE = re.compile(r"^feature (\w+) state (\d+) io (\d+) stack (\d+) status (\d+)$")
LIBRARIES = {"core", "libm", "libc", "libgcc"}


def feature_sizes(arm: Path) -> tuple[dict, dict, dict]:
    flash_bytes: dict = {f: {} for f in FEATURES}
    ram_bytes: dict = {f: {} for f in FEATURES}
    detail: dict = {f: {} for f in FEATURES}
    for build in BUILDS:
        for feature in FEATURES:
            name = f"size_{feature}_{build}"
            sizes = read_map(arm / f"{name}.map")
            flash, ram_static, by_lib = flash_ram(sizes, LIBRARIES)
            r = qemu("netduinoplus2", arm / f"{name}.elf")
            m = next((FEATURE_LINE.match(l) for l in r.stdout.splitlines() if FEATURE_LINE.match(l)), None)
            if m is None or r.returncode != 0 or m[5] != "0":
                raise ReportError(f"{name}.elf: exit {r.returncode}, output {r.stdout.strip()!r}")
            state, io, stack = int(m[2]), int(m[3]), int(m[4])
            flash_bytes[feature][build] = flash
            ram_bytes[feature][build] = ram_static + state + io + stack
            detail[feature][build] = {"flash_by_library": {k: v["flash"] for k, v in sorted(by_lib.items())},
                                      "ram_static": ram_static, "ram_state": state, "ram_io_n20": io,
                                      "ram_stack_measured": stack}
    return flash_bytes, ram_bytes, detail


# ---------------------------------------------------------------- 3. per-frame cost

CONDS = ("eq", "ne", "cs", "hs", "cc", "lo", "mi", "pl", "vs", "vc", "hi", "ls", "ge", "lt", "gt", "le", "al")
# Cycle counts of the Cortex-M4 (TRM r0p1, 3.3.1 Table 3-1 and 3.3.2 "Load/store timings") and of its
# FPU (Table 7-1). A taken branch adds its pipeline refill P: 1 for an immediate target, 2 for a
# register or loaded target (bx, blx, pop {pc}, ldr pc, table branches). A load or store that follows
# a load is pipelined with it (one cycle less); a store with an immediate offset takes one cycle.
CYCLES = {
    "alu": 1, "mul": 1, "mla": 2, "mull": 1, "div": 7,
    "load": 2, "store_imm": 1, "store_reg": 2, "load_pair": 3, "store_pair": 3,
    "branch": 1, "vfp": 1, "vfp_mac": 3, "vfp_div_sqrt": 14, "vfp_load": 2, "vfp_load_double": 3,
    "vfp_store": 2, "vmov_pair": 2,
}
P_IMMEDIATE, P_REGISTER = 1, 2
ALU = set("""mov movs mvn mvns add adds adc adcs sub subs sbc sbcs rsb rsbs and ands orr orrs eor eors bic bics
orn orns cmp cmn tst teq lsl lsls lsr lsrs asr asrs ror rors rrx rrxs neg negs clz rev rev16 revsh rbit ubfx
sbfx bfi bfc uxtb uxth sxtb sxth uxtab uxtah sxtab sxtah addw subw movw movt nop sev wfi wfe dsb isb dmb bkpt
svc cpsie cpsid mrs msr usat ssat sel adr""".split())
KNOWN = ALU | set("""b bl bx blx cbz cbnz tbb tbh ldm ldmia ldmdb ldmfd pop stm stmia stmdb stmea push ldr ldrb
ldrh ldrsb ldrsh ldrex ldrd str strb strh strex strd mul muls mla mls smull umull smlal umlal sdiv udiv vadd
vsub vmul vnmul vabs vneg vcmp vcmpe vcvt vmov vmrs vmsr vmla vmls vnmla vnmls vfma vfms vfnma vfnms vdiv
vsqrt vldr vstr vldm vldmia vldmdb vstm vstmia vstmdb vpush vpop""".split())


def base_mnemonic(mnemonic: str) -> str:
    m = mnemonic.lower().split(".")[0]
    if m in KNOWN or re.fullmatch(r"it[te]{0,3}", m):
        return m
    if m[-2:] in CONDS and (m[:-2] in KNOWN):
        return m[:-2]
    return m


def register_count(operands: str) -> tuple[int, bool]:
    """Words moved by a register list {r4, r5-r7, pc} / {s16-s19} / {d8-d9}, and whether pc is in it."""
    inner = operands[operands.find("{") + 1:operands.find("}")] if "{" in operands else ""
    count, has_pc = 0, False
    for item in (x.strip() for x in inner.split(",") if x.strip()):
        scale = 2 if item.startswith("d") else 1
        if "-" in item:
            a, b = item.split("-")
            count += scale * (int(re.sub(r"\D", "", b)) - int(re.sub(r"\D", "", a)) + 1)
        else:
            count += scale
            has_pc |= item == "pc"
    return count, has_pc


def classify(mnemonic: str, operands: str) -> tuple[str, int, int, bool]:
    """(class, cycles when no branch is taken, refill when it is (0: cannot branch), is a load)."""
    b = base_mnemonic(mnemonic)
    to_pc = P_REGISTER if re.match(r"^pc\b", operands.strip()) else 0
    if b in ("b", "bl", "cbz", "cbnz"):
        return "branch", CYCLES["branch"], P_IMMEDIATE, False
    if b in ("bx", "blx", "tbb", "tbh"):
        return "branch", CYCLES["branch"] + (1 if b in ("tbb", "tbh") else 0), P_REGISTER, False
    if b in ("ldm", "ldmia", "ldmdb", "ldmfd", "pop", "stm", "stmia", "stmdb", "stmea", "push"):
        n, has_pc = register_count(operands)
        load = b.startswith(("ldm", "pop"))
        return ("load_multiple" if load else "store_multiple"), 1 + n, P_REGISTER if has_pc else 0, False
    if b in ("vldm", "vldmia", "vldmdb", "vstm", "vstmia", "vstmdb", "vpush", "vpop"):
        n, _ = register_count(operands)
        return "vfp_load_store_multiple", 1 + n, 0, False
    if b == "ldrd":
        return "load_pair", CYCLES["load_pair"], 0, False
    if b == "strd":
        return "store_pair", CYCLES["store_pair"], 0, False
    if b.startswith("ldr"):
        return "load", CYCLES["load"], to_pc, True
    if b.startswith("str"):
        register_offset = re.search(r"\[\s*\w+\s*,\s*r\d", operands) is not None
        return ("store_reg", CYCLES["store_reg"], 0, False) if register_offset else ("store_imm", CYCLES["store_imm"], 0, False)
    if b in ("mul", "muls"):
        return "mul", CYCLES["mul"], 0, False
    if b in ("mla", "mls"):
        return "mla", CYCLES["mla"], 0, False
    if b in ("smull", "umull", "smlal", "umlal"):
        return "mull", CYCLES["mull"], 0, False
    if b in ("sdiv", "udiv"):
        return "div", CYCLES["div"], 0, False
    if b in ("vdiv", "vsqrt"):
        return "vfp_div_sqrt", CYCLES["vfp_div_sqrt"], 0, False
    if b in ("vmla", "vmls", "vnmla", "vnmls", "vfma", "vfms", "vfnma", "vfnms"):
        return "vfp_mac", CYCLES["vfp_mac"], 0, False
    if b == "vldr":
        double = operands.strip().startswith("d")
        return "vfp_load", CYCLES["vfp_load_double" if double else "vfp_load"], 0, False
    if b == "vstr":
        return "vfp_store", CYCLES["vfp_store"], 0, False
    if b == "vmov" and operands.count(",") >= 2:
        return "vmov_pair", CYCLES["vmov_pair"], 0, False
    if b.startswith("v"):
        return "vfp", CYCLES["vfp"], 0, False
    if b in ALU or re.fullmatch(r"it[te]{0,3}", b):
        return "alu", CYCLES["alu"], to_pc, False
    return "unclassified", 1, to_pc, False


DISASM = re.compile(r"^\s*([0-9a-f]+):\t([0-9a-f]{4}(?: [0-9a-f]{4})?) ?\s*\t(\S+)\s*([^;@]*)")


def disassemble(elf: Path) -> dict[int, tuple]:
    """pc -> (size in bytes, class, cycles, refill if taken, is a load) for every instruction of the image."""
    out = subprocess.run([tool("arm-none-eabi-objdump"), "-d", str(elf)], stdout=subprocess.PIPE, text=True,
                         check=True).stdout
    table = {}
    for line in out.splitlines():
        m = DISASM.match(line)
        if m and not m[3].startswith("."):
            size = 4 if " " in m[2] else 2
            table[int(m[1], 16)] = (size, *classify(m[3], m[4]))
    return table


def symbols(elf: Path) -> dict[str, tuple[int, int]]:
    out = subprocess.run([tool("arm-none-eabi-nm"), "-S", "--defined-only", str(elf)], stdout=subprocess.PIPE,
                         text=True, check=True).stdout
    table = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 4:
            table[parts[3]] = (int(parts[0], 16) & ~1, int(parts[1], 16))
    return table


class ArtCache:
    """STM32F4 ART accelerator instruction cache as modelled here: 64 lines of 128 bits, LRU."""

    def __init__(self, lines: int = 64):
        self.lines = collections.OrderedDict()
        self.size = lines
        self.misses = 0

    def fetch(self, pc: int) -> None:
        line = pc >> 4
        if line in self.lines:
            self.lines.move_to_end(line)
            return
        self.misses += 1
        self.lines[line] = True
        if len(self.lines) > self.size:
            self.lines.popitem(last=False)


FLASH_WAIT_STATES = 5  # STM32F405/407 at 168 MHz and 2.7-3.6 V (RM0090, section 3.5.1)


def trace_frames(elf: Path, args: list[str]) -> list[dict]:
    """Exact instructions, mix and modelled cycles of each frame between the bench markers, in order."""
    table = disassemble(elf)
    syms = symbols(elf)
    begin, begin_size = syms["bench_frame_begin"]
    end, _ = syms["bench_frame_end"]
    result: list[dict] = []
    with tempfile.TemporaryDirectory() as tmp:
        fifo = os.path.join(tmp, "exec.log")
        os.mkfifo(fifo)
        box: dict = {}
        reading = threading.Event()

        def run() -> None:
            try:
                box["run"] = qemu("netduinoplus2", elf, args, log=fifo)
            except Exception as e:  # reported below
                box["error"] = e
            finally:  # if QEMU never opened the log, open it once so that the reader's open returns
                deadline = time.monotonic() + 10.0
                while not reading.is_set() and time.monotonic() < deadline:
                    try:
                        os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
                        break
                    except OSError:  # ENXIO: the reader has not opened it yet
                        time.sleep(0.01)

        thread = threading.Thread(target=run)
        thread.start()
        state = "out"
        prev = None
        after_load = False
        stats: dict = {}
        cache = ArtCache()
        with open(fifo, "rb") as log:
            reading.set()
            for line in log:
                if not line.startswith(b"Trace "):
                    continue
                i = line.find(b"/")
                pc = int(line[i + 1:i + 9], 16)
                if state == "in":
                    if prev is not None:  # finish the previous instruction now that its successor is known
                        size, cls, cycles, refill, is_load = prev[1]
                        taken = refill and pc != prev[0] + size
                        if after_load and (is_load or cls.startswith("store_")) and cycles > 1:
                            cycles -= 1  # pipelined with the load before it
                        stats["cycles"] += cycles + (refill if taken else 0)
                        stats["taken_branches"] += bool(taken)
                        stats["mix"][cls] += 1
                        after_load = is_load
                    if pc == end:
                        stats["flash_miss_cycles"] = cache.misses * FLASH_WAIT_STATES
                        result.append(stats)
                        state, prev = "out", None
                        continue
                    info = table.get(pc)
                    if info is None:
                        raise ReportError(f"{elf.name}: executed address {pc:#x} is not in the disassembly")
                    stats["instructions"] += 1
                    cache.fetch(pc)
                    prev = (pc, info)
                elif pc == begin:
                    state = "begin"
                elif state == "begin" and not begin <= pc < begin + begin_size:
                    state = "in"
                    stats = {"instructions": 1, "cycles": 0, "taken_branches": 0, "mix": collections.Counter()}
                    after_load = False
                    cache = ArtCache()
                    cache.fetch(pc)
                    prev = (pc, table[pc])
        thread.join()
    if "error" in box:
        raise box["error"]
    if box["run"].returncode != 0:
        raise ReportError(f"{elf.name} (traced): exit {box['run'].returncode}: {box['run'].stdout[-400:]}")
    return result


FRAME_LINE = re.compile(r"^frame (\w+) (\w+) (\d+) (\d+) (\d+) (\d+)$")
CASE_LINE = re.compile(r"^case (\w+) (\d+) (\d+) (\d+)$")
CHAIN_PREFIX = "smooth_"
CHAIN_STATE_BYTES: dict = {}  # bench image -> sizeof(ss_chain) + sizeof(ss_chain_health), printed by the bench
# Traced frames: both estimators' frames TRACE_FIRST..; the chain only in float (a double chain frame
# is millions of instructions): its time uses the CPI of the double direct pipeline at the same n.
# The chain's traced frames are 0 and 1, the same history as in the icount run (it warm-starts).
TRACE_ARGS = {"float": ["trace", f"first={TRACE_FIRST}", f"count={TRACE_COUNT}", "chain_first=0", f"chain_count={TRACE_COUNT}"],
              "double": ["trace", f"first={TRACE_FIRST}", f"count={TRACE_COUNT}", "chain_count=0"]}
CHAIN_TRACE_FIRST = 0


def icount_frames(elf: Path) -> tuple[dict, dict, dict]:
    """Per (estimator, case): every frame's instructions (SysTick ticks under -icount shift=0) and
    iterations; per case: n, frames and the stack."""
    r = qemu("netduinoplus2", elf, extra=["-icount", "shift=0"])
    if r.returncode != 0:
        raise ReportError(f"{elf.name}: exit {r.returncode}: {r.stdout[-400:]}")
    frames: dict = collections.defaultdict(list)
    iterations: dict = collections.defaultdict(list)
    cases = {}
    for line in r.stdout.splitlines():
        m = FRAME_LINE.match(line)
        if m:
            if m[5] != "0":
                raise ReportError(f"{elf.name}: {m[1]} frame {m[3]} of {m[2]}: status {m[5]}")
            frames[(m[1], m[2])].append(int(m[4]) * 1_000_000_000 / CPU_HZ / ICOUNT_NS_PER_INSN)
            iterations[(m[1], m[2])].append(int(m[6]))
        m = CASE_LINE.match(line)
        if m:
            cases[m[1]] = {"n": int(m[2]), "frames": int(m[3]), "stack_bytes": int(m[4])}
        m = re.match(r"^chain_state (\d+)$", line)
        if m:
            CHAIN_STATE_BYTES[elf.name] = int(m[1])
    return frames, iterations, cases


def per_frame_costs(arm: Path) -> tuple[list, dict]:
    rows = []
    checks = {}
    for build in BUILDS:
        precision, opt = build.split("_")
        elf = arm / f"bench_{build}.elf"
        counts, iterations, cases = icount_frames(elf)
        traced_list = trace_frames(elf, TRACE_ARGS[precision])
        # the traced frames come in the bench's order: per case, its direct frames, then its chain frames
        order = [key for key in counts if key[0] == "direct" or precision == "float"]
        first = {key: CHAIN_TRACE_FIRST if key[0] == "chain" else TRACE_FIRST for key in order}
        expected = [(key, k) for key in order for k in range(first[key], min(first[key] + TRACE_COUNT, len(counts[key])))]
        if len(traced_list) != len(expected):
            raise ReportError(f"{elf.name}: traced {len(traced_list)} frames, expected {len(expected)}")
        traced: dict = collections.defaultdict(list)
        for (key, k), t in zip(expected, traced_list):
            traced[key].append((k, t))
        cpi_direct = {}
        for key in sorted(counts, key=lambda k: k[0] != "direct"):   # direct first: the double chain borrows its CPI
            est, case = key
            base_case = case[len(CHAIN_PREFIX):] if est == "chain" else case
            n = cases[base_case]["n"]
            mine = [t for _, t in traced.get(key, [])]
            if mine:
                insn = sum(t["instructions"] for t in mine)
                cpi = sum(t["cycles"] for t in mine) / insn
                cpi_flash = sum(t["cycles"] + t["flash_miss_cycles"] for t in mine) / insn
                cpi_source = "traced"
                mix = collections.Counter()
                for t in mine:
                    mix.update(t["mix"])
                taken = round(100.0 * sum(t["taken_branches"] for t in mine) / insn, 1)
                checks[f"{build} {est} {case}"] = [round(counts[key][k] - t["instructions"], 1) for k, t in traced[key]]
            else:
                cpi, cpi_flash = cpi_direct[n]
                cpi_source = "not traced: the cycles per instruction of the direct pipeline at the same n and build"
                mix, taken, insn = collections.Counter(), None, 1
            if est == "direct":
                cpi_direct[n] = (cpi, cpi_flash)
            values = counts[key]
            mean = sum(values) / len(values)
            row = {
                "n": n, "estimator": est, "precision": precision, "opt": f"-{opt}", "case": case,
                "instructions": round(mean), "instructions_min": round(min(values)), "instructions_max": round(max(values)),
                "frames": len(values),
                "est_us_168mhz": round(mean * cpi / (CPU_HZ / 1e6), 2),
                "est_us_168mhz_art_misses": round(mean * cpi_flash / (CPU_HZ / 1e6), 2),
                "est_us_168mhz_max": round(max(values) * cpi / (CPU_HZ / 1e6), 2),
                "cycles_per_instruction": round(cpi, 3), "cycles_per_instruction_source": cpi_source,
                "taken_branches_percent": taken,
                "traced_frames": [k for k, _ in traced.get(key, [])],
                "traced_instructions": [t["instructions"] for _, t in traced.get(key, [])],
                "mix_percent": {c: round(100.0 * v / insn, 1) for c, v in mix.most_common()},
                "stack_bytes": cases[base_case]["stack_bytes"],
            }
            if est == "chain":
                warm = values[1:]
                row["iterations_mean"] = round(sum(iterations[key]) / len(iterations[key]), 2)
                row["instructions_first_frame"] = round(values[0])
                row["est_us_168mhz_max_warm"] = round(max(warm) * cpi / (CPU_HZ / 1e6), 2) if warm else None
                row["input"] = ("a smooth motion made by the bench for this case's robot (embedded/bench/bench.c): "
                                "frames in order at 100 Hz, frame 0 a cold start")
            rows.append(row)
    order = {"direct": 0, "chain": 1}
    rows.sort(key=lambda r: (order.get(r["estimator"], 2), r["precision"] != "float", r["opt"] != "-Os", r["n"]))
    return rows, checks


# ---------------------------------------------------------------- 4. firmware sizes

def avr_node(avr: Path) -> dict:
    mp = avr / "node_at90can128.map"
    if not mp.exists():
        raise ReportError(f"{mp} is missing: build embedded/avr first (make embedded)")
    flash, ram, by_lib = flash_ram(read_map(mp))
    return {"mcu": "AT90CAN128 (AST-CAN485), avr-gcc -Os, firmware/node/ports/at90can128",
            "compiler": subprocess.run([tool("avr-gcc"), "-dumpversion"], stdout=subprocess.PIPE, text=True).stdout.strip(),
            "flash_bytes": flash, "ram_bytes_static": ram,
            "by_object": {k: v for k, v in sorted(by_lib.items()) if v["flash"] or v["ram"]},
            "note": "static RAM (.data + .bss); the stack of node_step comes on top (not measured: no AVR emulator here)"}


def hil_firmware(arm: Path) -> dict:
    out = {}
    for build in BUILDS + ("float_O2_max8",):  # max8: built for at most 8 modules (SS_MAX_MODULES)
        flash, ram, by_lib = flash_ram(read_map(arm / f"hil_firmware_{build}.map"))
        out[build] = {"flash_bytes": flash, "ram_bytes_static": ram,
                      "by_library": {k: v for k, v in sorted(by_lib.items()) if v["flash"] or v["ram"]}}
    return out


def chain_slot(arm: Path, repo: Path) -> dict:
    source = repo / "core" / "src" / "ss_chain.c"
    if not source.exists():
        return {"present": False, "note": "core/src/ss_chain.c does not exist yet; filled when it does"}
    out = {"present": True, "flash_bytes_object": {}, "ram_bytes_object": {},
           "note": ("flash and static RAM: ss_chain.c's own object in each core library (the libm and core "
                    "functions it shares with the direct pipeline are counted under direct); ram_bytes_state: "
                    "the caller-owned ss_chain and ss_chain_health (SS_MAX_MODULES 64); per-frame cost: the "
                    "per_frame rows with estimator chain")}
    size = tool("arm-none-eabi-size")
    for build in BUILDS:
        lib = arm / f"libss_core_{build}.a"
        r = subprocess.run([size, "-A", str(lib)], stdout=subprocess.PIPE, text=True)
        text = r.stdout.split("ss_chain.c.obj")[1].split("\n\n")[0] if "ss_chain.c.obj" in r.stdout else ""
        flash = ram = 0
        for line in text.splitlines():
            parts = line.split()
            if len(parts) >= 2 and parts[1].isdigit():
                name = parts[0]
                if name.startswith((".text", ".rodata")):
                    flash += int(parts[1])
                if name.startswith(".data"):
                    flash += int(parts[1])
                    ram += int(parts[1])
                if name.startswith(".bss"):
                    ram += int(parts[1])
        out["flash_bytes_object"][build] = flash
        out["ram_bytes_object"][build] = ram
        out.setdefault("ram_bytes_state", {})[build] = CHAIN_STATE_BYTES.get(f"bench_{build}.elf")
    return out


# ---------------------------------------------------------------- main

def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--build", default="build/embedded", help="the build directory of `make embedded`")
    ap.add_argument("--jobs", type=int, default=2, help="test programs run in parallel (beside the benchmark)")
    args = ap.parse_args(argv)
    build_dir = Path(args.build)
    arm, avr = build_dir / "arm", build_dir / "avr"
    repo = Path(__file__).resolve().parent.parent
    problems: list[str] = []
    try:
        info = json.loads((arm / "build_info.json").read_text())
        t0 = time.monotonic()
        with concurrent.futures.ThreadPoolExecutor(max(1, args.jobs)) as pool:
            # the slowest first: the double build's libm comparisons
            programs = info["test_programs"]
            futures = {(b, p): pool.submit(run_test, arm, p, b) for b in reversed(TEST_BUILDS) for p in programs}
            flash_bytes, ram_bytes, ram_detail = feature_sizes(arm)
            t_sizes = time.monotonic() - t0
            per_frame, method_check = per_frame_costs(arm)
            t_bench = time.monotonic() - t0 - t_sizes
            tests = {b: {p: futures[(b, p)].result() for p in programs} for b in TEST_BUILDS}
        print(f"report.py: feature images {t_sizes:.0f} s, benchmark {t_bench:.0f} s, "
              f"all with the target tests {time.monotonic() - t0:.0f} s")
        node = avr_node(avr)
        firmware = hil_firmware(arm)
        chain = chain_slot(arm, repo)
    except (ReportError, OSError, subprocess.CalledProcessError) as e:
        print(f"embedded/report.py: {e}", file=sys.stderr)
        return 1
    flash_bytes["chain"] = chain["flash_bytes_object"] if chain["present"] else None
    ram_bytes["chain"] = ({b: chain["ram_bytes_object"][b] + (chain["ram_bytes_state"][b] or 0) for b in BUILDS}
                          if chain["present"] else None)
    vectors = vectors_summary(tests)
    for build, programs in tests.items():
        for program, res in programs.items():
            if res["exit_code"] != 0 or res["failed"] != 0:
                problems.append(f"{program}_{build}: exit {res['exit_code']}, {res['failed']} failed: {res['failures'][:3]}")
    for key, diffs in method_check.items():
        if any(abs(d) > 20 for d in diffs):
            problems.append(f"icount and trace disagree for {key}: {diffs} instructions")
    targets = []
    for row in per_frame:
        if row["n"] == 20 and row["precision"] == "float" and row["estimator"] == "chain":
            value = [row["est_us_168mhz"], row["est_us_168mhz_max_warm"]]
            met = all(v is not None and v < TARGET_CHAIN_N20_FLOAT_US for v in value)
            targets.append({"what": f"chain, n = 20, float {row['opt']}: estimated us per frame at 168 MHz "
                                    "(mean, and the slowest warm-started frame)",
                            "limit": TARGET_CHAIN_N20_FLOAT_US, "value": value, "met": met,
                            "fatal": CHAIN_TARGET_FATAL})
            if not met and CHAIN_TARGET_FATAL:
                problems.append(f"target missed: {targets[-1]}")
        if row["n"] == 20 and row["precision"] == "float" and row["estimator"] == "direct":
            met = row["instructions"] <= TARGET_DIRECT_N20_FLOAT and row["instructions_max"] <= TARGET_DIRECT_N20_FLOAT
            targets.append({"what": f"direct, n = 20, float {row['opt']}: instructions per frame (mean and max)",
                            "limit": TARGET_DIRECT_N20_FLOAT, "value": [row["instructions"], row["instructions_max"]],
                            "met": met, "fatal": True})
            if not met:
                problems.append(f"target missed: {targets[-1]}")
    hil_path = build_dir / "hil.json"
    hil = json.loads(hil_path.read_text()) if hil_path.exists() else {
        "skipped": "no build/embedded/hil.json: the QEMU HIL test (embedded/test_qemu_hil.py) did not run"}
    report = {
        "toolchain": {"arm": f"arm-none-eabi-gcc {info['compiler']}, newlib-nano, -mcpu=cortex-m4 -mthumb "
                             "-mfpu=fpv4-sp-d16 -mfloat-abi=hard, -ffunction-sections -fdata-sections "
                             "-fno-math-errno, --gc-sections",
                      "qemu": subprocess.run([tool("qemu-system-arm"), "--version"], stdout=subprocess.PIPE,
                                             text=True).stdout.splitlines()[0]},
        "flash_bytes": flash_bytes,
        "ram_bytes": ram_bytes,
        "ram_detail": ram_detail,
        "per_frame": per_frame,
        "per_frame_machine": "qemu-system-arm -M netduinoplus2 (STM32F405, Cortex-M4F), embedded/bench/bench.c",
        "per_frame_method": {
            "instructions": ("mean over every frame of the case: SysTick ticks (168 MHz CPU clock) around "
                             "ss_shape_from_euler under qemu-system-arm -M netduinoplus2 -icount shift=0 "
                             "(one instruction per virtual ns), x 1e9 / 168e6; includes the two marker calls"),
            "traced_instructions": (f"exact count of frames {TRACE_FIRST}..{TRACE_FIRST + TRACE_COUNT - 1} (chain: "
                                    f"{CHAIN_TRACE_FIRST}..{CHAIN_TRACE_FIRST + TRACE_COUNT - 1}, float builds only) "
                                    "from QEMU's per-instruction log (-singlestep -d exec,nochain)"),
            "chain_input": ("the chain estimator warm-starts from the previous frame, so it runs on a smooth motion "
                            "(every joint axis a 30 deg sine at 0.1..0.4 Hz, 50 frames at 100 Hz) made on the target "
                            "for each case's robot, not on the unrelated testdata frames"),
            "icount_minus_trace": method_check,
            "cycles": ("traced instructions x Cortex-M4 cycle counts (TRM r0p1 Table 3-1 and 3.3.2, FPU Table 7-1): "
                       "ALU, MUL, UMULL 1; MLA 2; SDIV/UDIV 7 (2..12); LDR 2, 1 after a load; STR 1 (immediate "
                       "offset) or 2 (register offset), 1 after a load; LDRD/STRD 3; LDM/STM/PUSH/POP 1 + registers; "
                       f"a taken branch + {P_IMMEDIATE} (immediate target) or + {P_REGISTER} (bx, blx, pop/ldr pc); "
                       "VADD/VMUL/VMOV/VCVT/VCMP 1; VMOV of two registers 2; VMLA/VFMA 3; VDIV/VSQRT 14; "
                       "VLDR.32/VSTR 2; VLDR.64 3; VLDM/VSTM/VPUSH/VPOP 1 + words. Not modelled: load-use and FPU "
                       "result stalls, unaligned branch targets (+1), flash wait states (see est_us_168mhz_art_misses)"),
            "est_us_168mhz": "instructions x cycles_per_instruction / 168 MHz, zero flash wait states (every fetch hits the ART accelerator)",
            "est_us_168mhz_art_misses": (f"as est_us_168mhz plus {FLASH_WAIT_STATES} wait states for every fetch "
                                         "from a 128-bit flash line not in a 64-line LRU cache (the ART "
                                         "accelerator's size, without its prefetch): an upper estimate"),
        },
        "targets": targets,
        "vectors": vectors,
        "hil": hil,
        "hil_firmware": firmware,
        "node_firmware": node,
        "chain": chain,
    }
    out = build_dir / "report.json"
    tmp = out.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(report, indent=2) + "\n")
    tmp.replace(out)
    print_summary(report, out)
    for p in problems:
        print(f"embedded/report.py: {p}", file=sys.stderr)
    return 1 if problems else 0


def print_summary(r: dict, path: Path) -> None:
    print(f"report: {path}")
    print("flash / RAM bytes (float -O2):", ", ".join(
        f"{f} {r['flash_bytes'][f]['float_O2']} / {r['ram_bytes'][f]['float_O2']}" for f in FEATURES))
    for row in r["per_frame"]:
        print(f"  {row['estimator']:6s} n={row['n']:2d} {row['precision']:6s} {row['opt']}: {row['instructions']:8d} instructions "
              f"({row['instructions_min']}..{row['instructions_max']}), CPI {row['cycles_per_instruction']}, "
              f"{row['est_us_168mhz']} us at 168 MHz ({row['est_us_168mhz_art_misses']} with ART misses)")
    v = r["vectors"]
    print(f"vectors on the target: {v['passed']} passed, {v['failed']} failed")
    node = r["node_firmware"]
    print(f"node firmware (AT90CAN128): {node['flash_bytes']} bytes flash, {node['ram_bytes_static']} bytes static RAM")
    for t in r["targets"]:
        verdict = "met" if t["met"] else "MISSED" if t["fatal"] else "missed (reported only)"
        print(f"target {verdict}: {t['what']}: {t['value']} <= {t['limit']}")


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
