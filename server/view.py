"""``apogee view``: the dashboard and the 3D view of a flight another station publishes to MQTT.

No radio, no estimator, read-only: a :class:`server.mqtt.Follower` subscribes to the broker's
topics and hands each state frame of one vehicle (``--vehicle``, else the station's primary) to the
same websocket hub and viser scene a station uses, so the same page shows it.
:class:`ViewStation` stands where the app expects a station: ``/api/status`` answers from the
retained summary and link health; every control (``POST``/``DELETE``, the calibration, the replay
cursor) answers 409.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from fastapi import Request
from fastapi.responses import JSONResponse

from estimator.state import FlightState, Phase
from server.mqtt import Follower
from server.station import StationConfig
from server.station_server import StationServer

READ_ONLY = "this is 'apogee view', a read-only view of a station's MQTT stream: control it at the station"
READ_ONLY_PATHS = ("/api/calibration", "/api/replay")


def _num(value: Any) -> float:
    return math.nan if value is None else float(value)


def flight_state(frame: dict) -> FlightState:
    """The :class:`FlightState` a state frame describes (what the 3D scene draws; null → NaN)."""
    landing = frame.get("predicted_landing_ne_m")
    return FlightState(
        time_s=float(frame["time_s"]),
        q_nb=np.asarray(frame["q_nb"], dtype=np.float64),
        pos_ned_m=np.asarray([_num(v) for v in frame["pos_ned_m"]]),
        vel_ned_mps=np.asarray([_num(v) for v in frame["vel_ned_mps"]]),
        phase=Phase(frame["phase"]),
        tilt_deg=_num(frame.get("tilt_deg")),
        tilt_sigma_deg=_num(frame.get("tilt_sigma_deg")),
        predicted_apogee_m=_num(frame.get("predicted_apogee_m")),
        predicted_apogee_s=_num(frame.get("predicted_apogee_s")),
        predicted_landing_ne_m=None if landing is None else (float(landing[0]), float(landing[1])),
        seed_accel_mps2=_num(frame.get("seed_accel_mps2")),
    )


class ViewStation:
    """What the app and its routers need of a station, answered from the broker's stream."""

    mode = "view"
    library = None
    calibration_path = None
    calibration_live = None
    viser_port: int | None = None

    def __init__(self, follower: Follower) -> None:
        self.follower = follower
        self.config = StationConfig()
        """No sources of its own (the security policy reads the configured ones)."""

    def attach_hub(self, hub) -> None:
        self.follower.hub = hub

    def attach_scene(self, scene) -> None:
        self.follower.to_state = flight_state
        self.follower.scene = scene

    def start(self) -> ViewStation:
        self.follower.open()
        return self

    def stop(self) -> None:
        self.follower.close()

    def replay_snapshot(self) -> None:
        return None

    def status(self) -> dict:
        latest = self.follower.latest
        summary = latest.get("summary") or {}
        state = latest.get("state") or {}
        system_id, component_id = (
            (int(x) for x in self.follower.vehicle.split("-")) if self.follower.vehicle else (None, None)
        )
        return {
            "mode": self.mode,
            "sources": [],
            "link": latest.get("link") or {},
            "vehicle": {"system_id": system_id, "component_id": component_id, "others": []},
            "phase": state.get("phase", summary.get("phase")),
            "time_s": state.get("time_s", summary.get("time_s")),
            "viser_port": self.viser_port,
            "calibration": None,
            "replay": None,
            "events": (latest.get("events") or {}).get("events", summary.get("events", {})),
            "recording": None,
            "forward": None,
            "worker": None,
            "samples": 0,
            "gps": state.get("gps", summary.get("gps")),
            "max_altitude_m": summary.get("max_altitude_m"),
            "followed": {"summary": summary or None},
            "mqtt": self.follower.status(),
        }


class ViewServer(StationServer):
    """The page, the API and the 3D view of a :class:`Follower`'s stream (``run``/``start_background``
    as :class:`StationServer`)."""

    def __init__(self, follower: Follower, **kwargs: Any) -> None:
        super().__init__(StationConfig(), station=ViewStation(follower), **kwargs)
        self.app.middleware("http")(_read_only)


async def _read_only(request: Request, call_next):
    """Every control, the calibration and the replay cursor: 409 (this view cannot steer the station)."""
    path = request.url.path
    control = request.method not in ("GET", "HEAD") or path.startswith(READ_ONLY_PATHS)
    if path.startswith("/api/") and control:
        return JSONResponse({"detail": READ_ONLY}, status_code=409)
    return await call_next(request)
