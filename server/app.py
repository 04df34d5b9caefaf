"""The HTTP app: REST under /api, the telemetry websocket, the browser page at "/".

``create_app`` builds a new app around a running :class:`~server.station.Station` — no module-level
app, no import-time singletons — so tests and benchmarks run several servers on ephemeral ports.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from contextlib import asynccontextmanager

from fastapi import FastAPI, WebSocket
from fastapi.responses import FileResponse, HTMLResponse, Response
from fastapi.staticfiles import StaticFiles

from server.api import calibration, flights, ports, replay, sources, status
from server.api.deps import TOKEN_COOKIE
from server.export_jobs import ExportJobs
from server.hub import TelemetryHub
from server.security import install_security
from server.settings import Settings, token_ok
from server.station import Station

PLACEHOLDER_PAGE = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>Apogee</title></head>
<body style="font-family: sans-serif; margin: 3em">
<h1>Apogee ground station</h1>
<p>The server is running, but the browser page (<code>web/static/index.html</code>) is not built yet.</p>
<p>Status: <a href="/api/status">/api/status</a> · telemetry: <code>ws://&lt;this host&gt;/ws/telemetry</code>
· API: <a href="/api/docs">/api/docs</a></p>
</body></html>
"""


def create_app(
    *,
    station: Station,
    settings: Settings,
    hub: TelemetryHub | None = None,
    on_startup: Callable[[], None] | None = None,
) -> FastAPI:
    """A FastAPI app serving ``station`` (a started or startable :class:`Station`) as ``settings`` say."""
    hub = hub or TelemetryHub(max_rate_hz=settings.ws_max_rate_hz, send_timeout_s=settings.ws_send_timeout_s)
    station.attach_hub(hub)

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        hub.bind_loop(asyncio.get_running_loop())
        if on_startup is not None:
            on_startup()
        try:
            yield
        finally:
            app.state.exports.close()

    app = FastAPI(
        title="Apogee ground station",
        lifespan=lifespan,
        docs_url="/api/docs",
        openapi_url="/api/openapi.json",
        redoc_url=None,
    )
    app.state.station = station
    app.state.settings = settings
    app.state.hub = hub
    app.state.exports = ExportJobs()
    install_security(app, settings, station.config.sources)
    for module in (status, sources, ports, replay, flights, calibration):
        app.include_router(module.router, prefix="/api")

    @app.websocket("/ws/telemetry")
    async def telemetry(websocket: WebSocket, rate_hz: float | None = None, ack: bool = False) -> None:
        await websocket.accept()  # Host and Origin were checked by the guard (server/security.py)
        await hub.serve(websocket, rate_hz=rate_hz, ack=ack)

    index = settings.static_dir / "index.html"

    @app.get("/", include_in_schema=False)
    def page(token: str | None = None) -> Response:
        response: Response
        response = FileResponse(index) if index.is_file() else HTMLResponse(PLACEHOLDER_PAGE)
        response.headers["Cache-Control"] = "no-cache"
        # Origin-keyed: the browser gives the page a renderer process of its own, apart from the 3D
        # view's iframe (viser on another port of the same host is the same *site*, so it would
        # share the page's main thread): three.js's frames, software-rendered at ~3/s on a machine
        # without a GPU, then no longer hold back the page's telemetry and seeks (bench/browser.py:
        # seek → state 0.5–1.05 s → 0.13–0.2 s, load 10–15).
        response.headers["Origin-Agent-Cluster"] = "?1"
        if settings.token and token and token_ok(settings.token, header=token, bearer=None, query=None):
            # The page opened with ?token= may control the station: keep the token in a same-site cookie.
            response.set_cookie(TOKEN_COOKIE, token, httponly=True, samesite="strict")
        return response

    if settings.static_dir.is_dir():
        app.mount("/", StaticFiles(directory=settings.static_dir, html=True), name="static")
    return app
