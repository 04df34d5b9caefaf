"""The launch crew's page (issue 16): the recovery panel on a phone, units and callouts, the flight summary.

Real headless Chromium against the real ``apogee replay`` of a simulated flight (the session's
station); the simulator's truth is the reference for the coordinates and the numbers.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import urllib.request
from pathlib import Path

import pytest
from browser_util import free_udp_port, start_live_station, start_station, viser_frame, wait_for

from replay.sim.rocket_config import load_preset
from replay.sim.simulate import ned_to_geodetic

pytestmark = pytest.mark.browser

MAVTOOLS = Path(__file__).resolve().parents[1] / "integration" / "mavtools.py"
FT_PER_M = 3.280839895
SPOKEN = """
window.__spoken = [];
if (window.speechSynthesis) {
  const speak = speechSynthesis.speak.bind(speechSynthesis);
  speechSynthesis.speak = (u) => { window.__spoken.push(u.text); return speak(u); };
}
"""
"""A page-side hook: what the page passes to the browser's speechSynthesis.speak, recorded."""


def api(station, path: str, body: dict | None = None, method: str | None = None):
    req = urllib.request.Request(
        station.url.rstrip("/") + path,
        data=None if body is None else json.dumps(body).encode(),
        headers={"Content-Type": "application/json"},
        method=method or ("GET" if body is None else "POST"),
    )
    with urllib.request.urlopen(req, timeout=60) as r:
        return json.loads(r.read() or b"null")


def truth_events(station) -> dict:
    return json.loads((station.tlog.parent / "truth.events.json").read_text())


def truth_landing_deg(station) -> tuple[float, float]:
    """Where the simulated rocket landed, in degrees (the preset's pad + the truth's landing offset)."""
    ev, launch = truth_events(station), load_preset("model").launch
    lat, lon, _ = ned_to_geodetic(
        [ev["landing_north_m"], ev["landing_east_m"], 0.0],
        launch.pad_lat_deg,
        launch.pad_lon_deg,
        launch.pad_alt_m,
    )
    return float(lat), float(lon)


def metres_between(a: tuple[float, float], b: tuple[float, float]) -> float:
    north = (a[0] - b[0]) * 111_200
    east = (a[1] - b[1]) * 111_200 * math.cos(math.radians(a[0]))
    return math.hypot(north, east)


def open_page(browser, station):
    page = browser.new_page()
    page.errors = []
    page.on("pageerror", lambda e: page.errors.append(str(e)))
    page.add_init_script(SPOKEN)
    page.goto(station.url)
    wait_for(
        lambda: page.evaluate("window.apogee && window.apogee.stateFrames > 0"), timeout_s=60, what="a state"
    )
    return page


def at_landing(station) -> float:
    """The replay paused at the end of the file, after the landing (the headless estimate's)."""
    landing = wait_for(
        lambda: api(station, "/api/replay")["events"].get("landing_s"), timeout_s=90, what="the landing event"
    )
    api(station, "/api/replay/pause", {})
    api(station, "/api/replay/seek", {"time_s": api(station, "/api/replay")["end_s"] - 0.5})
    return landing


def test_phone_shows_the_landing_point_first_with_nothing_over_it(launch_browser, station) -> None:
    # GIVEN a phone (390×844) that shares its location, 300 m north-east of the pad
    launch = load_preset("model").launch
    here = ned_to_geodetic([212.0, 212.0, 0.0], launch.pad_lat_deg, launch.pad_lon_deg, launch.pad_alt_m)
    ctx = launch_browser(
        width=390,
        height=844,
        geolocation={"latitude": float(here[0]), "longitude": float(here[1]), "accuracy": 5},
        permissions=["geolocation", "clipboard-read", "clipboard-write"],
    )
    landing_s = at_landing(station)
    page = open_page(ctx, station)
    # WHEN the page has the state after the landing
    wait_for(
        lambda: page.evaluate(
            f"(window.apogee.lastState || {{}}).time_s > {landing_s}"
            " && window.apogee.recovery && window.apogee.recovery.landing"
        ),
        timeout_s=60,
        what="a state after the landing with its landing point",
    )
    rec = page.evaluate("window.apogee.recovery")
    coord = page.locator("#rec-landing-coord")
    wait_for(lambda: coord.inner_text() != "–", what="the landing coordinates on the page")
    # THEN the landing point, in decimal degrees, is where the truth landed (within the GPS error)
    lat, lon = (float(v) for v in coord.inner_text().split(","))
    assert rec["landing"]["kind"] == "actual"
    assert (lat, lon) == pytest.approx((rec["landing"]["lat_deg"], rec["landing"]["lon_deg"]), abs=1e-6)
    assert metres_between((lat, lon), truth_landing_deg(station)) < 15.0, (
        lat,
        lon,
        truth_landing_deg(station),
    )
    assert page.locator("#rec-landing-geo").get_attribute("href") == f"geo:{lat:.6f},{lon:.6f}"
    assert "from the pad" in page.locator("#rec-landing-from").inner_text()
    # AND the recovery panel comes first, the coordinates in view and not covered by anything
    page.evaluate("window.scrollTo(0, 0)")
    boxes = {s: page.locator(s).bounding_box() for s in (".recovery", ".numbers", ".view3d")}
    assert boxes[".recovery"]["y"] < boxes[".numbers"]["y"] < boxes[".view3d"]["y"], boxes
    box = coord.bounding_box()
    assert box["y"] >= 0 and box["y"] + box["height"] <= 844 and box["x"] + box["width"] <= 390, box
    for fx, fy in ((0.1, 0.5), (0.5, 0.5), (0.9, 0.5)):
        on_top = page.evaluate(
            "([x, y]) => { const e = document.elementFromPoint(x, y); return e && e.id; }",
            [box["x"] + fx * box["width"], box["y"] + fy * box["height"]],
        )
        assert on_top == "rec-landing-coord", f"{on_top!r} covers the coordinates at {fx}"
    # AND copy puts exactly those coordinates on the clipboard
    page.locator("#rec-landing button.copy").click()
    wait_for(lambda: page.evaluate("window.apogee.copied"), what="the copy")
    assert page.evaluate("window.apogee.copied") == coord.inner_text()
    # AND the map draws the track, the landing point, a scale bar and north, without tiles
    wait_for(
        lambda: page.evaluate("window.apogee.map && window.apogee.map.marks.includes('landing')"),
        what="the map with its landing point",
    )
    mp = page.evaluate("window.apogee.map")
    assert not page.errors, page.errors
    assert {"pad", "landing"} <= set(mp["marks"]) and mp["trackPoints"] > 50 and mp["scale"].endswith(" m"), (
        mp
    )
    assert (
        page.locator("#rec-map polyline.track").count() == 1 and page.locator("#rec-map image").count() == 0
    )
    assert page.locator("#rec-map .north text").text_content() == "N"
    # AND with this phone's location: the distance and bearing from it
    page.locator("#btn-locate").click()
    wait_for(
        lambda: "from you" in page.locator("#rec-landing-from").inner_text(), what="distance from the phone"
    )
    east = rec["landing"]["east_m"] - 212.0
    north = rec["landing"]["north_m"] - 212.0
    want_m = math.hypot(north, east)
    said = page.locator("#rec-landing-from").inner_text().split("·")[1]
    got_m = float(said.split()[0])
    assert got_m == pytest.approx(want_m, rel=0.02, abs=2.0), (said, want_m)
    bearing = float(said.split(" at ")[1].split("°")[0])
    assert bearing == pytest.approx(math.degrees(math.atan2(east, north)) % 360, abs=2.0), said
    # AND the 3D view is full width, laid out wide enough for viser's desktop panel, minimized
    view = page.locator(".view3d").bounding_box()
    assert view["width"] >= 0.9 * 390 - 20, view
    assert page.evaluate("window.apogee.viserScale") < 1.0
    frame = viser_frame(page)
    wait_for(lambda: frame.get_by_text("Connected").count() > 0, timeout_s=30, what="viser's panel")
    controls = frame.get_by_text("Follow distance")  # one of the panel's controls (web/scene.py)
    assert controls.count() == 0 or not controls.first.is_visible(), "viser's panel is open over the view"


def test_unit_switch_changes_every_number_and_survives_a_reload(browser, station) -> None:
    at_landing(station)
    page = open_page(browser, station)
    wait_for(lambda: page.evaluate("!!window.apogee.summary"), timeout_s=90, what="the flight summary")
    state = page.evaluate("window.apogee.lastState")
    metres = float(page.locator("#v-maxalt").inner_text())
    assert metres == pytest.approx(state["max_altitude_m"], abs=0.06)
    # WHEN feet and mph are chosen
    page.select_option("#unit-length", "ft")
    page.select_option("#unit-speed", "mph")
    # THEN the numbers are in feet and mph, with their units
    wait_for(lambda: page.locator("#v-maxalt + small").inner_text() == "ft", what="the ft label")
    feet = float(page.locator("#v-maxalt").inner_text())
    assert feet == pytest.approx(state["max_altitude_m"] * FT_PER_M, abs=0.2), (feet, state["max_altitude_m"])
    assert page.locator("#v-vspeed + small").inner_text() == "mph"
    assert page.locator("#v-accel + small").inner_text() == "ft/s²"
    summary = page.evaluate("window.apogee.summary.data")
    row = page.locator("#summary-table tr[data-key='max-altitude'] td").inner_text()
    assert row.startswith(f"{summary['max']['altitude_m'] * FT_PER_M:.0f} ft"), row
    speed_row = page.locator("#summary-table tr[data-key='max-speed'] td").inner_text()
    assert speed_row.startswith(f"{summary['max']['speed_mps'] * 2.2369362921:.1f} mph"), speed_row
    assert " ft" in page.locator("#rec-landing-from").inner_text()
    assert page.evaluate("window.apogee.plots.alt.axes[1].label") == "ft"
    # AND after a reload the choice is still there
    page.reload()
    wait_for(
        lambda: page.evaluate("window.apogee && window.apogee.stateFrames > 0"), timeout_s=60, what="a state"
    )
    assert page.locator("#unit-length").input_value() == "ft"
    assert page.locator("#unit-speed").input_value() == "mph"
    wait_for(lambda: page.locator("#v-maxalt").inner_text() not in ("–", ""), what="max altitude")
    state = page.evaluate("window.apogee.lastState")
    assert float(page.locator("#v-maxalt").inner_text()) == pytest.approx(
        state["max_altitude_m"] * FT_PER_M, abs=0.2
    )
    page.select_option("#unit-length", "m")  # the session's other tests read metres
    page.select_option("#unit-speed", "m/s")
    page.close()


def test_callouts_speak_each_event_and_the_altitude_under_the_canopy(browser, station) -> None:
    ev = api(station, "/api/replay")["events"]
    truth = truth_events(station)
    api(station, "/api/replay/pause", {})
    api(station, "/api/replay/seek", {"time_s": ev["liftoff_s"] - 1.5})
    page = open_page(browser, station)
    wait_for(
        lambda: page.evaluate("window.apogee.lastState.time_s") < ev["liftoff_s"],
        timeout_s=60,
        what="the state before liftoff",
    )
    # GIVEN callouts off by default, then switched on (and remembered)
    assert not page.locator("#callouts").is_checked()
    page.locator("#callouts").check()
    assert page.evaluate("localStorage.getItem('apogee.callouts')") == "on"
    # WHEN the flight plays through liftoff, apogee and 25 s under the drogue
    api(station, "/api/replay/speed", {"speed": 2})
    api(station, "/api/replay/play", {})
    spoken = wait_for(
        lambda: (
            (s := page.evaluate("window.__spoken")) and sum(x.startswith("altitude") for x in s) >= 2 and s
        ),
        timeout_s=90,
        interval_s=0.5,
        what="the events and two altitude callouts",
    )
    api(station, "/api/replay/pause", {})
    api(station, "/api/replay/speed", {"speed": 1})
    # THEN the page passed each event to speechSynthesis.speak, in flight order, apogee with its height
    events = [s for s in spoken if not s.startswith("altitude")]
    assert events[:2] == ["liftoff", "burnout"], spoken
    apogee = next(s for s in events if s.startswith("apogee"))
    said_m = float(apogee.split()[1])
    assert apogee.endswith(" metres") and said_m == pytest.approx(truth["apogee_m"], rel=0.03), apogee
    assert events.index(apogee) < events.index("drogue"), spoken
    # AND under the canopy the altitude, every 10 s of flight, descending
    heights = [float(s.split()[1]) for s in spoken if s.startswith("altitude")]
    assert heights == sorted(heights, reverse=True) and heights[0] < said_m, spoken
    assert 20.0 < heights[0] - heights[1] < 120.0, f"{heights}: 10 s apart at the drogue's 5-10 m/s"
    # AND a reload keeps callouts on
    page.reload()
    wait_for(lambda: page.evaluate("window.apogee && window.apogee.connected"), what="the websocket")
    assert page.locator("#callouts").is_checked()
    page.locator("#callouts").uncheck()
    page.close()


def test_summary_table_report_download_and_replay_from_the_library(browser, station, tmp_path) -> None:
    at_landing(station)
    page = open_page(browser, station)
    # GIVEN the replayed file's summary (its headless estimate)
    wait_for(lambda: page.evaluate("!!window.apogee.summary"), timeout_s=90, what="the flight summary")
    want = api(station, "/api/replay")["summary"]
    truth = truth_events(station)
    table = page.locator("#summary-table")
    assert (
        table.locator("tr[data-key='max-altitude'] td")
        .inner_text()
        .startswith(f"{want['max']['altitude_m']:.0f} m")
    )
    assert want["max"]["altitude_m"] == pytest.approx(truth["apogee_m"], rel=0.03)
    landing = table.locator("tr[data-key='landing'] td").inner_text()
    assert landing == f"T+{want['events']['landing']:.2f} s"
    for key in ("max-mach", "descent-drogue", "landing-point"):
        assert table.locator(f"tr[data-key='{key}'] td").inner_text() not in ("", "–"), key
    # WHEN the report is downloaded
    with page.expect_download() as info:
        page.locator("#summary-report").click()
    path = tmp_path / "report.html"
    info.value.save_as(path)
    html = path.read_text()
    # THEN it is the one-page report with its plots inline
    assert html.count("<svg") == 4 and f"{want['max']['altitude_m']:.1f} m" in html
    page.close()


def test_replay_beside_a_library_flight_opens_it(browser, station, tmp_path) -> None:
    # GIVEN a replay station of its own (this one switches files; map tiles from a URL) and a
    # flight in its library
    tiles = "http://127.0.0.1:9/tiles/{z}/{x}/{y}.png"  # (nothing listens: the URLs are what is checked)
    own = start_station(
        ["replay", str(station.tlog), "--flights", str(tmp_path / "flights"), "--map-tiles", tiles],
        cwd=tmp_path,
    )
    try:
        req = urllib.request.Request(
            own.url.rstrip("/") + "/api/flights?name=library-copy.tlog",
            data=station.tlog.read_bytes(),
            method="POST",
        )
        with urllib.request.urlopen(req, timeout=60) as r:
            flight = json.loads(r.read())
        page = open_page(browser, own)
        # (with --map-tiles the map draws web-Mercator tiles of that URL under the track)
        images = page.locator("#rec-map image.tile")
        wait_for(lambda: images.count() > 0, timeout_s=30, what="map tiles")
        zxy = [
            tuple(int(v) for v in h.removeprefix("http://127.0.0.1:9/tiles/").removesuffix(".png").split("/"))
            for h in images.evaluate_all("els => els.map(e => e.getAttribute('href'))")
        ]
        z = zxy[0][0]
        lat, lon = (
            math.radians(load_preset("model").launch.pad_lat_deg),
            load_preset("model").launch.pad_lon_deg,
        )
        pad_tile = (  # the web-Mercator tile holding the pad: the map is drawn around it
            int((lon + 180) / 360 * 2**z),
            int((1 - math.log(math.tan(lat) + 1 / math.cos(lat)) / math.pi) / 2 * 2**z),
        )
        assert 14 <= z <= 19 and {t[0] for t in zxy} == {z}, zxy
        assert pad_tile in {(x, y) for _, x, y in zxy}, (pad_tile, zxy)
        tr = page.locator(f"#flight-table tbody tr[data-key='{flight['id']}']")
        wait_for(
            lambda: tr.locator("button.replay-flight").is_visible(), timeout_s=30, what="its replay button"
        )
        # WHEN its summary is shown, then "replay" is pressed
        tr.locator("button.show-summary").click()
        wait_for(
            lambda: (
                page.evaluate("window.apogee.summary && window.apogee.summary.report")
                == flight["urls"]["report"]
            ),
            timeout_s=120,
            what="its summary",
        )
        assert page.evaluate("window.apogee.summary.report") == flight["urls"]["report"]
        assert (
            page.locator("#summary-title").text_content()
            == page.locator(f"#flight-table tr[data-key='{flight['id']}'] td")
            .first.inner_text()
            .split(" (")[0]
        )
        before = api(own, "/api/replay")["file"]
        with page.expect_navigation(timeout=120_000):  # (the station loads the file first: seconds when busy)
            tr.locator("button.replay-flight").click()
        # THEN the station replays that file, paused at its start, and the page follows it
        replay = api(own, "/api/replay")
        assert replay["file"] != before and replay["file"].endswith("library-copy.tlog"), replay["file"]
        assert replay["paused"] and replay["cursor_s"] == pytest.approx(replay["start_s"], abs=0.5)
        wait_for(
            lambda: page.evaluate(
                "window.apogee && window.apogee.lastReplay && window.apogee.lastReplay.file"
            ),
            timeout_s=30,
            what="a replay frame",
        )
        assert page.evaluate("window.apogee.lastReplay.file").endswith("library-copy.tlog")
        api(own, "/api/replay/play", {})  # and its estimator runs: states of the new file
        wait_for(lambda: page.evaluate("window.apogee.stateFrames > 0"), timeout_s=90, what="its states")
        page.close()
    finally:
        own.stop()


def test_live_after_landing_the_page_shows_the_recordings_summary(browser, station, tmp_path) -> None:
    # GIVEN a live station on a UDP port and the flight sent to it at 5x its pace
    port = free_udp_port()
    live = start_live_station(port, tmp_path)
    page = None
    sender = None
    try:
        page = open_page_now(browser, live)
        sender = subprocess.Popen(
            [
                sys.executable,
                str(MAVTOOLS),
                "send",
                str(station.tlog),
                f"udp:127.0.0.1:{port}",
                "--speed",
                "5",
            ],
            stdout=subprocess.DEVNULL,
        )
        # WHEN the rocket lands
        wait_for(
            lambda: page.evaluate("window.apogee.events && window.apogee.events.landing_s") is not None,
            timeout_s=120,
            interval_s=0.5,
            what="the live landing",
        )
        # THEN the page shows the recording's summary (the export of the session's tlog so far)
        wait_for(lambda: page.evaluate("!!window.apogee.summary"), timeout_s=120, what="the live summary")
        flight_id = api(live, "/api/status")["recording"]["flight_id"]
        assert page.evaluate("window.apogee.summary.report") == f"/api/flights/{flight_id}/report.html"
        got = page.evaluate("window.apogee.summary.data")
        assert got["max"]["altitude_m"] == pytest.approx(truth_events(station)["apogee_m"], rel=0.03), got[
            "max"
        ]
        row = page.locator("#summary-table tr[data-key='max-altitude'] td").inner_text()
        assert row.startswith(f"{got['max']['altitude_m']:.0f} m"), row
    finally:
        if sender is not None:
            sender.kill()
            sender.wait(5)
        if page is not None:
            page.close()
        live.stop()


def open_page_now(browser, station):
    """The page, before any state (a live station with no sender yet)."""
    page = browser.new_page()
    page.goto(station.url)
    wait_for(lambda: page.evaluate("window.apogee && window.apogee.status"), timeout_s=30, what="the status")
    return page
