"""Flight phases and events, and the predictions a flight director wants: apogee and landing.

A causal detector, run once per IMU sample on the estimated state and the axial specific
force ``f_a = (f_m − b_a)·a`` (the accelerometer along the rocket axis):

    pad     → boost    f_a > liftoff_accel for liftoff_confirm_s; liftoff dated to when f_a first
                       rose above liftoff_start (on a pad f_a ≈ g until thrust exceeds weight)
    boost   → coast    f_a < burnout_accel (only drag left) for burnout_confirm_s → a burnout
    coast   → boost    f_a > stage_accel for stage_confirm_s → the next stage (two-stage, air-start)
    coast   → apogee   v_d crosses 0 upward (the rocket starts to fall), dated by interpolation
    apogee  → drogue   |f| > its free-fall floor + 1.5 m/s² for 0.1 s (a parachute's drag), dated
                       to when it first rose 0.3 m/s² above the floor; the same rule runs in coast
                       once the rocket climbs slower than g0·DEPLOY_EARLY_S, there with a shock
                       (|f| > g + deploy_accel) besides: a flight computer that fires its drogue on
                       its own apogee, a little before ours (the Kairos booster: the charge at 23.19 s,
                       our v_d crossing 0 at 23.84 s), dates the drogue; the phase still follows
                       v_d (apogee), then goes straight on to drogue
    drogue  → main     |f| > g + deploy_accel for 0.05 s, at least main_min_delay_s after the drogue,
                       dated to when |f| first rose 0.9 m/s² above g, confirmed when within
                       main_confirm_window_s the descent rate (at least main_min_descent_mps at the
                       spike, main_min_height_m up: a canopy must have a descent to slow, and the
                       ground stops a rocket too) falls below main_slowdown_fraction of
                       its value at the spike and stays there for main_confirm_hold_s (both smoothed
                       over VD_EMA_TIME_S; a late ejection shock under the drogue does not slow it,
                       the drogue's own snatch slows it for a moment — the rebound — and a glitch
                       of the velocity estimate fakes a moment of slowdown; a main holds it). A
                       step of v_d that the specific force cannot make in one sample
                       (|Δv_d| > (|f| + g)·dt + VD_JUMP_MPS) is the filter correcting its estimate
                       (a reset to the barometer or GPS), not motion: the smoothed rate and the rate
                       at a pending spike are shifted by it, so a corrected drift is no slowdown
    any descent → landed  still (| |f| − g | small, |ω| < landing_gyro_max (both adapted to the
                       pad noise, see step._adapt_static_thresholds): a canopy swings, the
                       ground does not) for landing_confirm_s, not contradicted by a moving GPS fix,
                       dated to the start of that stillness

Predicted apogee, while coasting upward (vertical point mass with quadratic drag whose
coefficient is estimated from the measured deceleration, k = −f_a / |v|² (1/m)):

    h_apo = h + ln(1 + k' v_u² / g) / (2k'),   t_apo = t + atan(v_u √(k'/g)) / √(k' g),   k' = k |v| / v_u

(the drag-free limits are v_u² / 2g and v_u / g). Predicted landing point, under canopy:
``p_ne + v_ne · h / v_d`` (the current drift carried to the ground at the current descent rate).
"""

from __future__ import annotations

import math

import numpy as np

from estimator.eskf.memory import APOGEE, BOOST, COAST, DROGUE, LANDED, MAIN, MAX_STAGES, PAD
from estimator.eskf.state_layout import P_I, V_I
from estimator.jit import njit

DEPLOY_DROGUE_ACCEL_MPS2 = 1.5
"""A parachute opening in free fall shows as |f| rising this far above its free-fall floor (m/s²)."""
DEPLOY_START_MPS2 = 0.3
"""… and is dated to when |f| first rose this far above it."""
DEPLOY_DROGUE_CONFIRM_S = 0.1
PREDICTION_PERIOD_S = 0.05
VD_EMA_TIME_S = 1.0
"""Time constant of the smoothed descent rate used to confirm a main (s)."""
VD_JUMP_MPS = 5.0
"""A step of the estimated v_d this much (m/s) beyond what |f| + g can make in one sample is a
correction of the estimate (the Kairos booster under its drogue: 45 → 11 m/s at one barometer
reset, after 10 s of inertial drift under a tumbling drogue)."""
DEPLOY_EARLY_S = 2.0
"""A deployment shock is taken for the drogue in coast once the climb rate is below g0 times this
(s): within about this long of apogee."""


@njit(cache=True)
def predict_apogee(alt_m: float, v_up_mps: float, speed_mps: float, drag_k_per_m: float, g: float):
    """(height gain (m), time to apogee (s)) of a coasting rocket; see the module docstring."""
    if v_up_mps <= 0.0:
        return 0.0, 0.0
    k = drag_k_per_m * speed_mps / v_up_mps if drag_k_per_m > 0 else 0.0
    if k * v_up_mps * v_up_mps < 1e-6 * g:
        return v_up_mps * v_up_mps / (2.0 * g), v_up_mps / g
    gain = math.log(1.0 + k * v_up_mps * v_up_mps / g) / (2.0 * k)
    dt = math.atan(v_up_mps * math.sqrt(k / g)) / math.sqrt(k * g)
    return gain, dt


@njit(cache=True)
def predict_landing(pn: float, pe: float, alt_m: float, vn: float, ve: float, vd: float):
    """(north, east) where the current descent reaches the pad's altitude; NaN if not descending."""
    if vd <= 0.5 or alt_m <= 0.0:
        return math.nan, math.nan
    t = alt_m / vd
    return pn + vn * t, pe + ve * t


@njit(cache=True)
def update_phase(
    mem: np.ndarray,
    prm: np.ndarray,
    t: float,
    x: np.ndarray,
    axial_mps2: float,
    f_norm_mps2: float,
    w_norm_rps: float,
    g0: float,
) -> bool:
    """Advance the phase detector by one IMU sample; returns True when the phase changed."""
    m = mem[0]
    phase = m.phase
    vn, ve, vd = x[V_I], x[V_I + 1], x[V_I + 2]
    speed = math.sqrt(vn * vn + ve * ve + vd * vd)
    alt = -x[P_I + 2]
    changed = False
    # the descent rate smoothed over ~1 s (the main's slowdown is judged on it, not on one noisy sample)
    dt_ema = t - m.t_last
    a_ema = min(1.0, dt_ema / VD_EMA_TIME_S) if dt_ema > 0.0 else 1.0
    dt_vd = t - m.vd_last_t
    if dt_vd > 0.0:
        step = vd - m.vd_last
        if abs(step) > (f_norm_mps2 + g0) * dt_vd + VD_JUMP_MPS:
            # a correction of the estimate, not motion: carried into what the main is judged on
            m.vd_ema += step
            m.main_cand_vd += step
    m.vd_last = vd
    m.vd_last_t = t
    m.vd_ema = vd if not math.isfinite(m.vd_ema) else m.vd_ema + a_ema * (vd - m.vd_ema)
    if phase != PAD:
        if speed > m.max_speed_mps:
            m.max_speed_mps = speed
        if f_norm_mps2 > m.max_accel_mps2:
            m.max_accel_mps2 = f_norm_mps2
        if alt > m.max_alt_m:
            m.max_alt_m = alt
            m.max_alt_s = t

    if phase == PAD:
        changed = _pad_to_boost(mem, prm, t, axial_mps2)
    elif phase == BOOST:
        changed = _boost_to_coast(mem, prm, t, axial_mps2)
    elif phase == COAST:
        if -vd < g0 * DEPLOY_EARLY_S and not math.isfinite(m.drogue_s):
            _watch_early_drogue(mem, prm, t, f_norm_mps2, g0)
        changed = _coast_to_boost_or_apogee(mem, prm, t, axial_mps2, vd)
    elif phase == APOGEE:
        if math.isfinite(m.drogue_s):  # fired in coast, before v_d crossed 0
            m.phase = DROGUE
            changed = True
        else:
            changed = _apogee_to_drogue(mem, t, f_norm_mps2)
    elif phase == DROGUE and t - m.drogue_s >= prm[0].main_min_delay_s:
        changed = _drogue_to_main(mem, prm, t, f_norm_mps2, g0, alt)

    # landing, from any descent phase: still (a parachute swings, the ground does not) and not
    # contradicted by GPS (a recent fix moving faster than landing_speed)
    if m.phase in (APOGEE, DROGUE, MAIN) and not changed:
        changed = _to_landed(mem, prm, t, f_norm_mps2, w_norm_rps, g0)
    if m.phase == LANDED and math.isfinite(m.landing_s) and t - m.landing_s < 5.0:
        # the position where it came to rest, as the static updates settle it
        m.landing_n_m = x[P_I]
        m.landing_e_m = x[P_I + 1]
    m.last_axial_mps2 = axial_mps2

    # predictions, a few times a second
    if not (math.isfinite(m.pred_last_t) and t - m.pred_last_t < PREDICTION_PERIOD_S):
        m.pred_last_t = t
        _predict_apogee_and_landing(mem, t, x, axial_mps2, speed, g0)
    return changed


@njit(cache=True, inline="always")
def _pad_to_boost(mem: np.ndarray, prm: np.ndarray, t: float, axial_mps2: float) -> bool:
    p = prm[0]
    m = mem[0]
    if axial_mps2 > p.liftoff_start_mps2:
        if not math.isfinite(m.phase_start_t):
            m.phase_start_t = t  # first rise above liftoff_start
    else:
        m.phase_start_t = math.nan
    if axial_mps2 > p.liftoff_accel_mps2:
        if not math.isfinite(m.phase_cand_t):
            m.phase_cand_t = t
        if t - m.phase_cand_t >= p.liftoff_confirm_s:
            m.liftoff_s = m.phase_start_t if math.isfinite(m.phase_start_t) else m.phase_cand_t
            m.phase = BOOST
            m.phase_cand_t = math.nan
            m.phase_start_t = math.nan
            return True
    else:
        m.phase_cand_t = math.nan
    return False


@njit(cache=True, inline="always")
def _boost_to_coast(mem: np.ndarray, prm: np.ndarray, t: float, axial_mps2: float) -> bool:
    p = prm[0]
    m = mem[0]
    if axial_mps2 < p.burnout_accel_mps2:
        if not math.isfinite(m.phase_cand_t):
            m.phase_cand_t = t
        if t - m.phase_cand_t >= p.burnout_confirm_s:
            if m.n_burnout < MAX_STAGES:
                m.burnout_s[m.n_burnout] = m.phase_cand_t
            m.n_burnout += 1
            m.phase = COAST
            m.phase_cand_t = math.nan
            return True
    else:
        m.phase_cand_t = math.nan
    return False


@njit(cache=True, inline="always")
def _coast_to_boost_or_apogee(
    mem: np.ndarray, prm: np.ndarray, t: float, axial_mps2: float, vd: float
) -> bool:
    p = prm[0]
    m = mem[0]
    if axial_mps2 > p.stage_accel_mps2:
        if not math.isfinite(m.phase_cand_t):
            m.phase_cand_t = t
        if t - m.phase_cand_t >= p.stage_confirm_s:
            m.phase = BOOST
            m.phase_cand_t = math.nan
            return True
    else:
        m.phase_cand_t = math.nan
    if vd >= 0.0:
        m.phase = APOGEE
        m.apogee_s = m.max_alt_s
        m.apogee_m = m.max_alt_m
        m.phase_cand_t = math.nan
        # the drogue's watch starts afresh from the free fall (its floor in coast was the drag's)
        m.deploy_floor_mps2 = math.nan
        m.deploy_cand_t = math.nan
        m.deploy_start_t = math.nan
        return True
    return False


@njit(cache=True, inline="always")
def _watch_early_drogue(mem: np.ndarray, prm: np.ndarray, t: float, f_norm_mps2: float, g0: float) -> None:
    """The drogue's rule in coast near apogee, with a shock besides; dates ``drogue_s``, the phase
    stays coast (its apogee is v_d's)."""
    m = mem[0]
    if f_norm_mps2 > g0 + prm[0].deploy_accel_mps2 and not math.isfinite(m.deploy_shock_t):
        m.deploy_shock_t = t
    fired = _deploy_rule(mem, t, f_norm_mps2)
    if math.isfinite(fired) and math.isfinite(m.deploy_shock_t):
        m.drogue_s = fired
    elif not math.isfinite(m.deploy_start_t):
        m.deploy_shock_t = math.nan  # |f| back at its floor (or a rise without a shock): no parachute


@njit(cache=True, inline="always")
def _apogee_to_drogue(mem: np.ndarray, t: float, f_norm_mps2: float) -> bool:
    """A parachute opening shows as |f| rising from its free-fall floor (the body's own drag)."""
    m = mem[0]
    fired = _deploy_rule(mem, t, f_norm_mps2)
    if not math.isfinite(fired):
        return False
    m.drogue_s = fired
    m.phase = DROGUE
    return True


@njit(cache=True, inline="always")
def _deploy_rule(mem: np.ndarray, t: float, f_norm_mps2: float) -> float:
    """|f| above its floor + DEPLOY_DROGUE_ACCEL for DEPLOY_DROGUE_CONFIRM_S: returns the time it
    first rose DEPLOY_START above the floor (and starts over), else NaN."""
    m = mem[0]
    if not math.isfinite(m.deploy_floor_mps2) or f_norm_mps2 < m.deploy_floor_mps2:
        m.deploy_floor_mps2 = f_norm_mps2
    if f_norm_mps2 > m.deploy_floor_mps2 + DEPLOY_START_MPS2:
        if not math.isfinite(m.deploy_start_t):
            m.deploy_start_t = t
    else:
        m.deploy_start_t = math.nan
    if f_norm_mps2 > m.deploy_floor_mps2 + DEPLOY_DROGUE_ACCEL_MPS2:
        if not math.isfinite(m.deploy_cand_t):
            m.deploy_cand_t = t
        if t - m.deploy_cand_t >= DEPLOY_DROGUE_CONFIRM_S:
            fired = m.deploy_start_t if math.isfinite(m.deploy_start_t) else m.deploy_cand_t
            m.deploy_start_t = math.nan
            m.deploy_cand_t = math.nan
            return fired
    else:
        m.deploy_cand_t = math.nan
    return math.nan


@njit(cache=True, inline="always")
def _drogue_to_main(
    mem: np.ndarray, prm: np.ndarray, t: float, f_norm_mps2: float, g0: float, alt_m: float
) -> bool:
    p = prm[0]
    m = mem[0]
    if f_norm_mps2 > g0 + 3.0 * DEPLOY_START_MPS2:
        if not math.isfinite(m.phase_start_t):
            m.phase_start_t = t
    else:
        m.phase_start_t = math.nan
    if f_norm_mps2 > g0 + p.deploy_accel_mps2:
        if not math.isfinite(m.phase_cand_t):
            m.phase_cand_t = t
        if t - m.phase_cand_t >= 0.05 and not math.isfinite(m.main_cand_s) and alt_m >= p.main_min_height_m:
            m.main_cand_s = m.phase_start_t if math.isfinite(m.phase_start_t) else m.phase_cand_t
            m.main_cand_vd = m.vd_ema
            m.main_slow_t = math.nan
    else:
        m.phase_cand_t = math.nan
    if not math.isfinite(m.main_cand_s):
        return False
    if m.main_cand_vd < p.main_min_descent_mps:
        m.main_cand_s = math.nan  # nothing to slow down (just past apogee, a snatch): no canopy's sign
        m.main_slow_t = math.nan
        return False
    # confirmed by the slower descent a main gives, held
    slower = t - m.main_cand_s >= 0.3 and m.vd_ema < p.main_slowdown_fraction * m.main_cand_vd
    if not slower:
        m.main_slow_t = math.nan
    elif not math.isfinite(m.main_slow_t):
        m.main_slow_t = t
    if slower and t - m.main_slow_t >= p.main_confirm_hold_s:
        m.main_s = m.main_cand_s
        m.phase = MAIN
        m.phase_cand_t = math.nan
        m.phase_start_t = math.nan
        m.main_cand_s = math.nan
        m.main_slow_t = math.nan
        return True
    if t - m.main_cand_s > p.main_confirm_window_s and not slower:
        m.main_cand_s = math.nan  # a shock, not a main: keep looking
        m.main_slow_t = math.nan
    return False


@njit(cache=True, inline="always")
def _to_landed(
    mem: np.ndarray, prm: np.ndarray, t: float, f_norm_mps2: float, w_norm_rps: float, g0: float
) -> bool:
    p = prm[0]
    m = mem[0]
    tol = m.static_accel_tol if math.isfinite(m.static_accel_tol) else p.static_accel_tol_mps2
    w_max = m.landing_gyro_max if math.isfinite(m.landing_gyro_max) else p.landing_gyro_max_rps
    still = abs(f_norm_mps2 - g0) < 0.5 * tol and w_norm_rps < w_max
    if not still:
        m.land_start_t = math.nan
        return False
    if not math.isfinite(m.land_start_t):
        m.land_start_t = t
    # a fix valid after the stillness began that still moves contradicts it
    if m.gps_speed_t >= m.land_start_t and m.gps_speed_mps > 1.5 * p.landing_speed_mps:
        m.land_start_t = t
    if t - m.land_start_t >= p.landing_confirm_s:
        m.landing_s = m.land_start_t
        m.phase = LANDED
        return True
    return False


@njit(cache=True, inline="always")
def _predict_apogee_and_landing(
    mem: np.ndarray, t: float, x: np.ndarray, axial_mps2: float, speed: float, g0: float
) -> None:
    m = mem[0]
    vn, ve, vd = x[V_I], x[V_I + 1], x[V_I + 2]
    alt = -x[P_I + 2]
    if m.phase == COAST and -vd > 0.0:
        if speed > 5.0 and axial_mps2 < 0.0:
            k_now = -axial_mps2 / (speed * speed)
            m.drag_k_per_m = k_now if m.drag_k_per_m <= 0 else 0.7 * m.drag_k_per_m + 0.3 * k_now
        gain, dt_apo = predict_apogee(alt, -vd, speed, m.drag_k_per_m, g0)
        m.pred_apogee_m = alt + gain
        m.pred_apogee_s = t + dt_apo
    elif m.phase == BOOST:
        m.pred_apogee_m = math.nan
        m.pred_apogee_s = math.nan
    elif m.phase in (APOGEE, DROGUE, MAIN):
        m.pred_apogee_m = m.apogee_m
        m.pred_apogee_s = m.apogee_s
        ln, le = predict_landing(x[P_I], x[P_I + 1], alt, vn, ve, vd)
        m.pred_land_n_m = ln
        m.pred_land_e_m = le
    elif m.phase == LANDED:
        m.pred_land_n_m = m.landing_n_m
        m.pred_land_e_m = m.landing_e_m
