"""Publishing: the estimator worker's states and events → the websocket hub and the viser scene.

The worker's receiver thread calls :meth:`Publisher.on_state` for each state it delivers. Nothing
here waits: the hub keeps the newest frame per client and builds its JSON only for the frames it
sends (:meth:`server.hub.TelemetryHub.publish_lazy`); the scene keeps the newest state and draws
at most 60 a second (:meth:`web.scene.RocketScene.update`) — each rate capped once, by
:mod:`web.latest`. A state frame carries, beside the state, what ingest knows at that moment (the
GPS fix, the link summary, the vehicle's own attitude, the flight computer's estimate at the
state's time) and the rocket axis: the configured one, else the estimator's once it found it.
The flight's history for the plots (:class:`server.flight_history.FlightHistory`) is kept here
too, and sent as a ``history`` frame to each client as it connects and to all after a seek.

One publisher per vehicle: the primary's frames are those of every contract (no ``vehicle``
field); another vehicle's (``vehicle=(sysid, compid)``) carry ``vehicle`` and go into hub slots of
their own (``state@SYS-COMP``, …), to the websocket only, and its scene is a companion rocket.
Where the vehicle's input cannot be estimated (:mod:`replay.mavio.input_check`), the frames say
so (``input_check``) and the scene draws the vehicle's own attitude at its own position instead.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from estimator.state import Phase
from replay.recovery import ne_of_latlon, pad_of, recovery
from server.flight_history import FlightHistory
from server.frames import events_frame, history_frame, state_frame, vehicle_own
from server.ingest import Ingest
from server.replay_control import ReplayControl


class Publisher:
    """What the station shows: the newest state and events, to the hub and the scene when attached.

    Args:
        ingest: the dispatcher's side of the vehicle (GPS fix, vehicle attitude, onboard track,
            input check): the :class:`~server.ingest.Ingest` for the primary, a
            :class:`~server.ingest.VehicleFeed` for another.
        replay: the replay control, or None live (a state's sample age is then wall-clock age).
        rocket_axis_b: the configured nose direction in the IMU frame; None = the estimator's.
        vehicle: None for the primary vehicle, ``(system id, component id)`` for another.
        reference_pad: another vehicle's: the primary's pad (its scene is drawn from there).
    """

    def __init__(
        self,
        ingest: Ingest,
        replay: ReplayControl | None,
        *,
        rocket_axis_b: tuple[float, float, float] | None = None,
        vehicle: tuple[int, int] | None = None,
        reference_pad: Callable[[], dict | None] | None = None,
    ) -> None:
        self.ingest = ingest
        self.vehicle = vehicle
        suffix = "" if vehicle is None else f"@{vehicle[0]}-{vehicle[1]}"
        self.kinds = {k: k + suffix for k in ("state", "events", "history")}
        """The hub's slot of each frame type: ``state``, … for the primary, ``state@2-1``, … else."""
        self._reference_pad = reference_pad
        self.replay = replay
        self.hub = None
        self.scene = None
        self.outputs: list = []
        """Further outputs of the frames beside the hub (``server.mqtt.MqttPublisher``): each has the
        hub's ``publish``, ``publish_lazy``, ``clear``, and ``name`` and ``status()``."""
        self._configured_axis_b = rocket_axis_b
        self.axis_b: tuple[float, ...] | None = rocket_axis_b
        """The axis the frames use: the configured one, else the estimator's once it found it."""
        self._scene_axis_b: tuple[float, ...] | None = rocket_axis_b
        """The axis the scene draws along (it was created with the configured one, or +x)."""
        self.latest: tuple[Any, float, dict] | None = None
        """The newest (state, recv_time_s, extras) from the worker."""
        self.events: dict = {}
        self.known_events: dict = {}
        """Each event's first non-empty value since the start (kept through seeks: jump targets)."""
        self.max_altitude_m: float | None = None
        self.link_brief: dict = {}
        """The link summary the state frames carry (refreshed by the station's housekeeping)."""
        self.scene_errors = 0
        self.origin_deg: tuple[float, float, float] | None = None
        """The estimator's GNSS origin (the pad), once it has one."""
        self.history = FlightHistory()
        """The flight so far (live) or the whole file's headless estimate (replay, once ready)."""

    @property
    def latest_state(self):
        return None if self.latest is None else self.latest[0]

    # -- the worker's callbacks (its receiver thread) ----------------------------------------------
    def on_state(self, state, recv_time_s: float, extras: dict) -> None:
        self.latest = (state, recv_time_s, extras)
        if self.replay is not None:
            self.replay.state_made(state.time_s)
        detected = extras.get("rocket_axis_b")
        if self._configured_axis_b is None and detected is not None and math.hypot(*detected) > 0.5:
            self.axis_b = tuple(detected)  # the estimator's, once it has found it on the pad
        origin = extras.get("origin_deg")
        if origin is not None:
            self.origin_deg = tuple(origin)
        max_alt = extras.get("max_altitude_m")
        if max_alt is not None and math.isfinite(max_alt):
            known = self.max_altitude_m
            self.max_altitude_m = max_alt if known is None else max(known, max_alt)
        else:
            max_alt = None
        decoder = self.ingest.decoder
        vehicle_q = decoder.vehicle_q_nb
        check = self.ingest.check.verdict()
        own_now = (
            vehicle_q,
            decoder.vehicle_attitude_time_s,
            decoder.vehicle_position,
        )  # (replaced, never changed)
        sinks = self._sinks()
        if sinks:
            liftoff = self.events.get("liftoff_s")
            frame = functools.partial(  # built only if a client sends it (most are decimated away)
                self._state_frame,
                state,
                rocket_axis_b=self.axis_b or (1.0, 0.0, 0.0),
                max_altitude_m=max_alt,
                liftoff_s=liftoff if liftoff is not None and liftoff <= state.time_s else None,
                gps=self.ingest.gps,
                link=self.link_brief,
                sample_age_s=self._sample_age_s(recv_time_s),
                vehicle_q_nb=vehicle_q,
                onboard=self.ingest.onboard.at(state.time_s),
                input_check=check,
                vehicle_own=own_now,
                vehicle=self.vehicle,
            )
            kind = self.kinds["state"]
            for sink in sinks:
                sink.publish_lazy(kind, frame)
        if self.scene is not None:
            if check["usable"]:
                self._draw(state, vehicle_q, self.axis_b)
            else:  # along the vehicle's own body x (MAVLink's FRD: forward), its attitude
                self._draw(own_state(state, vehicle_q, self._vehicle_own(*own_now)), None, (1.0, 0.0, 0.0))

    def _vehicle_own(self, q_nb, attitude_time_s, position) -> dict | None:
        """The vehicle's own attitude and position (the frame's ``vehicle_own``)."""
        pad = self.pad
        ne = None
        if position is not None and pad is not None:
            ne = ne_of_latlon(pad, position["lat_deg"], position["lon_deg"])
        return vehicle_own(q_nb, attitude_time_s, position, ne)

    @property
    def pad(self) -> dict | None:
        """The pad (:func:`replay.recovery.pad_of`): the estimator's origin, else the first good fix."""
        return pad_of(self.origin_deg, self.ingest.first_fix)

    def _state_frame(self, state, **kwargs) -> dict:
        """The state frame with the recovery panel's points (computed only for frames sent).

        Where the estimate is not usable its landing point is not either: only the last fix."""
        usable = kwargs["input_check"]["usable"]
        kwargs["vehicle_own"] = self._vehicle_own(*kwargs["vehicle_own"])
        rec = recovery(
            pad=self.pad,
            fix=kwargs.get("gps"),
            pos_ned_m=state.pos_ned_m,
            vel_ned_mps=state.vel_ned_mps,
            phase=str(state.phase) if usable else "",
            events=self.events if usable else {},
        )
        return state_frame(state, recovery=rec, **kwargs)

    def on_plot(self, states) -> None:
        """The worker's plot points (a batch's states ``MIN_DT_S`` apart): into the history."""
        for state in states:
            if self.history.wants(state.time_s):
                self.history.add(state.time_s, self._plot_row(state))

    def _sinks(self) -> list:
        """Where frames go: the websocket hub (when attached), then the other outputs."""
        return self.outputs if self.hub is None else [self.hub, *self.outputs]

    def output_status(self, name: str) -> dict | None:
        """The status of the output called ``name`` (``/api/status``'s ``mqtt``), None without one."""
        return next((out.status() for out in self.outputs if out.name == name), None)

    def _plot_row(self, state) -> tuple:
        """The plotted values of one state (:data:`server.flight_history.PLOT_COLUMNS`)."""
        axis = np.asarray(self.axis_b or (1.0, 0.0, 0.0), dtype=float)
        accel = None if state.accel_body_mps2 is None else float(np.dot(state.accel_body_mps2, axis))
        ob = self.ingest.onboard.at(state.time_s) or {}
        return (
            -float(state.pos_ned_m[2]),
            -float(state.vel_ned_mps[2]),
            accel,
            state.seed_accel_mps2,
            state.tilt_deg,
            state.tilt_sigma_deg,
            ob.get("altitude_m"),
            ob.get("vertical_speed_mps"),
            float(state.pos_ned_m[0]),
            float(state.pos_ned_m[1]),
        )

    def attach_hub(self, hub) -> None:
        """Publish to ``hub``; each client that connects gets the flight's history first."""
        self.hub = hub
        hub.greet(self.kinds["history"], self._history_frame)

    def _history_frame(self) -> dict:
        return history_frame(self.history.snapshot(), vehicle=self.vehicle)

    def publish_history(self) -> None:
        """Send every client the history again (after a seek; once the headless estimate is in)."""
        if self.hub is not None:
            self.hub.publish_lazy(self.kinds["history"], self._history_frame)

    def on_headless(self, plot_columns: dict) -> None:
        """The whole file's headless estimate replaces the history; the onboard columns come from
        the flight computer's track as far as it is known."""
        self.history.replace(plot_columns["time_s"], plot_columns, source="headless")
        onboard = self.ingest.onboard
        for name in ("altitude_m", "vertical_speed_mps"):
            self.history.fill_column(f"onboard_{name}", lambda t, n=name: (onboard.at(t) or {}).get(n))
        self.publish_history()

    def _draw(self, state, vehicle_q, axis) -> None:
        try:
            if axis is not None and axis != self._scene_axis_b:
                self._scene_axis_b = axis
                self.scene.set_rocket_axis(axis)
            if self._reference_pad is None:
                self.scene.update(state, vehicle_q_nb=vehicle_q)  # the scene's one rate cap (60 draws/s)
            else:  # another vehicle: drawn from the primary's pad
                self.scene.update(state, vehicle_q_nb=vehicle_q, offset_ned_m=self._offset_ned_m())
        except Exception:
            self.scene_errors += 1

    def _offset_ned_m(self) -> tuple[float, float, float]:
        """This vehicle's pad north, east, down of the primary's (0 while either is unknown)."""
        here, there = self.pad, self._reference_pad()
        if here is None or there is None:
            return (0.0, 0.0, 0.0)
        n, e = ne_of_latlon(there, here["lat_deg"], here["lon_deg"])
        up = (here.get("alt_m") or 0.0) - (there.get("alt_m") or 0.0)
        return (n, e, -up) if math.isfinite(up) else (n, e, 0.0)

    def _sample_age_s(self, recv_time_s: float) -> float | None:
        """Age of the newest sample: live, since it was received (wall clock); replay, behind the cursor."""
        if self.replay is not None:
            return self.replay.sample_age_s()
        return time.time() - recv_time_s if math.isfinite(recv_time_s) else None

    def on_events(self, events: dict) -> None:
        self.events = events
        for k, v in events.items():
            if v not in (None, []) and self.known_events.get(k) in (None, []):
                self.known_events[k] = v
        sinks = self._sinks()
        if sinks:
            frame = events_frame(events, vehicle=self.vehicle)
            for sink in sinks:
                if self.vehicle is None:
                    sink.publish(frame)
                else:  # (published under its own slot: its type is still "events")
                    sink.publish_lazy(self.kinds["events"], lambda f=frame: f)

    def start_flight(self, ingest: Ingest) -> None:
        """Another file replayed (:meth:`server.station.Station.open_replay`): nothing of the old
        flight is kept — its states, events, maxima, pad and plots; every client hears so."""
        self.ingest = ingest
        self.axis_b = self._configured_axis_b
        self.max_altitude_m = None
        self.origin_deg = None
        self.known_events = {}
        self.history = FlightHistory()
        self.on_reset()
        self.on_events({})
        self.publish_history()

    def on_reset(self) -> None:
        """After a backwards seek or a worker restart: the newest state and events are stale."""
        self.latest = None
        self.events = {}
        for sink in self._sinks():
            sink.clear(self.kinds["state"])
        if self.scene is not None:
            try:
                self.scene.reset()
            except Exception:
                self.scene_errors += 1


def own_state(state, vehicle_q_nb, own: dict | None):
    """What the scene draws where the estimate is not usable: the vehicle's own attitude (else
    ours) at its own position — north, east from the pad, its relative altitude up — with no
    uncertainty cone, no predictions, no phase colour (else the estimate's position)."""
    q = state.q_nb if vehicle_q_nb is None else np.asarray(vehicle_q_nb, dtype=float)
    pos = state.pos_ned_m
    if own is not None and own.get("north_m") is not None and own.get("relative_alt_m") is not None:
        pos = np.array([own["north_m"], own["east_m"], -own["relative_alt_m"]], dtype=float)
    return dataclasses.replace(
        state,
        q_nb=q,
        pos_ned_m=pos,
        phase=Phase.PAD,
        tilt_sigma_deg=math.nan,
        predicted_apogee_m=math.nan,
        predicted_landing_ne_m=None,
    )
