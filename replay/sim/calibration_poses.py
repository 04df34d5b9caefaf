"""Simulating a calibration session: an IMU held still in a series of poses, moved by hand between them.

Of the three "calibration session" modules this one *simulates* a session (the tests'
recordings); :mod:`estimator.calibration.session` *solves* one, :mod:`server.calibration_live`
*runs* one live.

The IMU data a team would record at the field table for ``apogee calibrate``: each pose
held for ``hold_s`` (the chosen body axis up, a random heading), hand motion between poses
(a smooth turn with a wobble and some linear acceleration), sensor errors from the seed's
model (``a_m = G a + b``, ``ω_m = ω + b_g``) and white noise. Optionally a bump in the
middle of one pose, which leaves the device turned by a few degrees — the "moved during a
pose" case. The truth (G, b, b_g) comes back beside the log.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from estimator.calibration.static_detect import AXIS_POSES
from estimator.math import quaternion as quat
from estimator.math.constants import STANDARD_GRAVITY_MPS2
from estimator.rocket_axis import AXIS_NAMES
from estimator.samples import SensorLog

FloatArray = NDArray[np.float64]

_UP_NED = np.array([0.0, 0.0, -1.0])


@dataclass(frozen=True, slots=True)
class CalibrationTruth:
    """The errors the session was made with, and where each pose is."""

    g_matrix: FloatArray
    accel_bias_mps2: FloatArray
    gyro_bias_rps: FloatArray
    pose_up_b: FloatArray
    """Unit up vector in body axes of each pose, shape (P, 3)."""
    pose_times_s: FloatArray
    """(start, stop) of each hold, shape (P, 2)."""


@dataclass(frozen=True, slots=True)
class _Segment:
    t0: float
    t1: float
    q0: FloatArray
    q1: FloatArray
    wobble_rad: float
    hand_accel_mps2: float


def _level_quaternion(up_b: FloatArray, yaw_rad: float) -> FloatArray:
    """q_nb with body vector ``up_b`` pointing NED up, then turned by ``yaw_rad`` about down."""
    up_b = up_b / np.linalg.norm(up_b)
    axis = np.cross(up_b, _UP_NED)
    s, c = np.linalg.norm(axis), float(up_b @ _UP_NED)
    angle = np.arctan2(s, c)
    flip = np.zeros(3) if c > 0 else np.array([np.pi, 0.0, 0.0])  # up_b already up, or straight down
    rotvec = flip if s < 1e-12 else axis / s * angle
    return quat.multiply(quat.exp([0.0, 0.0, yaw_rad]), quat.exp(rotvec))


def _slerp(q0: FloatArray, q1: FloatArray, s: FloatArray) -> FloatArray:
    d = quat.log(quat.multiply(quat.conjugate(q0), q1))
    return quat.multiply(q0, quat.exp(s[:, None] * d))


def _attitude_and_hand_accel(segments: Sequence[_Segment], t: FloatArray) -> tuple[FloatArray, FloatArray]:
    q = np.empty((len(t), 4))
    acc = np.zeros((len(t), 3))
    for seg in segments:
        sel = (t >= seg.t0) & (t <= seg.t1) if seg is segments[-1] else (t >= seg.t0) & (t < seg.t1)
        if not np.any(sel):
            continue
        tau = (t[sel] - seg.t0) / (seg.t1 - seg.t0)
        smooth = tau * tau * (3 - 2 * tau)
        qs = _slerp(seg.q0, seg.q1, smooth)
        if seg.wobble_rad:
            env = np.sin(np.pi * tau) ** 2
            wob = (
                seg.wobble_rad
                * env[:, None]
                * np.column_stack([np.sin(7 * tau), np.sin(11 * tau + 1), np.sin(5 * tau + 2)])
            )
            qs = quat.multiply(qs, quat.exp(wob))
        q[sel] = qs
        if seg.hand_accel_mps2:
            env = np.sin(2 * np.pi * tau)
            acc[sel] = seg.hand_accel_mps2 * env[:, None] * np.array([0.6, -0.5, 0.6])
    return q, acc


def simulate_calibration_session(
    poses: Sequence[str | ArrayLike] = AXIS_POSES,
    *,
    g_matrix: ArrayLike | None = None,
    accel_bias_mps2: ArrayLike = (0.0, 0.0, 0.0),
    gyro_bias_rps: ArrayLike = (0.0, 0.0, 0.0),
    hold_s: float = 8.0,
    move_s: float = 3.0,
    rate_hz: float = 100.0,
    accel_noise_mps2: float = 0.05,
    gyro_noise_rps: float = np.radians(0.1),
    placement_deg: float = 0.0,
    bump: tuple[int, float] | None = None,
    gravity_mps2: float = STANDARD_GRAVITY_MPS2,
    seed: int = 0,
) -> tuple[SensorLog, CalibrationTruth]:
    """An IMU recording of a calibration session, and its truth.

    Args:
        poses: each pose's up axis (``"+x"`` …) or an up vector in body axes.
        g_matrix: accelerometer G (default identity).
        accel_bias_mps2, gyro_bias_rps: b and b_g.
        hold_s: how long each pose is held still (s).
        move_s: hand motion between poses (s); the session starts and ends with a still pose.
        rate_hz: IMU rate (Hz).
        accel_noise_mps2, gyro_noise_rps: white-noise std per sample.
        placement_deg: random tilt of each pose off its axis, up to this (°) — imperfect placement.
        bump: ``(pose index, degrees)``: halfway through that pose the device is knocked and
            stays turned by that angle (motion during a pose).
        gravity_mps2: local gravity.
        seed: random seed (heading of each pose, placement, noise).
    """
    rng = np.random.default_rng(seed)
    g = np.eye(3) if g_matrix is None else np.asarray(g_matrix, dtype=np.float64)
    b = np.asarray(accel_bias_mps2, dtype=np.float64)
    bg = np.asarray(gyro_bias_rps, dtype=np.float64)
    ups = []
    for p in poses:
        v = np.array(AXIS_NAMES[p]) if isinstance(p, str) else np.asarray(p, dtype=np.float64)
        if placement_deg:
            tilt = rng.normal(size=3)
            tilt -= (tilt @ v) * v / (v @ v)
            v = quat.rotate(
                quat.exp(tilt / np.linalg.norm(tilt) * np.radians(rng.uniform(0, placement_deg))), v
            )
        ups.append(v / np.linalg.norm(v))
    quats = [_level_quaternion(u, rng.uniform(-np.pi, np.pi)) for u in ups]
    segments: list[_Segment] = []
    times = []
    t = 0.0
    for i, q in enumerate(quats):
        if i:
            segments.append(_Segment(t, t + move_s, quats[i - 1], q, np.radians(15.0), 1.5))
            t += move_s
        if bump is not None and bump[0] == i:
            knocked = quat.multiply(
                q, quat.exp(quat.rotate(quat.conjugate(q), [np.radians(bump[1]), 0.0, 0.0]))
            )
            half = hold_s / 2
            segments.append(_Segment(t, t + half, q, q, 0.0, 0.0))
            segments.append(_Segment(t + half, t + half + 0.4, q, knocked, 0.0, 0.5))
            segments.append(_Segment(t + half + 0.4, t + hold_s, knocked, knocked, 0.0, 0.0))
            quats[i] = knocked
        else:
            segments.append(_Segment(t, t + hold_s, q, q, 0.0, 0.0))
        times.append((t, t + hold_s))
        t += hold_s
    n = int(round(t * rate_hz)) + 1
    time_s = np.arange(n) / rate_hz
    q_nb, hand = _attitude_and_hand_accel(segments, time_s)
    h = 1e-4
    q_minus, _ = _attitude_and_hand_accel(segments, np.clip(time_s - h, 0.0, t))
    q_plus, _ = _attitude_and_hand_accel(segments, np.clip(time_s + h, 0.0, t))
    step = np.clip(time_s + h, 0.0, t) - np.clip(time_s - h, 0.0, t)
    omega_b = quat.log(quat.multiply(quat.conjugate(q_minus), q_plus)) / step[:, None]
    # Specific force: a − g in NED, into body axes.
    f_ned = hand - np.array([0.0, 0.0, gravity_mps2])
    f_b = quat.rotate(quat.conjugate(q_nb), f_ned)
    accel = f_b @ g.T + b + rng.normal(scale=accel_noise_mps2, size=(n, 3))
    gyro = omega_b + bg + rng.normal(scale=gyro_noise_rps, size=(n, 3))
    log = SensorLog(imu_time_s=time_s, accel_mps2=accel, gyro_rps=gyro)
    truth = CalibrationTruth(
        g_matrix=g, accel_bias_mps2=b, gyro_bias_rps=bg, pose_up_b=np.array(ups), pose_times_s=np.array(times)
    )
    return log, truth
