"""The simulated WT901 sensor network (docs/simulation.md, "Sensor model").

    robot = Robot.from_toml("robot.toml")
    t_s, joint_deg = make_motion(robot, "arbitrary", seconds=60, rate_hz=1000, seed=1)
    network = SensorNetwork(robot, load_profile(None), seed=1)
    rec = network.simulate(t_s, joint_deg)
    t_frames, euler_deg = rec.to_angles_table(100.0)   # what the frame assembler would build
    for sample in rec.samples(): ...                    # sources.Sample in arrival order

For every platform Pi the true sensor orientation is

    world_from_sensor_i(t) = world_from_P0 . P0_from_Pi(q(t)) . platform_from_sensor_i

with P0_from_Pi from the virtual robot (Pinocchio), world_from_P0 the base orientation and
platform_from_sensor_i the robot file's mounting times a misalignment. Sensor i samples at
t = t0 + phase_i + k / rate_hz + jitter, the joint angles linearly interpolated there; its
WT901 Euler angles get Gaussian noise (tilt on roll and pitch, heading on yaw), a heading
bias, the heading errors of magnetic disturbance episodes, and are quantised to int16 words.
A sample arrives latency (+ jitter) later, unless it is dropped. All randomness comes from
one numpy Generator seeded by ``seed``: the same seed, profile, robot and motion give
identical arrays.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

from ..model import Robot
from ..sources.base import DEG_PER_LSB, QUATERNION_PER_LSB, Sample
from .virtual import VirtualRobot, quaternion_from_rotation, rotation_from_rpy_deg, rpy_deg_from_rotation

LSB_PER_DEG = 32768.0 / 180.0


class ProfileError(ValueError):
    """A sensor profile is invalid; the message names the file and the key."""


@dataclass(frozen=True)
class Disturbance:
    """A magnetic disturbance: ``heading_error_deg`` added to the yaw of the sensors on
    ``sensors`` (platform numbers) from start_s for duration_s seconds, ramping up and down
    linearly over ramp_s (0: a step)."""

    sensors: tuple[int, ...]
    start_s: float
    duration_s: float
    heading_error_deg: float
    ramp_s: float = 0.0

    def error_deg(self, t_s: np.ndarray) -> np.ndarray:
        """The added heading error at times t_s."""
        rel = t_s - self.start_s
        inside = (rel >= 0) & (rel < self.duration_s)
        if self.ramp_s > 0:
            envelope = np.clip(np.minimum(rel, self.duration_s - rel) / self.ramp_s, 0.0, 1.0)
        else:
            envelope = 1.0
        return np.where(inside, self.heading_error_deg * envelope, 0.0)


@dataclass(frozen=True)
class DropoutEpisode:
    """The sensors on ``sensors`` send nothing from start_s for duration_s seconds."""

    sensors: tuple[int, ...]
    start_s: float
    duration_s: float

    def covers(self, t_s: np.ndarray) -> np.ndarray:
        return (t_s >= self.start_s) & (t_s < self.start_s + self.duration_s)


@dataclass(frozen=True)
class SensorProfile:
    """The parameters of the WT901 model; defaults = src/snakesense/data/wt901_profile.toml
    (every key, unit and source: docs/simulation.md). Per-sensor tuples (heading_bias_deg,
    mounting_rpy_deg, phase_offset_ms) are None when drawn at random."""

    name: str = "WT901"
    rate_hz: float = 100.0
    quantise: bool = True
    quaternion: bool = False
    tilt_noise_deg: float = 0.05
    heading_noise_deg: float = 1.0
    heading_bias_max_deg: float = 0.0
    heading_bias_deg: tuple[float, ...] | None = None
    mounting_misalignment_max_deg: float = 0.0
    mounting_rpy_deg: tuple[tuple[float, float, float], ...] | None = None
    base_rpy_deg: tuple[float, float, float] = (1.5, -2.0, 35.0)
    phase_offset_ms: tuple[float, ...] | None = None
    sample_jitter_ms: float = 0.1
    latency_ms: float = 1.2
    latency_jitter_ms: float = 0.2
    dropout_probability: float = 0.0
    disturbances: tuple[Disturbance, ...] = ()
    dropouts: tuple[DropoutEpisode, ...] = ()
    source: str = field(default="(built-in defaults)", compare=False)

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz

    @classmethod
    def ideal(cls, **changes: Any) -> "SensorProfile":
        """A perfect sensor: no noise, bias, misalignment, jitter, latency, loss or quantisation,
        all sensors sampling at the same instants (phase 0); ``changes`` override fields."""
        base = cls(name="ideal", quantise=False, tilt_noise_deg=0.0, heading_noise_deg=0.0,
                   phase_offset_ms=(), sample_jitter_ms=0.0, latency_ms=0.0, latency_jitter_ms=0.0,
                   source="SensorProfile.ideal()")
        return replace(base, **changes)

    def with_changes(self, **changes: Any) -> "SensorProfile":
        """A copy with some fields changed (dataclasses.replace)."""
        return replace(self, **changes)


def default_profile_path() -> Any:
    """The shipped default profile (a Traversable path)."""
    from importlib.resources import files

    return files("snakesense") / "data" / "wt901_profile.toml"


_SCALARS = {
    "rate_hz": "positive", "tilt_noise_deg": "nonneg", "heading_noise_deg": "nonneg",
    "heading_bias_max_deg": "nonneg", "mounting_misalignment_max_deg": "nonneg", "sample_jitter_ms": "nonneg",
    "latency_ms": "nonneg", "latency_jitter_ms": "nonneg", "dropout_probability": "probability",
}
_EPISODE_KEYS = {"disturbance": ("sensors", "start_s", "duration_s", "heading_error_deg", "ramp_s"),
                 "dropout": ("sensors", "start_s", "duration_s")}


def _number(where: str, key: str, value: Any, kind: str = "any") -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ProfileError(f"{where}: {key} must be a finite number, got {value!r}")
    if kind == "positive" and value <= 0:
        raise ProfileError(f"{where}: {key} must be > 0, got {value!r}")
    if kind == "nonneg" and value < 0:
        raise ProfileError(f"{where}: {key} must be >= 0, got {value!r}")
    if kind == "probability" and not 0 <= value < 1:
        raise ProfileError(f"{where}: {key} must be in [0, 1), got {value!r}")
    return float(value)


def _numbers(where: str, key: str, value: Any, count: int | None = None, kind: str = "any") -> tuple[float, ...]:
    if not isinstance(value, list) or (count is not None and len(value) != count):
        size = f"{count} numbers" if count is not None else "a list of numbers"
        raise ProfileError(f"{where}: {key} must be {size}, got {value!r}")
    return tuple(_number(where, f"{key}[{k}]", v, kind) for k, v in enumerate(value))


def _sensor_list(where: str, key: str, value: Any) -> tuple[int, ...]:
    if not isinstance(value, list) or not value or not all(isinstance(v, int) and not isinstance(v, bool) and v >= 0
                                                            for v in value):
        raise ProfileError(f"{where}: {key} must be a non-empty list of platform numbers (integers >= 0), "
                           f"got {value!r}")
    return tuple(value)


def profile_from_dict(data: dict[str, Any], source: str = "(profile)", base: SensorProfile | None = None) -> SensorProfile:
    """A profile from parsed TOML: keys missing keep ``base``'s values (default: the dataclass defaults)."""
    base = base or SensorProfile()
    names = {f.name for f in fields(SensorProfile)} - {"disturbances", "dropouts", "source"}
    allowed = names | set(_EPISODE_KEYS)
    changes: dict[str, Any] = {"source": source}
    for key, value in data.items():
        if key not in allowed:
            raise ProfileError(f"{source}: unknown key '{key}' (keys: {', '.join(sorted(allowed))})")
        if key in _SCALARS:
            changes[key] = _number(source, key, value, _SCALARS[key])
        elif key in ("quantise", "quaternion"):
            if not isinstance(value, bool):
                raise ProfileError(f"{source}: {key} must be true or false, got {value!r}")
            changes[key] = value
        elif key == "name":
            if not isinstance(value, str):
                raise ProfileError(f"{source}: name must be a string, got {value!r}")
            changes[key] = value
        elif key == "base_rpy_deg":
            changes[key] = _numbers(source, key, value, 3)
        elif key == "heading_bias_deg":
            changes[key] = _numbers(source, key, value)
        elif key == "phase_offset_ms":
            if value == "random":
                changes[key] = None
            else:
                if not isinstance(value, list):
                    raise ProfileError(f"{source}: phase_offset_ms must be \"random\" or one number (ms) per "
                                       f"sensor, got {value!r}")
                changes[key] = _numbers(source, key, value, kind="nonneg")
        elif key == "mounting_rpy_deg":
            if not isinstance(value, list):
                raise ProfileError(f"{source}: mounting_rpy_deg must be a list of [roll, pitch, yaw] per sensor, "
                                   f"got {value!r}")
            changes[key] = tuple(_numbers(source, f"mounting_rpy_deg[{k}]", v, 3) for k, v in enumerate(value))
        else:  # [[disturbance]] / [[dropout]]
            if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
                raise ProfileError(f"{source}: {key} must be tables [[{key}]], got {value!r}")
            episodes = []
            for k, table in enumerate(value, 1):
                where = f"{source}: [[{key}]] {k}"
                for name in table:
                    if name not in _EPISODE_KEYS[key]:
                        raise ProfileError(f"{where}: unknown key '{name}' (keys: {', '.join(_EPISODE_KEYS[key])})")
                for name in _EPISODE_KEYS[key]:
                    if name not in table and name != "ramp_s":
                        raise ProfileError(f"{where}: missing key '{name}'")
                sensors = _sensor_list(where, "sensors", table["sensors"])
                start = _number(where, "start_s", table["start_s"])
                duration = _number(where, "duration_s", table["duration_s"], "nonneg")
                if key == "disturbance":
                    episodes.append(Disturbance(sensors, start, duration,
                                                _number(where, "heading_error_deg", table["heading_error_deg"]),
                                                _number(where, "ramp_s", table.get("ramp_s", 0.0), "nonneg")))
                else:
                    episodes.append(DropoutEpisode(sensors, start, duration))
            changes["disturbances" if key == "disturbance" else "dropouts"] = tuple(episodes)
    return replace(base, **changes)


def read_profile_toml(path: str | Path, source: str, kind: str, error: type[ValueError]) -> dict[str, Any]:
    """The parsed TOML of a simulator profile (sensor or tracker); ``error`` naming ``source`` and
    ``kind`` (e.g. "sensor profile") when it is missing, unreadable or not TOML."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(f"{source}: {kind} not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise error(f"{source}: cannot read: {getattr(e, 'strerror', None) or e}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise error(f"{source}: not valid TOML: {e}") from None


def read_layered_profile(path: str | Path | None, default_path: Any, default_source: str, kind: str,
                         error: type[ValueError], from_dict: Callable[[dict, str, Any], Any], empty: Any) -> Any:
    """A simulator profile (sensor or tracker): the shipped file's values over ``empty``'s, then, when
    ``path`` is given, that file's over them (``from_dict(data, source, base)``; read_profile_toml)."""
    base = from_dict(read_profile_toml(default_path, default_source, kind, error), default_source, empty)
    if path is None:
        return base
    return from_dict(read_profile_toml(path, str(path), kind, error), str(path), base)


def load_profile(path: str | Path | None = None) -> SensorProfile:
    """Read a TOML sensor profile; None: the shipped WT901 defaults. Keys a file leaves out keep
    the defaults. Errors (ProfileError) name the file and the key."""
    return read_layered_profile(path, default_profile_path(), "wt901_profile.toml (default)", "sensor profile",
                                ProfileError, profile_from_dict, SensorProfile())


def _as_profile(profile: SensorProfile | str | Path | None) -> SensorProfile:
    if isinstance(profile, SensorProfile):
        return profile
    return load_profile(profile)


# ---- quantisation ----

def quantise_angle_deg(angle_deg: np.ndarray, periodic: bool = True) -> np.ndarray:
    """Degrees -> the WT901's int16 word round(angle * 32768/180): wrapped (roll, yaw: +180 is
    sent as -32768, like the sensor's int16 cast) or, with periodic=False (pitch), clipped."""
    raw = np.rint(np.asarray(angle_deg, dtype=float) * LSB_PER_DEG)
    if periodic:
        raw = (raw + 32768.0) % 65536.0 - 32768.0
    return np.clip(raw, -32768, 32767).astype(np.int16)


def quantise_quaternion(wxyz: np.ndarray) -> np.ndarray:
    """Quaternion components -> int16 words round(q * 32768), clipped (1.0 is sent as 32767)."""
    return np.clip(np.rint(np.asarray(wxyz, dtype=float) * 32768.0), -32768, 32767).astype(np.int16)


def canonical_euler_deg(rpy_deg: np.ndarray) -> np.ndarray:
    """Roll, yaw wrapped into [-180, 180), pitch folded into [-90, 90] (the same rotation)."""
    rpy = np.array(rpy_deg, dtype=float)
    over = np.abs(rpy[..., 1]) > 90.0
    if over.any():  # Rz(y + 180) Ry(180 - p) Rx(r + 180) = Rz(y) Ry(p) Rx(r)
        p = rpy[..., 1]
        rpy[..., 1] = np.where(over, np.sign(p) * 180.0 - p, p)
        rpy[..., 0] = np.where(over, rpy[..., 0] + 180.0, rpy[..., 0])
        rpy[..., 2] = np.where(over, rpy[..., 2] + 180.0, rpy[..., 2])
    rpy[..., 0::2] = (rpy[..., 0::2] + 180.0) % 360.0 - 180.0
    return rpy


# ---- the recording ----

@dataclass
class SimulatedRecording:
    """What the simulated sensors produced for a stretch of motion: K samples per sensor.

    Arrays are (K, n+1, ...): sample k of sensor i (on platform Pi). Times in seconds on
    the motion's clock.
    k                (K,) int64 sample numbers (continue across simulate calls)
    sample_t_s       when each sample was taken (nominal time + jitter)
    arrival_t_s      when it arrived (sample time + latency + latency jitter, in order per sensor)
    counter          (K, n+1) uint8 sample counter k mod 256 (gaps where samples were dropped)
    present          (K, n+1) bool, False for a dropped sample
    euler_deg        (K, n+1, 3) roll, pitch, yaw as sent (exact multiples of 180/32768 when quantised)
    euler_raw        (K, n+1, 3) int16 words, or None when the profile does not quantise
    quaternion       (K, n+1, 4) w, x, y, z as sent, or None without quaternion output
    quaternion_raw   (K, n+1, 4) int16 words, or None
    true_world_from_sensor  (K, n+1, 3, 3) the sensor's true orientation
    true_euler_deg   (K, n+1, 3) its WT901 Euler angles, without any error
    disturbance_deg  (K, n+1) the heading error of disturbance episodes added to each sample
    heading_bias_deg, phase_offset_s: (n+1,); mounting_rpy_deg: (n+1, 3) misalignment drawn or given
    """

    robot: Robot
    profile: SensorProfile
    k: np.ndarray
    sample_t_s: np.ndarray
    arrival_t_s: np.ndarray
    counter: np.ndarray
    present: np.ndarray
    euler_deg: np.ndarray
    euler_raw: np.ndarray | None
    quaternion: np.ndarray | None
    quaternion_raw: np.ndarray | None
    true_world_from_sensor: np.ndarray
    true_euler_deg: np.ndarray
    disturbance_deg: np.ndarray
    heading_bias_deg: np.ndarray
    phase_offset_s: np.ndarray
    mounting_rpy_deg: np.ndarray

    def __len__(self) -> int:
        """Samples per sensor (K), dropped ones included."""
        return len(self.k)

    @property
    def dropped(self) -> int:
        return int((~self.present).sum())

    def to_angles_table(self, rate_hz: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(t_s (T,), euler_deg (T, n+1, 3)) at ``rate_hz`` (default: the profile's), built like the
        frame assembler on a fast replay of ``samples()``: ticks t0 + k / rate_hz (k >= 1) from the
        first arrival t0, each holding every sensor's latest Euler sample arrived by then, up to the
        first tick at or after the last arrival; rows before every sensor was heard are left out.
        Euler samples only (an assembler would convert quaternion samples)."""
        rate = self.profile.rate_hz if rate_hz is None else float(rate_hz)
        if not (math.isfinite(rate) and rate > 0):
            raise ValueError(f"rate_hz must be a positive number, got {rate_hz!r}")
        b = self.present.shape[1]
        arrival = np.where(self.present, self.arrival_t_s, np.nan)
        if not self.present.any():
            return np.empty(0), np.empty((0, b, 3))
        t0, t_last = np.nanmin(arrival), np.nanmax(arrival)
        period = 1.0 / rate
        k_last = max(1, math.ceil((t_last - t0) / period))  # the first tick at or after the last arrival
        while k_last > 1 and t0 + (k_last - 1) * period >= t_last:
            k_last -= 1
        while t0 + k_last * period < t_last:
            k_last += 1
        ticks = t0 + np.arange(1, k_last + 1) * period
        latest = np.full((len(ticks), b), -1, dtype=np.int64)  # row of each sensor's latest sample per tick
        for i in range(b):
            rows = np.flatnonzero(self.present[:, i])
            if rows.size:
                pos = np.searchsorted(self.arrival_t_s[rows, i], ticks, side="right") - 1
                latest[:, i] = np.where(pos >= 0, rows[np.maximum(pos, 0)], -1)
        ok = (latest >= 0).all(axis=1)
        ticks, latest = ticks[ok], latest[ok]
        euler = self.euler_deg[latest, np.arange(b)[None, :]]
        return ticks, euler

    def samples(self) -> Iterator[Sample]:
        """sources.Sample objects of the samples that arrived, in arrival order (ties: by platform,
        then sample): kind "euler" with the counter, then "quaternion" (same t_s) when the profile
        sends it; status 0."""
        kk, ii = np.nonzero(self.present)
        t = self.arrival_t_s[kk, ii]
        order = np.lexsort((kk, ii, t))
        kk, ii, t = kk[order], ii[order], t[order]
        euler = self.euler_deg[kk, ii].tolist()
        counter = self.counter[kk, ii].tolist()
        quaternion = None if self.quaternion is None else self.quaternion[kk, ii].tolist()
        for s in range(len(kk)):
            yield Sample(float(t[s]), int(ii[s]), "euler", tuple(euler[s]), counter[s], 0)
            if quaternion is not None:
                yield Sample(float(t[s]), int(ii[s]), "quaternion", tuple(quaternion[s]), None, 0)


# ---- the network ----

class SensorNetwork:
    """The n+1 simulated WT901s of a robot (module docstring).

    profile: a SensorProfile, a profile file, or None (the WT901 defaults). world_from_base:
    (3, 3) orientation of P0 in the world (default: the profile's base_rpy_deg). The per-sensor
    constants (phase offsets, heading biases, misalignments) are drawn on construction, in that
    order, from the seeded Generator; ``simulate`` then draws the per-sample randomness.
    Consecutive ``simulate`` calls continue the same sample stream (sample numbers, counters,
    arrival order, random errors) when each call's t_s starts where the previous one ended:
    cutting a motion into pieces (anywhere) gives the same samples as simulating it at once.
    """

    RANDOM_BLOCK = 256  # samples per sensor drawn at a time

    def __init__(self, robot: Robot, profile: SensorProfile | str | Path | None = None, seed: int = 0,
                 world_from_base: Any = None):
        self.robot = robot
        self.profile = p = _as_profile(profile)
        self.seed = seed
        b = robot.sensor_count
        self.sensor_count = b
        src = p.source
        for d in p.disturbances + p.dropouts:
            bad = [s for s in d.sensors if s >= b]
            if bad:
                kind = "disturbance" if isinstance(d, Disturbance) else "dropout"
                raise ProfileError(f"{src}: [[{kind}]] sensors {list(d.sensors)}: robot '{robot.name}' has "
                                   f"platforms 0..{b - 1}")
        for key in ("heading_bias_deg", "phase_offset_ms", "mounting_rpy_deg"):
            value = getattr(p, key)
            if value is not None and len(value) != b and not (key == "phase_offset_ms" and len(value) == 0):
                raise ProfileError(f"{src}: {key} has {len(value)} entries but robot '{robot.name}' has {b} "
                                   f"sensors (P0..P{b - 1})")
        self.rng = rng = np.random.default_rng(seed)
        period = p.period_s
        if p.phase_offset_ms is None:
            self.phase_offset_s = rng.uniform(0.0, period, size=b)
        elif len(p.phase_offset_ms) == 0:
            self.phase_offset_s = np.zeros(b)
        else:
            self.phase_offset_s = np.asarray(p.phase_offset_ms, dtype=float) / 1000.0
            if (self.phase_offset_s >= period).any():
                raise ProfileError(f"{src}: phase_offset_ms must each be below the period {period * 1000:g} ms")
        if p.heading_bias_deg is None:
            self.heading_bias_deg = rng.uniform(-p.heading_bias_max_deg, p.heading_bias_max_deg, size=b)
        else:
            self.heading_bias_deg = np.asarray(p.heading_bias_deg, dtype=float)
        if p.mounting_rpy_deg is None:
            m = p.mounting_misalignment_max_deg
            self.mounting_rpy_deg = rng.uniform(-m, m, size=(b, 3))
        else:
            self.mounting_rpy_deg = np.asarray(p.mounting_rpy_deg, dtype=float)
        if world_from_base is None:
            world_from_base = rotation_from_rpy_deg(p.base_rpy_deg)
        self.world_from_base = np.asarray(world_from_base, dtype=float)
        if self.world_from_base.shape != (3, 3):
            raise ValueError(f"world_from_base must be a 3x3 rotation matrix, got shape {self.world_from_base.shape}")
        declared = rotation_from_rpy_deg([s.rpy_deg for s in robot.sensors])
        self.platform_from_sensor = declared @ rotation_from_rpy_deg(self.mounting_rpy_deg)  # (b, 3, 3)
        self.virtual = VirtualRobot(robot)
        self._origin_s: float | None = None
        self._k_next = 0
        self._last_arrival = np.full(b, -np.inf)
        self._tail: tuple[np.ndarray, np.ndarray] | None = None
        self._drawn = [np.empty((0, b)), np.empty((0, b)), np.empty((0, b, 3)), np.empty((0, b))]

    def _draw(self, count: int) -> list[np.ndarray]:
        """Standard normals for the next ``count`` samples (jitter, latency, 3 angle errors) and a
        uniform (dropout). Drawn in blocks of RANDOM_BLOCK samples, always in this order and
        amount whatever the profile's values, so that the same seed gives the same errors
        however the motion is cut into simulate calls."""
        b = self.sensor_count
        while len(self._drawn[0]) < count:
            rng, block = self.rng, self.RANDOM_BLOCK
            fresh = [rng.standard_normal((block, b)), rng.standard_normal((block, b)),
                     rng.standard_normal((block, b, 3)), rng.random((block, b))]
            self._drawn = [np.concatenate([old, new]) for old, new in zip(self._drawn, fresh)]
        taken = [a[:count] for a in self._drawn]
        self._drawn = [a[count:] for a in self._drawn]
        return taken

    def nominal_time_s(self, k: np.ndarray) -> np.ndarray:
        """(K, n+1) nominal sample times of sample numbers k (without jitter)."""
        origin = 0.0 if self._origin_s is None else self._origin_s
        return origin + self.phase_offset_s[None, :] + np.asarray(k, dtype=float)[:, None] / self.profile.rate_hz

    def simulate(self, t_s: Any, joint_deg: Any) -> SimulatedRecording:
        """Sample the motion (t_s (T,) increasing, joint_deg (T, n, 2)) with every sensor.

        The first call's t_s[0] is the time origin: sensor i's sample k is taken at
        t_s[0] + phase_i + k / rate_hz (+ jitter), for all k whose nominal time is below the
        last whole period before t_s[-1] (the same K for every sensor). A later call continues
        the stream: its t_s must start at or before the previous call's last time (the end of
        the previous stretch is kept to interpolate the samples due around the joint). Sample
        times are clipped to the motion's time span for the interpolation.
        """
        p, robot = self.profile, self.robot
        t = np.asarray(t_s, dtype=float)
        joints = np.asarray(joint_deg, dtype=float)
        n, b = robot.modules, self.sensor_count
        if t.ndim != 1 or len(t) < 2 or not np.all(np.diff(t) > 0):
            raise ValueError("t_s must be a 1-D array of at least 2 increasing times")
        if joints.shape != (len(t), n, 2):
            raise ValueError(f"joint_deg must be ({len(t)}, {n}, 2), got shape {joints.shape}")
        if self._origin_s is None:
            self._origin_s = float(t[0])
        elif self._tail is not None:
            tail_t, tail_joints = self._tail
            if t[0] > tail_t[-1] + 1e-9:
                raise ValueError(f"t_s starts at {t[0]:g} s but the previous call ended at {tail_t[-1]:g} s: "
                                 f"consecutive calls must continue the motion")
            before = tail_t < t[0] - 1e-12
            t = np.concatenate([tail_t[before], t])
            joints = np.concatenate([tail_joints[before], joints])
        period = p.period_s
        k0 = self._k_next
        k1 = int(math.floor((t[-1] - self._origin_s) / period + 1e-9))
        # keep the end of this stretch: the next call's first samples may fall before its t_s[0]
        margin = 2.0 * period + 10.0 * p.sample_jitter_ms / 1000.0
        first = max(0, int(np.searchsorted(t, t[-1] - margin)) - 1)
        self._tail = (t[first:].copy(), joints[first:].copy())
        k = np.arange(k0, max(k0, k1), dtype=np.int64)
        kn = len(k)
        self._k_next = k0 + kn
        jitter, latency_noise, noise, uniform = self._draw(kn)
        lost = uniform < p.dropout_probability

        sample_t = self.nominal_time_s(k) + jitter * (p.sample_jitter_ms / 1000.0)
        t_clip = np.clip(sample_t, t[0], t[-1])
        # joint angles at every sample time, by linear interpolation
        idx = np.clip(np.searchsorted(t, t_clip, side="right") - 1, 0, len(t) - 2)
        w = ((t_clip - t[idx]) / (t[idx + 1] - t[idx]))[..., None, None]
        world_from_sensor = np.empty((kn, b, 3, 3))
        for i in range(b):  # sensor i: the joint angles at its own sample times
            wi, ki = w[:, i], idx[:, i]
            joints_i = (1.0 - wi) * joints[ki] + wi * joints[ki + 1]  # (K, n, 2)
            p0_from_pi = self.virtual.platform_rotation(joints_i, i)
            world_from_sensor[:, i] = self.world_from_base @ p0_from_pi @ self.platform_from_sensor[i]
        true_euler = rpy_deg_from_rotation(world_from_sensor)

        disturbance = np.zeros((kn, b))
        t_lo, t_hi = (float(sample_t.min()) - 1e-6, float(sample_t.max()) + 1e-6) if kn else (0.0, -1.0)
        for d in p.disturbances:
            if d.start_s > t_hi or d.start_s + d.duration_s < t_lo:  # none of this stretch: it would add zeros
                continue
            for s in d.sensors:
                disturbance[:, s] += d.error_deg(sample_t[:, s])
        present = ~lost
        for e in p.dropouts:
            for s in e.sensors:
                present[:, s] &= ~e.covers(sample_t[:, s])

        error = noise * np.array([p.tilt_noise_deg, p.tilt_noise_deg, p.heading_noise_deg])
        error[..., 2] += self.heading_bias_deg[None, :] + disturbance
        noisy = canonical_euler_deg(true_euler + error)
        if p.quantise:
            euler_raw = np.stack([quantise_angle_deg(noisy[..., 0]), quantise_angle_deg(noisy[..., 1], periodic=False),
                                  quantise_angle_deg(noisy[..., 2])], axis=-1)
            euler = euler_raw * DEG_PER_LSB
        else:
            euler_raw, euler = None, noisy
        quaternion = quaternion_raw = None
        if p.quaternion:
            q = quaternion_from_rotation(rotation_from_rpy_deg(noisy))
            if p.quantise:
                quaternion_raw = quantise_quaternion(q)
                quaternion = quaternion_raw * QUATERNION_PER_LSB
            else:
                quaternion = q

        latency = np.maximum(0.0, p.latency_ms + latency_noise * p.latency_jitter_ms) / 1000.0
        arrival = sample_t + latency
        arrival = np.maximum.accumulate(np.vstack([self._last_arrival[None, :], arrival]), axis=0)[1:]  # FIFO
        if kn:
            self._last_arrival = arrival[-1].copy()
        return SimulatedRecording(
            robot=robot, profile=p, k=k, sample_t_s=sample_t, arrival_t_s=arrival,
            counter=(k % 256).astype(np.uint8)[:, None].repeat(b, axis=1), present=present,
            euler_deg=euler, euler_raw=euler_raw, quaternion=quaternion, quaternion_raw=quaternion_raw,
            true_world_from_sensor=world_from_sensor, true_euler_deg=true_euler,
            disturbance_deg=disturbance, heading_bias_deg=self.heading_bias_deg.copy(),
            phase_offset_s=self.phase_offset_s.copy(), mounting_rpy_deg=self.mounting_rpy_deg.copy())


__all__ = ["Disturbance", "DropoutEpisode", "ProfileError", "SensorNetwork", "SensorProfile", "SimulatedRecording",
           "canonical_euler_deg", "default_profile_path", "load_profile", "profile_from_dict",
           "quantise_angle_deg", "quantise_quaternion"]
