"""Before the estimator's first state the dashboard says why nothing moves: a live station in Chromium."""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest
from browser_util import free_udp_port, start_station, wait_for

from estimator.samples import ImuSample
from replay.mavio.encode import MavlinkEncoder

pytestmark = pytest.mark.browser


def send_pad_imu(port: int, t0_s: float, seconds: float, *, rate_hz: float = 400.0, speed: float = 4.0):
    """A rocket standing on the pad, nose (+x) up: HIGHRES_IMU over UDP at ``speed``× real time."""
    enc = MavlinkEncoder()
    rng = np.random.default_rng(1)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        start = time.monotonic()
        for i in range(int(seconds * rate_hz)):
            t = t0_s + i / rate_hz
            accel = np.array([9.80665, 0.0, 0.0]) + rng.normal(0, 0.02, 3)
            sock.sendto(enc.highres_imu(ImuSample(t, accel, rng.normal(0, 1e-3, 3))), ("127.0.0.1", port))
            time.sleep(max(0.0, start + i / rate_hz / speed - time.monotonic()))


def test_phase_badge_says_waiting_then_starting_then_the_phase(launch_browser, tmp_path):
    port = free_udp_port()
    station = start_station(
        ["serve", "--source", f"udpin:127.0.0.1:{port}", "--no-viser"]
        + ["--record", str(tmp_path), "--flights", str(tmp_path)],
        cwd=tmp_path,
    )
    page = launch_browser().new_page()
    try:
        page.goto(station.url)
        badge = page.locator("#phase")
        wait_for(lambda: badge.inner_text() == "waiting for IMU", what="'waiting for IMU' before any sample")
        send_pad_imu(port, 1.0, 0.05)  # 20 samples: far too few to align on
        wait_for(lambda: badge.inner_text() == "estimator starting…", what="'estimator starting…'")
        assert "compiles" in badge.get_attribute("title")
        send_pad_imu(port, 1.05, 8.0)
        wait_for(lambda: badge.inner_text() == "pad", timeout_s=60, what="the phase once states arrive")
    finally:
        page.close()
        station.stop()
