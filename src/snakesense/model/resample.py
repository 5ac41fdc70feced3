"""Each sensor's orientation at the frame's instant, from its samples before and after it.

A frame holds every sensor's latest sample (sources.FrameAssembler): free-running sensors
(WT901s at 100 Hz, each on its own clock) give samples up to a period old, taken at different
instants, and a moving robot's shape is then read from orientations of different moments. When a
file keeps each sample's age (ANGLES.csv's ``si_age_ms`` columns, a capture's arrival times),
the sample times are known and every sensor's orientation can be interpolated (slerp) to the
frame's time from the sample at or before it and the one after it (docs/timing.md).

    aligner = SampleAligner(robot.sensor_count, latency_ms=1.2)
    for chunk in chunks:                                  # consecutive rows, in time order
        for t_s, wxyz, index in aligner.push(chunk.t_s, chunk.angles, "euler", chunk.age_ms):
            ...                                           # rows whose next samples are known
    for t_s, wxyz, index in aligner.flush(): ...          # the rest, at the end

A sample's instant is its arrival (frame time - age) less ``latency_ms``, the time from the
measurement to its arrival (for a WT901 on a CAN node about 1.2 ms: docs/timing.md). A row is
given once every sensor's next sample has arrived, or cannot be within ``max_gap_ms`` of the one
before; where the two samples are further apart than ``max_gap_ms`` (a lost sample too many, a
stale sensor), or there is no sample after the row's time (the end), the row keeps the sample at
or before its time. Rows in, rows out: the same number, in order.
"""

from __future__ import annotations

from typing import Iterator

import numpy as np

from .rotations import quaternion_from_euler_deg, slerp

DEFAULT_MAX_GAP_MS = 50.0  # the frame assembler's stale age: samples further apart are not bridged
_SAME_SAMPLE_S = 2e-5  # two rows' sample times closer than this are one sample (the files keep 6 decimals)


def quaternions_of(angles: np.ndarray, kind: str) -> np.ndarray:
    """(T, b, 3) Euler degrees (kind "euler") or (T, b, 4) quaternions -> (T, b, 4) unit quaternions."""
    if kind == "euler":
        return quaternion_from_euler_deg(angles)
    if kind == "quaternion":
        q = np.asarray(angles, dtype=np.float64)
        return q / np.linalg.norm(q, axis=-1, keepdims=True)
    raise ValueError(f'kind must be "euler" or "quaternion", got {kind!r}')


def align(t_s: np.ndarray, wxyz: np.ndarray, age_ms: np.ndarray, *, latency_ms: float = 0.0,
          max_gap_ms: float = DEFAULT_MAX_GAP_MS, final: bool = True) -> tuple[np.ndarray, int, np.ndarray]:
    """Rows (T,) times, (T, b, 4) each sensor's latest sample, (T, b) its age at the row (ms; NaN:
    never heard) -> (aligned (T, b, 4), ready, interpolated (T, b) bool): every sensor's orientation
    at each row's time; ``ready`` rows from the first are final (with ``final`` all are), the others
    wait for samples still to come; ``interpolated`` marks the values interpolated."""
    t_s = np.asarray(t_s, dtype=np.float64)
    age_ms = np.asarray(age_ms, dtype=np.float64)
    rows, b = age_ms.shape
    if wxyz.shape != (rows, b, 4) or t_s.shape != (rows,):
        raise ValueError(f"expected t_s (T,), wxyz (T, b, 4) and age_ms (T, b) with T = {rows}, b = {b}; "
                         f"got {t_s.shape}, {wxyz.shape}, {age_ms.shape}")
    out = np.array(wxyz, dtype=np.float64, copy=True)
    latency_s, max_gap_s = latency_ms * 1e-3, max_gap_ms * 1e-3
    ready = rows
    interpolated = np.zeros((rows, b), dtype=bool)
    if rows == 0:
        return out, 0, interpolated
    for i in range(b):
        tau = t_s - age_ms[:, i] * 1e-3 - latency_s  # each row's latest sample's instant
        have = np.flatnonzero(np.isfinite(tau) & np.isfinite(wxyz[:, i, 0]))
        if have.size == 0:
            continue
        tau_have = tau[have]
        # a row's sample is new when its instant is later than every earlier row's (in order of arrival)
        running = np.maximum.accumulate(tau_have)
        new = np.ones(have.size, dtype=bool)
        new[1:] = tau_have[1:] > running[:-1] + _SAME_SAMPLE_S
        sample_rows = have[new]
        sample_t = tau_have[new]
        j = np.searchsorted(sample_t, t_s, side="right") - 1  # the sample at or before each row's time
        after = j + 1
        has_next = after < sample_t.size
        j0, j1 = np.maximum(j, 0), np.minimum(after, sample_t.size - 1)
        gap = sample_t[j1] - sample_t[j0]
        bridge = (j >= 0) & has_next & (gap > 0) & (gap <= max_gap_s)
        if bridge.any():
            u = (t_s[bridge] - sample_t[j0[bridge]]) / gap[bridge]
            out[bridge, i] = slerp(wxyz[sample_rows[j0[bridge]], i], wxyz[sample_rows[j1[bridge]], i], u)
            interpolated[:, i] = bridge
        if not final:
            # a later sample arrives after the last row, so its instant is after t_last - latency:
            # the rows whose sample before could still be bridged to it wait
            waiting = (j >= 0) & ~has_next & (t_s[-1] - latency_s - sample_t[j0] <= max_gap_s)
            if waiting.any():
                ready = min(ready, int(np.argmax(waiting)))
    return out, (rows if final else ready), interpolated


class SampleAligner:
    """``align`` over consecutive chunks of rows: ``push`` gives the rows whose next samples are
    known, ``flush`` the rest; rows come out in order, each once. ``rows``: the rows given so far."""

    def __init__(self, sensor_count: int, *, latency_ms: float = 0.0, max_gap_ms: float = DEFAULT_MAX_GAP_MS):
        if not (np.isfinite(latency_ms) and latency_ms >= 0):
            raise ValueError(f"latency_ms must be a number >= 0, got {latency_ms!r}")
        if not (np.isfinite(max_gap_ms) and max_gap_ms > 0):
            raise ValueError(f"max_gap_ms must be a positive number, got {max_gap_ms!r}")
        self.sensor_count = int(sensor_count)
        self.latency_ms, self.max_gap_ms = float(latency_ms), float(max_gap_ms)
        self._t = np.empty(0)
        self._q = np.empty((0, self.sensor_count, 4))
        self._age = np.empty((0, self.sensor_count))
        self._index = np.empty(0, dtype=np.int64)  # each waiting row's number among all rows pushed
        self._pushed = 0
        self.rows = 0

    def push(self, t_s: np.ndarray, angles: np.ndarray, kind: str, age_ms: np.ndarray) -> Iterator[
            tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Take rows (t_s (k,), angles (k, b, 3|4) of ``kind``, age_ms (k, b)); yields (t_s, wxyz (m, b, 4),
        index (m,): the rows' numbers among all pushed, from 0) for the rows now final (none or one batch)."""
        k = len(t_s)
        if np.shape(age_ms) != (k, self.sensor_count):
            raise ValueError(f"age_ms must be ({k}, {self.sensor_count}), got {np.shape(age_ms)}")
        self._t = np.concatenate([self._t, np.asarray(t_s, dtype=np.float64)])
        self._q = np.concatenate([self._q, quaternions_of(angles, kind)])
        self._age = np.concatenate([self._age, np.asarray(age_ms, dtype=np.float64)])
        self._index = np.concatenate([self._index, np.arange(self._pushed, self._pushed + k)])
        self._pushed += k
        return self._give(final=False)

    def flush(self) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """The rows still waiting (every one)."""
        return self._give(final=True)

    def _give(self, final: bool) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        if not len(self._t):
            return iter(())
        out, ready, _ = align(self._t, self._q, self._age, latency_ms=self.latency_ms,
                              max_gap_ms=self.max_gap_ms, final=final)
        if ready == 0:
            return iter(())
        given = (self._t[:ready], out[:ready], self._index[:ready])
        self.rows += ready
        # the rows kept hold every sample they need: a row's sample at or before its time is its own
        # latest or arrives later (module docstring)
        self._t, self._q, self._age, self._index = (self._t[ready:], self._q[ready:], self._age[ready:],
                                                    self._index[ready:])
        return iter((given,))


__all__ = ["DEFAULT_MAX_GAP_MS", "SampleAligner", "align", "quaternions_of"]
