"""Physical constants, one home for the whole project (SI units).

Implements: the values as their standards define them — standard gravity g₀ (CGPM 1901),
the Earth's rotation rate ω_ie (WGS-84), and the International Standard Atmosphere's sea-level
state and troposphere lapse rate (ISO 2533:1975).
"""

from __future__ import annotations

STANDARD_GRAVITY_MPS2 = 9.80665
"""g₀, standard gravity (m/s²); also the unit 1 g = 1000 mG of MAVLink's scaled IMU messages."""

EARTH_RATE_RPS = 7.2921159e-5
"""ω_ie, the Earth's rotation rate about its axis (rad/s, WGS-84)."""

EARTH_RADIUS_M = 6_371_000.0
"""Mean Earth radius (m), for small-offset flat-Earth conversions."""

ISA_P0_PA = 101325.0
"""ISA sea-level pressure (Pa)."""

ISA_T0_K = 288.15
"""ISA sea-level temperature (K)."""

ISA_LAPSE_K_PER_M = 0.0065
"""ISA troposphere lapse rate L (K/m): T = T₀ − L h."""

R_AIR_J_PER_KG_K = 287.05287
"""Specific gas constant of dry air (J/(kg·K))."""

HEAT_CAPACITY_RATIO_AIR = 1.4
"""γ = c_p / c_v of dry air, for the speed of sound a = √(γ R T)."""
