"""A truth proxy on real flights, from the GPS fixes alone: flight-path tilt, height and apogee.

A real flight has no truth, and the flight computer's own numbers are estimates too. In coast at
speed the angle of attack is small, so the rocket axis lies along the velocity: the angle of the
velocity from vertical — from successive GPS fixes — stands in for the tilt. GPS height (fix
altitude minus the pad's) does not share the barometer's errors (a day off ISA, the transonic
static-port error), so it stands in for the height and its maximum for the apogee.

Pure functions on numpy arrays; :func:`compare_to_gps` gathers the figures for one estimate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from estimator.math.constants import EARTH_RADIUS_M

FloatArray = NDArray[np.float64]

MIN_SPEED_MPS = 100.0
"""Above this speed in coast the angle of attack is small (a few degrees on a stable rocket)."""


@dataclass(frozen=True, slots=True)
class GpsPath:
    """The velocity between successive GPS fixes, at the midpoint of each pair."""

    time_s: FloatArray
    """Vehicle time of the pair's midpoint (s), shape (P,)."""
    horizontal_mps: FloatArray
    """Ground speed over the pair (m/s)."""
    vertical_mps: FloatArray
    """Climb rate over the pair, up positive (m/s)."""

    @property
    def speed_mps(self) -> FloatArray:
        return np.hypot(self.horizontal_mps, self.vertical_mps)

    @property
    def tilt_deg(self) -> FloatArray:
        """Angle of the velocity from vertical (°): 90° minus the flight-path angle."""
        return np.degrees(np.arctan2(self.horizontal_mps, self.vertical_mps))


def gps_path(time_s: FloatArray, lat_deg: FloatArray, lon_deg: FloatArray, alt_m: FloatArray) -> GpsPath:
    """Velocity from successive fixes (3-D fixes only: give those).

    Implements: v_h = |Δ(north, east)| / Δt, v_up = Δalt / Δt, with north = R·Δφ and
    east = R·cos φ₀·Δλ (equirectangular: below 1 mm per km over a flight's extent).

    Args:
        time_s: fix times (s, vehicle time), increasing, shape (M,).
        lat_deg, lon_deg: WGS-84 latitude and longitude (°).
        alt_m: altitude (m, MSL or ellipsoid: only differences are used).
    """
    t = np.asarray(time_s, dtype=np.float64)
    if len(t) < 2:
        z = np.zeros(0)
        return GpsPath(z, z.copy(), z.copy())
    lat0 = math.radians(float(lat_deg[0]))
    north = np.radians(np.asarray(lat_deg) - lat_deg[0]) * EARTH_RADIUS_M
    east = np.radians(np.asarray(lon_deg) - lon_deg[0]) * EARTH_RADIUS_M * math.cos(lat0)
    dt = np.diff(t)
    ok = dt > 0
    dt = np.where(ok, dt, np.nan)
    vh = np.hypot(np.diff(north), np.diff(east)) / dt
    vu = np.diff(np.asarray(alt_m, dtype=np.float64)) / dt
    mid = 0.5 * (t[1:] + t[:-1])
    return GpsPath(mid[ok], vh[ok], vu[ok])


def pad_altitude_m(time_s: FloatArray, alt_m: FloatArray, liftoff_s: float) -> float:
    """The pad's GPS altitude: the median of the fixes before liftoff (the first fix if none)."""
    before = np.asarray(time_s) < liftoff_s
    return float(np.median(alt_m[before])) if before.any() else float(alt_m[0])


@dataclass(frozen=True, slots=True)
class GpsComparison:
    """An estimate against the GPS proxy (NaN where the flight gives no such fixes)."""

    tilt_rms_deg: float
    """RMS of (our tilt − GPS flight-path tilt) in coast above :data:`MIN_SPEED_MPS`."""
    tilt_pairs: int
    """Fix pairs in that window."""
    height_rms_m: float
    """RMS of (our height − GPS height) at the fixes from liftoff to apogee."""
    height_max_m: float
    """Largest |our height − GPS height| there (m)."""
    gps_apogee_m: float
    """Highest GPS height above the pad (m)."""
    max_height_m: float
    """Our highest height above the pad (m) — what the page shows as the maximum altitude."""


def compare_to_gps(
    *,
    est_time_s: FloatArray,
    est_tilt_deg: FloatArray,
    est_height_m: FloatArray,
    gps_time_s: FloatArray,
    gps_lat_deg: FloatArray,
    gps_lon_deg: FloatArray,
    gps_alt_m: FloatArray,
    liftoff_s: float,
    coast_start_s: float,
    apogee_s: float,
) -> GpsComparison:
    """Our tilt and height against the GPS proxy.

    Args:
        est_*: the estimate's rows (vehicle time, tilt °, height above the pad m).
        gps_*: the 3-D fixes (vehicle time s, °, °, m).
        liftoff_s, coast_start_s, apogee_s: the window (the onboard events where the flight
            computer gives them: the reference is then independent of the estimate).
    """
    path = gps_path(gps_time_s, gps_lat_deg, gps_lon_deg, gps_alt_m)
    window = (path.time_s > coast_start_s) & (path.time_s < apogee_s) & (path.speed_mps > MIN_SPEED_MPS)
    ours = np.interp(path.time_s[window], est_time_s, est_tilt_deg)
    tilt_err = ours - path.tilt_deg[window]
    pad = pad_altitude_m(gps_time_s, gps_alt_m, liftoff_s)
    gps_h = np.asarray(gps_alt_m) - pad
    flying = (gps_time_s >= liftoff_s) & (gps_time_s <= apogee_s)
    height_err = np.interp(gps_time_s[flying], est_time_s, est_height_m) - gps_h[flying]
    after = np.asarray(gps_time_s) >= liftoff_s
    return GpsComparison(
        tilt_rms_deg=_rms(tilt_err),
        tilt_pairs=int(window.sum()),
        height_rms_m=_rms(height_err),
        height_max_m=float(np.max(np.abs(height_err))) if height_err.size else math.nan,
        gps_apogee_m=float(gps_h[after].max()) if after.any() else math.nan,
        max_height_m=float(np.nanmax(est_height_m)) if len(est_height_m) else math.nan,
    )


def _rms(x: FloatArray) -> float:
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x**2))) if x.size else math.nan
