"""Barometric altitude, relative to the pad pressure, with its own bias state.

Implements the ISA troposphere (ICAO Doc 7488) relative to the pad:

    h_baro = (T_pad / L) · (1 − (p / p_pad)^(R L / g M)),   R L / g M = 0.190263,
    T_pad  = 288.15 K − L · h_ISA(p_pad),   L = 0.0065 K/m

and fuses it as ``z = h_baro``, ``h(x) = (1 + k_baro)(−p_d) + b_baro`` — the bias, and the scale error
that a day off the ISA makes (ΔT/T: ±10 % at ±30 K) — ``H = [0 … −(1 + k_baro) (p_d) … 1 (b_baro),
−p_d (k_baro)]``, k_baro a Schmidt "consider" state of this update (kept, not corrected: it is learnt
from GPS height through its correlation with p_d, never from the inertial height alone),
gated at ``baro_gate_sigma``, with the measurement 1σ of the flight phase (:func:`baro_sigma_m`:
``baro_sigma_m`` on the pad and going up, ``baro_sigma_descent_m`` from apogee on, widened by
the static port's dynamic-pressure error at speed). Not fused going up while the estimated Mach
number (:func:`mach_number`) exceeds ``baro_max_mach`` (and for ``baro_hold_after_speed_s``
after): dynamic pressure and transonic shocks at the static port make the reading wrong by
hundreds of metres of "altitude".
"""

from __future__ import annotations

import math

import numpy as np

from estimator.eskf.filter_state import FilterState, filter_state_around
from estimator.eskf.fuse_common import FuseResult, fuse_scalar, inject
from estimator.eskf.params import FilterParams
from estimator.eskf.state_layout import BB_I, DBB_I, DKB_I, DP_I, KB_I, NE, P_I, V_I
from estimator.jit import njit
from estimator.math.constants import (
    HEAT_CAPACITY_RATIO_AIR,
    ISA_LAPSE_K_PER_M,
    ISA_P0_PA,
    ISA_T0_K,
    R_AIR_J_PER_KG_K,
    STANDARD_GRAVITY_MPS2,
)

ISA_EXPONENT = 0.190263
"""R·L/(g·M) of the ICAO standard troposphere."""

BARO_FUSED = 0
BARO_NOT_READY = 1
BARO_SPEED_GATED = 2
BARO_REJECTED = 3
BARO_BAD = 4


@njit(cache=True)
def isa_pad_temperature_k(p_pad_pa: float) -> float:
    """T at the pad in the ISA: 288.15 − L · h_ISA(p_pad)."""
    h = (ISA_T0_K / ISA_LAPSE_K_PER_M) * (1.0 - (p_pad_pa / ISA_P0_PA) ** ISA_EXPONENT)
    return ISA_T0_K - ISA_LAPSE_K_PER_M * h


@njit(cache=True)
def altitude_above_pad_m(pressure_pa: float, p_pad_pa: float, t_pad_k: float) -> float:
    """ISA altitude of ``pressure_pa`` above the pad (m)."""
    return (t_pad_k / ISA_LAPSE_K_PER_M) * (1.0 - (pressure_pa / p_pad_pa) ** ISA_EXPONENT)


MIN_AIR_TEMPERATURE_K = 150.0
"""A floor for the air temperature at height (a runaway height must not make the sound speed NaN)."""


@njit(cache=True)
def mach_number(speed_mps: float, t_pad_k: float, height_m: float) -> float:
    """The Mach number of ``speed_mps`` at ``height_m`` above the pad.

    Implements: T = T_pad − L·h (the troposphere's lapse from the pad's air temperature, floored at
    MIN_AIR_TEMPERATURE_K), a = √(γ R T), M = v / a.
    """
    t0 = t_pad_k if math.isfinite(t_pad_k) else ISA_T0_K
    t_k = max(t0 - ISA_LAPSE_K_PER_M * height_m, MIN_AIR_TEMPERATURE_K) if math.isfinite(height_m) else t0
    return speed_mps / math.sqrt(HEAT_CAPACITY_RATIO_AIR * R_AIR_J_PER_KG_K * t_k)


@njit(cache=True)
def dynamic_pressure_error_m(speed_mps: float, fraction: float) -> float:
    """The static port's error in barometric altitude for an error of ``fraction`` of the dynamic
    pressure: Δh = c·q / (ρ g) = c·v² / (2 g), q = ½ρv² (hydrostatics dp = −ρ g dh)."""
    return fraction * speed_mps * speed_mps / (2.0 * STANDARD_GRAVITY_MPS2)


SCATTER_VAR_TIMES = 4.0
"""The scatter's variance is averaged over this many baro_scatter_time_s."""


@njit(cache=True)
def track_baro_scatter(track: np.ndarray, t: float, altitude_m: float, tau_s: float) -> float:
    """Update the barometer's own scatter from one reading; returns it (m, RMS). ``track`` (4,) =
    (time, level, rate, variance), time NaN before the first reading.

    Implements the critically damped α-β tracker (a constant-rate model) and the mean square of its
    one-step residual:

        r = h − (L + Ḣ Δt),   L ← L + Ḣ Δt + α r,   Ḣ ← Ḣ + β r / Δt,   α = min(1, Δt/τ),  β = α²/(2 − α)
        σ² ← σ² + min(1, Δt / (k τ)) (r² − σ²),   k = SCATTER_VAR_TIMES

    independent of the filter's state: what the barometer does by itself over ~τ (white noise gives
    about its σ; a static port swinging under a parachute its swings; a real acceleration a adds
    ~a τ², which deserves less trust too).
    """
    if not math.isfinite(track[0]):
        track[0] = t
        track[1] = altitude_m
        track[2] = 0.0
        track[3] = 0.0
        return 0.0
    dt = t - track[0]
    if not dt > 0.0:
        return math.sqrt(track[3])
    a = min(1.0, dt / tau_s)
    b = a * a / (2.0 - a)
    predicted = track[1] + track[2] * dt
    r = altitude_m - predicted
    track[0] = t
    track[1] = predicted + a * r
    track[2] += b * r / dt
    track[3] += min(1.0, dt / (SCATTER_VAR_TIMES * tau_s)) * (r * r - track[3])
    return math.sqrt(track[3])


@njit(cache=True)
def baro_sigma_m(prm: np.ndarray, descending: bool, scatter_m: float = 0.0, speed_mps: float = 0.0) -> float:
    """The barometric altitude's 1σ (m): ``baro_sigma_m``; from apogee on at least ``baro_sigma_descent_m``
    and the barometer's own scatter (:func:`track_baro_scatter`); going up at ``speed_mps`` combined
    with the static port's dynamic-pressure error, σ = √(σ₀² + (c v²/2g)²) (:func:`dynamic_pressure_error_m`,
    c = ``baro_dynamic_pressure_error``).

    Under a parachute the static port sees the tumble, the spin and the swing: the CATS Hedy descent
    (spinning at ~200 °/s, ±600 °/s twists) scatters 4–12 m about the onboard estimate in swings of
    0.1–2 s, against 1.5–2 m in coast. Fused as independent 1 m readings at 100 Hz that correlated
    scatter fails the gate until the height reset fires every few seconds (steps in height, tens of
    m/s in the vertical velocity); at its real size it averages out.
    """
    p = prm[0]
    if descending:
        s = scatter_m if math.isfinite(scatter_m) else 0.0
        return max(p.baro_sigma_m, p.baro_sigma_descent_m, s)
    dq = (
        dynamic_pressure_error_m(speed_mps, p.baro_dynamic_pressure_error)
        if math.isfinite(speed_mps)
        else 0.0
    )
    return math.sqrt(p.baro_sigma_m**2 + dq * dq)


@njit(cache=True)
def fuse_baro_kernel(
    state: FilterState,
    altitude_m: float,
    state_alt_m: float,
    speed_gated: bool,
    sigma_m: float,
    res: np.ndarray,
) -> int:
    """Fuse one barometric altitude above the pad (in place). ``res`` (4,). Returns a BARO_* code.

    ``sigma_m`` is the reading's 1σ (:func:`baro_sigma_m`).

    ``state_alt_m`` is the filter's altitude (−p_d) at the reading's valid time (the sensor's lag
    before its stamp, from the history ring); the correction is applied to the state of now.
    """
    x, P, prm = state.x, state.P, state.prm
    p = prm[0]
    res[0] = np.nan
    res[1] = np.nan
    res[2] = np.nan
    res[3] = 0.0
    if not math.isfinite(altitude_m):
        return BARO_BAD
    if speed_gated:
        return BARO_SPEED_GATED
    dx = np.zeros(NE)
    h_idx = np.empty(3, dtype=np.int64)
    h_val = np.empty(3)
    h_idx[0] = DP_I + 2
    h_val[0] = -(1.0 + x[KB_I])
    h_idx[1] = DBB_I
    h_val[1] = 1.0
    h_idx[2] = DKB_I
    h_val[2] = state_alt_m
    y = altitude_m - ((1.0 + x[KB_I]) * state_alt_m + x[BB_I])
    p_kk = P[DKB_I, DKB_I]
    if fuse_scalar(P, dx, h_idx, h_val, y, sigma_m**2, p.baro_gate_sigma, res):
        # k_baro is a "consider" state here (Schmidt): its uncertainty widens S and the reading's
        # correlation with p_d is kept, but the barometer never moves it or shrinks it — against
        # the inertial height alone it would soak up the inertial error (a clipped boost: 5 %)
        dx[DKB_I] = 0.0
        P[DKB_I, DKB_I] = p_kk
        inject(x, dx)
        return BARO_FUSED
    return BARO_REJECTED


def fuse_baro(
    x: np.ndarray,
    P: np.ndarray,
    altitude_m: float,
    params: FilterParams,
    *,
    descending: bool = False,
    t_pad_k: float = ISA_T0_K,
) -> tuple[np.ndarray, np.ndarray, FuseResult]:
    """Pure form: returns new ``(x, P, result)``; the Mach gate is applied from ``x``'s velocity and
    height (an ISA pad, ``t_pad_k``), ``descending`` (from apogee on) selects ``baro_sigma_descent_m``."""
    try:
        state = filter_state_around(x, P, params)
    except ValueError as e:
        raise ValueError(f"fuse_baro: {e}") from None
    res = np.zeros(4)
    speed = float(np.linalg.norm(state.x[V_I : V_I + 3]))
    gated = not descending and mach_number(speed, t_pad_k, float(-state.x[P_I + 2])) > params.baro_max_mach
    sigma = baro_sigma_m(state.prm, bool(descending), 0.0, 0.0 if descending else speed)
    fuse_baro_kernel(state, float(altitude_m), float(-state.x[P_I + 2]), gated, sigma, res)
    return state.x, state.P, FuseResult.from_row(res)
