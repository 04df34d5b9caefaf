"""The guided calibration page in a real headless Chromium: a live `apogee serve` hears a six-pose session.

The sender (tests/integration/mavtools.py) plays a synthetic session (replay.sim.calibration_poses,
encoded by replay.mavio.encode) over UDP; the page ticks the poses off as they are held, solves, shows
the residuals, and saves the calibration, which becomes the active one.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from browser_util import free_udp_port, start_station, wait_for

from estimator.calibration.fit import Calibration
from replay.mavio.encode import write_sensor_log
from replay.sim.calibration_poses import simulate_calibration_session

pytestmark = pytest.mark.browser
REPO = Path(__file__).resolve().parents[2]
ERRORS = {
    "g_matrix": np.eye(3) + np.array([[0.012, -0.008, 0.004], [0.006, -0.015, 0.01], [-0.005, 0.003, 0.018]]),
    "accel_bias_mps2": np.array([0.2, -0.25, 0.15]),
    "gyro_bias_rps": np.radians([0.3, -0.4, 0.2]),
}


def test_the_six_poses_tick_off_and_the_result_is_saved(launch_browser, tmp_path) -> None:
    log, truth = simulate_calibration_session(hold_s=4.0, move_s=2.0, seed=11, **ERRORS)
    tlog = tmp_path / "session.tlog"
    write_sensor_log(log, tlog)
    port = free_udp_port()
    flights = tmp_path / "flights"
    args = ["serve", "--source", f"udpin:127.0.0.1:{port}", "--no-record", "--flights", str(flights)]
    station = start_station(args, cwd=tmp_path)
    assert station is not None, "apogee serve is not built"
    page = launch_browser().new_page()
    try:
        page.goto(station.url + "calibrate.html")
        wait_for(lambda: page.evaluate("window.apogeeCal && window.apogeeCal.polls") > 0, what="a poll")
        assert page.locator(".pose").count() == 6
        assert page.locator(".pose.done").count() == 0
        assert page.locator(".pose svg").count() == 6
        sender = subprocess.Popen(
            [sys.executable, str(REPO / "tests/integration/mavtools.py"), "send", str(tlog)]
            + [f"udp:127.0.0.1:{port}", "--speed", "4"],
            cwd=REPO,
            stdout=subprocess.DEVNULL,
        )
        ticked: list[int] = []

        def all_done() -> bool:
            ticked.append(page.locator(".pose.done").count())
            return ticked[-1] == 6

        wait_for(all_done, timeout_s=25, interval_s=0.2, what="all six poses ticked off on the page")
        assert sender.wait(20) == 0
        assert len(set(ticked)) >= 4, f"the poses should tick off one by one; done counts seen {ticked}"
        assert page.locator("#cal-progress").inner_text() == "6 / 6"
        # The live numbers are the raw accelerometer: -z up reads G·(0, 0, -g) + b.
        az = float(page.locator("#g-z").inner_text())
        expected = (ERRORS["g_matrix"] @ [0.0, 0.0, -9.80665] + ERRORS["accel_bias_mps2"])[2]
        assert abs(az - expected) < 0.05, f"a_z shown {az}, raw truth {expected:.3f}"

        page.click("#solve")
        wait_for(lambda: page.locator("#verdict").inner_text() == "GOOD", what="the GOOD verdict")
        rows = page.locator("#residuals tbody tr")
        assert rows.count() == 6
        residuals = [float(rows.nth(i).locator("td").nth(4).inner_text()) for i in range(6)]
        assert all(abs(r) < 10 for r in residuals), f"residuals (mg) {residuals}"
        assert "G = " in page.locator("#solution").inner_text()
        assert page.locator("#save").is_enabled()

        page.click("#save")
        wait_for(lambda: page.locator("#saved").is_visible(), what="the saved message")
        saved = page.evaluate("window.apogeeCal.saved")
        path = Path(saved["path"])
        assert path.parent == flights / "calibrations", saved
        cal = Calibration.from_dict(json.loads(path.read_text()))
        g_err = np.abs(cal.accel.g_matrix - truth.g_matrix).max()
        assert g_err < 2e-3, f"saved G off by {g_err:.2e}"
        assert path.name in page.locator("#saved").inner_text()
        wait_for(
            lambda: path.name in page.locator("#cal-active").inner_text(), what="the active calibration badge"
        )
    finally:
        page.close()
        station.stop()
