"""The frame assembler (snakesense.sources.assembler): ages, stale and missing sensors, drops, the tick driver."""

import math
import time
import uuid

import numpy as np
import pytest

from snakesense import Robot
from snakesense.estimators import reference
from snakesense.sources.assembler import DEFAULT_MAX_AGE_MS, Frame, FrameAssembler, frames
from snakesense.sources import STATUS_CHECKSUM_ERRORS, STATUS_SENSOR_TIMEOUT, Sample, Source, open_source

ROBOT = Robot(modules=3)  # sensors P0..P3


def euler(t_s, platform, rpy=(1.0, 2.0, 3.0), counter=None, status=0):
    return Sample(t_s, platform, "euler", tuple(rpy), counter, status)


class ClockSource(Source):
    """A source on a simulated clock: wait and read(timeout) advance the clock by their timeout
    (real time), or read returns the next batch (fast); samples are given once the clock reaches them."""

    def __init__(self, samples, realtime=True, end_s=None):
        super().__init__("test:clock")
        self.realtime = realtime
        self.t = 0.0
        self.queue = sorted(samples, key=lambda s: s.t_s)
        self.end_s = end_s if end_s is not None else (self.queue[-1].t_s if self.queue else 0.0)
        self.timeouts = []  # of every wait and read

    def now_s(self):
        return self.t

    def wait(self, timeout_s):
        self.timeouts.append(timeout_s)
        self.t += max(0.0, timeout_s)

    def read(self, timeout_s):
        self.timeouts.append(timeout_s)
        if not self.realtime:
            out, self.queue = self.queue[:7], self.queue[7:]  # small batches
            self.ended = not self.queue
            return out
        self.t += timeout_s
        out = [s for s in self.queue if s.t_s <= self.t]
        self.queue = self.queue[len(out):]
        self.ended = not self.queue and self.t >= self.end_s
        return out


# ---- states and ages ----

def test_never_heard_is_missing():
    f = FrameAssembler(ROBOT).frame(5.0)
    assert f.state == ("missing",) * 4 and f.degraded and f.seq == 0
    assert np.isnan(f.euler_deg).all() and np.isnan(f.age_ms).all()
    assert f.euler_deg.shape == (4, 3) and f.euler_deg.dtype == np.float64
    assert f.drops.tolist() == [0] * 4 and f.status.dtype == np.uint8


def test_fresh_samples_are_ok_with_their_ages():
    a = FrameAssembler(ROBOT, max_age_ms=20.0)
    for p in range(4):
        a.add(euler(1.000 + 0.002 * p, p, (10.0 * p, -5.0, 170.0 + p)))
    f = a.frame(1.010)
    assert f.state == ("ok",) * 4 and not f.degraded
    np.testing.assert_allclose(f.age_ms, [10.0, 8.0, 6.0, 4.0], atol=1e-9)
    np.testing.assert_array_equal(f.euler_deg, [[10.0 * p, -5.0, 170.0 + p] for p in range(4)])
    assert isinstance(f, Frame) and f.t_s == 1.010


def test_stale_after_max_age_ms_but_angles_still_given():
    a = FrameAssembler(ROBOT, max_age_ms=30.0)
    for p in range(4):
        a.add(euler(1.0, p, (p, p, p)))
    a.add(euler(1.05, 2, (7.0, 8.0, 9.0)))
    f = a.frame(1.0 + 0.0299)
    assert f.state == ("ok",) * 4
    f = a.frame(1.0 + 0.0301)
    assert f.state == ("stale", "stale", "ok", "stale") and f.degraded
    np.testing.assert_array_equal(f.euler_deg[0], [0.0, 0.0, 0.0])  # the last angles, flagged
    np.testing.assert_array_equal(f.euler_deg[2], [7.0, 8.0, 9.0])
    assert [s.state for s in f.sensors] == list(f.state)
    f = a.frame(10.0)  # never silently reused: still stale ten seconds on
    assert f.state == ("stale",) * 4 and f.age_ms[0] == pytest.approx(9000.0)


def test_default_max_age_and_only_one_sensor_missing():
    a = FrameAssembler(ROBOT)
    assert a.max_age_ms == DEFAULT_MAX_AGE_MS
    for p in (0, 1, 3):
        a.add(euler(2.0, p))
    f = a.frame(2.0 + DEFAULT_MAX_AGE_MS / 2000)
    assert f.state == ("ok", "ok", "missing", "ok") and f.degraded
    assert np.isnan(f.euler_deg[2]).all() and not np.isnan(f.euler_deg[[0, 1, 3]]).any()


def test_a_node_timeout_frame_marks_the_sensor_stale_and_keeps_its_last_angles():
    a = FrameAssembler(ROBOT)
    for p in range(4):
        a.add(euler(1.0, p, (10.0, 20.0, 30.0), counter=41))
    # the node's timeout frame (firmware/node/README.md): zero angles, the last counter repeated
    a.add(euler(1.0005, 1, (0.0, 0.0, 0.0), counter=41, status=STATUS_SENSOR_TIMEOUT | STATUS_CHECKSUM_ERRORS))
    f = a.frame(1.001)
    assert f.state == ("ok", "stale", "ok", "ok") and f.degraded
    assert f.status.tolist() == [0, STATUS_SENSOR_TIMEOUT | STATUS_CHECKSUM_ERRORS, 0, 0]
    np.testing.assert_array_equal(f.euler_deg[1], [10.0, 20.0, 30.0])  # not the frame's zeros
    assert f.age_ms[1] == pytest.approx(1.0)  # the age of the last real sample
    assert a.timeout_frames.tolist() == [0, 1, 0, 0] and f.sensors[1].checksum_flagged == 1
    a.add(euler(1.002, 1, (11.0, 21.0, 31.0), counter=42))  # the node hears its WT901 again
    f = a.frame(1.003)
    assert f.state == ("ok",) * 4 and f.drops.tolist() == [0] * 4 and f.sensors[1].duplicates == 0
    assert f.sensors[1].samples == 2


def test_timeout_frames_alone_leave_a_sensor_missing():
    a = FrameAssembler(ROBOT)
    a.add(euler(1.0, 2, (0.0, 0.0, 0.0), counter=255, status=STATUS_SENSOR_TIMEOUT))  # never a sample
    a.add(euler(1.1, 2, (5.0, 5.0, 5.0), counter=0))  # the first real one follows: no gap
    assert a.frame(1.1).drops.tolist() == [0] * 4
    b = FrameAssembler(ROBOT)
    b.add(euler(1.0, 2, (0.0, 0.0, 0.0), counter=255, status=STATUS_SENSOR_TIMEOUT))
    f = b.frame(1.0)
    assert f.state[2] == "missing" and np.isnan(f.euler_deg[2]).all() and f.status[2] == STATUS_SENSOR_TIMEOUT


def test_status_passes_through_and_checksum_flags_are_counted():
    a = FrameAssembler(ROBOT)
    a.add(euler(1.0, 0, status=STATUS_CHECKSUM_ERRORS))
    a.add(euler(1.01, 0, status=STATUS_CHECKSUM_ERRORS | 4))
    a.add(Sample(1.011, 0, "quaternion", (1.0, 0.0, 0.0, 0.0), None, 0))  # carries no status: keeps it
    a.add(euler(1.0, 3, status=0))
    f = a.frame(1.02)
    assert f.status.tolist() == [STATUS_CHECKSUM_ERRORS | 4, 0, 0, 0]
    assert [s.checksum_flagged for s in f.sensors] == [2, 0, 0, 0]
    assert [s.samples for s in f.sensors] == [3, 0, 0, 1]


def test_quaternions_are_converted_and_gyro_accel_kept_apart():
    rng = np.random.default_rng(4)
    q = rng.normal(size=(4, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    a = FrameAssembler(ROBOT)
    for p in range(4):
        a.add(Sample(1.0, p, "quaternion", tuple(q[p]), None, 0))
    a.add(euler(1.0, 1, (5.0, 6.0, 7.0)))  # the latest orientation wins, whatever its kind
    a.add(Sample(1.2, 2, "gyro", (1.0, 2.0, 3.0), 9, 0))  # not an orientation: no change of age
    a.add(Sample(1.2, 3, "accel", (0.0, 0.0, 1.0), 9, 0))
    f = a.frame(1.01)
    expected = reference.euler_deg_from_matrix(reference.matrix_from_quaternion(q))
    np.testing.assert_allclose(f.euler_deg[[0, 2, 3]], expected[[0, 2, 3]], atol=1e-12)
    np.testing.assert_array_equal(f.euler_deg[1], [5.0, 6.0, 7.0])
    np.testing.assert_allclose(f.age_ms, 10.0)
    np.testing.assert_array_equal(a.gyro_dps[2], [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(a.accel_g[3], [0.0, 0.0, 1.0])
    assert np.isnan(a.gyro_dps[0]).all()


def test_samples_for_platforms_the_robot_lacks_are_ignored():
    a = FrameAssembler(ROBOT)
    a.add(euler(1.0, 4))
    a.add(euler(1.0, -1))
    assert a.samples_ignored == 2 and a.frame(1.0).state == ("missing",) * 4


# ---- drops ----

def test_counter_gaps_are_drops_with_wrap_at_256():
    a = FrameAssembler(ROBOT)
    t = iter(np.arange(1000) * 0.01)
    for c in [250, 251, 252, 253, 254, 255, 0, 1, 2]:  # through the wrap: no drop
        a.add(euler(next(t), 0, counter=c))
    assert a.frame(10.0).drops.tolist() == [0, 0, 0, 0]
    for c in [254, 1]:  # 255 and 0 lost across the wrap
        a.add(euler(next(t), 1, counter=c))
    for c in [10, 13, 13, 14, 100]:  # 11, 12 lost; 13 twice; 15..99 lost
        a.add(euler(next(t), 2, counter=c))
    a.add(euler(next(t), 3, counter=None))  # no counter: nothing to count
    a.add(euler(next(t), 3, counter=None))
    f = a.frame(11.0)
    assert f.drops.tolist() == [0, 2, 2 + 85, 0]
    assert [s.duplicates for s in f.sensors] == [0, 0, 1, 0]
    assert [s.drops for s in f.sensors] == f.drops.tolist()


def test_gyro_counters_do_not_count_as_orientation_drops():
    a = FrameAssembler(ROBOT)
    for k in range(10):
        a.add(euler(0.01 * k, 0, counter=k))
        if k % 5 == 0:
            a.add(Sample(0.01 * k, 0, "gyro", (0.0, 0.0, 0.0), k, 0))
    assert a.frame(0.1).drops.tolist() == [0, 0, 0, 0]


def test_frames_are_numbered_and_hold_copies():
    a = FrameAssembler(ROBOT)
    a.add(euler(1.0, 0, (1.0, 1.0, 1.0)))
    f0 = a.frame(1.0)
    a.add(euler(1.01, 0, (2.0, 2.0, 2.0), counter=5))
    f1 = a.frame(1.01)
    assert (f0.seq, f1.seq) == (0, 1)
    assert f0.euler_deg[0].tolist() == [1.0, 1.0, 1.0] and f1.euler_deg[0].tolist() == [2.0, 2.0, 2.0]


@pytest.mark.parametrize("rate_hz, max_age_ms", [(0, 50), (-1, 50), (math.inf, 50), (100, 0), (100, -5)])
def test_bad_parameters(rate_hz, max_age_ms):
    with pytest.raises(ValueError):
        FrameAssembler(ROBOT, rate_hz=rate_hz, max_age_ms=max_age_ms)


def test_rates_over_the_last_half_second_to_second():
    a = FrameAssembler(ROBOT)
    f = None
    for k in range(300):  # 3 s: P0 at 100 Hz, P1 at 50 Hz for the first 1.5 s then silent
        t = 0.01 * k
        a.add(euler(t, 0))
        if k % 2 == 0 and t < 1.5:
            a.add(euler(t, 1))
        f = a.frame(t)
        if k == 20:
            assert math.isnan(f.sensors[0].rate_hz)  # not yet half a second
    assert f.sensors[0].rate_hz == pytest.approx(100.0, rel=0.03)
    assert f.sensors[1].rate_hz == 0.0 and f.sensors[1].state == "stale"
    assert math.isnan(f.sensors[2].rate_hz) or f.sensors[2].rate_hz == 0.0


# ---- the tick driver ----

def steady(rate_hz, seconds, platforms=range(4), start=0.0, first=0):
    """Samples k = first, first + 1, ... of every platform at rate_hz from ``start`` (counter k % 256)."""
    n = int(round(seconds * rate_hz))
    return [euler(start + k / rate_hz + 0.0003 * p, p, (float(first + k), float(p), 0.0), counter=(first + k) % 256)
            for k in range(n) for p in platforms]


def test_realtime_driver_never_asks_to_wait_past_one_period():
    a = FrameAssembler(ROBOT, rate_hz=100.0)
    src = ClockSource(steady(100.0, 1.0), end_s=1.0)
    got = list(frames(src, a))
    assert src.timeouts and max(src.timeouts) <= a.period_s + 1e-12 and min(src.timeouts) >= 0.0
    ticks = np.array([f.t_s for f in got])
    assert np.all(np.diff(ticks) >= a.period_s - 1e-9)  # one frame per tick
    assert 95 <= len(got) <= 101
    assert all(f.state == ("ok",) * 4 for f in got[1:])
    assert [f.seq for f in got] == list(range(len(got)))


def test_realtime_driver_gives_every_row_of_a_replay_a_frame():
    """A CSV replay: every sensor's sample of row k at the same time. The first row is there at
    the clock's start: it is a frame of its own, not overwritten by the second row at the first
    tick (a recording of the replay would lose it)."""
    rows = 30  # row 0 at the start, row k a little before the tick k periods later
    samples = [euler(max(0.0, k * 0.01 - 0.0005), p, (float(k), 0.0, 0.0)) for k in range(rows) for p in range(4)]
    got = list(frames(ClockSource(samples, end_s=samples[-1].t_s), FrameAssembler(ROBOT, rate_hz=100.0)))
    assert [f.euler_deg[0, 0] for f in got] == [float(k) for k in range(rows)]
    assert got[0].t_s == 0.0 and got[0].state == ("ok",) * 4


class EarlyWakeSource(ClockSource):
    """Its wait returns after at most 4 ms (a source woken by its data), so that it can end between ticks."""

    def wait(self, timeout_s):
        super().wait(min(timeout_s, 0.004))


def test_realtime_driver_makes_a_last_frame_of_samples_after_the_last_tick():
    samples = steady(100.0, 0.1) + [euler(0.1032, p, (99.0, 0.0, 0.0)) for p in range(4)]
    src = EarlyWakeSource(samples, end_s=samples[-1].t_s)
    got = list(frames(src, FrameAssembler(ROBOT, rate_hz=100.0)))
    assert src.ended
    assert got[-1].euler_deg[:, 0].tolist() == [99.0] * 4  # the samples that came after the last tick
    assert got[-1].t_s > got[-2].t_s and [f.seq for f in got] == list(range(len(got)))


class StallingSource(ClockSource):
    """Its read at ``stall_at_s`` takes 60 ms after collecting what was due (the reading thread
    held up on a busy machine)."""

    stall_at_s = 0.2

    def read(self, timeout_s):
        out = super().read(timeout_s)
        if self.stall_at_s is not None and self.t >= self.stall_at_s:
            self.stall_at_s = None
            self.t += 0.060
        return out


def test_realtime_driver_reads_again_after_a_held_up_read_so_no_sensor_looks_stale():
    a = FrameAssembler(ROBOT, rate_hz=100.0, max_age_ms=50.0)
    got = list(frames(StallingSource(steady(100.0, 0.5), end_s=0.5), a))
    assert max(float(np.max(f.age_ms)) for f in got[1:]) < 15.0  # the samples that came during the stall are in
    assert all(f.state == ("ok",) * 4 for f in got[1:])
    gaps = np.diff([f.t_s for f in got])
    assert gaps.max() == pytest.approx(0.07, abs=1e-6)  # the late frame: the ticks missed are skipped


def test_realtime_driver_skips_ticks_a_slow_consumer_missed():
    a = FrameAssembler(ROBOT, rate_hz=100.0)
    src = ClockSource(steady(100.0, 0.5), end_s=0.5)
    times, ticks = [], []
    for f in frames(src, a):
        times.append(f.t_s)
        ticks.append(f.tick)
        if len(times) == 10:
            src.t += 0.0351  # the consumer took 3.5 periods
    gaps = np.diff(times)
    assert np.diff(ticks).tolist() == [1] * 10 + [3] + [1] * (len(ticks) - 12)  # the late frame has its tick, 2 skipped
    assert gaps[9] == pytest.approx(0.0351)  # one late frame as soon as the consumer is back ...
    assert gaps[10] == pytest.approx(0.0049)  # ... then the next tick of the original schedule,
    assert np.all(np.abs(np.delete(gaps, [9, 10]) - 0.01) < 1e-9)  # no burst of catch-up frames
    ticks_after = np.array(times[11:])
    phase = (ticks_after - times[0]) / 0.01
    np.testing.assert_allclose(phase, np.round(phase), atol=0.02)  # on the original schedule


def test_fast_driver_ticks_on_the_recording_clock():
    a = FrameAssembler(ROBOT, rate_hz=50.0, max_age_ms=25.0)
    samples = steady(100.0, 0.2, start=1000.0) + steady(100.0, 0.2, start=1000.5, first=50)  # 0.3 s silent
    src = ClockSource(samples, realtime=False)
    got = list(frames(src, a))
    t0 = samples[0].t_s
    ticks = np.array([f.t_s for f in got])
    np.testing.assert_allclose(ticks, t0 + 0.02 * np.arange(len(got)), atol=1e-9)  # the first tick is t0
    assert ticks[-1] >= samples[-1].t_s - 1e-9  # the last frame holds the last samples
    for f in got:  # every frame holds exactly the samples up to its tick
        for p in range(4):
            heard = [s for s in samples if s.platform == p and s.t_s <= f.t_s + 1e-12]
            if heard:
                assert f.euler_deg[p, 0] == heard[-1].values[0]
            else:  # the first frame, at t0: only P0 had sent by then
                assert f is got[0] and p > 0 and f.state[p] == "missing"
    states = [f.state[0] for f in got]
    assert "stale" in states and states[-1] == "ok"
    silent = [f for f in got if 1000.2 + 0.025 < f.t_s < 1000.5]
    assert silent and all(f.state == ("stale",) * 4 and f.degraded for f in silent)
    assert got[-1].drops.tolist() == [30] * 4  # samples 20..49 never came


def test_fast_driver_on_an_empty_source_gives_no_frames():
    assert list(frames(ClockSource([], realtime=False), FrameAssembler(ROBOT))) == []


def test_frames_from_a_live_source_stay_within_one_period():
    """On a silent virtual bus each frame comes one period after the previous, never a long wait
    (bounded with a generous margin: this is not a speed test)."""
    a = FrameAssembler(ROBOT, rate_hz=50.0)
    with open_source(f"can:virtual:{uuid.uuid4().hex}", ROBOT) as src:
        waits = []
        t = time.monotonic()
        for f in frames(src, a):
            now = time.monotonic()
            waits.append(now - t)
            t = now
            if len(waits) == 15:
                break
    assert all(f_state == "missing" for f_state in f.state)
    assert max(waits) < a.period_s + 1.0


def test_a_frames_sensor_summaries_are_its_own_snapshot_made_when_read():
    """Frame.sensors is made on first reading from the frame's own copy of the counters: samples added
    after the frame do not change it; it is a sequence of SensorSummary like a tuple."""
    robot = Robot(modules=2)
    a = FrameAssembler(robot)
    for k in range(3):
        for p in range(2):  # P2 never heard
            a.add(Sample(k * 0.01, p, "euler", (1.0, 2.0, 3.0), k, 0))
    f = a.frame(0.025)
    a.add(Sample(0.03, 0, "euler", (1.0, 2.0, 3.0), 9, 0))  # a gap of 6: drops, after the frame
    assert f.state == ("ok", "ok", "missing") and f.degraded
    assert [s.samples for s in f.sensors] == [3, 3, 0] and [s.drops for s in f.sensors] == [0, 0, 0]
    assert len(f.sensors) == 3 and f.sensors[-1].state == "missing" and math.isnan(f.sensors[2].age_ms)
    assert f.sensors == tuple(f.sensors) and f.drops.tolist() == [0, 0, 0]
    g = a.frame(0.035)
    assert g.sensors[0].drops == 6 and g.sensors[0].samples == 4 and g.state is f.state  # one tuple per pattern
