"""A real imported flight (CATS "Hedy") in the browser: the flight computer's numbers beside ours."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from browser_util import start_station, wait_for

from replay.importers import read_onboard_reference

pytestmark = pytest.mark.browser
REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def hedy_station(playwright_instance, tmp_path_factory):
    work = tmp_path_factory.mktemp("onboard-page")
    tlog = work / "hedy.tlog"
    apogee = Path(sys.executable).with_name("apogee")
    done = subprocess.run(
        [str(apogee), "import", "cats", str(REPO / "tests" / "data" / "cats_hedy_cut"), "--out", str(tlog)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    st = start_station(["replay", str(tlog), "--flights", str(work / "flights"), "--no-viser"], cwd=work)
    assert st is not None, "apogee replay is not built"
    st.tlog = tlog
    yield st
    st.stop()


def test_onboard_altitude_and_speed_appear_beside_ours(browser, hedy_station):
    ref = read_onboard_reference(hedy_station.tlog)
    page = browser.new_page()
    try:
        page.goto(hedy_station.url)
        wait_for(
            lambda: page.evaluate(
                "(() => { const s = window.apogee && window.apogee.lastState;"
                " return !!(s && s.onboard && s.onboard.altitude_m > 50); })()"
            ),
            timeout_s=60,
            what="a state frame with the onboard height in flight",
        )
        wait_for(lambda: page.locator("#o-altitude").is_visible(), what="the onboard altitude line")
        shown = page.locator("#o-altitude").inner_text().strip()
        m = re.fullmatch(r"onboard (-?\d+\.\d) m", shown)
        assert m, f"onboard altitude text {shown!r}"
        value = float(m.group(1))
        heights = ref.height_m[np.isfinite(ref.height_m)]
        nearest = float(np.min(np.abs(heights - value)))
        assert nearest <= 0.05, f"shown onboard height {value} m is not the flight computer's (off {nearest})"
        assert page.locator("#o-vspeed").is_visible(), "onboard vertical speed shown"
        assert re.fullmatch(r"onboard -?\d+\.\d m/s", page.locator("#o-vspeed").inner_text().strip())
        assert page.locator("#v-altitude").inner_text().strip() not in ("", "–"), "our altitude beside it"
        assert page.locator("#o-phase").is_hidden(), "CATS sends no onboard state: no onboard phase"
        for plot in ("#plot-alt", "#plot-vs"):
            entry = page.locator(f"{plot} .u-legend .u-series").nth(2)
            wait_for(entry.is_visible, what=f"the onboard legend entry of {plot}")
            assert "onboard" in entry.inner_text()
    finally:
        page.close()


def test_link_detail_lists_each_sender_heard(browser, hedy_station):
    """The imported tlog has two senders: the vehicle (1/1) and its reference stream (1/191)."""
    page = browser.new_page()
    try:
        page.goto(hedy_station.url)
        detail = page.locator("#link-detail")
        wait_for(
            lambda: "senders=" in detail.inner_text(), timeout_s=30, what="the senders in the link detail"
        )
        wait_for(lambda: "1/191 " in detail.inner_text(), timeout_s=30, what="the reference stream's sender")
        shown = detail.inner_text()
        assert "[object Object]" not in shown, shown
        m = re.search(r"senders=(.*)$", shown)
        parts = m.group(1).split(" · ")
        assert [p.split()[0] for p in parts] == ["1/1", "1/191"], parts
        for p in parts:
            assert re.fullmatch(r"\d+/\d+ \d+ rx \d+ lost", p.strip()), p
    finally:
        page.close()
