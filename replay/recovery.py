"""Where to walk to: the pad, the last GPS fix and the landing point, in degrees and from the pad.

Pure functions for the recovery team's numbers (the page's recovery panel, the flight summary):
the pad is the estimator's GNSS origin (the mean of the good pad fixes) or, before it has one, the
first good fix; the landing point is the actual one after landing and, under a canopy, the current
position drifted by the horizontal wind for the time the descent still takes. Positions are local
NED from the pad (docs/conventions.md); latitudes and longitudes WGS-84 degrees.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from estimator.math.geodesy import WGS84_A_M, WGS84_E2

CANOPY_PHASES = ("drogue", "main")
"""Phases under a canopy: the landing point is predicted from the drift."""
MIN_DESCENT_MPS = 0.5
"""Below this descent rate (on the ground, not yet called landed) the landing is where it is."""
GOOD_FIX_TYPE = 3
"""A 3D fix: the first one may stand for the pad."""


def pad_of(origin_deg: Sequence[float] | None, first_fix: Mapping[str, Any] | None) -> dict[str, Any] | None:
    """The pad's position: the estimator's origin, else the first good fix, else None.

    Returns:
        ``{"lat_deg", "lon_deg", "alt_m", "source"}`` with ``source`` ``"estimator"`` or ``"first_fix"``.
    """
    if origin_deg is not None and all(math.isfinite(float(v)) for v in origin_deg):
        lat, lon, alt = (float(v) for v in origin_deg)
        return {"lat_deg": lat, "lon_deg": lon, "alt_m": alt, "source": "estimator"}
    if first_fix is not None and _finite(first_fix.get("lat_deg"), first_fix.get("lon_deg")):
        alt = first_fix.get("alt_m")
        return {
            "lat_deg": float(first_fix["lat_deg"]),
            "lon_deg": float(first_fix["lon_deg"]),
            "alt_m": None if alt is None else float(alt),
            "source": "first_fix",
        }
    return None


def is_good_fix(fix: Mapping[str, Any] | None) -> bool:
    """A 3D fix with a finite, non-zero position (0, 0 is "no fix" in MAVLink)."""
    if fix is None or (fix.get("fix_type") or 0) < GOOD_FIX_TYPE:
        return False
    lat, lon = fix.get("lat_deg"), fix.get("lon_deg")
    return _finite(lat, lon) and (lat, lon) != (0.0, 0.0)


def landing_ne_m(
    pos_ned_m: Sequence[float],
    vel_ned_mps: Sequence[float],
    phase: str,
    events: Mapping[str, Any] | None = None,
) -> tuple[str, float, float] | None:
    """The landing point north, east of the pad (m): ``("actual" | "predicted", north, east)`` or None.

    Implements: after landing, the landing event's position (else the current one); under a canopy,
    p_NE + v_NE · t with t = h / v_D (height over the descent rate: the wind drift of the rest of
    the descent, the drift velocity held), t = 0 when it hardly descends (down, not yet called
    landed); before apogee, None.
    """
    events = events or {}
    north, east, down = (float(v) for v in pos_ned_m[:3])
    if phase == "landed" or events.get("landing_s") is not None:
        ln, le = events.get("landing_north_m"), events.get("landing_east_m")
        if _finite(ln, le):
            return "actual", float(ln), float(le)
        return "actual", north, east
    if phase not in CANOPY_PHASES:
        return None
    vn, ve, vd = (float(v) for v in vel_ned_mps[:3])
    height = -down
    if not _finite(north, east, vn, ve, vd, height):
        return None
    t = max(height, 0.0) / vd if vd > MIN_DESCENT_MPS else 0.0
    return "predicted", north + vn * t, east + ve * t


def distance_bearing(north_m: float, east_m: float) -> tuple[float, float]:
    """Distance (m) and bearing (° clockwise from true north, 0–360) of a point from the pad.

    Implements: d = √(n² + e²), β = atan2(e, n) (local tangent plane: good to < 0.1 % within 10 km).
    """
    return math.hypot(north_m, east_m), math.degrees(math.atan2(east_m, north_m)) % 360.0


def _metres_per_radian(pad: Mapping[str, Any]) -> tuple[float, float]:
    """(M + h0, (N + h0)·cos lat0): metres per radian of latitude and of longitude at the pad.

    Implements: M = a(1 − e²)/(1 − e² sin² lat0)^1.5, N = a/√(1 − e² sin² lat0) on WGS-84 — the local
    tangent plane of :func:`replay.sim.simulate.ned_to_geodetic`, in scalars (a state frame's few
    points: a numpy call per point cost 0.3 ms a frame).
    """
    lat0 = math.radians(float(pad["lat_deg"]))
    h0 = float(pad.get("alt_m") or 0.0)
    s2 = math.sin(lat0) ** 2
    meridian = WGS84_A_M * (1 - WGS84_E2) / (1 - WGS84_E2 * s2) ** 1.5
    normal = WGS84_A_M / math.sqrt(1 - WGS84_E2 * s2)
    return meridian + h0, (normal + h0) * math.cos(lat0)


def latlon_of_ne(pad: Mapping[str, Any], north_m: float, east_m: float) -> tuple[float, float]:
    """Latitude, longitude (°) of a point north, east of the pad.

    Implements: lat = lat0 + n/(M + h0), lon = lon0 + e/((N + h0)·cos lat0) (:func:`_metres_per_radian`).
    """
    k_lat, k_lon = _metres_per_radian(pad)
    return pad["lat_deg"] + math.degrees(north_m / k_lat), pad["lon_deg"] + math.degrees(east_m / k_lon)


def ne_of_latlon(pad: Mapping[str, Any], lat_deg: float, lon_deg: float) -> tuple[float, float]:
    """North, east (m) of a latitude, longitude from the pad: the inverse of :func:`latlon_of_ne`."""
    k_lat, k_lon = _metres_per_radian(pad)
    return math.radians(lat_deg - pad["lat_deg"]) * k_lat, math.radians(lon_deg - pad["lon_deg"]) * k_lon


def point(pad: Mapping[str, Any], north_m: float, east_m: float, **extra: Any) -> dict[str, Any]:
    """A point for the recovery panel: degrees, metres from the pad, distance and bearing."""
    lat, lon = latlon_of_ne(pad, north_m, east_m)
    distance, bearing = distance_bearing(north_m, east_m)
    return {
        **extra,
        "lat_deg": round(lat, 7),
        "lon_deg": round(lon, 7),
        "north_m": round(north_m, 2),
        "east_m": round(east_m, 2),
        "distance_m": round(distance, 2),
        "bearing_deg": round(bearing, 1),
    }


def recovery(
    *,
    pad: Mapping[str, Any] | None,
    fix: Mapping[str, Any] | None,
    pos_ned_m: Sequence[float],
    vel_ned_mps: Sequence[float],
    phase: str,
    events: Mapping[str, Any] | None = None,
) -> dict[str, Any] | None:
    """The state frame's ``recovery``: ``{"pad", "fix", "landing"}`` (None without a pad).

    ``fix`` is the newest good fix (with its vehicle ``time_s``) from the pad, ``landing`` the
    :func:`landing_ne_m` point (``kind`` actual or predicted); either may be None.
    """
    if pad is None:
        return None
    last = None
    if is_good_fix(fix):
        n, e = ne_of_latlon(pad, float(fix["lat_deg"]), float(fix["lon_deg"]))
        last = point(pad, n, e, time_s=fix.get("time_s"))
        last["lat_deg"], last["lon_deg"] = float(fix["lat_deg"]), float(fix["lon_deg"])
    land = landing_ne_m(pos_ned_m, vel_ned_mps, phase, events)
    landing = None if land is None else point(pad, land[1], land[2], kind=land[0])
    return {"pad": dict(pad), "fix": last, "landing": landing}


def _finite(*values: Any) -> bool:
    try:
        return all(v is not None and math.isfinite(float(v)) for v in values)
    except (TypeError, ValueError):
        return False
