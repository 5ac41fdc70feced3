"""The package's shape (tools/check_layout.py): no import circles, arrows one way, the terminal only in cli."""

import importlib.util
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TOOL = ROOT / "tools" / "check_layout.py"


def load_tool():
    spec = importlib.util.spec_from_file_location("check_layout", TOOL)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def write(root: Path, files: dict[str, str]) -> Path:
    package = root / "snakesense"
    for name, text in files.items():
        path = package / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return package


def test_the_package_passes():
    result = subprocess.run([sys.executable, str(TOOL)], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert "no import circles" in result.stdout


def test_a_circle_inside_functions_is_found(tmp_path):
    package = write(tmp_path, {
        "__init__.py": "",
        "model/__init__.py": "",
        "model/robot.py": "def f():\n    from . import urdf\n",
        "model/urdf.py": "def g():\n    from .robot import f\n",
    })
    problems = load_tool().check(package)
    assert any("import circle among snakesense.model.robot, snakesense.model.urdf" in p for p in problems), problems


def test_annotations_only_imports_do_not_count(tmp_path):
    package = write(tmp_path, {
        "__init__.py": "",
        "model/__init__.py": "",
        "model/robot.py": "from . import urdf\n",
        "model/urdf.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .robot import Robot\n",
    })
    assert load_tool().check(package) == []


def test_argparse_print_and_upward_imports_outside_cli_are_found(tmp_path):
    package = write(tmp_path, {
        "__init__.py": "",
        "model/__init__.py": "import argparse\n",
        "io/__init__.py": "",
        "io/csv.py": "from ..live import pipeline\nprint('hello')\n",
        "live/__init__.py": "",
        "live/pipeline.py": "",
        "cli/__init__.py": "import argparse\nprint('fine here')\n",
    })
    problems = "\n".join(load_tool().check(package))
    assert "model/__init__.py:1: imports argparse" in problems
    assert "io/csv.py:2: print()" in problems
    assert "snakesense.io.csv imports snakesense.live.pipeline" in problems
    assert "cli" not in problems.replace("snakesense.cli", "")  # cli may do both


def test_a_registered_source_importing_the_registry_is_found(tmp_path):
    package = write(tmp_path, {
        "__init__.py": "",
        "sources/__init__.py": 'SOURCES = {"can": ("snakesense.sources.can", "open_can_source")}\n',
        "sources/base.py": "",
        "sources/can.py": "from . import SOURCES\n",
    })
    problems = load_tool().check(package)
    assert any("snakesense.sources.can is a source in the registry and imports snakesense.sources back" in p
               for p in problems), problems
