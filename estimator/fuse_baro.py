"""Barometric altitude, relative to the pad pressure, with its own bias state.

Implements the ISA troposphere (ICAO Doc 7488) relative to the pad:

    h_baro = (T_pad / L) · (1 − (p / p_pad)^(R L / g M)),   R L / g M = 0.190263,
    T_pad  = 288.15 K − L · h_ISA(p_pad),   L = 0.0065 K/m

and fuses it as ``z = h_baro``, ``h(x) = −p_d + b_baro``, ``H = [0 … −1 (p_d) … 1 (b_baro)]``,
gated at ``baro_gate_sigma``. Not fused while the speed exceeds ``baro_max_speed_mps`` (and
for ``baro_hold_after_speed_s`` after): dynamic pressure and transonic shocks at the static
port make the reading wrong by hundreds of metres of "altitude".
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from estimator.fuse_common import FuseResult, fuse_scalar, inject
from estimator.params import FilterParams
from estimator.state_layout import BB_I, DBB_I, DP_I, NE, NX, P_I, V_I

ISA_EXPONENT = 0.190263
"""R·L/(g·M) of the ICAO standard troposphere."""
ISA_LAPSE_K_PER_M = 0.0065
ISA_T0_K = 288.15
ISA_P0_PA = 101325.0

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


@njit(cache=True)
def fuse_baro_kernel(
    x: np.ndarray,
    P: np.ndarray,
    prm: np.ndarray,
    altitude_m: float,
    state_alt_m: float,
    speed_gated: bool,
    res: np.ndarray,
) -> int:
    """Fuse one barometric altitude above the pad (in place). ``res`` (4,). Returns a BARO_* code.

    ``state_alt_m`` is the filter's altitude (−p_d) at the reading's valid time (the sensor's lag
    before its stamp, from the history ring); the correction is applied to the state of now.
    """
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
    h_idx = np.empty(2, dtype=np.int64)
    h_val = np.empty(2)
    h_idx[0] = DP_I + 2
    h_val[0] = -1.0
    h_idx[1] = DBB_I
    h_val[1] = 1.0
    y = altitude_m - (state_alt_m + x[BB_I])
    if fuse_scalar(P, dx, h_idx, h_val, y, p.baro_sigma_m**2, p.baro_gate_sigma, res):
        inject(x, dx)
        return BARO_FUSED
    return BARO_REJECTED


def fuse_baro(
    x: np.ndarray, P: np.ndarray, altitude_m: float, params: FilterParams
) -> tuple[np.ndarray, np.ndarray, FuseResult]:
    """Pure form: returns new ``(x, P, result)``; the speed gate is applied from ``x``'s velocity."""
    x = np.array(x, dtype=np.float64)
    P = np.array(P, dtype=np.float64)
    if x.shape != (NX,) or P.shape != (NE, NE):
        raise ValueError(f"fuse_baro: x must be ({NX},), P ({NE}, {NE}); got {x.shape}, {P.shape}")
    res = np.zeros(4)
    gated = float(np.linalg.norm(x[V_I : V_I + 3])) > params.baro_max_speed_mps
    fuse_baro_kernel(x, P, params.to_record(), float(altitude_m), float(-x[P_I + 2]), gated, res)
    return x, P, FuseResult.from_row(res)
