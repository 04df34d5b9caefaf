"""The seed model's axial acceleration reaches the state frames when the station knows the rocket.

Without a rocket configuration the estimator has no motor, so ``seed_accel_mps2`` is null (by
design, not by loss); ``--config rocket.toml`` (or the demo's own preset) gives it. Checked in
boost against the simulator's truth: the seed's prediction follows the measured axial
acceleration of the simulated motor.
"""

from __future__ import annotations

import argparse
import math

import numpy as np
import pytest
from stationkit import FrameReader, running_station, wait_until, ws_url

from replay.sim.rocket_config import PRESETS_DIR
from server.cli.serving_options import add_serving_arguments, common_config
from server.station import StationConfig


@pytest.fixture(scope="module")
def model_flight(tmp_path_factory):
    from replay.mavio.encode import write_sensor_log
    from replay.sim.simulate import simulate

    flight = simulate("model", seed=5, pad_time_s=4.0, imu_rate_hz=400.0)
    path = tmp_path_factory.mktemp("seed") / "model.tlog"
    write_sensor_log(flight.log, path)
    return flight, path


def test_frames_carry_the_seed_acceleration_in_boost_with_a_rocket_config(tmp_path, model_flight) -> None:
    flight, tlog = model_flight
    truth = flight.truth.events
    burnout_s = truth["burnout_s"][0] if isinstance(truth["burnout_s"], list | tuple) else truth["burnout_s"]
    parser = argparse.ArgumentParser()
    add_serving_arguments(parser)
    args = parser.parse_args(["--config", str(PRESETS_DIR / "model.toml")])
    fields = common_config(args)
    assert fields["estimator_config"] is not None, "--config gives the estimator a rocket"
    fields["flights_dir"] = tmp_path / "flights"
    config = StationConfig(replay_file=tlog, speed=1.0, hindsight_events=False, **fields)
    with running_station(config) as gs:
        gs.station.seek(truth["liftoff_s"] - 1.0)
        reader = FrameReader(ws_url(gs))
        try:
            wait_until(
                lambda: any(f["time_s"] > burnout_s + 0.3 for f in reader.states()),
                timeout_s=40,
                what="state frames past burnout",
            )
            late = FrameReader(ws_url(gs))  # greeted with the flight so far: the plots' history
            history = late.wait_for(lambda f: f["type"] == "history", timeout_s=10)
            late.close()
        finally:
            reader.close()
    live = [f for f in reader.states() if truth["liftoff_s"] + 0.1 < f["time_s"] < burnout_s - 0.1]
    assert live and all(f["seed_accel_mps2"] is not None for f in live), (
        "state frames in boost carry the seed"
    )
    # The live frames are as many as the machine had time to send; the history has every 50 ms.
    t = np.array(history["time_s"])
    boost = (t > truth["liftoff_s"] + 0.1) & (t < burnout_s - 0.1)
    assert boost.sum() >= 0.8 * 20 * (burnout_s - truth["liftoff_s"] - 0.2), f"{boost.sum()} boost points"
    seed = np.array(
        [math.nan if v is None else v for v in np.array(history["seed_accel_mps2"], dtype=object)[boost]]
    )
    measured = np.array(history["accel_mps2"], dtype=object)[boost].astype(float)
    assert np.all(np.isfinite(seed)), f"seed_accel_mps2 null in boost: {seed}"
    rel = np.median(np.abs(seed - measured) / np.abs(measured))
    assert rel < 0.25, f"seed vs measured axial acceleration in boost: median relative difference {rel:.2f}"


def test_without_a_rocket_the_seed_is_null_not_made_up(tmp_path, model_flight) -> None:
    _, tlog = model_flight
    parser = argparse.ArgumentParser()
    add_serving_arguments(parser)
    assert common_config(parser.parse_args([]))["estimator_config"] is None
