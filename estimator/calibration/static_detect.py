"""Still intervals in an IMU recording, and which body axis points up in each.

Implements the static detector of imu_tk (D. Tedaldi, A. Pretto, E. Menegatti, "A Robust
and Easy to Implement Method for IMU Calibration without External Equipments", ICRA
2014, §IV-A): a sample is still when the moving-window standard deviation of the
accelerometer (and here also of the gyro) stays below a threshold set from the noise
floor of the recording itself; runs of still samples longer than a minimum duration
are the still intervals. Also requires the gyro mean to be small (a slow, smooth turn
has a small standard deviation but a large rate).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

AXIS_POSES: tuple[str, ...] = ("+x", "-x", "+y", "-y", "+z", "-z")
"""Pose names: the body axis that points up."""


@dataclass(frozen=True, slots=True)
class StillnessThresholds:
    """Limits of the still-sample test (SI)."""

    accel_std_mps2: float
    """Largest window std of the accelerometer (norm of the per-axis stds, m/s²)."""
    gyro_std_rps: float
    """Largest window std of the gyro (norm of the per-axis stds, rad/s)."""
    gyro_rate_rps: float
    """Largest |window mean of the gyro| (rad/s): bias up to a few °/s, no turning."""


@dataclass(frozen=True, slots=True, eq=False)
class StillInterval:
    """One run of still samples ``[start, stop)``."""

    start: int
    stop: int
    start_s: float
    stop_s: float
    accel_mean_mps2: FloatArray
    accel_std_mps2: FloatArray
    gyro_mean_rps: FloatArray
    gyro_std_rps: FloatArray

    @property
    def samples(self) -> int:
        return self.stop - self.start

    @property
    def duration_s(self) -> float:
        return self.stop_s - self.start_s


def _moving_mean(x: FloatArray, half: int) -> FloatArray:
    """Centred moving mean over 2·half+1 samples (shrinking at the ends), per column."""
    n = len(x)
    c = np.vstack([np.zeros((1, x.shape[1])), np.cumsum(x, axis=0)])
    lo = np.clip(np.arange(n) - half, 0, n)
    hi = np.clip(np.arange(n) + half + 1, 0, n)
    return (c[hi] - c[lo]) / (hi - lo)[:, None]


def moving_std(x: ArrayLike, half_window: int) -> FloatArray:
    """Norm of the per-axis centred moving standard deviations, shape (N,).

    Implements: sqrt(Σ_axes (E[x²] − E[x]²)) over windows of 2·half_window+1 samples,
    on data centred by its overall mean (no cancellation for large offsets like 1 g).
    """
    arr = np.asarray(x, dtype=np.float64)
    arr = arr - arr.mean(axis=0)
    mean = _moving_mean(arr, half_window)
    mean_sq = _moving_mean(arr * arr, half_window)
    return np.sqrt(np.maximum(mean_sq - mean * mean, 0.0).sum(axis=1))


def _validate(time_s: ArrayLike, accel_mps2: ArrayLike, gyro_rps: ArrayLike) -> tuple[FloatArray, ...]:
    t = np.asarray(time_s, dtype=np.float64)
    a = np.asarray(accel_mps2, dtype=np.float64)
    w = np.asarray(gyro_rps, dtype=np.float64)
    n = len(t)
    if t.ndim != 1 or a.shape != (n, 3) or w.shape != (n, 3):
        raise ValueError(f"time_s {t.shape}, accel {a.shape}, gyro {w.shape}: expected (N,), (N, 3), (N, 3)")
    for name, arr in (("time_s", t), ("accel_mps2", a), ("gyro_rps", w)):
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name}: NaN or inf in the recording; drop those samples first")
    if n and np.any(np.diff(t) <= 0):
        raise ValueError("time_s: IMU sample times are not strictly increasing")
    return t, a, w


def default_thresholds(
    time_s: ArrayLike, accel_mps2: ArrayLike, gyro_rps: ArrayLike, *, window_s: float = 0.5
) -> StillnessThresholds:
    """Thresholds from the recording's own noise floor (as imu_tk sets them from its initial still period).

    Implements: floor = 5th percentile of the moving std (the quietest 5 % of windows —
    a calibration session is mostly still); threshold = 3 × floor, but at least
    0.02 m/s² and 0.2 °/s so that a very quiet sensor is not held to its rounding noise.
    Gyro rate limit: 3 °/s.
    """
    t, a, w = _validate(time_s, accel_mps2, gyro_rps)
    half = _half_window(t, window_s)
    accel_floor = float(np.percentile(moving_std(a, half), 5))
    gyro_floor = float(np.percentile(moving_std(w, half), 5))
    return StillnessThresholds(
        accel_std_mps2=max(3.0 * accel_floor, 0.02),
        gyro_std_rps=max(3.0 * gyro_floor, float(np.radians(0.2))),
        gyro_rate_rps=float(np.radians(3.0)),
    )


def _half_window(t: FloatArray, window_s: float) -> int:
    if len(t) < 2:
        return 0
    dt = float(np.median(np.diff(t)))
    return max(1, int(round(window_s / dt / 2)))


def find_still_intervals(
    time_s: ArrayLike,
    accel_mps2: ArrayLike,
    gyro_rps: ArrayLike,
    *,
    thresholds: StillnessThresholds | None = None,
    window_s: float = 0.5,
    min_duration_s: float = 2.0,
) -> list[StillInterval]:
    """The still intervals of a recording, in time order.

    A sample is still when, over the centred window of ``window_s``, the accelerometer
    and gyro stds are below the thresholds and |mean gyro| is below the rate limit.
    Runs of still samples are trimmed by half a window at each end (the window straddles
    the motion there) and kept when at least ``min_duration_s`` long.

    Args:
        time_s: IMU times (s), strictly increasing, shape (N,).
        accel_mps2, gyro_rps: raw readings, shape (N, 3) each (SI units).
        thresholds: limits; default :func:`default_thresholds` of this recording.
        window_s: moving-window length (s).
        min_duration_s: shortest interval kept (s).
    """
    t, a, w = _validate(time_s, accel_mps2, gyro_rps)
    if len(t) < 3:
        return []
    th = thresholds or default_thresholds(t, a, w, window_s=window_s)
    half = _half_window(t, window_s)
    still = (
        (moving_std(a, half) < th.accel_std_mps2)
        & (moving_std(w, half) < th.gyro_std_rps)
        & (np.linalg.norm(_moving_mean(w, half), axis=1) < th.gyro_rate_rps)
    )
    edges = np.diff(np.r_[0, still.astype(np.int8), 0])
    starts = np.flatnonzero(edges == 1)
    stops = np.flatnonzero(edges == -1)
    out = []
    for s, e in zip(starts, stops, strict=True):
        s, e = s + half, e - half
        if e - s < 2 or t[e - 1] - t[s] < min_duration_s:
            continue
        out.append(
            StillInterval(
                start=int(s),
                stop=int(e),
                start_s=float(t[s]),
                stop_s=float(t[e - 1]),
                accel_mean_mps2=a[s:e].mean(axis=0),
                accel_std_mps2=a[s:e].std(axis=0),
                gyro_mean_rps=w[s:e].mean(axis=0),
                gyro_std_rps=w[s:e].std(axis=0),
            )
        )
    return out


def classify_pose(accel_mean_mps2: ArrayLike) -> tuple[str, float]:
    """Which body axis points up, and how far off it the measured up is (°).

    Implements: up = a / |a| (a still accelerometer reads +g up); the pose is the
    signed axis with the largest |component|; the angle is acos(|up_i|).
    """
    a = np.asarray(accel_mean_mps2, dtype=np.float64)
    if a.shape != (3,) or not np.all(np.isfinite(a)) or np.linalg.norm(a) == 0:
        raise ValueError(f"accel_mean_mps2: expected a finite non-zero (3,) vector, got {a!r}")
    up = a / np.linalg.norm(a)
    i = int(np.argmax(np.abs(up)))
    name = ("+" if up[i] > 0 else "-") + "xyz"[i]
    return name, float(np.degrees(np.arccos(min(1.0, abs(up[i])))))
