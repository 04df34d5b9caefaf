"""Settings of one running ground station, and the pieces of its security policy.

Security by default: the server binds 127.0.0.1. Bound to any other address it is reachable
from the network, so control (sources, replay, calibration), uploads and downloads then need a
token, made at start-up and printed beside the URL; reading telemetry stays open. On every bind,
requests must name the station in their Host header (DNS rebinding) and a browser's Origin must
be the page's own for anything that changes state and for the websocket. ``server.security``
applies it; server/README.md, "Security", states it.
"""

from __future__ import annotations

import hmac
import ipaddress
import secrets
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import urlsplit

STATIC_DIR = Path(__file__).resolve().parents[1] / "web" / "static"
TOKEN_HEADER = "X-Apogee-Token"


def is_loopback_host(host: str) -> bool:
    """True for ``localhost`` and loopback addresses (127.0.0.0/8, ::1); False for 0.0.0.0 / :: / others."""
    name = host.strip().strip("[]").lower()
    if name == "localhost":
        return True
    try:
        return ipaddress.ip_address(name).is_loopback
    except ValueError:
        return False  # a host name: may resolve anywhere


def token_needed(host: str) -> bool:
    """The policy: control and upload need a token exactly when bound beyond loopback."""
    return not is_loopback_host(host)


def check_tile_url(url: str) -> str:
    """A map tile URL template: http(s) with ``{z}``, ``{x}``, ``{y}``; ValueError naming what is missing."""
    missing = [p for p in ("{z}", "{x}", "{y}") if p not in url]
    if urlsplit(url).scheme not in ("http", "https") or missing:
        raise ValueError(
            f"--map-tiles {url!r}: needs an http(s) URL with {{z}}, {{x}} and {{y}}"
            + (f" (missing {' '.join(missing)})" if missing else "")
        )
    return url


def make_token() -> str:
    return secrets.token_urlsafe(18)


def token_ok(expected: str | None, *, header: str | None, bearer: str | None, query: str | None) -> bool:
    """Whether a request carries the token (``X-Apogee-Token``, ``Authorization: Bearer`` or ``?token=``)."""
    if expected is None:
        return True
    for given in (header, bearer, query):
        if given and hmac.compare_digest(given.encode(), expected.encode()):
            return True
    return False


def origin_allowed(origin: str | None, host_header: str | None, extra: tuple[str, ...] = ()) -> bool:
    """Websocket Origin check: no Origin (not a browser), the page's own host:port, or listed extras."""
    if origin is None:
        return True
    if origin in extra:
        return True
    parts = urlsplit(origin)
    if parts.scheme not in ("http", "https") or not parts.netloc or host_header is None:
        return False
    return parts.netloc.lower() == host_header.strip().lower()


@dataclass(frozen=True, slots=True)
class Settings:
    """What the HTTP app needs to know about how it is served."""

    host: str = "127.0.0.1"
    port: int = 8000
    token: str | None = None
    """Control/upload token; None = not required (loopback)."""
    upload_limit_bytes: int = 256 * 1024 * 1024
    ws_max_rate_hz: float = 60.0
    ws_send_timeout_s: float = 2.0
    viser_port: int | None = None
    static_dir: Path = STATIC_DIR
    allowed_origins: tuple[str, ...] = ()
    exports_dir: Path | None = None
    """Where estimates CSV / KML downloads are cached (default: <flights>/exports)."""
    allowed_hosts: tuple[str, ...] = ()
    """Names besides loopback, IP literals and the bound host that the page may be reached by
    (``--allow-host``): a Host header naming anything else is refused."""
    source_hosts: tuple[str, ...] = ()
    """Hosts ``tcp:``/``udpout:`` sources added from the API may reach, besides those of the
    ``--source`` strings (``--allow-source-host``)."""
    serial_devices: tuple[str, ...] = ()
    """Devices ``POST /api/sources`` may open besides the serial ports found (``--allow-serial``:
    a pseudo-terminal of ``socat`` or of a radio simulator), listed by ``GET /api/serial/ports``."""
    max_sources: int = 8
    """Live sources at most; the API adds no more (each is a thread and a socket)."""
    map_tiles: str | None = None
    """A map tile URL template (``https://tile.example/{z}/{x}/{y}.png``, ``--map-tiles``) the
    page's recovery map draws under the track; None (the default): no tiles, nothing fetched."""
    extra: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not 0 <= self.port <= 65535:
            raise ValueError(f"port {self.port} out of range 0-65535")
        if self.upload_limit_bytes <= 0:
            raise ValueError(f"upload limit {self.upload_limit_bytes} bytes must be positive")
        if self.max_sources < 1:
            raise ValueError(f"max_sources {self.max_sources} must be at least 1")
        if self.map_tiles is not None:
            check_tile_url(self.map_tiles)

    @property
    def token_required(self) -> bool:
        return self.token is not None

    @staticmethod
    def for_bind(host: str, port: int, **kwargs) -> Settings:
        """Settings for binding ``host``: a fresh token when that is beyond loopback."""
        token = make_token() if token_needed(host) else None
        return Settings(host=host, port=port, token=token, **kwargs)

    def url(self, port: int | None = None) -> str:
        host = self.host if ":" not in self.host else f"[{self.host}]"
        return f"http://{host}:{self.port if port is None else port}/"
