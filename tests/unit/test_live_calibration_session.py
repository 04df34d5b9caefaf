"""LiveCalibration (server/calibration_live.py): the bounded ring, pose progress, solve and save."""

from __future__ import annotations

import json

import numpy as np
import pytest

from estimator.calibration.fit import Calibration
from estimator.calibration.static_detect import AXIS_POSES
from estimator.samples import ImuSample
from replay.sim.calibration_poses import simulate_calibration_session
from server.calibration_live import LiveCalibration

ERRORS = {
    "g_matrix": np.eye(3) + np.array([[0.01, -0.006, 0.004], [0.005, -0.012, 0.008], [-0.004, 0.002, 0.015]]),
    "accel_bias_mps2": np.array([0.2, -0.1, 0.25]),
    "gyro_bias_rps": np.radians([0.3, -0.2, 0.4]),
}


def feed(session: LiveCalibration, log, *, source_id: int = 0, until_s: float = np.inf) -> None:
    for t, a, w in zip(log.imu_time_s, log.accel_mps2, log.gyro_rps, strict=True):
        if t <= until_s:
            session.add(ImuSample(time_s=float(t), accel_mps2=a, gyro_rps=w, source_id=source_id))


def test_poses_tick_off_in_order_and_the_solve_matches_the_truth(tmp_path) -> None:
    log, truth = simulate_calibration_session(hold_s=4.0, move_s=2.0, seed=2, **ERRORS)
    session = LiveCalibration()
    assert session.live(fresh=True)["done"] == 0 and session.live(fresh=True)["accel_mps2"] is None
    done = []
    for _, stop in truth.pose_times_s:
        feed(session, log, until_s=stop)
        live = session.live(fresh=True)
        done.append([p["pose"] for p in live["poses"] if p["done"]])
    assert done == [list(AXIS_POSES[: i + 1]) for i in range(6)], done
    assert live["still"] and live["current_pose"] == "-z"
    result = session.solve()
    assert result["ok"], result["problems"]
    g_err = np.abs(np.array(result["calibration"]["G"]) - truth.g_matrix).max()
    assert g_err < 2e-3, f"G off by {g_err:.2e}"
    path = session.save(tmp_path / "cals")
    back = Calibration.from_dict(json.loads(path.read_text()))
    assert np.allclose(back.accel.g_matrix, result["calibration"]["G"])
    assert json.loads(path.read_text())["session"]["method"] == "six-position"
    assert session.save(tmp_path / "cals") != path  # a second save never overwrites the first


def test_the_ring_keeps_the_newest_samples_and_skips_bad_times() -> None:
    session = LiveCalibration(capacity=50)
    a, w = np.array([0.0, 0.0, 9.8]), np.zeros(3)
    for i in range(120):
        session.add(ImuSample(time_s=i * 0.01, accel_mps2=a, gyro_rps=w))
    session.add(ImuSample(time_s=0.5, accel_mps2=a, gyro_rps=w))  # back in time: skipped
    session.add(ImuSample(time_s=5.0, accel_mps2=a * 0, gyro_rps=w, source_id=1))  # a second IMU: ignored
    rows, n = session._snapshot()
    assert n == 120 and len(rows) == 50 and np.allclose(rows[:, 0], np.arange(70, 120) * 0.01)
    live = session.live(fresh=True)
    assert live["dropped"] == 70 and live["skipped"] == 1 and live["kept"] == 50
    session.reset()
    assert session.live(fresh=True)["samples"] == 0 and session.result is None


def test_a_tilted_pose_does_not_tick_and_a_bad_session_cannot_be_saved(tmp_path) -> None:
    up = np.array([np.sin(np.radians(12)), 0.0, np.cos(np.radians(12))])  # +z tilted 12° towards x
    log, _ = simulate_calibration_session(["+x", up], hold_s=4.0, move_s=2.0, seed=1)
    session = LiveCalibration()
    feed(session, log)
    live = session.live(fresh=True)
    assert [p["pose"] for p in live["poses"] if p["done"]] == ["+x"], live["poses"]
    assert live["current_pose"] == "+z" and live["current_off_axis_deg"] > 10
    with pytest.raises(ValueError, match="solve the session first"):
        session.save(tmp_path)
    result = session.solve()
    assert not result["ok"] and "missing" in result["problems"][0]
    with pytest.raises(ValueError, match="rejected, nothing to save: pose"):
        session.save(tmp_path)


def test_many_polls_share_one_computation() -> None:
    session = LiveCalibration(min_refresh_s=60.0)
    a, w = np.array([0.0, 0.0, 9.8]), np.zeros(3)
    for i in range(100):
        session.add(ImuSample(time_s=i * 0.01, accel_mps2=a, gyro_rps=w))
    first = session.live()
    session.add(ImuSample(time_s=2.0, accel_mps2=a, gyro_rps=w))
    assert session.live() is first and first["samples"] == 100  # within min_refresh_s: the cached answer
    assert session.live(fresh=True)["samples"] == 101
