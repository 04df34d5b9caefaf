"""International Standard Atmosphere (ISO 2533 / US Standard Atmosphere 1976), 0–20 km.

Altitude is taken as geopotential altitude above mean sea level (the < 0.1 % difference to
geometric altitude at rocketry heights is ignored). Below 11 km the temperature falls
linearly at 6.5 K/km; 11–20 km is isothermal at 216.65 K. Above 20 km the isothermal layer
is extended (good to a few percent up to 25 km).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from estimator.math.constants import ISA_LAPSE_K_PER_M as LAPSE_K_PER_M
from estimator.math.constants import ISA_P0_PA as P0_PA
from estimator.math.constants import ISA_T0_K as T0_K
from estimator.math.constants import R_AIR_J_PER_KG_K as R_AIR
from estimator.math.constants import STANDARD_GRAVITY_MPS2 as G0_MPS2

FloatArray = NDArray[np.float64]

"""Standard gravity (m/s²)."""
"""Specific gas constant of dry air (J/(kg·K))."""
GAMMA_AIR = 1.4
TROPOPAUSE_M = 11000.0
T11_K = T0_K - LAPSE_K_PER_M * TROPOPAUSE_M
_EXPONENT = G0_MPS2 / (R_AIR * LAPSE_K_PER_M)  # 5.2559
P11_PA = P0_PA * (T11_K / T0_K) ** _EXPONENT


def temperature_k(alt_m: ArrayLike) -> FloatArray:
    """Air temperature T(h) (K). Implements: T = T0 − L·h below 11 km, 216.65 K above."""
    h = np.asarray(alt_m, dtype=np.float64)
    return np.where(h < TROPOPAUSE_M, T0_K - LAPSE_K_PER_M * h, T11_K)


def pressure_pa(alt_m: ArrayLike) -> FloatArray:
    """Static pressure p(h) (Pa).

    Implements: p = p0·(T/T0)^(g0/(R·L)) below 11 km; p = p11·exp(−g0·(h − 11 km)/(R·T11)) above.
    """
    h = np.asarray(alt_m, dtype=np.float64)
    low = P0_PA * (np.maximum(T0_K - LAPSE_K_PER_M * h, 1.0) / T0_K) ** _EXPONENT
    high = P11_PA * np.exp(-G0_MPS2 * (h - TROPOPAUSE_M) / (R_AIR * T11_K))
    return np.where(h < TROPOPAUSE_M, low, high)


def altitude_m(pressure: ArrayLike) -> FloatArray:
    """Inverse of :func:`pressure_pa`: the ISA altitude (m) of a static pressure (Pa)."""
    p = np.asarray(pressure, dtype=np.float64)
    low = (T0_K / LAPSE_K_PER_M) * (1.0 - (p / P0_PA) ** (1.0 / _EXPONENT))
    high = TROPOPAUSE_M - np.log(p / P11_PA) * R_AIR * T11_K / G0_MPS2
    return np.where(p > P11_PA, low, high)


def density_kgpm3(alt_m: ArrayLike) -> FloatArray:
    """Air density ρ = p / (R·T) (kg/m³)."""
    return pressure_pa(alt_m) / (R_AIR * temperature_k(alt_m))


def speed_of_sound_mps(alt_m: ArrayLike) -> FloatArray:
    """Speed of sound a = sqrt(γ·R·T) (m/s)."""
    return np.sqrt(GAMMA_AIR * R_AIR * temperature_k(alt_m))


def density_and_sound_speed(alt_m: float) -> tuple[float, float]:
    """Scalar fast path for the integrator: (ρ (kg/m³), a (m/s)) at one altitude (m)."""
    if alt_m < TROPOPAUSE_M:
        t = T0_K - LAPSE_K_PER_M * alt_m
        p = P0_PA * (t / T0_K) ** _EXPONENT
    else:
        t = T11_K
        p = P11_PA * math.exp(-G0_MPS2 * (alt_m - TROPOPAUSE_M) / (R_AIR * T11_K))
    return p / (R_AIR * t), math.sqrt(GAMMA_AIR * R_AIR * t)


class Atmosphere:
    """The day's atmosphere: ISA shifted by a temperature offset, another lapse rate, and a pad
    pressure that is not ISA at the pad's altitude (the day's sea-level pressure differs).

    Implements, below 11 km (isothermal above, at T(11 km)):
        T(h) = T0 + ΔT − L·h,
        p(h) = p_pad·(T(h)/T(h_pad))^(g0/(R·L))   (p_pad·exp(−g0·(h − h_pad)/(R·T)) when L = 0),
        p_pad = p_ISA(h_pad) + Δp_pad (hydrostatic balance, dp/dh = −ρ·g0, from the pad).
    With every offset zero and L = 6.5 K/km it is the ISA, evaluated by the ISA functions above.
    """

    def __init__(
        self,
        *,
        temperature_offset_k: float = 0.0,
        lapse_k_per_m: float = LAPSE_K_PER_M,
        pad_alt_m: float = 0.0,
        pad_pressure_offset_pa: float = 0.0,
    ) -> None:
        self.temperature_offset_k = float(temperature_offset_k)
        self.lapse_k_per_m = float(lapse_k_per_m)
        self.pad_alt_m = float(pad_alt_m)
        self.pad_pressure_offset_pa = float(pad_pressure_offset_pa)
        self.standard = (
            self.temperature_offset_k == 0.0
            and self.lapse_k_per_m == LAPSE_K_PER_M
            and self.pad_pressure_offset_pa == 0.0
        )
        self._t_pad = self._t_low(self.pad_alt_m)
        self._p_pad = float(pressure_pa(self.pad_alt_m)) + self.pad_pressure_offset_pa
        self._t11 = self._t_low(TROPOPAUSE_M)
        self._p11 = float(self._p_low(np.float64(TROPOPAUSE_M)))

    def _t_low(self, h):
        return T0_K + self.temperature_offset_k - self.lapse_k_per_m * h

    def _p_low(self, h):
        if self.lapse_k_per_m == 0.0:
            return self._p_pad * np.exp(-G0_MPS2 * (h - self.pad_alt_m) / (R_AIR * self._t_pad))
        ratio = np.maximum(self._t_low(h), 1.0) / self._t_pad
        return self._p_pad * ratio ** (G0_MPS2 / (R_AIR * self.lapse_k_per_m))

    def temperature_k(self, alt_m: ArrayLike) -> FloatArray:
        """Air temperature (K) at altitudes above mean sea level (m)."""
        if self.standard:
            return temperature_k(alt_m)
        h = np.asarray(alt_m, dtype=np.float64)
        return np.where(h < TROPOPAUSE_M, self._t_low(h), self._t11)

    def pressure_pa(self, alt_m: ArrayLike) -> FloatArray:
        """Static pressure (Pa) at altitudes above mean sea level (m)."""
        if self.standard:
            return pressure_pa(alt_m)
        h = np.asarray(alt_m, dtype=np.float64)
        high = self._p11 * np.exp(-G0_MPS2 * (h - TROPOPAUSE_M) / (R_AIR * self._t11))
        return np.where(h < TROPOPAUSE_M, self._p_low(h), high)

    def density_and_sound_speed(self, alt_m: float) -> tuple[float, float]:
        """Scalar: (ρ (kg/m³), a (m/s)) at one altitude (m)."""
        if self.standard:
            return density_and_sound_speed(alt_m)
        t = float(self.temperature_k(alt_m))
        return float(self.pressure_pa(alt_m)) / (R_AIR * t), math.sqrt(GAMMA_AIR * R_AIR * t)
