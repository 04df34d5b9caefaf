"""Replay control: one cursor shared by every browser (play, pause, seek, speed, jump to an event)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from fastapi import APIRouter, HTTPException
from fastapi.responses import HTMLResponse
from pydantic import BaseModel

from server.api.deps import StationDep, library_flight, report_download
from server.frames import json_safe

router = APIRouter(prefix="/replay", tags=["replay"])


class SeekBody(BaseModel):
    time_s: float


class SpeedBody(BaseModel):
    speed: float | str
    """0.1–20, or "max" (as fast as possible)."""


class OpenBody(BaseModel):
    flight_id: int
    """A flight of the library (GET /api/flights)."""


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
    return json_safe(snap | {"events": station.jump_events(), "summary": station.replay_summary()})


@router.post("/open")
def open_flight(body: OpenBody, station: StationDep) -> dict:
    """Replay a library flight instead (paused at its start): 409 live, 404 unknown, 410 file gone."""
    _, path = library_flight(station, body.flight_id)
    return _control(lambda: station.open_replay(path))


@router.get("/report.html")
def replay_report(station: StationDep) -> HTMLResponse:
    """The replayed file's one-page report, from the headless estimate (409 until it is ready)."""
    replay = station.replay
    headless = None if replay is None else replay.headless
    if headless is None or headless.summary is None:
        raise HTTPException(409, "no headless estimate of a replayed file (yet)")
    return report_download(headless.summary, headless.plot_columns or {}, stem=Path(replay.data.path).stem)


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
