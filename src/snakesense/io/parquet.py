"""Parquet and Arrow tables: ANGLES and SHAPE with the columns of the CSVs (docs/formats.md), every column
float64, ``t_s`` first. For pandas, polars, DuckDB and friends; through pyarrow.

    shape_to_arrow(t_s, shape)             a batch Shape -> pyarrow.Table (SHAPE columns)
    angles_to_arrow(robot, t_s, euler)     sensor angles -> pyarrow.Table (ANGLES columns)
    angles_from_arrow(table, robot)        a table (pyarrow, or anything pyarrow.table() takes: a pandas
                                           or polars frame, a dict of columns) -> t_s, angles, kind
    read_angles_parquet(path, robot)       an angles file in chunks (the AnglesReader interface)
    ShapeParquetWriter(file, robot)        SHAPE rows written batch by batch (chain=True: with the chain
                                           estimator's health columns); AnglesParquetWriter likewise
"""

from __future__ import annotations

from pathlib import Path
from typing import IO, Any, Iterator

import numpy as np

from ..model import Robot, Shape
from .csv import (AnglesChunk, CsvError, age_columns, angles_header, chain_columns, euler_columns, platform_list,
                  quaternion_columns, shape_columns, shape_table)

PARQUET_SUFFIX = ".parquet"


def _table(columns: list[str], values: np.ndarray) -> Any:
    import pyarrow as pa

    values = np.asarray(values, dtype=np.float64)
    return pa.Table.from_arrays([pa.array(values[:, k]) for k in range(values.shape[1])], names=columns)


def shape_to_arrow(t_s: np.ndarray, shape: Shape, health: Any = None) -> Any:
    """The SHAPE table of a batch Shape (robot.shape on T frames) at times t_s (T,), as a pyarrow.Table; with
    ``health`` (the chain estimator's ChainHealth of the frames) its columns too, as ShapeParquetWriter."""
    import pyarrow as pa

    schema = shape_schema(Robot(shape.modules), health is not None)
    return pa.Table.from_arrays(_shape_arrays(t_s, shape, health), schema=schema)


def shape_schema(robot: Robot, chain: bool = False) -> Any:
    """The Arrow schema of SHAPE tables: float64 columns, with ``chain`` the chain's health columns (the
    last, ``chain_distrusted``, a string)."""
    import pyarrow as pa

    fields = [(c, pa.float64()) for c in shape_columns(robot)]
    if chain:
        names = chain_columns(robot)
        fields += [(c, pa.float64()) for c in names[:-1]] + [(names[-1], pa.string())]
    return pa.schema(fields)


def _shape_arrays(t_s: np.ndarray, shape: Shape, health: Any) -> list[Any]:
    import pyarrow as pa

    values = np.asarray(shape_table(t_s, shape), dtype=np.float64)
    arrays = [pa.array(values[:, k]) for k in range(values.shape[1])]
    return arrays + chain_arrays(health) if health is not None else arrays


def angles_to_arrow(robot: Robot, t_s: np.ndarray, euler_deg: np.ndarray, age_ms: np.ndarray | None = None) -> Any:
    """The ANGLES table (t_s, s0_roll_deg, ...) of Euler angles (T, n+1, 3), as a pyarrow.Table."""
    t_s = np.asarray(t_s, dtype=np.float64)
    euler = np.asarray(euler_deg, dtype=np.float64).reshape(len(t_s), -1)
    if age_ms is None:
        return _table(angles_header(robot), np.column_stack([t_s, euler]))
    return _table(angles_header(robot, ages=True), np.column_stack([t_s, euler, age_ms]))


def _columns_for(names: list[str], robot: Robot, where: str) -> tuple[str, list[str], int]:
    if "t_s" not in names:
        raise CsvError(f"{where}: missing column 't_s' (time in seconds)")
    euler, quaternion = euler_columns(robot), quaternion_columns(robot)
    if all(c in names for c in euler):
        return "euler", euler, 3
    if all(c in names for c in quaternion):
        return "quaternion", quaternion, 4
    missing = next(c for c in euler if c not in names)
    raise CsvError(f"{where}: missing column '{missing}' (or the quaternion columns si_qw, si_qx, si_qy, si_qz "
                   f"of every sensor); robot '{robot.name}' has {robot.sensor_count} sensors")


def _numbers(batch: Any, columns: list[str], where: str, first_row: int) -> np.ndarray:
    """The columns of a record batch as a (rows, columns) float64 array; CsvError names a bad cell."""
    import pyarrow as pa

    out = np.empty((batch.num_rows, len(columns)))
    for k, name in enumerate(columns):
        col = batch.column(name)
        if not (pa.types.is_floating(col.type) or pa.types.is_integer(col.type)):
            raise CsvError(f"{where}: column '{name}' has type {col.type}; numbers are expected")
        if col.null_count:
            row = first_row + int(np.flatnonzero(np.asarray(col.is_null()))[0])
            raise CsvError(f"{where}: row {row}: column '{name}' is null; a number is expected")
        values = col.to_numpy(zero_copy_only=False).astype(np.float64, copy=False)
        bad = ~np.isfinite(values)
        if bad.any():
            row = first_row + int(np.flatnonzero(bad)[0])
            raise CsvError(f"{where}: row {row}: column '{name}' is {values[bad][0]}; a finite number is expected")
        out[:, k] = values
    return out


def angles_from_arrow(table: Any, robot: Robot, where: str = "<table>") -> tuple[np.ndarray, np.ndarray, str]:
    """(t_s (T,), angles (T, n+1, 3|4), kind "euler"|"quaternion") of an angles table with the ANGLES
    columns (any order, other columns ignored); a pandas or polars frame works as well."""
    import pyarrow as pa

    if not isinstance(table, pa.Table):
        table = table.to_arrow() if hasattr(table, "to_arrow") else pa.table(table)
    kind, sensor_columns, width = _columns_for(table.column_names, robot, where)
    values = _numbers(table, ["t_s"] + sensor_columns, where, 1)
    angles = np.ascontiguousarray(values[:, 1:]).reshape(len(values), robot.sensor_count, width)
    if kind == "quaternion":
        angles /= np.linalg.norm(angles, axis=-1, keepdims=True)
    return np.ascontiguousarray(values[:, 0]), angles, kind


class ParquetAnglesReader:
    """An angles Parquet file read in chunks: ``kind``, ``columns``, ``rows_total_estimate`` and AnglesChunk
    items like snakesense.io.csv.AnglesReader; a chunk's ``line`` is the row number (from 1)."""

    def __init__(self, path: str | Path, robot: Robot, chunk_rows: int = 20000, ages: bool = False):
        import pyarrow as pa
        import pyarrow.parquet as pq

        self.path = str(path)
        self.robot = robot
        self.chunk_rows = int(chunk_rows)
        try:
            self._file = pq.ParquetFile(self.path)
        except FileNotFoundError:
            raise CsvError(f"{self.path}: angles file not found") from None
        except (pa.ArrowInvalid, OSError) as e:
            raise CsvError(f"{self.path}: not a Parquet file: {e}") from None
        names = self._file.schema_arrow.names
        self.kind, sensor_columns, self._width = _columns_for(names, robot, self.path)
        ages = age_columns(robot)
        self.has_ages = all(name in names for name in ages)
        if not self.has_ages and any(name in names for name in ages):
            missing = next(name for name in ages if name not in names)
            raise CsvError(f"{self.path}: missing column '{missing}' (the age columns si_age_ms come for every "
                           f"sensor or none)")
        self._ages = self.has_ages and ages  # read only when asked (io.csv.AnglesReader)
        self.columns = ["t_s"] + sensor_columns + (ages if self._ages else [])
        self.rows_total_estimate = self._file.metadata.num_rows

    def __iter__(self) -> Iterator[AnglesChunk]:
        row = 1
        for batch in self._file.iter_batches(batch_size=self.chunk_rows, columns=self.columns):
            values = _numbers(batch, self.columns, self.path, row)
            b = self.robot.sensor_count
            angles = np.ascontiguousarray(values[:, 1:1 + b * self._width]).reshape(len(values), b, self._width)
            if self.kind == "quaternion":
                angles /= np.linalg.norm(angles, axis=-1, keepdims=True)
            age_ms = np.ascontiguousarray(values[:, 1 + b * self._width:]) if self._ages else None
            yield AnglesChunk(np.ascontiguousarray(values[:, 0]), angles, np.arange(row, row + len(values)), age_ms)
            row += len(values)

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> "ParquetAnglesReader":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def read_angles_parquet(path: str | Path, robot: Robot, chunk_rows: int = 20000,
                        ages: bool = False) -> ParquetAnglesReader:
    return ParquetAnglesReader(path, robot, chunk_rows, ages)


def chain_arrays(health: Any) -> list[Any]:
    """The chain estimator's health columns (snakesense.io.csv.chain_columns, in that order) of T frames as
    Arrow arrays: float64 numbers (the counts and 0/1 flags too), null for the heading residual of a
    sensor left out (empty in the CSV), ``chain_distrusted`` a string (``P3+P7`` or "")."""
    import pyarrow as pa

    def numbers(values: Any) -> Any:
        values = np.array(values, dtype=np.float64)  # a copy: the health's buffers are reused by the estimator
        return pa.array(values, mask=np.isnan(values))

    columns = [health.iterations, health.converged, health.at_limit_count, *np.asarray(health.unobservable).T,
               health.cost, *np.asarray(health.heading_residual_deg).T]
    distrusted = np.asarray(health.distrusted)
    return [numbers(c) for c in columns] + [pa.array([platform_list(row) for row in distrusted], pa.string())]


class ShapeParquetWriter:
    """SHAPE rows to a Parquet file (a path or a binary file), batch by batch (``write``), zstd; ``close``.
    With ``chain``, the chain estimator's health columns follow, as in SHAPE.csv (``chain_arrays``)."""

    def __init__(self, file: str | Path | IO[bytes], robot: Robot, chain: bool = False):
        import pyarrow.parquet as pq

        self.robot = robot
        self.chain = chain
        self.rows = 0
        self._schema = shape_schema(robot, chain)
        self._writer = pq.ParquetWriter(file if not isinstance(file, Path) else str(file), self._schema,
                                        compression="zstd")

    def write(self, t_s: np.ndarray, shape: Shape, health: Any = None) -> None:
        """The rows of a batch Shape at times t_s (T,), and for a chain writer the frames' ChainHealth."""
        import pyarrow as pa

        if shape.modules != self.robot.modules:
            raise ValueError(f"shape has {shape.modules} modules, the writer's robot {self.robot.modules}")
        if self.chain != (health is not None):
            raise ValueError("a chain writer needs the frames' health, another writer none")
        self._writer.write_table(pa.Table.from_arrays(_shape_arrays(t_s, shape, health), schema=self._schema))
        self.rows += len(t_s)

    def close(self) -> None:
        self._writer.close()


class AnglesParquetWriter:
    """ANGLES rows (t_s, si_roll_deg, ..., with ``ages`` si_age_ms) to a Parquet file (a path or a binary
    file), batch by batch, zstd."""

    def __init__(self, file: str | Path | IO[bytes], robot: Robot, ages: bool = False):
        import pyarrow as pa
        import pyarrow.parquet as pq

        self.robot = robot
        self.rows = 0
        self.ages = ages
        self._schema = pa.schema([(c, pa.float64()) for c in angles_header(robot, ages=ages)])
        self._writer = pq.ParquetWriter(file if not isinstance(file, Path) else str(file), self._schema,
                                        compression="zstd")

    def write(self, t_s: np.ndarray, euler_deg: np.ndarray, age_ms: np.ndarray | None = None) -> None:
        """Rows of Euler angles (T, n+1, 3) at times t_s (T,), and with ``ages`` the ages (T, n+1) ms."""
        if self.ages and age_ms is None:
            raise ValueError("this writer's file has age columns: give age_ms (T, n+1)")
        self._writer.write_table(angles_to_arrow(self.robot, t_s, euler_deg, age_ms if self.ages else None))
        self.rows += len(t_s)

    def close(self) -> None:
        self._writer.close()


def write_angles_parquet(file: str | Path | IO[bytes], robot: Robot, t_s: np.ndarray, euler_deg: np.ndarray) -> None:
    """An ANGLES table as a Parquet file (zstd)."""
    import pyarrow.parquet as pq

    pq.write_table(angles_to_arrow(robot, t_s, euler_deg), file if not isinstance(file, Path) else str(file),
                   compression="zstd")
