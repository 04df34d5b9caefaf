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
"""

from __future__ import annotations

import functools
import math
import time
from typing import Any

import numpy as np

from replay.recovery import pad_of, recovery
from server.flight_history import FlightHistory
from server.frames import events_frame, history_frame, state_frame
from server.ingest import Ingest
from server.replay_control import ReplayControl


class Publisher:
    """What the station shows: the newest state and events, to the hub and the scene when attached.

    Args:
        ingest: the dispatcher's side (GPS fix, vehicle attitude, onboard track).
        replay: the replay control, or None live (a state's sample age is then wall-clock age).
        rocket_axis_b: the configured nose direction in the IMU frame; None = the estimator's.
    """

    def __init__(
        self,
        ingest: Ingest,
        replay: ReplayControl | None,
        *,
        rocket_axis_b: tuple[float, float, float] | None = None,
    ) -> None:
        self.ingest = ingest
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
        vehicle_q = self.ingest.decoder.vehicle_q_nb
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
            )
            for sink in sinks:
                sink.publish_lazy("state", frame)
        if self.scene is not None:
            self._draw(state, vehicle_q)

    @property
    def pad(self) -> dict | None:
        """The pad (:func:`replay.recovery.pad_of`): the estimator's origin, else the first good fix."""
        return pad_of(self.origin_deg, self.ingest.first_fix)

    def _state_frame(self, state, **kwargs) -> dict:
        """The state frame with the recovery panel's points (computed only for frames sent)."""
        rec = recovery(
            pad=self.pad,
            fix=kwargs.get("gps"),
            pos_ned_m=state.pos_ned_m,
            vel_ned_mps=state.vel_ned_mps,
            phase=str(state.phase),
            events=self.events,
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
        hub.greet("history", self._history_frame)

    def _history_frame(self) -> dict:
        return history_frame(self.history.snapshot())

    def publish_history(self) -> None:
        """Send every client the history again (after a seek; once the headless estimate is in)."""
        if self.hub is not None:
            self.hub.publish_lazy("history", self._history_frame)

    def on_headless(self, plot_columns: dict) -> None:
        """The whole file's headless estimate replaces the history; the onboard columns come from
        the flight computer's track as far as it is known."""
        self.history.replace(plot_columns["time_s"], plot_columns, source="headless")
        onboard = self.ingest.onboard
        for name in ("altitude_m", "vertical_speed_mps"):
            self.history.fill_column(f"onboard_{name}", lambda t, n=name: (onboard.at(t) or {}).get(n))
        self.publish_history()

    def _draw(self, state, vehicle_q) -> None:
        try:
            axis = self.axis_b
            if axis is not None and axis != self._scene_axis_b:
                self._scene_axis_b = axis
                self.scene.set_rocket_axis(axis)
            self.scene.update(state, vehicle_q_nb=vehicle_q)  # the scene's one rate cap (60 draws/s)
        except Exception:
            self.scene_errors += 1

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
            frame = events_frame(events)
            for sink in sinks:
                sink.publish(frame)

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
            sink.clear("state")
        if self.scene is not None:
            try:
                self.scene.reset()
            except Exception:
                self.scene_errors += 1
