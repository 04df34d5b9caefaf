"""The flight summary: maxima, event times, descent rates and the landing point of a headless estimate.

What a crew writes down after a flight, from the whole-flight estimate (:func:`estimator.run.run`,
with its hindsight pass): the maxima (altitude, speed, Mach — the ISA speed of sound at that
height —, axial acceleration), the event times on the flight's clock (seconds since liftoff),
the mean descent rates under the drogue and under the main, and the landing point. Pure: an
:class:`~estimator.estimate.Estimate` in, a JSON-ready dict out (docs/contracts.md's keys where
they exist; the station's ``/api/flights/{id}/summary`` and the report print it).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from estimator.estimate import ROW_PRE_ALIGN, Estimate
from replay.recovery import distance_bearing, latlon_of_ne
from replay.sim.atmosphere import speed_of_sound_mps

SUMMARY_EVENTS = ("burnout", "apogee", "drogue", "main", "landing")
"""The events whose times the summary gives since liftoff (``burnout`` a list, one per stage)."""


def flight_summary(estimate: Estimate) -> dict[str, Any]:
    """The summary of one flight (module docstring). Values are None where the flight has none.

    Implements: Mach = |v| / a(h), a(h) = √(γ R T(h)) with the ISA temperature at the height above
    sea level (pad altitude + height above the pad; the pad at sea level without a GPS origin);
    mean descent rate under a canopy = (h(t₀) − h(t₁)) / (t₁ − t₀), from its deployment t₀ to the
    next deployment or the landing t₁.

    Returns:
        ``{"liftoff_s", "duration_s", "max": {altitude_m, altitude_t, speed_mps, speed_t, mach,
        mach_t, accel_mps2, accel_t, vertical_speed_mps}, "events": {burnout: [T+ s], apogee, drogue,
        main, landing}, "apogee_m", "descent_mps": {drogue, main}, "pad", "landing"}`` with times
        ``*_t`` and event times in seconds since liftoff (vehicle time when there was no liftoff).
    """
    t_all = np.asarray(estimate.time_s, dtype=float)
    rows = np.isfinite(t_all) & (np.asarray(estimate.row_kind) != ROW_PRE_ALIGN)
    t = t_all[rows]
    pos = np.asarray(estimate.pos_ned_m, dtype=float)[rows]
    vel = np.asarray(estimate.vel_ned_mps, dtype=float)[rows]
    accel = np.asarray(estimate.axial_accel_mps2, dtype=float)[rows]
    ev = estimate.events
    liftoff = ev.liftoff_s
    t0 = liftoff if liftoff is not None else (float(t[0]) if t.size else 0.0)
    origin = estimate.origin_deg
    pad = None if origin is None else {"lat_deg": origin[0], "lon_deg": origin[1], "alt_m": origin[2]}
    out: dict[str, Any] = {
        "liftoff_s": liftoff,
        "duration_s": None if ev.landing_s is None or liftoff is None else ev.landing_s - liftoff,
        "max": _maxima(t - t0, pos, vel, accel, pad_alt_m=0.0 if origin is None else origin[2]),
        "events": {
            "burnout": [b - t0 for b in ev.burnout_s],
            **{name: _since(getattr(ev, f"{name}_s"), t0) for name in SUMMARY_EVENTS[1:]},
        },
        "apogee_m": ev.apogee_m,
        "descent_mps": _descent_rates(t, -pos[:, 2], ev),
        "pad": pad,
        "landing": _landing(ev, pad),
    }
    return out


def _since(value: float | None, t0: float) -> float | None:
    return None if value is None else value - t0


def _maxima(t: np.ndarray, pos: np.ndarray, vel: np.ndarray, accel: np.ndarray, *, pad_alt_m: float) -> dict:
    if t.size == 0:
        return {}
    altitude = -pos[:, 2]
    speed = np.linalg.norm(vel, axis=1)
    mach = speed / speed_of_sound_mps(pad_alt_m + altitude)
    out: dict[str, Any] = {}
    for name, values, unit in (
        ("altitude", altitude, "_m"),
        ("speed", speed, "_mps"),
        ("mach", mach, ""),
        ("accel", accel, "_mps2"),
    ):
        finite = np.isfinite(values)
        if not finite.any():
            out[name + unit], out[name + "_t"] = None, None
            continue
        i = int(np.nanargmax(np.where(finite, values, -np.inf)))
        out[name + unit], out[name + "_t"] = float(values[i]), float(t[i])
    out["vertical_speed_mps"] = float(np.nanmax(-vel[:, 2]))
    return out


def _descent_rates(t: np.ndarray, altitude: np.ndarray, ev) -> dict[str, float | None]:
    """Mean descent rate (m/s, down positive) under each canopy, from the altitudes at its ends."""

    def mean_rate(start: float | None, end: float | None) -> float | None:
        if start is None or end is None or end - start < 1.0 or t.size < 2:
            return None
        h0, h1 = np.interp([start, end], t, altitude)
        return float((h0 - h1) / (end - start))

    drogue_end = ev.main_s if ev.main_s is not None else ev.landing_s
    return {"drogue": mean_rate(ev.drogue_s, drogue_end), "main": mean_rate(ev.main_s, ev.landing_s)}


def _landing(ev, pad: dict | None) -> dict | None:
    north, east = ev.landing_north_m, ev.landing_east_m
    if ev.landing_s is None or north is None or east is None or not math.isfinite(north + east):
        return None
    distance, bearing = distance_bearing(north, east)
    out = {"north_m": north, "east_m": east, "distance_m": distance, "bearing_deg": bearing}
    if pad is not None:
        out["lat_deg"], out["lon_deg"] = latlon_of_ne(pad, north, east)
    return out
