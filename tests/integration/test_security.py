"""No web page may drive the station (issue 14, item 6): a real server on loopback, real HTTP.

Before the checks: a cross-site ``POST /api/calibration/reset`` → 200, a cross-site multipart
upload → 201, ``Host: evil.example`` (DNS rebinding) ``POST /api/sources`` → 201, and the
websocket compared the Origin with the attacker's own Host and let it in.
"""

from __future__ import annotations

import httpx
import pytest
from mavtools import pad_stream, write_tlog
from stationkit import TOY, FrameReader, running_station, ws_url
from websockets.exceptions import InvalidStatus

from server.security import allowed_host_names, host_allowed
from server.settings import Settings
from server.station import StationConfig

EVIL = "http://evil.example"


def config(tmp_path) -> StationConfig:
    return StationConfig(
        sources=("udpin:127.0.0.1:0",), flights_dir=tmp_path / "flights", estimator_factory=TOY
    )


@pytest.fixture
def station(tmp_path):
    with running_station(config(tmp_path)) as gs:
        yield gs


def test_a_page_on_another_site_cannot_control_the_station(station, tmp_path) -> None:
    url = station.url
    r = httpx.post(url + "api/calibration/reset", headers={"Origin": EVIL})
    assert r.status_code == 403 and "another site" in r.json()["detail"]
    good = tmp_path / "good.tlog"
    write_tlog(good, pad_stream(0.2))
    r = httpx.post(
        url + "api/flights", files={"file": ("x.tlog", good.read_bytes())}, headers={"Origin": EVIL}
    )
    assert r.status_code == 403
    r = httpx.post(url + "api/calibration/reset", headers={"Origin": "null"})  # sandboxed frame, file://
    assert r.status_code == 403
    own = f"http://127.0.0.1:{station.port}"
    assert httpx.post(url + "api/calibration/reset", headers={"Origin": own}).status_code == 200
    assert httpx.post(url + "api/calibration/reset").status_code == 200, "no Origin: curl, scripts"
    assert httpx.get(url + "api/status", headers={"Origin": EVIL}).status_code == 200, (
        "reading is not control"
    )


def test_a_rebound_name_is_refused_everywhere(station) -> None:
    evil_host = {"Host": f"evil.example:{station.port}"}
    r = httpx.post(station.url + "api/sources", json={"conn": "udpin:127.0.0.1:0"}, headers=evil_host)
    assert r.status_code == 403 and "not a name of this ground station" in r.json()["detail"]
    assert httpx.get(station.url + "api/status", headers=evil_host).status_code == 403
    assert len(station.station.sources) == 1, "nothing was opened"
    with pytest.raises(InvalidStatus):
        FrameReader(
            ws_url(station), origin=f"http://evil.example:{station.port}", additional_headers=evil_host
        )
    for host in (f"localhost:{station.port}", f"127.0.0.1:{station.port}", f"app.localhost:{station.port}"):
        assert httpx.get(station.url + "api/status", headers={"Host": host}).status_code == 200, host
    ok = FrameReader(ws_url(station), origin=f"http://127.0.0.1:{station.port}")
    ok.close()


def test_the_host_allow_list() -> None:
    names = allowed_host_names(Settings(host="127.0.0.1", allowed_hosts=("GroundStation.local",)))
    assert host_allowed("groundstation.local:8000", names) and host_allowed("[::1]:8000", names)
    assert host_allowed("192.168.1.20:8000", names), "an IP literal cannot be rebound"
    assert host_allowed(None, names), "no Host: not a browser"
    assert not host_allowed("evil.example:8000", names) and not host_allowed("localhost.evil.example", names)


def test_off_loopback_downloads_and_every_control_need_the_token(tmp_path) -> None:
    with running_station(config(tmp_path), host="0.0.0.0") as gs:
        url, token = f"http://127.0.0.1:{gs.port}", gs.token
        good = tmp_path / "good.tlog"
        write_tlog(good, pad_stream(0.2))
        auth = {"X-Apogee-Token": token}
        row = httpx.post(
            url + "/api/flights", files={"file": ("g.tlog", good.read_bytes())}, headers=auth
        ).json()
        tlog = url + row["urls"]["tlog"]
        r = httpx.get(tlog)
        assert r.status_code == 401 and "token" in r.json()["detail"]
        assert httpx.get(tlog, headers=auth).content == good.read_bytes()
        assert httpx.get(tlog + f"?token={token}").status_code == 200
        assert httpx.post(url + "/api/calibration/reset").status_code == 401
        assert httpx.post(url + "/api/calibration/reset", headers=auth).status_code == 200
        assert httpx.get(url + "/api/flights").status_code == 200, "the list stays open"
