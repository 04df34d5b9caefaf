"""Shared dependencies of the routers: the station, the settings, the hub, the control token."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, HTTPException, Request

from server.hub import TelemetryHub
from server.settings import TOKEN_HEADER, Settings, token_ok
from server.station import Station

TOKEN_COOKIE = "apogee_token"


def get_station(request: Request) -> Station:
    return request.app.state.station


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


def get_hub(request: Request) -> TelemetryHub:
    return request.app.state.hub


def require_token(request: Request) -> None:
    """Control and upload: the token must come with the request when the server is bound beyond loopback."""
    settings: Settings = request.app.state.settings
    auth = request.headers.get("authorization", "")
    bearer = auth[7:].strip() if auth.lower().startswith("bearer ") else None
    given = request.headers.get(TOKEN_HEADER) or request.cookies.get(TOKEN_COOKIE)
    if not token_ok(settings.token, header=given, bearer=bearer, query=request.query_params.get("token")):
        raise HTTPException(
            status_code=401,
            detail=f"this server is bound to {settings.host}: control needs the token printed at start-up "
            f"(header {TOKEN_HEADER}, 'Authorization: Bearer', or ?token=)",
        )


StationDep = Annotated[Station, Depends(get_station)]
SettingsDep = Annotated[Settings, Depends(get_settings)]
HubDep = Annotated[TelemetryHub, Depends(get_hub)]
Control = Depends(require_token)
