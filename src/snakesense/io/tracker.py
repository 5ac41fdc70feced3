"""Recordings of an external pose tracker: the probe's pose in the tracker's frame over time
(formats: docs/formats.md, "Tracker recordings"; the method that uses them: docs/validation.md).

    rec = read_tracker("patriot.txt", "patriot", units="cm")
    rec.t_s, rec.xyz_mm, rec.source_from_probe, rec.valid

- ``patriot``: Polhemus Patriot ASCII output, one record per line, whitespace separated: station
  number, x, y, z, azimuth, elevation, roll (the output list items 2 and 4), optionally followed
  by the timestamp in ms (item 8) and the frame count (item 9). Positions in inches or cm (the
  ``U`` command; the records do not say which, so ``units`` is required). The orientation is
  azimuth about Z, then elevation about the new Y, then roll about the new X: Rz(az) Ry(el)
  Rx(roll), sensor to source. Lines before the first record are a header and skipped; so are
  the records of other stations. Without timestamps, record k is at k / rate_hz (default 60 Hz,
  the Patriot's update rate); a frame counter that skips counts the samples lost.
- ``optitrack``: an OptiTrack Motive CSV export of a rigid body: line 1 the take's metadata
  (``Length Units`` Meters, Centimeters or Millimeters; ``Rotation Type`` Quaternion), then the
  rows Type, Name, ID, the Rotation/Position row and the axis row ``Frame,Time (Seconds),X,Y,Z,W,...``.
  Empty cells (tracking lost) are gaps, not zeros.
- ``csv``: ``t_s,x_mm,y_mm,z_mm`` and either ``qw,qx,qy,qz`` or ``roll_deg,pitch_deg,yaw_deg``
  (ZYX like the WT901: Rz(yaw) Ry(pitch) Rx(roll)); other columns ignored; empty pose cells are a gap.

Errors (TrackerFileError) name the file and line (and column), and nothing is half-read.
``write_patriot`` writes the Patriot format (the simulator's tracker model, snakesense.sim.tracker).
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Sequence

import numpy as np

from ..model.rotations import matrix_from_euler_deg, matrix_from_quaternion
from .csv import _cell_problem

FORMATS = ("patriot", "optitrack", "csv")
MM_PER_UNIT = {"in": 25.4, "cm": 10.0, "mm": 1.0, "m": 1000.0}
PATRIOT_UNITS = ("in", "cm")
PATRIOT_RATE_HZ = 60.0  # the Patriot's update rate per sensor (the paper, Section 4)
PATRIOT_FIELDS = ("station", "x", "y", "z", "azimuth", "elevation", "roll", "timestamp (ms)", "frame count")
_MOTIVE_UNITS = {"meters": "m", "centimeters": "cm", "millimeters": "mm"}
_STATION = re.compile(r"\d{1,2}")
_QUATERNION_NORM_TOLERANCE = 0.1


class TrackerFileError(ValueError):
    """A tracker recording cannot be read; the message names the file and line."""


@dataclass
class TrackerRecording:
    """A tracker's samples of one probe (rigid body, station), in time order.

    t_s                (N,) sample times on the tracker's clock, s, strictly increasing
    xyz_mm             (N, 3) the probe's origin in the tracker's frame (a Patriot's source), mm; NaN in gaps
    source_from_probe  (N, 3, 3) the probe's orientation in the tracker's frame; NaN in gaps
    valid              (N,) False where the tracker lost the probe (a gap)
    """

    path: str
    format: str
    t_s: np.ndarray
    xyz_mm: np.ndarray
    source_from_probe: np.ndarray
    valid: np.ndarray
    units: str                      # length unit of the file
    time_source: str                # where t_s comes from: the timestamps, a rate, Motive's Time (Seconds), t_s
    rate_hz: float | None = None    # the nominal rate: --rate, or the export frame rate
    probe: str = ""                 # the station or rigid body read
    skipped_lines: int = 0          # header lines and other stations' records
    frame_gaps: int = 0             # samples missing by the frame counter (Patriot) or empty rows
    meta: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.t_s)


def read_tracker(path: str | Path, format: str, units: str | None = None, rate_hz: float | None = None,
                 probe: str | None = None) -> TrackerRecording:
    """Read a tracker recording of ``format`` (FORMATS). ``units``: the file's length unit where
    the file does not say it (Patriot: "in" or "cm", required); ``rate_hz``: Patriot records
    without timestamps; ``probe``: the Patriot station number or the Motive rigid body name
    (default: the first station, the only rigid body)."""
    if format not in FORMATS:
        raise TrackerFileError(f"unknown tracker format {format!r}; expected one of {', '.join(FORMATS)}")
    if units is not None and units not in MM_PER_UNIT:
        raise TrackerFileError(f"unknown units {units!r}; expected one of {', '.join(MM_PER_UNIT)}")
    text = _read_text(str(path))
    reader = {"patriot": _read_patriot, "optitrack": _read_optitrack, "csv": _read_csv}[format]
    rec = reader(str(path), text, units, rate_hz, probe)
    _check_times(rec)
    if int(rec.valid.sum()) < 2:
        raise TrackerFileError(f"{path}: fewer than 2 samples with a pose ({int(rec.valid.sum())} of {len(rec)})")
    return rec


def _read_text(path: str) -> list[str]:
    try:
        data = Path(path).read_bytes()
    except FileNotFoundError:
        raise TrackerFileError(f"{path}: tracker file not found") from None
    except IsADirectoryError:
        raise TrackerFileError(f"{path}: is a directory, not a tracker recording") from None
    except OSError as e:
        raise TrackerFileError(f"{path}: cannot read: {e.strerror or e}") from None
    if b"\0" in data:
        raise TrackerFileError(f"{path}: holds NUL bytes: a binary file, not a text recording (a Patriot "
                               f"must be in ASCII output mode)")
    return data.decode("utf-8-sig", errors="replace").splitlines()


def _check_times(rec: TrackerRecording) -> None:
    bad = np.flatnonzero(~(np.diff(rec.t_s) > 0))
    if len(bad):
        k = int(bad[0]) + 1
        line = rec.meta["lines"][k]
        raise TrackerFileError(f"{rec.path}:{line}: time {rec.t_s[k]:.6g} s does not increase (the sample before, "
                               f"line {rec.meta['lines'][k - 1]}, is at {rec.t_s[k - 1]:.6g} s)")


def _number(path: str, line: int, what: str, cell: str) -> float:
    problem = _cell_problem(cell)
    if problem:
        raise TrackerFileError(f"{path}:{line}: {what}: {cell.strip()!r} {problem}")
    return float(cell)


def _finish(path: str, fmt: str, t_s: Sequence[float], xyz: np.ndarray, rot: np.ndarray, valid: np.ndarray,
            lines: Sequence[int], **kw) -> TrackerRecording:
    meta = kw.pop("meta", {})
    meta["lines"] = list(lines)
    return TrackerRecording(path, fmt, np.asarray(t_s, dtype=float), xyz, rot, valid, meta=meta, **kw)


# ---- Polhemus Patriot ----

def _read_patriot(path: str, lines: list[str], units: str | None, rate_hz: float | None,
                  probe: str | None) -> TrackerRecording:
    if units is None:
        raise TrackerFileError(f"{path}: Patriot records do not say their units; give them (--units in or "
                               f"--units cm: the Patriot's U0 or U1 setting)")
    if units not in PATRIOT_UNITS:
        raise TrackerFileError(f"{path}: units {units!r}: a Patriot outputs inches or centimetres (in, cm)")
    station = None if probe is None else _patriot_station(path, probe)
    fields = None
    records, numbers, skipped = [], [], 0
    for number, raw in enumerate(lines, start=1):
        tokens = raw.split()
        if not tokens:
            continue
        is_record = bool(_STATION.fullmatch(tokens[0])) and len(tokens) > 1 and (
            fields is not None or _cell_problem(tokens[1]) is None)  # a header line may start with a number too
        if not is_record:
            if fields is None:  # a header before the first record
                skipped += 1
                continue
            raise TrackerFileError(f"{path}:{number}: not a Patriot record: {raw.strip()[:60]!r} (expected station "
                                   f"number, x, y, z, azimuth, elevation, roll[, timestamp, frame count])")
        if fields is None:
            if len(tokens) not in (7, 8, 9):
                raise TrackerFileError(f"{path}:{number}: {len(tokens)} fields; a Patriot record has 7 (station, "
                                       f"x, y, z, azimuth, elevation, roll), 8 (and a timestamp) or 9 (and a frame "
                                       f"count)")
            fields = len(tokens)
        elif len(tokens) != fields:
            raise TrackerFileError(f"{path}:{number}: {len(tokens)} fields, but the records before have {fields} "
                                   f"({', '.join(PATRIOT_FIELDS[:fields])}); a truncated or mixed line")
        if station is None:
            station = int(tokens[0])
        if int(tokens[0]) != station:
            skipped += 1
            continue
        records.append([_number(path, number, PATRIOT_FIELDS[c], tokens[c]) for c in range(1, fields)])
        numbers.append(number)
    if not records:
        raise TrackerFileError(f"{path}: no Patriot records" + (f" of station {station}" if station else ""))
    table = np.asarray(records, dtype=float)
    xyz = table[:, 0:3] * MM_PER_UNIT[units]
    az_el_roll = table[:, 3:6]
    rot = matrix_from_euler_deg(az_el_roll[:, ::-1])  # Rz(az) Ry(el) Rx(roll) = the ZYX matrix of (roll, el, az)
    gaps = 0
    if fields == 9:
        frames = table[:, 7]
        step = np.diff(frames)
        gaps = int(np.sum(np.maximum(step - 1, 0)))
    rate = PATRIOT_RATE_HZ if rate_hz is None else float(rate_hz)
    if fields >= 8:  # the timestamps win over a rate
        t_s, source = table[:, 6] / 1000.0, "timestamps (ms)"
    else:
        t_s, source = np.arange(len(table)) / rate, f"record number / {rate:g} Hz"
    valid = np.ones(len(table), dtype=bool)
    return _finish(path, "patriot", t_s, xyz, rot, valid, numbers, units=units, time_source=source, rate_hz=rate,
                   probe=f"station {station}", skipped_lines=skipped, frame_gaps=gaps)


def _patriot_station(path: str, probe: str) -> int:
    if not _STATION.fullmatch(str(probe)):
        raise TrackerFileError(f"{path}: station {probe!r}: a Patriot station is a number (1, 2, ...)")
    return int(probe)


def write_patriot(out: IO[bytes], station: int, xyz: np.ndarray, az_el_roll_deg: np.ndarray,
                  timestamp_ms: np.ndarray | None = None, frame_count: np.ndarray | None = None,
                  header: str | None = None) -> None:
    """Patriot ASCII records (positions already in the file's units, 3 decimals like the Patriot's
    ASCII output) to a binary file; a header line first if given."""
    if header:
        out.write((header.rstrip("\n") + "\n").encode())
    cols = [np.asarray(xyz, dtype=float), np.asarray(az_el_roll_deg, dtype=float)]
    body = np.round(np.concatenate(cols, axis=1), 3) + 0.0  # + 0.0: no "-0.000"
    rows = []
    for k, values in enumerate(body):
        text = f"{station:02d}" + "".join(f"{v:10.3f}" for v in values)
        if timestamp_ms is not None:
            text += f" {int(timestamp_ms[k]):10d}"
            if frame_count is not None:
                text += f" {int(frame_count[k]):8d}"
        rows.append(text)
    out.write(("\n".join(rows) + "\n").encode() if rows else b"")


# ---- OptiTrack Motive ----

def _cells(line: str) -> list[str]:
    return [c.strip().strip('"').strip() for c in line.split(",")]


def _read_optitrack(path: str, lines: list[str], units: str | None, rate_hz: float | None,
                    probe: str | None) -> TrackerRecording:
    if not lines:
        raise TrackerFileError(f"{path}: empty file; a Motive CSV export starts with 'Format Version,...'")
    first = _cells(lines[0])
    if not first or first[0] != "Format Version":
        raise TrackerFileError(f"{path}:1: not a Motive CSV export (line 1 starts with {first[0][:30]!r}, expected "
                               f"'Format Version')")
    meta = {first[k]: first[k + 1] for k in range(0, len(first) - 1, 2) if first[k]}
    rotation_type = meta.get("Rotation Type", "Quaternion")
    if rotation_type.lower() != "quaternion":
        raise TrackerFileError(f"{path}:1: Rotation Type {rotation_type!r}; export rigid bodies with Rotation Type "
                               f"Quaternion")
    file_units = meta.get("Length Units")
    if file_units is not None:
        unit = _MOTIVE_UNITS.get(file_units.lower())
        if unit is None:
            raise TrackerFileError(f"{path}:1: unknown Length Units {file_units!r}; expected Meters, Centimeters or "
                                   f"Millimeters")
        if units is not None and units != unit:
            raise TrackerFileError(f"{path}:1: Length Units {file_units} in the file, but units {units!r} were given")
    elif units is None:
        raise TrackerFileError(f"{path}:1: the export has no Length Units; give them (--units m, cm or mm)")
    else:
        unit = units
    # the header rows: Type, Name, ID, (Parent,) the Rotation/Position row, then "Frame,Time (Seconds),..."
    axis_row = next((k for k in range(1, min(len(lines), 20)) if _cells(lines[k])[:2] == ["Frame", "Time (Seconds)"]),
                    None)
    if axis_row is None:
        raise TrackerFileError(f"{path}: no header row 'Frame,Time (Seconds),X,Y,Z,...' in the first 20 lines")
    labelled = {}
    for k in range(1, axis_row):
        cells = _cells(lines[k])
        label = next((c for c in cells[:2] if c), "")
        labelled.setdefault(label, (k, cells))
    for needed in ("Type", "Name"):
        if needed not in labelled:
            raise TrackerFileError(f"{path}: no '{needed}' header row above line {axis_row + 1}")
    axes = _cells(lines[axis_row])
    ncol = len(axes)
    types = _pad(labelled["Type"][1], ncol)
    names = _pad(labelled["Name"][1], ncol)
    kinds = _pad(_cells(lines[axis_row - 1]), ncol)
    bodies = list(dict.fromkeys(names[c] for c in range(ncol) if types[c] == "Rigid Body"))
    if not bodies:
        raise TrackerFileError(f"{path}:{labelled['Type'][0] + 1}: no Rigid Body columns (export the rigid body)")
    if probe is None:
        if len(bodies) > 1:
            raise TrackerFileError(f"{path}: {len(bodies)} rigid bodies ({', '.join(bodies)}); choose one "
                                   f"(--probe NAME)")
        probe = bodies[0]
    elif probe not in bodies:
        raise TrackerFileError(f"{path}: no rigid body {probe!r}; the export has {', '.join(bodies)}")
    wanted = [("Rotation", a) for a in "XYZW"] + [("Position", a) for a in "XYZ"]
    columns = []
    for kind, axis in wanted:
        found = [c for c in range(ncol) if types[c] == "Rigid Body" and names[c] == probe and kinds[c] == kind
                 and axes[c] == axis]
        if not found:
            raise TrackerFileError(f"{path}:{axis_row + 1}: rigid body {probe!r} has no {kind} {axis} column")
        columns.append(found[0])
    t_s, pose, numbers, gaps = [], [], [], 0
    for number, raw in enumerate(lines[axis_row + 1 :], start=axis_row + 2):
        if not raw.strip():
            continue
        cells = raw.split(",")
        if len(cells) != ncol:
            raise TrackerFileError(f"{path}:{number}: {len(cells)} cells, the header has {ncol}; a truncated or "
                                   f"broken row")
        t_s.append(_number(path, number, "column 'Time (Seconds)' (column 2)", cells[1]))
        values = [cells[c].strip() for c in columns]
        if not any(values):
            gaps += 1
            pose.append([math.nan] * 7)
        else:
            pose.append([_number(path, number, f"column {kind} {axis} of {probe!r} (column {c + 1})", cells[c])
                         for (kind, axis), c in zip(wanted, columns)])
        numbers.append(number)
    if not t_s:
        raise TrackerFileError(f"{path}: no data rows after the header")
    table = np.asarray(pose, dtype=float)
    valid = np.isfinite(table).all(axis=1)
    wxyz = table[:, [3, 0, 1, 2]]
    _check_norms(path, wxyz, valid, numbers)
    rot = np.full((len(table), 3, 3), np.nan)
    rot[valid] = matrix_from_quaternion(wxyz[valid])
    xyz = table[:, 4:7] * MM_PER_UNIT[unit]
    rate = meta.get("Export Frame Rate")
    return _finish(path, "optitrack", t_s, xyz, rot, valid, numbers, units=unit, time_source="Time (Seconds)",
                   rate_hz=_float_or_none(rate), probe=f"rigid body {probe}", skipped_lines=axis_row + 1,
                   frame_gaps=gaps, meta={"format_version": meta.get("Format Version"), "take": meta.get("Take Name")})


def _pad(cells: list[str], n: int) -> list[str]:
    return (cells + [""] * n)[:n]


def _float_or_none(text: str | None) -> float | None:
    try:
        value = float(text) if text is not None else None
    except ValueError:
        return None
    return value if value is not None and math.isfinite(value) and value > 0 else None


def _check_norms(path: str, wxyz: np.ndarray, valid: np.ndarray, numbers: Sequence[int]) -> None:
    norm = np.linalg.norm(np.where(valid[:, None], wxyz, 1.0), axis=1)
    bad = np.flatnonzero(valid & (np.abs(norm - 1.0) > _QUATERNION_NORM_TOLERANCE))
    if len(bad):
        k = int(bad[0])
        raise TrackerFileError(f"{path}:{numbers[k]}: the quaternion has norm {norm[k]:.4g}; a unit quaternion "
                               f"(within 1 +- {_QUATERNION_NORM_TOLERANCE:g}) is expected")


# ---- generic CSV ----

_CSV_POSITION = ("x_mm", "y_mm", "z_mm")
_CSV_QUATERNION = ("qw", "qx", "qy", "qz")
_CSV_EULER = ("roll_deg", "pitch_deg", "yaw_deg")


def _read_csv(path: str, lines: list[str], units: str | None, rate_hz: float | None,
              probe: str | None) -> TrackerRecording:
    if units not in (None, "mm"):
        raise TrackerFileError(f"{path}: units {units!r}: the csv format's columns are in mm (x_mm, y_mm, z_mm)")
    if not lines or not lines[0].strip():
        raise TrackerFileError(f"{path}: empty file; expected a header 't_s,x_mm,y_mm,z_mm,qw,qx,qy,qz' or "
                               f"'t_s,x_mm,y_mm,z_mm,roll_deg,pitch_deg,yaw_deg'")
    header = _cells(lines[0])
    index: dict[str, int] = {}
    for c, name in enumerate(header):
        if name in index:
            raise TrackerFileError(f"{path}:1: column '{name}' appears twice (columns {index[name] + 1} and {c + 1})")
        index[name] = c
    for name in ("t_s",) + _CSV_POSITION:
        if name not in index:
            raise TrackerFileError(f"{path}:1: missing column '{name}' (expected t_s, x_mm, y_mm, z_mm, then qw, qx, "
                                   f"qy, qz or roll_deg, pitch_deg, yaw_deg)")
    if all(n in index for n in _CSV_QUATERNION):
        kind, rotation = "quaternion", _CSV_QUATERNION
    elif all(n in index for n in _CSV_EULER):
        kind, rotation = "euler", _CSV_EULER
    else:
        raise TrackerFileError(f"{path}:1: no orientation columns: expected qw, qx, qy, qz or roll_deg, pitch_deg, "
                               f"yaw_deg")
    names = _CSV_POSITION + rotation
    t_s, pose, numbers, gaps = [], [], [], 0
    for number, raw in enumerate(lines[1:], start=2):
        if not raw.strip():
            continue
        cells = raw.split(",")
        if len(cells) != len(header):
            raise TrackerFileError(f"{path}:{number}: {len(cells)} cells, the header has {len(header)}; a truncated "
                                   f"or broken row")
        t_s.append(_number(path, number, f"column 't_s' (column {index['t_s'] + 1})", cells[index["t_s"]]))
        values = [cells[index[n]].strip() for n in names]
        if not any(values):
            gaps += 1
            pose.append([math.nan] * len(names))
        else:
            pose.append([_number(path, number, f"column '{n}' (column {index[n] + 1})", cells[index[n]])
                         for n in names])
        numbers.append(number)
    if not t_s:
        raise TrackerFileError(f"{path}: no data rows (only a header)")
    table = np.asarray(pose, dtype=float)
    valid = np.isfinite(table).all(axis=1)
    rot = np.full((len(table), 3, 3), np.nan)
    if kind == "quaternion":
        _check_norms(path, table[:, 3:7], valid, numbers)
        rot[valid] = matrix_from_quaternion(table[valid, 3:7])
    else:
        rot[valid] = matrix_from_euler_deg(table[valid, 3:6])
    return _finish(path, "csv", t_s, table[:, :3].copy(), rot, valid, numbers, units="mm", time_source="t_s",
                   rate_hz=None, probe=kind, frame_gaps=gaps)




# ---- registration files ----

REGISTRATION_KEYS = ("tracker_from_base", "probe_from_g")


def pose_matrix(xyz_mm: Sequence[float], rpy_deg: Sequence[float]) -> np.ndarray:
    """A 4x4 rigid transform from a translation (mm) and ZYX roll, pitch, yaw (degrees)."""
    m = np.eye(4)
    m[:3, :3] = matrix_from_euler_deg(np.asarray(rpy_deg, dtype=float))
    m[:3, 3] = np.asarray(xyz_mm, dtype=float)
    return m


def read_registration(path: str | Path, data: dict | None = None) -> dict[str, np.ndarray]:
    """The two transforms of a registration file (TOML; docs/formats.md): ``tracker_from_base`` (the
    robot's base P0 in the tracker's frame) and ``probe_from_g`` (G in the probe's frame), each a
    table with ``xyz_mm`` and ``rpy_deg``; returns them as 4x4 matrices. ``data``: the parsed TOML
    (a tracker profile holds the same tables); errors name the file and key."""
    if data is None:
        try:
            data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise TrackerFileError(f"{path}: registration file not found") from None
        except (OSError, UnicodeDecodeError) as e:
            raise TrackerFileError(f"{path}: cannot read: {getattr(e, 'strerror', None) or e}") from None
        except tomllib.TOMLDecodeError as e:
            raise TrackerFileError(f"{path}: not valid TOML: {e}") from None
        unknown = sorted(set(data) - set(REGISTRATION_KEYS))
        if unknown:
            raise TrackerFileError(f"{path}: unknown key '{unknown[0]}'; a registration file has the tables "
                                   f"{' and '.join(f'[{k}]' for k in REGISTRATION_KEYS)}")
    out = {}
    for key in REGISTRATION_KEYS:
        table = data.get(key)
        if not isinstance(table, dict):
            raise TrackerFileError(f"{path}: missing table [{key}] (xyz_mm = [x, y, z], rpy_deg = [roll, pitch, yaw])")
        extra = sorted(set(table) - {"xyz_mm", "rpy_deg"})
        if extra:
            raise TrackerFileError(f"{path}: [{key}] {extra[0]}: unknown key (expected xyz_mm and rpy_deg)")
        values = []
        for name in ("xyz_mm", "rpy_deg"):
            v = table.get(name, [0.0, 0.0, 0.0])
            if not (isinstance(v, list) and len(v) == 3 and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                                and math.isfinite(x) for x in v)):
                raise TrackerFileError(f"{path}: [{key}] {name}: expected 3 finite numbers, got {v!r}")
            values.append(v)
        out[key] = pose_matrix(*values)
    return out


__all__ = ["FORMATS", "MM_PER_UNIT", "PATRIOT_RATE_HZ", "REGISTRATION_KEYS", "TrackerFileError", "TrackerRecording",
           "pose_matrix", "read_registration", "read_tracker", "write_patriot"]
