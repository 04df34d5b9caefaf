"""Solving a calibration session: still poses found in a recording, checked, and solved.

Of the three "calibration session" modules this one *solves* a session (for ``apogee
calibrate`` and the live page alike); :mod:`server.calibration_live` *runs* one on the
station's live stream, :mod:`replay.sim.calibration_poses` *simulates* one. The result,
:class:`SessionResult`, is written as cal.json by :meth:`SessionResult.save` (the one writer).

The recording flow of ``apogee calibrate``: find the still intervals
(:mod:`estimator.calibration.static_detect`), name each by the axis that points up, check the
session (units, missing / duplicate poses, motion during a pose), then solve — the
seed's six-position formulas when exactly the six axis poses were held cleanly,
least squares over all poses otherwise (:mod:`estimator.calibration.fit`) — and judge
each pose by its residual. A session with a problem gives no calibration, only the
reasons.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from estimator.calibration.fit import (
    FULL_FIT_MIN_POSES,
    MIN_POSES,
    AccelCalibration,
    Calibration,
    fit_accel_calibration,
    pose_residuals_mg,
    six_position_calibration,
)
from estimator.calibration.static_detect import (
    AXIS_POSES,
    StillInterval,
    StillnessThresholds,
    classify_pose,
    find_still_intervals,
)
from estimator.math.constants import STANDARD_GRAVITY_MPS2

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class SessionLimits:
    """What a good session must meet."""

    clean_off_axis_deg: float = 5.0
    """Six-position formulas only when every pose's measured up is within this of its axis (°).
    The measured angle includes G's misalignment and b (up to ~3° for 2 % and 0.3 m/s²), so
    it cannot tell a misplaced pose from a misaligned sensor: the formulas assume the poses
    are exact (a cube on a level table)."""
    max_drift_deg: float = 1.0
    """Largest change of the up direction within one pose (first vs last quarter, °)."""
    merge_gap_s: float = 3.0
    """Still parts of the same pose closer than this are one pose interrupted by motion (s)."""
    same_pose_deg: float = 5.0
    """Two poses whose up directions are closer than this are the same orientation (°)."""
    max_residual_mg: float = 10.0
    """Largest pose residual accepted (mg)."""


@dataclass(slots=True, eq=False)
class PoseReport:
    """One pose of the session, as the calibrate table prints it."""

    pose: str
    """The axis pointing up (``"+x"`` …)."""
    off_axis_deg: float
    start_s: float
    stop_s: float
    samples: int
    accel_std_mg: float
    """Stillness: norm of the per-axis accelerometer std over the pose (mg)."""
    gyro_std_dps: float
    """Stillness: norm of the per-axis gyro std (°/s)."""
    accel_mean_mps2: FloatArray
    gyro_mean_rps: FloatArray
    residual_mg: float = math.nan
    verdict: str = ""

    def to_dict(self) -> dict[str, Any]:
        """The row of cal.json's ``session.poses`` (NaN → null)."""
        return {
            "pose": self.pose,
            "start_s": _number(self.start_s),
            "stop_s": _number(self.stop_s),
            "samples": self.samples,
            "accel_std_mg": _number(self.accel_std_mg),
            "gyro_std_dps": _number(self.gyro_std_dps),
            "off_axis_deg": _number(self.off_axis_deg),
            "residual_mg": _number(self.residual_mg),
            "verdict": self.verdict,
        }


@dataclass(slots=True, eq=False)
class SessionResult:
    """The session's poses, its calibration (None when rejected), and what is wrong with it."""

    poses: list[PoseReport]
    calibration: Calibration | None
    method: str
    """``"six-position"``, ``"least-squares"`` or ``"none"``."""
    problems: list[str] = field(default_factory=list)
    """Reasons the session is rejected (empty = accepted)."""
    warnings: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems and self.calibration is not None

    def cal_json_session(self) -> dict[str, Any]:
        """The ``session`` part of cal.json: method, warnings and the pose table (NaN → null)."""
        return {
            "method": self.method,
            "warnings": list(self.warnings),
            "poses": [p.to_dict() for p in self.poses],
        }

    def to_dict(self) -> dict[str, Any]:
        """The solve as JSON-ready data (``POST /api/calibration/solve``): verdict, problems, the
        pose table, and the calibration found (G, b, b_g in rad/s and °/s, rms residual) or None."""
        cal = self.calibration
        out: dict[str, Any] = {
            "ok": self.ok,
            "verdict": "GOOD" if self.ok else "REJECTED",
            "problems": list(self.problems),
            **self.cal_json_session(),
            "calibration": None,
        }
        if cal is not None:
            out["calibration"] = {
                "G": cal.accel.g_matrix.tolist(),
                "bias_mps2": cal.accel.bias_mps2.tolist(),
                "gyro_bias_rps": cal.gyro_bias_rps.tolist(),
                "gyro_bias_dps": np.degrees(cal.gyro_bias_rps).tolist(),
                "rms_residual_mg": _number(cal.accel.rms_residual_mg),
            }
        return out

    def save(self, path: Path, *, source: str) -> Path:
        """Write the accepted calibration as cal.json (:meth:`Calibration.save`, atomic) with this
        session's pose table; ValueError, naming the first problem, when the session was rejected."""
        if not self.ok or self.calibration is None:
            first = self.problems[0] if self.problems else "no calibration"
            raise ValueError(f"the session was rejected, nothing to save: {first}")
        return self.calibration.save(path, source=source, session=self.cal_json_session())


def _number(value: float) -> float | None:
    """JSON has no NaN: a missing value is null."""
    return float(value) if math.isfinite(value) else None


def _up(a: FloatArray) -> FloatArray:
    return a / np.linalg.norm(a)


def _angle_deg(a: FloatArray, b: FloatArray) -> float:
    return float(np.degrees(np.arccos(np.clip(_up(a) @ _up(b), -1.0, 1.0))))


def _report(parts: list[StillInterval], accel: FloatArray, gyro: FloatArray) -> PoseReport:
    idx = np.concatenate([np.arange(p.start, p.stop) for p in parts])
    a, w = accel[idx], gyro[idx]
    mean = a.mean(axis=0)
    pose, off = classify_pose(mean)
    return PoseReport(
        pose=pose,
        off_axis_deg=off,
        start_s=parts[0].start_s,
        stop_s=parts[-1].stop_s,
        samples=len(idx),
        accel_std_mg=float(np.linalg.norm(a.std(axis=0)) / STANDARD_GRAVITY_MPS2 * 1000),
        gyro_std_dps=float(np.degrees(np.linalg.norm(w.std(axis=0)))),
        accel_mean_mps2=mean,
        gyro_mean_rps=w.mean(axis=0),
    )


def check_units(accel_mps2: FloatArray, gyro_rps: FloatArray, gravity_mps2: float) -> list[str]:
    """Problems with the units of a recording: a still-ish accelerometer must read ≈ 1 g in m/s².

    Implements: median |a| within 20 % of g, else name the likely unit (g, mg, cm/s²);
    99th percentile of |ω| below 35 rad/s (2000 °/s), else the gyro is likely in °/s.
    """
    problems = []
    norm = float(np.median(np.linalg.norm(accel_mps2, axis=1)))
    if not 0.8 * gravity_mps2 < norm < 1.2 * gravity_mps2:
        guess = {1.0: "g", 1000.0: "mg", 980.665: "cm/s²"}
        likely = [u for s, u in guess.items() if 0.8 * s < norm < 1.2 * s]
        problems.append(
            f"wrong units: the accelerometer reads {norm:.4g} at rest, not ≈ {gravity_mps2:.2f} m/s²"
            + (f" (looks like {likely[0]})" if likely else "")
        )
    rate = float(np.percentile(np.linalg.norm(gyro_rps, axis=1), 99)) if len(gyro_rps) else 0.0
    if rate > 35.0:
        problems.append(
            f"wrong units: the gyro reaches {rate:.0f} rad/s in hand motion (> 2000 °/s); "
            "looks like °/s, not rad/s"
        )
    return problems


def solve_session(
    time_s: ArrayLike,
    accel_mps2: ArrayLike,
    gyro_rps: ArrayLike,
    *,
    gravity_mps2: float = STANDARD_GRAVITY_MPS2,
    thresholds: StillnessThresholds | None = None,
    limits: SessionLimits | None = None,
    min_still_s: float = 2.0,
) -> SessionResult:
    """Find, check and solve the poses of a calibration recording.

    Args:
        time_s: IMU times (s), shape (N,).
        accel_mps2, gyro_rps: raw (uncalibrated) readings in SI, shape (N, 3).
        gravity_mps2: local gravity (m/s²).
        thresholds: stillness limits (default: from the recording's noise floor).
        limits: session checks (:class:`SessionLimits`).
        min_still_s: shortest still interval counted as a pose (s).

    Returns:
        A :class:`SessionResult`; ``calibration`` is None and ``problems`` says why when the
        session is bad (pose missing, motion during a pose, duplicate poses, wrong units,
        residuals too large).
    """
    lim = limits or SessionLimits()
    t = np.asarray(time_s, dtype=np.float64)
    a = np.asarray(accel_mps2, dtype=np.float64)
    w = np.asarray(gyro_rps, dtype=np.float64)
    if len(t) < 10:
        return SessionResult([], None, "none", [f"only {len(t)} IMU samples in the recording"])
    problems = check_units(a, w, gravity_mps2)
    if problems:
        return SessionResult([], None, "none", problems)
    intervals = find_still_intervals(t, a, w, thresholds=thresholds, min_duration_s=min_still_s)
    if not intervals:
        return SessionResult(
            [],
            None,
            "none",
            [f"no still interval of >= {min_still_s:g} s found: hold each pose still longer"],
        )
    warnings: list[str] = []
    poses = _pose_reports(_group_interrupted(intervals, lim), a, w, lim, problems, warnings)
    _flag_duplicates(poses, lim, problems)
    on_axis, clean_six = _coverage(poses, lim, problems)
    if problems:
        for p in poses:
            p.verdict = p.verdict or "ok"
        return SessionResult(poses, None, "none", problems, warnings)
    try:
        accel_cal, method, unused = _fit_accel(poses, on_axis, clean_six, gravity_mps2, warnings)
    except ValueError as exc:
        return SessionResult(poses, None, "none", [str(exc)], warnings)
    _check_residuals(poses, unused, lim, problems)
    gyro_bias = _gyro_bias(poses, warnings)
    if problems:
        return SessionResult(poses, None, method, problems, warnings)
    cal = Calibration(accel=accel_cal, gyro_bias_rps=gyro_bias)
    return SessionResult(poses, cal, method, [], warnings)


def _group_interrupted(intervals: list[StillInterval], lim: SessionLimits) -> list[list[StillInterval]]:
    """Still intervals of the same pose with a short gap between them: one pose interrupted by motion."""
    groups: list[list[StillInterval]] = [[intervals[0]]]
    for iv in intervals[1:]:
        last = groups[-1][-1]
        same = classify_pose(iv.accel_mean_mps2)[0] == classify_pose(last.accel_mean_mps2)[0]
        if same and iv.start_s - last.stop_s < lim.merge_gap_s:
            groups[-1].append(iv)
        else:
            groups.append([iv])
    return groups


def _pose_reports(
    groups: list[list[StillInterval]],
    a: FloatArray,
    w: FloatArray,
    lim: SessionLimits,
    problems: list[str],
    warnings: list[str],
) -> list[PoseReport]:
    """One report per pose; motion between its still parts, or drift within one, is a problem."""
    poses: list[PoseReport] = []
    for group in groups:
        report = _report(group, a, w)
        moved = [
            _angle_deg(p.accel_mean_mps2, q.accel_mean_mps2) for p, q in zip(group, group[1:], strict=False)
        ]
        if moved and max(moved) > lim.max_drift_deg:
            problems.append(
                f"motion during pose {report.pose} ({report.start_s:.1f}–{report.stop_s:.1f} s): the device "
                f"moved {max(moved):.1f}° between its still parts; hold it still for the whole pose"
            )
            report.verdict = "moved"
        elif moved:
            warnings.append(
                f"pose {report.pose} ({report.start_s:.1f}–{report.stop_s:.1f} s) was interrupted by motion; "
                f"its still parts agree within {max(moved):.2f}°, used together"
            )
        # Slow drift within a still part.
        for part in group:
            q = max(1, part.samples // 4)
            drift = _angle_deg(a[part.start : part.start + q].mean(0), a[part.stop - q : part.stop].mean(0))
            if drift > lim.max_drift_deg and report.verdict != "moved":
                problems.append(
                    f"motion during pose {report.pose} ({part.start_s:.1f}–{part.stop_s:.1f} s): the up "
                    f"direction drifted {drift:.1f}° while it looked still"
                )
                report.verdict = "moved"
        poses.append(report)
    return poses


def _flag_duplicates(poses: list[PoseReport], lim: SessionLimits, problems: list[str]) -> None:
    """The same orientation held twice is a problem."""
    for i, p in enumerate(poses):
        for q in poses[i + 1 :]:
            if _angle_deg(p.accel_mean_mps2, q.accel_mean_mps2) < lim.same_pose_deg:
                problems.append(
                    f"duplicate poses: {p.pose} at {p.start_s:.1f}–{p.stop_s:.1f} s and {q.pose} at "
                    f"{q.start_s:.1f}–{q.stop_s:.1f} s are the same orientation; hold each pose once"
                )
                p.verdict = q.verdict = p.verdict or "duplicate"


def _coverage(
    poses: list[PoseReport], lim: SessionLimits, problems: list[str]
) -> tuple[dict[str, list[PoseReport]], bool]:
    """The poses cleanly on each axis, and whether the six-position formulas apply (each axis pose
    held once, cleanly, and too few others for least squares); missing poses are a problem."""
    held = {p.pose for p in poses}
    missing = [name for name in AXIS_POSES if name not in held]
    n = len(poses)
    on_axis: dict[str, list[PoseReport]] = {}
    for p in poses:
        if p.off_axis_deg <= lim.clean_off_axis_deg:
            on_axis.setdefault(p.pose, []).append(p)
    clean_six = n < FULL_FIT_MIN_POSES and all(len(on_axis.get(name, [])) == 1 for name in AXIS_POSES)
    if missing and n < FULL_FIT_MIN_POSES:
        problems.append(
            f"pose{'s' if len(missing) > 1 else ''} {', '.join(missing)} missing: found "
            f"{', '.join(p.pose for p in poses)}; hold all six axis poses (each axis up and down), "
            f"or at least {FULL_FIT_MIN_POSES} different orientations"
        )
    if n < MIN_POSES and not missing:
        problems.append(f"only {n} poses found; at least {MIN_POSES} are needed")
    return on_axis, clean_six


def _fit_accel(
    poses: list[PoseReport],
    on_axis: dict[str, list[PoseReport]],
    clean_six: bool,
    gravity_mps2: float,
    warnings: list[str],
) -> tuple[AccelCalibration, str, list[PoseReport]]:
    """The accelerometer fit: the six-position formulas or least squares; sets each pose's residual.

    Returns (calibration, method, the poses the formulas did not use). Raises ValueError when the
    least-squares fit cannot be made."""
    means = np.stack([p.accel_mean_mps2 for p in poses])
    unused: list[PoseReport] = []
    if clean_six:
        six = {name: on_axis[name][0] for name in AXIS_POSES}
        accel_cal = six_position_calibration(
            {name: p.accel_mean_mps2 for name, p in six.items()}, gravity_mps2=gravity_mps2
        )
        warnings.append(
            "six-position formulas: they assume each pose is exactly on its axis (a cube on a level "
            "table); 1° of placement error biases b by up to 0.09 m/s²"
        )
        unused = [p for p in poses if all(p is not q for q in six.values())]
        if unused:
            warnings.append(
                f"{len(unused)} pose(s) off the axes not used by the six-position formulas, only checked "
                f"against their result; hold {FULL_FIT_MIN_POSES}+ orientations for least squares"
            )
        residuals = pose_residuals_mg(means, accel_cal.g_matrix, accel_cal.bias_mps2, gravity_mps2)
        for p, r in zip(poses, residuals, strict=True):
            p.residual_mg = float(r)
        return accel_cal, "six-position", unused
    accel_cal = fit_accel_calibration(means, gravity_mps2=gravity_mps2)
    if accel_cal.gauge == "diagonal":
        warnings.append(
            f"{len(poses)} poses, not all on their axes: fitted scale factors and bias only (no "
            f"misalignment); hold {FULL_FIT_MIN_POSES}+ orientations for the full G"
        )
    for p, r in zip(poses, accel_cal.residuals_mg, strict=True):
        p.residual_mg = float(r)
    return accel_cal, "least-squares", unused


def _check_residuals(
    poses: list[PoseReport], unused: list[PoseReport], lim: SessionLimits, problems: list[str]
) -> None:
    """A pose whose residual exceeds the limit moved, or is not the orientation it looks like."""
    for p in poses:
        if abs(p.residual_mg) > lim.max_residual_mg:
            p.verdict = "residual"
            problems.append(
                f"pose {p.pose} ({p.start_s:.1f}–{p.stop_s:.1f} s): residual {p.residual_mg:+.1f} mg exceeds "
                f"{lim.max_residual_mg:g} mg — moved, or not the orientation it looks like"
            )
        else:
            p.verdict = "unused" if any(p is q for q in unused) else "ok"


def _gyro_bias(poses: list[PoseReport], warnings: list[str]) -> FloatArray:
    """The gyro bias: the poses' mean rates weighted by their sample counts (rad/s)."""
    weights = np.array([p.samples for p in poses], dtype=float)
    gyro_bias = (np.stack([p.gyro_mean_rps for p in poses]) * weights[:, None]).sum(0) / weights.sum()
    if np.degrees(np.linalg.norm(gyro_bias)) > 5.0:
        warnings.append(f"gyro bias {np.degrees(np.linalg.norm(gyro_bias)):.1f} °/s is large for a MEMS gyro")
    return gyro_bias
