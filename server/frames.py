"""The websocket's JSON frames (server/README.md, "HTTP API"), built from flight states.

Pure functions: a :class:`~estimator.state.FlightState` plus what the station knows about the link
in, a JSON-ready dict out. NaN and infinities become ``null`` (browsers' ``JSON.parse`` rejects
them); degrees only here, at the edge.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from estimator.math.euler import euler_from_quat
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


Vector = list[float | None]
"""A vector in JSON: its components, null where not finite."""


@dataclass(frozen=True, slots=True)
class StateFrame:
    """The ``{"type": "state"}`` websocket frame: one flight state and what the station knew with it.

    The one definition of the frame: :func:`state_frame` builds it, server/README.md lists its
    fields ("State frame fields", checked by tests/unit/test_state_frame_schema.py), and the page
    (web/static/app.js) reads only these. SI units and local NED from the pad unless a name says
    otherwise; ``null`` where a value is unknown or not finite.
    """

    time_s: float | None
    """Vehicle time of the IMU sample the state came from (s)."""
    q_nb: Vector | None
    """Attitude, body → NED, Hamilton scalar-first (w, x, y, z)."""
    pos_ned_m: Vector | None
    """Position north, east, down from the pad (m)."""
    vel_ned_mps: Vector | None
    """Velocity north, east, down (m/s)."""
    phase: str
    """Flight phase (pad, boost, coast, apogee, drogue, main, landed)."""
    tilt_deg: float | None
    """Angle between the rocket axis and up (°): 0 = vertical."""
    tilt_sigma_deg: float | None
    """1σ tilt uncertainty from the filter covariance (°)."""
    altitude_m: float | None
    """Height above the pad (m): −down."""
    vertical_speed_mps: float | None
    """Vertical speed, up positive (m/s): −v_down."""
    accel_mps2: float | None
    """Axial specific force (m/s²): f_b · rocket axis."""
    seed_accel_mps2: float | None
    """The seed dynamics model's axial acceleration (m/s²); null without the rocket's motor."""
    roll_rate_dps: float | None
    """Roll rate about the rocket axis (°/s): ω_b · rocket axis."""
    time_since_liftoff_s: float | None
    """Vehicle time since liftoff (s); null before liftoff."""
    max_altitude_m: float | None
    """Highest altitude since the start (m), through seeks."""
    predicted_apogee_m: float | None
    """Predicted apogee above the pad (m), during boost and coast."""
    predicted_apogee_s: float | None
    """Predicted apogee's vehicle time (s)."""
    predicted_landing_ne_m: Vector | None
    """Predicted landing point north, east of the pad (m), during descent."""
    gps: dict[str, Any] | None
    """The newest GPS fix: fix_type, satellites, lat_deg, lon_deg, alt_m, time_s (its vehicle time)."""
    link: dict[str, Any] | None
    """Link summary: packets, loss_pct, lost, bad_bytes, bad_crc, drops, duplicates, rssi,
    remrssi, last_packet_age_s."""
    sample_age_s: float | None
    """Live: wall-clock age of the newest sample (s); replay: the cursor minus its vehicle time."""
    vehicle_q_nb: Vector | None
    """The vehicle's own attitude, ATTITUDE(_QUATERNION), body → NED (w, x, y, z)."""
    onboard: dict[str, Any] | None
    """The flight computer's own estimate at ``time_s``: altitude_m, vertical_speed_mps,
    tilt_deg, accel_mps2, state, time_s (null without a reference stream)."""
    recovery: dict[str, Any] | None
    """Where to walk to: pad (lat_deg, lon_deg, alt_m, source: estimator or first_fix), fix (the
    newest good fix) and landing (kind: actual or predicted), each with lat_deg, lon_deg, north_m,
    east_m, distance_m, bearing_deg from the pad (null without a pad)."""
    input_check: dict[str, Any] | None
    """Whether the estimator can use this vehicle's input: usable, reasons (code imu_too_slow or
    not_a_rocket, text), imu_rate_hz, mav_type, mav_type_name, autopilot; when usable is false the
    page shows vehicle_own instead of the estimate (docs/vehicles.md)."""
    vehicle_own: dict[str, Any] | None
    """The vehicle's own estimate, as QGroundControl shows it: roll_deg, pitch_deg, yaw_deg,
    attitude_time_s (ATTITUDE), lat_deg, lon_deg, alt_m, relative_alt_m, vel_ned_mps,
    ground_speed_mps, climb_mps, heading_deg, north_m, east_m (from the pad), position_time_s
    (GLOBAL_POSITION_INT); null where it sends neither."""
    vehicle: dict[str, Any] | None
    """Which vehicle: null for the primary (the first to send IMU), system_id and component_id for another."""

    def to_dict(self) -> dict[str, Any]:
        """The frame's JSON object: ``type`` first, then the fields in order."""
        return {"type": "state", **{name: getattr(self, name) for name in STATE_FRAME_FIELDS}}


STATE_FRAME_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(StateFrame))
"""The state frame's fields, in order (besides ``type``)."""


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
    recovery: Mapping[str, Any] | None = None,
    input_check: Mapping[str, Any] | None = None,
    vehicle_own: Mapping[str, Any] | None = None,
    vehicle: tuple[int, int] | None = None,
) -> dict:
    """The ``{"type": "state"}`` frame (:class:`StateFrame`) for one flight state, as JSON-ready data.

    Implements: altitude_m = −down; vertical_speed_mps = −v_down; accel_mps2 = f_b · axis_b
    (axial specific force); roll_rate_dps = ω_b · axis_b in °/s. ``onboard`` is the flight
    computer's own estimate at the state's time (:meth:`server.onboard.OnboardTrack.at`) and
    ``recovery`` the recovery panel's points (:func:`replay.recovery.recovery`), passed on.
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
    return StateFrame(
        time_s=_num(state.time_s),
        q_nb=_vec(state.q_nb, 7),
        pos_ned_m=_vec(pos, 3),
        vel_ned_mps=_vec(vel, 3),
        phase=str(state.phase),
        tilt_deg=_num(state.tilt_deg, 3),
        tilt_sigma_deg=_num(state.tilt_sigma_deg, 3),
        altitude_m=_num(altitude, 3),
        vertical_speed_mps=_num(-float(vel[2]), 3),
        accel_mps2=_num(accel, 3),
        seed_accel_mps2=_num(state.seed_accel_mps2, 3),
        roll_rate_dps=_num(roll_rate, 2),
        time_since_liftoff_s=None if liftoff_s is None else _num(state.time_s - liftoff_s, 3),
        max_altitude_m=_num(altitude if max_altitude_m is None else max(max_altitude_m, altitude), 3),
        predicted_apogee_m=_num(state.predicted_apogee_m, 2),
        predicted_apogee_s=_num(state.predicted_apogee_s, 3),
        predicted_landing_ne_m=None if landing is None else _vec(landing, 2),
        gps=None if gps is None else json_safe(dict(gps)),
        link=None if link is None else json_safe(dict(link)),
        sample_age_s=_num(sample_age_s, 4),
        vehicle_q_nb=_vec(vehicle_q_nb, 7),
        onboard=None if onboard is None else json_safe(dict(onboard)),
        recovery=None if recovery is None else json_safe(dict(recovery)),
        input_check=None if input_check is None else json_safe(dict(input_check)),
        vehicle_own=None if vehicle_own is None else json_safe(dict(vehicle_own)),
        vehicle=vehicle_ref(vehicle),
    ).to_dict()


def vehicle_ref(vehicle: tuple[int, int] | None) -> dict[str, int] | None:
    """A frame's ``vehicle``: None for the primary, ``{"system_id", "component_id"}`` for another."""
    return None if vehicle is None else {"system_id": int(vehicle[0]), "component_id": int(vehicle[1])}


def vehicle_own(
    q_nb: Sequence[float] | None,
    attitude_time_s: float | None,
    position: Mapping[str, Any] | None,
    ne_from_pad: tuple[float, float] | None,
) -> dict[str, Any] | None:
    """The state frame's ``vehicle_own``: the vehicle's ATTITUDE and GLOBAL_POSITION_INT in degrees.

    Implements: roll, pitch, yaw = ZYX Euler angles of q_nb (:func:`estimator.math.euler.euler_from_quat`);
    ground speed = √(v_N² + v_E²); climb = −v_D. ``position`` is the decoder's
    ``vehicle_position``, ``ne_from_pad`` its north, east from the pad (None without a pad).
    """
    out: dict[str, Any] = {}
    q = None if q_nb is None else np.asarray(q_nb, dtype=float)
    if q is not None and q.shape == (4,) and np.all(np.isfinite(q)) and np.linalg.norm(q) > 0.5:
        roll, pitch, yaw = np.degrees(euler_from_quat(q / np.linalg.norm(q)))
        out.update(
            roll_deg=_num(roll, 2),
            pitch_deg=_num(pitch, 2),
            yaw_deg=_num(float(yaw) % 360.0, 2),
            attitude_time_s=_num(attitude_time_s, 3),
        )
    if position is not None:
        vel = np.asarray(position.get("vel_ned_mps") or (math.nan,) * 3, dtype=float)
        out.update(
            lat_deg=_num(position.get("lat_deg"), 7),
            lon_deg=_num(position.get("lon_deg"), 7),
            alt_m=_num(position.get("alt_m"), 2),
            relative_alt_m=_num(position.get("relative_alt_m"), 2),
            vel_ned_mps=_vec(vel, 2),
            ground_speed_mps=_num(math.hypot(vel[0], vel[1]), 2),
            climb_mps=_num(-vel[2], 2),
            heading_deg=_num(position.get("heading_deg"), 2),
            north_m=None if ne_from_pad is None else _num(ne_from_pad[0], 2),
            east_m=None if ne_from_pad is None else _num(ne_from_pad[1], 2),
            position_time_s=_num(position.get("time_s"), 3),
        )
    return out or None


def events_frame(events: Mapping[str, Any], *, vehicle: tuple[int, int] | None = None) -> dict:
    """The ``{"type": "events"}`` frame: est.events.json's keys (absent events null); another
    vehicle's carries ``vehicle`` (:func:`vehicle_ref`) too."""
    out = {k: events.get(k) for k in EVENT_KEYS}
    if out["burnout_s"] is None:
        out["burnout_s"] = []
    elif not isinstance(out["burnout_s"], list | tuple):
        out["burnout_s"] = [out["burnout_s"]]
    extra = {k: v for k, v in events.items() if k not in out}
    frame = {"type": "events", "events": json_safe({**out, **extra})}
    if vehicle is not None:
        frame["vehicle"] = vehicle_ref(vehicle)
    return frame


def replay_frame(snapshot: Mapping[str, Any]) -> dict:
    """The ``{"type": "replay"}`` frame from :meth:`replay.clock.ReplayClock.snapshot`."""
    return {"type": "replay", **json_safe(dict(snapshot))}


def history_frame(snapshot: Mapping[str, Any], *, vehicle: tuple[int, int] | None = None) -> dict:
    """The ``{"type": "history"}`` frame from :meth:`server.flight_history.FlightHistory.snapshot`;
    another vehicle's carries ``vehicle`` (:func:`vehicle_ref`) too."""
    frame = {"type": "history", **json_safe(dict(snapshot))}
    if vehicle is not None:
        frame["vehicle"] = vehicle_ref(vehicle)
    return frame
