"""GNSS position and velocity: quality check, latency compensation, gates, heading and resets.

Whether (PX4 ``gps_checks``): a fix is used only with ``fix_type >= gps_min_fix_type`` and at
least ``gps_min_satellites`` satellites (255 = unknown passes) and a plausible speed.

How (PX4 ``vel_pos_fusion``), per fix, with the fix valid τ̂ before its stamp — the receiver's lag,
``gps_delay_s`` while it keeps up, estimated from the fixes themselves when it falls behind in a boost
(:mod:`estimator.eskf.gps_lag`):

    x_then = the state at t − τ̂ (interpolated in the history ring of past p, v)
    y_p = p_gps − p_then,  y_v = v_gps − v_then          innovations against the state of then
    R_p,k = σ_k² + σ_τ² v_k²,  R_v,k = σ_vel² + σ_τ² a_k²     the lag's own uncertainty
    test_ratio = y² / (gate² S) per component;  N/E gated as a pair, D alone (PX4 EKF2)
    δx = K y applied to the state of now (the error is assumed constant over the delay)

A 2-D fix (``gps_min_fix_type_2d <= fix_type < gps_min_fix_type``: no altitude, e.g. CATS) is
fused horizontally only (N/E position and velocity) and counted ``n_gps_2d``; it never sets the
pad origin's altitude.

Heading (rotation about NED down) when no launch azimuth is known: no fix is fused until the
inertial and the GPS horizontal velocity both exceed
``gps_yaw_align_speed_mps``; then the whole horizontal solution is turned by the angle
between them (Δψ = atan2(v_ins × v_gps, v_ins · v_gps)) — exact for an inertial solution
integrated from rest — and the yaw variance set from the GPS velocity noise. A receiver that
sends no velocity (CATS: 2-D position only) gets one from consecutive fixes at least
``gps_derived_vel_min_dt_s`` apart (:func:`derived_velocity`: the mean velocity over the
interval, valid at its midpoint, σ² = 2 σ_h² / Δt²), compared with the inertial velocity of then,
for the heading reset and then fused as the N/E velocity (and used by the reset).

No heading (PX4 EKF2 starts GPS aiding with a position reset, and resets again when fusion keeps
failing): when the heading reset has not come and cannot be expected — the gyro never moved (an
axial-only IMU: no attitude at all), the rocket is past apogee (descending: the inertial solution is
no longer one integrated from rest), or :data:`GPS_DECOUPLE_AFTER_LIFTOFF_S` have passed — the
horizontal channel becomes GPS-driven with the yaw *decoupled* (``yaw_aligned`` =
:data:`YAW_DECOUPLED`, for the rest of the flight): the first such fix resets the N/E position (and
velocity, when the receiver or consecutive fixes give one) to GPS; every later fix is fused N/E
only, after

    P_hx ← 0                                 for h ∈ {p_N, p_E, v_N, v_E}, x any other state
    P_hh ← P_hh + Q(Δt),  Q = q [[Δt³/3, Δt²/2], [Δt²/2, Δt]] per axis,  q = σ_a²

(Δt since the last accepted fix, σ_a = :data:`GPS_DECOUPLED_ACCEL_NOISE_MPS2_RTHZ`, the inflation
taken back when nothing is accepted): with no cross-covariance the gain K = P Hᵀ/S is zero outside
the horizontal block, so GPS moves the track and the landing point and never the attitude, the
biases or the height (the barometer's); the white-acceleration Q stands for the inertial horizontal
acceleration that an unknown heading (or no attitude) makes wrong.

Reset: when no fix has had its N/E position or velocity accepted for ``gps_reset_timeout_s`` (a
long dropout or a diverged solution; an accepted height alone does not hold it off — it kept TARS
Intrepid III's horizontal, 2.4 km away and rejected, from any reset for 60 s)
position and velocity are reset to the GPS fix (PX4 ``resetHorizontal…``) —
the height only when the barometer is not holding it (no baro reading fused within
``gps_reset_timeout_s``): the barometer is the height reference, as in PX4 (TARS Intrepid III
re-acquires after the boost with 3-D fixes whose altitude climbs from 220 m while the rocket is
at 4400 m; resetting the height to them, and the barometer's reset back 2 s later, made the height
jump by 3.7 km three times).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from estimator.eskf.filter_state import FilterState, filter_state_around
from estimator.eskf.fuse_common import FuseResult, fuse_scalar, inject, scalar_test_ratio
from estimator.eskf.gps_fix import GpsFix
from estimator.eskf.gps_lag import history_accel, predict_receiver_lag, update_receiver_lag
from estimator.eskf.history import HIST_P, history_rotate_about_down, history_shift, history_state
from estimator.eskf.memory import APOGEE, PAD, YAW_DECOUPLED
from estimator.eskf.params import FilterParams
from estimator.eskf.state_layout import DP_I, DTHETA_I, DV_I, MN_I, NE, P_I, Q_I, V_I
from estimator.jit import njit
from estimator.math import nbmath

GPS_FUSED = 0
GPS_BAD_FIX = 1
GPS_NAN = 2
GPS_REJECTED = 3
GPS_RESET = 4
GPS_PARTIAL = 5
"""Some components fused, some rejected."""
GPS_NO_HEADING = 6
"""Not fused: waiting for the heading reset (no launch azimuth configured)."""

GPS_DECOUPLE_AFTER_LIFTOFF_S = 60.0
"""With a gyro but no heading reset this long after liftoff, the horizontal goes GPS-driven (s) —
a backstop: apogee (or no gyro at all) normally decides it first."""
GPS_DECOUPLED_ACCEL_NOISE_MPS2_RTHZ = 2.0
"""σ_a of the white horizontal acceleration added between fixes while decoupled (m/s²/√Hz): the
drift of a rocket under its parachute changes by a few m/s over seconds (gusts, swinging), and a
wrongly oriented inertial acceleration is of that order in coast and descent."""
GPS_DECOUPLED_VEL_SIGMA_MPS = 10.0
"""Horizontal velocity 1σ after the decoupling reset when the fix gives no velocity (m/s)."""
GPS_DECOUPLED_MAX_DT_S = 30.0
"""Q(Δt) is taken over at most this long a gap (s): after a long outage the reset takes over."""

GPS_ROWS = 6
"""Rows of the result array: position N, E, D, velocity N, E, D."""


@njit(cache=True)
def gps_fix_is_good(fix_type: float, satellites: float, speed_mps: float, prm: np.ndarray) -> bool:
    """PX4-style quality check: fix type, satellites (255 = unknown), plausible speed."""
    p = prm[0]
    if fix_type < p.gps_min_fix_type:
        return False
    if satellites < p.gps_min_satellites:
        return False
    return not (math.isfinite(speed_mps) and speed_mps > p.gps_max_speed_mps)


@njit(cache=True)
def derived_velocity(
    t0: float, n0: float, e0: float, t1: float, n1: float, e1: float, sigma_h_m: float
) -> tuple[float, float, float, float]:
    """(v_N, v_E, σ_v, age) from two fixes: the mean velocity over [t0, t1], valid at its midpoint.

    Implements: v = (p₁ − p₀) / Δt,  σ_v² = 2 σ_h² / Δt² (independent fix errors),  age = Δt / 2
    before t1 (exact for a constant acceleration over the interval).
    """
    dt = t1 - t0
    if not dt > 0.0:
        return math.nan, math.nan, math.nan, math.nan
    return (n1 - n0) / dt, (e1 - e0) / dt, math.sqrt(2.0) * sigma_h_m / dt, 0.5 * dt


@njit(cache=True)
def turn_solution_about_down(state: FilterState, dpsi: float) -> None:
    """Turn attitude, horizontal velocity, position, the Earth's magnetic field state and the history
    ring by Δψ about NED down."""
    x = state.x
    q = x[Q_I : Q_I + 4].copy()
    qn = np.empty(4)
    nbmath.rotate_about_down(q, dpsi, qn)
    for i in range(4):
        x[Q_I + i] = qn[i]
    c = math.cos(dpsi)
    s = math.sin(dpsi)
    for base in (P_I, V_I, MN_I):
        n_ = x[base]
        e_ = x[base + 1]
        x[base] = c * n_ - s * e_
        x[base + 1] = s * n_ + c * e_
    history_rotate_about_down(state.hist, state.mem, c, s)


@njit(cache=True)
def heading_unavailable(mem: np.ndarray, t: float) -> bool:
    """True when no heading reset can be expected any more (in flight): the gyro never moved (no
    attitude at all), the rocket is past apogee, or GPS_DECOUPLE_AFTER_LIFTOFF_S have passed."""
    m = mem[0]
    if m.phase == PAD:
        return False
    if m.gyro_moved == 0 or m.phase >= APOGEE:
        return True
    return math.isfinite(m.liftoff_s) and t - m.liftoff_s > GPS_DECOUPLE_AFTER_LIFTOFF_S


HORIZONTAL_ERRORS = (DP_I, DP_I + 1, DV_I, DV_I + 1)
"""The error states of the horizontal channel: δp_N, δp_E, δv_N, δv_E."""


@njit(cache=True)
def decouple_horizontal(P: np.ndarray) -> None:
    """P_hx ← 0 between the horizontal block h = (δp_N, δp_E, δv_N, δv_E) and every other state.

    What is left is block-diagonal (still positive semi-definite), so a fused N/E measurement
    has zero gain outside h: it cannot turn the attitude, the biases or the height."""
    for i in HORIZONTAL_ERRORS:
        for j in range(NE):
            if j in (DP_I, DP_I + 1, DV_I, DV_I + 1):
                continue
            P[i, j] = 0.0
            P[j, i] = 0.0


@njit(cache=True)
def add_white_acceleration(P: np.ndarray, dt: float, q: float) -> None:
    """P_hh ← P_hh + Q(Δt), per horizontal axis Q = q [[Δt³/3, Δt²/2], [Δt²/2, Δt]].

    The discrete covariance of a white acceleration of spectral density q (m²/s³) integrated into
    velocity and position over Δt (Bar-Shalom, the continuous white-noise acceleration model);
    ``q`` < 0 takes a previous addition back."""
    for a in range(2):
        ip = DP_I + a
        iv = DV_I + a
        P[ip, ip] += q * dt**3 / 3.0
        P[ip, iv] += q * dt**2 / 2.0
        P[iv, ip] += q * dt**2 / 2.0
        P[iv, iv] += q * dt


@njit(cache=True)
def _reset_to_fix(
    state: FilterState, y: np.ndarray, r: np.ndarray, idx: np.ndarray, use: np.ndarray, already: np.ndarray
) -> None:
    """Reset the components ``use`` (rows p_N p_E p_D v_N v_E v_D) to the fix (PX4 ``resetHorizontal…``).

    Implements: x_k ← x_k + y_k − δx_k (y_k against the state of then, δx_k what this fix already
    injected), the history ring moved by the same (a later fix's "then" is post-reset),
    P row/column k ← 0, P_kk ← r_k."""
    x, P = state.x, state.P
    for k in range(6):
        if not use[k]:
            continue
        d = y[k] - already[k]
        base = P_I + k if k < 3 else V_I + k - 3
        x[base] += d
        history_shift(state.hist, state.mem, HIST_P + k, d)
        i = idx[k]
        for j in range(NE):
            P[i, j] = 0.0
            P[j, i] = 0.0
        P[i, i] = r[k]


@njit(cache=True)
def fuse_gps_kernel(state: FilterState, t: float, fix: GpsFix, res: np.ndarray) -> int:
    """Fuse one GNSS fix already converted to NED from the pad (in place). ``res`` (6, 4).

    Order (module docstring): the heading reset when it is due, the decision to decouple, the
    innovations against the state of then, the gated groups, the reset after gps_reset_timeout_s.
    Returns a GPS_* code. Updates the memory (yaw alignment, last accepted time, reset counter).
    """
    p = state.prm[0]
    m = state.mem[0]
    for i in range(GPS_ROWS):
        res[i, 0] = np.nan
        res[i, 1] = np.nan
        res[i, 2] = np.nan
        res[i, 3] = 0.0
    then = np.empty(6)
    lag, lag_var = predict_receiver_lag(state, t)
    if fix.horizontal_only:
        lag, lag_var = p.gps_delay_s, 0.0  # a 2-D fix does not measure the lag: fused as before
    history_state(state.hist, state.mem, t - lag, state.x, then)
    vel = fix.vel_ned_mps
    have_vel = math.isfinite(vel[0]) and math.isfinite(vel[1]) and math.isfinite(vel[2])
    have_derived = math.isfinite(fix.vel_derived_ne_mps[0]) and math.isfinite(fix.vel_derived_ne_mps[1])

    # heading from GPS velocity (the receiver's, else from consecutive fixes) when no azimuth was configured
    horizontal_ok = m.yaw_known == 1 or m.yaw_aligned == 1
    decoupled = m.yaw_aligned == YAW_DECOUPLED
    if not horizontal_ok and not decoupled and (have_vel or have_derived):
        horizontal_ok = _heading_reset(state, t, fix, have_vel, lag, then)
    entering = False
    if not horizontal_ok and not decoupled:
        if not heading_unavailable(state.mem, t):
            # before the heading reset the inertial solution is a rotated copy of the truth; fusing
            # even the vertical would bend it (the gains assume the heading is known): wait for it
            return GPS_NO_HEADING
        # no heading will come: from now on the horizontal is GPS-driven, the yaw decoupled
        m.yaw_aligned = YAW_DECOUPLED
        decoupled = True
        entering = True

    if not fix.horizontal_only:
        lag, lag_var = update_receiver_lag(state, t, fix)
        history_state(state.hist, state.mem, t - lag, state.x, then)
    use_derived = have_derived and not have_vel
    then_v = then
    if use_derived:
        then_v = np.empty(6)
        history_state(state.hist, state.mem, t - lag - fix.vel_derived_age_s, state.x, then_v)
    y = np.empty(6)
    r = np.empty(6)
    idx = np.empty(6, dtype=np.int64)
    _innovations(fix, then, then_v, use_derived, y, r, idx)
    _add_lag_variance(state, t - lag, lag_var, then, r)
    if entering:
        return _enter_decoupled(state, t, y, r, idx, have_vel or use_derived)
    q_dt = 0.0
    q = GPS_DECOUPLED_ACCEL_NOISE_MPS2_RTHZ**2
    if decoupled:
        decouple_horizontal(state.P)
        if math.isfinite(m.gps_last_accept_t):
            q_dt = min(max(t - m.gps_last_accept_t, 0.0), GPS_DECOUPLED_MAX_DT_S)
        add_white_acceleration(state.P, q_dt, q)

    groups = np.zeros(4, dtype=np.bool_)
    for g in range(4):  # (N, E) position, D position, (N, E) velocity, D velocity
        groups[g] = not (
            (g >= 2 and not (have_vel or (use_derived and g == 2)))
            or ((fix.horizontal_only or decoupled) and (g == 1 or g == 3))
            or ((g == 0 or g == 2) and not (horizontal_ok or decoupled))
        )
    dx = np.zeros(NE)
    n_ok, n_tried = _fuse_groups(state.P, dx, p.gps_gate_sigma, y, r, idx, groups, res)
    h_ok = 0  # horizontal components accepted: what keeps the reset away (a vertical-only
    for k in (0, 1, 3, 4):  # acceptance kept TARS Intrepid III's N/E rejected for 60 s, unreset)
        if res[k, 3] > 0.5:
            h_ok += 1
    already = np.zeros(6)
    if n_ok > 0:
        for k in range(6):
            already[k] = dx[idx[k]]
        inject(state.x, dx)
    if h_ok > 0:
        m.gps_last_accept_t = t
        return GPS_FUSED if n_ok == n_tried else GPS_PARTIAL
    if q_dt > 0.0:
        add_white_acceleration(state.P, q_dt, -q)  # nothing accepted: the inflation is taken back
    if not math.isfinite(m.gps_last_accept_t):
        m.gps_last_accept_t = t
    if t - m.gps_last_accept_t > p.gps_reset_timeout_s and (horizontal_ok or decoupled):
        # reset position (and velocity) to the fix, shifted by what the state did since "then";
        # not the height (nor the vertical velocity) while the barometer holds it
        baro_holds = math.isfinite(m.baro_fused_t) and t - m.baro_fused_t <= p.gps_reset_timeout_s
        keep_height = fix.horizontal_only or decoupled or baro_holds or res[2, 3] > 0.5
        use = np.zeros(6, dtype=np.bool_)
        for k in range(6):
            use[k] = k < 3 or have_vel or (use_derived and k < 5)
            if keep_height and (k == 2 or k == 5):
                use[k] = False
        _reset_to_fix(state, y, r, idx, use, already)
        m.gps_last_accept_t = t
        m.n_gps_reset += 1
        return GPS_RESET
    if n_ok > 0:
        return GPS_PARTIAL
    return GPS_REJECTED


@njit(cache=True, inline="always")
def _heading_reset(
    state: FilterState, t: float, fix: GpsFix, have_vel: bool, lag: float, then: np.ndarray
) -> bool:
    """Turn the whole solution onto the GPS heading once both horizontal speeds exceed
    gps_yaw_align_speed_mps (module docstring); returns True when it did (``then``, the state
    ``lag`` before ``t``, re-read after)."""
    p = state.prm[0]
    then_v = then
    sigma_align = fix.sigma_vel_mps
    if have_vel:
        vg_n, vg_e = fix.vel_ned_mps[0], fix.vel_ned_mps[1]
    else:
        vg_n, vg_e = fix.vel_derived_ne_mps[0], fix.vel_derived_ne_mps[1]
        sigma_align = fix.sigma_vel_derived_mps
        then_v = np.empty(6)
        history_state(state.hist, state.mem, t - lag - fix.vel_derived_age_s, state.x, then_v)
    vi_n, vi_e = then_v[3], then_v[4]
    si = math.hypot(vi_n, vi_e)
    sg = math.hypot(vg_n, vg_e)
    if not (si > p.gps_yaw_align_speed_mps and sg > p.gps_yaw_align_speed_mps):
        return False
    dpsi = math.atan2(vi_n * vg_e - vi_e * vg_n, vi_n * vg_n + vi_e * vg_e)
    turn_solution_about_down(state, dpsi)
    history_state(state.hist, state.mem, t - lag, state.x, then)
    yaw_var = (sigma_align / sg) ** 2 + math.radians(1.0) ** 2
    P = state.P
    iz = DTHETA_I + 2
    for j in range(NE):
        P[iz, j] = 0.0
        P[j, iz] = 0.0
    P[iz, iz] = yaw_var
    state.mem[0].yaw_aligned = 1
    return True


@njit(cache=True, inline="always")
def _innovations(
    fix: GpsFix,
    then: np.ndarray,
    then_v: np.ndarray,
    use_derived: bool,
    y: np.ndarray,
    r: np.ndarray,
    idx: np.ndarray,
) -> None:
    """y = z − x(then), r = σ², idx = the error-state index, per row p_N p_E p_D v_N v_E v_D; the
    N/E velocity from consecutive fixes against ``then_v``, the inertial velocity at its midpoint."""
    for k in range(3):
        y[k] = fix.pos_ned_m[k] - then[k]
        y[3 + k] = fix.vel_ned_mps[k] - then[3 + k]
    r[0] = fix.sigma_h_m**2
    r[1] = fix.sigma_h_m**2
    r[2] = fix.sigma_v_m**2
    for k in range(3):
        r[3 + k] = fix.sigma_vel_mps**2
    if use_derived:
        for k in range(2):
            y[3 + k] = fix.vel_derived_ne_mps[k] - then_v[3 + k]
            r[3 + k] = fix.sigma_vel_derived_mps**2
    for k in range(3):
        idx[k] = DP_I + k
        idx[3 + k] = DV_I + k


@njit(cache=True, inline="always")
def _add_lag_variance(
    state: FilterState, t_then: float, lag_var: float, then: np.ndarray, r: np.ndarray
) -> None:
    """r_k += σ_τ² v_k² (position rows) and σ_τ² a_k² (velocity rows): what the lag's uncertainty
    σ_τ² makes of the state of then, v and a at ``t_then`` (the diagonal of σ_τ² v vᵀ, σ_τ² a aᵀ)."""
    if not lag_var > 0.0:
        return
    acc = np.empty(3)
    history_accel(state, t_then, acc)
    for k in range(3):
        r[k] += lag_var * then[3 + k] ** 2
        r[3 + k] += lag_var * acc[k] ** 2


@njit(cache=True, inline="always")
def _enter_decoupled(
    state: FilterState, t: float, y: np.ndarray, r: np.ndarray, idx: np.ndarray, vel_ne: bool
) -> int:
    """The first decoupled fix: N/E position (and velocity) reset to it, the block decoupled."""
    P = state.P
    m = state.mem[0]
    use = np.zeros(6, dtype=np.bool_)
    use[0] = True
    use[1] = True
    use[3] = vel_ne
    use[4] = vel_ne
    decouple_horizontal(P)
    _reset_to_fix(state, y, r, idx, use, np.zeros(6))
    if not vel_ne:
        for k in range(3, 5):
            P[idx[k], idx[k]] = max(P[idx[k], idx[k]], GPS_DECOUPLED_VEL_SIGMA_MPS**2)
    m.gps_last_accept_t = t
    m.n_gps_reset += 1
    return GPS_RESET


@njit(cache=True, inline="always")
def _fuse_groups(
    P: np.ndarray,
    dx: np.ndarray,
    gate: float,
    y: np.ndarray,
    r: np.ndarray,
    idx: np.ndarray,
    groups: np.ndarray,
    res: np.ndarray,
) -> tuple[int, int]:
    """Gate and fuse the selected ``groups`` — (N, E) position, D position, (N, E) velocity, D velocity —
    each as a whole (a pair passes only when both pass); returns (components accepted, tried).

    A fix whose N/E position fails its gate is a position outlier in all three axes (a receiver's
    wrong solution, multipath): its height is gated (the test ratio recorded) but not fused. After an
    unaided boost the height's variance has grown and a 60 m outlier passes the D gate alone: fused,
    it moved the height 60 m and, through the position–velocity covariance, the vertical velocity by
    21 m/s, which the precise GPS vertical velocity then failed to pass for the rest of the coast.
    """
    h_idx = np.empty(1, dtype=np.int64)
    h_val = np.ones(1)
    n_ok = 0
    n_tried = 0
    horizontal_position_failed = False
    for g in range(4):
        if not groups[g]:
            continue
        if g == 0:
            lo, hi = 0, 2
        elif g == 1:
            lo, hi = 2, 3
        elif g == 2:
            lo, hi = 3, 5
        else:
            lo, hi = 5, 6
        n_tried += hi - lo
        passed = True
        for k in range(lo, hi):
            h_idx[0] = idx[k]
            y_eff, s, ratio = scalar_test_ratio(P, dx, h_idx, h_val, y[k], r[k], gate)
            res[k, 0] = y_eff
            res[k, 1] = s
            res[k, 2] = ratio
            if not ratio <= 1.0:
                passed = False
        if g == 0 and not passed:
            horizontal_position_failed = True
        if g == 1 and horizontal_position_failed:
            passed = False
        if passed:
            for k in range(lo, hi):
                h_idx[0] = idx[k]
                if fuse_scalar(P, dx, h_idx, h_val, y[k], r[k], 1e6, res[k]):
                    n_ok += 1
            # keep the gate's test ratio (fuse_scalar with an open gate overwrote it)
            for k in range(lo, hi):
                res[k, 2] = res[k, 0] ** 2 / (gate * gate * res[k, 1])
    return n_ok, n_tried


def fuse_gps(
    x: np.ndarray,
    P: np.ndarray,
    pos_ned_m: np.ndarray,
    vel_ned_mps: np.ndarray,
    params: FilterParams,
    *,
    time_s: float = 0.0,
    sigma_h_m: float | None = None,
    sigma_v_m: float | None = None,
    sigma_vel_mps: float | None = None,
    heading_known: bool = True,
    horizontal_only: bool = False,
    vel_derived_ne_mps: np.ndarray | None = None,
    sigma_vel_derived_mps: float = math.nan,
    decoupled: bool = False,
) -> tuple[np.ndarray, np.ndarray, list[FuseResult]]:
    """Pure form without history (the fix is valid now, no receiver lag): returns new
    ``(x, P, results)`` (6 rows).

    ``vel_derived_ne_mps``: N/E velocity from consecutive fixes for a receiver that sends none
    (see :func:`derived_velocity`): the heading reset when ``heading_known`` is False, then fused as
    N/E velocity. ``decoupled``: the heading is unknown and the horizontal channel already GPS-driven
    (``yaw_aligned`` = YAW_DECOUPLED; the fix is fused N/E only with the yaw decoupled)."""
    try:
        state = filter_state_around(x, P, replace(params, gps_lag_sigma_s=0.0))
    except ValueError as e:
        raise ValueError(f"fuse_gps: {e}") from None
    mem = state.mem
    mem[0]["yaw_known"] = 1 if heading_known else 0
    mem[0]["yaw_aligned"] = YAW_DECOUPLED if decoupled else 0
    mem[0]["gps_last_accept_t"] = time_s
    res = np.zeros((GPS_ROWS, 4))
    fix = GpsFix(
        np.asarray(pos_ned_m, dtype=np.float64),
        np.asarray(vel_ned_mps, dtype=np.float64),
        params.gps_pos_sigma_h_m if sigma_h_m is None else float(sigma_h_m),
        params.gps_pos_sigma_v_m if sigma_v_m is None else float(sigma_v_m),
        params.gps_vel_sigma_mps if sigma_vel_mps is None else float(sigma_vel_mps),
        bool(horizontal_only),
        np.full(2, np.nan)
        if vel_derived_ne_mps is None
        else np.asarray(vel_derived_ne_mps, dtype=np.float64),
        float(sigma_vel_derived_mps),
        0.0,
    )
    fuse_gps_kernel(state, float(time_s), fix, res)
    return state.x, state.P, [FuseResult.from_row(r) for r in res]
