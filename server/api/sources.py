"""Live sources: list, connect (POST {"conn": "udpin:..."}), disconnect (DELETE /api/sources/{id}).

What the API may open is narrower than the command line (``server.security.SourcePolicy``):
serial ports (those ``GET /api/serial/ports`` lists, and ``--allow-serial`` devices), the hosts
given at start, listeners on the server's own address, a capped number. A serial path that is no
such port is 422, one text for every path; every other refusal is the same 403 text.
"""

from __future__ import annotations

from fastapi import APIRouter, HTTPException, Request, Response
from pydantic import BaseModel

from server.api.deps import StationDep
from server.security import NotASerialPort, SourcePolicy, SourceRefused

router = APIRouter(prefix="/sources", tags=["sources"])


class SourceBody(BaseModel):
    conn: str


@router.get("")
def list_sources(station: StationDep) -> dict:
    return {"sources": station.status()["sources"]}


@router.post("", status_code=201)
def add_source(body: SourceBody, station: StationDep, request: Request) -> dict:
    if station.mode == "replay":
        raise HTTPException(409, "this station is replaying a recording; live sources cannot be added")
    policy: SourcePolicy = request.app.state.source_policy
    with policy.lock:
        try:
            conn = policy.check(body.conn, open_sources=len(station.sources))
            return station.add_source(conn)
        except SourceRefused as exc:
            raise HTTPException(403, str(exc)) from None
        except NotASerialPort as exc:
            raise HTTPException(422, str(exc)) from None
        except (ValueError, OSError) as exc:
            raise HTTPException(400, str(exc)) from None


@router.delete("/{source_id}", status_code=204)
def remove_source(source_id: int, station: StationDep) -> Response:
    if not station.remove_source(source_id):
        raise HTTPException(404, f"no source with id {source_id}")
    return Response(status_code=204)
