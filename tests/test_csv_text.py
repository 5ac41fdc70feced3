"""The CSV text of the extension (snakesense/_csv.cpp) against straightforward Python: SHAPE.csv as
ShapeWriter writes it (in chunks, on threads, behind a WriteBehind) equals printf-style formatting
cell by cell; ANGLES.csv cells parse to what float() reads, with the line numbers of the file.
About a second."""

from __future__ import annotations

import io
import math
import os
from types import SimpleNamespace

import numpy as np
import pytest

from snakesense import Robot
from snakesense.io.atomic import WriteBehind
from snakesense.io.csv import CsvError, ShapeWriter, angles_header, chain_columns, read_angles, shape_columns

EDGE = [0.0, -0.0, -1e-7, 4.9999999e-7, -5e-7, 0.0078125, -0.0078125, 2.5e-6, 0.3515625, 179.99999949999999,
        -179.9999995, 123456.7890125, 1e12, -9.87654321e14, 3.2e15, 1e300, -1e300, math.nan, -math.nan, 1e-320]


def ref_cell(v: float, decimals: int = 6, trim: bool = False) -> str:
    """What the writer must give: printf's %.6f, no sign on a zero, NaN as nan (-nan with its sign bit)."""
    if math.isnan(v):
        return "-nan" if math.copysign(1.0, v) < 0 else "nan"
    s = "%.*f" % (decimals, v)
    if s.startswith("-") and set(s[1:]) <= set("0."):
        s = s[1:]
    if trim and "." in s:
        s = s.rstrip("0")
        s += "0" if s.endswith(".") else ""
    return s


def edge_shape(robot: Robot, frames: int, rng: np.random.Generator):
    shape = robot.empty_shape(frames)
    values = rng.uniform(-200.0, 200.0, shape.buffer.shape)
    picks = rng.integers(0, len(EDGE), values.shape)
    use = rng.random(values.shape) < 0.3
    values[use] = np.asarray(EDGE)[picks[use]]
    shape.buffer[:] = values
    if frames:
        shape.xyz_mm[frames // 2, 1, :] = np.nan  # a missing sensor's platform, as a live recording has it
    return shape


def reference_rows(t_s: np.ndarray, shape) -> list[str]:
    n = shape.modules
    out = []
    for k in range(len(t_s)):
        cells = [ref_cell(float(t_s[k]), trim=True)]
        cells += [ref_cell(v) for v in shape.joint_deg[k].reshape(-1).tolist()]
        for j in range(n + 1):
            cells += [ref_cell(v) for v in shape.xyz_mm[k, j].tolist() + shape.rpy_deg[k, j].tolist()]
        cells += [ref_cell(v) for v in shape.twist_deg[k].tolist()]
        out.append(",".join(cells))
    return out


@pytest.mark.parametrize("behind", [False, True])
def test_shape_writer_equals_printf_cell_by_cell(tmp_path, behind):
    robot = Robot(modules=3, d1_mm=25.0, d2_mm=25.0)
    rng = np.random.default_rng(11)
    expected = [",".join(shape_columns(robot))]
    path = tmp_path / "shape.csv"
    with open(path, "wb") as f:
        target = WriteBehind(f) if behind else f
        writer = ShapeWriter(target, robot, threads=2)
        for frames in (700, 1, 513, 0, 700):  # the formatter's buffers reused across chunks of all sizes
            t_s = np.round(rng.uniform(-1.0, 5000.0, frames), rng.integers(0, 7))
            t_s[: min(frames, 3)] = [0.0, -0.0, 12.5][: min(frames, 3)]
            shape = edge_shape(robot, frames, rng)
            writer.write(t_s, shape)
            expected += reference_rows(t_s, shape)
        if behind:
            target.close()
    assert path.read_text().split("\n") == expected + [""]


def test_chain_health_columns_equal_the_reference():
    robot = Robot(modules=2, d1_mm=25.0, d2_mm=25.0)
    frames = 4
    shape = edge_shape(robot, frames, np.random.default_rng(2))
    health = SimpleNamespace(iterations=np.array([3, 12, 0, 7]), converged=np.array([True, False, True, True]),
                             at_limit_count=np.array([0, 1, 0, 2]), unobservable=np.array([[0, 1], [0, 0], [1, 1], [0, 0]]),
                             cost=np.array([0.0, 1.25e-7, -0.0, 1e9]),
                             heading_residual_deg=np.array([[0.5, np.nan, -0.0], [1e-7, 2.0, 3.0],
                                                            [np.nan, np.nan, np.nan], [-0.0078125, 0.0, 1.0]]),
                             distrusted=np.array([[0, 1, 0], [0, 0, 0], [1, 1, 1], [0, 0, 1]], dtype=bool))
    t_s = np.array([0.0, 0.01, 0.02, 0.03])
    text = io.BytesIO()
    ShapeWriter(text, robot, chain=True).write(t_s, shape, health)
    lines = text.getvalue().decode().split("\n")
    assert lines[0] == ",".join(shape_columns(robot) + chain_columns(robot))
    plain = reference_rows(t_s, shape)
    for k in range(frames):
        residual = ["" if math.isnan(v) else ref_cell(v) for v in health.heading_residual_deg[k].tolist()]
        distrusted = "+".join(f"P{i}" for i in np.flatnonzero(health.distrusted[k]))
        cells = ([str(int(health.iterations[k])), str(int(health.converged[k])), str(int(health.at_limit_count[k]))]
                 + [str(int(v)) for v in health.unobservable[k]] + [ref_cell(float(health.cost[k]))] + residual
                 + [distrusted])
        assert lines[1 + k] == plain[k] + "," + ",".join(cells)


CELLS = ["1.5", "+1.5", " 2 ", "\t-3\t", "1e3", "1E-2", ".5", "5.", "-0", "-.25", "007", "0.1234567890123456789",
         "123456789012345678901234", "1e-400", "2.2250738585072014e-308", "-1.7976931348623157e308",
         "0.30000000000000004", "9007199254740993", "179.9945068359375"]


def test_angles_cells_parse_as_float_reads_them(tmp_path):
    robot = Robot(modules=1, d1_mm=25.0, d2_mm=25.0)
    header = angles_header(robot)  # t_s and 6 angles
    rows = []
    for k in range(0, len(CELLS), 6):
        cells = CELLS[k:k + 6]
        cells += ["0"] * (6 - len(cells))
        rows.append([str(k)] + cells)
    body = "\r\n".join(",".join(r) for r in rows[:2]) + "\r\n\r\n  \n" + "\n".join(",".join(r) for r in rows[2:])
    path = tmp_path / "angles.csv"
    path.write_bytes(b"\xef\xbb\xbf" + (",".join(header) + "\r\n" + body).encode())  # BOM, CRLF, blank lines, no end
    with read_angles(path, robot, chunk_rows=2) as reader:
        chunks = list(reader)
    values = np.concatenate([np.column_stack([c.t_s, c.angles.reshape(len(c), -1)]) for c in chunks])
    expected = np.array([[float(x) for x in r] for r in rows])
    assert values.tobytes() == expected.tobytes()  # bit for bit (-0 too)
    assert np.concatenate([c.line for c in chunks]).tolist() == [2, 3, 6, 7][: len(rows)]


@pytest.mark.parametrize("cell, why", [("1e999", "is not a finite number"), ("0x10", "is not a number"),
                                       ("1_0", "is not a number"), ("+-1", "is not a number"),
                                       ("1.5e", "is not a number"), ("  ", "is empty; a number is expected"),
                                       ("inf", "is not a finite number"), ("١", "is not a number")])
def test_a_bad_cell_far_into_the_file_is_named(tmp_path, cell, why):
    robot = Robot(modules=1, d1_mm=25.0, d2_mm=25.0)
    lines = [",".join(angles_header(robot))] + [f"{k * 0.01:.2f},1,2,3,4,5,6" for k in range(3000)]
    lines[2500] = lines[2500].replace(",4,", f",{cell},")
    path = tmp_path / "bad.csv"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    with pytest.raises(CsvError) as e:
        list(read_angles(path, robot, chunk_rows=512))
    assert str(e.value) == f"{path}:2501: column 's1_roll_deg' (column 5): {cell.strip()!r} {why}"


def test_write_behind_raises_the_error_of_its_thread(tmp_path):
    class Failing(io.RawIOBase):
        def writable(self):
            return True

        def write(self, data):
            raise OSError(28, "No space left on device")

    behind = WriteBehind(Failing())
    behind.write(b"x" * 10)
    with pytest.raises(OSError, match="No space left"):
        behind.close()
    assert os.path.exists(tmp_path)  # nothing else touched
