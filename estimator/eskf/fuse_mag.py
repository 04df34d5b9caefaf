"""Magnetometer fusion: the Earth's field as a direction the rocket cannot roll away from.

PX4 EKF2's 3-axis magnetometer model, with the Earth's field in NED ``m_n`` and the board's hard
iron ``h`` (fixed in the body) as states::

    m_b = Rᵀ m_n + h + n                       z = m_b (gauss, body), per axis a scalar update
    H_θ = Rᵀ [m_n]×    H_mn = Rᵀ    H_h = I     (R = Exp(δθ) R̂: Rᵀ m_n ≈ R̂ᵀ m_n + R̂ᵀ [m_n]× δθ)
    r   = σ_mag²                              mag_noise_gauss: noise and the soft iron left out

fused for the heading only: the tilt columns of H_θ (δθ_N, δθ_E) are left out of the update and
their variance added to r (``r_k = σ_mag² + H_k,tilt P_tilt H_k,tiltᵀ``) — gravity, the thrust and
GPS know the tilt, and the soft iron the model leaves out would bias it (on the real-world set
the worst tilt max 1.74° → 1.31°; Kairos, whose magnetometer does not fit, 3.1° → 2.7°).

Why a rocket needs it: nearly vertical, its heading is its roll angle, which the gyro alone
integrates with the roll-rate's scale error (a 1 % error at 3 rev/s is 11 °/s), and GPS sees
only slowly (the horizontal velocity of a vertical climb is the wind's). Measured on the
real-world set of ``bench estimator_accuracy``: the live heading ran 30–35° off over a 25 s
coast, and the nose at apogee 10–16° off.

When the states start: the field's direction in NED is only known once the heading is, so the
magnetometer starts (``mag_on``) with the first reading after the heading is — from the pad with
a launch azimuth, else after the GPS heading reset in the boost — at ``m_n = R̂ m_b`` and ``h = 0``
with the covariance of that augmentation (the reading's error through R̂ and the hard iron's
prior, correlated with δθ and δh)::

    δm_n = −[R̂ m_b]× δθ − R̂ δh + R̂ n,   P_mn,mn = [u]× P_θθ [u]×ᵀ + R̂ (P_hh + σ²I) R̂ᵀ, u = R̂ m_b

The heading it holds is the one it started with: the field's horizontal direction is a state, not
the declination of a model. (Tried: fusing the World Magnetic Model's declination as the states
start, PX4's ``fuseDeclination``, made the live heading on the real-world set of
``bench estimator_accuracy`` worse — 2.8–9.4° at apogee on three high-power flights against
0.8–1.4° without — because the soft iron the model leaves out, 5 % of a field whose horizontal
part is 0.14–0.3 G, is 5–15° of absolute heading, more than the GPS reset leaves.)

A field and hard iron known before the flight (the hindsight pass's, learnt by the first pass, or
set in FilterParams) start the states on the pad instead, and turn the solution onto the heading the
reading then gives (``_heading_from_field``): the heading is known from the pad — better than
from a launch azimuth, which reads it from the direction the rail leans (a 3° lean measured to
1° — the board's mounting, the accelerometer's bias — is 20–40° of heading).

The hard iron is then told apart from the field by the rocket's own turning: its roll rotates the
Earth's field about the body axis while h stays put (the transverse h), the pitch-over does the
same for the axial part. A flight with no heading (the GPS-driven horizontal, YAW_DECOUPLED) never
starts it. A reading is fused only when finite and of a believable magnitude
(mag_min_field_gauss … mag_max_field_gauss: a magnetometer saturated by the motor's steel or the
wiring is no field), at most every mag_interval_s, all three axes or none (gated on each axis's
innovation before any is fused); a magnetometer whose readings keep failing the gate is given up
for the flight (MAG_GIVE_UP_FRACTION).
"""

from __future__ import annotations

import math

import numpy as np

from estimator.eskf.filter_state import FilterState
from estimator.eskf.fuse_common import fuse_scalar, inject, scalar_test_ratio
from estimator.eskf.fuse_gps import turn_solution_about_down
from estimator.eskf.memory import MAG_GIVEN_UP, MAG_ON, PAD, YAW_DECOUPLED
from estimator.eskf.state_layout import DMB_I, DMN_I, DTHETA_I, MB_I, MN_I, NE, Q_I
from estimator.jit import njit
from estimator.math import nbmath

MAG_FUSED = 0
MAG_SKIPPED = 1
"""No reading on this row, not due (mag_interval_s), no heading yet, or the magnetometer not used."""
MAG_BAD = 2
"""Not finite, or a magnitude no Earth field has."""
MAG_REJECTED = 3
MAG_STARTED = 4
"""The first reading after the heading became known: the states started from it."""

MAG_GIVE_UP_FRACTION = 0.5
"""Once this fraction of the recent readings (an average over MAG_GIVE_UP_READINGS) fails the gate,
the magnetometer is given up for the flight: its readings do not fit the model — axes other than
the IMU's, a hard iron beyond the prior, a field the motor or the wiring makes — and the few that
pass would steer the attitude at random."""
MAG_GIVE_UP_READINGS = 20

MAX_HEADING_SIGMA_RAD = math.radians(30.0)
"""A heading from a known field is taken on the pad when its 1σ is below this: with that σ the GPS
refines it in flight, and the alternatives are worse (none, or a launch azimuth's lean direction)."""


@njit(cache=True, inline="always")
def heading_known(mem: np.ndarray) -> bool:
    """The heading is known: a launch azimuth on the pad or the GPS heading reset in flight."""
    m = mem[0]
    return m.yaw_aligned != YAW_DECOUPLED and (m.yaw_known == 1 or m.yaw_aligned == 1)


@njit(cache=True)
def mag_step(state: FilterState, t: float, m_b: np.ndarray) -> int:
    """One magnetometer reading (gauss, body) at vehicle time ``t``; returns a MAG_* code."""
    m = state.mem[0]
    p = state.prm[0]
    if p.use_magnetometer < 0.5 or m.aligned != 1 or m.mag_on == MAG_GIVEN_UP:
        return MAG_SKIPPED
    if m_b[0] != m_b[0] and m_b[1] != m_b[1] and m_b[2] != m_b[2]:
        return MAG_SKIPPED  # no reading on this IMU row (or no magnetometer)
    if not (math.isfinite(m_b[0]) and math.isfinite(m_b[1]) and math.isfinite(m_b[2])):
        m.n_mag_bad += 1
        return MAG_BAD
    norm = math.sqrt(m_b[0] * m_b[0] + m_b[1] * m_b[1] + m_b[2] * m_b[2])
    if not (p.mag_min_field_gauss <= norm <= p.mag_max_field_gauss):
        m.n_mag_bad += 1
        return MAG_BAD
    if m.mag_t == m.mag_t and t - m.mag_t < p.mag_interval_s:
        return MAG_SKIPPED
    from_field = m.mag_on != MAG_ON and m.phase == PAD and math.isfinite(p.mag_field_n0_gauss)
    if not (from_field or heading_known(state.mem)):
        return MAG_SKIPPED
    m.n_mag += 1
    m.mag_t = t
    R = np.empty((3, 3))
    nbmath.q_to_R(state.x[Q_I : Q_I + 4], R)
    if from_field and _heading_from_field(state, R, m_b):
        m.mag_on = MAG_ON
        return MAG_STARTED
    if not heading_known(state.mem):
        return MAG_SKIPPED
    if m.mag_on != MAG_ON:
        _start(state, R, m_b)
        m.mag_on = MAG_ON
        return MAG_STARTED
    return _fuse(state, R, m_b)


@njit(cache=True)
def _heading_from_field(state: FilterState, R: np.ndarray, m_b: np.ndarray) -> bool:
    """With the field and the hard iron known (params ``mag_field_*0``, ``mag_hard_iron_*0``): turn
    the solution so that the reading, less the hard iron, points along the field horizontally, and
    call the heading known (as a launch azimuth would), its variance what the field's and the hard
    iron's uncertainty (turned into NED) leave of the horizontal field ``B_h``:
    ``σ_ψ² = (max(σ²_h,N, σ²_h,E) + σ_mn² + σ_mag²) / B_h²``. Returns False (nothing changed) when
    that is over MAX_HEADING_SIGMA_RAD or the reading has no horizontal field to speak of."""
    x, P, p = state.x, state.P, state.prm[0]
    m = state.mem[0]
    m_n = np.empty(3)
    m_n[0] = p.mag_field_n0_gauss
    m_n[1] = p.mag_field_e0_gauss
    m_n[2] = p.mag_field_d0_gauss
    h = np.empty(3)
    h[0] = p.mag_hard_iron_x0_gauss
    h[1] = p.mag_hard_iron_y0_gauss
    h[2] = p.mag_hard_iron_z0_gauss
    s_h2 = np.empty(3)
    s_h2[0] = p.mag_hard_iron_sigma_x0_gauss**2
    s_h2[1] = p.mag_hard_iron_sigma_y0_gauss**2
    s_h2[2] = p.mag_hard_iron_sigma_z0_gauss**2
    c = np.empty(3)
    for i in range(3):
        c[i] = m_b[i] - h[i]
    u = np.empty(3)
    nbmath.mat_vec(R, c, u)
    b_h2 = m_n[0] * m_n[0] + m_n[1] * m_n[1]
    if b_h2 < 1e-6 or math.hypot(u[0], u[1]) < 0.2 * math.sqrt(b_h2):
        return False
    var_n = 0.0
    var_e = 0.0
    for k in range(3):
        var_n += R[0, k] * R[0, k] * s_h2[k]
        var_e += R[1, k] * R[1, k] * s_h2[k]
    s_mn2 = p.mag_field_sigma0_gauss**2
    yaw_var = max((max(var_n, var_e) + s_mn2 + p.mag_noise_gauss**2) / b_h2, math.radians(1.0) ** 2)
    if not yaw_var < MAX_HEADING_SIGMA_RAD**2:
        return False
    turn_solution_about_down(state, math.atan2(m_n[1], m_n[0]) - math.atan2(u[1], u[0]))
    iz = DTHETA_I + 2
    for j in range(NE):
        P[iz, j] = 0.0
        P[j, iz] = 0.0
    P[iz, iz] = yaw_var
    for i in range(3):
        x[MN_I + i] = m_n[i]
        x[MB_I + i] = h[i]
        for j in range(NE):
            P[DMN_I + i, j] = 0.0
            P[j, DMN_I + i] = 0.0
            P[DMB_I + i, j] = 0.0
            P[j, DMB_I + i] = 0.0
        P[DMN_I + i, DMN_I + i] = s_mn2
        P[DMB_I + i, DMB_I + i] = s_h2[i]
    m.yaw_known = 1
    m.yaw_from_mag = 1
    return True


@njit(cache=True)
def _start(state: FilterState, R: np.ndarray, m_b: np.ndarray) -> None:
    """m_n = R̂ m_b, h = 0, and their covariance as the augmentation of the module docstring."""
    x, P, p = state.x, state.P, state.prm[0]
    u = np.empty(3)
    nbmath.mat_vec(R, m_b, u)
    for i in range(3):
        x[MN_I + i] = u[i]
        x[MB_I + i] = 0.0
    # J = ∂m_n/∂δθ = −[u]×  (3×3), ∂m_n/∂δh = −R
    J = np.empty((3, 3))
    nbmath.skew(u, J)
    J *= -1.0
    s_h2 = p.mag_hard_iron_sigma0_gauss**2
    s_n2 = p.mag_noise_gauss**2
    for i in range(NE):
        for k in range(3):
            P[DMN_I + k, i] = 0.0
            P[i, DMN_I + k] = 0.0
            P[DMB_I + k, i] = 0.0
            P[i, DMB_I + k] = 0.0
    # cross terms with every other state through δθ: P[mn, j] = J P[θ, j]
    for j in range(NE):
        if DMN_I <= j < DMB_I + 3:
            continue
        for a in range(3):
            acc = 0.0
            for b in range(3):
                acc += J[a, b] * P[DTHETA_I + b, j]
            P[DMN_I + a, j] = acc
            P[j, DMN_I + a] = acc
    for a in range(3):
        for c in range(3):
            acc = 0.0
            for b in range(3):
                for d in range(3):
                    acc += J[a, b] * P[DTHETA_I + b, DTHETA_I + d] * J[c, d]
            # R (P_hh + σ² I) Rᵀ = (s_h² + s_n²) R Rᵀ = (s_h² + s_n²) I
            if a == c:
                acc += s_h2 + s_n2
            P[DMN_I + a, DMN_I + c] = acc
            # P[mn, h] = −R P_hh
            P[DMN_I + a, DMB_I + c] = -R[a, c] * s_h2
            P[DMB_I + c, DMN_I + a] = -R[a, c] * s_h2
        P[DMB_I + a, DMB_I + a] = s_h2


@njit(cache=True)
def _give_up(state: FilterState) -> None:
    """No more readings for this flight: the field and hard iron are marginalised out (their rows and
    columns of P zeroed, which leaves every other state's distribution as it is), so the filter runs
    at the cost of one without a magnetometer again (fuse_common.active_size)."""
    x, P = state.x, state.P
    m = state.mem[0]
    for i in range(3):
        x[MN_I + i] = 0.0
        x[MB_I + i] = 0.0
        for j in range(NE):
            P[DMN_I + i, j] = 0.0
            P[j, DMN_I + i] = 0.0
            P[DMB_I + i, j] = 0.0
            P[j, DMB_I + i] = 0.0
    m.mag_on = MAG_GIVEN_UP
    m.n_mag_given_up += 1


@njit(cache=True)
def mag_prediction(
    R: np.ndarray, m_n: np.ndarray, h: np.ndarray, pred: np.ndarray, H_theta: np.ndarray
) -> None:
    """The reading the state predicts, ``pred = R̂ᵀ m_n + h`` (3,), and its attitude Jacobian
    ``H_θ = R̂ᵀ [m_n]×`` (3, 3) (module docstring; the field's is R̂ᵀ, the hard iron's I)."""
    skew = np.empty((3, 3))
    nbmath.skew(m_n, skew)
    for k in range(3):
        acc = h[k]
        for i in range(3):
            acc += R[i, k] * m_n[i]
        pred[k] = acc
        for i in range(3):
            acc = 0.0
            for j in range(3):
                acc += R[j, k] * skew[j, i]
            H_theta[k, i] = acc


@njit(cache=True)
def _fuse(state: FilterState, R: np.ndarray, m_b: np.ndarray) -> int:
    """The three axes of one reading, gated together (module docstring)."""
    x, P, p = state.x, state.P, state.prm[0]
    m = state.mem[0]
    pred = np.empty(3)
    H_theta = np.empty((3, 3))
    mag_prediction(R, x[MN_I : MN_I + 3], x[MB_I : MB_I + 3], pred, H_theta)
    h_idx = np.empty((3, 7), dtype=np.int64)
    h_val = np.empty((3, 7))
    y = np.empty(3)
    for k in range(3):
        y[k] = m_b[k] - pred[k]
        for i in range(3):
            h_idx[k, i] = DTHETA_I + i
            h_val[k, i] = H_theta[k, i]
            h_idx[k, 3 + i] = DMN_I + i
            h_val[k, 3 + i] = R[i, k]
        h_idx[k, 6] = DMB_I + k
        h_val[k, 6] = 1.0
    # heading only: the tilt's part of H_θ is taken out of the update and its variance into r
    # (gravity and GPS know the tilt; the soft iron left out would bias it)
    r = np.empty(3)
    for k in range(3):
        r[k] = p.mag_noise_gauss**2
        for i in range(2):
            for j in range(2):
                r[k] += h_val[k, i] * P[DTHETA_I + i, DTHETA_I + j] * h_val[k, j]
        h_val[k, 0] = 0.0
        h_val[k, 1] = 0.0
    dx = np.zeros(NE)
    rejected = False
    for k in range(3):
        _, _, ratio = scalar_test_ratio(P, dx, h_idx[k], h_val[k], y[k], r[k], p.mag_gate_sigma)
        if not ratio <= 1.0:
            rejected = True
    m.mag_reject_ema += ((1.0 if rejected else 0.0) - m.mag_reject_ema) / MAG_GIVE_UP_READINGS
    if rejected:
        m.n_mag_rejected += 1
        if m.n_mag >= MAG_GIVE_UP_READINGS and m.mag_reject_ema > MAG_GIVE_UP_FRACTION:
            _give_up(state)
        return MAG_REJECTED
    res = np.empty(4)
    for k in range(3):
        fuse_scalar(P, dx, h_idx[k], h_val[k], y[k], r[k], math.inf, res)
    inject(x, dx)
    m.n_mag_fused += 1
    return MAG_FUSED
