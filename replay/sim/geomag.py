"""The Earth's magnetic field at the pad from the World Magnetic Model (WMM2025, NOAA): the field a
simulated magnetometer sits in (replay/sim/real_world.py).

The field's horizontal part points to magnetic north, the declination D (east positive) from
true north; it dips below the horizontal by the inclination. The WMM gives D to about 0.5°
outside the polar regions (local crustal anomalies add more at some sites). The synthesis is
pygeomag's port of NOAA's code, with the WMM2025 coefficients it ships.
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
