"""Static updates, only while the rocket is still (on the pad, after landing).

PX4 EKF2's "zero velocity" and "gravity fusion", fused once per static window from the
window's mean accelerometer and gyro readings:

- zero velocity:  z = 0 − v,                 H = [0 I 0 …],          r = σ_zv²
- zero position:  z = 0 − p  (pad only),     H = [0 0 I …],          r = σ_zp²
- gravity:        z = R (f̄_m − b_a) + g_n,   H = [−[g_n]×  0 0 0 R], r = σ_g²
  (R(f − b_a) = −g_n − [g_n]× δθ + R δb_a when still: the tilt and the accelerometer bias)
- gyro bias (pad only, the seed's gyro model ω_m = ω + b with ω = 0):
                  z = ω̄_m − b_g,             H = [0 0 0 I …],        r = σ_ω² / T_window
- launch azimuth (pad only, when configured and the rail leans): the nose u = R a must point
  toward the azimuth α₀:  z = α₀ − atan2(u_E, u_N),
                  H_θ = (−u_D u_N / h², −u_D u_E / h², 1),  h² = u_N² + u_E²,  r = σ_α²
  (from δu = δθ × u). Fused together with gravity, it ties the heading to the tilt and the
  accelerometer bias in P, so that when flight data correct those, the heading follows.

Never in flight: in flight the accelerometer measures thrust and drag, not gravity.
"""

from __future__ import annotations

import math

import numpy as np

from estimator.eskf.alignment import MIN_LEAN_FOR_AZIMUTH_RAD
from estimator.eskf.filter_state import FilterState, filter_state_around
from estimator.eskf.fuse_common import FuseResult, fuse_scalar, inject
from estimator.eskf.params import FilterParams
from estimator.eskf.state_layout import BA_I, BG_I, DBA_I, DBG_I, DP_I, DTHETA_I, DV_I, NE, P_I, Q_I, V_I
from estimator.jit import njit
from estimator.math import nbmath
from estimator.math.constants import STANDARD_GRAVITY_MPS2

STATIC_ROWS = 13
"""Rows of the result array: zero velocity N/E/D, zero position N/E/D, gravity N/E/D, gyro bias x/y/z,
launch azimuth."""


@njit(cache=True)
def fuse_static_kernel(
    state: FilterState,
    f_mean_b: np.ndarray,
    w_mean_b: np.ndarray,
    window_s: float,
    on_pad: bool,
    azimuth_rad: float,
    res: np.ndarray,
) -> int:
    """Fuse one static window (in place); returns the number of accepted scalars. ``res``
    (STATIC_ROWS, 4). ``azimuth_rad`` NaN: no launch-azimuth update. Gravity is the memory's ``g0``."""
    x, P, prm, axis_b = state.x, state.P, state.prm, state.axis_b
    g0 = state.mem[0].g0
    p = prm[0]
    for i in range(res.shape[0]):
        res[i, 0] = np.nan
        res[i, 1] = np.nan
        res[i, 2] = np.nan
        res[i, 3] = 0.0
    dx = np.zeros(NE)
    gate = 1e6  # static pseudo-measurements are not gated: the static test already decided
    accepted = 0
    h_idx = np.empty(1, dtype=np.int64)
    h_val = np.ones(1)
    for i in range(3):
        h_idx[0] = DV_I + i
        if fuse_scalar(P, dx, h_idx, h_val, -x[V_I + i], p.zero_velocity_sigma_mps**2, gate, res[i]):
            accepted += 1
    if on_pad:
        for i in range(3):
            h_idx[0] = DP_I + i
            if fuse_scalar(P, dx, h_idx, h_val, -x[P_I + i], p.zero_position_sigma_m**2, gate, res[3 + i]):
                accepted += 1
    R = np.empty((3, 3))
    nbmath.q_to_R(x[Q_I : Q_I + 4].copy(), R)
    fb = np.empty(3)
    for i in range(3):
        fb[i] = f_mean_b[i] - x[BA_I + i]
    z = np.empty(3)
    nbmath.mat_vec(R, fb, z)
    z[2] += g0
    # −[g_n]× with g_n = (0, 0, g0): rows (0, g0, 0), (−g0, 0, 0), (0, 0, 0)
    minus_gx = np.zeros((3, 3))
    minus_gx[0, 1] = g0
    minus_gx[1, 0] = -g0
    g_idx = np.empty(6, dtype=np.int64)
    g_val = np.empty(6)
    for i in range(3):
        for k in range(3):
            g_idx[k] = DTHETA_I + k
            g_val[k] = minus_gx[i, k]
            g_idx[3 + k] = DBA_I + k
            g_val[3 + k] = R[i, k]
        if fuse_scalar(P, dx, g_idx, g_val, z[i], p.gravity_sigma_mps2**2, gate, res[6 + i]):
            accepted += 1
    if on_pad:
        r_bias = p.gyro_noise_rps_rthz**2 / max(window_s, 1e-3)
        for i in range(3):
            h_idx[0] = DBG_I + i
            if fuse_scalar(P, dx, h_idx, h_val, w_mean_b[i] - x[BG_I + i], r_bias, gate, res[9 + i]):
                accepted += 1
    if on_pad and math.isfinite(azimuth_rad):
        u = np.empty(3)
        nbmath.mat_vec(R, axis_b, u)
        h2 = u[0] * u[0] + u[1] * u[1]
        if h2 > math.sin(MIN_LEAN_FOR_AZIMUTH_RAD) ** 2:
            a_idx = np.empty(3, dtype=np.int64)
            a_val = np.empty(3)
            a_idx[0] = DTHETA_I
            a_idx[1] = DTHETA_I + 1
            a_idx[2] = DTHETA_I + 2
            a_val[0] = -u[2] * u[0] / h2
            a_val[1] = -u[2] * u[1] / h2
            a_val[2] = 1.0
            y = azimuth_rad - math.atan2(u[1], u[0])
            y = (y + math.pi) % (2.0 * math.pi) - math.pi
            if fuse_scalar(P, dx, a_idx, a_val, y, p.launch_azimuth_sigma_rad**2, gate, res[12]):
                accepted += 1
    inject(x, dx)
    return accepted


def fuse_static(
    x: np.ndarray,
    P: np.ndarray,
    f_mean_b: np.ndarray,
    w_mean_b: np.ndarray,
    params: FilterParams,
    *,
    window_s: float = 0.1,
    on_pad: bool = True,
    g0: float = STANDARD_GRAVITY_MPS2,
    axis_b: np.ndarray | None = None,
    launch_azimuth_deg: float | None = None,
) -> tuple[np.ndarray, np.ndarray, list[FuseResult]]:
    """Pure form: returns new ``(x, P, results)``; ``results`` has the 12 rows of :data:`STATIC_ROWS`."""
    try:
        state = filter_state_around(x, P, params, axis_b=axis_b, g0=float(g0))
    except ValueError as e:
        raise ValueError(f"fuse_static: {e}") from None
    res = np.zeros((STATIC_ROWS, 4))
    fuse_static_kernel(
        state,
        np.asarray(f_mean_b, dtype=np.float64),
        np.asarray(w_mean_b, dtype=np.float64),
        float(window_s),
        bool(on_pad),
        math.nan if launch_azimuth_deg is None else math.radians(launch_azimuth_deg),
        res,
    )
    return state.x, state.P, [FuseResult.from_row(r) for r in res]
