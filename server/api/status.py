"""GET /api/status: mode, sources, link quality, vehicle, phase, viser port, replay cursor."""

from __future__ import annotations

from fastapi import APIRouter

from server.api.deps import HubDep, SettingsDep, StationDep
from server.frames import json_safe

router = APIRouter(tags=["status"])


@router.get("/status")
def status(station: StationDep, settings: SettingsDep, hub: HubDep) -> dict:
    body = station.status()
    body["viser_port"] = settings.viser_port if settings.viser_port is not None else station.viser_port
    body["token_required"] = settings.token_required
    body["hub"] = hub.status()
    body["map_tiles"] = settings.map_tiles
    return json_safe(body)
