"""An estimator over a whole file: angles in (ANGLES.csv or .parquet), the shape out (SHAPE.csv, .parquet
or .mcap by the output's suffix), streamed chunk by chunk (``snakesense shape``; formats: docs/formats.md).
The chain estimator runs the rows in order, each warm-started from the one before, across chunks, and
adds its health columns."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Callable, Iterator

import numpy as np

from ..io.atomic import WriteBehind, atomic_output
from ..io.csv import AnglesChunk, CsvError, ShapeWriter, no_ages_message, read_angles
from ..io.mcap import MCAP_SUFFIX
from ..io.parquet import PARQUET_SUFFIX
from ..model import Robot, Shape
from ..model.resample import SampleAligner
from . import make_estimator


@dataclass
class ShapeStats:
    """What ``run_shape`` saw: counts, ranges and time spent (seconds) per stage."""

    rows: int = 0
    seconds: float = 0.0
    t_first_s: float = float("nan")
    t_last_s: float = float("nan")
    g_min_mm: np.ndarray = field(default_factory=lambda: np.full(3, np.inf))
    g_max_mm: np.ndarray = field(default_factory=lambda: np.full(3, -np.inf))
    max_abs_joint_deg: np.ndarray = field(default_factory=lambda: np.zeros(2))  # theta_x, theta_y
    max_twist_deg: float = 0.0  # signed value of the largest |twist|
    max_twist_joint: int = 0
    max_twist_t_s: float = float("nan")
    read_s: float = 0.0
    compute_s: float = 0.0
    write_s: float = 0.0
    estimator: str = "direct"
    # the chain estimator's health over the file (0 for direct): rows with a distrusted sensor, rows
    # not converged in max_iterations, rows with a heading-unobservable joint, iterations in all
    distrusted_rows: int = 0
    unconverged_rows: int = 0
    unobservable_rows: int = 0
    iterations: int = 0

    def add(self, t_s: np.ndarray, shape: Shape) -> None:
        if self.rows == 0:
            self.t_first_s = float(t_s[0])
        self.t_last_s = float(t_s[-1])
        self.rows += len(t_s)
        # reductions of 1-D views, a tenth of the cost of numpy's reductions over strided axes
        g = [shape.xyz_mm[:, -1, c] for c in range(3)]
        self.g_min_mm = np.minimum(self.g_min_mm, [v.min() for v in g])
        self.g_max_mm = np.maximum(self.g_max_mm, [v.max() for v in g])
        joint = shape.joint_deg.reshape(-1)  # max |x| as max(max x, -min x): no temporary array
        self.max_abs_joint_deg = np.maximum(self.max_abs_joint_deg,
                                            [max(joint[a::2].max(), -joint[a::2].min()) for a in range(2)])
        twist = shape.twist_deg.reshape(-1)
        hi, lo = int(np.argmax(twist)), int(np.argmin(twist))
        up, down = twist[hi], -twist[lo]
        flat = hi if up > down else lo if down > up else min(hi, lo)  # the first largest |twist|
        k, j = divmod(flat, shape.twist_deg.shape[1])
        if abs(shape.twist_deg[k, j]) > abs(self.max_twist_deg) or self.max_twist_joint == 0:
            self.max_twist_deg = float(shape.twist_deg[k, j])
            self.max_twist_joint = int(j) + 1
            self.max_twist_t_s = float(t_s[k])

    def add_health(self, health: Any) -> None:
        self.distrusted_rows += int(np.asarray(health.distrusted).any(axis=1).sum())
        self.unconverged_rows += int((~np.asarray(health.converged)).sum())
        self.unobservable_rows += int(np.asarray(health.unobservable).any(axis=1).sum())
        self.iterations += int(np.sum(health.iterations))


SHAPE_SUFFIXES = (".csv", PARQUET_SUFFIX, MCAP_SUFFIX)


def open_angles(path: str | Path, robot: Robot, chunk_rows: int = 20000, ages: bool = False) -> Any:
    """An angles file in chunks by its suffix: .parquet (io.parquet) or ANGLES.csv (io.csv); ``ages``:
    with the age columns, when the file has them."""
    if Path(path).suffix.lower() == PARQUET_SUFFIX:
        from ..io.parquet import read_angles_parquet

        return read_angles_parquet(path, robot, chunk_rows, ages)
    return read_angles(path, robot, chunk_rows, ages=ages)


class _ShapeOutput:
    """The shape output by suffix: write(t_s, shape, angles) per chunk, close() before the rename."""

    def __init__(self, path: str | Path, out: IO[bytes], robot: Robot, kind: str, chain: bool = False,
                 threads: int = 1):
        suffix = Path(path).suffix.lower()
        self.kind = kind
        if suffix == PARQUET_SUFFIX:
            from ..io.parquet import ShapeParquetWriter

            self.writer: Any = ShapeParquetWriter(out, robot, chain=chain)
        elif suffix == MCAP_SUFFIX:
            from ..io.mcap import McapLog

            self.writer = McapLog(robot, out)
        else:
            self.writer = ShapeWriter(out, robot, chain=chain, threads=threads)

    def write(self, t_s: np.ndarray, shape: Shape, angles: np.ndarray, health: Any = None) -> None:
        if hasattr(self.writer, "write_table"):  # MCAP: the angles as samples, the shape as frames and /tf
            self.writer.write_table(t_s, angles, shape, self.kind, health)
        else:
            self.writer.write(t_s, shape, health)

    def close(self) -> None:
        if hasattr(self.writer, "close"):
            self.writer.close()


def shape_writer(path: str | Path, out: IO[bytes], robot: Robot, kind: str = "euler",
                 chain: bool = False, threads: int = 1) -> _ShapeOutput:
    """The writer of SHAPE rows for ``path``'s suffix (.csv, .parquet, .mcap) into the open file ``out``
    (``chain``: with the chain estimator's health: the columns of SHAPE.csv in CSV and Parquet, the
    frame document's fields in MCAP)."""
    return _ShapeOutput(path, out, robot, kind, chain, threads)


@dataclass(frozen=True)
class _AlignedChunk(AnglesChunk):
    """An AnglesChunk (its angles as read) and every sensor's orientation at the rows' times."""

    wxyz: np.ndarray | None = None


def aligned_chunks(reader: Any, robot: Robot, latency_ms: float = 0.0) -> Iterator[_AlignedChunk]:
    """The chunks of an angles reader opened with ``ages=True`` -> _AlignedChunks: the same rows, in
    order, each sensor's orientation interpolated to the row's time (model.resample; a row is given
    once the samples after it are read). A file without the age columns is refused here, at once;
    rows out of time order when they are read (CsvError naming the line)."""
    if not getattr(reader, "has_ages", False):
        raise CsvError(no_ages_message(reader.path, robot))
    return _aligned(reader, robot.sensor_count, latency_ms)


def _aligned(reader: Any, sensor_count: int, latency_ms: float) -> Iterator[_AlignedChunk]:
    aligner = SampleAligner(sensor_count, latency_ms=latency_ms)
    held: list[AnglesChunk] = []  # rows read, not given yet, in order

    def give(batches: Any) -> Any:
        for t_s, wxyz, _ in batches:
            m = len(t_s)
            rows = _concatenate_chunks(held)
            held[:] = [AnglesChunk(rows.t_s[m:], rows.angles[m:], rows.line[m:], rows.age_ms[m:])] if len(rows) > m \
                else []
            yield _AlignedChunk(t_s, rows.angles[:m], rows.line[:m], rows.age_ms[:m], np.ascontiguousarray(wxyz))

    last_t = -np.inf
    for chunk in reader:
        t = np.concatenate([[last_t], chunk.t_s])
        back = np.flatnonzero(np.diff(t) <= 0)
        if back.size:
            k = int(back[0])
            raise CsvError(f"{reader.path}:{chunk.line[k]}: t_s {t[k + 1]:g} does not come after the row before "
                           f"({t[k]:g}): interpolating needs rows in time order")
        if len(chunk):
            last_t = float(chunk.t_s[-1])
        held.append(chunk)
        yield from give(aligner.push(chunk.t_s, chunk.angles, reader.kind, chunk.age_ms))
    yield from give(aligner.flush())


def _concatenate_chunks(chunks: list[AnglesChunk]) -> AnglesChunk:
    if len(chunks) == 1:
        return chunks[0]
    return AnglesChunk(*(np.concatenate([getattr(c, name) for c in chunks]) for name in ("t_s", "angles", "line", "age_ms")))


def run_shape(robot: Robot, angles_path: str | Path, output_path: str | Path, threads: int = 0,
              progress: Callable[[str, int, int | None], None] | None = None, chunk_rows: int = 8192,
              estimator: str = "direct", options: dict[str, Any] | None = None, interpolate: bool = False,
              latency_ms: float = 0.0) -> ShapeStats:
    """Stream ANGLES.csv through the estimator (ESTIMATORS; ``options`` its keyword arguments) into
    SHAPE.csv (written atomically), chunk by chunk. With ``interpolate`` every sensor's orientation is
    interpolated to the row's time from its samples before and after (the file's si_age_ms columns,
    ``latency_ms`` from measurement to arrival: docs/timing.md); the shape's rows and times are the same.

    progress(stage, done, total) is called after each chunk: stage "rows", rows done of the
    reader's estimate of the total (None when it has none; the estimate may be low).
    """
    report = progress if progress is not None else (lambda stage, done, total: None)
    if Path(output_path).resolve() == Path(angles_path).resolve():
        raise ValueError(f"{output_path}: the output would overwrite the input")
    est = make_estimator(estimator, robot, **(options or {}))
    stats = ShapeStats(estimator=est.name)
    start = time.perf_counter()
    # Three things at once: a thread parses the next chunk (ahead), this one computes and formats
    # (the C core and the formatter on `threads`), a thread writes the text before (write-behind).
    with open_angles(angles_path, robot, chunk_rows, ages=interpolate) as reader:
        source = aligned_chunks(reader, robot, latency_ms) if interpolate else reader
        return _run_shape(robot, reader, source, angles_path, output_path, est, stats, start, report, threads)


def _run_shape(robot: Robot, reader: Any, source: Any, angles_path: str | Path, output_path: str | Path, est: Any,
               stats: ShapeStats, start: float, report: Callable[[str, int, int | None], None],
               threads: int) -> ShapeStats:
    with atomic_output(output_path) as out, _Ahead(source) as chunks, WriteBehind(out) as behind:
        report("rows", 0, reader.rows_total_estimate)
        writer = shape_writer(output_path, behind if _csv_output(output_path) else out, robot, reader.kind,
                              chain=est.health is not None, threads=threads)
        buffer: Shape | None = None  # reused from chunk to chunk (the writers are done with it on return)
        while True:
            t0 = time.perf_counter()
            chunk = chunks.next()
            t1 = time.perf_counter()
            stats.read_s += t1 - t0
            if chunk is None:
                break
            reuse = buffer if buffer is not None and buffer.frames == len(chunk) else None
            try:
                wxyz = getattr(chunk, "wxyz", None)  # interpolated to the rows' times (aligned_chunks)
                shape, health = est.estimate_batch(chunk.angles if wxyz is None else wxyz,
                                                   reader.kind if wxyz is None else "quaternion",
                                                   threads=threads, out=reuse)
            except ValueError as e:  # the reader checks cells; anything left is named by row here
                raise CsvError(f"{angles_path}:{chunk.line[0]}-{chunk.line[-1]}: {e}") from None
            buffer = shape
            stats.add(chunk.t_s, shape)
            if health is not None:
                stats.add_health(health)
            t2 = time.perf_counter()
            stats.compute_s += t2 - t1
            writer.write(chunk.t_s, shape, chunk.angles, health)
            stats.write_s += time.perf_counter() - t2
            report("rows", stats.rows, reader.rows_total_estimate)
        t0 = time.perf_counter()
        writer.close()
    stats.write_s += time.perf_counter() - t0  # the write-behind's rest, flush, fsync and rename
    stats.seconds = time.perf_counter() - start
    return stats


def _csv_output(path: str | Path) -> bool:
    return Path(path).suffix.lower() not in (PARQUET_SUFFIX, MCAP_SUFFIX)


class _Ahead:
    """The items of an iterable, made one ahead by a thread of their own (the CSV parser releases the
    GIL, so that the next chunk is parsed while the last is computed). ``next()`` gives the next item or
    None at the end, and re-raises the thread's error. ``close()`` (or leaving the with) stops it."""

    def __init__(self, iterable: Any):
        import queue
        import threading

        self._items = iter(iterable)
        self._queue: Any = queue.Queue(1)
        self._stop = threading.Event()
        self._done = False
        self._thread = threading.Thread(target=self._run, name="snakesense-read-ahead", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        import queue

        try:
            for item in self._items:
                while not self._stop.is_set():
                    try:
                        self._queue.put((item, None), timeout=0.1)
                        break
                    except queue.Full:
                        continue
                if self._stop.is_set():
                    return
            result: tuple = (None, None)
        except BaseException as e:  # noqa: BLE001 - re-raised in next()
            result = (None, e)
        while not self._stop.is_set():
            try:
                self._queue.put(result, timeout=0.1)
                return
            except queue.Full:
                continue

    def next(self) -> Any:
        if self._done:
            return None
        item, error = self._queue.get()
        if error is not None:
            self._done = True
            raise error
        if item is None:
            self._done = True
        return item

    def close(self) -> None:
        self._stop.set()
        self._thread.join()

    def __enter__(self) -> "_Ahead":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
