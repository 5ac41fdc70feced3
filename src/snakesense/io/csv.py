"""CSV input and output of the command line (formats: docs/formats.md).

ANGLES.csv, read in chunks by ``read_angles``: a header line, then one row per frame.
Columns ``t_s`` and, for every sensor i = 0..n (sensor i on platform Pi), either the WT901
Euler angles ``si_roll_deg, si_pitch_deg, si_yaw_deg`` or, when those are absent, the unit
quaternion ``si_qw, si_qx, si_qy, si_qz``. Columns may come in any order; other columns are
ignored. Optional, for every sensor or none: ``si_age_ms``, the time from the arrival of the
sensor's latest sample to the row's time (milliseconds; written by ``simulate``, read by
``shape --interpolate``: docs/timing.md). Plain CSV: comma separated, no quoted fields; blank lines are skipped. Every cell
must hold a finite number and every row as many cells as the header; the first bad cell is
reported as ``FILE:LINE: column 'NAME' (column C): ...`` (LINE 1 is the header, C from 1).

SHAPE.csv, written by ``ShapeWriter``: columns ``shape_columns(robot)`` (the joint angles, the
poses, then each joint's residual twist). Lengths (mm) and angles (degrees) have exactly 6
decimals (rounded as printf's %.6f); ``t_s`` has up to 6 decimals (trailing zeros dropped, at
least one kept). With the chain estimator, its health columns follow (``chain_columns``). A live
run's recording adds a last ``status`` column (``frame_status``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, Iterator

import numpy as np

from .. import _core
from ..model import Robot, Shape

EULER_SUFFIXES = ("roll_deg", "pitch_deg", "yaw_deg")
QUATERNION_SUFFIXES = ("qw", "qx", "qy", "qz")
AGE_SUFFIX = "age_ms"
_SENSOR_SUFFIXES = EULER_SUFFIXES + QUATERNION_SUFFIXES + (AGE_SUFFIX,)


_BLOCK_BYTES = 1 << 22  # ANGLES.csv is read this much at a time


class CsvError(ValueError):
    """A CSV file is invalid; the message names the file and, where there is one, line and column."""


def euler_columns(robot: Robot) -> list[str]:
    """Names of the Euler angle columns s0_roll_deg .. sN_yaw_deg, in sensor order."""
    return [f"s{i}_{s}" for i in range(robot.sensor_count) for s in EULER_SUFFIXES]


def quaternion_columns(robot: Robot) -> list[str]:
    """Names of the quaternion columns s0_qw .. sN_qz, in sensor order."""
    return [f"s{i}_{s}" for i in range(robot.sensor_count) for s in QUATERNION_SUFFIXES]


def age_columns(robot: Robot) -> list[str]:
    """Names of the optional sample age columns s0_age_ms .. sN_age_ms, in sensor order."""
    return [f"s{i}_{AGE_SUFFIX}" for i in range(robot.sensor_count)]


def no_ages_message(path: str | Path, robot: Robot) -> str:
    """What to say of a file without the age columns that was to be interpolated (docs/timing.md)."""
    return (f"{path}: interpolating to the rows' times needs the sample ages, the columns s0_age_ms .. "
            f"s{robot.sensor_count - 1}_age_ms (written by simulate, convert and run --record: docs/timing.md); "
            f"this file has none")


def angles_header(robot: Robot, ages: bool = False) -> list[str]:
    """The ANGLES.csv header of a robot with Euler columns: t_s, s0_roll_deg, ..., sN_yaw_deg, then
    (``ages``) s0_age_ms .. sN_age_ms."""
    return ["t_s"] + euler_columns(robot) + (age_columns(robot) if ages else [])


def _sensor_index(column: str) -> int | None:
    """i for a column named si_<suffix> with a known sensor suffix, else None."""
    head, _, suffix = column.partition("_")
    if suffix in _SENSOR_SUFFIXES and len(head) > 1 and head[0] == "s" and head[1:].isdigit():
        return int(head[1:])
    return None


def _cell_problem(cell: str) -> str | None:
    """Why a cell is not a finite number like numpy reads it, or None."""
    if not cell.strip():
        return "is empty; a number is expected"
    try:
        value = float(cell)
    except ValueError:
        return "is not a number"
    if not cell.isascii() or "_" in cell:  # Python's float() takes these, numpy does not
        return "is not a number"
    if value != value or value in (float("inf"), float("-inf")):
        return "is not a finite number"
    return None


@dataclass(frozen=True)
class AnglesChunk:
    """Consecutive rows of an ANGLES.csv.

    t_s     (k,)            times in seconds
    angles  (k, n+1, 3)     roll, pitch, yaw degrees of sensors 0..n (kind "euler"), or
            (k, n+1, 4)     w, x, y, z (kind "quaternion"); C-contiguous float64
    line    (k,)            the 1-based line number of each row in the file
    age_ms  (k, n+1)        the si_age_ms columns, or None when the file has none
    """

    t_s: np.ndarray
    angles: np.ndarray
    line: np.ndarray
    age_ms: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.t_s)


class AnglesReader:
    """An ANGLES.csv opened for reading in chunks of up to ``chunk_rows`` rows.

    The header is checked on construction. Attributes: ``kind`` ("euler" or "quaternion"),
    ``columns`` (the columns used: t_s, the sensor columns in sensor order, then with ``ages`` the
    age columns when the file has them), ``has_ages`` (the file has the age columns),
    ``rows_total_estimate`` (from the file size; for progress bars). Iterating yields
    AnglesChunk objects; any bad cell raises CsvError. Use as a context manager or close().
    The file is read in blocks of 4 MB and parsed by the extension (snakesense/_csv.cpp,
    ``_core.parse_rows``), which names the first bad row or cell.
    With ``allow_cut``, a last line without its line end that is not a whole row (a file cut
    short: a copy cut off, a recording still being written) is left out and ``truncated`` is 1.
    """

    def __init__(self, path: str | Path, robot: Robot, chunk_rows: int = 20000, *, allow_cut: bool = False,
                 ages: bool = False):
        if chunk_rows < 1:
            raise ValueError(f"chunk_rows must be >= 1, got {chunk_rows}")
        self.path = str(path)
        self.robot = robot
        self.chunk_rows = int(chunk_rows)
        self.allow_cut = allow_cut
        self._want_ages = ages
        self.truncated = 0
        try:
            self._file: IO[bytes] = open(path, "rb")
        except FileNotFoundError:
            raise CsvError(f"{self.path}: angles file not found") from None
        except IsADirectoryError:
            raise CsvError(f"{self.path}: is a directory, not a CSV file") from None
        except OSError as e:
            raise CsvError(f"{self.path}: cannot read: {e.strerror or e}") from None
        try:
            self._read_header()
            self.rows_total_estimate = self._estimate_rows()
        except BaseException:
            self._file.close()
            raise
        self._started = False

    # ---- header ----

    def _error(self, line: int | None, message: str) -> CsvError:
        return CsvError(f"{self.path}:{line}: {message}" if line else f"{self.path}: {message}")

    def _read_header(self) -> None:
        data = self._file.read(_BLOCK_BYTES)
        if data.startswith(b"\xef\xbb\xbf"):  # a UTF-8 byte order mark
            data = data[3:]
        while True:  # the header line: up to the first line end (\n, \r\n or \r)
            end = min((k for k in (data.find(b"\n"), data.find(b"\r")) if k >= 0), default=-1)
            more = self._file.read(_BLOCK_BYTES) if end < 0 or end == len(data) - 1 else b""
            if not more:
                break
            data += more
        if end < 0:
            end = len(data)
        rest = end + (2 if data[end:end + 2] == b"\r\n" else 1)
        header_line = data[:end].decode("utf-8", errors="replace")
        self._data, self._start = data, min(rest, len(data))
        expected = ",".join(angles_header(self.robot)[:4]) + ",..."
        if not data:
            raise self._error(None, f"empty file; expected a header line such as '{expected}'")
        names = [name.strip().strip('"').strip() for name in header_line.split(",")]
        if not any(names):
            raise self._error(1, f"empty header line; expected a header such as '{expected}'")
        self.header = names
        index: dict[str, int] = {}
        for c, name in enumerate(names):
            if name and name in index:
                raise self._error(1, f"column '{name}' appears twice (columns {index[name] + 1} and {c + 1})")
            index.setdefault(name, c)

        sensors_in_file = {i for i in map(_sensor_index, names) if i is not None}
        need = self.robot.sensor_count
        if sensors_in_file and max(sensors_in_file) + 1 != need:
            top = max(sensors_in_file)
            raise self._error(1, f"the file has columns for {top + 1} sensors (s0..s{top}) but robot "
                                 f"'{self.robot.name}' with {self.robot.modules} modules needs "
                                 f"{need} sensors (s0..s{need - 1})")
        euler, quaternion = euler_columns(self.robot), quaternion_columns(self.robot)
        if "t_s" not in index:
            raise self._error(1, "missing column 't_s' (time in seconds)")
        if all(name in index for name in euler):
            self.kind, sensor_columns, width = "euler", euler, 3
        elif all(name in index for name in quaternion):
            self.kind, sensor_columns, width = "quaternion", quaternion, 4
        else:
            has_quaternion = any(name in index for name in quaternion)
            has_euler = any(name in index for name in euler)
            wanted = quaternion if has_quaternion and not has_euler else euler
            missing = next(name for name in wanted if name not in index)
            other = "" if wanted is quaternion else " (or the quaternion columns si_qw, si_qx, si_qy, si_qz of every sensor)"
            raise self._error(1, f"missing column '{missing}'{other}")
        ages = age_columns(self.robot)
        self.has_ages = all(name in index for name in ages)
        if not self.has_ages and any(name in index for name in ages):
            missing = next(name for name in ages if name not in index)
            raise self._error(1, f"missing column '{missing}' (the age columns si_age_ms come for every sensor or none)")
        self._ages = self.has_ages and self._want_ages  # read only when asked: shape without --interpolate skips them
        self.columns = ["t_s"] + sensor_columns + (ages if self._ages else [])
        self._usecols = [index[name] for name in self.columns]
        self._width = width
        self._cells = len(names)
        self._slots = [-1] * len(names)  # the column of a chunk's table each cell goes to, or -1
        for slot, c in enumerate(self._usecols):
            self._slots[c] = slot

    def _estimate_rows(self) -> int:
        size = os.path.getsize(self.path)
        with open(self.path, "rb") as f:
            sample = f.read(1 << 16)
        lines = sample.count(b"\n")
        if len(sample) == size:
            return max(0, lines - 1 + (0 if sample.endswith(b"\n") else 1))
        return max(0, round(size * lines / len(sample)) - 1)

    # ---- rows ----

    def __iter__(self) -> Iterator[AnglesChunk]:
        if self._started:
            raise RuntimeError("an AnglesReader can be iterated only once")
        self._started = True
        data, start, line, final = self._data, self._start, 2, False
        self._data = b""
        b, width = self.robot.sensor_count, self._width
        while True:
            values = np.empty((self.chunk_rows, len(self.columns)))
            lines = np.empty(self.chunk_rows, dtype=np.int64)
            rows = 0
            while rows < self.chunk_rows:
                added, start, line, error = _core.parse_rows(data, start, final, self._cells, self._slots, values,
                                                             lines, rows, line)
                rows += added
                if error is not None:
                    if self.allow_cut and final and data.find(b"\n", start) < 0 and data.find(b"\r", start) < 0:
                        self.truncated = 1  # the file ends inside its last row: a cut, not a bad row
                        start = len(data)
                        break
                    self._raise(*error)
                if rows == self.chunk_rows or final:  # full, or the whole file parsed
                    break
                more = self._file.read(_BLOCK_BYTES)  # the parser stopped at the end of what was read
                data, start, final = data[start:] + more, 0, not more
            if rows:
                table = values[:rows]
                t_s = np.ascontiguousarray(table[:, 0])
                angles = np.ascontiguousarray(table[:, 1:1 + b * width]).reshape(rows, b, width)
                if self.kind == "quaternion":
                    self._check_norms(angles, lines[:rows])
                age_ms = np.ascontiguousarray(table[:, 1 + b * width:]) if self._ages else None
                yield AnglesChunk(t_s, angles, lines[:rows].copy(), age_ms)
            if final and start >= len(data):
                return

    def _raise(self, line: int, problem: str, cell: int, count: int, text: bytes) -> None:
        """CsvError for the first bad row or cell the parser found (_core.parse_rows)."""
        cells = self._cells
        if problem == "short":
            name = self.header[count] or "(unnamed)"
            raise self._error(line, f"column '{name}' (column {count + 1}): missing; the row has {count} cells, "
                                    f"the header {cells}")
        if problem == "long":
            raise self._error(line, f"the row has {count} cells, the header {cells}")
        why = {"empty": "is empty; a number is expected", "number": "is not a number",
               "finite": "is not a finite number"}[problem]
        raise self._error(line, f"column '{self.header[cell]}' (column {cell + 1}): "
                                f"{text.decode('utf-8', errors='replace').strip()!r} {why}")

    def _check_norms(self, wxyz: np.ndarray, line_numbers: np.ndarray) -> None:
        tolerance = _core.QUATERNION_NORM_TOLERANCE
        norm = np.sqrt(np.einsum("tsk,tsk->ts", wxyz, wxyz))
        bad = np.abs(norm - 1.0) > tolerance
        if bad.any():
            k, i = np.argwhere(bad)[0]
            raise self._error(int(line_numbers[k]), f"columns 's{i}_qw'..'s{i}_qz': quaternion of sensor {i} has "
                                                    f"norm {norm[k, i]:.6g}; a unit quaternion (norm 1 +- "
                                                    f"{tolerance}) is expected")

    # ---- file ----

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> "AnglesReader":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def read_angles(path: str | Path, robot: Robot, chunk_rows: int = 20000, *, allow_cut: bool = False,
                ages: bool = False) -> AnglesReader:
    """Open an ANGLES.csv for ``robot``: an iterable of AnglesChunk (see AnglesReader); ``ages``: with
    each chunk's age_ms when the file has the age columns."""
    return AnglesReader(path, robot, chunk_rows, allow_cut=allow_cut, ages=ages)


# ---- SHAPE.csv ----

def shape_columns(robot: Robot, twist: bool = True) -> list[str]:
    """The SHAPE.csv header: t_s, j1_x_deg, j1_y_deg, ..., then x,y,z mm and roll,pitch,yaw deg of P1..Pn and G,
    then (``twist``) j1_twist_deg .. jN_twist_deg. Readers need only the columns of ``twist=False``
    (files written before the twist columns were added have only those)."""
    names = ["t_s"]
    names += [f"j{j}_{axis}_deg" for j in range(1, robot.modules + 1) for axis in "xy"]
    bodies = [f"p{j}" for j in range(1, robot.modules + 1)] + ["g"]
    pose = ("x_mm", "y_mm", "z_mm", "roll_deg", "pitch_deg", "yaw_deg")
    names += [f"{body}_{p}" for body in bodies for p in pose]
    if twist:  # appended, so that a reader of the columns before them by position keeps working
        names += [f"j{j}_twist_deg" for j in range(1, robot.modules + 1)]
    return names


def shape_table(t_s: np.ndarray, shape: Shape) -> np.ndarray:
    """The SHAPE.csv rows of a batch Shape as a (T, columns) float64 array (columns ``shape_columns``)."""
    t_s = np.asarray(t_s, dtype=np.float64)
    frames, n = len(t_s), shape.modules
    if shape.frames != frames:
        raise ValueError(f"t_s has {frames} values but the shape {shape.frames} frames")
    table = np.empty((frames, 1 + 2 * n + 6 * (n + 1) + n))
    table[:, 0] = t_s
    table[:, 1 : 1 + 2 * n] = shape.joint_deg.reshape(frames, 2 * n)
    poses = table[:, 1 + 2 * n : 1 + 2 * n + 6 * (n + 1)].reshape(frames, n + 1, 6)
    poses[:, :, :3] = shape.xyz_mm
    poses[:, :, 3:] = shape.rpy_deg
    table[:, 1 + 2 * n + 6 * (n + 1) :] = shape.twist_deg.reshape(frames, n)
    return table


def shape_columns_of(t_s: np.ndarray, shape: Shape) -> list[np.ndarray]:
    """The columns of ``shape_table`` as 1-D views (of t_s and of the Shape's buffer, strided), in its order."""
    t_s = np.asarray(t_s, dtype=np.float64)
    if shape.frames != len(t_s):
        raise ValueError(f"t_s has {len(t_s)} values but the shape {shape.frames} frames")
    n = shape.modules
    joint, xyz, rpy, twist = shape.joint_deg, shape.xyz_mm, shape.rpy_deg, shape.twist_deg
    columns = [t_s] + [joint[:, j, a] for j in range(n) for a in range(2)]
    for b in range(n + 1):
        columns += [xyz[:, b, 0], xyz[:, b, 1], xyz[:, b, 2], rpy[:, b, 0], rpy[:, b, 1], rpy[:, b, 2]]
    return columns + [twist[:, j] for j in range(n)]


# ---- the chain estimator's health columns of SHAPE.csv ----

def chain_columns(robot: Robot) -> list[str]:
    """The chain estimator's health columns of SHAPE.csv (docs/formats.md), after ``shape_columns``:
    chain_iterations, chain_converged, chain_at_limit, j1_unobservable .. jN_unobservable (integers),
    chain_cost, s0_heading_residual_deg .. sN_heading_residual_deg (6 decimals; empty for a sensor left
    out), chain_distrusted (the distrusted sensors' platforms joined by +, ``P3+P7``, or empty)."""
    n, b = robot.modules, robot.sensor_count
    return (["chain_iterations", "chain_converged", "chain_at_limit"] + [f"j{j}_unobservable" for j in range(1, n + 1)]
            + ["chain_cost"] + [f"s{i}_heading_residual_deg" for i in range(b)] + ["chain_distrusted"])


def platform_list(flags: np.ndarray) -> str:
    """``P3+P7`` for flags set at platforms 3 and 7 (the grammar of ``frame_status``), "" for none."""
    return "+".join(f"P{i}" for i in np.flatnonzero(flags))


def chain_cells(health: Any) -> list[bytes]:
    """The chain columns of T frames as CSV text, one cell group per row (no line ends; ``chain_columns``).

    health: the frames' ChainHealth (snakesense.estimators.chain): iterations, converged,
    at_limit_count (T,), unobservable (T, n), cost (T,), heading_residual_deg (T, n+1), distrusted (T, n+1).
    """
    frames = len(health.cost)
    flags = np.column_stack([health.iterations, health.converged, health.at_limit_count, health.unobservable])
    figures = np.column_stack([health.cost, health.heading_residual_deg])
    ints = _core.format_rows(np.ascontiguousarray(flags, dtype=np.float64), 0, False).split(b"\n")
    text = _core.format_rows(np.ascontiguousarray(figures), 6, False)
    if b"nan" in text:  # a sensor left out (missing or stale): no residual
        text = text.replace(b"-nan", b"").replace(b"nan", b"")
    reals = text.split(b"\n")
    distrusted = np.asarray(health.distrusted)
    lists = [b""] * frames
    for k in np.flatnonzero(distrusted.any(axis=1)):
        lists[k] = platform_list(distrusted[k]).encode()
    return [ints[k] + b"," + reals[k] + b"," + lists[k] for k in range(frames)]


# ---- the status column of a live run's recording ----

STATUS_COLUMN = "status"
STATUS_OK = "ok"


def frame_status(states: tuple[str, ...] | list[str]) -> str:
    """The ``status`` cell of a recorded frame (docs/formats.md): ``ok`` when every sensor is fresh,
    else ``degraded:`` and the platforms whose sensors are not, joined by ``+`` in platform order
    (``degraded:P3+P7``; a comma would end the cell, the file has no quoted fields)."""
    bad = [f"P{i}" for i, state in enumerate(states) if state != "ok"]
    return "degraded:" + "+".join(bad) if bad else STATUS_OK


def format_csv_rows_with_text(values: np.ndarray, texts: list[bytes], trim_first_column: bool = False) -> bytes:
    """``format_csv_rows`` of ``values`` with one more, last cell per row: ``texts`` (no commas, no line ends)."""
    if len(texts) != len(values):
        raise ValueError(f"{len(values)} rows but {len(texts)} texts")
    lines = format_csv_rows(values, trim_first_column).split(b"\n")
    return b"".join(line + b"," + text + b"\n" for line, text in zip(lines, texts))


def format_csv_rows(values: np.ndarray, trim_first_column: bool = False, decimals: int = 6) -> bytes:
    """CSV text of a (rows, columns) float array, every value fixed with 6 decimals.

    Correctly rounded (as printf's %.6f; the extension's formatter, snakesense/_csv.cpp), except
    that -0.000000 is written as 0.000000. With ``trim_first_column`` the first column drops trailing zero
    decimals (keeping one).
    """
    values = np.ascontiguousarray(values, dtype=np.float64)
    if values.ndim != 2:
        raise ValueError(f"values must be 2-D (rows, columns), got shape {values.shape}")
    return _core.format_rows(values, decimals, trim_first_column)


class ShapeWriter:
    """Writes SHAPE.csv rows to a binary file: the header on construction, then ``write`` batches.
    With ``chain``, the chain estimator's health columns too (``chain_columns``). ``threads``: the
    formatter's (0: all cores). To a snakesense.io.atomic.WriteBehind file the text goes in the
    formatter's own buffers, written by its thread while the next batch is formatted."""

    def __init__(self, file: IO[bytes], robot: Robot, chain: bool = False, threads: int = 1):
        self.file = file
        self.robot = robot
        self.chain = chain
        self.threads = threads  # formatting threads (0: all cores); the text is the same
        self.rows = 0
        # two formatters in turn: one's text may still be being written (a WriteBehind file) while
        # the other formats the next batch; _written[k]: set once formatter k's text is written
        self._formatters = (_core.CsvFormatter(), _core.CsvFormatter())
        self._written: list[Any] = [None, None]
        self._turn = 0
        file.write((",".join(shape_columns(robot) + (chain_columns(robot) if chain else [])) + "\n").encode())

    def write(self, t_s: np.ndarray, shape: Shape, health: Any = None) -> None:
        """Append the rows of a batch Shape (from robot.shape on T frames) with their times t_s (T,), and
        for a chain writer the frames' ChainHealth."""
        if shape.modules != self.robot.modules:
            raise ValueError(f"shape has {shape.modules} modules, the writer's robot {self.robot.modules}")
        if self.chain != (health is not None):
            raise ValueError("a chain writer needs the frames' health, another writer none")
        if health is None:
            k = self._turn
            self._turn = 1 - k
            if self._written[k] is not None:
                self._written[k].wait()  # its buffers are free again
            # straight from the Shape's buffer, column by column (no table in between); the text is
            # valid until the formatter's next call
            parts = self._formatters[k].format_columns(shape_columns_of(t_s, shape), 6, True, self.threads)
            write_views = getattr(self.file, "write_views", None)  # a WriteBehind
            if write_views is not None:
                self._written[k] = write_views(parts)
            else:
                for part in parts:
                    self.file.write(part)
        else:
            table = shape_table(t_s, shape)
            self.file.write(format_csv_rows_with_text(table, chain_cells(health), trim_first_column=True))
        self.rows += len(t_s)
