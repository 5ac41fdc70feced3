#!/usr/bin/env python3
"""Check the shape of the snakesense package (DEVELOPERS.md, docs/architecture.md); exit 1 on a finding.

    python tools/check_layout.py [SRC]      # SRC: the package directory (default src/snakesense)

What it checks, reading every module's source (nothing is imported or run):
1. No import circles between modules, counting imports inside functions too. An import under
   ``if TYPE_CHECKING:`` is for annotations only and does not count; a registry that loads its
   entries by name (importlib, strings) is not an import.
2. The arrows of the data path point one way: each package imports only the packages its row of
   ALLOWED names (cli -> live/validate/sim -> calibration -> estimators/sources/io -> model -> the C extension).
3. Only snakesense.cli parses arguments or talks to the terminal: no argparse, no tqdm and no
   print() outside it.
4. The source registry's modules (snakesense.sources.SOURCES) never import the registry back.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

PACKAGE = "snakesense"
# package -> the packages (first component below snakesense) it may import. "" is the root __init__.
ALLOWED = {
    "_core": set(),
    "_version": set(),
    "model": {"_core", "_version"},
    "io": {"model", "_core", "_version"},
    "sources": {"model", "io", "_core", "_version"},
    "estimators": {"model", "io", "_core", "_version"},
    "calibration": {"model", "io", "sources", "estimators", "_core", "_version"},
    "live": {"model", "io", "sources", "estimators", "calibration", "_core", "_version"},
    "sim": {"model", "io", "sources", "estimators", "_core", "_version"},
    "validate": {"model", "io", "sources", "estimators", "sim", "_core", "_version"},
    "cli": {"model", "io", "sources", "estimators", "calibration", "live", "sim", "validate", "_core", "_version"},
    "": {"model", "io", "sources", "_version", "cli"},
    "__main__": {"cli"},
}
TERMINAL_MODULES = {"argparse", "tqdm"}
EXTENSIONS = ("_core",)  # compiled modules (src/snakesense/_core.cpp): imported, never importing


def module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


class Imports(ast.NodeVisitor):
    """Every import of a module (with its line), resolved to absolute names, skipping TYPE_CHECKING blocks."""

    def __init__(self, module: str, is_package: bool):
        self.module = module
        self.package = module if is_package else module.rpartition(".")[0]
        self.found: list[tuple[str, list[str], int]] = []  # (module, names imported from it, line)
        self.prints: list[int] = []

    def visit_If(self, node: ast.If) -> None:
        if _type_checking(node.test):
            for child in node.orelse:
                self.visit(child)
            return
        self.generic_visit(node)

    def visit_Import(self, node: ast.Import) -> None:
        for alias in node.names:
            self.found.append((alias.name, [], node.lineno))

    def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
        if node.level:
            base = self.package.split(".")
            base = base[: len(base) - (node.level - 1)]
            target = ".".join(base + ([node.module] if node.module else []))
        else:
            target = node.module or ""
        self.found.append((target, [a.name for a in node.names], node.lineno))

    def visit_Call(self, node: ast.Call) -> None:
        if isinstance(node.func, ast.Name) and node.func.id == "print":
            self.prints.append(node.lineno)
        self.generic_visit(node)


def scan(root: Path) -> tuple[dict[str, set[str]], dict[str, list[tuple[str, int]]], list[str], dict[str, Path]]:
    files = {module_name(p, root): p for p in sorted(root.rglob("*.py"))}
    graph: dict[str, set[str]] = {m: set() for m in files}
    where: dict[str, list[tuple[str, int]]] = {m: [] for m in files}
    known = set(files) | {f"{PACKAGE}.{e}" for e in EXTENSIONS}
    problems: list[str] = []
    for module, path in files.items():
        visitor = Imports(module, path.name == "__init__.py")
        visitor.visit(ast.parse(path.read_text(encoding="utf-8"), str(path)))
        rel = path.relative_to(root.parent.parent) if root.parent.parent in path.parents else path
        inside_cli = module == f"{PACKAGE}.cli" or module.startswith(f"{PACKAGE}.cli.")
        for target, names, line in visitor.found:
            if not inside_cli and target.split(".")[0] in TERMINAL_MODULES:
                problems.append(f"{rel}:{line}: imports {target}; only {PACKAGE}.cli parses arguments or shows progress")
            if target != PACKAGE and not target.startswith(PACKAGE + "."):
                continue
            targets = [f"{target}.{n}" for n in names if f"{target}.{n}" in known] or [target]
            if any(f"{target}.{n}" not in known for n in names) and target in files:
                targets.append(target)  # names from the module itself, besides submodules
            for t in set(targets):
                if t in known and t != module:
                    graph[module].add(t)
                    where[module].append((t, line))
        if not inside_cli:
            for line in visitor.prints:
                problems.append(f"{rel}:{line}: print(); only {PACKAGE}.cli prints to the terminal")
    return graph, where, problems, files


def cycles(graph: dict[str, set[str]]) -> list[tuple[list[str], list[str]]]:
    """Strongly connected components with more than one module (Tarjan): (members, one cycle path)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[tuple[list[str], list[str]]] = []
    counter = [0]

    def strong(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append((sorted(component), _path(graph, set(component))))

    sys.setrecursionlimit(10_000)
    for v in sorted(graph):
        if v not in index:
            strong(v)
    return found


def _path(graph: dict[str, set[str]], component: set[str]) -> list[str]:
    """One cycle through a strongly connected component: a -> b -> ... -> a."""
    start = min(component)
    previous: dict[str, str] = {}
    frontier = [start]
    while frontier:
        nxt = []
        for v in frontier:
            for w in sorted(graph[v] & component):
                if w == start:
                    path = [v]
                    while path[-1] != start:
                        path.append(previous[path[-1]])
                    return [start] + path[::-1][1:] + [start] if len(path) > 1 else [start, v, start]
                if w not in previous:
                    previous[w] = v
                    nxt.append(w)
        frontier = nxt
    return sorted(component)


def package_of(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def check(root: Path) -> list[str]:
    graph, where, problems, files = scan(root)
    for e in EXTENSIONS:
        graph.setdefault(f"{PACKAGE}.{e}", set())
    for members, cycle in cycles(graph):
        steps = []
        for a, b in zip(cycle, cycle[1:]):
            line = min(n for t, n in where[a] if t == b)
            steps.append(f"{a} -> {b} ({files[a].name}:{line})")
        problems.append(f"import circle among {', '.join(members)}: " + ", ".join(steps))
    for module, targets in graph.items():
        if module not in files:
            continue  # an extension
        mine = package_of(module)
        allowed = ALLOWED.get(mine)
        if allowed is None:
            problems.append(f"{module}: package '{mine}' has no row in ALLOWED (tools/check_layout.py): say what it "
                            f"may import")
            continue
        for t in sorted(targets):
            theirs = package_of(t)
            if theirs != mine and theirs not in allowed:
                line = min(n for tt, n in where[module] if tt == t)
                problems.append(f"{files[module]}:{line}: {module} imports {t}, but '{mine or PACKAGE}' may import "
                                f"only {', '.join(sorted(allowed)) or 'nothing'} (the data path's arrows point one way)")
    registry = f"{PACKAGE}.sources"
    init = root / "sources" / "__init__.py"
    if init.exists():
        for node in ast.walk(ast.parse(init.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and node.value in files \
                    and node.value != registry and registry in graph[node.value]:
                problems.append(f"{node.value} is a source in the registry and imports {registry} back; import "
                                f"{registry}.base (the interface) instead")
    return problems


def main(argv: list[str]) -> int:
    root = Path(argv[1]) if len(argv) > 1 else Path(__file__).resolve().parents[1] / "src" / PACKAGE
    problems = check(root)
    for p in problems:
        print(f"check_layout: {p}", file=sys.stderr)
    if not problems:
        print(f"check_layout: {root}: no import circles, arrows one way, the terminal only in {PACKAGE}.cli")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
