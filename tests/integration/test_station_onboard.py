"""The flight computer's own estimate and attitude reach the browser beside ours.

A real CATS flight (tests/data/cats_hedy_cut) goes through ``apogee import`` into a tlog, the
station replays it, and the state frames' ``onboard`` values are compared with what
:func:`replay.importers.read_onboard_reference` reads from the same tlog. The real ArduPilot log
(tests/data/tlog/dronekit_flight_cut.tlog) carries ATTITUDE: the frames' ``vehicle_q_nb`` must be
the vehicle's own attitudes (:func:`replay.mavio.decode.read_vehicle_attitude`).
"""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest
from stationkit import REPO, TOY, FrameReader, running_station, wait_until, ws_url

from replay.importers import read_onboard_reference
from replay.mavio.decode import read_vehicle_attitude
from server.station import StationConfig

DATA = REPO / "tests" / "data"
COLUMNS = {
    "altitude_m": "height_m",
    "vertical_speed_mps": "vertical_speed_mps",
    "tilt_deg": "tilt_deg",
    "accel_mps2": "accel_mps2",
}


@pytest.fixture(scope="module")
def hedy_tlog(tmp_path_factory):
    out = tmp_path_factory.mktemp("onboard") / "hedy.tlog"
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "server.cli.main",
            "import",
            "cats",
            str(DATA / "cats_hedy_cut"),
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=REPO,
        env={**os.environ, "NO_COLOR": "1"},
    )
    assert result.returncode == 0, result.stderr
    return out


def _reference_at(ref, column: str, time_s: float):
    """The newest reported value of ``column`` at or before ``time_s`` (None if none)."""
    values = getattr(ref, column)
    rows = np.nonzero(ref.time_s <= time_s + 1e-9)[0]
    rows = rows[values[rows] != ""] if column == "state" else rows[np.isfinite(values[rows])]
    return None if len(rows) == 0 else values[rows[-1]]


def test_state_frames_carry_the_onboard_estimate_of_the_same_time(tmp_path, hedy_tlog) -> None:
    ref = read_onboard_reference(hedy_tlog)
    assert len(ref) > 100, "the imported CATS flight has an onboard reference stream"
    config = StationConfig(
        replay_file=hedy_tlog, flights_dir=tmp_path / "flights", speed=4.0, hindsight_events=False
    )
    with running_station(config) as gs:
        reader = FrameReader(ws_url(gs))
        try:
            wait_until(
                lambda: any(f["onboard"] and f["time_s"] > 12.0 for f in reader.states()),
                timeout_s=60,
                what="state frames with onboard values 12 s into the CATS flight",
            )
        finally:
            reader.close()
    frames = [f for f in reader.states() if f["onboard"] is not None]
    assert len(frames) > 20, f"{len(frames)} state frames with onboard values"
    lags = []
    for f in frames:
        ob, t = f["onboard"], f["time_s"]
        assert ob["time_s"] <= t + 1e-6, f"onboard time {ob['time_s']} is after the state's {t}"
        lags.append(t - ob["time_s"])
        at = ob["time_s"]  # the values must be the flight computer's at that time
        for key, column in COLUMNS.items():
            expected = _reference_at(ref, column, at)
            if expected is None:
                assert ob[key] is None, f"{key} at {at}: {ob[key]}, the reference has none yet"
            else:
                assert ob[key] == pytest.approx(float(expected), rel=1e-6, abs=1e-6), (
                    f"{key} at {at} s: frame {ob[key]}, reference {expected}"
                )
        assert ob["state"] == _reference_at(ref, "state", at), f"state at {at}: {ob['state']}"
    # the reference rows are 50 ms apart (20 Hz): the onboard values shown are of the same instant
    assert float(np.median(lags)) <= 0.06, f"median lag of onboard behind the state {np.median(lags):.3f} s"
    assert len({f["onboard"]["time_s"] for f in frames}) > 0.8 * len(frames), (
        "onboard values follow the replay"
    )
    high = [f for f in frames if f["time_s"] > 10.0]
    assert high and all(f["onboard"]["altitude_m"] > 500 for f in high), "onboard height in flight"


def test_state_frames_carry_the_vehicles_own_attitude(tmp_path) -> None:
    tlog = DATA / "tlog" / "dronekit_flight_cut.tlog"
    att_t, att_q = read_vehicle_attitude(tlog)
    config = StationConfig(
        replay_file=tlog,
        flights_dir=tmp_path / "flights",
        speed=10.0,
        estimator_factory=TOY,
        hindsight_events=False,
    )
    with running_station(config) as gs:
        reader = FrameReader(ws_url(gs))
        try:
            wait_until(
                lambda: sum(f["vehicle_q_nb"] is not None for f in reader.states()) > 5,
                timeout_s=30,
                what="state frames with the vehicle's attitude",
            )
        finally:
            reader.close()
    qs = [np.asarray(f["vehicle_q_nb"]) for f in reader.states() if f["vehicle_q_nb"] is not None]
    for q in qs:
        err = np.min(np.linalg.norm(att_q - q, axis=1))
        assert err < 1e-5, f"frame's vehicle_q_nb {q} is none of the vehicle's ATTITUDE (nearest {err:.2e})"
        assert math.isclose(float(np.linalg.norm(q)), 1.0, abs_tol=1e-5)
