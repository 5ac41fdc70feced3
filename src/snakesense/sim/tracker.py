"""The simulator's external tracker: what a Polhemus Patriot would have recorded of G
(docs/simulation.md, "The tracker model"; the method that uses it: docs/validation.md).

The probe is fixed to G (``probe_from_g``), the source sits somewhere near the robot's base
(``tracker_from_base``); the tracker samples the probe's pose in the source's frame at
``rate_hz`` on the true motion, adds Gaussian noise to x, y, z and to azimuth, elevation, roll,
stamps each record ``latency_ms`` late on a clock ``clock_offset_s`` ahead that runs
``clock_drift_ppm`` fast, and writes the Patriot's ASCII records (snakesense.io.tracker).

    model = load_tracker_profile(None)            # the shipped defaults, data/patriot_profile.toml
    rec = simulate_tracker(sim, model)           # sim: snakesense.sim.simulate.Simulation
    write_tracker(path, rec, model)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..io.atomic import atomic_output
from ..io.tracker import MM_PER_UNIT, PATRIOT_UNITS, TrackerFileError, read_registration, write_patriot
from ..model.rotations import euler_deg_from_matrix, matrix_from_euler_deg
from .sensors import read_layered_profile

_NUMBERS = {"rate_hz": "positive", "position_noise_mm": "nonneg", "angle_noise_deg": "nonneg", "latency_ms": "any",
            "clock_offset_s": "any", "clock_drift_ppm": "any"}
_FLAGS = ("timestamps", "frame_count")


class TrackerProfileError(ValueError):
    """A tracker profile cannot be used; the message names the file and key."""


@dataclass(frozen=True)
class TrackerModel:
    """The simulated tracker (keys of data/patriot_profile.toml; units in the names)."""

    name: str = "Patriot"
    rate_hz: float = 60.0
    units: str = "cm"
    station: int = 1
    timestamps: bool = True
    frame_count: bool = True
    position_noise_mm: float = 0.08
    angle_noise_deg: float = 0.016
    latency_ms: float = 37.0
    clock_offset_s: float = 0.0
    clock_drift_ppm: float = 0.0
    tracker_from_base: np.ndarray = field(default_factory=lambda: np.eye(4))  # 4x4, P0 in the source's frame
    probe_from_g: np.ndarray = field(default_factory=lambda: np.eye(4))       # 4x4, G in the probe's frame
    dropouts: tuple[tuple[float, float], ...] = ()                             # (start_s, duration_s)
    source: str = "(defaults)"


def default_tracker_profile_path() -> Any:
    from importlib.resources import files

    return files("snakesense") / "data" / "patriot_profile.toml"


def load_tracker_profile(path: str | Path | None = None) -> TrackerModel:
    """A TrackerModel from a TOML profile; None: the shipped Patriot defaults. Keys a file leaves
    out keep the defaults; errors (TrackerProfileError) name the file and key."""
    return read_layered_profile(path, default_tracker_profile_path(), "patriot_profile.toml", "tracker profile",
                                TrackerProfileError, _model_from_dict, TrackerModel())


def _model_from_dict(data: dict, source: str, base: TrackerModel) -> TrackerModel:
    allowed = set(_NUMBERS) | set(_FLAGS) | {"name", "units", "station", "tracker_from_base", "probe_from_g", "dropout"}
    changes: dict[str, Any] = {"source": source}
    for key, value in data.items():
        if key not in allowed:
            raise TrackerProfileError(f"{source}: unknown key '{key}' (keys: {', '.join(sorted(allowed))})")
        if key in _NUMBERS:
            ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
            ok = ok and {"positive": value > 0, "nonneg": value >= 0, "any": True}[_NUMBERS[key]] if ok else False
            if not ok:
                want = {"positive": "a number > 0", "nonneg": "a number >= 0", "any": "a finite number"}[_NUMBERS[key]]
                raise TrackerProfileError(f"{source}: {key} must be {want}, got {value!r}")
            changes[key] = float(value)
        elif key in _FLAGS:
            if not isinstance(value, bool):
                raise TrackerProfileError(f"{source}: {key} must be true or false, got {value!r}")
            changes[key] = value
        elif key == "name":
            if not isinstance(value, str):
                raise TrackerProfileError(f"{source}: name must be a string, got {value!r}")
            changes[key] = value
        elif key == "units":
            if value not in PATRIOT_UNITS:
                raise TrackerProfileError(f"{source}: units must be one of {', '.join(PATRIOT_UNITS)}, got {value!r}")
            changes[key] = value
        elif key == "station":
            if not (isinstance(value, int) and not isinstance(value, bool) and 1 <= value <= 99):
                raise TrackerProfileError(f"{source}: station must be an integer 1..99, got {value!r}")
            changes[key] = value
        elif key == "dropout":
            changes["dropouts"] = _dropouts(source, value)
    for key in ("tracker_from_base", "probe_from_g"):
        if key in data:
            try:
                changes[key] = read_registration(source, {k: data.get(k, {}) for k in ("tracker_from_base",
                                                                                       "probe_from_g")})[key]
            except TrackerFileError as e:
                raise TrackerProfileError(str(e)) from None
    model = replace(base, **changes)
    if model.frame_count and not model.timestamps:
        raise TrackerProfileError(f"{source}: frame_count needs timestamps = true (a Patriot record has the frame "
                                  f"count after the timestamp)")
    return model


def _dropouts(source: str, value: Any) -> tuple[tuple[float, float], ...]:
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise TrackerProfileError(f"{source}: dropout must be tables [[dropout]] with start_s and duration_s")
    out = []
    for k, table in enumerate(value, 1):
        if set(table) != {"start_s", "duration_s"}:
            raise TrackerProfileError(f"{source}: [[dropout]] {k}: expected the keys start_s and duration_s, got "
                                      f"{', '.join(sorted(table)) or 'none'}")
        start, duration = table["start_s"], table["duration_s"]
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v >= 0
                   for v in (start, duration)):
            raise TrackerProfileError(f"{source}: [[dropout]] {k}: start_s and duration_s must be numbers >= 0")
        out.append((float(start), float(duration)))
    return tuple(out)


@dataclass
class TrackerRecord:
    """What the simulated tracker recorded, and the truth behind it.

    true_t_s (K,): when each pose was; t_s (K,): its timestamp on the tracker's clock (s);
    xyz, az_el_roll_deg (K, 3): the record's numbers (the file's units, degrees) before the
    ASCII's 3 decimals; frame_count (K,); true_source_from_probe (K, 4, 4).
    """

    true_t_s: np.ndarray
    t_s: np.ndarray
    xyz: np.ndarray
    az_el_roll_deg: np.ndarray
    frame_count: np.ndarray
    true_source_from_probe: np.ndarray


def simulate_tracker(sim: Any, model: TrackerModel | None = None) -> TrackerRecord:
    """The tracker's records of G over the simulation ``sim`` (snakesense.sim.simulate.Simulation):
    reproducible from sim.seed (its own random stream: the sensors' samples do not change)."""
    model = model or load_tracker_profile(None)
    rng = np.random.default_rng([int(sim.seed), 0x7A7])
    period = 1.0 / model.rate_hz
    phase = rng.uniform(0.0, period)
    count = int(math.floor((sim.duration_s - phase) / period)) + 1
    frames = np.arange(max(count, 0))
    true_t = phase + frames * period
    keep = np.ones(len(true_t), dtype=bool)
    for start, duration in model.dropouts:
        keep &= ~((true_t >= start) & (true_t < start + duration))
    fk = sim.network.virtual.forward(sim.motion.joint_deg(true_t))
    p0_from_g = np.zeros((len(true_t), 4, 4))
    p0_from_g[:, :3, :3] = fk["p0_from_body"][:, -1]
    p0_from_g[:, :3, 3] = fk["xyz_mm"][:, -1]
    p0_from_g[:, 3, 3] = 1.0
    source_from_probe = model.tracker_from_base @ p0_from_g @ np.linalg.inv(model.probe_from_g)
    xyz_noise = rng.standard_normal((len(true_t), 3)) * model.position_noise_mm
    angle_noise = rng.standard_normal((len(true_t), 3)) * model.angle_noise_deg
    xyz = (source_from_probe[:, :3, 3] + xyz_noise) / MM_PER_UNIT[model.units]
    rpy = euler_deg_from_matrix(source_from_probe[:, :3, :3]) + angle_noise
    rpy = euler_deg_from_matrix(matrix_from_euler_deg(rpy))  # back into the Patriot's ranges
    stamp = true_t + model.latency_ms / 1000.0 + model.clock_offset_s + model.clock_drift_ppm * 1e-6 * true_t
    return TrackerRecord(true_t[keep], stamp[keep], xyz[keep], rpy[keep, ::-1], frames[keep],
                         source_from_probe[keep])


def write_tracker(path: str | Path, record: TrackerRecord, model: TrackerModel, out: Any = None) -> None:
    """The records as Patriot ASCII output (snakesense.io.tracker.write_patriot) to ``out`` or to
    ``path`` (atomically), with a header line saying what the columns are."""
    columns = "station, x, y, z (" + model.units + "), azimuth, elevation, roll (deg)"
    if model.timestamps:
        columns += ", timestamp (ms)" + (", frame count" if model.frame_count else "")
    header = f"# {model.name} ASCII records simulated by snakesense ({model.rate_hz:g} Hz): {columns}"
    timestamps = np.rint(record.t_s * 1000.0) if model.timestamps else None
    frames = record.frame_count if model.frame_count else None

    def write(f: Any) -> None:
        write_patriot(f, model.station, record.xyz, record.az_el_roll_deg, timestamps, frames, header=header)

    if out is not None:
        write(out)
    else:
        with atomic_output(path) as f:
            write(f)


__all__ = ["TrackerModel", "TrackerProfileError", "TrackerRecord", "default_tracker_profile_path",
           "load_tracker_profile", "simulate_tracker", "write_tracker"]
