"""The dashboard and the 3D view in a real headless Chromium, against a replaying ground station."""

from __future__ import annotations

import json
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from browser_util import (
    PlaywrightError,
    choose_camera,
    nose_mask,
    post,
    rocket_mask,
    rocket_pixel_count,
    viser_frame,
    wait_for,
)

pytestmark = pytest.mark.browser


def status(station) -> dict:
    with urllib.request.urlopen(station.url.rstrip("/") + "/api/status", timeout=10) as r:
        return json.loads(r.read())


def open_dashboard(browser, station):
    page = browser.new_page()
    page.goto(station.url)
    wait_for(
        lambda: page.evaluate("window.apogee && window.apogee.connected"), what="the telemetry websocket"
    )
    wait_for(lambda: page.evaluate("window.apogee.stateFrames") > 0, timeout_s=45, what="a state frame")
    return page


def text(page, selector: str) -> str:
    return page.locator(selector).inner_text().strip()


@pytest.fixture(scope="session")
def page(browser, station):
    """One dashboard for the session (each load of viser's client costs seconds of software WebGL)."""
    p = open_dashboard(browser, station)
    yield p
    p.close()


@pytest.fixture(scope="session")
def phone_page(launch_browser, station):
    """The dashboard in a second, phone-sized browser (its own profile)."""
    p = open_dashboard(launch_browser(width=390, height=844), station)
    yield p
    p.close()


def test_page_loads_connects_and_embeds_the_viser_client(page, station):
    st = status(station)
    assert text(page, "#conn-status") == "connected"
    assert text(page, "#mode") == st["mode"]
    src = page.locator("#viser").get_attribute("src")
    assert src.endswith(f":{st['viser_port']}/"), f"iframe src {src!r} vs viser_port {st['viser_port']}"
    frame = viser_frame(page)
    assert frame.url.startswith(src)
    for sel in ("#v-altitude", "#v-vspeed", "#v-tilt", "#phase", "#v-gps", "#v-link"):
        assert text(page, sel) not in ("", "–"), f"{sel} empty: {text(page, sel)!r}"


def test_canvas_shows_the_orange_rocket(page, station):
    post(station, "/api/replay/jump", {"event": "liftoff"})
    post(station, "/api/replay/play")
    frame = viser_frame(page)
    count = wait_for(
        lambda: (
            rocket_pixel_count(page.locator("#viser").screenshot()) > 150
            and rocket_pixel_count(page.locator("#viser").screenshot())
        ),
        timeout_s=30,
        interval_s=0.3,
        what="rocket-orange pixels in the 3D view",
    )
    assert count > 150, f"rocket pixels: {count}"
    assert frame.locator("canvas").count() >= 1


def test_rocket_stands_nose_up_on_the_pad(page, station):
    """NED reaches the screen the right way up: on the pad the violet nose is above the orange body."""
    viser_frame(page)
    liftoff_s = wait_for(
        lambda: page.evaluate("window.apogee.replayEvents && window.apogee.replayEvents.liftoff_s"),
        what="the recording's liftoff",
    )
    post(station, "/api/replay/pause")
    post(station, "/api/replay/seek", {"time_s": liftoff_s - 3.0})

    seen = []

    def centroids():
        png = page.locator("#viser").screenshot()
        body, nose = rocket_mask(png), nose_mask(png)
        seen.append((int(body.sum()), int(nose.sum()), page.evaluate("window.apogee.lastState.time_s")))
        if body.sum() < 150 or nose.sum() < 20:
            return None
        rows = np.arange(body.shape[0])[:, None]
        return float((rows * body).sum() / body.sum()), float((rows * nose).sum() / nose.sum())

    try:
        body_y, nose_y = wait_for(
            centroids, timeout_s=45, interval_s=0.3, what="rocket body and nose in view"
        )
    except AssertionError:
        raise AssertionError(f"(body px, nose px, state time) seen: {seen[-5:]}") from None
    assert nose_y < body_y - 5, (
        f"nose centroid at row {nose_y:.0f}, body at {body_y:.0f}: the rocket is not upright"
    )


def test_camera_follow_and_pad_modes(page, station):
    """Follow keeps the rocket big in the view; from the pad, the rocket at apogee is a speck."""
    frame = viser_frame(page)
    apogee_s = wait_for(
        lambda: page.evaluate("window.apogee.replayEvents && window.apogee.replayEvents.apogee_s"),
        what="the recording's apogee",
    )
    post(station, "/api/replay/pause")
    post(station, "/api/replay/seek", {"time_s": apogee_s})
    shot = lambda: rocket_pixel_count(page.locator("#viser").screenshot())  # noqa: E731
    follow = wait_for(
        lambda: (n := shot()) > 150 and n, timeout_s=30, interval_s=0.3, what="rocket in follow view"
    )
    choose_camera(frame, "pad")
    far = wait_for(
        lambda: (n := shot()) < follow / 4 and n + 1, timeout_s=30, interval_s=0.3, what="pad view"
    )
    choose_camera(frame, "follow")
    back = wait_for(lambda: (n := shot()) > 150 and n, timeout_s=30, interval_s=0.3, what="follow view again")
    assert far - 1 < follow / 4 and back > 150, (
        f"orange pixels: follow {follow}, pad {far - 1}, follow {back}"
    )


def test_altitude_changes_during_replay_and_pause_stops_it(page, station):
    post(station, "/api/replay/jump", {"event": "liftoff"})
    post(station, "/api/replay/speed", {"speed": 1.0})
    page.locator("#btn-play").click()
    first = text(page, "#v-altitude")
    changed = wait_for(
        lambda: text(page, "#v-altitude") != first and text(page, "#v-altitude"), what="altitude to change"
    )
    assert float(changed) >= 0.0, changed

    page.locator("#btn-pause").click()
    wait_for(
        lambda: page.evaluate("window.apogee.lastReplay && window.apogee.lastReplay.paused"),
        what="paused frame",
    )
    time.sleep(0.5)
    held = text(page, "#v-altitude")
    cursor = page.evaluate("window.apogee.lastReplay.cursor_s")
    time.sleep(1.5)
    assert text(page, "#v-altitude") == held, (
        f"altitude moved while paused: {held} → {text(page, '#v-altitude')}"
    )
    later = page.evaluate("window.apogee.lastReplay.cursor_s")
    assert later == pytest.approx(cursor, abs=1e-6), f"cursor moved while paused: {cursor} → {later}"


def test_jump_to_apogee_shows_phase_apogee(page, station):
    """The jump button seeks to the recording's apogee; playing on from there shows phase "apogee".

    The jump target is the headless (hindsight) apogee time; the live, causal estimator marks
    apogee a moment after it, so the badge is checked while the replay runs through it.
    """
    post(station, "/api/replay/pause")
    jump = page.locator('#jump button[data-event="apogee"]')
    jump.wait_for(timeout=30_000)
    apogee_s = page.evaluate("window.apogee.replayEvents.apogee_s")
    jump.click()
    wait_for(
        lambda: abs(page.evaluate("window.apogee.lastReplay.cursor_s") - apogee_s) < 0.05,
        what=f"the cursor at apogee ({apogee_s} s)",
    )
    post(station, "/api/replay/speed", {"speed": 0.5})
    post(station, "/api/replay/play")
    wait_for(
        lambda: text(page, "#phase") == "apogee", timeout_s=20, interval_s=0.05, what='phase badge "apogee"'
    )
    post(station, "/api/replay/pause")
    shown_s = page.evaluate("window.apogee.lastState.time_s")
    assert abs(shown_s - apogee_s) < 3.0, (
        f"phase apogee shown at {shown_s} s, recording's apogee at {apogee_s} s"
    )


def test_timeline_click_seeks(page, station):
    post(station, "/api/replay/pause")
    liftoff_s = wait_for(
        lambda: page.evaluate("window.apogee.replayEvents && window.apogee.replayEvents.liftoff_s"),
        what="the recording's events from GET /api/replay",
    )
    mark = page.locator('#timeline .tl-event[data-event="liftoff"]')
    mark.wait_for(timeout=10_000)
    mark.click()
    wait_for(
        lambda: abs(page.evaluate("window.apogee.lastReplay.cursor_s") - liftoff_s) < 0.05,
        what=f"the replay cursor at liftoff ({liftoff_s} s) after clicking its mark",
    )


def test_second_browser_sees_the_same_replay_cursor(page, phone_page, station):
    page2 = phone_page
    post(station, "/api/replay/pause")
    target = status(station)["replay"]["start_s"] + 20.0
    post(station, "/api/replay/seek", {"time_s": target})

    def cursors():
        a = page.evaluate("window.apogee.lastReplay && window.apogee.lastReplay.cursor_s")
        b = page2.evaluate("window.apogee.lastReplay && window.apogee.lastReplay.cursor_s")
        return (
            (a, b)
            if a is not None and b is not None and abs(a - target) < 0.05 and abs(b - target) < 0.05
            else None
        )

    a, b = wait_for(cursors, what=f"both browsers at cursor {target}")
    assert a == pytest.approx(b, abs=1e-6)
    wait_for(lambda: text(page, "#cursor") == text(page2, "#cursor"), what="same cursor text in both pages")


def test_phone_layout_fits_and_puts_numbers_first(phone_page):
    p = phone_page
    width = p.evaluate("document.documentElement.scrollWidth")
    assert width <= 390, f"page wider than the phone: {width}px"
    numbers = p.locator(".numbers").bounding_box()
    view = p.locator(".view3d").bounding_box()
    assert numbers["y"] < view["y"], (
        f"numbers at y={numbers['y']} should come before the 3D view at {view['y']}"
    )
    assert view["width"] <= 390 and view["height"] > 300, view
    assert p.locator("#v-altitude").is_visible() and p.locator("#btn-pause").is_visible()


def test_plots_list_no_onboard_series_for_a_flight_without_one(page):
    """The simulated flight carries no flight-computer estimate: no empty 'onboard' legend entries."""
    for plot in ("#plot-alt", "#plot-vs"):
        entries = page.locator(f"{plot} .u-legend .u-series")
        assert entries.count() == 3, f"{plot}: t, ours, onboard"
        assert entries.nth(1).is_visible() and entries.nth(2).is_hidden(), plot
    assert page.evaluate("window.apogee.lastState.onboard") is None


def test_source_form_shows_the_servers_answer(page):
    page.locator("#source-conn").fill("udpin:127.0.0.1:0")
    page.locator("#source-form button[type=submit]").click()
    error = page.locator("#source-error")
    error.wait_for(state="visible", timeout=10_000)
    assert "replaying" in error.inner_text(), (
        f"a replaying station refuses live sources: {error.inner_text()!r}"
    )


def test_upload_lists_the_flight_and_its_tlog_downloads_intact(page, station):
    page.locator("#upload-file").set_input_files(str(station.tlog))
    page.locator("#upload-form button[type=submit]").click()
    row = page.locator("#flight-table tbody tr", has_text=station.tlog.name)
    row.wait_for(timeout=30_000)
    with page.expect_download(timeout=30_000) as download:
        row.locator("a.download", has_text="tlog").click()
    got = Path(download.value.path()).read_bytes()
    assert got == station.tlog.read_bytes(), (
        f"downloaded {len(got)} bytes, recorded {station.tlog.stat().st_size}"
    )
    assert {a.inner_text() for a in row.locator("a.download").all()} == {"tlog", "csv", "kml", "report"}


def press(page, locator, hold_ms: int = 100) -> None:
    """A human's click: the pointer down on the element, held ``hold_ms``, then up."""
    locator.scroll_into_view_if_needed()
    box = wait_for(locator.bounding_box, timeout_s=5, what=f"{locator} on screen")
    page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    page.mouse.down()
    page.wait_for_timeout(hold_ms)
    page.mouse.up()


def test_every_jump_button_and_event_takes_a_100ms_press(page, station):
    """The replay's 5 frames/s must not rebuild what is under the pointer: every press seeks."""
    post(station, "/api/replay/pause")
    events = wait_for(
        lambda: (e := page.evaluate("window.apogee.replayEvents")) and e.get("landing_s") and e,
        timeout_s=60,
        what="the recording's events up to landing",
    )
    start_s = status(station)["replay"]["start_s"]
    jumps = page.locator("#jump button")
    wait_for(lambda: jumps.count() >= 5, what="the jump buttons")
    targets = [
        (jumps.nth(i), events[jumps.nth(i).get_attribute("data-event") + "_s"]) for i in range(jumps.count())
    ]
    items = page.locator("#event-list li")
    targets += [(items.nth(i), None) for i in range(items.count())]
    missed = []
    for locator, target in targets:
        name = locator.inner_text()
        if target is None:  # an event-list item: its time, first of a list (burnout 1)
            target = events[locator.get_attribute("data-event") + "_s"]
            if isinstance(target, list):
                target = target[int(name.split()[1]) - 1 if name.split()[1].isdigit() else 0]
        if isinstance(target, list):
            target = target[0]
        post(station, "/api/replay/seek", {"time_s": start_s})
        wait_for(
            lambda: abs(page.evaluate("window.apogee.lastReplay.cursor_s") - start_s) < 0.05, what="reset"
        )
        try:
            press(page, locator)  # an element rebuilt under the pointer fails here or misses the seek
            wait_for(
                lambda target=target: abs(page.evaluate("window.apogee.lastReplay.cursor_s") - target) < 0.05,
                timeout_s=2.0,
                what=f"{name}",
            )
        except (AssertionError, PlaywrightError):
            missed.append(name)
    assert not missed, f"{len(missed)} of {len(targets)} 100 ms presses did not seek: {missed}"


def truth_events(station) -> dict:
    """The simulator's own events of the replayed flight (independent of any estimate)."""
    return json.loads((station.tlog.parent / "truth.events.json").read_text())


def plotted(page, plot: str = "alt") -> dict:
    """What a plot draws now: x range (s since liftoff) and the highest value of its first series."""
    return page.evaluate(
        """(key) => { const d = window.apogee.plots[key].data, n = d[0].length;
           const y = d[1].filter(Number.isFinite);
           return {n, x0: d[0][0], x1: d[0][n - 1], max: y.length ? Math.max(...y) : null}; }""",
        plot,
    )


def test_altitude_plot_holds_the_whole_flight_after_two_seeks(page, station):
    truth = truth_events(station)
    wait_for(
        lambda: page.evaluate("window.apogee.history && window.apogee.history.source") == "headless",
        timeout_s=90,
        what="the headless estimate's history",
    )
    start_s = status(station)["replay"]["start_s"]
    for target in (start_s + 70.0, start_s + 20.0):  # past landing, then back onto the pad
        post(station, "/api/replay/pause")
        post(station, "/api/replay/seek", {"time_s": target})
        wait_for(
            lambda t=target: abs(page.evaluate("window.apogee.lastReplay.cursor_s") - t) < 0.05, what="seek"
        )
    time.sleep(1.0)  # the history re-sent after the seek, the plots redrawn (10/s)
    got = plotted(page)
    assert got["max"] == pytest.approx(truth["apogee_m"], rel=0.03), (
        f"altitude plot's highest point {got['max']} m, the flight's apogee {truth['apogee_m']:.1f} m"
    )
    flight_s = truth["landing_s"] - truth["liftoff_s"]
    assert got["x0"] < 0 and got["x1"] > flight_s - 1, (
        f"plot spans T{got['x0']:+.1f} .. T{got['x1']:+.1f} s; the flight lasts {flight_s:.1f} s"
    )


def test_a_page_opened_at_landing_shows_the_full_flight(browser, station):
    truth = truth_events(station)
    post(station, "/api/replay/pause")
    post(station, "/api/replay/seek", {"time_s": truth["landing_s"] + 1.0})
    late = browser.new_page()
    try:
        late.goto(station.url)
        wait_for(lambda: late.evaluate("window.apogee && window.apogee.history"), what="a history frame")
        got = wait_for(lambda: (p := plotted(late))["n"] > 100 and p, what="plotted points")
        assert got["max"] == pytest.approx(truth["apogee_m"], rel=0.03), (
            f"a page opened at landing plots up to {got['max']} m, apogee {truth['apogee_m']:.1f} m"
        )
        liftoff = late.locator('#event-list li[data-event="liftoff"]')
        liftoff.wait_for(timeout=10_000)
        assert liftoff.inner_text().endswith("T+0.0 s"), liftoff.inner_text()
    finally:
        late.close()


def test_a_seek_says_seeking_until_the_state_at_the_new_cursor(page, station):
    """No old state passed off as the new one: "seeking…" from the seek to the first state there."""
    truth = truth_events(station)
    post(station, "/api/replay/pause")
    first = truth["liftoff_s"] + 2.0
    post(station, "/api/replay/seek", {"time_s": first})
    wait_for(
        lambda: (
            abs(page.evaluate("window.apogee.lastState.time_s") - first) < 0.3
            and not page.evaluate("window.apogee.seeking")
        ),
        timeout_s=20,
        what="the first seek done",
    )
    target = truth["apogee_s"] + 20.0
    page.evaluate(  # every change of the badge, with the state on screen at that moment
        """() => { window.seen = []; new MutationObserver(() => window.seen.push({
             hidden: document.getElementById("seeking").hidden, t: window.apogee.lastState.time_s,
             stale: document.getElementById("numbers").classList.contains("stale")}))
           .observe(document.getElementById("seeking"), {attributes: true}); }"""
    )
    post(station, "/api/replay/seek", {"time_s": target})
    seen = wait_for(
        lambda: (s := page.evaluate("window.seen")) and s[-1]["hidden"] and s, timeout_s=20, what="seek"
    )
    assert seen[0]["hidden"] is False and seen[0]["stale"], f'"seeking…" and stale numbers first: {seen}'
    assert abs(seen[0]["t"] - target) > 10, "while seeking, the old state was on screen"
    shown = page.evaluate("window.apogee.lastState.time_s")
    assert abs(shown - target) < 0.3, (
        f'"seeking…" gone with the state of {shown} s on screen, cursor {target} s'
    )
    assert "stale" not in page.locator("#numbers").get_attribute("class")
    assert 0 < page.evaluate("window.apogee.lastSeekToStateMs") < 20_000


def test_speed_list_offers_a_tenth_twenty_times_and_max(page, station):
    values = page.locator("#speed option").evaluate_all("options => options.map((o) => o.value)")
    assert {"0.1", "20", "max"} <= set(values), values
    try:
        page.locator("#speed").select_option("max")
        wait_for(
            lambda: page.evaluate("window.apogee.lastReplay.as_fast_as_possible"), what="as fast as possible"
        )
        for speed in (0.1, 20.0):
            page.locator("#speed").select_option(str(speed).removesuffix(".0"))
            wait_for(
                lambda s=speed: page.evaluate("window.apogee.lastReplay.speed") == s, what=f"speed {speed}"
            )
    finally:
        post(station, "/api/replay/speed", {"speed": 1.0})
