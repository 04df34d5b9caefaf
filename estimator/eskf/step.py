"""One filter cycle per sample: decide what to do with it, then predict or fuse (PX4 ``control.cpp``).

The three entry points, one per sensor, are numba kernels that take the filter's state
(:class:`~estimator.eskf.filter_state.FilterState`) and one sample; the live
:class:`~estimator.filter.Estimator` and the headless :func:`~estimator.run.run` call the same
ones, so both produce the same numbers:

- :func:`imu_step` — checks the sample (NaN, time going backwards, duplicates, gaps,
  saturation), aligns on the pad, predicts, runs the static updates while still, updates
  the phase detector;
- :func:`gps_step` — checks the fix (quality, NaN, order), keeps the pad origin, converts
  to NED and fuses it (:mod:`estimator.eskf.fuse_gps`);
- :func:`baro_step` — keeps the pad pressure, converts to altitude and fuses it
  (:mod:`estimator.eskf.fuse_baro`).

:func:`imu_step` reads from the top as PX4's ``Ekf::update()`` does: check the sample, detect
clipping, compensate the Earth rate, then align (before the first state) or predict (state and
covariance), the static updates, the phase detector.

The gyro is compensated for the Earth's rotation (ω_ie in NED at the pad latitude, rotated
into the body frame) before anything else, so that the pad mean is the sensor's bias alone.
"""

from __future__ import annotations

import math

import numpy as np

from estimator.eskf.alignment import detect_axis_kernel, initial_attitude_kernel
from estimator.eskf.filter_state import FilterState
from estimator.eskf.fuse_baro import (
    BARO_FUSED,
    BARO_REJECTED,
    BARO_SPEED_GATED,
    altitude_above_pad_m,
    baro_sigma_m,
    fuse_baro_kernel,
    isa_pad_temperature_k,
    mach_number,
    track_baro_scatter,
)
from estimator.eskf.fuse_gps import (
    GPS_FUSED,
    GPS_PARTIAL,
    GPS_REJECTED,
    YAW_DECOUPLED,
    GpsFix,
    decouple_horizontal,
    derived_velocity,
    fuse_gps_kernel,
    gps_fix_is_good,
)
from estimator.eskf.fuse_static import STATIC_ROWS, fuse_static_kernel
from estimator.eskf.history import HIST_P, HIST_V, history_push, history_shift, history_state
from estimator.eskf.memory import (
    APOGEE,
    BARO_SCALE_HELD,
    BARO_SCALE_LEARNING,
    BARO_SCALE_OFF,
    BOOST,
    COAST,
    DROGUE,
    LANDED,
    MAIN,
    PAD,
)
from estimator.eskf.phases import update_phase
from estimator.eskf.predict import NOISE_BOOST, NOISE_FLIGHT, NOISE_PAD, predict_kernel
from estimator.eskf.state_layout import (
    BA_I,
    BB_I,
    BG_I,
    DBA_I,
    DBB_I,
    DBG_I,
    DKB_I,
    DP_I,
    DSG_I,
    DTHETA_I,
    DV_I,
    KB_I,
    NE,
    P_I,
    Q_I,
    SG_I,
    V_I,
)
from estimator.eskf.thrust_axis import settle_rocket_axis, sum_thrust_direction
from estimator.jit import njit
from estimator.math import nbmath
from estimator.math.constants import EARTH_RATE_RPS, STANDARD_GRAVITY_MPS2
from estimator.math.geodesy import ecef_to_ned_matrix, geodetic_to_ecef, normal_gravity_mps2

DEFAULT_LATITUDE_RAD = math.radians(45.0)

IMU_OK = 0
IMU_ALIGNED = 1
"""This sample completed the pad alignment: the first state."""
IMU_NOT_ALIGNED = -1
IMU_SKIP_NAN = 2
IMU_SKIP_BACKWARDS = 3
IMU_SKIP_DUPLICATE = 4

GPS_SKIPPED = -1


@njit(cache=True)
def _finite3(v: np.ndarray) -> bool:
    return math.isfinite(v[0]) and math.isfinite(v[1]) and math.isfinite(v[2])


@njit(cache=True)
def _set_latitude(mem: np.ndarray, prm: np.ndarray, lat_rad: float, alt_m: float) -> None:
    """Earth rate in NED and (unless configured) gravity at the pad latitude."""
    m = mem[0]
    m.earth_rate_n[0] = EARTH_RATE_RPS * math.cos(lat_rad)
    m.earth_rate_n[1] = 0.0
    m.earth_rate_n[2] = -EARTH_RATE_RPS * math.sin(lat_rad)
    if not math.isfinite(prm[0].gravity_mps2):
        m.g0 = normal_gravity_mps2(lat_rad, alt_m)


@njit(cache=True)
def _initialise(
    state: FilterState,
    f_mean: np.ndarray,
    w_mean: np.ndarray,
    still_s: float,
    tilt_sigma_rad: float,
    bias_sigma_rps: float,
) -> None:
    """First state from the pad means: tilt from gravity, heading from the azimuth, bias = mean rate.

    ``bias_sigma_rps`` < 0: the gyro bias 1σ of a full pad (the noise averaged over ``still_s``)."""
    x, P, axis_b = state.x, state.P, state.axis_b
    p = state.prm[0]
    m = state.mem[0]
    if axis_b[0] == 0.0 and axis_b[1] == 0.0 and axis_b[2] == 0.0:
        detect_axis_kernel(f_mean, axis_b)
    f_true = np.empty(3)  # the pad specific force less the accelerometer bias we start from
    f_true[0] = f_mean[0] - p.accel_bias_x0_mps2
    f_true[1] = f_mean[1] - p.accel_bias_y0_mps2
    f_true[2] = f_mean[2] - p.accel_bias_z0_mps2
    q = np.empty(4)
    known = initial_attitude_kernel(f_true, axis_b, state.azimuth_rad, q)
    m.yaw_known = 1 if known else 0
    m.yaw_aligned = 0
    for i in range(x.shape[0]):
        x[i] = 0.0
    for i in range(4):
        x[Q_I + i] = q[i]
    for i in range(3):
        x[BG_I + i] = w_mean[i] if still_s > 0 else 0.0
    x[BA_I] = p.accel_bias_x0_mps2
    x[BA_I + 1] = p.accel_bias_y0_mps2
    x[BA_I + 2] = p.accel_bias_z0_mps2
    x[SG_I] = p.gyro_scale0
    for i in range(NE):
        for j in range(NE):
            P[i, j] = 0.0
    for i in range(2):
        P[DTHETA_I + i, DTHETA_I + i] = tilt_sigma_rad**2
    yaw_sigma = p.yaw_sigma_known_rad if known else p.yaw_sigma_unknown_rad
    P[DTHETA_I + 2, DTHETA_I + 2] = yaw_sigma**2
    bias_sigma = p.gyro_bias_sigma0_rps
    if bias_sigma_rps >= 0.0:
        bias_sigma = bias_sigma_rps
    elif still_s > 0:
        bias_sigma = min(bias_sigma, max(p.gyro_noise_rps_rthz / math.sqrt(still_s), 1e-5))
    for i in range(3):
        P[DV_I + i, DV_I + i] = 0.01**2
        P[DP_I + i, DP_I + i] = 0.01**2
        P[DBG_I + i, DBG_I + i] = bias_sigma**2
        P[DBA_I + i, DBA_I + i] = p.accel_bias_sigma0_mps2**2
    P[DSG_I, DSG_I] = p.gyro_scale_sigma0**2 if p.estimate_gyro_scale > 0.5 else 1e-14
    P[DBB_I, DBB_I] = p.baro_bias_sigma0_m**2
    x[KB_I] = p.baro_scale0
    P[DKB_I, DKB_I] = 0.0  # estimated from the first 3-D GPS fix fused (gps_step)
    m.baro_scale_on = BARO_SCALE_OFF
    m.aligned = 1
    m.st_n = 0


MIN_NOISE_SAMPLES = 10
"""Fewer still samples than this do not measure the pad noise: the static thresholds take their caps."""


@njit(cache=True)
def _adapt_static_thresholds(
    mem: np.ndarray, prm: np.ndarray, n: int, sigma_f: float, sigma_w: float, pad_cut_short: bool
) -> None:
    """Static thresholds from the pad noise measured while aligning.

    Implements: tol = min(max(static_accel_tol, k σ_|f|), align_accel_tol), and the same for the
    gyro (σ_ω = RMS of ω − mean ω over the pad) against static_gyro_max and landing_gyro_max,
    with k = static_noise_sigmas. With fewer than MIN_NOISE_SAMPLES samples the noise is not
    measured: a pad cut short by liftoff takes the caps (only the landing uses them then), a full
    pad of a slow IMU (a few Hz: an autopilot's telemetry) the strict static_* values.
    """
    p = prm[0]
    m = mem[0]
    k = p.static_noise_sigmas
    if n < MIN_NOISE_SAMPLES:
        sigma_f = p.align_accel_tol_mps2 / k if pad_cut_short else 0.0
        sigma_w = p.align_gyro_max_rps / k if pad_cut_short else 0.0
    m.static_accel_tol = min(
        max(p.static_accel_tol_mps2, k * sigma_f), max(p.align_accel_tol_mps2, p.static_accel_tol_mps2)
    )
    m.static_gyro_max = min(
        max(p.static_gyro_max_rps, k * sigma_w), max(p.align_gyro_max_rps, p.static_gyro_max_rps)
    )
    m.landing_gyro_max = min(
        max(p.landing_gyro_max_rps, k * sigma_w), max(p.align_gyro_max_rps, p.landing_gyro_max_rps)
    )


@njit(cache=True, inline="always")
def _collect_pad(
    mem: np.ndarray,
    prm: np.ndarray,
    t: float,
    f_m: np.ndarray,
    w_m: np.ndarray,
    dt: float,
    f_norm_raw: float,
    accel_clipped: bool,
) -> bool:
    """Add a still sample to the pad sums (exponential means of every sample for the fallback);
    returns "rising": |f| left the still band upwards (thrust)."""
    p = prm[0]
    m = mem[0]
    # exponential means for the fallback alignment (time constant 0.5 s)
    a_ema = 1.0 if m.have_prev == 0 else min(1.0, dt / 0.5)
    for i in range(3):
        m.f_ema[i] += a_ema * (f_m[i] - m.f_ema[i])
        m.w_ema[i] += a_ema * (w_m[i] - m.w_ema[i])
    w_norm = math.sqrt(w_m[0] ** 2 + w_m[1] ** 2 + w_m[2] ** 2)
    dev = f_norm_raw - m.g0
    still = abs(dev) < p.align_accel_tol_mps2 and w_norm < p.align_gyro_max_rps and not accel_clipped
    rising = dev >= p.align_accel_tol_mps2
    if still:
        if m.align_n == 0:
            m.align_t0 = t
            m.align_fn_sum = 0.0
            m.align_fn_sq = 0.0
            for i in range(3):
                m.align_f_sum[i] = 0.0
                m.align_w_sum[i] = 0.0
                m.align_w_sq[i] = 0.0
        m.align_n += 1
        m.align_fn_sum += f_norm_raw
        m.align_fn_sq += f_norm_raw * f_norm_raw
        for i in range(3):
            m.align_f_sum[i] += f_m[i]
            m.align_w_sum[i] += w_m[i]
            m.align_w_sq[i] += w_m[i] * w_m[i]
    elif not rising:
        m.align_n = 0  # moved (handled, tipped, a knock downwards): start again
    return rising


@njit(cache=True)
def _align_step(
    state: FilterState,
    t: float,
    f_m: np.ndarray,
    w_m: np.ndarray,
    dt: float,
    f_norm_raw: float,
    accel_clipped: bool,
) -> int:
    """One IMU sample before the alignment: collect the still pad, align when it is long enough.

    Still = | |f| − g | < align_accel_tol and |ω| < align_gyro_max. Aligns (IMU_ALIGNED):

    - after ``align_time_s`` of still samples (the full pad);
    - when |f| leaves the still band upwards (thrust, > g + align_accel_tol) before that, on the
      ``align_min_samples`` or more still samples there are (a real log starting just before
      liftoff; the gyro bias 1σ is then the measured noise / √n, never below the full-pad value);
    - with fewer, once |f| exceeds liftoff_accel (clear boost): the specific force is along the
      rail, the tilt from it (or from the few still samples) with 5 × tilt_sigma0, the bias unknown;
    - never still: after ``align_timeout_s``, from the mean of what there is.

    The pad noise (σ of |f|, σ of ω) measured on the still samples sets the static thresholds
    (:func:`_adapt_static_thresholds`).
    """
    p = state.prm[0]
    m = state.mem[0]
    rising = _collect_pad(state.mem, state.prm, t, f_m, w_m, dt, f_norm_raw, accel_clipped)
    n = m.align_n
    ready = n > 1 and t - m.align_t0 >= p.align_time_s
    cut_short = rising and n >= p.align_min_samples
    in_boost = rising and not cut_short and f_norm_raw > p.liftoff_accel_mps2
    timeout = t - m.first_t >= p.align_timeout_s
    if not (ready or cut_short or in_boost or timeout):
        return IMU_NOT_ALIGNED
    f_mean = np.empty(3)
    w_mean = np.empty(3)
    sigma_f = 0.0
    sigma_w = 0.0
    if n > 0:
        mean_fn = m.align_fn_sum / n
        sigma_f = math.sqrt(max(m.align_fn_sq / n - mean_fn * mean_fn, 0.0))
        for i in range(3):
            f_mean[i] = m.align_f_sum[i] / n
            w_mean[i] = m.align_w_sum[i] / n
            sigma_w += max(m.align_w_sq[i] / n - w_mean[i] * w_mean[i], 0.0)
        sigma_w = math.sqrt(sigma_w)
    tilt_sigma = p.tilt_sigma0_rad
    bias_sigma = -1.0
    if ready:
        still_s = t - m.align_t0
    elif cut_short:
        still_s = max(t - m.align_t0, 1e-3)
        m.n_align_short_pad += 1
        full = min(p.gyro_bias_sigma0_rps, max(p.gyro_noise_rps_rthz / math.sqrt(still_s), 1e-5))
        bias_sigma = max(full, sigma_w / math.sqrt(3.0 * n))  # per axis: σ_ω/√3, mean of n
    elif in_boost:
        m.n_align_in_boost += 1
        if n == 0:
            for i in range(3):
                f_mean[i] = f_m[i]
        for i in range(3):
            w_mean[i] = 0.0
        still_s = 0.0
        tilt_sigma = 5.0 * p.tilt_sigma0_rad
        n = 0
    else:
        for i in range(3):
            f_mean[i] = m.f_ema[i]
            w_mean[i] = 0.0
        still_s = 0.0
        n = 0
    if math.sqrt(f_mean[0] ** 2 + f_mean[1] ** 2 + f_mean[2] ** 2) < 1.0:
        f_mean[0] = 0.0
        f_mean[1] = 0.0
        f_mean[2] = m.g0  # free fall or garbage: assume level, heading unknown
    _initialise(state, f_mean, w_mean, still_s, tilt_sigma, bias_sigma)
    _adapt_static_thresholds(state.mem, state.prm, n, sigma_f, sigma_w, cut_short or in_boost)
    history_push(state.hist, state.mem, t, state.x)
    return IMU_ALIGNED


@njit(cache=True)
def imu_step(state: FilterState, t: float, f_m: np.ndarray, w_raw: np.ndarray) -> int:
    """Process one IMU sample (vehicle time ``t`` s, specific force ``f_m`` m/s², rate ``w_raw``
    rad/s, body) in place; returns an IMU_* code."""
    code = _check_imu_sample(state.mem, state.prm, t, f_m, w_raw)
    if code != IMU_OK:
        return code
    accel_clipped, gyro_clipped = _detect_clipping(state.mem, state.prm, f_m, w_raw)
    w_m = state.ws_v[12, :3]
    _compensate_earth_rate(state, w_raw, w_m)
    m = state.mem[0]
    dt = t - m.t_last if m.have_prev == 1 else 0.0
    f_norm_raw = math.sqrt(f_m[0] ** 2 + f_m[1] ** 2 + f_m[2] ** 2)
    if m.aligned == 0:
        code = _align_step(state, t, f_m, w_m, dt, f_norm_raw, accel_clipped)
        m.have_prev = 1
        _remember_sample(state.mem, t, f_m, w_m)
        return code
    _predict_step(state, t, f_m, w_m, dt, f_norm_raw, accel_clipped, gyro_clipped)
    axial, f_norm, w_norm = _corrected_magnitudes(state, f_m, w_m)
    _static_step(state, t, f_m, w_m, dt, f_norm, w_norm, accel_clipped)
    phase_before = m.phase
    if phase_before == BOOST:
        sum_thrust_direction(state.mem, state.ws_v[15, :3], accel_clipped)  # f_m − b_a
    update_phase(state.mem, state.prm, t, state.x, axial, f_norm, w_norm, m.g0)
    if phase_before == BOOST and m.phase == COAST:
        settle_rocket_axis(state)
    _remember_sample(state.mem, t, f_m, w_m)
    m.last_axial_mps2 = axial
    return IMU_OK


@njit(cache=True, inline="always")
def _check_imu_sample(mem: np.ndarray, prm: np.ndarray, t: float, f_m: np.ndarray, w_raw: np.ndarray) -> int:
    """Count the sample; IMU_SKIP_* for NaN, repeated or backwards time, else IMU_OK (the first sample
    sets the Earth rate and gravity at the configured latitude, 45° without one)."""
    p = prm[0]
    m = mem[0]
    m.n_imu += 1
    if not (math.isfinite(t) and _finite3(f_m) and _finite3(w_raw)):
        m.n_imu_nan += 1
        return IMU_SKIP_NAN
    if m.have_prev == 1:
        if t == m.t_last:
            m.n_imu_duplicate += 1
            return IMU_SKIP_DUPLICATE
        if t < m.t_last:
            m.n_imu_backwards += 1
            return IMU_SKIP_BACKWARDS
    if not math.isfinite(m.first_t):
        m.first_t = t
        for i in range(3):
            m.w_first[i] = w_raw[i]
        if math.isfinite(p.pad_latitude_deg):
            _set_latitude(mem, prm, math.radians(p.pad_latitude_deg), 0.0)
        else:
            _set_latitude(mem, prm, DEFAULT_LATITUDE_RAD, 0.0)
        if math.isfinite(p.gravity_mps2):
            m.g0 = p.gravity_mps2
        elif not math.isfinite(p.pad_latitude_deg):
            m.g0 = STANDARD_GRAVITY_MPS2
    return IMU_OK


@njit(cache=True, inline="always")
def _detect_clipping(
    mem: np.ndarray, prm: np.ndarray, f_m: np.ndarray, w_raw: np.ndarray
) -> tuple[bool, bool]:
    """(accelerometer clipped, gyro clipped) for this sample; notes whether the gyro ever moved.

    Saturation: the configured full scale, or a flat top — clip_flat_samples equal large readings in a
    row at (nearly) the largest value seen so far (a quantised sensor repeats values; a clipped one
    sits at its extreme).
    """
    p = prm[0]
    m = mem[0]
    accel_clipped = False
    gyro_clipped = False
    flat_runs = p.clip_flat_samples - 1.0
    for i in range(3):
        a = abs(f_m[i])
        if a > m.f_abs_max:
            m.f_abs_max = a
        if math.isfinite(p.accel_range_mps2) and a >= p.clip_fraction * p.accel_range_mps2:
            accel_clipped = True
        if m.have_prev == 1 and a > 2.0 * STANDARD_GRAVITY_MPS2 and f_m[i] == m.f_prev[i]:
            m.f_flat_n[i] += 1
            if m.f_flat_n[i] >= flat_runs and a >= p.clip_fraction * m.f_abs_max:
                accel_clipped = True
        else:
            m.f_flat_n[i] = 0
        wa = abs(w_raw[i])
        if wa > m.w_abs_max:
            m.w_abs_max = wa
        if math.isfinite(p.gyro_range_rps) and wa >= p.clip_fraction * p.gyro_range_rps:
            gyro_clipped = True
        if m.have_prev == 1 and wa > 5.0 and w_raw[i] == m.w_prev[i]:
            m.w_flat_n[i] += 1
            if m.w_flat_n[i] >= flat_runs and wa >= p.clip_fraction * m.w_abs_max:
                gyro_clipped = True
        else:
            m.w_flat_n[i] = 0
    if m.gyro_moved == 0 and (
        w_raw[0] != m.w_first[0] or w_raw[1] != m.w_first[1] or w_raw[2] != m.w_first[2]
    ):
        m.gyro_moved = 1
    if accel_clipped:
        m.n_accel_clipped += 1
    if gyro_clipped:
        m.n_gyro_clipped += 1
    return accel_clipped, gyro_clipped


@njit(cache=True, inline="always")
def _compensate_earth_rate(state: FilterState, w_raw: np.ndarray, w_m: np.ndarray) -> None:
    """w_m = ω_raw − Rᵀ ω_ie (R of the last state; ω_raw itself before the alignment)."""
    m = state.mem[0]
    if m.aligned == 1:
        R = state.ws_m[0]
        nbmath.q_to_R(state.x[Q_I : Q_I + 4], R)
        e_b = state.ws_v[13, :3]
        nbmath.mat_t_vec(R, m.earth_rate_n, e_b)
        for i in range(3):
            w_m[i] = w_raw[i] - e_b[i]
    else:
        for i in range(3):
            w_m[i] = w_raw[i]


@njit(cache=True, inline="always")
def _remember_sample(mem: np.ndarray, t: float, f_m: np.ndarray, w_m: np.ndarray) -> None:
    m = mem[0]
    m.t_last = t
    for i in range(3):
        m.w_prev[i] = w_m[i]
        m.f_prev[i] = f_m[i]


@njit(cache=True, inline="always")
def _predict_step(
    state: FilterState,
    t: float,
    f_m: np.ndarray,
    w_m: np.ndarray,
    dt: float,
    f_norm_raw: float,
    accel_clipped: bool,
    gyro_clipped: bool,
) -> None:
    """Predict over the step with the phase's noise, inflated for a gap or a clipped sensor, and push
    the result into the history ring.

    Without a gyro after apogee, or under a parachute once the barometer has shown the accelerometer's
    descent persistently wrong (:func:`watch_canopy_descent`), the step is at constant velocity:
    f = Rᵀ(0, 0, −g) + b_a with a large acceleration noise, the barometer carrying the descent.
    """
    p = state.prm[0]
    m = state.mem[0]
    if m.phase in (PAD, LANDED):
        noise_mode = NOISE_PAD
    elif m.phase == BOOST:
        noise_mode = NOISE_BOOST
    else:
        noise_mode = NOISE_FLIGHT
    extra_att = 0.0
    extra_vel = 0.0
    if dt > p.imu_gap_s:
        m.n_imu_gap += 1
        w_norm_raw = math.sqrt(w_m[0] ** 2 + w_m[1] ** 2 + w_m[2] ** 2)
        extra_att += (0.05 * w_norm_raw * dt) ** 2 + (0.01 * dt) ** 2
        extra_vel += (0.1 * f_norm_raw * dt) ** 2
    if accel_clipped:
        extra_vel += (p.clip_accel_sigma_mps2 * dt) ** 2
    if gyro_clipped:
        extra_att += (p.clip_gyro_sigma_rps * dt) ** 2
    f_ned = state.ws_v[14, :3]
    no_gyro_descent = m.gyro_moved == 0 and m.phase >= APOGEE and m.phase != LANDED
    inertial_off = m.canopy_cv == 1 and (m.phase == DROGUE or m.phase == MAIN)
    if no_gyro_descent or inertial_off:
        # no gyro (axial-only IMU): after apogee the rocket turns over unseen, so the accelerometer
        # cannot be resolved in NED
        R = state.ws_m[0]
        nbmath.q_to_R(state.x[Q_I : Q_I + 4], R)
        f_const = state.ws_v[17, :3]
        for i in range(3):
            f_const[i] = -m.g0 * R[2, i] + state.x[BA_I + i]
        sigma_a = p.no_gyro_descent_accel_sigma_mps2 if no_gyro_descent else p.canopy_accel_sigma_mps2
        extra_vel += (sigma_a * dt) ** 2
        predict_kernel(state, f_const, f_const, w_m, dt, noise_mode, (extra_att, extra_vel), f_ned)
    else:
        predict_kernel(state, m.f_prev, f_m, w_m, dt, noise_mode, (extra_att, extra_vel), f_ned)
    history_push(state.hist, state.mem, t, state.x)


@njit(cache=True, inline="always")
def _corrected_magnitudes(state: FilterState, f_m: np.ndarray, w_m: np.ndarray) -> tuple[float, float, float]:
    """(axial specific force (f_m − b_a)·a, |f_m − b_a|, |ω corrected|): what the static test and the
    phase detector look at."""
    x = state.x
    axis_b = state.axis_b
    fb = state.ws_v[15, :3]
    wb = state.ws_v[16, :3]
    for i in range(3):
        fb[i] = f_m[i] - x[BA_I + i]
    along = (
        axis_b[0] * (w_m[0] - x[BG_I])
        + axis_b[1] * (w_m[1] - x[BG_I + 1])
        + axis_b[2] * (w_m[2] - x[BG_I + 2])
    )
    for i in range(3):
        wb[i] = w_m[i] - x[BG_I + i] - x[SG_I] * along * axis_b[i]
    axial = fb[0] * axis_b[0] + fb[1] * axis_b[1] + fb[2] * axis_b[2]
    f_norm = math.sqrt(fb[0] ** 2 + fb[1] ** 2 + fb[2] ** 2)
    w_norm = math.sqrt(wb[0] ** 2 + wb[1] ** 2 + wb[2] ** 2)
    return axial, f_norm, w_norm


@njit(cache=True, inline="always")
def _static_step(
    state: FilterState,
    t: float,
    f_m: np.ndarray,
    w_m: np.ndarray,
    dt: float,
    f_norm: float,
    w_norm: float,
    accel_clipped: bool,
) -> None:
    """On the pad and after landing: sum the still samples, and fuse each static_window_s of them
    (:func:`~estimator.eskf.fuse_static.fuse_static_kernel`)."""
    p = state.prm[0]
    m = state.mem[0]
    if not (m.phase == PAD or m.phase == LANDED):
        return
    still = abs(f_norm - m.g0) < m.static_accel_tol and w_norm < m.static_gyro_max
    if not (still and not accel_clipped and dt <= p.imu_gap_s):
        m.st_n = 0
        return
    if m.st_n == 0:
        m.st_t0 = m.t_last
        for i in range(3):
            m.st_f_sum[i] = 0.0
            m.st_w_sum[i] = 0.0
    m.st_n += 1
    for i in range(3):
        m.st_f_sum[i] += f_m[i]
        m.st_w_sum[i] += w_m[i]
    if t - m.st_t0 >= p.static_window_s:
        f_mean = np.empty(3)
        w_mean = np.empty(3)
        for i in range(3):
            f_mean[i] = m.st_f_sum[i] / m.st_n
            w_mean[i] = m.st_w_sum[i] / m.st_n
        az = state.azimuth_rad if m.yaw_known == 1 and m.yaw_from_mag == 0 else math.nan
        if m.yaw_aligned == YAW_DECOUPLED:
            # the horizontal track is GPS's, not the attitude's: a zero velocity on the
            # ground must not turn the attitude through it
            decouple_horizontal(state.P)
        res = np.empty((STATIC_ROWS, 4))
        fuse_static_kernel(state, f_mean, w_mean, t - m.st_t0, m.phase == PAD, az, res)
        m.n_static_fuse += 1
        m.st_n = 0


@njit(cache=True)
def gps_step(state: FilterState, gps, j: int, res: np.ndarray) -> int:
    """Process fix ``j`` of the GNSS columns ``gps`` (:class:`~estimator.eskf.columns.GpsColumns`) in
    place; ``res`` (GPS_ROWS, 4) receives the fuse results. Returns a GPS_* code of fuse_gps, or
    GPS_SKIPPED."""
    p = state.prm[0]
    m = state.mem[0]
    x = state.x
    m.n_gps += 1
    for i in range(res.shape[0]):
        res[i, 0] = np.nan
        res[i, 1] = np.nan
        res[i, 2] = np.nan
        res[i, 3] = 0.0
    usable, two_d, alt_m = _check_fix(state, gps, j)
    if not usable:
        return GPS_SKIPPED
    t = gps.time_s[j]
    lat_deg = gps.lat_deg[j]
    lon_deg = gps.lon_deg[j]
    lat = math.radians(lat_deg)
    lon = math.radians(lon_deg)
    ecef = np.empty(3)
    geodetic_to_ecef(lat, lon, alt_m, ecef)
    if m.phase == PAD:
        _pad_origin(state, lat_deg, lon_deg, alt_m)
        return GPS_SKIPPED  # on the pad the static updates hold p = 0, v = 0
    if m.aligned == 0:
        return GPS_SKIPPED
    if m.origin_set == 0:
        # first fix in flight: the origin is where the filter's own pad is
        ecef_to_ned_matrix(lat, lon, m.R_en)
        for i in range(3):
            m.origin_ecef[i] = ecef[i] - (
                m.R_en[0, i] * x[P_I] + m.R_en[1, i] * x[P_I + 1] + m.R_en[2, i] * x[P_I + 2]
            )
        m.origin_lat_rad = lat
        m.origin_lon_rad = lon
        m.origin_alt_m = alt_m + x[P_I + 2]
        m.origin_set = 1
    d = np.empty(3)
    for i in range(3):
        d[i] = ecef[i] - m.origin_ecef[i]
    ned = np.empty(3)
    nbmath.mat_vec(m.R_en, d, ned)
    h_acc, v_acc, vel_acc = gps.h_acc_m[j], gps.v_acc_m[j], gps.vel_acc_mps[j]
    sig_h = h_acc if (math.isfinite(h_acc) and h_acc > 0) else p.gps_pos_sigma_h_m
    sig_v = v_acc if (math.isfinite(v_acc) and v_acc > 0) else p.gps_pos_sigma_v_m
    sig_vel = vel_acc if (math.isfinite(vel_acc) and vel_acc > 0) else p.gps_vel_sigma_mps
    sig_h = max(sig_h, 0.1)
    sig_v = max(sig_v, 0.2)
    sig_vel = max(sig_vel, 0.05)
    if p.use_gps < 0.5:
        return GPS_SKIPPED
    vel = gps.vel_ned_mps[j]
    vel_derived = np.full(2, np.nan)
    sig_derived, age_derived = _velocity_from_fixes(state.mem, state.prm, t, ned, sig_h, vel, vel_derived)
    fix = GpsFix(ned, vel, sig_h, sig_v, sig_vel, two_d, vel_derived, sig_derived, age_derived)
    code = fuse_gps_kernel(state, t, fix, res)
    if not two_d and res[2, 3] > 0.5 and p.baro_scale_sigma0 > 0.0:
        _baro_scale_learnt(state, t)
    if code in (GPS_FUSED, GPS_PARTIAL):
        m.n_gps_fused += 1
    if code in (GPS_REJECTED, GPS_PARTIAL):
        m.n_gps_rejected += 1  # at least one component failed its gate
    return code


@njit(cache=True, inline="always")
def _baro_scale_learnt(state: FilterState, t: float) -> None:
    """A GPS height was fused at ``t``: the barometer's scale error k_baro is observable against GPS
    heights — from the first, with 1σ baro_scale_sigma0; after a hold, with the variance it had."""
    m = state.mem[0]
    P = state.P
    if m.baro_scale_on == BARO_SCALE_OFF:
        P[DKB_I, DKB_I] = state.prm[0].baro_scale_sigma0 ** 2
    elif m.baro_scale_on == BARO_SCALE_HELD:
        P[DKB_I, DKB_I] = m.baro_scale_var
    m.baro_scale_on = BARO_SCALE_LEARNING
    m.gps_height_t = t


@njit(cache=True, inline="always")
def hold_baro_scale(state: FilterState, t: float) -> None:
    """No GPS height fused for gps_reset_timeout_s while k_baro is learnt: hold it at its estimate
    (its variance kept aside, its row and column of P zeroed), so that the barometer is fused at
    full weight rather than as an altimeter uncertain by σ_k·h against the inertial height alone —
    on TARS Intrepid III (no GPS in the coast) 6 % of 5 km let the inertial height run 900 m high."""
    m = state.mem[0]
    if m.baro_scale_on != BARO_SCALE_LEARNING or not t - m.gps_height_t > state.prm[0].gps_reset_timeout_s:
        return
    P = state.P
    m.baro_scale_var = P[DKB_I, DKB_I]
    for j in range(NE):
        P[DKB_I, j] = 0.0
        P[j, DKB_I] = 0.0
    m.baro_scale_on = BARO_SCALE_HELD


@njit(cache=True, inline="always")
def _check_fix(state: FilterState, gps, j: int) -> tuple[bool, bool, float]:
    """(usable, 2-D, altitude m) of fix ``j``: counts and drops NaN, out-of-range, repeated or backwards
    fixes and bad ones (:func:`~estimator.eskf.fuse_gps.gps_fix_is_good`); a 2-D fix takes the
    filter's own altitude (its vertical innovation is then 0) and is no pad origin. Notes the fix's
    speed for the landing detector."""
    p = state.prm[0]
    m = state.mem[0]
    t = gps.time_s[j]
    lat_deg = gps.lat_deg[j]
    lon_deg = gps.lon_deg[j]
    alt_m = gps.alt_m[j]
    fix_type = gps.fix_type[j]
    vel = gps.vel_ned_mps[j]
    two_d = fix_type >= p.gps_min_fix_type_2d and fix_type < p.gps_min_fix_type
    if not (
        math.isfinite(t)
        and math.isfinite(lat_deg)
        and math.isfinite(lon_deg)
        and (two_d or math.isfinite(alt_m))
    ):
        m.n_gps_nan += 1
        return False, two_d, alt_m
    if abs(lat_deg) > 90.0 or abs(lon_deg) > 360.0:
        m.n_gps_nan += 1
        return False, two_d, alt_m
    if math.isfinite(m.gps_last_t) and t <= m.gps_last_t:
        m.n_gps_backwards += 1
        return False, two_d, alt_m
    m.gps_last_t = t
    speed = math.nan
    if _finite3(vel):
        speed = math.sqrt(vel[0] ** 2 + vel[1] ** 2 + vel[2] ** 2)
    if not gps_fix_is_good(p.gps_min_fix_type if two_d else fix_type, gps.satellites[j], speed, state.prm):
        m.n_gps_bad_fix += 1
        return False, two_d, alt_m
    if two_d:
        m.n_gps_2d += 1
        if m.phase == PAD or m.aligned == 0:
            return False, two_d, alt_m  # no altitude: not a pad origin
        # the altitude the filter has (so the unused vertical innovation is 0)
        alt_m = (m.origin_alt_m if m.origin_set == 1 else 0.0) - state.x[P_I + 2]
    if math.isfinite(speed):
        m.gps_speed_mps = speed
        m.gps_speed_t = t - p.gps_delay_s  # the fix's valid time
    return True, two_d, alt_m


@njit(cache=True, inline="always")
def _pad_origin(state: FilterState, lat_deg: float, lon_deg: float, alt_m: float) -> None:
    """The origin is the mean of the good pad fixes (one fix is metres off); gravity and the Earth rate
    at its latitude."""
    m = state.mem[0]
    m.pad_gps_n += 1.0
    m.pad_gps_sum[0] += lat_deg
    m.pad_gps_sum[1] += lon_deg
    m.pad_gps_sum[2] += alt_m
    m.origin_lat_rad = math.radians(m.pad_gps_sum[0] / m.pad_gps_n)
    m.origin_lon_rad = math.radians(m.pad_gps_sum[1] / m.pad_gps_n)
    m.origin_alt_m = m.pad_gps_sum[2] / m.pad_gps_n
    geodetic_to_ecef(m.origin_lat_rad, m.origin_lon_rad, m.origin_alt_m, m.origin_ecef)
    ecef_to_ned_matrix(m.origin_lat_rad, m.origin_lon_rad, m.R_en)
    m.origin_set = 1
    m.origin_from_pad = 1
    _set_latitude(state.mem, state.prm, m.origin_lat_rad, m.origin_alt_m)


@njit(cache=True, inline="always")
def _velocity_from_fixes(
    mem: np.ndarray,
    prm: np.ndarray,
    t: float,
    ned: np.ndarray,
    sigma_h_m: float,
    vel: np.ndarray,
    out_ne: np.ndarray,
) -> tuple[float, float]:
    """No velocity from the receiver: one from this fix and an earlier one (for the heading reset).

    Writes (v_N, v_E) into ``out_ne`` when a reference fix ``gps_derived_vel_min_dt_s`` … ``_max_dt_s``
    old exists (:func:`~estimator.eskf.fuse_gps.derived_velocity`), and returns its (σ, age); NaN
    and 0 otherwise. This fix becomes the reference.
    """
    p = prm[0]
    m = mem[0]
    sig_derived = math.nan
    age_derived = 0.0
    if not _finite3(vel):
        dt_ref = t - m.gps_ref_t
        if not (math.isfinite(dt_ref) and dt_ref <= p.gps_derived_vel_max_dt_s):
            m.gps_ref_t = t
            m.gps_ref_ne[0] = ned[0]
            m.gps_ref_ne[1] = ned[1]
        elif dt_ref >= p.gps_derived_vel_min_dt_s:
            vn, ve, sig_derived, age_derived = derived_velocity(
                m.gps_ref_t, m.gps_ref_ne[0], m.gps_ref_ne[1], t, ned[0], ned[1], sigma_h_m
            )
            out_ne[0] = vn
            out_ne[1] = ve
            m.gps_ref_t = t
            m.gps_ref_ne[0] = ned[0]
            m.gps_ref_ne[1] = ned[1]
    return sig_derived, age_derived


@njit(cache=True)
def baro_step(state: FilterState, t: float, pressure_pa: float, res: np.ndarray) -> int:
    """Process one static-pressure reading (in place); ``res`` (4,) receives the fuse result. Returns a
    BARO_* code or -1 (not used)."""
    x = state.x
    p = state.prm[0]
    m = state.mem[0]
    m.n_baro += 1
    res[0] = np.nan
    res[1] = np.nan
    res[2] = np.nan
    res[3] = 0.0
    if (
        not (math.isfinite(t) and math.isfinite(pressure_pa))
        or pressure_pa <= 100.0
        or pressure_pa > 200000.0
    ):
        m.n_baro_nan += 1
        return -1
    if m.phase == PAD:
        m.pad_baro_n += 1.0
        m.pad_baro_sum += pressure_pa
        m.p0_pa = m.pad_baro_sum / m.pad_baro_n
        m.t_pad_k = isa_pad_temperature_k(m.p0_pa)
    if m.aligned == 0 or p.use_baro < 0.5:
        return -1
    if not math.isfinite(m.p0_pa):
        # no pad pressure (the log starts in flight): take this one as the reference
        m.p0_pa = pressure_pa
        m.t_pad_k = isa_pad_temperature_k(pressure_pa)
        x[BB_I] = (1.0 + x[KB_I]) * x[P_I + 2]  # h_baro = 0 here: (1 + k)(−p_d) + b = 0
    h = altitude_above_pad_m(pressure_pa, m.p0_pa, m.t_pad_k)
    hold_baro_scale(state, t)
    scatter = track_baro_scatter(m.baro_scatter, t, h, p.baro_scatter_time_s)
    gated = _baro_speed_gate(state, t)
    then = np.empty(6)
    history_state(state.hist, state.mem, t - p.baro_delay_s, x, then)
    descending = m.phase >= APOGEE and m.phase != LANDED
    speed = math.sqrt(x[V_I] ** 2 + x[V_I + 1] ** 2 + x[V_I + 2] ** 2)
    sigma = baro_sigma_m(state.prm, descending, scatter, speed)
    code = fuse_baro_kernel(state, h, -then[2], gated, sigma, res)
    if (m.phase == DROGUE or m.phase == MAIN) and code in (BARO_FUSED, BARO_REJECTED):
        watch_canopy_descent(state.mem, state.prm, t, res[0], res[1] - sigma**2 + p.baro_sigma_descent_m**2)
    if code == BARO_FUSED:
        m.n_baro_fused += 1
        m.baro_bad_t0 = math.nan
        m.baro_fused_t = t
    elif code == BARO_REJECTED:
        m.n_baro_rejected += 1
        if not math.isfinite(m.baro_bad_t0):
            m.baro_bad_t0 = t
            m.baro_bad_h0 = h
        elif t - m.baro_bad_t0 > p.baro_reset_timeout_s and m.phase != PAD and m.phase != LANDED:
            rate = (h - m.baro_bad_h0) / (t - m.baro_bad_t0)  # the barometer's climb rate over the streak
            _baro_reset(state, t, (h - x[BB_I]) / (1.0 + x[KB_I]) - (-then[2]), rate, sigma)
            m.baro_bad_t0 = math.nan
    elif code == BARO_SPEED_GATED:
        m.n_baro_speed_gated += 1
        m.baro_bad_t0 = math.nan
    return code


@njit(cache=True, inline="always")
def _baro_speed_gate(state: FilterState, t: float) -> bool:
    """Whether the speed gate holds this reading: going up faster than baro_max_mach (the estimated
    speed at the estimated height's air temperature, fuse_baro.mach_number), and
    baro_hold_after_speed_s after; never longer than baro_speed_gate_max_s in one go."""
    x = state.x
    p = state.prm[0]
    m = state.mem[0]
    speed = math.sqrt(x[V_I] ** 2 + x[V_I + 1] ** 2 + x[V_I + 2] ** 2)
    fast = mach_number(speed, m.t_pad_k, -x[P_I + 2]) > p.baro_max_mach
    if fast and (m.phase == BOOST or m.phase == COAST):
        # (only going up: a fast descent is no transonic ascent, and a descent the filter thinks fast
        # while the barometer disagrees must reach the height reset below)
        m.baro_hold_until = t + p.baro_hold_after_speed_s
        if not math.isfinite(m.baro_gate_t0):
            m.baro_gate_t0 = t
    gated = math.isfinite(m.baro_hold_until) and t < m.baro_hold_until
    if not gated:
        m.baro_gate_t0 = math.nan
    elif t - m.baro_gate_t0 > p.baro_speed_gate_max_s:
        gated = False  # the filter's speed ran away, or a very long fast flight: trust the barometer again
    return gated


CANOPY_Z_TIME_S = 5.0
"""Time constant of the mean normalised baro innovation under a parachute (s)."""


@njit(cache=True)
def watch_canopy_descent(mem: np.ndarray, prm: np.ndarray, t: float, y: float, s: float) -> None:
    """Latch ``canopy_cv`` when the barometer persistently disagrees with the inertial descent.

    Implements: z̄ ← z̄ + min(1, Δt/τ) (y/√S − z̄) over the readings under a parachute (τ =
    CANOPY_Z_TIME_S, z̄ = 0 at the first); ``canopy_cv`` = 1 once |z̄| > canopy_baro_bias_z. S is the
    innovation variance with the nominal descent 1σ (baro_sigma_descent_m), not the scatter-widened
    one: a port scattering 20 m must not hide a 40 m bias (the scatter averages out of z̄, a bias not).
    """
    p = prm[0]
    m = mem[0]
    if not (s > 0.0 and math.isfinite(y)):
        return
    z = y / math.sqrt(s)
    if not math.isfinite(m.canopy_baro_z):
        m.canopy_baro_z = 0.0
        m.canopy_z_t = t
    dt = t - m.canopy_z_t
    m.canopy_z_t = t
    m.canopy_baro_z += min(1.0, max(dt, 0.0) / CANOPY_Z_TIME_S) * (z - m.canopy_baro_z)
    if abs(m.canopy_baro_z) > p.canopy_baro_bias_z:
        m.canopy_cv = 1


BARO_RESET_VEL_SIGMA_MPS = 10.0
"""Vertical velocity 1σ after a height reset: the barometer then corrects it through P."""


@njit(cache=True)
def _baro_reset(state: FilterState, t: float, dh_m: float, climb_mps: float, sigma_m: float) -> None:
    """Height reset to the barometer after persistent rejection (PX4 ``resetHeightToBaro``).

    Implements: p_d ← p_d − Δh (Δh = h_baro − b_baro − h_state(then)); v_d ← −ḣ_baro, the barometer's
    mean climb rate over the rejected stretch, when that disagrees with v_d by more than
    BARO_RESET_VEL_SIGMA; the history ring shifted by the same; P_pd,pd ← σ_baro² (``sigma_m``, the phase's),
    σ_vd ≥ BARO_RESET_VEL_SIGMA, their cross-covariances zeroed. Before apogee the running maximum
    restarts from the reset height (the pre-reset one was the drift's).
    """
    x, P = state.x, state.P
    m = state.mem[0]
    x[P_I + 2] -= dh_m
    dv = 0.0
    if math.isfinite(climb_mps) and abs(x[V_I + 2] + climb_mps) > BARO_RESET_VEL_SIGMA_MPS:
        dv = x[V_I + 2] + climb_mps
        x[V_I + 2] -= dv
    history_shift(state.hist, state.mem, HIST_P + 2, -dh_m)
    history_shift(state.hist, state.mem, HIST_V + 2, -dv)
    for i in (DP_I + 2, DV_I + 2):
        keep = P[i, i]
        for j in range(NE):
            P[i, j] = 0.0
            P[j, i] = 0.0
        P[i, i] = keep
    P[DP_I + 2, DP_I + 2] = sigma_m**2
    P[DV_I + 2, DV_I + 2] = max(P[DV_I + 2, DV_I + 2], BARO_RESET_VEL_SIGMA_MPS**2)
    if m.phase == BOOST or m.phase == COAST:
        m.max_alt_m = -x[P_I + 2]
        m.max_alt_s = t
    m.n_baro_reset += 1
