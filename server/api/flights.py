"""The flight library: list, download (tlog, estimates CSV, KML track), upload a tlog."""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path

from fastapi import APIRouter, HTTPException, Request
from fastapi.responses import FileResponse, HTMLResponse
from starlette.concurrency import run_in_threadpool
from starlette.datastructures import UploadFile

from server.api.deps import SettingsDep, StationDep, library_flight, library_of, report_download
from server.exports import summary_path, write_estimates_csv, write_kml
from server.frames import json_safe

router = APIRouter(prefix="/flights", tags=["flights"])
_CHUNK = 1 << 20
_MULTIPART_OVERHEAD = 64 * 1024


def _with_urls(row: dict) -> dict:
    base = f"/api/flights/{row['id']}"
    kinds = {"tlog": "tlog", "csv": "csv", "kml": "kml", "summary": "summary", "report": "report.html"}
    return row | {"urls": {kind: f"{base}/{path}" for kind, path in kinds.items()}}


def _exports_folder(station, settings) -> Path:
    return settings.exports_dir or (library_of(station).flights_dir / "exports")


@router.get("")
def list_flights(station: StationDep) -> dict:
    return {"flights": [_with_urls(r) for r in library_of(station).list()]}


@router.get("/{flight_id}")
def get_flight(flight_id: int, station: StationDep) -> dict:
    row, _ = library_flight(station, flight_id)
    return json_safe(_with_urls(row))


@router.get("/{flight_id}/tlog")
def download_tlog(flight_id: int, station: StationDep) -> FileResponse:
    row, path = library_flight(station, flight_id)
    return FileResponse(path, media_type="application/octet-stream", filename=Path(row["file"]).name)


@router.get("/{flight_id}/kml")
async def download_kml(
    flight_id: int, request: Request, station: StationDep, settings: SettingsDep
) -> FileResponse:
    row, path = library_flight(station, flight_id)
    jobs = request.app.state.exports
    out = await jobs.get(
        write_kml, path, _exports_folder(station, settings), row["id"], ".kml", name=Path(row["file"]).stem
    )
    return FileResponse(
        out, media_type="application/vnd.google-earth.kml+xml", filename=f"{Path(row['file']).stem}.kml"
    )


async def _estimates(flight_id: int, request: Request, station, settings) -> tuple[dict, Path]:
    """The flight's row and its estimates CSV (with the events and the summary beside it): computed
    once per revision of its tlog, in the export process (server/export_jobs.py), off the live path."""
    row, path = library_flight(station, flight_id)
    jobs = request.app.state.exports
    folder = _exports_folder(station, settings)
    try:
        out = await jobs.get(write_estimates_csv, path, folder, row["id"], ".csv")
        if not summary_path(out).is_file():  # exported before summaries were written beside it
            out.unlink(missing_ok=True)
            out = await jobs.get(write_estimates_csv, path, folder, row["id"], ".csv")
    except ImportError as exc:
        raise HTTPException(503, f"estimates are not available in this build: {exc}") from None
    except ValueError as exc:
        raise HTTPException(422, f"flight {flight_id}: cannot estimate: {exc}") from None
    return row, out


@router.get("/{flight_id}/csv")
async def download_csv(
    flight_id: int, request: Request, station: StationDep, settings: SettingsDep
) -> FileResponse:
    """The headless estimate of the flight as est.csv."""
    row, out = await _estimates(flight_id, request, station, settings)
    return FileResponse(out, media_type="text/csv", filename=f"{Path(row['file']).stem}.est.csv")


async def _summary_doc(flight_id: int, request: Request, station, settings) -> tuple[dict, dict]:
    """The flight's row and ``{"summary", "plot"}`` written beside its estimates CSV."""
    row, out = await _estimates(flight_id, request, station, settings)
    return row, json.loads(summary_path(out).read_text(encoding="utf-8"))


@router.get("/{flight_id}/summary")
async def flight_summary(
    flight_id: int, request: Request, station: StationDep, settings: SettingsDep
) -> dict:
    """The flight summary (replay.flight_summary) of the same headless estimate as the CSV."""
    row, doc = await _summary_doc(flight_id, request, station, settings)
    return {"id": row["id"], "file": row["file"], **doc["summary"]}


@router.get("/{flight_id}/report.html")
async def flight_report(
    flight_id: int, request: Request, station: StationDep, settings: SettingsDep
) -> HTMLResponse:
    """The one-page report (server/report.py) to download: the summary and the plots as SVG."""
    row, doc = await _summary_doc(flight_id, request, station, settings)
    return report_download(doc["summary"], doc["plot"], stem=Path(row["file"]).stem)


@router.post("", status_code=201)
async def upload_flight(
    request: Request, station: StationDep, settings: SettingsDep, name: str | None = None
):
    """Upload a tlog: multipart form field ``file``, or the raw bytes with ``?name=FLIGHT.tlog``."""
    lib = library_of(station)
    limit = settings.upload_limit_bytes
    length = request.headers.get("content-length")
    ctype = request.headers.get("content-type", "")
    multipart = ctype.startswith("multipart/form-data")
    if length is not None:
        try:
            declared = int(length)
        except ValueError:
            raise HTTPException(400, f"bad Content-Length {length!r}") from None
        if declared > limit + (_MULTIPART_OVERHEAD if multipart else 0):
            raise HTTPException(413, f"upload of {declared} bytes is over the limit of {limit} bytes")
    elif multipart:
        raise HTTPException(411, "a multipart upload needs a Content-Length")

    upload: UploadFile | None = None
    if multipart:
        form = await request.form(max_files=1, max_fields=4)
        upload = form.get("file")
        if not isinstance(upload, UploadFile):
            raise HTTPException(422, "multipart upload: expected a file in the form field 'file'")
        name = upload.filename or name
    if not name:
        raise HTTPException(422, "upload needs a file name ending in .tlog (form filename or ?name=)")
    try:
        dest = lib.upload_path(name)
    except ValueError as exc:
        raise HTTPException(400, str(exc)) from None

    part = dest.with_name(dest.name + ".part")
    size = 0
    try:
        with open(part, "wb") as f:
            if upload is not None:
                while chunk := await upload.read(_CHUNK):
                    size += len(chunk)
                    if size > limit:
                        raise HTTPException(413, f"upload is over the limit of {limit} bytes")
                    f.write(chunk)
            else:
                async for chunk in request.stream():
                    size += len(chunk)
                    if size > limit:
                        raise HTTPException(413, f"upload is over the limit of {limit} bytes")
                    f.write(chunk)
        info = await run_in_threadpool(_inspect_tlog, part)
        if info["messages"] == 0:
            raise HTTPException(422, f"upload {dest.name}: no MAVLink messages in {size} bytes; not a tlog")
        os.replace(part, dest)
    finally:
        with contextlib.suppress(FileNotFoundError):
            part.unlink()
    flight_id = lib.add(file=dest, source=f"upload:{dest.name}", status="uploaded")
    lib.update(flight_id, duration_s=info["duration_s"], packets=info["messages"])
    return json_safe(_with_urls(lib.get(flight_id)) | {"bytes": size, "bad_bytes": info["bad_bytes"]})


def _inspect_tlog(path: Path) -> dict:
    from replay.mavio.tlog import FileTooBig, TlogStats, read_tlog

    stats = TlogStats()
    first = last = None
    try:
        for record in read_tlog(path, stats=stats):
            if first is None:
                first = record.timestamp_us
            last = record.timestamp_us
    except FileTooBig:  # (its text names the server's path)
        name = path.name.removesuffix(".part")
        raise HTTPException(413, f"upload {name}: more than this station's memory can read") from None
    duration = None if first is None else max(0.0, (last - first) / 1e6)
    return {"messages": stats.messages, "bad_bytes": stats.bad_bytes, "duration_s": duration}
