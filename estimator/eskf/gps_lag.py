"""The receiver's lag: how far behind the rocket a GNSS fix is, estimated fix by fix.

A receiver's own navigation filter falls behind under high dynamics: the Kairos booster's u-blox
(a TeleMega, 24 g), as this module estimates it, was 0.44 s behind 3 s after liftoff, 0.49 s at
4–5 s, 0.2 s at 9 s and 0.11 s at 15 s (docs/pitfalls.md, "AltOS GPS fixes"). A fix stamped ``t``
then describes the rocket at ``t − τ`` with τ well above the fixed ``gps_delay_s``; fused as if τ
were that delay, its along-track deficit v·(τ − delay) — 120 m at 300 m/s and 0.4 s — reads as an
attitude error (the rocket "must" have been tilted further to be that low): it turned Kairos's
tilt 5.7° in one update.

Model: τ returns to τ₀ = ``gps_delay_s`` with time constant T = ``gps_lag_time_s`` and is free to
move only while the motor burns (the dynamics that make a receiver fall behind): its variance grows
by σ_τ² (``gps_lag_sigma_s``) per ``gps_lag_rise_s`` of boost and is otherwise pulled in with the
mean. A scalar Kalman filter estimates it, its measurement the lag at which the fix's position lies
on the inertial track:

    prediction over Δt:  τ̂ ← τ₀ + (τ̂ − τ₀) e^{−Δt/T},
                         σ² ← min(σ² e^{−2Δt/T} + σ_τ² Δt_boost / T_rise, σ_τ²)
    measurement:         τ_k solves  û·(p_gps − p(t − τ_k)) = 0,   û = v(t − τ̂)/|v|
                         (Newton: τ ← τ − r(τ) / (û·v(t − τ)), two steps from τ̂)
                         σ_k² = (ûᵀ R_p û + ûᵀ P_pp û) / (û·v)²
                         and, with the receiver's velocity, likewise û·(v_gps − v(t − τ)) = 0 with
                         slope û·a and σ² = (σ_vel² + ûᵀ P_vv û) / (û·a)², the two combined by
                         their inverse variances
    update:              K = σ²/(σ² + σ_k²),  τ̂ ← τ̂ + K (τ_k − τ̂),  σ² ← (1 − K) σ²

τ_k is taken from the position only while the inertial speed is above ``gps_lag_min_speed_mps``
(below it the along-track offset of a lag is within the fix's noise), from the velocity only while
the along-track acceleration is above :data:`LAG_MIN_ALONG_ACCEL_MPS2`, from 3-D fixes, and only
when it falls in [0, ``gps_lag_max_s``] within 3σ of the prediction (else the fix is an outlier
the gates judge).

The assumption that makes τ observable from one fix: the inertial solution's along-track error is
small beside v·τ (the accelerometer's axial integration; a 1 % scale error is 8 m after a 4 s
boost). The fix's along-track information goes into τ, its cross-track part — the direction of the
flight path, i.e. the tilt — into the state, which is what the fix says reliably. Where the track
is no reference the lag is τ₀ (:func:`lag_observable`): once the accelerometer has clipped (a ±10 g
part on a 13 g boost: 7 m/s and 30 m short at burnout, read as a 0.2 s lag that then kept the GPS
height out), without a gyro, or with the horizontal GPS-driven.
"""

from __future__ import annotations

import math

import numpy as np

from estimator.eskf.filter_state import FilterState
from estimator.eskf.gps_fix import GpsFix
from estimator.eskf.history import history_state
from estimator.eskf.memory import BOOST, MAX_STAGES, YAW_DECOUPLED
from estimator.eskf.state_layout import DP_I, DV_I
from estimator.jit import njit

LAG_NEWTON_STEPS = 2
"""Newton steps of the along-track match (the track is nearly straight over a second: two suffice)."""
LAG_MIN_DIRECTION_SPEED_MPS = 5.0
"""Below this inertial speed the along-track direction û is not defined well enough to measure along."""
LAG_MIN_ALONG_ACCEL_MPS2 = 5.0
"""The fix's velocity measures the lag only while the along-track acceleration is at least this."""
ACCEL_HALF_SPAN_S = 0.05
"""Half the span of the history's velocity difference that gives the acceleration (s)."""


@njit(cache=True)
def boost_time_between(mem: np.ndarray, t0: float, t1: float) -> float:
    """How long the motor burnt between ``t0`` and ``t1`` (s), from the phase and the burnouts so far."""
    m = mem[0]
    start = t0
    if math.isfinite(m.liftoff_s) and m.liftoff_s > t0:
        start = m.liftoff_s
    if m.phase == BOOST:
        return max(t1 - start, 0.0)
    n = min(m.n_burnout, MAX_STAGES)
    if n > 0 and m.burnout_s[n - 1] > t0:
        return max(m.burnout_s[n - 1] - start, 0.0)
    return 0.0


@njit(cache=True)
def lag_observable(mem: np.ndarray) -> bool:
    """Whether the inertial track is a reference the lag can be measured against: a gyro that moved
    (else there is no attitude: an axial-only IMU's track is its guess), a heading (not the
    GPS-driven horizontal of :data:`estimator.eskf.memory.YAW_DECOUPLED`), an accelerometer that
    never clipped. Where it is not, the lag is τ₀ exactly, as before this module."""
    m = mem[0]
    return m.gyro_moved == 1 and m.yaw_aligned != YAW_DECOUPLED and m.n_accel_clipped == 0


@njit(cache=True)
def predict_receiver_lag(state: FilterState, t: float) -> tuple[float, float]:
    """(τ̂, σ²) of the receiver's lag at ``t``: the prediction from the last fix measured (module
    docstring); before any, τ₀ known exactly until liftoff (on the pad the receiver keeps up)."""
    p = state.prm[0]
    m = state.mem[0]
    tau0 = p.gps_delay_s
    cap = p.gps_lag_sigma_s**2
    if not lag_observable(state.mem):
        return tau0, 0.0
    if not (math.isfinite(m.gps_lag_s) and math.isfinite(m.gps_lag_t)):
        if not math.isfinite(m.liftoff_s):
            return tau0, 0.0
        return tau0, min(cap * boost_time_between(state.mem, m.liftoff_s, t) / p.gps_lag_rise_s, cap)
    dt = max(t - m.gps_lag_t, 0.0)
    a = math.exp(-dt / p.gps_lag_time_s)
    tau = tau0 + (m.gps_lag_s - tau0) * a
    var = m.gps_lag_var_s2 * a * a + cap * boost_time_between(state.mem, m.gps_lag_t, t) / p.gps_lag_rise_s
    return tau, min(var, cap)


@njit(cache=True)
def history_accel(state: FilterState, t: float, out: np.ndarray) -> None:
    """out = the inertial acceleration (NED, m/s²) at ``t``: a = (v(t + h) − v(t − h)) / 2h from the
    history ring, h = :data:`ACCEL_HALF_SPAN_S` (the newest state stands for times after it)."""
    a = np.empty(6)
    b = np.empty(6)
    history_state(state.hist, state.mem, t + ACCEL_HALF_SPAN_S, state.x, a)
    history_state(state.hist, state.mem, t - ACCEL_HALF_SPAN_S, state.x, b)
    for k in range(3):
        out[k] = (a[3 + k] - b[3 + k]) / (2.0 * ACCEL_HALF_SPAN_S)


@njit(cache=True)
def along_track_lag(state: FilterState, t: float, fix: GpsFix, tau: float) -> tuple[float, float]:
    """(τ_k, σ_k²): the lag at which the fix lies on the inertial track (module docstring), from its
    position (slope û·v) and, when the receiver sends one, its velocity (slope û·a: in a boost it
    pins τ to milliseconds), combined by their variances; (NaN, NaN) when neither can show it."""
    p = state.prm[0]
    pos_ned_m, vel_ned_mps = fix.pos_ned_m, fix.vel_ned_mps
    then = np.empty(6)
    history_state(state.hist, state.mem, t - tau, state.x, then)
    speed = math.sqrt(then[3] ** 2 + then[4] ** 2 + then[5] ** 2)
    if not speed >= LAG_MIN_DIRECTION_SPEED_MPS:
        return math.nan, math.nan
    u = np.empty(3)
    for k in range(3):
        u[k] = then[3 + k] / speed
    P = state.P
    info = 0.0
    weighted = 0.0
    # position: r(τ) = û·(p_gps − p(t − τ)), dr/dτ = û·v(t − τ)
    if speed >= p.gps_lag_min_speed_mps:
        tau_p = tau
        slope = speed
        for _ in range(LAG_NEWTON_STEPS):
            history_state(state.hist, state.mem, t - tau_p, state.x, then)
            r = 0.0
            slope = 0.0
            for k in range(3):
                r += u[k] * (pos_ned_m[k] - then[k])
                slope += u[k] * then[3 + k]
            if not slope > 0.5 * p.gps_lag_min_speed_mps:
                break
            tau_p -= r / slope
        if slope > 0.5 * p.gps_lag_min_speed_mps:
            var_fix = (u[0] ** 2 + u[1] ** 2) * fix.sigma_h_m**2 + u[2] ** 2 * fix.sigma_v_m**2
            var_p = (var_fix + _along_var(P, DP_I, u)) / slope**2
            info += 1.0 / var_p
            weighted += tau_p / var_p
    # velocity: r(τ) = û·(v_gps − v(t − τ)), dr/dτ = û·a(t − τ)
    if math.isfinite(vel_ned_mps[0]) and math.isfinite(vel_ned_mps[1]) and math.isfinite(vel_ned_mps[2]):
        tau_v = tau
        acc = np.empty(3)
        ok = True
        a_along = 0.0
        for _ in range(LAG_NEWTON_STEPS):
            history_state(state.hist, state.mem, t - tau_v, state.x, then)
            history_accel(state, t - tau_v, acc)
            r = 0.0
            a_along = 0.0
            for k in range(3):
                r += u[k] * (vel_ned_mps[k] - then[3 + k])
                a_along += u[k] * acc[k]
            if not abs(a_along) >= LAG_MIN_ALONG_ACCEL_MPS2:
                ok = False
                break
            tau_v -= r / a_along
        if ok:
            var_v = (fix.sigma_vel_mps**2 + _along_var(P, DV_I, u)) / a_along**2
            info += 1.0 / var_v
            weighted += tau_v / var_v
    if info == 0.0:
        return math.nan, math.nan
    return weighted / info, 1.0 / info


@njit(cache=True, inline="always")
def _along_var(P: np.ndarray, base: int, u: np.ndarray) -> float:
    """ûᵀ P_bb û for the 3×3 block of P at ``base`` (δp or δv)."""
    var = 0.0
    for i in range(3):
        for j in range(3):
            var += u[i] * P[base + i, base + j] * u[j]
    return var


@njit(cache=True)
def update_receiver_lag(state: FilterState, t: float, fix: GpsFix) -> tuple[float, float]:
    """Predict the lag to ``t``, measure it from this 3-D fix and update it (module docstring);
    the memory keeps (τ̂, σ², t). Returns (τ̂, σ²) to fuse the fix with."""
    p = state.prm[0]
    m = state.mem[0]
    tau, var = predict_receiver_lag(state, t)
    if not var > 0.0:
        m.gps_lag_s = tau
        m.gps_lag_var_s2 = var
        m.gps_lag_t = t
        return tau, var
    tau_k, var_k = along_track_lag(state, t, fix, tau)
    if math.isfinite(tau_k) and 0.0 <= tau_k <= p.gps_lag_max_s and (tau_k - tau) ** 2 <= 9.0 * (var + var_k):
        gain = var / (var + var_k)
        tau += gain * (tau_k - tau)
        var *= 1.0 - gain
    tau = min(max(tau, 0.0), p.gps_lag_max_s)
    m.gps_lag_s = tau
    m.gps_lag_var_s2 = var
    m.gps_lag_t = t
    return tau, var
