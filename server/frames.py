"""The websocket's JSON frames (server/README.md, "HTTP API"), built from flight states.

Pure functions: a :class:`~estimator.state.FlightState` plus what the station knows about the link
in, a JSON-ready dict out. NaN and infinities become ``null`` (browsers' ``JSON.parse`` rejects
them); degrees only here, at the edge.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from estimator.state import EVENT_KEYS, FlightState


def _num(value: Any, digits: int = 6) -> float | None:
    if value is None:
        return None
    value = float(value)
    return round(value, digits) if math.isfinite(value) else None


def _vec(values: Any, digits: int = 6) -> list[float | None] | None:
    if values is None:
        return None
    return [_num(v, digits) for v in np.asarray(values, dtype=float).ravel()]


def json_safe(obj: Any) -> Any:
    """Replace NaN/inf by None and numpy scalars/arrays by plain Python, recursively."""
    if isinstance(obj, Mapping):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple | np.ndarray):
        return [json_safe(v) for v in obj]
    if isinstance(obj, bool | np.bool_):
        return bool(obj)
    if isinstance(obj, int | np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        return float(obj) if math.isfinite(obj) else None
    return obj


def state_frame(
    state: FlightState,
    *,
    rocket_axis_b: Sequence[float] = (1.0, 0.0, 0.0),
    max_altitude_m: float | None = None,
    liftoff_s: float | None = None,
    gps: Mapping[str, Any] | None = None,
    link: Mapping[str, Any] | None = None,
    sample_age_s: float | None = None,
    vehicle_q_nb: Sequence[float] | None = None,
    onboard: Mapping[str, Any] | None = None,
) -> dict:
    """The ``{"type": "state"}`` frame for one flight state.

    Implements: altitude_m = −down; vertical_speed_mps = −v_down; accel_mps2 = f_b · axis_b
    (axial specific force); roll_rate_dps = ω_b · axis_b in °/s. ``onboard`` is the flight
    computer's own estimate at the state's time (:meth:`server.onboard.OnboardTrack.at`), passed on.
    """
    axis = np.asarray(rocket_axis_b, dtype=float)
    pos = np.asarray(state.pos_ned_m, dtype=float)
    vel = np.asarray(state.vel_ned_mps, dtype=float)
    accel = None if state.accel_body_mps2 is None else float(np.dot(state.accel_body_mps2, axis))
    roll_rate = (
        None if state.gyro_body_rps is None else math.degrees(float(np.dot(state.gyro_body_rps, axis)))
    )
    altitude = -float(pos[2])
    landing = state.predicted_landing_ne_m
    return {
        "type": "state",
        "time_s": _num(state.time_s),
        "q_nb": _vec(state.q_nb, 7),
        "pos_ned_m": _vec(pos, 3),
        "vel_ned_mps": _vec(vel, 3),
        "phase": str(state.phase),
        "tilt_deg": _num(state.tilt_deg, 3),
        "tilt_sigma_deg": _num(state.tilt_sigma_deg, 3),
        "altitude_m": _num(altitude, 3),
        "vertical_speed_mps": _num(-float(vel[2]), 3),
        "accel_mps2": _num(accel, 3),
        "seed_accel_mps2": _num(state.seed_accel_mps2, 3),
        "roll_rate_dps": _num(roll_rate, 2),
        "time_since_liftoff_s": None if liftoff_s is None else _num(state.time_s - liftoff_s, 3),
        "max_altitude_m": _num(altitude if max_altitude_m is None else max(max_altitude_m, altitude), 3),
        "predicted_apogee_m": _num(state.predicted_apogee_m, 2),
        "predicted_apogee_s": _num(state.predicted_apogee_s, 3),
        "predicted_landing_ne_m": None if landing is None else _vec(landing, 2),
        "gps": None if gps is None else json_safe(dict(gps)),
        "link": None if link is None else json_safe(dict(link)),
        "sample_age_s": _num(sample_age_s, 4),
        "vehicle_q_nb": _vec(vehicle_q_nb, 7),
        "onboard": None if onboard is None else json_safe(dict(onboard)),
    }


def events_frame(events: Mapping[str, Any]) -> dict:
    """The ``{"type": "events"}`` frame: est.events.json's keys (absent events null)."""
    out = {k: events.get(k) for k in EVENT_KEYS}
    if out["burnout_s"] is None:
        out["burnout_s"] = []
    elif not isinstance(out["burnout_s"], list | tuple):
        out["burnout_s"] = [out["burnout_s"]]
    extra = {k: v for k, v in events.items() if k not in out}
    return {"type": "events", "events": json_safe({**out, **extra})}


def replay_frame(snapshot: Mapping[str, Any]) -> dict:
    """The ``{"type": "replay"}`` frame from :meth:`replay.clock.ReplayClock.snapshot`."""
    return {"type": "replay", **json_safe(dict(snapshot))}
