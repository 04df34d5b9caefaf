"""The sample screen before the estimator (replay/mavio/sanity.py): forged times, absurd values.

The live screen (one sample at a time) and the headless one (a whole SensorLog) must keep and drop
the same samples: checked on one stream with link gaps, forged times and absurd values mixed in.
"""

from __future__ import annotations

import numpy as np
import pytest

from estimator.samples import BaroSample, GpsSample, ImuSample, SensorLog
from replay.mavio.sanity import SampleScreen, ahead_of_clock, screen_log


def imu_log(t, accel=None, gyro=None) -> SensorLog:
    n = len(t)
    a = np.tile([0.0, 0.0, -9.80665], (n, 1)) if accel is None else accel
    g = np.zeros((n, 3)) if gyro is None else gyro
    return SensorLog(imu_time_s=np.asarray(t, float), accel_mps2=a, gyro_rps=g)


def run_live(log: SensorLog) -> tuple[list[float], SampleScreen]:
    """The IMU rows one at a time in the log's order (the order they arrived in)."""
    screen = SampleScreen()
    kept: list[float] = []
    for i, t in enumerate(log.imu_time_s.tolist()):
        kept += [x.time_s for x in screen.admit(ImuSample(t, log.accel_mps2[i], log.gyro_rps[i]))]
    return kept, screen


def test_one_forged_future_time_is_dropped_and_the_clock_goes_on() -> None:
    t = np.arange(4000) / 400.0
    forged = np.insert(t, 2000, t[1999] + 1000.0)  # the packet: 10^9 µs ahead
    drop, confirmed = ahead_of_clock(forged)
    assert np.flatnonzero(drop).tolist() == [2000] and confirmed == 0
    out, counts = screen_log(imu_log(forged))
    assert np.array_equal(out.imu_time_s, t) and counts.ahead["imu"] == 1 and counts.dropped == 1
    kept, screen = run_live(imu_log(forged))
    assert kept == t.tolist() and screen.counts.ahead["imu"] == 1 and screen.held() == 0


def test_a_real_gap_in_the_link_is_confirmed_by_the_samples_after_it() -> None:
    t = np.concatenate([np.arange(400) / 400.0, 8.0 + np.arange(400) / 400.0])  # 7 s without a packet
    out, counts = screen_log(imu_log(t))
    assert np.array_equal(out.imu_time_s, t) and counts.dropped == 0 and counts.confirmed > 0
    kept, screen = run_live(imu_log(t))
    assert kept == t.tolist() and screen.counts.dropped == 0


def test_a_few_seconds_ahead_is_held_and_one_second_is_not() -> None:
    t = np.arange(800) / 400.0
    for jump, dropped in ((1.0, 0), (2.5, 1), (30.0, 1)):
        forged = np.insert(t, 400, t[399] + jump)
        assert int(ahead_of_clock(forged)[0].sum()) == dropped, jump


@pytest.mark.parametrize(
    ("column", "row"),
    [
        ("accel", [1e38, 0.0, -9.8]),
        ("accel", [0.0, 0.0, -2500.0]),
        ("gyro", [0.0, 40.0, 0.0]),
    ],
)
def test_imu_values_no_sensor_gives_are_dropped(column, row) -> None:
    n = 1000
    t = np.arange(n) / 400.0
    accel = np.tile([0.0, 0.0, -9.80665], (n, 1))
    gyro = np.zeros((n, 3))
    bad = np.arange(100, 1000, 10)  # 90 rows
    (accel if column == "accel" else gyro)[bad] = row
    out, counts = screen_log(imu_log(t, accel, gyro))
    assert len(out.imu_time_s) == n - len(bad) and counts.out_of_range["imu"] == len(bad)
    assert np.all(np.abs(out.accel_mps2) < 2000) and np.all(np.abs(out.gyro_rps) < 35)
    _, screen = run_live(imu_log(t, accel, gyro))
    assert screen.counts.out_of_range["imu"] == len(bad)


def test_the_edges_of_the_ranges_pass() -> None:
    screen = SampleScreen()
    z = np.zeros(3)
    keep = [
        ImuSample(0.0, np.array([2000.0, -2000.0, 0.0]), np.array([35.0, -35.0, 0.0])),
        BaroSample(0.0, 1.0),
        BaroSample(0.1, 120_000.0),
        GpsSample(0.0, 90.0, -180.0, -1000.0, np.array([2000.0, -2000.0, np.nan])),
    ]
    drop = [
        ImuSample(0.1, np.array([2000.1, 0.0, 0.0]), z),
        ImuSample(0.2, z, z, mag_gauss=np.array([20.0, 0.0, 0.0])),
        ImuSample(0.3, np.array([np.nan, 0.0, 0.0]), z),  # (NaN is no reading)
        BaroSample(0.2, 0.5),
        BaroSample(0.3, 2e5),
        GpsSample(0.1, 91.0, 0.0, 0.0),
        GpsSample(0.2, 0.0, 181.0, 0.0),
        GpsSample(0.3, 0.0, 0.0, 3e5),
        GpsSample(0.4, 0.0, 0.0, 0.0, np.array([0.0, 0.0, 5000.0])),
        GpsSample(0.5, np.inf, 0.0, 0.0),
    ]
    assert all(screen.admit(s) == [s] for s in keep)
    assert all(screen.admit(s) == [] for s in drop)
    assert screen.counts.out_of_range == {"imu": 3, "gps": 5, "baro": 2}


def test_live_and_headless_keep_the_same_samples() -> None:
    rng = np.random.default_rng(14)
    t = np.cumsum(rng.uniform(0.001, 0.004, 20_000))
    t[rng.choice(len(t), 5, replace=False)] += 3.0  # link gaps: everything after is later
    t = np.sort(t)
    forged_at = rng.choice(len(t), 40, replace=False)
    t_arrival = t.copy()
    t_arrival[forged_at] += rng.uniform(2.5, 1e6, 40)  # forged times, in arrival order
    accel = np.tile([0.0, 0.0, -9.80665], (len(t), 1))
    accel[rng.choice(len(t), 30, replace=False), 0] = 1e38
    drop, _ = ahead_of_clock(t_arrival)
    assert set(np.flatnonzero(drop)) <= set(forged_at.tolist()) and drop.sum() >= 35
    log = imu_log(t_arrival, accel)  # in arrival (file) order, as a reader that screens first sees it
    kept, screen = run_live(log)
    out, counts = screen_log(log)
    assert sorted(kept) == sorted(out.imu_time_s.tolist())
    assert counts.to_dict() == screen.counts.to_dict()


def test_ordered_times_live_and_headless_agree_on_gaps_and_a_forged_tail() -> None:
    """Times in order (the headless clock takes the window's middle time as its median): the link
    gaps are confirmed by the samples after them, a jump in the last few samples is not."""
    rng = np.random.default_rng(15)
    t = np.cumsum(rng.uniform(0.001, 0.004, 12_000))
    gaps = rng.choice(np.arange(100, 11_000), 6, replace=False)
    for i in gaps:
        t[i:] += 4.0  # a link gap: everything after it is later
    t[-3:] += 50.0  # a jump the stream's end cannot confirm
    drop, confirmed = ahead_of_clock(t)
    assert confirmed >= len(gaps)  # each gap: the samples until the median passes it are ahead
    assert np.flatnonzero(drop).tolist() == [len(t) - 3, len(t) - 2, len(t) - 1]
    kept, screen = run_live(imu_log(t))
    out, counts = screen_log(imu_log(t))
    assert sorted(kept) == out.imu_time_s.tolist() == t[:-3].tolist()
    # live, the tail is still held waiting for the samples that would confirm it
    assert counts.confirmed == screen.counts.confirmed and counts.ahead["imu"] == screen.held() == 3
