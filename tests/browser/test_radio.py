"""Connecting the radio from the page: the serial port list, a baud rate, one click.

The radio is a real pseudo-terminal pair (tests/integration/mavtools.py ``PtyRadio``: pymavlink
packets written into its master end); the real ``apogee serve``, started with no source and
``--allow-serial`` naming the pty, opens the other end through pyserial once the page asks.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from browser_util import start_station, wait_for

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "integration"))
from mavtools import PtyRadio  # noqa: E402

pytestmark = pytest.mark.browser


def test_the_page_lists_the_ports_and_connects_the_chosen_one(launch_browser, tmp_path):
    radio = PtyRadio().start()
    st = start_station(
        ["serve", "--allow-serial", radio.path, "--no-viser", "--flights", str(tmp_path / "flights")],
        cwd=tmp_path,
    )
    try:
        page = launch_browser().new_page()
        page.goto(st.url)
        form = page.locator("#radio-form")
        wait_for(lambda: form.is_visible(), timeout_s=20, what="the radio form on a live station")
        wait_for(
            lambda: page.locator(f'#radio-port option[value="{radio.path}"]').count() == 1,
            timeout_s=15,
            what="the pty in the port list",
        )
        listed = page.evaluate("window.apogee.radioPorts.map((p) => [p.device, p.kind])")
        assert [radio.path, "allowed"] in listed, listed
        assert page.locator("#radio-baud").input_value() == "57600", "a SiK radio's rate by default"
        assert page.locator("#source-list li").count() == 0, "no source yet"
        page.select_option("#radio-port", radio.path)
        page.select_option("#radio-baud", "115200")
        page.click("#radio-connect")
        item = page.locator("#source-list li").first
        wait_for(
            lambda: item.count() == 1 and radio.path in item.inner_text(),
            timeout_s=20,
            what="the source listed",
        )
        assert "115200" in item.inner_text()
        wait_for(
            # (the real estimator: its worker loads its kernels first, slow on a loaded machine)
            lambda: page.evaluate("window.apogee.stateFrames > 0"),
            timeout_s=90,
            what="states from the radio",
        )
        wait_for(
            lambda: (
                " packets" in item.inner_text() and int(item.inner_text().split(" · ")[1].split()[0]) > 20
            ),
            timeout_s=20,
            what="its packet count growing",
        )
        assert page.locator("#source-error").is_hidden()
        wait_for(
            lambda: "(connected)" in page.locator("#radio-port").inner_text(),
            timeout_s=20,
            what="the port marked connected",
        )
    finally:
        st.stop()
        radio.stop()


def test_a_refused_path_shows_the_stations_reason(launch_browser, tmp_path):
    st = start_station(["serve", "--no-viser", "--flights", str(tmp_path / "flights")], cwd=tmp_path)
    try:
        page = launch_browser().new_page()
        page.goto(st.url)
        page.fill("#source-conn", "/dev/../etc/passwd,57600")
        page.click("#source-form button[type=submit]")
        error = page.locator("#source-error")
        wait_for(lambda: error.is_visible(), timeout_s=10, what="the error line")
        assert "is not a serial port this station may open" in error.inner_text()
    finally:
        st.stop()
