"""The output step: what one IMU sample leaves in the estimate's columns (the last step of a cycle).

:func:`imu_row` runs :func:`~estimator.eskf.step.imu_step` on row ``i`` of the IMU columns and
writes the outcome into row ``i`` of the :class:`~estimator.eskf.columns.Outputs`: its kind
(ROW_* of :mod:`estimator.estimate`), the state, its 1σ, the headline tilt
(:func:`state_summary`), the phase, the predictions and the seed diagnostic
(:func:`axial_accel_row`). The headless run calls it for every row of a flight, the live
:class:`~estimator.filter.Estimator` for row 0 of its one-row columns: one function, one output.
"""

from __future__ import annotations

import math

import numpy as np

from estimator.eskf.columns import ImuColumns, Outputs, ThrustTable
from estimator.eskf.filter_state import FilterState
from estimator.eskf.fuse_mag import mag_step
from estimator.eskf.memory import LANDED
from estimator.eskf.state_layout import BA_I, BG_I, DP_I, DTHETA_I, DV_I, P_I, Q_I, V_I
from estimator.eskf.step import IMU_ALIGNED, IMU_NOT_ALIGNED, IMU_OK, IMU_SKIP_NAN, imu_step
from estimator.estimate import ROW_HELD, ROW_NONE, ROW_PRE_ALIGN, ROW_STATE
from estimator.jit import njit
from estimator.math import nbmath


@njit(cache=True)
def imu_row(
    state: FilterState, imu: ImuColumns, i: int, thrust: ThrustTable, out: Outputs, cursor: np.ndarray
) -> int:
    """One IMU sample (and its magnetometer reading, if any) through the filter, recorded in row
    ``i``; returns the row's ROW_* kind.

    ``cursor`` (:data:`~estimator.eskf.columns.CURSOR_DTYPE`) keeps the row that completed the
    alignment, the time of the last row, and the state at landing (before the static updates on the
    ground, for the hindsight pass) once taken.
    """
    c = cursor[0]
    m = state.mem[0]
    t = imu.time_s[i]
    f_m = imu.accel_mps2[i]
    w_m = imu.gyro_rps[i]
    phase_before = m.phase
    code = imu_step(state, t, f_m, w_m)
    if code in (IMU_OK, IMU_ALIGNED):
        mag_step(state, t, imu.mag_gauss[i])
    if m.phase == LANDED and phase_before != LANDED and c.landed == 0:
        out.landed_x[:] = state.x
        out.landed_P[:, :] = state.P
        c.landed = 1
    kind = ROW_NONE
    if code in (IMU_OK, IMU_ALIGNED):
        kind = ROW_STATE
    elif code == IMU_NOT_ALIGNED:
        kind = ROW_PRE_ALIGN
    elif code == IMU_SKIP_NAN and math.isfinite(t) and t > c.last_row_time_s:
        kind = ROW_HELD if m.aligned == 1 else ROW_PRE_ALIGN
    out.kind[i] = kind
    if kind != ROW_NONE:
        c.last_row_time_s = t
    if kind in (ROW_STATE, ROW_HELD):
        if code == IMU_ALIGNED and c.first_aligned_row < 0:
            c.first_aligned_row = i
        write_row(state, t, f_m, w_m, thrust, out, i)
    return kind


@njit(cache=True, inline="always")
def write_row(
    state: FilterState,
    t: float,
    f_m: np.ndarray,
    w_m: np.ndarray,
    thrust: ThrustTable,
    out: Outputs,
    i: int,
) -> None:
    """Row ``i`` of the outputs from the state after the sample (t, f_m, w_m)."""
    x, P = state.x, state.P
    m = state.mem[0]
    for c in range(4):
        out.q[i, c] = x[Q_I + c]
    for c in range(3):
        out.pos[i, c] = x[P_I + c]
        out.vel[i, c] = x[V_I + c]
        out.sigma[i, c] = math.sqrt(max(P[DP_I + c, DP_I + c], 0.0))
        out.sigma[i, 3 + c] = math.sqrt(max(P[DV_I + c, DV_I + c], 0.0))
    out.phase[i] = m.phase
    R = state.ws_m[0]  # the scratch is free once the step is done: no allocation per row
    nbmath.q_to_R(x[Q_I : Q_I + 4], R)
    tilt, tilt_sigma = state_summary(R, P, state.axis_b, state.ws_v[0, :3])
    out.tilt[i, 0] = tilt
    out.tilt[i, 1] = tilt_sigma
    out.axial[i] = m.last_axial_mps2
    axial_accel_row(state, t, f_m, w_m, thrust, R, out.seed[i])
    out.predicted[i, 0] = m.pred_apogee_m
    out.predicted[i, 1] = m.pred_apogee_s
    out.predicted[i, 2] = m.pred_land_n_m
    out.predicted[i, 3] = m.pred_land_e_m
    out.att_cov[i, 0] = P[DTHETA_I, DTHETA_I]
    out.att_cov[i, 1] = P[DTHETA_I, DTHETA_I + 1]
    out.att_cov[i, 2] = P[DTHETA_I, DTHETA_I + 2]
    out.att_cov[i, 3] = P[DTHETA_I + 1, DTHETA_I + 1]
    out.att_cov[i, 4] = P[DTHETA_I + 1, DTHETA_I + 2]
    out.att_cov[i, 5] = P[DTHETA_I + 2, DTHETA_I + 2]


@njit(cache=True, inline="always")
def state_summary(R: np.ndarray, P: np.ndarray, axis_b: np.ndarray, u: np.ndarray) -> tuple[float, float]:
    """(tilt_rad, tilt_sigma_rad): the headline attitude number and its 1σ, from the attitude
    ``R`` = R(q_nb) and the covariance ``P`` (``u``: a 3-vector of scratch, overwritten).

    Implements: u = R a (the nose in NED); tilt = acos(−u_d); δtilt = (δθ_N u_E − δθ_E u_N)/sin(tilt),
    so σ_tilt² = hᵀ P_θθ,NE h with h = (u_E, −u_N)/|u_h| (at tilt → 0 the mean horizontal variance).
    """
    nbmath.mat_vec(R, axis_b, u)
    tilt = nbmath.tilt_rad(R, axis_b)
    uh = math.hypot(u[0], u[1])
    pnn = P[DTHETA_I, DTHETA_I]
    pee = P[DTHETA_I + 1, DTHETA_I + 1]
    pne = P[DTHETA_I, DTHETA_I + 1]
    if uh > 1e-3:
        h0 = u[1] / uh
        h1 = -u[0] / uh
        var = h0 * h0 * pnn + 2.0 * h0 * h1 * pne + h1 * h1 * pee
    else:
        var = 0.5 * (pnn + pee)
    return tilt, math.sqrt(max(var, 0.0))


@njit(cache=True, inline="always")
def axial_accel_row(
    state: FilterState,
    t: float,
    f_m: np.ndarray,
    w_m: np.ndarray,
    thrust: ThrustTable,
    R: np.ndarray,
    out: np.ndarray,
) -> None:
    """out = (seed axial acceleration, measured axial acceleration) (m/s²), one row of the diagnostic
    (``R`` = R(q_nb) of the state; rows 1–2 of the state's vector scratch are overwritten).

    Implements: a_seed = [T/m a − ω×v_b + g_b]·a (the seed's (thrust + Coriolis + gravity)/m) and
    a_meas = [f − b_a − ω×v_b + g_b]·a, with v_b = Rᵀ v, g_b = Rᵀ (0, 0, g), ω = ω_m − b_g.
    """
    x = state.x
    axis_b = state.axis_b
    v_b = state.ws_v[1, :3]
    nbmath.mat_t_vec(R, x[V_I : V_I + 3], v_b)
    g0 = state.mem[0].g0
    w = state.ws_v[2, :3]
    for c in range(3):
        w[c] = w_m[c] - x[BG_I + c]
    wxv0 = w[1] * v_b[2] - w[2] * v_b[1]
    wxv1 = w[2] * v_b[0] - w[0] * v_b[2]
    wxv2 = w[0] * v_b[1] - w[1] * v_b[0]
    common = -(wxv0 * axis_b[0] + wxv1 * axis_b[1] + wxv2 * axis_b[2])
    common += g0 * (R[2, 0] * axis_b[0] + R[2, 1] * axis_b[1] + R[2, 2] * axis_b[2])
    f_axial = 0.0
    for c in range(3):
        f_axial += (f_m[c] - x[BA_I + c]) * axis_b[c]
    out[1] = f_axial + common
    liftoff = state.mem[0].liftoff_s
    if thrust.time_s.shape[0] > 1 and math.isfinite(liftoff) and t >= liftoff:
        out[0] = np.interp(t - liftoff, thrust.time_s, thrust.accel_mps2) + common
    else:
        out[0] = math.nan
