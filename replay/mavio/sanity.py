"""Samples screened before the estimator: a time far ahead of the vehicle's clock, a value no sensor gives.

One forged or corrupted packet must not steer the estimator (issue 14). Two rules, the same for
the live path (:class:`SampleScreen`, one sample at a time, in ``server/ingest.py``) and the
headless path (:func:`screen_log`, on a whole :class:`~estimator.samples.SensorLog`):

* **Ahead of the clock.** Each stream (IMU, GPS, barometer) has its own clock: the median of the
  times of its previous ``window`` samples, moved on by the half-window it lags
  (:func:`clock_limit`). A sample more than ``ahead_s`` (plus ten of the stream's own intervals,
  for a slow stream) past that clock is *held back*; it is kept only when the stream confirms it
  — its next ``confirm`` samples are all past the same limit too (a real gap in the link: the
  samples after it come from the new time) — and otherwise counted and dropped as soon as one
  of them is not (one forged time stamp: the real stream goes on at the old time). A look-ahead
  measured in seconds instead would confirm a 2.5 s forgery on a 50 Hz barometer, whose next
  samples drift towards it.
  Live, the held sample waits for those next samples; headless, they are in the log already: both
  paths keep and drop exactly the same samples.
* **Out of the sensor's range.** Limits wider than any flight sensor, narrower than nonsense:
  accelerometer |a_i| ≤ 2000 m/s² (≈ 200 g, the widest MEMS high-g parts), gyro |ω_i| ≤ 35 rad/s
  (≈ 2000 °/s, the common full scale), magnetometer |B_i| ≤ 16 gauss (or NaN: none), pressure
  1–120,000 Pa (above the Kármán line to below the Dead Sea), GPS latitude ±90°, longitude ±180°,
  altitude −1,000–200,000 m MSL, each velocity component ≤ 2,000 m/s (MAVLink's GPS_RAW_INT speed
  tops out at 655 m/s). A sample with one value outside is counted and dropped.

The counts (:class:`ScreenCounts`) are in ``/api/status`` (``sanity``) and in ``apogee estimate``'s
summary.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from estimator.samples import BaroSample, GpsSample, ImuSample, Sample, SensorLog

__all__ = [
    "AHEAD_S",
    "ScreenCounts",
    "SampleScreen",
    "ahead_of_clock",
    "clock_limit",
    "baro_in_range",
    "gps_in_range",
    "imu_in_range",
    "screen_log",
]

AHEAD_S = 2.0
"""How far past a stream's clock (s) a sample may be before it needs confirming."""
WINDOW = 31
"""Samples in a stream's clock (the median of their times)."""
CONFIRM = 5
"""The samples after a held one that must all be past the same limit to confirm it."""
SLACK_INTERVALS = 10.0
"""The stream's own intervals added to ``AHEAD_S``: jitter, and a slow stream's spacing."""

ACCEL_LIMIT_MPS2 = 2000.0
GYRO_LIMIT_RPS = 35.0
MAG_LIMIT_GAUSS = 16.0
PRESSURE_RANGE_PA = (1.0, 120_000.0)
GPS_ALT_RANGE_M = (-1_000.0, 200_000.0)
GPS_SPEED_LIMIT_MPS = 2_000.0

_STREAMS = ("imu", "gps", "baro")


@dataclass(slots=True)
class ScreenCounts:
    """What the screen dropped, per stream (``ahead``: a time the clock never confirmed;
    ``out_of_range``: a value no sensor gives), and how many held samples it let through."""

    ahead: dict[str, int] = field(default_factory=lambda: dict.fromkeys(_STREAMS, 0))
    out_of_range: dict[str, int] = field(default_factory=lambda: dict.fromkeys(_STREAMS, 0))
    confirmed: int = 0
    """Samples held back (ahead of the clock) that the clock then confirmed: kept."""

    @property
    def dropped(self) -> int:
        return sum(self.ahead.values()) + sum(self.out_of_range.values())

    def to_dict(self) -> dict:
        return {
            "dropped": self.dropped,
            "ahead": dict(self.ahead),
            "out_of_range": dict(self.out_of_range),
            "confirmed": self.confirmed,
        }

    def summary(self) -> str:
        """One line for a CLI summary: ``12 dropped (ahead of the clock: imu 1; out of range: imu 11)``."""

        def part(counts: dict[str, int]) -> str:
            return ", ".join(f"{k} {v}" for k, v in counts.items() if v) or "none"

        return (
            f"{self.dropped} dropped (ahead of the clock: {part(self.ahead)}; "
            f"out of range: {part(self.out_of_range)})"
        )


# -- value ranges (pure, on arrays: one row per sample) ------------------------------------------------
def _rows(x) -> np.ndarray:
    """``x`` as a float (N, k) array, one row per sample (N = 0 too: ``reshape(0, -1)`` fails)."""
    x = np.asarray(x, dtype=float)
    return x.reshape(len(x), x.size // max(len(x), 1))


def _within(x: np.ndarray, limit: float) -> np.ndarray:
    """Rows whose every component is finite with |x_i| ≤ limit."""
    x = _rows(x)
    return np.all(np.abs(x) <= limit, axis=1)


def imu_in_range(accel_mps2: np.ndarray, gyro_rps: np.ndarray, mag_gauss: np.ndarray) -> np.ndarray:
    """Rows (N, 3) with |a_i| ≤ 2000 m/s², |ω_i| ≤ 35 rad/s, |B_i| ≤ 16 gauss or B all NaN."""
    mag = _rows(mag_gauss)
    no_mag = np.all(np.isnan(mag), axis=1)
    return (
        _within(accel_mps2, ACCEL_LIMIT_MPS2)
        & _within(gyro_rps, GYRO_LIMIT_RPS)
        & (no_mag | _within(mag, MAG_LIMIT_GAUSS))
    )


def gps_in_range(lat_deg, lon_deg, alt_m, vel_ned_mps) -> np.ndarray:
    """Fixes with |lat| ≤ 90°, |lon| ≤ 180°, alt in −1 km … 200 km, each known velocity
    component ≤ 2000 m/s (NaN = unknown is allowed: GPS_RAW_INT has no vertical speed)."""
    lat, lon, alt = (np.asarray(a, dtype=float) for a in (lat_deg, lon_deg, alt_m))
    vel = np.asarray(vel_ned_mps, dtype=float).reshape(len(lat), 3)
    vel_ok = np.all(np.isnan(vel) | (np.abs(vel) <= GPS_SPEED_LIMIT_MPS), axis=1)
    return (
        (np.abs(lat) <= 90.0)
        & (np.abs(lon) <= 180.0)
        & (alt >= GPS_ALT_RANGE_M[0])
        & (alt <= GPS_ALT_RANGE_M[1])
        & vel_ok
    )


def baro_in_range(pressure_pa) -> np.ndarray:
    """Readings with 1 Pa ≤ p ≤ 120,000 Pa."""
    p = np.asarray(pressure_pa, dtype=float)
    return (p >= PRESSURE_RANGE_PA[0]) & (p <= PRESSURE_RANGE_PA[1])


# -- the clock ------------------------------------------------------------------------------------------
def clock_limit(past, ahead_s: float = AHEAD_S) -> float:
    """The latest time a stream's next sample may carry without being held: its clock + ``ahead_s``.

    Implements: c = median(past) + ½(n − 1)·Δ, the median of the previous n sample times moved
    on by the half-window it lags behind (Δ = median of their intervals, ≥ 0); the limit is
    c + ahead_s + SLACK_INTERVALS·Δ, so that a slow stream (a 1 Hz radio IMU, 10 Hz GPS) is not
    "ahead" at every sample. No previous sample: no limit.

    ``past`` is any sequence of floats (the live screen's deque): the medians are taken in plain
    Python, as numpy's call overhead is most of the cost on 31 numbers, once per sample.
    """
    times = list(past)
    n = len(times)
    if n == 0:
        return math.inf
    med = _median(times)
    dt = max(_median([b - a for a, b in itertools.pairwise(times)]), 0.0) if n > 1 else 0.0
    return med + 0.5 * (n - 1) * dt + ahead_s + SLACK_INTERVALS * dt


def _median(values: list[float]) -> float:
    """The median as numpy's: the middle value, or the mean of the two middle values."""
    s = sorted(values)
    n = len(s)
    return s[n // 2] if n % 2 else 0.5 * (s[n // 2 - 1] + s[n // 2])


def ahead_of_clock(
    t: np.ndarray, *, ahead_s: float = AHEAD_S, window: int = WINDOW, confirm: int = CONFIRM
) -> tuple[np.ndarray, int]:
    """The samples of one stream (times ``t`` in arrival order) the clock never confirms.

    Sample i is *ahead* when ``t[i] > L_i``, the :func:`clock_limit` of ``t[i-window : i]`` (the
    first sample has none: never ahead), and *confirmed* when each of the ``confirm`` samples
    after it, ``t[i+1 : i+1+confirm]``, is past ``L_i`` too (fewer than ``confirm`` after it: not
    confirmed).

    Returns:
        (mask of ahead & ~confirmed: the samples to drop, how many ahead samples were confirmed).
    """
    t = np.asarray(t, dtype=float)
    n = len(t)
    out = np.zeros(n, dtype=bool)
    if n < 2:
        return out, 0
    limit = np.empty(n)
    limit[0] = np.inf
    for i in range(1, min(window, n)):  # the start: fewer than `window` samples before
        limit[i] = clock_limit(t[:i], ahead_s)
    if n > window:
        from numpy.lib.stride_tricks import sliding_window_view

        past = sliding_window_view(t[:-1], window)  # past[j] = t[j : j+window], before sample j+window
        steps = sliding_window_view(np.diff(t)[:-1], window - 1)  # their intervals
        # times in order (a recording's usual case): an odd window's median is its middle time
        middle = window % 2 == 1 and bool(np.all(t[1:] >= t[:-1]))
        half = window // 2
        med = np.empty(len(past))
        for start in range(0, len(past), 8192):  # in chunks: a median over a view copies (4 MB)
            stop = min(start + 8192, len(past))
            med[start:stop] = t[start + half : stop + half] if middle else np.median(past[start:stop], axis=1)
        # Δ ≥ 0, so med + ahead_s never exceeds the limit (in floating point too: rounding is
        # monotonic): the interval medians are needed only for the samples past it, a few
        limit[window:] = med + ahead_s
        rows = np.flatnonzero(t[window:] > limit[window:])
        for start in range(0, len(rows), 8192):
            j = rows[start : start + 8192]
            dt = np.maximum(np.median(steps[j], axis=1), 0.0)
            limit[window + j] = med[j] + 0.5 * (window - 1) * dt + ahead_s + SLACK_INTERVALS * dt
    ahead = np.flatnonzero(t > limit)
    for i in ahead.tolist():  # few: each is a gap or a forgery
        nxt = t[i + 1 : i + 1 + confirm]
        if len(nxt) < confirm or not np.all(nxt > limit[i]):
            out[i] = True
    return out, len(ahead) - int(np.count_nonzero(out))


def screen_log(log: SensorLog, counts: ScreenCounts | None = None) -> tuple[SensorLog, ScreenCounts]:
    """The log without the samples :class:`SampleScreen` would drop, and the counts.

    Per stream: first the value ranges, then the clock over the remaining samples (the order the
    live screen applies them).
    """
    counts = counts if counts is not None else ScreenCounts()
    counts_before = counts.dropped
    imu_ok = imu_in_range(log.accel_mps2, log.gyro_rps, log.mag_gauss)
    gps_ok = gps_in_range(log.gps_lat_deg, log.gps_lon_deg, log.gps_alt_m, log.gps_vel_ned_mps)
    baro_ok = baro_in_range(log.baro_pressure_pa)
    keep = {}
    for stream, ok, t in (
        ("imu", imu_ok, log.imu_time_s),
        ("gps", gps_ok, log.gps_time_s),
        ("baro", baro_ok, log.baro_time_s),
    ):
        counts.out_of_range[stream] += int(np.count_nonzero(~ok))
        idx = np.flatnonzero(ok)
        t_ok = np.asarray(t)[idx]
        drop, confirmed = ahead_of_clock(t_ok)
        counts.ahead[stream] += int(np.count_nonzero(drop))
        counts.confirmed += confirmed
        keep[stream] = idx[~drop]
    if counts_before == counts.dropped:
        return log, counts
    i, g, b = keep["imu"], keep["gps"], keep["baro"]
    return (
        dataclasses.replace(
            log,
            imu_time_s=log.imu_time_s[i],
            accel_mps2=log.accel_mps2[i],
            gyro_rps=log.gyro_rps[i],
            mag_gauss=log.mag_gauss[i],
            gps_time_s=log.gps_time_s[g],
            gps_lat_deg=log.gps_lat_deg[g],
            gps_lon_deg=log.gps_lon_deg[g],
            gps_alt_m=log.gps_alt_m[g],
            gps_vel_ned_mps=log.gps_vel_ned_mps[g],
            gps_fix_type=log.gps_fix_type[g],
            gps_satellites=log.gps_satellites[g],
            gps_h_acc_m=log.gps_h_acc_m[g],
            gps_v_acc_m=log.gps_v_acc_m[g],
            gps_vel_acc_mps=log.gps_vel_acc_mps[g],
            baro_time_s=log.baro_time_s[b],
            baro_pressure_pa=log.baro_pressure_pa[b],
            baro_temperature_c=log.baro_temperature_c[b],
        ),
        counts,
    )


# -- live -----------------------------------------------------------------------------------------------
def _stream(sample: Sample) -> str:
    if isinstance(sample, ImuSample):
        return "imu"
    if isinstance(sample, GpsSample):
        return "gps"
    if isinstance(sample, BaroSample):
        return "baro"
    raise TypeError(f"SampleScreen: {type(sample).__name__} is not a sensor sample")


def _floats(values) -> list[float]:
    return np.asarray(values, dtype=float).ravel().tolist()


def _all_within(values: np.ndarray, limit: float) -> bool:
    """One sample's :func:`_within`: every component finite with |x_i| ≤ limit (NaN fails)."""
    return all(abs(v) <= limit for v in _floats(values))


def _in_range(sample: Sample) -> bool:
    """One sample's :func:`imu_in_range` / :func:`gps_in_range` / :func:`baro_in_range`, in plain
    Python (the array functions cost ~40 µs of numpy overhead on a single row)."""
    if isinstance(sample, ImuSample):
        mag = _floats(sample.mag_gauss)
        return (
            _all_within(sample.accel_mps2, ACCEL_LIMIT_MPS2)
            and _all_within(sample.gyro_rps, GYRO_LIMIT_RPS)
            and (all(v != v for v in mag) or all(abs(v) <= MAG_LIMIT_GAUSS for v in mag))
        )
    if isinstance(sample, GpsSample):
        lat, lon, alt = float(sample.lat_deg), float(sample.lon_deg), float(sample.alt_m)
        return (
            abs(lat) <= 90.0
            and abs(lon) <= 180.0
            and GPS_ALT_RANGE_M[0] <= alt <= GPS_ALT_RANGE_M[1]
            and all(v != v or abs(v) <= GPS_SPEED_LIMIT_MPS for v in _floats(sample.vel_ned_mps))
        )
    p = float(sample.pressure_pa)
    return PRESSURE_RANGE_PA[0] <= p <= PRESSURE_RANGE_PA[1]


class _Clock:
    """One stream's clock and its held samples (the live form of :func:`ahead_of_clock`).

    A held sample waits for the ``confirm`` samples after it: all past its clock + ``ahead_s``, it
    is confirmed; the first that is not drops it. A later sample newer than a sample still held
    waits behind it (so that what is passed on stays in time order after a real gap), one older
    than every held sample — the real stream behind a forged time — is passed on at once.
    """

    def __init__(self, ahead_s: float, window: int, confirm: int) -> None:
        self.ahead_s, self.window, self.confirm = ahead_s, window, confirm
        self.times: deque[float] = deque(maxlen=window)
        self.queue: list[list] = []  # [sample, held, its clock + ahead_s, samples after it past that]

    def admit(self, sample: Sample, counts: ScreenCounts, stream: str) -> list[Sample]:
        t = sample.time_s
        for entry in self.queue:  # this sample is one of those after each held sample
            if entry[1]:
                if t > entry[2]:
                    entry[3] += 1
                    if entry[3] >= self.confirm:
                        counts.confirmed += 1
                        entry[1] = False
                else:
                    counts.ahead[stream] += 1
                    entry[0] = None
                    entry[1] = False
        limit = clock_limit(self.times, self.ahead_s)
        self.times.append(t)
        self.queue.append([sample, t > limit, limit, 0])
        out: list[Sample] = []
        still: list[list] = []
        oldest_held = math.inf
        for entry in self.queue:
            if entry[0] is None:
                continue
            if entry[1]:
                oldest_held = min(oldest_held, entry[0].time_s)
                still.append(entry)
            elif entry[0].time_s < oldest_held:
                out.append(entry[0])
            else:
                still.append(entry)
        self.queue = still
        return out

    @property
    def held(self) -> int:
        return len(self.queue)


class SampleScreen:
    """The live screen: :meth:`admit` one decoded sample, get the samples to pass on (none while
    it is held or when it is dropped; a held one with the sample that confirms it).

    Same rules and defaults as :func:`screen_log`; the counts are :attr:`counts`.
    """

    def __init__(self, *, ahead_s: float = AHEAD_S, window: int = WINDOW, confirm: int = CONFIRM) -> None:
        self.counts = ScreenCounts()
        self._params = (ahead_s, window, confirm)
        self._clocks = {s: _Clock(*self._params) for s in _STREAMS}

    def admit(self, sample: Sample) -> list[Sample]:
        stream = _stream(sample)
        if not _in_range(sample):
            self.counts.out_of_range[stream] += 1
            return []
        return self._clocks[stream].admit(sample, self.counts, stream)

    def held(self) -> int:
        """Samples waiting: for the clock to confirm them, or behind one that does."""
        return sum(c.held for c in self._clocks.values())

    def restart(self) -> None:
        """Forget the clocks (a replay seek, a vehicle reboot): the counts stay."""
        self._clocks = {s: _Clock(*self._params) for s in _STREAMS}
