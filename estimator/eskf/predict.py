"""Prediction: strapdown propagation of the nominal state and of the error covariance.

PX4 EKF2 order: ``predictState`` then ``predictCovariance``, once per IMU sample.

Nominal state (Solà §5.3, with the two-sample rules of Savage, "Strapdown inertial
navigation integration algorithm design", JGCD 1998):

    ω_k   = ω_m,k − b_g − s·a (aᵀ(ω_m,k − b_g))          gyro bias and roll-axis scale (a = rocket axis)
    Δθ    = ½(ω_{k−1} + ω_k) Δt  [+ Δt²/12 · ω_{k−1} × ω_k]   mid-point rate [+ coning]
    q_k   = q_{k−1} ⊗ Exp(Δθ)                             exact exponential of the rotation vector
    a_n   = ½(R_{k−1} f_{k−1} + R_k f_k) + g_n(h)          f = f_m − b_a, trapezoid in NED
    p_k   = p_{k−1} + v_{k−1} Δt + ½ a_n Δt²,   v_k = v_{k−1} + a_n Δt

The seed's model (``attitude_model = ATTITUDE_FIRST_ORDER``) replaces the attitude step by
``q_k = normalise((I + Δt/2·Ω(ω_k)) q_{k−1})``.

Error covariance, with the attitude error ``δθ`` in NED (``q_true = Exp(δθ) ⊗ q``; so the
roll rate does not appear in Φ), to first order in Δt:

    δθ' = −R δb_g − R a (aᵀω_m) δs          δv' = −[R f]× δθ − R δb_a          δp' = δv
    P ← Φ P Φᵀ + Q,   Φ = I + F Δt,
    Q = diag(σ_g² Δt I₃, σ_a² Δt I₃, 0, σ_bg² Δt I₃, σ_ba² Δt I₃, σ_s² Δt, σ_bb² Δt, σ_kb² Δt,
             σ_mn² Δt I₃, σ_h² Δt I₃)   (k_baro's and the magnetometer's only once they are on)

Φ is sparse (identity plus five blocks), so Φ P Φᵀ is formed in place, row- and then
column-block-wise, in ``O(9·NE)`` instead of ``O(NE³)``.
"""

from __future__ import annotations

import math

import numpy as np

from estimator.eskf.filter_state import FilterState, filter_state_around
from estimator.eskf.fuse_common import active_size
from estimator.eskf.memory import BARO_SCALE_LEARNING, BARO_SCALE_OFF, MAG_OFF, MAG_ON
from estimator.eskf.params import ATTITUDE_CONING, ATTITUDE_FIRST_ORDER, FilterParams
from estimator.eskf.state_layout import (
    BA_I,
    BG_I,
    DBA_I,
    DBB_I,
    DBG_I,
    DKB_I,
    DMB_I,
    DMN_I,
    DP_I,
    DSG_I,
    DTHETA_I,
    DV_I,
    P_I,
    Q_I,
    SG_I,
    V_I,
)
from estimator.jit import njit
from estimator.math import nbmath
from estimator.math.constants import EARTH_RADIUS_M, STANDARD_GRAVITY_MPS2

NOISE_PAD = 0
NOISE_FLIGHT = 1
NOISE_BOOST = 2


@njit(cache=True)
def corrected_gyro(x: np.ndarray, w_m: np.ndarray, axis_b: np.ndarray, out: np.ndarray) -> None:
    """out = ω_m − b_g − s·a (aᵀ(ω_m − b_g)): bias- and roll-scale-corrected rate (rad/s)."""
    s = x[SG_I]
    wx = w_m[0] - x[BG_I]
    wy = w_m[1] - x[BG_I + 1]
    wz = w_m[2] - x[BG_I + 2]
    along = s * (axis_b[0] * wx + axis_b[1] * wy + axis_b[2] * wz)
    out[0] = wx - along * axis_b[0]
    out[1] = wy - along * axis_b[1]
    out[2] = wz - along * axis_b[2]


@njit(cache=True)
def predict_kernel(
    state: FilterState,
    f_prev: np.ndarray,
    f_now: np.ndarray,
    w_now: np.ndarray,
    dt: float,
    noise_mode: int,
    extra_var: tuple[float, float],
    f_ned_out: np.ndarray,
) -> None:
    """Propagate ``state.x`` (NX,) and ``state.P`` (NE, NE) in place over one IMU interval ``dt`` (s)
    (PX4 ``predictState`` then ``predictCovariance``).

    Args:
        state: the filter; its memory gives the rate at the start of the interval (``w_prev``, rad/s,
            body) and gravity at the pad (``g0``, m/s², positive down).
        f_prev, f_now: measured specific forces at the start and end (m/s², body).
        w_now: measured rate at the end of the interval (rad/s, body).
        noise_mode: NOISE_PAD (the sensor's own densities), NOISE_FLIGHT (vibration, sculling) or
            NOISE_BOOST (a burning motor's buzz on the accelerometer).
        extra_var: additional (attitude, velocity) variance (rad², (m/s)²) for this step — gaps and
            clipped samples.
        f_ned_out: receives the mean specific force in NED over the step (m/s²).
    """
    predict_state(state, f_prev, f_now, w_now, dt, f_ned_out)
    predict_covariance(state, w_now, f_ned_out, dt)
    add_process_noise(
        state.P, state.prm, dt, noise_mode, extra_var, state.mem[0].baro_scale_on, state.mem[0].mag_on
    )


@njit(cache=True, inline="always")
def predict_state(
    state: FilterState,
    f_prev: np.ndarray,
    f_now: np.ndarray,
    w_now: np.ndarray,
    dt: float,
    f_ned_out: np.ndarray,
) -> None:
    """The nominal state over one step (module docstring: Δθ, q_k, a_n, p_k, v_k)."""
    x = state.x
    ws_v = state.ws_v
    axis_b = state.axis_b
    w0 = ws_v[0, :3]
    w1 = ws_v[1, :3]
    corrected_gyro(x, state.mem[0].w_prev, axis_b, w0)
    corrected_gyro(x, w_now, axis_b, w1)
    q0 = ws_v[2]
    for i in range(4):
        q0[i] = x[Q_I + i]
    R0 = state.ws_m[0]
    nbmath.q_to_R(q0, R0)

    model = int(state.prm[0].attitude_model)
    q1 = ws_v[3]
    if model == ATTITUDE_FIRST_ORDER:
        # A = I + Δt/2 Ω(ω): q1 = q0 + Δt/2 · q0 ⊗ (0, ω)
        hw = 0.5 * dt
        wx, wy, wz = w1[0], w1[1], w1[2]
        q1[0] = q0[0] + hw * (-q0[1] * wx - q0[2] * wy - q0[3] * wz)
        q1[1] = q0[1] + hw * (q0[0] * wx + q0[2] * wz - q0[3] * wy)
        q1[2] = q0[2] + hw * (q0[0] * wy - q0[1] * wz + q0[3] * wx)
        q1[3] = q0[3] + hw * (q0[0] * wz + q0[1] * wy - q0[2] * wx)
    else:
        rx = 0.5 * (w0[0] + w1[0]) * dt
        ry = 0.5 * (w0[1] + w1[1]) * dt
        rz = 0.5 * (w0[2] + w1[2]) * dt
        if model == ATTITUDE_CONING:
            c = dt * dt / 12.0
            rx += c * (w0[1] * w1[2] - w0[2] * w1[1])
            ry += c * (w0[2] * w1[0] - w0[0] * w1[2])
            rz += c * (w0[0] * w1[1] - w0[1] * w1[0])
        dq = ws_v[4]
        nbmath.q_exp(rx, ry, rz, dq)
        nbmath.q_mul(q0, dq, q1)
    nbmath.q_normalize(q1)
    R1 = state.ws_m[1]
    nbmath.q_to_R(q1, R1)

    # specific force, bias-corrected, rotated to NED at both ends (trapezoid)
    fb0 = ws_v[5, :3]
    fb1 = ws_v[6, :3]
    for i in range(3):
        fb0[i] = f_prev[i] - x[BA_I + i]
        fb1[i] = f_now[i] - x[BA_I + i]
    fn0 = ws_v[7, :3]
    fn1 = ws_v[8, :3]
    nbmath.mat_vec(R0, fb0, fn0)
    nbmath.mat_vec(R1, fb1, fn1)
    g = state.mem[0].g0 * (1.0 + 2.0 * x[P_I + 2] / EARTH_RADIUS_M)  # p_d = −h: g(h) = g0 (1 − 2h/R)
    an = ws_v[9, :3]
    for i in range(3):
        f_ned_out[i] = 0.5 * (fn0[i] + fn1[i])
        an[i] = f_ned_out[i]
    an[2] += g
    for i in range(3):
        x[P_I + i] += x[V_I + i] * dt + 0.5 * an[i] * dt * dt
        x[V_I + i] += an[i] * dt
    for i in range(4):
        x[Q_I + i] = q1[i]


@njit(cache=True, inline="always")
def predict_covariance(state: FilterState, w_now: np.ndarray, f_ned: np.ndarray, dt: float) -> None:
    """P ← Φ P Φᵀ in place (module docstring), with R the attitude at the end of the step
    (``state.ws_m[1]``, left there by :func:`predict_state`).

    The blocks of F Δt that are not zero: Φ[θ, bg] = −R Δt ;  Φ[θ, s] = −R a (aᵀ ω_m) Δt ;
    Φ[v, θ] = −[f_n]× Δt ;  Φ[v, ba] = −R Δt ;  Φ[p, v] = I Δt
    """
    x = state.x
    P = state.P
    axis_b = state.axis_b
    R1 = state.ws_m[1]
    A_tb = state.ws_m[2]
    A_tb[:, :] = -R1 * dt
    along = axis_b[0] * (w_now[0] - x[BG_I]) + axis_b[1] * (w_now[1] - x[BG_I + 1])
    along += axis_b[2] * (w_now[2] - x[BG_I + 2])
    a_n = state.ws_v[10, :3]
    nbmath.mat_vec(R1, axis_b, a_n)
    c_ts = state.ws_v[11, :3]
    for i in range(3):
        c_ts[i] = -a_n[i] * along * dt
    fx, fy, fz = f_ned[0] * dt, f_ned[1] * dt, f_ned[2] * dt
    # −[f]× = [[0, fz, −fy], [−fz, 0, fx], [fy, −fx, 0]]
    A_vt = state.ws_m[3]
    A_vt[0, 0] = 0.0
    A_vt[0, 1] = fz
    A_vt[0, 2] = -fy
    A_vt[1, 0] = -fz
    A_vt[1, 1] = 0.0
    A_vt[1, 2] = fx
    A_vt[2, 0] = fy
    A_vt[2, 1] = -fx
    A_vt[2, 2] = 0.0

    # In place, in an order that reads every block before it is overwritten: the p rows need the old
    # v rows, the v rows the old θ rows, the θ rows only b_g and s (never updated here). Rows first
    # (P ← Φ P), then the same on columns (P ← P Φᵀ); over the rows in use (fuse_common.active_size).
    n = active_size(P)
    for j in range(n):
        for i in range(3):
            P[DP_I + i, j] += dt * P[DV_I + i, j]
        for i in range(3):
            acc = 0.0
            for k in range(3):
                acc += A_vt[i, k] * P[DTHETA_I + k, j] + A_tb[i, k] * P[DBA_I + k, j]
            P[DV_I + i, j] += acc
        for i in range(3):
            acc = c_ts[i] * P[DSG_I, j]
            for k in range(3):
                acc += A_tb[i, k] * P[DBG_I + k, j]
            P[DTHETA_I + i, j] += acc
    for r in range(n):
        for i in range(3):
            P[r, DP_I + i] += dt * P[r, DV_I + i]
        for i in range(3):
            acc = 0.0
            for k in range(3):
                acc += A_vt[i, k] * P[r, DTHETA_I + k] + A_tb[i, k] * P[r, DBA_I + k]
            P[r, DV_I + i] += acc
        for i in range(3):
            acc = c_ts[i] * P[r, DSG_I]
            for k in range(3):
                acc += A_tb[i, k] * P[r, DBG_I + k]
            P[r, DTHETA_I + i] += acc


@njit(cache=True, inline="always")
def add_process_noise(
    P: np.ndarray,
    prm: np.ndarray,
    dt: float,
    noise_mode: int,
    extra_var: tuple[float, float],
    baro_scale_on: int = BARO_SCALE_OFF,
    mag_on: int = MAG_OFF,
) -> None:
    """P ← P + Q (module docstring; the densities of ``noise_mode``, plus ``extra_var`` = (attitude,
    velocity) variance for this step; k_baro's walk while ``baro_scale_on`` is learning; the
    magnetometer's field and hard iron walks once ``mag_on``), then
    symmetrised against round-off."""
    p = prm[0]
    if noise_mode == NOISE_PAD:
        sg = p.gyro_noise_rps_rthz
        sa = p.accel_noise_mps2_rthz
    else:
        sg = p.gyro_noise_flight_rps_rthz
        sa = p.accel_noise_boost_mps2_rthz if noise_mode == NOISE_BOOST else p.accel_noise_flight_mps2_rthz
    q_att = sg * sg * dt + extra_var[0]
    q_vel = sa * sa * dt + extra_var[1]
    q_bg = p.gyro_bias_walk_rps_rts**2 * dt
    q_ba = p.accel_bias_walk_mps2_rts**2 * dt
    for i in range(3):
        P[DTHETA_I + i, DTHETA_I + i] += q_att
        P[DV_I + i, DV_I + i] += q_vel
        P[DBG_I + i, DBG_I + i] += q_bg
        P[DBA_I + i, DBA_I + i] += q_ba
    if p.estimate_gyro_scale > 0.5:
        P[DSG_I, DSG_I] += p.gyro_scale_walk_rts**2 * dt
    P[DBB_I, DBB_I] += p.baro_bias_walk_m_rts**2 * dt
    if baro_scale_on == BARO_SCALE_LEARNING:  # k_baro walks only while GPS heights teach it
        P[DKB_I, DKB_I] += p.baro_scale_walk_rts**2 * dt
    if mag_on == MAG_ON:
        for i in range(3):
            P[DMN_I + i, DMN_I + i] += p.mag_field_walk_gauss_rts**2 * dt
            P[DMB_I + i, DMB_I + i] += p.mag_hard_iron_walk_gauss_rts**2 * dt
    n = active_size(P)
    for i in range(n):
        for j in range(i + 1, n):
            s = 0.5 * (P[i, j] + P[j, i])
            P[i, j] = s
            P[j, i] = s


def predict(
    x: np.ndarray,
    P: np.ndarray,
    imu_prev: tuple[np.ndarray, np.ndarray],
    imu: tuple[np.ndarray, np.ndarray],
    dt: float,
    params: FilterParams,
    *,
    axis_b: np.ndarray | None = None,
    g0: float = STANDARD_GRAVITY_MPS2,
    in_flight: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """Pure form of :func:`predict_kernel`: returns new ``(x, P)``, inputs untouched.

    Args:
        x: nominal state (NX,) laid out as :mod:`estimator.eskf.state_layout`.
        P: error covariance (NE, NE).
        imu_prev, imu: ``(accel_mps2, gyro_rps)`` at the start and the end of the step (body).
        dt: step (s), > 0.
        params: noise model and attitude model.
        axis_b: rocket axis in the body frame (default +x).
        g0: gravity at the pad (m/s²).
        in_flight: use the flight noise densities.
    """
    try:
        state = filter_state_around(x, P, params, axis_b=axis_b, g0=float(g0))
    except ValueError as e:
        raise ValueError(f"predict: {e}") from None
    if not (dt > 0 and math.isfinite(dt)):
        raise ValueError(f"predict: dt = {dt} s, must be finite and > 0")
    f0, w0 = (np.asarray(a, dtype=np.float64) for a in imu_prev)
    f1, w1 = (np.asarray(a, dtype=np.float64) for a in imu)
    state.mem[0]["w_prev"] = w0
    f_ned = np.empty(3)
    mode = NOISE_FLIGHT if in_flight else NOISE_PAD
    predict_kernel(state, f0, f1, w1, float(dt), mode, (0.0, 0.0), f_ned)
    return state.x, state.P
