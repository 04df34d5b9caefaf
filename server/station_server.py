"""Run a ground station: the HTTP socket, the viser server, the station and uvicorn, started and
stopped together. Used by ``apogee serve/replay/demo`` (``run()``, in the foreground, Ctrl-C or
SIGTERM shut down cleanly) and by tests and benchmarks (``start_background()`` on port 0).
"""

from __future__ import annotations

import contextlib
import dataclasses
import gc
import signal
import socket
import sys
import threading
import time
from typing import Any, TextIO

import uvicorn

from server.app import create_app
from server.settings import Settings, make_token, token_needed
from server.station import Station, StationConfig
from server.viser_gate import ByPort, viser_gate

SWITCH_INTERVAL_S = 0.001


class _Terminated(BaseException):
    """SIGTERM, turned into an exception so that the clean-up below runs."""


SEND_BUFFER_BYTES = 64 * 1024
"""The kernel send buffer of each connection (accepted sockets inherit the listener's). Linux's
autotuning grows it to megabytes, which a websocket client that stopped reading fills for ~44 s at
the state frames' rate before a send waits — so the hub's 2 s send timeout never fired. With 64 KiB
(+ uvicorn's 64 KiB write buffer) a send waits after ~1.5 s of unread frames; downloads still move
64 KiB per round trip (64 MB/s on a LAN)."""


def bind_http_socket(host: str, port: int) -> socket.socket:
    """A listening TCP socket on ``host:port`` (0 = any free port); OSError names the address."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, SEND_BUFFER_BYTES)
    try:
        sock.bind((host, port))
    except OSError as exc:
        sock.close()
        raise OSError(f"cannot listen on {host}:{port}: {exc.strerror or exc}") from None
    sock.listen(512)
    sock.set_inheritable(True)
    return sock


class StationServer:
    """A :class:`Station` served over HTTP/websocket with its viser 3D scene.

    Args:
        config: what to ingest or replay.
        host, port: where to serve (port 0 = any free port; the real one is :attr:`port`).
        viser: start the viser server and the 3D scene (its public port = HTTP port + 1 unless busy).
        viser_host: where the 3D view's port listens: loopback unless asked otherwise, so
            ``host="0.0.0.0"`` alone does not open the 3D scene (and its controls) to the network.
            viser itself always listens on loopback, on a port of its own; the public port is the
            gate of server/viser_gate.py (Host, Origin, and off loopback the token).
        settings: extra :class:`Settings` fields (upload limit, websocket rate, ...).
    """

    def __init__(
        self,
        config: StationConfig,
        *,
        host: str = "127.0.0.1",
        port: int = 8000,
        viser: bool = True,
        viser_host: str = "127.0.0.1",
        out: TextIO | None = None,
        station: Any = None,
        **settings: Any,
    ) -> None:
        # Checks the configuration before anything is opened. ``station``: another object that serves
        # as one (``apogee view``'s, server/view.py).
        self.station = Station(config) if station is None else station
        # Many short-lived threads (receive, dispatcher, recorder, feeder, websocket loop): a 1 ms GIL
        # switch interval instead of 5 ms keeps one busy thread from delaying the others' next frame.
        sys.setswitchinterval(SWITCH_INTERVAL_S)
        self._sock = bind_http_socket(host, port)
        self.port = self._sock.getsockname()[1]
        self._viser_sock: socket.socket | None = None
        self.host = host
        self.viser_host = viser_host
        self._out = out or sys.stdout
        self.viser_server = None
        self.scene = None
        self._server: uvicorn.Server | None = None
        self._thread: threading.Thread | None = None
        self._stopped = False
        try:
            upstream_port = self._start_viser(config) if viser else None
            viser_port = self._bind_viser_port() if viser else None
            self.settings = Settings.for_bind(host, self.port, viser_port=viser_port, **settings)
            if viser and token_needed(viser_host) and self.settings.token is None:
                # The 3D view off loopback needs the token; the page's own port shares it (its cookie).
                self.settings = dataclasses.replace(self.settings, token=make_token())
            self.station.viser_port = viser_port
            self.station.start()
        except BaseException:
            self._cleanup()
            raise
        self.app = create_app(station=self.station, settings=self.settings, on_startup=self._announce)
        self._asgi = self.app
        if upstream_port is not None and viser_port is not None:
            gate_settings = dataclasses.replace(
                self.settings,
                host=viser_host,
                port=viser_port,
                token=self.settings.token if token_needed(viser_host) else None,
            )
            self._asgi = ByPort(self.app, {viser_port: viser_gate(upstream_port, gate_settings)})
        self._ready = threading.Event()
        # Everything made so far (modules, dialect classes, numpy, FastAPI, viser) lives as long as the
        # process: keep it out of the cyclic collector's full passes, which otherwise pause every thread
        # for tens of milliseconds in the middle of a flight.
        gc.collect()
        gc.freeze()

    @property
    def url(self) -> str:
        return self.settings.url()

    @property
    def token(self) -> str | None:
        return self.settings.token

    def _bind_viser_port(self) -> int:
        """The 3D view's public socket: the HTTP port + 1, or the next free one, or any."""
        for port in [p for p in range(self.port + 1, self.port + 21) if p <= 65535] + [0]:
            try:
                self._viser_sock = bind_http_socket(self.viser_host, port)
            except OSError:
                continue
            return int(self._viser_sock.getsockname()[1])
        raise OSError(f"cannot listen on {self.viser_host} for the 3D view")

    def _start_viser(self, config: StationConfig) -> int:
        """viser on a loopback port of its own (the gate relays it); returns that port."""
        import viser

        with contextlib.redirect_stdout(sys.stderr):  # viser's banner would come before our URL line
            self.viser_server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
        from web.scene import RocketScene

        try:
            self.scene = RocketScene(self.viser_server, rocket_axis_b=config.rocket_axis_b or (1.0, 0.0, 0.0))
        except Exception as exc:  # the dashboard and the API still work without the 3D scene
            print(f"apogee: warning: 3D scene not available: {type(exc).__name__}: {exc}", file=sys.stderr)
        else:
            self.station.attach_scene(self.scene)
        return int(self.viser_server.get_port())

    def _announce(self) -> None:
        print(self.url, file=self._out, flush=True)
        if self.settings.viser_port is not None:
            print(
                f"3D view (viser): http://{self.viser_host}:{self.settings.viser_port}/",
                file=self._out,
                flush=True,
            )
        if self.settings.token:
            print(
                f"control token: {self.settings.token}  (bound to {self.host}: control and upload need it; "
                f"open {self.url}?token={self.settings.token})",
                file=self._out,
                flush=True,
            )
        self._ready.set()

    def _uvicorn(self) -> uvicorn.Server:
        config = uvicorn.Config(
            self._asgi,
            log_level="warning",
            access_log=False,
            lifespan="on",
            timeout_graceful_shutdown=2,
        )
        self._server = uvicorn.Server(config)
        return self._server

    def _sockets(self) -> list[socket.socket]:
        return [self._sock] + ([self._viser_sock] if self._viser_sock is not None else [])

    # -- foreground (the CLI) ------------------------------------------------------------------
    def run(self) -> int:
        """Serve until Ctrl-C or SIGTERM, then shut everything down (recording closed). Returns 0."""

        def terminate(signum, frame):
            raise _Terminated()

        previous = signal.signal(signal.SIGTERM, terminate)
        try:
            self._uvicorn().run(sockets=self._sockets())
        except (KeyboardInterrupt, _Terminated):
            pass
        finally:
            signal.signal(signal.SIGTERM, previous)
            self._cleanup()
        return 0

    # -- background (tests, benchmarks) ----------------------------------------------------------
    def start_background(self, timeout_s: float = 30.0) -> StationServer:
        server = self._uvicorn()
        self._thread = threading.Thread(
            target=server.run, kwargs={"sockets": self._sockets()}, name="uvicorn", daemon=True
        )
        self._thread.start()
        if not self._ready.wait(timeout_s):
            self.stop()
            raise RuntimeError(f"the HTTP server did not start within {timeout_s} s")
        deadline = time.monotonic() + timeout_s
        while not server.started and time.monotonic() < deadline:
            time.sleep(0.01)
        return self

    def stop(self) -> None:
        if self._server is not None:
            self._server.should_exit = True
        if self._thread is not None:
            self._thread.join(10.0)
        self._cleanup()

    def __enter__(self) -> StationServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _cleanup(self) -> None:
        if self._stopped:
            return
        self._stopped = True
        self.station.stop()
        if self.scene is not None:
            with contextlib.suppress(Exception):
                self.scene.close()
        if self.viser_server is not None:
            with contextlib.suppress(Exception), contextlib.redirect_stdout(sys.stderr):
                self.viser_server.stop()
        for sock in self._sockets():
            with contextlib.suppress(OSError):
                sock.close()
