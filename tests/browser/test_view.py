"""`apogee view` in Chromium: a second Apogee following a station through a real Mosquitto shows the
same state as the station's own page, with its 3D view, and refuses control."""

from __future__ import annotations

import json
import time
import urllib.error
import urllib.request

import pytest
from browser_util import rocket_pixel_count, simulated_tlog, start_station, viser_frame, wait_for
from mqtt_broker import Mosquitto, require_mosquitto
from test_dashboard import post, status, text

pytestmark = pytest.mark.browser

"""The simulated flight's time on the pad (browser_util.simulated_tlog)."""
SHOWN = ("#v-altitude", "#v-vspeed", "#v-tilt", "#phase")


@pytest.fixture(scope="module")
def station_and_view(tmp_path_factory):
    require_mosquitto()
    work = tmp_path_factory.mktemp("view")
    with Mosquitto(work / "broker") as broker:
        tlog = simulated_tlog(work)
        station = start_station(
            ["replay", str(tlog), "--flights", str(work / "flights"), "--mqtt", broker.url + "/club"]
            + ["--mqtt-station", "pad", "--mqtt-rate", "20"],
            cwd=work,
        )
        assert station is not None
        station.liftoff_s = json.loads((work / "truth.events.json").read_text())["liftoff_s"]
        view = start_station(["view", "--mqtt", broker.url + "/club"], cwd=work)
        assert view is not None
        try:
            yield station, view
        finally:
            view.stop()
            station.stop()


def open_dashboard(browser, station):
    """The page, once it has a state frame (the station's first replay may compile the estimator)."""
    page = browser.new_page()
    page.goto(station.url)
    try:
        wait_for(lambda: page.evaluate("window.apogee.stateFrames") > 0, timeout_s=120, what="a state frame")
    except AssertionError as exc:
        raise AssertionError(f"{exc}; {station.url} status: {status(station)}") from None
    return page


def test_view_shows_the_stations_state_and_its_3d_view(browser, station_and_view):
    station, view = station_and_view
    station_page = open_dashboard(browser, station)
    view_page = open_dashboard(browser, view)
    try:
        post(station, "/api/replay/seek", {"time_s": station.liftoff_s + 2.0})  # 2 s after liftoff
        post(station, "/api/replay/play")

        def in_flight() -> bool:  # the first states after a seek can be the pad's or the boost's first metres
            try:
                altitude = float(text(view_page, SHOWN[0]))
            except ValueError:
                return False
            return text(view_page, "#phase") in ("boost", "coast", "apogee") and altitude > 10

        wait_for(in_flight, timeout_s=60, what="the view in flight, above 10 m")
        post(station, "/api/replay/pause")

        def same() -> bool:
            a = [text(station_page, s) for s in SHOWN]
            b = [text(view_page, s) for s in SHOWN]
            return a == b and a

        shown = wait_for(same, timeout_s=15, what="the view to show what the station shows")
        time.sleep(1.0)
        assert [text(view_page, s) for s in SHOWN] == shown, "the view holds the paused state"
        here = view_page.evaluate("window.apogee.lastState")
        there = station_page.evaluate("window.apogee.lastState")
        assert here == there, "the view's newest state frame is the station's, field for field"
        assert float(shown[0]) > 10, f"in flight: altitude {shown[0]}"

        st = status(view)
        assert st["mode"] == "view" and st["mqtt"]["station"] == "pad" and st["mqtt"]["vehicle"] == "1-1"
        assert text(view_page, "#mode") == "view"
        frame = viser_frame(view_page)

        def rocket_drawn() -> int:  # (the first frames may show a sliver of it while the camera moves)
            n = rocket_pixel_count(view_page.locator("#viser").screenshot(timeout=90_000))
            return n if n > 150 else 0

        count = wait_for(
            rocket_drawn,
            timeout_s=60,
            interval_s=0.3,
            what="the rocket in the view's 3D scene",
        )
        assert count > 150 and frame.locator("canvas").count() >= 1
        assert status(station)["mqtt"]["published"] > 0
    finally:
        station_page.close()
        view_page.close()


def test_view_refuses_control(station_and_view):
    _, view = station_and_view
    for path, body in (("/api/replay/pause", {}), ("/api/sources", {"conn": "udpin:127.0.0.1:0"})):
        req = urllib.request.Request(
            view.url.rstrip("/") + path,
            data=json.dumps(body).encode(),
            headers={"Content-Type": "application/json"},
            method="POST",
        )
        with pytest.raises(urllib.error.HTTPError) as err:
            urllib.request.urlopen(req, timeout=10)
        assert err.value.code == 409 and "read-only" in json.loads(err.value.read())["detail"]
