"""The Earth's magnetic field at the pad from the World Magnetic Model (WMM2025, NOAA).

A magnetometer measures the field's direction, whose horizontal part points to magnetic north;
true north is the declination D away (east positive). The WMM gives D to about 0.5° outside
the polar regions (its error model: 0.3–0.6° at mid latitudes; local crustal anomalies add
more at some sites). The model's synthesis is pygeomag's port of NOAA's code, with the
WMM2025 coefficients it ships.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

WMM_EPOCH_YEAR = 2026.0
"""The date the field is computed for when the flight's is not known: the field drifts ~0.1°/year."""


@dataclass(frozen=True, slots=True)
class EarthField:
    """The field in local NED (gauss) and its angles."""

    north_gauss: float
    east_gauss: float
    down_gauss: float
    declination_deg: float
    """Azimuth of the horizontal field east of true north (°)."""
    inclination_deg: float
    """Dip below the horizontal (°, down positive)."""

    @property
    def intensity_gauss(self) -> float:
        return math.sqrt(self.north_gauss**2 + self.east_gauss**2 + self.down_gauss**2)


@lru_cache(maxsize=1)
def _model():
    from pygeomag import GeoMag  # (loads its coefficients file: only when a field is asked for)

    return GeoMag(coefficients_file="wmm/WMM_2025.COF")


def earth_field(
    lat_deg: float, lon_deg: float, alt_m: float = 0.0, year: float = WMM_EPOCH_YEAR
) -> EarthField:
    """The WMM field at a place (geodetic latitude, longitude, height above the ellipsoid) and time.

    Raises:
        ValueError: a position that is not on Earth, or a year outside the model's 2025–2030.
    """
    if not (math.isfinite(lat_deg) and -90.0 <= lat_deg <= 90.0 and math.isfinite(lon_deg)):
        raise ValueError(f"earth_field: no place at latitude {lat_deg}, longitude {lon_deg}")
    if not (math.isfinite(alt_m) and -1e4 < alt_m < 1e6):
        raise ValueError(f"earth_field: height {alt_m} m is not near the Earth")
    if not 2025.0 <= year <= 2030.0:
        raise ValueError(f"earth_field: {year} is outside WMM2025's years 2025–2030")
    lon = (lon_deg + 180.0) % 360.0 - 180.0
    r = _model().calculate(glat=lat_deg, glon=lon, alt=alt_m / 1000.0, time=year)
    nt_to_gauss = 1e-5
    return EarthField(r.x * nt_to_gauss, r.y * nt_to_gauss, r.z * nt_to_gauss, r.d, r.i)


def declination_rad(lat_deg: float, lon_deg: float, alt_m: float = 0.0) -> float:
    """The WMM declination (rad east of true north) at a GPS fix rounded to 0.01° and 100 m (the field
    changes by far less over that), or NaN where there is none to give (not a place on Earth, or
    inside the model's blackout zone around a magnetic pole, where the horizontal field is under
    2000 nT and no compass points)."""
    try:
        f = earth_field(round(lat_deg, 2), round(lon_deg, 2), round(alt_m, -2))
    except (ValueError, ZeroDivisionError):
        return math.nan
    if math.hypot(f.north_gauss, f.east_gauss) < 0.02:
        return math.nan
    return math.radians(f.declination_deg)
