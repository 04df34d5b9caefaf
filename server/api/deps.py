"""Shared dependencies of the routers: the station, the settings, the hub (the control token is
checked for every route by server/security.py, before any router), a library flight by id, and
the flight report as a download."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any

from fastapi import Depends, HTTPException, Request
from fastapi.responses import HTMLResponse

from server.hub import TelemetryHub
from server.library import FlightLibrary
from server.report import report_html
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


def library_of(station: Station) -> FlightLibrary:
    """The station's flight library; 503 when it is not open."""
    if station.library is None:
        raise HTTPException(503, "the flight library is not open")
    return station.library


def library_flight(station: Station, flight_id: int) -> tuple[dict, Path]:
    """A library flight's row and its file: 404 unknown, 400 a path outside the library, 410 gone."""
    lib = library_of(station)
    row = lib.get(flight_id) if 0 < flight_id < 1 << 63 else None  # (SQLite's ids are 64-bit)
    if row is None:
        raise HTTPException(404, f"no flight with id {flight_id}")
    try:
        path = lib.path_of(row)
    except ValueError as exc:
        raise HTTPException(400, str(exc)) from None
    if not path.is_file():
        raise HTTPException(410, f"flight {flight_id}: its file {row['file']} is gone")
    return row, path


def report_download(summary: Mapping[str, Any], plot: Mapping[str, Any], *, stem: str) -> HTMLResponse:
    """The one-page flight report (:func:`server.report.report_html`) as ``STEM.report.html``."""
    return HTMLResponse(
        report_html(summary, plot, title=stem),
        headers={"Content-Disposition": f'attachment; filename="{stem}.report.html"'},
    )
