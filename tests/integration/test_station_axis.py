"""The station hands the axis the estimator detects on the pad to the 3D scene, and gives replay
frames a sample age (how far the newest sample released lies behind the replay cursor)."""

from __future__ import annotations

import numpy as np
import pytest
from stationkit import FrameReader, running_station, wait_until, ws_url

from server.station import StationConfig


@pytest.fixture(scope="module")
def sideways_imu_flight(tmp_path_factory):
    """The model rocket with its IMU mounted so that the nose is −y (not the scene's default +x)."""
    from replay.mavio.encode import write_sensor_log
    from replay.sim.simulate import simulate

    flight = simulate("model", seed=7, axis="-y", pad_time_s=4.0, imu_rate_hz=400.0)
    path = tmp_path_factory.mktemp("axis") / "sideways.tlog"
    write_sensor_log(flight.log, path)
    return flight, path


def test_detected_axis_reaches_the_scene_and_replay_frames_have_a_sample_age(tmp_path, sideways_imu_flight):
    flight, tlog = sideways_imu_flight
    liftoff_s = flight.truth.events["liftoff_s"]
    config = StationConfig(
        replay_file=tlog, flights_dir=tmp_path / "flights", speed=2.0, hindsight_events=False
    )
    with running_station(config, viser=True) as gs:
        assert gs.scene is not None, "the viser scene runs"
        assert np.allclose(gs.scene.rocket_axis_b, (1.0, 0.0, 0.0)), "created before the axis is known"
        reader = FrameReader(ws_url(gs))
        try:
            wait_until(
                lambda: any(f["time_s"] > liftoff_s + 1.0 for f in reader.states()),
                timeout_s=40,
                what="state frames a second after liftoff",
            )
            wait_until(
                lambda: np.allclose(gs.scene.rocket_axis_b, (0.0, -1.0, 0.0), atol=1e-6),
                timeout_s=5,
                what=f"the scene drawn along the detected -y axis (is {gs.scene.rocket_axis_b})",
            )
        finally:
            reader.close()
    states = reader.states()
    boost = [f for f in states if liftoff_s + 0.2 < f["time_s"] < liftoff_s + 0.8]
    assert boost and all(f["accel_mps2"] > 20 for f in boost), [f["accel_mps2"] for f in boost]
    ages = np.array([f["sample_age_s"] for f in states], dtype=float)
    assert np.all(np.isfinite(ages)), f"{np.count_nonzero(~np.isfinite(ages))} frames without a sample age"
    # 400 Hz IMU, frames at <= 60 Hz: the newest sample is at most a few sample periods behind the cursor
    assert np.all(ages >= 0) and np.median(ages) < 0.01 and ages.max() < 0.1, (np.median(ages), ages.max())
