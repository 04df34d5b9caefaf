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


def test_the_page_acknowledges_frames_and_a_frozen_page_is_dropped_then_reconnects(launch_browser, tmp_path):
    """The page connects with ``?ack=1`` and acknowledges every frame: while it runs it is never
    dropped (hub.dropped_clients 0 over 8 s of live states); its main thread paused (the debugger's
    pause, a frozen tab: messages are no longer taken) → the hub drops it ~2 s later, counted; resumed,
    the page reconnects and receives again."""
    import httpx

    tlog = simulated_tlog(tmp_path)
    port = free_udp_port()
    st = start_live_station(port, tmp_path)
    sender = subprocess.Popen(
        [sys.executable, str(MAVTOOLS), "send", str(tlog), f"udp:127.0.0.1:{port}"], stdout=subprocess.DEVNULL
    )
    http = httpx.Client(base_url=st.url, timeout=10)
    hub = lambda: http.get("/api/status").json()["hub"]  # noqa: E731
    try:
        page = launch_browser().new_page()
        page.goto(st.url)
        frames = lambda: page.evaluate("window.apogee.wsFrames")  # noqa: E731
        wait_for(lambda: frames() > 50, timeout_s=60, what="frames in the page")
        wait_for(lambda: hub()["acking_clients"] == 1, what="the page acknowledges")
        before, acks = frames(), hub()["acks"]
        time.sleep(8.0)
        status = hub()
        assert status["dropped_clients"] == 0, f"a live page is not dropped: {status}"
        assert frames() > before + 100, "the page keeps receiving"
        assert status["acks"] > acks + 100, status

        cdp = page.context.new_cdp_session(page)
        cdp.send("Debugger.enable")
        cdp.send("Debugger.pause")
        paused = time.monotonic()
        dropped = lambda: hub()["dropped_clients"] == 1  # noqa: E731
        wait_for(dropped, timeout_s=15, interval_s=0.05, what="the frozen page dropped")
        dropped_after_s = time.monotonic() - paused
        cdp.send("Debugger.resume")
        resumed_frames = frames()
        wait_for(lambda: frames() > resumed_frames + 50, timeout_s=20, what="frames again after reconnecting")
        assert hub()["acking_clients"] == 1 and hub()["clients"] == 1
        print(f"frozen page dropped after {dropped_after_s:.2f} s")
        # 2 s is the rule (+ the pause taking effect, the machine's own pauses); before: 4.4 s and more
        assert dropped_after_s < 4.5, f"dropped after {dropped_after_s:.2f} s"
    finally:
        sender.kill()
        sender.wait(5)
        http.close()
        st.stop()
