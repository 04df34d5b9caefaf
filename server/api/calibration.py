"""The guided calibration: live pose progress, reset, solve, save (server/calibration_live.py).

- ``GET /api/calibration/live`` — the newest raw accelerometer/gyro means (uncorrected), stillness,
  each of the six poses' progress, the active calibration and the last solve.
- ``POST /api/calibration/reset`` — a new session starts now (the samples so far are dropped).
- ``POST /api/calibration/solve`` — solve the session (``apogee calibrate``'s checks and formulas);
  200 with ``ok: false`` and ``problems`` when the session is rejected.
- ``POST /api/calibration/save`` — write the last good solve as cal.json into
  ``<flights dir>/calibrations/`` and make it the active calibration; 409 without a good solve.
"""

from __future__ import annotations

from fastapi import APIRouter, HTTPException

from server.api.deps import StationDep
from server.frames import json_safe

router = APIRouter(prefix="/calibration", tags=["calibration"])


def _active(station) -> str | None:
    return None if station.calibration_path is None else str(station.calibration_path)


@router.get("/live")
def live(station: StationDep) -> dict:
    session = station.calibration_live
    body = dict(session.live())
    body["mode"] = station.mode
    body["active"] = _active(station)
    result = session.result
    body["result"] = None if result is None else result.to_dict()
    return json_safe(body)


@router.post("/reset")
def reset(station: StationDep) -> dict:
    station.calibration_live.reset()
    return {"reset": True, "active": _active(station)}


@router.post("/solve")
def solve(station: StationDep) -> dict:
    return json_safe(station.calibration_live.solve())


@router.post("/save")
def save(station: StationDep) -> dict:
    folder = station.flights_dir / "calibrations"
    try:
        path = station.calibration_live.save(folder)
    except ValueError as exc:
        raise HTTPException(409, str(exc)) from None
    except OSError as exc:
        raise HTTPException(500, f"could not write the calibration into {folder}: {exc}") from None
    station.set_calibration(path)
    return {"path": str(path), "active": _active(station)}
