"""Who may drive the station: the HTTP checks (Host, Origin, token) and the sources the API may open.

Threats, each reproduced against the station before this module (issue 14; server/README.md,
"Security", states the policy):

* a web page on another site posting to the station through a visitor's browser (cross-site
  request: a form or ``fetch`` with ``mode: "no-cors"`` needs no CORS permission to *send*);
* DNS rebinding: the attacker's name resolves to 127.0.0.1, so the browser treats the station as
  the attacker's own origin — only the ``Host`` header still tells;
* ``POST /api/sources`` as a way to open local files, terminals, or connections anywhere.

The HTTP checks run as one ASGI middleware (:class:`RequestGuard`) in front of every route and
the websocket, so a route added later is covered without remembering to ask.
"""

from __future__ import annotations

import ipaddress
import os
import re
import socket
import sys
import threading
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import parse_qs

from starlette.responses import JSONResponse
from starlette.types import ASGIApp, Receive, Scope, Send

from server.api.deps import TOKEN_COOKIE
from server.serial_ports import same_device
from server.settings import TOKEN_HEADER, Settings, is_loopback_host, origin_allowed, token_ok
from server.sources import SourceSpec, parse_conn

_SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
_DOWNLOAD = re.compile(r"^/api/flights/[^/]+/(tlog|csv|kml)$")
_WILDCARDS = frozenset({"0.0.0.0", "::", ""})
_TTY_CLASS = Path("/sys/class/tty")

SOURCE_REFUSED = (
    "source refused: from the API this station opens only serial ports (GET /api/serial/ports), "
    "connections to the hosts given at start (--source, --allow-source-host), listeners "
    "on its own address, and at most {max} sources"
)
"""The one text of every refusal of a host, a listener, a file or one source too many."""
NOT_A_SERIAL_PORT = (
    "'{path}' is not a serial port this station may open: connect to one of GET /api/serial/ports "
    "(a serial device with a driver: USB radios, UARTs), or start the station with --allow-serial "
    "PATH for another device such as a pseudo-terminal"
)
"""The one text of every serial path refused (only the path given is echoed): it never says
whether a path exists or what it is."""


def _bare_host(host_header: str) -> str:
    """The name in a Host header without its port: ``[::1]:80`` → ``::1``, ``a.b:80`` → ``a.b``."""
    text = host_header.strip().lower()
    if text.startswith("["):
        return text[1 : text.find("]")] if "]" in text else text
    return text.rsplit(":", 1)[0] if text.count(":") == 1 else text


def _is_ip_literal(name: str) -> bool:
    try:
        ipaddress.ip_address(name)
        return True
    except ValueError:
        return False


def allowed_host_names(settings: Settings) -> frozenset[str]:
    """Names the station may be reached by (besides any IP literal and ``*.localhost``).

    The configured host, ``--allow-host`` names and, bound to every interface, this machine's
    own names. A name resolving to the station that is none of these is DNS rebinding.
    """
    names = {"localhost", _bare_host(settings.host), *(h.strip().lower() for h in settings.allowed_hosts)}
    if settings.host.strip("[]") in _WILDCARDS:
        names |= {socket.gethostname().lower(), socket.getfqdn().lower()}
    return frozenset(n for n in names if n)


def host_allowed(host_header: str | None, names: frozenset[str]) -> bool:
    """Host check: no Host (not a browser), an IP literal, ``localhost``/``*.localhost``, or ``names``.

    An IP literal cannot be rebound (rebinding needs a name the attacker controls), and RFC 6761
    reserves ``.localhost`` for loopback.
    """
    if host_header is None:
        return True
    name = _bare_host(host_header)
    return name in names or name.endswith(".localhost") or _is_ip_literal(name)


def has_token(settings: Settings, headers: dict[str, str], query: str) -> bool:
    """Whether a request carries the token: header, ``Authorization: Bearer``, cookie or ``?token=``."""
    auth = headers.get("authorization", "")
    bearer = auth[7:].strip() if auth.lower().startswith("bearer ") else None
    given = headers.get(TOKEN_HEADER.lower()) or _cookie(headers.get("cookie", ""), TOKEN_COOKIE)
    token = parse_qs(query).get("token", [None])[0]
    return token_ok(settings.token, header=given, bearer=bearer, query=token)


def _cookie(header: str, name: str) -> str | None:
    for part in header.split(";"):
        key, _, value = part.strip().partition("=")
        if key == name:
            return value
    return None


def refusal(
    scope_type: str,
    method: str,
    path: str,
    headers: dict[str, str],
    query: str,
    *,
    settings: Settings,
    names: frozenset[str],
    websocket_token: bool = False,
) -> tuple[int, str] | None:
    """Why a request must be refused as (HTTP status, one line), or None to let it through.

    Implements the policy of server/README.md, "Security": Host allow-list on every request;
    Origin (when sent) must be the page's own on every state-changing request and on the
    websocket; off loopback the token on every state-changing request and every download, and on
    the websocket when ``websocket_token`` (the 3D view's, which carries controls: server/viser_gate.py).
    """
    host = headers.get("host")
    if not host_allowed(host, names):
        return 403, f"Host '{host}' is not a name of this ground station (start it with --allow-host NAME)"
    websocket = scope_type == "websocket"
    changes_state = websocket or method not in _SAFE_METHODS
    origin = headers.get("origin")
    if changes_state and not origin_allowed(origin, host, settings.allowed_origins):
        return 403, f"Origin '{origin}' is another site: only this station's own page may control it"
    if settings.token is not None and (websocket_token or not websocket):
        needs_token = (
            (websocket and websocket_token)
            or (changes_state and path.startswith("/api/"))
            or _DOWNLOAD.match(path) is not None
        )
        if needs_token and not has_token(settings, headers, query):
            return 401, (
                f"this server is bound to {settings.host}: control and downloads need the token printed "
                f"at start-up (header {TOKEN_HEADER}, 'Authorization: Bearer', or ?token=)"
            )
    return None


class RequestGuard:
    """ASGI middleware applying :func:`refusal` to every HTTP request and websocket handshake."""

    def __init__(self, app: ASGIApp, *, settings: Settings, websocket_token: bool = False) -> None:
        self.app = app
        self.settings = settings
        self.names = allowed_host_names(settings)
        self.websocket_token = websocket_token

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope["headers"]}
        verdict = refusal(
            scope["type"],
            scope.get("method", "GET"),
            scope["path"],
            headers,
            scope.get("query_string", b"").decode("latin-1"),
            settings=self.settings,
            names=self.names,
            websocket_token=self.websocket_token,
        )
        if verdict is None:
            await self.app(scope, receive, send)
        elif scope["type"] == "websocket":
            await receive()  # websocket.connect; closing before accept answers the handshake with 403
            await send({"type": "websocket.close", "code": 1008, "reason": verdict[1][:120]})
        else:
            await JSONResponse({"detail": verdict[1]}, status_code=verdict[0])(scope, receive, send)


def install_security(app, settings: Settings, configured_sources: tuple[str, ...]) -> None:
    """The station's request checks and its source policy, put in front of ``app``."""
    app.add_middleware(RequestGuard, settings=settings)
    app.state.source_policy = SourcePolicy.at_start(configured_sources, settings=settings)


# -- sources the API may open --------------------------------------------------------------------


class SourceRefused(ValueError):
    """A connection string the API will not open (always :data:`SOURCE_REFUSED`)."""


class NotASerialPort(ValueError):
    """A serial connection string whose path is no serial port the API may open (422,
    :data:`NOT_A_SERIAL_PORT`)."""


def is_serial_port(path: str) -> str | None:
    """The device node ``path`` resolves to when it is a real serial port, else None.

    A real serial port is a tty whose driver is a serial device: ``/sys/class/tty/NAME/device``
    exists (USB adapters, UARTs). Pseudo-terminals (``/dev/pts/N``: someone's shell), virtual
    consoles and ``/dev/tty`` have no device link; paths outside ``/dev`` are not looked at.
    Nothing is opened.
    """
    real = os.path.realpath(path)
    name = real.removeprefix("/dev/")
    if name == real or not name or "/" in name:
        return None
    return real if (_TTY_CLASS / name / "device").exists() else None


def api_serial_device(path: str, allowed: frozenset[str]) -> str | None:
    """The device to open for a serial path from the API, or None: a serial port with a driver
    (Linux: :func:`is_serial_port`), one of the ports pyserial lists (macOS, Windows), or one the
    operator named with ``--allow-serial`` (``allowed``, compared as :func:`same_device`).
    Nothing is opened."""
    if sys.platform.startswith("linux"):
        device = is_serial_port(path)
        if device is not None:
            return device
    wanted = same_device(path)
    if wanted in allowed:
        return wanted
    if not sys.platform.startswith("linux"):
        from serial.tools import list_ports

        listed = {same_device(info.device): info.device for info in list_ports.comports()}
        if wanted in listed:
            return listed[wanted] if os.name != "posix" else wanted
    return None


@dataclass(slots=True)
class SourcePolicy:
    """What ``POST /api/sources`` may open, fixed from the command line at start.

    Args:
        bind_host: the HTTP server's address; listeners may not be reachable more widely.
        remote_hosts: hosts ``tcp:``/``udpout:`` may reach — the hosts of the ``--source``
            strings and ``--allow-source-host`` (names as given, compared as text: a name
            from the API is never looked up).
        listen_hosts: addresses of the ``udpin:``/``tcpin:`` sources given at start.
        max_sources: live sources at most (those from the command line count).
    """

    bind_host: str
    remote_hosts: frozenset[str]
    listen_hosts: frozenset[str]
    max_sources: int = 8
    serial_allowed: frozenset[str] = frozenset()
    """Devices besides the serial ports found that the API may open (``--allow-serial``, as
    :func:`~server.serial_ports.same_device`)."""
    lock: threading.Lock = field(default_factory=threading.Lock)
    """Held from the check to the open: two requests cannot both take the last place."""

    @staticmethod
    def at_start(conns: tuple[str, ...], *, settings: Settings) -> SourcePolicy:
        specs = [parse_conn(c) for c in conns]
        remote = {s.host for s in specs if s.kind in ("tcp", "udpout")} | set(settings.source_hosts)
        listen = {s.host for s in specs if s.kind in ("udpin", "tcpin")}
        return SourcePolicy(
            bind_host=settings.host.strip("[]"),
            remote_hosts=frozenset(_normal(h) for h in remote),
            listen_hosts=frozenset(_normal(h) for h in listen),
            max_sources=settings.max_sources,
            serial_allowed=frozenset(same_device(p) for p in settings.serial_devices),
        )

    def check(self, conn: str, *, open_sources: int) -> str:
        """The connection string to open for ``conn`` (serial: the resolved device); SourceRefused,
        or NotASerialPort for a serial path that is none the API may open.

        ValueError (not refused) for a string that is not a connection string at all.
        """
        spec = parse_conn(conn)
        refused = SourceRefused(SOURCE_REFUSED.format(max=self.max_sources))
        if open_sources >= self.max_sources:
            raise refused
        if spec.kind == "serial" and api_serial_device(spec.path, self.serial_allowed) is None:
            raise NotASerialPort(NOT_A_SERIAL_PORT.format(path=spec.path))
        allowed = self._allowed(spec)
        if allowed is None:
            raise refused
        return allowed

    def _allowed(self, spec: SourceSpec) -> str | None:
        host = _normal(spec.host)
        if spec.kind == "serial":
            device = api_serial_device(spec.path, self.serial_allowed)
            return None if device is None else f"{device},{spec.baud}"
        if spec.kind in ("tcp", "udpout"):
            return spec.conn if host in self.remote_hosts else None
        if spec.kind in ("udpin", "tcpin"):
            bind = _normal(self.bind_host)
            narrow = host in self.listen_hosts or host == bind or is_loopback_host(host) or bind in _WILDCARDS
            return spec.conn if narrow else None
        return None  # .tlog and anything else naming a file


def _normal(host: str) -> str:
    return host.strip().strip("[]").lower()
