"""The run's recording: DIR/angles.csv and DIR/shape.csv written as the pipeline goes (docs/formats.md),
each with a last ``status`` column: ``ok`` or ``degraded:P3+P7`` (the platforms whose sensors were stale);
with the chain estimator shape.csv has its health columns before ``status``."""

from __future__ import annotations

import os
import threading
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


class _Buffer:
    """Rows of both files not written yet (one of the Recorder's two)."""

    def __init__(self, robot: Robot, rows: int, chain: bool):
        n, b = robot.modules, robot.sensor_count
        self.angles = np.empty((rows, 1 + 4 * b))  # t_s, the angles, the ages
        self.shape = np.empty((rows, 1 + 2 * n + 6 * b + n))
        self.poses = self.shape[:, 1 + 2 * n:1 + 2 * n + 6 * b].reshape(rows, b, 6)
        self.twist = self.shape[:, 1 + 2 * n + 6 * b:]
        self.status: list[bytes] = [b""] * rows
        self.health = ChainHealth(robot.modules, rows) if chain else None  # the buffered rows' health


class Recorder:
    """Writes DIR/angles.csv and DIR/shape.csv (docs/formats.md) as the run goes.

    Rows are buffered and written whole, at least every RECORD_FLUSH_S seconds, with one
    unbuffered write per file: a run stopped in any way leaves files whose every row is
    complete (a kill loses at most the rows of the last flush period and of the one being
    written); ``close`` writes the rest and fsyncs. The rows are formatted and written by a
    thread of the recorder's own from the other of two buffers, so that the frame in whose
    cycle a flush falls is not held up by it (the pipeline hands its result to the server
    first, and the server's thread needs the interpreter to send it); ``flush`` waits until
    everything buffered is written. An error of the writing (a full disk) is raised by the
    next ``on_result``, ``flush`` or ``close``. Frames with a missing sensor (never heard: no
    angles) are not recorded, stale sensors are (their last angles, like ``snakesense
    convert``), and the row's ``status`` names them (``io.csv.frame_status``). shape.csv has
    SHAPE.csv's columns (with the twist of every joint, and with ``chain`` the chain estimator's
    health columns: each Result's health). The files must not exist yet (FileExistsError).
    """

    def __init__(self, robot: Robot, directory: str | Path, flush_s: float = RECORD_FLUSH_S, rows: int = 256,
                 chain: bool = False):
        self.robot = robot
        self.directory = Path(directory)
        self.flush_s = flush_s
        self.rows = 0               # rows written or buffered
        self.skipped_missing = 0    # frames not recorded: a sensor never heard
        self._buffers = (_Buffer(robot, rows, chain), _Buffer(robot, rows, chain))
        self._active = 0            # the buffer on_result fills; the writer writes the other
        self._status_text: dict[tuple[str, ...], bytes] = {}  # sensor states -> status cell
        self._k = 0
        self._last_flush = time.monotonic()
        self._lock = threading.Condition()
        self._job: tuple[int, int] | None = None  # (buffer, rows) given to the writer, until written
        self._error: BaseException | None = None  # the writer's, raised in the caller's thread
        self._stopping = False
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
        self._writer = threading.Thread(target=self._write_loop, name="snakesense-recorder", daemon=True)
        self._writer.start()

    def on_result(self, result: Result) -> None:
        frame, shape = result.frame, result.shape
        if "missing" in frame.state:
            self.skipped_missing += 1
            return
        buf, k, n = self._buffers[self._active], self._k, self.robot.modules
        a = buf.angles[k]
        a[0] = frame.t_s
        a[1:1 + 3 * (n + 1)] = frame.euler_deg.reshape(-1)
        a[1 + 3 * (n + 1):] = frame.age_ms
        s = buf.shape[k]
        s[0] = frame.t_s
        s[1:1 + 2 * n] = shape.joint_deg.reshape(-1)
        buf.poses[k, :, :3] = shape.xyz_mm
        buf.poses[k, :, 3:] = shape.rpy_deg
        buf.twist[k] = shape.twist_deg
        if buf.health is not None:
            for name in ChainHealth.FIELDS:
                getattr(buf.health, name)[k] = getattr(result.health, name)
        status = self._status_text.get(frame.state)
        if status is None:
            status = self._status_text[frame.state] = frame_status(frame.state).encode()
        buf.status[k] = status
        self._k = k + 1
        self.rows += 1
        if self._k == len(buf.angles) or time.monotonic() - self._last_flush >= self.flush_s:
            self._hand_over()

    def _hand_over(self) -> None:
        """Give the buffered rows to the writer (after it has written the ones before) and fill the other buffer."""
        with self._lock:
            while self._job is not None and self._error is None:
                self._lock.wait()
            self._raise_error()
            if self._k:
                self._job = (self._active, self._k)
                self._lock.notify_all()
                self._active ^= 1
        self._k = 0
        self._last_flush = time.monotonic()

    def flush(self) -> None:
        """Write the buffered rows (whole rows, one write per file) and wait until they are written."""
        if not self._files:
            return
        self._hand_over()
        with self._lock:
            while self._job is not None and self._error is None:
                self._lock.wait()
            self._raise_error()

    def _raise_error(self) -> None:
        if self._error is not None:
            error, self._error = self._error, None
            raise error

    def _write_loop(self) -> None:
        while True:
            with self._lock:
                while self._job is None and not self._stopping:
                    self._lock.wait()
                if self._job is None:
                    return
                index, k = self._job
            try:
                self._write(self._buffers[index], k)
            except BaseException as e:  # noqa: BLE001 - raised in the recorder's caller (_raise_error)
                with self._lock:
                    self._error = e
            with self._lock:
                self._job = None
                self._lock.notify_all()

    def _write(self, buf: _Buffer, k: int) -> None:
        status = buf.status[:k]
        _write_all(self._files[0], format_csv_rows_with_text(buf.angles[:k], status, trim_first_column=True))
        if buf.health is not None:  # the health cells, then status
            cells = chain_cells(_Rows(buf.health, k))
            status = [c + b"," + s for c, s in zip(cells, status)]
        _write_all(self._files[1], format_csv_rows_with_text(buf.shape[:k], status, trim_first_column=True))

    def close(self) -> None:
        if not self._files:
            return
        try:
            self.flush()
            for f in self._files:
                os.fsync(f.fileno())
        finally:
            with self._lock:
                self._stopping = True
                self._lock.notify_all()
            self._writer.join()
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
