"""Replay control: one cursor shared by every browser (play, pause, seek, speed, jump to an event)."""

from __future__ import annotations

from collections.abc import Callable

from fastapi import APIRouter, HTTPException
from pydantic import BaseModel

from server.api.deps import StationDep
from server.frames import json_safe

router = APIRouter(prefix="/replay", tags=["replay"])


class SeekBody(BaseModel):
    time_s: float


class SpeedBody(BaseModel):
    speed: float | str
    """0.1–20, or "max" (as fast as possible)."""


class JumpBody(BaseModel):
    event: str
    """liftoff, burnout, apogee, drogue, main or landing."""
    lead_s: float = 0.0


def _control(action: Callable[[], dict | None]) -> dict:
    try:
        return json_safe(action())
    except LookupError as exc:
        raise HTTPException(409, str(exc)) from None
    except ValueError as exc:
        raise HTTPException(422, str(exc)) from None


@router.get("")
def replay_state(station: StationDep) -> dict:
    snap = station.replay_snapshot()
    if snap is None:
        raise HTTPException(409, "this station is live, not replaying")
    return json_safe(snap | {"events": station.jump_events()})


@router.post("/play")
def play(station: StationDep) -> dict:
    return _control(station.play)


@router.post("/pause")
def pause(station: StationDep) -> dict:
    return _control(station.pause)


@router.post("/seek")
def seek(body: SeekBody, station: StationDep) -> dict:
    return _control(lambda: station.seek(body.time_s))


@router.post("/speed")
def speed(body: SpeedBody, station: StationDep) -> dict:
    return _control(lambda: station.set_speed(body.speed))


@router.post("/jump")
def jump(body: JumpBody, station: StationDep) -> dict:
    return _control(lambda: station.jump(body.event, lead_s=body.lead_s))
