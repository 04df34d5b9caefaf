"""Shared dependencies of the routers: the station, the settings, the hub (the control token is
checked for every route by server/security.py, before any router)."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from server.hub import TelemetryHub
from server.settings import Settings
from server.station import Station

TOKEN_COOKIE = "apogee_token"


def get_station(request: Request) -> Station:
    return request.app.state.station


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


def get_hub(request: Request) -> TelemetryHub:
    return request.app.state.hub


StationDep = Annotated[Station, Depends(get_station)]
SettingsDep = Annotated[Settings, Depends(get_settings)]
HubDep = Annotated[TelemetryHub, Depends(get_hub)]
