"""The seed's filter as the design it was started from writes it, kept for comparison (``filter="seed"``).

A 4-state quaternion EKF (the ahrs/"textbook" form):

- model:  q_k = A q_{k−1},  A = I + Δt/2 · Ω(ω_m − b_g)  (the seed's first-order A), then normalised;
          P ← A P Aᵀ + Q,  Q = (σ_ω Δt / 2)² Ξ(q) Ξ(q)ᵀ
- measurement: the accelerometer as a gravity sensor after the seed's thrust model,
          z = f_m − T(t)/m(t) · a,   h(q) = −R(q)ᵀ (0, 0, g),   H = ∂h/∂q,   r = σ_f² I
          (in coast T = 0 and drag makes z point the wrong way — which is why this design fails there)
- velocity and position: strapdown with that attitude, v̇ = R f + g, no GPS, no barometer.

Gyro bias = pad mean (the seed's gyro model). The thrust model F(t) and m(t) come from
:class:`~estimator.config.EstimatorConfig` (none = a pure gravity sensor, like ahrs's EKF).
Headless only. Phases come from the same detector as the flight estimator, run on this state.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from estimator.config import EstimatorConfig
from estimator.eskf.alignment import detect_axis, initial_attitude, pad_window
from estimator.eskf.columns import ImuColumns, ThrustTable
from estimator.eskf.memory import PAD, PHASES, counters, new_memory
from estimator.eskf.phases import update_phase
from estimator.eskf.state_layout import NX, P_I, Q_I, V_I
from estimator.estimate import Estimate, FlightEvents
from estimator.jit import njit
from estimator.math import nbmath
from estimator.math import quaternion as quat
from estimator.math.constants import STANDARD_GRAVITY_MPS2
from estimator.math.euler import euler_from_quat
from estimator.samples import SensorLog

SEED_ACCEL_SIGMA_MPS2 = 0.5
"""The seed filter's accelerometer noise (m/s²), as a gravity sensor."""


class FirstOrderStart(NamedTuple):
    """What the seed filter starts from on the pad."""

    gyro_bias_rps: np.ndarray
    """(3,) the pad mean rate."""
    q0: np.ndarray
    """(4,) the pad attitude, q_nb."""
    axis_b: np.ndarray
    g0: float
    sigma_gyro_rps: float
    sigma_accel_mps2: float


class FirstOrderColumns(NamedTuple):
    """The seed filter's output, one row per IMU sample (phase −1: no row)."""

    q: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    phase: np.ndarray
    axial: np.ndarray


@njit(cache=True)
def _omega(w: np.ndarray) -> np.ndarray:
    """Ω(ω) with q̇ = ½ Ω(ω) q for q = (w, x, y, z), Hamilton, body rates."""
    p, q, r = w[0], w[1], w[2]
    o = np.empty((4, 4))
    o[0, 0], o[0, 1], o[0, 2], o[0, 3] = 0.0, -p, -q, -r
    o[1, 0], o[1, 1], o[1, 2], o[1, 3] = p, 0.0, r, -q
    o[2, 0], o[2, 1], o[2, 2], o[2, 3] = q, -r, 0.0, p
    o[3, 0], o[3, 1], o[3, 2], o[3, 3] = r, q, -p, 0.0
    return o


@njit(cache=True)
def first_order_kernel(
    imu: ImuColumns,
    start: FirstOrderStart,
    thrust: ThrustTable,
    prm: np.ndarray,
    mem: np.ndarray,
    out: FirstOrderColumns,
):
    """Run the seed filter over the IMU stream (see the module docstring)."""
    t, f, w = imu.time_s, imu.accel_mps2, imu.gyro_rps
    bias, axis_b, g0 = start.gyro_bias_rps, start.axis_b, start.g0
    sigma_g, sigma_f = start.sigma_gyro_rps, start.sigma_accel_mps2
    thrust_t, thrust_over_mass = thrust.time_s, thrust.accel_mps2
    out_q, out_p, out_v, out_phase, out_axial = out.q, out.pos, out.vel, out.phase, out.axial
    n = t.shape[0]
    q = start.q0.copy()
    P = np.eye(4) * 1e-4
    x = np.zeros(NX)
    R = np.empty((3, 3))
    fb = np.empty(3)
    fn = np.empty(3)
    wb = np.empty(3)
    last_t = -math.inf
    for i in range(n):
        ti = t[i]
        ok = math.isfinite(ti) and ti > last_t
        for c in range(3):
            ok = ok and math.isfinite(f[i, c]) and math.isfinite(w[i, c])
        if not ok:
            out_phase[i] = -1
            continue
        dt = ti - last_t if math.isfinite(last_t) else 0.0
        last_t = ti
        for c in range(3):
            wb[c] = w[i, c] - bias[c]
            fb[c] = f[i, c]
        if dt > 0.0 and dt < 1.0:
            A = np.eye(4) + 0.5 * dt * _omega(wb)
            qn = A @ q
            nbmath.q_normalize(qn)
            xi = np.empty((4, 3))
            xi[0, 0], xi[0, 1], xi[0, 2] = -q[1], -q[2], -q[3]
            xi[1, 0], xi[1, 1], xi[1, 2] = q[0], -q[3], q[2]
            xi[2, 0], xi[2, 1], xi[2, 2] = q[3], q[0], -q[1]
            xi[3, 0], xi[3, 1], xi[3, 2] = -q[2], q[1], q[0]
            Q = (sigma_g * dt * 0.5) ** 2 * (xi @ xi.T)
            P = A @ P @ A.T + Q
            q = qn
            # measurement: accelerometer minus the seed's thrust model, as a gravity sensor
            m = mem[0]
            tom = 0.0
            if m.phase != PAD and math.isfinite(m.liftoff_s):
                tom = np.interp(ti - m.liftoff_s, thrust_t, thrust_over_mass)
            z = np.empty(3)
            for c in range(3):
                z[c] = fb[c] - tom * axis_b[c]
            qw, qx, qy, qz = q[0], q[1], q[2], q[3]
            # h(q) = −Rᵀ(q) (0, 0, g) = −g · (third row of R)ᵀ
            h = np.empty(3)
            h[0] = -g0 * 2.0 * (qx * qz - qw * qy)
            h[1] = -g0 * 2.0 * (qy * qz + qw * qx)
            h[2] = -g0 * (1.0 - 2.0 * (qx * qx + qy * qy))
            H = np.empty((3, 4))
            H[0, 0], H[0, 1], H[0, 2], H[0, 3] = 2 * g0 * qy, -2 * g0 * qz, 2 * g0 * qw, -2 * g0 * qx
            H[1, 0], H[1, 1], H[1, 2], H[1, 3] = -2 * g0 * qx, -2 * g0 * qw, -2 * g0 * qz, -2 * g0 * qy
            H[2, 0], H[2, 1], H[2, 2], H[2, 3] = 0.0, 4 * g0 * qx, 4 * g0 * qy, 0.0
            S = H @ P @ H.T + np.eye(3) * sigma_f**2
            K = P @ H.T @ np.linalg.inv(S)
            q = q + K @ (z - h)
            nbmath.q_normalize(q)
            P = (np.eye(4) - K @ H) @ P
        # strapdown with this attitude
        nbmath.q_to_R(q, R)
        nbmath.mat_vec(R, fb, fn)
        fn[2] += g0
        for c in range(3):
            x[P_I + c] += x[V_I + c] * dt + 0.5 * fn[c] * dt * dt
            x[V_I + c] += fn[c] * dt
        if mem[0].phase == PAD:
            for c in range(3):
                x[P_I + c] = 0.0
                x[V_I + c] = 0.0
        for c in range(4):
            x[Q_I + c] = q[c]
        axial = fb[0] * axis_b[0] + fb[1] * axis_b[1] + fb[2] * axis_b[2]
        fnorm = math.sqrt(fb[0] ** 2 + fb[1] ** 2 + fb[2] ** 2)
        update_phase(mem, prm, ti, x, axial, fnorm, math.sqrt(wb[0] ** 2 + wb[1] ** 2 + wb[2] ** 2), g0)
        for c in range(4):
            out_q[i, c] = q[c]
        for c in range(3):
            out_p[i, c] = x[P_I + c]
            out_v[i, c] = x[V_I + c]
        out_phase[i] = mem[0].phase
        out_axial[i] = axial


def run_first_order(
    log: SensorLog, *, config: EstimatorConfig, progress: Callable[[float], None] | None = None
):
    """The seed filter over a whole flight, as an :class:`~estimator.estimate.Estimate`."""
    t = np.ascontiguousarray(log.imu_time_s, dtype=np.float64)
    f = np.ascontiguousarray(log.accel_mps2, dtype=np.float64)
    w = np.ascontiguousarray(log.gyro_rps, dtype=np.float64)
    good = np.all(np.isfinite(f), axis=1) & np.all(np.isfinite(w), axis=1) & np.isfinite(t)
    window = pad_window(t[good], f[good], w[good], min_duration_s=1.0)
    if window is None:
        sel = np.flatnonzero(good)[: max(1, min(100, int(good.sum())))]
    else:
        sel = np.flatnonzero(good)[window[0] : window[1]]
    f_pad = f[sel].mean(axis=0)
    bias = w[sel].mean(axis=0) if window is not None else np.zeros(3)
    axis = config.axis_b() if config.axis is not None else detect_axis(f_pad)
    az = config.launch_azimuth_deg
    q0, _ = initial_attitude(f_pad, axis, launch_azimuth_deg=az)
    params = config.kernel_params()
    g0 = STANDARD_GRAVITY_MPS2
    if config.thrust is not None and config.mass is not None:
        grid = np.arange(0.0, 60.0, 0.002)
        tom = np.asarray(config.thrust.thrust_n(grid), dtype=np.float64) / np.asarray(
            config.mass.mass_kg(grid), dtype=np.float64
        )
    else:
        grid = np.array([0.0, 1.0])
        tom = np.zeros(2)
    n = len(t)
    out_q = np.full((n, 4), np.nan)
    out_p = np.full((n, 3), np.nan)
    out_v = np.full((n, 3), np.nan)
    out_phase = np.full(n, -1, dtype=np.int64)
    out_axial = np.full(n, np.nan)
    mem = new_memory()
    mem[0]["g0"] = g0
    start = FirstOrderStart(
        bias, q0, axis, g0, max(params.gyro_noise_rps_rthz, 1e-4) * 10.0, SEED_ACCEL_SIGMA_MPS2
    )
    first_order_kernel(
        ImuColumns(t, f, w, np.full_like(f, np.nan)), start, ThrustTable(grid, tom), params.to_record(), mem,
        FirstOrderColumns(out_q, out_p, out_v, out_phase, out_axial),
    )  # fmt: skip
    if progress is not None:
        progress(1.0)
    keep = out_phase >= 0
    q = out_q[keep]
    euler = np.degrees(euler_from_quat(q)) if len(q) else np.zeros((0, 3))
    up = -quat_rotate_axis(q, axis)[:, 2]
    k = int(keep.sum())
    nan = np.full(k, np.nan)
    return Estimate(
        time_s=t[keep],
        q_nb=q,
        pos_ned_m=out_p[keep],
        vel_ned_mps=out_v[keep],
        phase=np.array([p.value for p in PHASES])[out_phase[keep]],
        tilt_deg=np.degrees(np.arccos(np.clip(up, -1.0, 1.0))),
        tilt_sigma_deg=nan,
        roll_deg=euler[:, 0],
        pitch_deg=euler[:, 1],
        yaw_deg=euler[:, 2],
        axial_accel_mps2=out_axial[keep],
        predicted_apogee_m=nan,
        predicted_apogee_s=nan,
        predicted_landing_ne_m=np.full((k, 2), np.nan),
        attitude_cov_rad2=np.full((k, 3, 3), np.nan),
        pos_sigma_m=np.full((k, 3), np.nan),
        vel_sigma_mps=np.full((k, 3), np.nan),
        row_kind=np.ones(k, dtype=np.int8),
        events=FlightEvents.from_memory(mem),
        counters=counters(mem),
        rocket_axis_b=axis,
        filter="seed",
        seed_accel_mps2=nan,
        measured_accel_mps2=nan,
        gps_time_s=np.asarray(log.gps_time_s, dtype=np.float64),
        gps_fuse=np.full((len(log.gps_time_s), 6, 4), np.nan),
        baro_time_s=np.asarray(log.baro_time_s, dtype=np.float64),
        baro_fuse=np.full((len(log.baro_time_s), 4), np.nan),
        max_speed_mps=float(mem[0]["max_speed_mps"]),
        max_accel_mps2=float(mem[0]["max_accel_mps2"]),
    )


def quat_rotate_axis(q: np.ndarray, axis_b: np.ndarray) -> np.ndarray:
    """The body vector ``axis_b`` in NED for each attitude of ``q`` (N, 4): (N, 3)."""
    return quat.rotate(q, np.broadcast_to(axis_b, (len(q), 3)))
