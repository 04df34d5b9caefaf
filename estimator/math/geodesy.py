"""WGS-84 geodetic → local NED from the pad, and normal gravity (numba kernels + numpy forms).

Implements: geodetic → ECEF (WGS-84; Hofmann-Wellenhof et al., "GNSS", eq. 10.9),
ECEF → NED by the rotation R_en(φ₀, λ₀) of the pad, and Somigliana's normal gravity
γ(φ) = γ_e (1 + k sin²φ) / √(1 − e² sin²φ) (WGS-84, NIMA TR8350.2 eq. 4-1).
"""

from __future__ import annotations

import math

import numpy as np

from estimator.jit import njit

WGS84_A_M = 6378137.0
WGS84_E2 = 6.69437999014e-3
GAMMA_E_MPS2 = 9.7803253359
SOMIGLIANA_K = 1.931852652458e-3


@njit(cache=True)
def geodetic_to_ecef(lat_rad: float, lon_rad: float, alt_m: float, out: np.ndarray) -> None:
    """out = (X, Y, Z) ECEF (m) of a WGS-84 latitude, longitude (rad) and ellipsoidal height (m)."""
    s = math.sin(lat_rad)
    c = math.cos(lat_rad)
    n = WGS84_A_M / math.sqrt(1.0 - WGS84_E2 * s * s)
    out[0] = (n + alt_m) * c * math.cos(lon_rad)
    out[1] = (n + alt_m) * c * math.sin(lon_rad)
    out[2] = (n * (1.0 - WGS84_E2) + alt_m) * s


@njit(cache=True)
def ecef_to_ned_matrix(lat_rad: float, lon_rad: float, R_en: np.ndarray) -> None:
    """R_en (3×3): NED components = R_en @ (ECEF offset) at the origin's latitude/longitude."""
    sl = math.sin(lat_rad)
    cl = math.cos(lat_rad)
    so = math.sin(lon_rad)
    co = math.cos(lon_rad)
    R_en[0, 0] = -sl * co
    R_en[0, 1] = -sl * so
    R_en[0, 2] = cl
    R_en[1, 0] = -so
    R_en[1, 1] = co
    R_en[1, 2] = 0.0
    R_en[2, 0] = -cl * co
    R_en[2, 1] = -cl * so
    R_en[2, 2] = -sl


@njit(cache=True)
def normal_gravity_mps2(lat_rad: float, alt_m: float) -> float:
    """Somigliana normal gravity at latitude φ, less the free-air gradient 3.086e-6 s⁻² · h."""
    s2 = math.sin(lat_rad) ** 2
    g = GAMMA_E_MPS2 * (1.0 + SOMIGLIANA_K * s2) / math.sqrt(1.0 - WGS84_E2 * s2)
    return g - 3.086e-6 * alt_m


def geodetic_to_ned(
    lat_deg: np.ndarray, lon_deg: np.ndarray, alt_m: np.ndarray, origin: tuple[float, float, float]
) -> np.ndarray:
    """NED (m, shape (N, 3)) of geodetic points relative to ``origin = (lat_deg, lon_deg, alt_m)``."""
    lat0, lon0, alt0 = (float(v) for v in origin)
    o = np.empty(3)
    geodetic_to_ecef(math.radians(lat0), math.radians(lon0), alt0, o)
    R = np.empty((3, 3))
    ecef_to_ned_matrix(math.radians(lat0), math.radians(lon0), R)
    lat = np.radians(np.asarray(lat_deg, dtype=np.float64))
    lon = np.radians(np.asarray(lon_deg, dtype=np.float64))
    h = np.asarray(alt_m, dtype=np.float64)
    n = WGS84_A_M / np.sqrt(1.0 - WGS84_E2 * np.sin(lat) ** 2)
    e = np.stack(
        [
            (n + h) * np.cos(lat) * np.cos(lon),
            (n + h) * np.cos(lat) * np.sin(lon),
            (n * (1.0 - WGS84_E2) + h) * np.sin(lat),
        ],
        axis=-1,
    )
    return (e - o) @ R.T
