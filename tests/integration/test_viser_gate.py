"""The 3D view behind the station's policy (issue 14 item 12): viser listens on loopback only, and
its public port is server/viser_gate.py — Host allow-list, Origin on the websocket, and off loopback
the token on the websocket (viser's carries its GUI's controls). Real sockets on loopback, viser's
real server and its own websocket protocol."""

from __future__ import annotations

import http.client
import time

import pytest
import viser
from stationkit import running_station
from test_station_defences import listening_addresses
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from server.station import StationConfig

SUBPROTOCOL = f"viser-v{viser.__version__}"


def get(port: int, path: str = "/", headers: dict | None = None) -> tuple[int, bytes, dict]:
    c = http.client.HTTPConnection("127.0.0.1", port, timeout=20)
    c.request("GET", path, headers={"Accept-Encoding": "identity", **(headers or {})})
    r = c.getresponse()
    body = r.read()
    c.close()
    return r.status, body, {k.lower(): v for k, v in r.getheaders()}


def viser_messages(
    port: int, *, query: str = "", origin: str | None = None, headers: dict | None = None
) -> int:
    """Open the 3D view's websocket as viser's client does; the number of messages in 3 s."""
    origin = origin or f"http://127.0.0.1:{port}"
    with connect(
        f"ws://127.0.0.1:{port}/{query}",
        subprotocols=[SUBPROTOCOL],
        origin=origin,
        additional_headers=headers or {},
        open_timeout=10,
        max_size=2**26,
    ) as ws:
        assert ws.subprotocol == SUBPROTOCOL
        n = 0
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline:
            try:
                ws.recv(timeout=0.5)
            except TimeoutError:
                continue
            n += 1
        return n


def refused(port: int, **kwargs) -> int:
    with pytest.raises(InvalidStatus) as caught:
        viser_messages(port, **kwargs)
    return caught.value.response.status_code


@pytest.fixture
def config(tmp_path):
    return StationConfig(sources=("udpin:127.0.0.1:0",), flights_dir=tmp_path / "flights")


def test_the_3d_view_is_relayed_from_a_loopback_viser_behind_host_and_origin_checks(config) -> None:
    with running_station(config, viser=True) as gs:
        public, upstream = gs.settings.viser_port, gs.viser_server.get_port()
        assert public != upstream
        assert listening_addresses(upstream) == {"127.0.0.1"} and listening_addresses(public) == {"127.0.0.1"}
        status, body, headers = get(public)
        assert status == 200 and headers["content-type"].startswith("text/html")
        assert body == get(upstream)[1], "viser's client, byte for byte"
        assert get(public, headers={"Host": "evil.example"})[0] == 403, "DNS rebinding"
        assert viser_messages(public) > 0, "the scene arrives through the gate"
        assert refused(public, origin="http://evil.example") == 403, "another site's page"
        assert refused(public, headers={"Host": f"evil.example:{public}"}) == 403
        # The station's own page and API are still on the main port, untouched.
        assert get(gs.port, "/api/status")[0] == 200


def test_the_3d_view_off_loopback_needs_the_token_on_its_websocket(config) -> None:
    with running_station(config, host="0.0.0.0", viser=True, viser_host="0.0.0.0") as gs:
        public, upstream = gs.settings.viser_port, gs.viser_server.get_port()
        assert listening_addresses(public) == {"0.0.0.0"}
        assert listening_addresses(upstream) == {"127.0.0.1"}, "viser itself stays on loopback"
        token = gs.token
        assert token
        assert get(public)[0] == 200, "viser's client (public code) needs no token"
        assert refused(public) == 403, "no token: refused (the websocket carries controls)"
        assert refused(public, query="?token=wrong") == 403
        assert viser_messages(public, query=f"?token={token}") > 0
        assert viser_messages(public, headers={"Cookie": f"apogee_token={token}"}) > 0, "the page's cookie"
        status, _, headers = get(public, f"/?token={token}")
        assert status == 200 and f"apogee_token={token}" in headers.get("set-cookie", "")


def test_a_3d_view_opened_beside_a_loopback_page_gets_a_token(config) -> None:
    with running_station(config, viser=True, viser_host="0.0.0.0") as gs:
        assert gs.token, "the 3D view off loopback: a token, printed, shared with the page"
        assert refused(gs.settings.viser_port) == 403
        assert viser_messages(gs.settings.viser_port, query=f"?token={gs.token}") > 0
