"""The guided calibration live: a six-pose session sent over UDP, each pose ticks off, solve, save, apply.

A real ground station on loopback (the toy estimator), the sender process playing a synthetic
session (replay.sim.calibration_poses) encoded as MAVLink (replay.mavio.encode), and the HTTP API.
"""

from __future__ import annotations

import json
from pathlib import Path

import httpx
import numpy as np
from stationkit import TOY, running_station, send_tlog, wait_until

from estimator.calibration.fit import Calibration
from estimator.calibration.static_detect import AXIS_POSES
from estimator.samples import SensorLog
from replay.mavio.encode import write_sensor_log
from replay.sim.calibration_poses import simulate_calibration_session
from server.station import StationConfig

ERRORS = {
    "g_matrix": np.eye(3) + np.array([[0.018, -0.01, 0.004], [0.008, -0.015, 0.012], [-0.006, 0.003, 0.02]]),
    "accel_bias_mps2": np.array([0.25, -0.3, 0.2]),
    "gyro_bias_rps": np.radians([0.4, -0.5, 0.3]),
}


def session_tlog(path: Path, poses=AXIS_POSES, *, offset_s: float = 0.0, seed: int = 3):
    """A calibration session as a tlog (vehicle times shifted by ``offset_s``), and its truth."""
    log, truth = simulate_calibration_session(poses, hold_s=5.0, move_s=2.0, seed=seed, **ERRORS)
    log = SensorLog(imu_time_s=log.imu_time_s + offset_s, accel_mps2=log.accel_mps2, gyro_rps=log.gyro_rps)
    write_sensor_log(log, path)
    return truth


def config(tmp_path: Path) -> StationConfig:
    return StationConfig(
        sources=("udpin:127.0.0.1:0",), flights_dir=tmp_path / "flights", estimator_factory=TOY, record=False
    )


def test_six_poses_tick_off_then_solve_save_and_apply(tmp_path) -> None:
    tlog = tmp_path / "session.tlog"
    truth = session_tlog(tlog)
    with running_station(config(tmp_path)) as gs:
        api = gs.url + "api/calibration/"
        port = gs.station.sources[1].address[1]
        sender = send_tlog(tlog, port, speed=10.0)
        seen_done: list[int] = []

        def progress() -> bool:
            live = httpx.get(api + "live").json()
            seen_done.append(live["done"])
            return live["done"] == 6

        wait_until(progress, timeout_s=30, what="all six poses ticked off")
        assert sender.wait(30) == 0
        live = httpx.get(api + "live").json()
        assert [p["pose"] for p in live["poses"]] == list(AXIS_POSES)
        assert all(p["done"] and p["held_s"] >= 2.0 for p in live["poses"]), live["poses"]
        assert len(set(seen_done)) >= 3, f"poses should tick off one by one, saw done counts {seen_done}"
        # Raw, uncorrected: the last pose (-z up) reads G·(0, 0, -g) + b.
        expected_raw = ERRORS["g_matrix"] @ np.array([0.0, 0.0, -9.80665]) + ERRORS["accel_bias_mps2"]
        assert np.allclose(live["accel_mps2"], expected_raw, atol=0.03), (live["accel_mps2"], expected_raw)
        assert live["still"] and live["current_pose"] == "-z" and live["active"] is None

        result = httpx.post(api + "solve").json()
        assert result["ok"] and result["verdict"] == "GOOD", result["problems"]
        cal = result["calibration"]
        g_err = np.abs(np.array(cal["G"]) - truth.g_matrix).max()
        b_err = np.abs(np.array(cal["bias_mps2"]) - truth.accel_bias_mps2).max()
        bg_err = np.degrees(np.abs(np.array(cal["gyro_bias_rps"]) - truth.gyro_bias_rps).max())
        assert g_err < 2e-3, f"G off by {g_err:.2e} (limit 2e-3)"
        assert b_err < 0.01, f"b off by {b_err:.4f} m/s² (limit 0.01)"
        assert bg_err < 0.01, f"gyro bias off by {bg_err:.4f} °/s (limit 0.01)"
        assert sorted(p["pose"] for p in result["poses"]) == sorted(AXIS_POSES)
        assert all(abs(p["residual_mg"]) < 10 for p in result["poses"]), result["poses"]

        restarts = gs.station.worker.stats.restarts
        saved = httpx.post(api + "save").json()
        path = Path(saved["path"])
        assert path.parent == tmp_path / "flights" / "calibrations" and path.is_file()
        back = Calibration.from_dict(json.loads(path.read_text()))
        assert np.allclose(back.accel.g_matrix, cal["G"]) and np.allclose(
            back.accel.bias_mps2, cal["bias_mps2"]
        )
        assert httpx.get(gs.url + "api/status").json()["calibration"] == str(path)
        assert httpx.get(api + "live").json()["active"] == str(path)
        assert gs.station.calibration == json.loads(path.read_text())
        worker = gs.station.worker
        wait_until(
            lambda: worker.stats.restarts > restarts and worker.alive,
            timeout_s=15,
            what="the estimator restarted with the new calibration",
        )


def test_a_session_with_a_pose_missing_is_refused(tmp_path) -> None:
    tlog = tmp_path / "five.tlog"
    session_tlog(tlog, poses=[p for p in AXIS_POSES if p != "-y"], seed=5)
    with running_station(config(tmp_path)) as gs:
        api = gs.url + "api/calibration/"
        assert httpx.post(api + "save").status_code == 409  # nothing solved yet
        sender = send_tlog(tlog, gs.station.sources[1].address[1], speed=10.0)
        assert sender.wait(30) == 0
        wait_until(lambda: httpx.get(api + "live").json()["done"] == 5, timeout_s=10, what="five poses")
        live = httpx.get(api + "live").json()
        assert [p["pose"] for p in live["poses"] if not p["done"]] == ["-y"], live["poses"]
        result = httpx.post(api + "solve").json()
        assert not result["ok"] and result["calibration"] is None
        assert result["problems"] and result["problems"][0].startswith("pose -y missing"), result["problems"]
        refused = httpx.post(api + "save")
        assert refused.status_code == 409 and "pose -y missing" in refused.json()["detail"], refused.text
        assert httpx.get(gs.url + "api/status").json()["calibration"] is None
        assert not (tmp_path / "flights" / "calibrations").exists()
        reset = httpx.post(api + "reset").json()
        assert reset["reset"] and httpx.get(api + "live").json()["samples"] == 0


def test_calibration_control_obeys_the_token_policy(tmp_path) -> None:
    with running_station(config(tmp_path), host="0.0.0.0") as gs:
        url = f"http://127.0.0.1:{gs.port}/api/calibration/"
        assert httpx.get(url + "live").status_code == 200  # reading needs no token
        for action in ("reset", "solve", "save"):
            r = httpx.post(url + action)
            assert r.status_code == 401 and "token" in r.json()["detail"], (action, r.text)
        r = httpx.post(url + "solve", headers={"X-Apogee-Token": gs.token})
        assert r.status_code == 200 and not r.json()["ok"] and "0 IMU samples" in r.json()["problems"][0]
        with httpx.Client(base_url=f"http://127.0.0.1:{gs.port}") as browser:  # the page's cookie
            assert browser.get(f"/?token={gs.token}").status_code == 200
            assert browser.post("/api/calibration/reset").json()["reset"] is True
