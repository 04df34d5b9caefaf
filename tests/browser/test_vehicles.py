"""Vehicles in the browser: two rockets heard at once, and one whose input our estimator cannot use.

- Booster and sustainer (replay/sim/fleet.py: two simulated flights, system ids 1 and 2, in one
  tlog) replayed by ``apogee replay``: the page lists both with their own apogees (against each
  simulated flight's truth), and the 3D view draws two rockets — the primary's orange, the
  other's teal — side by side on their pads.
- The ArduPilot SITL QuadPlane (``../shared/data/real/tlog/uavlogviewer_vtol.tlog``: RAW_IMU at 4 Hz,
  HEARTBEAT fixed wing; GPL-3.0, so read from the shared folder and skipped where it is absent)
  replayed: a warning, the vehicle's own roll, pitch, heading and altitude as pymavlink reads them
  from the file, and never a flight phase of ours ("boost").
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest
from browser_util import (
    choose_camera,
    companion_mask,
    post,
    rocket_mask,
    start_station,
    viser_frame,
    wait_for,
)
from pymavlink import mavutil

from replay.sim.fleet import booster_and_sustainer

pytestmark = pytest.mark.browser
REPO = Path(__file__).resolve().parents[2]
VTOL = REPO.parent / "shared" / "data" / "real" / "tlog" / "uavlogviewer_vtol.tlog"


@pytest.fixture(scope="module")
def fleet_station(playwright_instance, tmp_path_factory):
    work = tmp_path_factory.mktemp("fleet-page")
    fleet = booster_and_sustainer(work / "fleet.tlog", imu_rate_hz=100.0)
    st = start_station(["replay", str(fleet.tlog), "--flights", str(work / "flights")], cwd=work)
    assert st is not None, "apogee replay is not built"
    st.tlog = fleet.tlog
    st.fleet = fleet
    yield st
    st.stop()


def open_page(browser, station):
    page = browser.new_page()
    page.goto(station.url)
    wait_for(
        lambda: page.evaluate("window.apogee && window.apogee.stateFrames > 0"), timeout_s=60, what="a state"
    )
    return page


def listed(page) -> list[dict]:
    return page.evaluate("(window.apogee.vehicles && window.apogee.vehicles.list) || []")


def test_two_vehicles_are_listed_with_their_own_apogees(browser, fleet_station):
    truth = {k: f.truth.events for k, f in fleet_station.fleet.flights.items()}
    page = open_page(browser, fleet_station)
    try:
        post(fleet_station, "/api/replay/speed", {"speed": 5})
        post(fleet_station, "/api/replay/play")
        wait_for(lambda: len(listed(page)) == 2, timeout_s=90, what="two vehicles in the list")
        assert page.locator("#vehicles").is_visible()
        assert page.locator("#vehicle-list li").count() == 2

        def both_apogees():
            rows = listed(page)
            return all("apogee" in r["text"] for r in rows) and rows

        rows = wait_for(both_apogees, timeout_s=90, interval_s=0.5, what="each vehicle's apogee in the list")
        by_key = {r["key"]: r for r in rows}
        assert by_key["1/1"]["primary"] and not by_key["2/1"]["primary"]
        for key, name in (("1/1", (1, 1)), ("2/1", (2, 1))):
            shown = float(by_key[key]["text"].split("apogee ")[1].split(" m")[0])
            assert shown == pytest.approx(truth[name]["apogee_m"], rel=0.05), (key, by_key[key], truth[name])
        assert "vehicle 2/1" in page.locator("#vehicle-list").inner_text()
        assert page.locator("#phase").inner_text() != "vehicle's own estimate", "the primary is a rocket"
    finally:
        page.close()


def test_the_3d_view_draws_both_rockets_side_by_side(browser, fleet_station):
    liftoff = fleet_station.fleet.flights[(1, 1)].truth.events["liftoff_s"]
    page = open_page(browser, fleet_station)
    try:
        frame = viser_frame(page)
        post(fleet_station, "/api/replay/pause")
        post(fleet_station, "/api/replay/seek", {"time_s": liftoff - 4.0})  # both on their pads
        seen = []

        def two_rockets():
            png = page.locator("#viser").screenshot(timeout=90_000)  # (software WebGL: slow when busy)
            ours, theirs = int(rocket_mask(png).sum()), int(companion_mask(png).sum())
            seen.append((ours, theirs))
            return ours > 150 and theirs > 150 and (png, ours, theirs)

        try:
            png, ours, theirs = wait_for(two_rockets, timeout_s=60, interval_s=0.5, what="two rockets")
        except AssertionError:
            raise AssertionError(f"(orange px, teal px) seen: {seen[-5:]}") from None
        cols_ours = np.nonzero(rocket_mask(png).any(axis=0))[0]
        cols_theirs = np.nonzero(companion_mask(png).any(axis=0))[0]
        gap = abs(float(np.median(cols_ours)) - float(np.median(cols_theirs)))
        assert gap > 10, f"the two rockets stand apart on the screen (columns {gap:.0f} px apart)"
        # in flight, the "all vehicles" camera keeps both in view
        choose_camera(frame, "all vehicles")
        post(fleet_station, "/api/replay/seek", {"time_s": liftoff + 6.0})
        wait_for(two_rockets, timeout_s=120, interval_s=0.5, what="both rockets in flight, framed together")
    finally:
        page.close()


def vtol_messages(mtype: str) -> dict[float, object]:
    conn = mavutil.mavlink_connection(str(VTOL), robust_parsing=True)
    out = {}
    while (msg := conn.recv_match(type=mtype)) is not None:
        out[round(msg.time_boot_ms * 1e-3, 3)] = msg
    return out


@pytest.fixture(scope="module")
def vtol_station(playwright_instance, tmp_path_factory):
    if not VTOL.is_file():
        pytest.skip(f"{VTOL} (GPL-3.0: not in the repository) is not here")
    work = tmp_path_factory.mktemp("vtol-page")
    st = start_station(["replay", str(VTOL), "--flights", str(work / "flights"), "--no-viser"], cwd=work)
    assert st is not None, "apogee replay is not built"
    yield st
    st.stop()


def test_a_vtol_shows_its_own_attitude_with_a_warning_not_our_boost(browser, vtol_station):
    attitude, position = vtol_messages("ATTITUDE"), vtol_messages("GLOBAL_POSITION_INT")
    page = open_page(browser, vtol_station)
    try:
        post(vtol_station, "/api/replay/speed", {"speed": 5})
        post(vtol_station, "/api/replay/play")
        banner = page.locator("#input-warning")
        wait_for(banner.is_visible, timeout_s=30, what="the warning banner")
        # the HEARTBEAT says "fixed wing" at once; the IMU rate is known after 8 samples (2 s)
        wait_for(lambda: "IMU at 4." in banner.inner_text(), timeout_s=30, what="the IMU rate in the warning")
        assert "fixed wing" in banner.inner_text(), banner.inner_text()
        phases = set()
        deadline = time.monotonic() + 20  # 100 s of the flight at 5×: "boost" came at 95 s before
        while time.monotonic() < deadline:
            phases.add(page.locator("#phase").inner_text())
            time.sleep(0.25)
        assert phases == {"vehicle's own estimate"}, phases
        assert page.locator("#v-altitude").is_hidden() and page.locator("#v-tilt").is_hidden()
        assert page.locator("#events-own").is_visible()
        assert page.locator("#event-list li").count() == 0 and page.locator("#jump button").count() == 0
        post(vtol_station, "/api/replay/pause")
        time.sleep(1.0)  # the last state drawn (the page draws on its next animation frame)
        shown = page.evaluate(
            """(() => ({own: window.apogee.lastState.vehicle_own,
                 roll: document.getElementById('w-roll').textContent,
                 pitch: document.getElementById('w-pitch').textContent,
                 yaw: document.getElementById('w-yaw').textContent,
                 alt: document.getElementById('w-alt').textContent}))()"""
        )
        own = shown["own"]
        att = attitude[own["attitude_time_s"]]
        assert float(shown["roll"]) == pytest.approx(math.degrees(att.roll), abs=0.06)
        assert float(shown["pitch"]) == pytest.approx(math.degrees(att.pitch), abs=0.06)
        yaw = math.degrees(att.yaw) % 360.0
        assert abs((float(shown["yaw"]) - yaw + 180.0) % 360.0 - 180.0) <= 0.6
        gpi = position[own["position_time_s"]]
        assert float(shown["alt"]) == pytest.approx(gpi.relative_alt * 1e-3, abs=0.06)
        assert float(shown["alt"]) > 20, "the QuadPlane flies tens of metres above home, not -1224 m"
    finally:
        page.close()
