"""The run's recording: DIR/angles.csv and DIR/shape.csv written as the pipeline goes (docs/formats.md),
each with a last ``status`` column: ``ok`` or ``degraded:P3+P7`` (the platforms whose sensors were stale);
with the chain estimator shape.csv has its health columns before ``status``."""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..io.csv import (STATUS_COLUMN, angles_header, chain_cells, chain_columns, format_csv_rows_with_text, frame_status,
                      shape_columns)
from ..estimators import ChainHealth
from ..model import Robot

if TYPE_CHECKING:  # annotations only: the pipeline imports this module
    from .pipeline import Result

RECORD_FLUSH_S = 0.5  # a recording's rows reach the files at least this often


class Recorder:
    """Writes DIR/angles.csv and DIR/shape.csv (docs/formats.md) as the run goes.

    Rows are buffered and written whole, at least every RECORD_FLUSH_S seconds, with one
    unbuffered write per file: a run stopped in any way leaves files whose every row is
    complete (a kill loses at most the last flush period); ``close`` writes the rest and
    fsyncs. Frames with a missing sensor (never heard: no angles) are not recorded, stale
    sensors are (their last angles, like ``snakesense convert``), and the row's ``status``
    names them (``io.csv.frame_status``). shape.csv has SHAPE.csv's columns (with the twist
    of every joint, and with ``chain`` the chain estimator's health columns: each Result's health).
    The files must not exist yet (FileExistsError).
    """

    def __init__(self, robot: Robot, directory: str | Path, flush_s: float = RECORD_FLUSH_S, rows: int = 256,
                 chain: bool = False):
        self.robot = robot
        self.directory = Path(directory)
        self.flush_s = flush_s
        self.rows = 0               # rows written or buffered
        self.skipped_missing = 0    # frames not recorded: a sensor never heard
        n, b = robot.modules, robot.sensor_count
        self._angles = np.empty((rows, 1 + 4 * b))  # t_s, the angles, the ages
        self._shape = np.empty((rows, 1 + 2 * n + 6 * b + n))
        self._poses = self._shape[:, 1 + 2 * n:1 + 2 * n + 6 * b].reshape(rows, b, 6)
        self._twist = self._shape[:, 1 + 2 * n + 6 * b:]
        self._status: list[bytes] = [b""] * rows
        self._health = ChainHealth(robot.modules, rows) if chain else None  # the buffered rows' health
        self._status_text: dict[tuple[str, ...], bytes] = {}  # sensor states -> status cell
        self._k = 0
        self._last_flush = time.monotonic()
        self.directory.mkdir(parents=True, exist_ok=True)
        paths = (self.directory / "angles.csv", self.directory / "shape.csv")
        for p in paths:
            if p.exists():
                raise FileExistsError(17, "a recording is already there (choose another directory)", str(p))
        self._files: list[Any] = []
        try:
            shape_header = shape_columns(robot) + (chain_columns(robot) if chain else [])
            for p, header in zip(paths, (angles_header(robot, ages=True), shape_header)):
                header = header + [STATUS_COLUMN]
                f = open(p, "xb", buffering=0)
                self._files.append(f)
                _write_all(f, (",".join(header) + "\n").encode())
        except BaseException:
            self._close_files()
            raise
        self.paths = paths

    def on_result(self, result: Result) -> None:
        frame, shape = result.frame, result.shape
        if "missing" in frame.state:
            self.skipped_missing += 1
            return
        k, n = self._k, self.robot.modules
        a = self._angles[k]
        a[0] = frame.t_s
        a[1:1 + 3 * (n + 1)] = frame.euler_deg.reshape(-1)
        a[1 + 3 * (n + 1):] = frame.age_ms
        s = self._shape[k]
        s[0] = frame.t_s
        s[1:1 + 2 * n] = shape.joint_deg.reshape(-1)
        self._poses[k, :, :3] = shape.xyz_mm
        self._poses[k, :, 3:] = shape.rpy_deg
        self._twist[k] = shape.twist_deg
        if self._health is not None:
            for name in ChainHealth.FIELDS:
                getattr(self._health, name)[k] = getattr(result.health, name)
        status = self._status_text.get(frame.state)
        if status is None:
            status = self._status_text[frame.state] = frame_status(frame.state).encode()
        self._status[k] = status
        self._k = k + 1
        self.rows += 1
        if self._k == len(self._angles) or time.monotonic() - self._last_flush >= self.flush_s:
            self.flush()

    def flush(self) -> None:
        """Write the buffered rows (whole rows, one write per file)."""
        k = self._k
        if k and self._files:
            status = self._status[:k]
            _write_all(self._files[0], format_csv_rows_with_text(self._angles[:k], status, trim_first_column=True))
            if self._health is not None:  # the health cells, then status
                cells = chain_cells(_Rows(self._health, k))
                status = [c + b"," + s for c, s in zip(cells, status)]
            _write_all(self._files[1], format_csv_rows_with_text(self._shape[:k], status, trim_first_column=True))
        self._k = 0
        self._last_flush = time.monotonic()

    def close(self) -> None:
        if not self._files:
            return
        try:
            self.flush()
            for f in self._files:
                os.fsync(f.fileno())
        finally:
            self._close_files()

    def _close_files(self) -> None:
        for f in self._files:
            f.close()
        self._files = []


class _Rows:
    """The first k frames of a batch ChainHealth (views)."""

    def __init__(self, health: ChainHealth, k: int):
        for name in ChainHealth.FIELDS:
            setattr(self, name, getattr(health, name)[:k])


def _write_all(f: Any, data: bytes) -> None:
    view = memoryview(data)
    while view:
        written = f.write(view)
        view = view[written:]


def new_recording_dir(root: str | Path) -> Path:
    """A fresh directory name root/rec-YYYYmmdd-HHMMSS (with -2, -3 ... if taken)."""
    root = Path(root)
    base = root / time.strftime("rec-%Y%m%d-%H%M%S")
    path, k = base, 1
    while path.exists():
        k += 1
        path = base.with_name(f"{base.name}-{k}")
    return path
