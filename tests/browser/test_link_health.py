"""Link health on a live station: a sender that stops turns the page's badge to "link lost".

The real ``apogee serve`` on a UDP port on loopback, fed by the integration tests' sender
(tests/integration/mavtools.py: a recorded flight at its own pace), and Debian's Chromium.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest
from browser_util import free_udp_port, simulated_tlog, start_live_station, wait_for

pytestmark = pytest.mark.browser

MAVTOOLS = Path(__file__).resolve().parents[1] / "integration" / "mavtools.py"


def test_a_stopped_sender_turns_the_badge_to_link_lost(launch_browser, tmp_path):
    tlog = simulated_tlog(tmp_path)
    port = free_udp_port()
    st = start_live_station(port, tmp_path)
    sender = subprocess.Popen(
        [sys.executable, str(MAVTOOLS), "send", str(tlog), f"udp:127.0.0.1:{port}"], stdout=subprocess.DEVNULL
    )
    try:
        page = launch_browser().new_page()
        page.goto(st.url)
        badge = page.locator("#conn-status")
        wait_for(
            lambda: page.evaluate("window.apogee.status && window.apogee.status.link.packets > 0"),
            timeout_s=30,
            what="packets heard",
        )
        wait_for(lambda: badge.inner_text() == "connected", what='"connected" while packets arrive')
        time.sleep(2.5)  # more than the 2 s of silence that count as lost: it stays "connected"
        assert badge.inner_text() == "connected", badge.inner_text()
        sender.kill()
        stopped = time.monotonic()
        wait_for(
            lambda: badge.inner_text().startswith("link lost"),
            timeout_s=3.0,
            interval_s=0.05,
            what='"link lost" within 3 s of the sender stopping',
        )
        lost_after_s = time.monotonic() - stopped
        classes = lambda: badge.get_attribute("class").split()  # noqa: E731
        assert "warn" in classes(), f"amber first: {classes()}"
        assert "stale" in page.locator("#numbers").get_attribute("class"), "the numbers are marked stale"
        wait_for(lambda: "bad" in classes(), timeout_s=12, what="red after 10 s")
        seconds = int(badge.inner_text().split()[2])
        assert 10 <= seconds <= 13, f"{badge.inner_text()!r} about 10 s after the stop"
        assert lost_after_s >= 1.5, f"'link lost' after {lost_after_s:.2f} s: sooner than 2 s of silence"
    finally:
        sender.kill()
        sender.wait(5)
        st.stop()
