"""Connecting the radio: a real pseudo-terminal pair stands for the USB radio.

The test writes real pymavlink packets into the pty's master end, as a ground radio's USB-serial
chip would hand over what it hears; the station reads the other end through pyserial, added from
the API (``POST /api/sources``) after ``GET /api/serial/ports`` listed it. pyserial's port list
holds no pseudo-terminal (it lists devices with a serial driver), so the station is started with
``--allow-serial PATH`` (``Settings.serial_devices``), as an operator would for socat's.
"""

from __future__ import annotations

import contextlib
import os
import sys
from pathlib import Path

import httpx
import pytest
from mavtools import PacketMaker, PtyRadio
from stationkit import TOY, FrameReader, running_station, wait_until, ws_url

from server.station import StationConfig


@pytest.fixture
def radio():
    r = PtyRadio().start()
    yield r
    r.stop()


def live_station(tmp_path, **settings):
    config = StationConfig(flights_dir=tmp_path / "flights", estimator_factory=TOY)
    return running_station(config, **settings)


def test_the_page_lists_the_allowed_pty_connects_it_and_states_come(tmp_path, radio) -> None:
    with live_station(tmp_path, serial_devices=(radio.path,)) as gs:
        c = httpx.Client(base_url=gs.url)
        assert c.get("/api/sources").json()["sources"] == [], "a live station may start with no source"
        # The page is origin-keyed: Chromium renders it apart from the 3D view's iframe (web/README.md).
        assert c.get("/").headers["origin-agent-cluster"] == "?1"
        listed = c.get("/api/serial/ports").json()
        assert listed["default_baud"] == 57600 and 57600 in listed["baud_rates"]
        pty = [p for p in listed["ports"] if p["device"] == radio.path]
        assert pty and pty[0]["kind"] == "allowed", listed["ports"]
        reader = FrameReader(ws_url(gs))
        r = c.post("/api/sources", json={"conn": f"{radio.path},57600"})
        assert r.status_code == 201, r.text
        frame = reader.wait_for(lambda f: f["type"] == "state" and f["altitude_m"] > 1.0, timeout_s=20)
        assert frame["vertical_speed_mps"] > 0, "the toy estimator integrated the radio's boost"
        wait_until(lambda: c.get("/api/status").json()["sources"][0]["packets"] > 50, what="50 packets")
        status = c.get("/api/status").json()
        src = status["sources"][0]
        assert (src["kind"], src["connected"], src["bad_crc"]) == ("serial", True, 0), src
        assert status["vehicle"]["system_id"] == 7
        reader.close()
        assert c.delete(f"/api/sources/{src['id']}").status_code == 204
        assert c.get("/api/sources").json()["sources"] == []
        flights = c.get("/api/flights").json()["flights"]
        assert [f["source"] for f in flights] == [f"{radio.path},57600"], "the recording names its radio"


def test_the_port_list_is_the_machines_serial_devices(tmp_path) -> None:
    """What pyserial lists here are the ttys with a serial driver (the same test the API applies
    before it opens one); each is openable from the API, and nothing else on the list."""
    from server.security import is_serial_port

    with live_station(tmp_path) as gs:
        ports = httpx.get(gs.url + "api/serial/ports").json()["ports"]
    devices = {p["device"] for p in ports}
    if sys.platform.startswith("linux"):
        assert all(is_serial_port(d) == os.path.realpath(d) for d in devices), ports
        usb = {f"/dev/{p.parent.name}" for p in Path("/sys/class/tty").glob("tty*/device")}
        usb = {d for d in usb if d.startswith(("/dev/ttyUSB", "/dev/ttyACM"))}
        assert usb <= devices, f"every USB serial adapter is listed: {usb - devices}"
    for p in ports:
        assert p["kind"] in ("radio", "flight_controller", "usb_serial", "serial") and p["label"]


def test_a_path_where_a_port_was_expected_is_a_clear_422(tmp_path, radio) -> None:
    before = os.path.getsize("/etc/passwd")
    with live_station(tmp_path) as gs:  # the pty not allowed this time
        for conn in (f"{radio.path},57600", "/dev/../etc/passwd,57600", "serial:/tmp,9600"):
            r = httpx.post(gs.url + "api/sources", json={"conn": conn})
            assert r.status_code == 422, (conn, r.text)
            assert "is not a serial port this station may open" in r.json()["detail"]
            assert "GET /api/serial/ports" in r.json()["detail"] and "--allow-serial" in r.json()["detail"]
        r = httpx.post(
            gs.url + "api/sources",
            json={"conn": f"{radio.path},57600"},
            headers={"Origin": "http://evil.example"},
        )
        assert r.status_code == 403, "the Origin rule comes first"
        assert httpx.get(gs.url + "api/sources").json()["sources"] == []
    assert os.path.getsize("/etc/passwd") == before


def test_the_token_rule_applies_to_connecting_a_radio(tmp_path, radio) -> None:
    with live_station(tmp_path, host="0.0.0.0", serial_devices=(radio.path,)) as gs:
        url = f"http://127.0.0.1:{gs.port}/api/sources"
        assert httpx.post(url, json={"conn": f"{radio.path},57600"}).status_code == 401
        assert httpx.get(f"http://127.0.0.1:{gs.port}/api/serial/ports").status_code == 200, (
            "reading stays open"
        )
        r = httpx.post(
            url, json={"conn": f"{radio.path},57600"}, headers={"X-Apogee-Token": gs.settings.token}
        )
        assert r.status_code == 201, r.text


def test_a_radio_unplugged_and_back_is_reopened(tmp_path) -> None:
    """The source closes the port when reads fail, says why, and opens it again when it is back
    (a pty whose master end closes reads as a hang-up, as an unplugged USB adapter does)."""
    from server.sources import open_source, parse_conn

    got: list = []
    master, slave = os.openpty()
    path = os.ttyname(slave)
    src = open_source(parse_conn(f"{path},57600"), source_id=1, sink=lambda ps: got.extend(ps) or True)
    try:
        maker = PacketMaker()
        os.write(master, maker.heartbeat())
        wait_until(lambda: len(got) == 1, what="the first packet")
        os.close(master)
        os.close(slave)
        wait_until(lambda: not src.connected and src.last_error, what="the hang-up seen")
        master, slave = os.openpty()
        if os.ttyname(slave) != path:
            pytest.skip("the kernel gave the new pty another number")
        wait_until(lambda: src.connected, timeout_s=5, what="the port opened again")
        os.write(master, maker.heartbeat())
        wait_until(lambda: len(got) == 2, what="a packet after the reconnection")
    finally:
        src.stop()
        for fd in (master, slave):
            with contextlib.suppress(OSError):
                os.close(fd)
