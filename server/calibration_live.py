"""Running a calibration session live: raw IMU samples from the station, pose progress, solve, save.

The browser's guided six-position calibration (page ``/calibrate.html``). Of the three
"calibration session" modules this one *runs* a session on the station's live stream;
:mod:`estimator.calibration.session` *solves* one (shared with ``apogee calibrate``), and
:mod:`replay.sim.calibration_poses` *simulates* one (the tests' recordings).

The station's dispatcher hands every decoded IMU sample (raw, before any calibration
correction) to :meth:`LiveCalibration.add` — a row written into a preallocated ring under a
lock, nothing else on the receive path. The work is done when the page asks:
:meth:`LiveCalibration.live` runs the recording flow's own still detector
(:mod:`estimator.calibration.static_detect`) over the samples since the last reset and says
which poses have been held long enough; :meth:`LiveCalibration.solve` runs
:func:`estimator.calibration.session.solve_session` on them — the same thresholds, checks and
formulas as ``apogee calibrate``.
"""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from estimator.calibration.session import SessionLimits, SessionResult, solve_session
from estimator.calibration.static_detect import (
    AXIS_POSES,
    classify_pose,
    default_thresholds,
    find_still_intervals,
)
from estimator.math.constants import STANDARD_GRAVITY_MPS2
from estimator.samples import ImuSample


class LiveCalibration:
    """Raw IMU samples since the last reset, and the calibration solved from them.

    Args:
        capacity: most samples kept (the oldest are dropped and counted beyond it: 200 000 is
            33 min at 100 Hz, 3.3 min at 1 kHz).
        window_s: moving-window length of the still test (s), as ``apogee calibrate``.
        min_still_s: how long a pose must be held still to count (s), as ``apogee calibrate``.
        gravity_mps2: local gravity.
        min_refresh_s: :meth:`live` recomputes at most this often (s), however many pages poll,
            and waits at least 4× its last compute time between two computations.
    """

    def __init__(
        self,
        *,
        capacity: int = 200_000,
        window_s: float = 0.5,
        min_still_s: float = 2.0,
        gravity_mps2: float = STANDARD_GRAVITY_MPS2,
        min_refresh_s: float = 0.1,
    ) -> None:
        if capacity < 10:
            raise ValueError(f"LiveCalibration: capacity must be >= 10 samples, got {capacity}")
        self.capacity = capacity
        self.window_s = window_s
        self.min_still_s = min_still_s
        self.gravity_mps2 = gravity_mps2
        self.min_refresh_s = min_refresh_s
        self.limits = SessionLimits()
        self._rows = np.empty((capacity, 7))  # time_s, accel xyz, gyro xyz
        self._lock = threading.Lock()
        self._cache_lock = threading.Lock()
        self.reset()

    # -- receive path (dispatcher thread): O(1) -----------------------------------------------
    def add(self, sample: ImuSample) -> None:
        """Keep one raw IMU sample (the first IMU of the vehicle only; times must increase)."""
        if self._imu_id is None:
            self._imu_id = sample.source_id
        elif sample.source_id != self._imu_id:
            return
        t = sample.time_s
        with self._lock:
            if not t > self._last_time_s:
                self.skipped += 1
                return
            row = self._rows[self._count % self.capacity]
            row[0] = t
            row[1:4] = sample.accel_mps2
            row[4:7] = sample.gyro_rps
            self._count += 1
            self._last_time_s = t

    # -- control ----------------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the samples and the last result: a new session starts now."""
        with self._lock:
            self._count = 0
            self._last_time_s = -math.inf
            self._imu_id: int | None = None
            self.skipped = 0
            self.result: SessionResult | None = None
            self.started_wall_s = time.time()
        with self._cache_lock:
            self._cache: tuple[int, float, dict] | None = None
            self._compute_s = 0.0

    def _snapshot(self) -> tuple[np.ndarray, int]:
        with self._lock:
            n = self._count
            if n <= self.capacity:
                rows = self._rows[:n].copy()
            else:
                i = n % self.capacity
                rows = np.concatenate([self._rows[i:], self._rows[:i]])
        return rows, n

    def live(self, *, fresh: bool = False) -> dict[str, Any]:
        """What the page draws: the newest raw means, stillness, and each pose's progress.

        Implements the recording flow's pose rule on the samples so far: still intervals from
        :func:`find_still_intervals` (thresholds from the session's own noise floor), each named
        by :func:`classify_pose`; a pose is done when one of its still intervals, within
        ``SessionLimits.clean_off_axis_deg`` of its axis, lasts ``min_still_s``. The answer is
        cached (see ``min_refresh_s``) unless ``fresh``.
        """
        now = time.monotonic()
        with self._cache_lock:
            cache = self._cache
        # At most every min_refresh_s, and never more than a fifth of the time (long sessions at 1 kHz).
        refresh_s = max(self.min_refresh_s, 4.0 * self._compute_s)
        if not fresh and cache is not None and (cache[0] == self._count or now - cache[1] < refresh_s):
            return cache[2]
        rows, n = self._snapshot()
        out = self._progress(rows, n)
        self._compute_s = time.monotonic() - now
        with self._cache_lock:
            self._cache = (n, now, out)
        return out

    def _progress(self, rows: np.ndarray, n: int) -> dict[str, Any]:
        poses = {
            name: {"pose": name, "held_s": 0.0, "done": False, "off_axis_deg": None} for name in AXIS_POSES
        }
        out: dict[str, Any] = {
            "samples": n,
            "kept": len(rows),
            "dropped": max(0, n - self.capacity),
            "skipped": self.skipped,
            "rate_hz": None,
            "accel_mps2": None,
            "accel_norm_mps2": None,
            "gyro_rps": None,
            "gyro_dps": None,
            "accel_std_mps2": None,
            "gyro_std_dps": None,
            "still": False,
            "current_pose": None,
            "current_off_axis_deg": None,
            "still_for_s": 0.0,
            "min_still_s": self.min_still_s,
            "max_off_axis_deg": self.limits.clean_off_axis_deg,
            "thresholds": None,
            "poses": list(poses.values()),
            "done": 0,
        }
        if len(rows) < 3:
            return out
        t, a, w = rows[:, 0], rows[:, 1:4], rows[:, 4:7]
        span = t[-1] - t[0]
        out["rate_hz"] = (len(t) - 1) / span if span > 0 else None
        recent = t >= t[-1] - self.window_s
        a_now, w_now = a[recent].mean(axis=0), w[recent].mean(axis=0)
        out["accel_mps2"] = a_now.tolist()
        out["accel_norm_mps2"] = float(np.linalg.norm(a_now))
        out["gyro_rps"] = w_now.tolist()
        out["gyro_dps"] = np.degrees(w_now).tolist()
        a_std = float(np.linalg.norm(a[recent].std(axis=0)))
        w_std = float(np.linalg.norm(w[recent].std(axis=0)))
        out["accel_std_mps2"] = a_std
        out["gyro_std_dps"] = float(np.degrees(w_std))
        if np.linalg.norm(a_now) > 0:
            pose, off = classify_pose(a_now)
            out["current_pose"], out["current_off_axis_deg"] = pose, off
        th = default_thresholds(t, a, w, window_s=self.window_s)
        out["thresholds"] = {
            "accel_std_mps2": th.accel_std_mps2,
            "gyro_std_dps": float(np.degrees(th.gyro_std_rps)),
            "gyro_rate_dps": float(np.degrees(th.gyro_rate_rps)),
        }
        out["still"] = bool(
            a_std < th.accel_std_mps2 and w_std < th.gyro_std_rps and np.linalg.norm(w_now) < th.gyro_rate_rps
        )
        intervals = find_still_intervals(
            t, a, w, thresholds=th, window_s=self.window_s, min_duration_s=self.window_s
        )
        for iv in intervals:
            name, off = classify_pose(iv.accel_mean_mps2)
            p = poses[name]
            if off <= self.limits.clean_off_axis_deg and iv.duration_s > p["held_s"]:
                p["held_s"], p["off_axis_deg"] = iv.duration_s, off
            p["done"] = p["held_s"] >= self.min_still_s
        last = intervals[-1] if intervals else None
        # The interval still going on (it ends within a window of the newest sample).
        if last is not None and out["still"] and t[-1] - last.stop_s <= self.window_s:
            out["still_for_s"] = last.duration_s
        out["done"] = sum(p["done"] for p in poses.values())
        return out

    def solve(self) -> dict[str, Any]:
        """Solve the session so far (:func:`solve_session`); the result is kept for :meth:`save`."""
        rows, _ = self._snapshot()
        if len(rows) < 10:
            result = SessionResult(
                [], None, "none", [f"only {len(rows)} IMU samples so far: is the vehicle sending IMU data?"]
            )
        else:
            result = solve_session(
                rows[:, 0],
                rows[:, 1:4],
                rows[:, 4:7],
                gravity_mps2=self.gravity_mps2,
                limits=self.limits,
                min_still_s=self.min_still_s,
            )
        with self._lock:
            self.result = result
        return result.to_dict()

    def save(self, folder: Path, *, source: str = "live session") -> Path:
        """Write the last good result as cal.json into ``folder`` (created); ValueError without one."""
        result = self.result
        if result is None:
            raise ValueError("no calibration to save: solve the session first")
        if not result.ok:
            first = result.problems[0] if result.problems else "no calibration"
            raise ValueError(f"the last solve was rejected, nothing to save: {first}")
        folder.mkdir(parents=True, exist_ok=True)
        stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
        path = folder / f"cal-{stamp}.json"
        k = 1
        while path.exists():
            k += 1
            path = folder / f"cal-{stamp}-{k}.json"
        return result.save(path, source=source)
