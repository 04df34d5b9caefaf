"""Two vehicles through the whole station, and a vehicle whose input the estimator cannot use.

Booster and sustainer (replay/sim/fleet.py: two simulated flights, system ids 1 and 2, their
packets interleaved in one tlog) are replayed and sent live over UDP: each vehicle gets its own
estimator process, its own state and events frames (the other's carry ``vehicle``), and its
estimate follows its own truth — apogee height and time within the single-vehicle tests'
tolerances. The real copter radio log (tests/data/tlog/dronekit_flight_cut.tlog: RAW_IMU at ~2 Hz,
HEARTBEAT quadrotor) is flagged, and its frames carry the vehicle's own ATTITUDE and
GLOBAL_POSITION_INT as pymavlink reads them from the file.
"""

from __future__ import annotations

import math

import httpx
import numpy as np
import pytest
from pymavlink import mavutil
from stationkit import REPO, FrameReader, running_station, send_tlog, wait_until, ws_url

from replay.sim.fleet import booster_and_sustainer
from server.station import StationConfig

DRONEKIT = REPO / "tests" / "data" / "tlog" / "dronekit_flight_cut.tlog"


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    return booster_and_sustainer(tmp_path_factory.mktemp("fleet") / "fleet.tlog", imu_rate_hz=100.0)


def key_of(frame: dict) -> tuple[int, int] | None:
    v = frame.get("vehicle")
    return None if v is None else (v["system_id"], v["component_id"])


def final_events(reader: FrameReader, key, timeout_s: float = 120.0) -> dict:
    """The vehicle's events once it has landed (``key`` None: the primary's frames, without ``vehicle``)."""
    frame = reader.wait_for(
        lambda f: f["type"] == "events" and key_of(f) == key and f["events"]["landing_s"] is not None,
        timeout_s=timeout_s,
    )
    return frame["events"]


def check_follows_truth(events: dict, truth: dict, who: str) -> None:
    """The single-vehicle tests' tolerances (tests/integration/test_station_flight.py)."""
    assert abs(events["liftoff_s"] - truth["liftoff_s"]) < 0.2, (who, events["liftoff_s"], truth["liftoff_s"])
    assert abs(events["apogee_s"] - truth["apogee_s"]) < 0.5, (who, events["apogee_s"], truth["apogee_s"])
    assert events["apogee_m"] == pytest.approx(truth["apogee_m"], rel=0.05), (who, events, truth)


def test_replay_of_booster_and_sustainer_estimates_each_on_its_own(tmp_path, fleet) -> None:
    sustainer, booster = fleet.flights[(1, 1)].truth.events, fleet.flights[(2, 1)].truth.events
    assert booster["apogee_m"] < 0.6 * sustainer["apogee_m"], "two different flights"
    config = StationConfig(
        replay_file=fleet.tlog, flights_dir=tmp_path / "flights", speed=4.0, hindsight_events=False
    )
    with running_station(config) as gs:
        reader = FrameReader(ws_url(gs))
        try:
            primary = final_events(reader, None)
            other = final_events(reader, (2, 1))
            status = httpx.get(gs.url + "api/status").json()
            workers = {gs.station.worker.pid, gs.station.others[(2, 1)].worker.pid}
        finally:
            reader.close()
    check_follows_truth(primary, sustainer, "sustainer (primary)")
    check_follows_truth(other, booster, "booster (other)")
    states = reader.states()
    theirs = [f for f in states if key_of(f) == (2, 1)]
    ours = [f for f in states if key_of(f) is None]
    assert theirs and ours, "state frames of both vehicles"
    assert {key_of(f) for f in states} == {None, (2, 1)}
    assert max(f["altitude_m"] for f in theirs) == pytest.approx(booster["apogee_m"], rel=0.05)
    assert max(f["altitude_m"] for f in ours) == pytest.approx(sustainer["apogee_m"], rel=0.05)
    assert len(workers) == 2 and None not in workers, "one estimator process per vehicle"
    rows = status["vehicles"]
    assert [(r["system_id"], r["component_id"], r["primary"]) for r in rows] == [(1, 1, True), (2, 1, False)]
    assert rows[1]["events"]["apogee_m"] == pytest.approx(booster["apogee_m"], rel=0.05)
    assert all(r["input_check"]["usable"] for r in rows), rows
    assert status["vehicle"]["system_id"] == 1, "/api/status vehicle is the primary, as before"
    assert status["vehicle_limit"] == {"max": 4, "refused": [], "message": None}
    assert status["events"]["apogee_m"] == pytest.approx(sustainer["apogee_m"], rel=0.05)


def test_a_seek_in_a_two_vehicle_replay_resumes_each_vehicle_from_its_checkpoint_runner(
    tmp_path, fleet
) -> None:
    """Each vehicle's estimator has a checkpoint runner (server/checkpoint_runner.py) over its own
    samples: paused at the start, the runners fill each worker's checkpoints over the whole file,
    and a seek far forward brings both vehicles' states at the cursor."""
    config = StationConfig(
        replay_file=fleet.tlog, flights_dir=tmp_path / "flights", start_paused=True, hindsight_events=False
    )
    with running_station(config) as gs:
        st = gs.station
        runners = [st.checkpoints, *st.other_checkpoints]
        assert len(runners) == 2
        wait_until(lambda: all(r.done for r in runners), timeout_s=120, what="both checkpoint runners done")
        assert [r.note for r in runners] == [None, None]
        other = st.others[(2, 1)]
        assert other.worker.status()["checkpoints"] >= len(other.history) // 500 >= 2, (
            "the runner's checkpoints are in the other vehicle's worker, which has run no sample yet"
        )
        reader = FrameReader(ws_url(gs))
        try:
            last_s = other.history.time_of(len(other.history) - 1)  # the booster's log ends first
            cursor = 0.8 * last_s
            assert httpx.post(gs.url + "api/replay/seek", json={"time_s": cursor}).status_code == 200
            for key in (None, (2, 1)):
                reader.wait_for(
                    lambda f, k=key: (
                        f["type"] == "state" and key_of(f) == k and abs(f["time_s"] - cursor) < 0.05
                    ),
                    timeout_s=30,
                )
        finally:
            reader.close()


@pytest.mark.slow
def test_live_booster_and_sustainer_over_udp(tmp_path, fleet) -> None:
    sustainer, booster = fleet.flights[(1, 1)].truth.events, fleet.flights[(2, 1)].truth.events
    config = StationConfig(sources=("udpin:127.0.0.1:0",), flights_dir=tmp_path / "flights")
    with running_station(config) as gs:
        reader = FrameReader(ws_url(gs))
        try:
            sender = send_tlog(fleet.tlog, gs.station.sources[1].address[1], speed=5.0)
            assert sender.wait(120) == 0
            primary = final_events(reader, None)
            other = final_events(reader, (2, 1))
            status = httpx.get(gs.url + "api/status").json()
        finally:
            reader.close()
    check_follows_truth(primary, sustainer, "sustainer (primary)")
    check_follows_truth(other, booster, "booster (other)")
    rows = {(r["system_id"], r["component_id"]): r for r in status["vehicles"]}
    assert set(rows) == {(1, 1), (2, 1)} and rows[(1, 1)]["primary"]
    assert rows[(2, 1)]["samples"] > 0 and rows[(2, 1)]["worker"]["alive"]
    assert rows[(2, 1)]["phase"] == "landed"


def pymavlink_messages(path, mtype: str) -> list:
    conn = mavutil.mavlink_connection(str(path), robust_parsing=True)
    out = []
    while (msg := conn.recv_match(type=mtype)) is not None:
        if (msg.get_srcSystem(), msg.get_srcComponent()) == (1, 1):
            out.append(msg)
    return out


def flagged_frames(reader: FrameReader) -> list[dict]:
    """State frames that say the input is not usable, with the IMU rate known and the own estimate."""
    return [
        f
        for f in reader.states()
        if f["input_check"]
        and not f["input_check"]["usable"]
        and f["input_check"]["imu_rate_hz"] is not None
        and f["vehicle_own"]
    ]


def test_a_copter_radio_log_is_flagged_and_shows_its_own_attitude_and_position(tmp_path) -> None:
    attitude = {round(m.time_boot_ms * 1e-3, 3): m for m in pymavlink_messages(DRONEKIT, "ATTITUDE")}
    position = {
        round(m.time_boot_ms * 1e-3, 3): m for m in pymavlink_messages(DRONEKIT, "GLOBAL_POSITION_INT")
    }
    config = StationConfig(
        replay_file=DRONEKIT, flights_dir=tmp_path / "flights", speed=4.0, hindsight_events=False
    )
    with running_station(config) as gs:
        reader = FrameReader(ws_url(gs))
        try:
            wait_until(
                lambda: len(flagged_frames(reader)) >= 5,
                timeout_s=60,
                what="flagged state frames with the vehicle's own estimate and the IMU rate measured",
            )
            status = httpx.get(gs.url + "api/status").json()
        finally:
            reader.close()
    check = status["input_check"]
    assert check["usable"] is False and check["mav_type_name"] == "quadrotor"
    assert {r["code"] for r in check["reasons"]} == {"imu_too_slow", "not_a_rocket"}
    assert check["imu_rate_hz"] < 5
    assert status["vehicles"][0]["input_check"]["usable"] is False
    flagged = flagged_frames(reader)
    compared = 0
    for f in flagged:
        own = f["vehicle_own"]
        msg = attitude.get(own.get("attitude_time_s"))
        if msg is not None:
            assert own["roll_deg"] == pytest.approx(math.degrees(msg.roll), abs=0.02)
            assert own["pitch_deg"] == pytest.approx(math.degrees(msg.pitch), abs=0.02)
            assert own["yaw_deg"] == pytest.approx(math.degrees(msg.yaw) % 360.0, abs=0.02)
            compared += 1
        pos = position.get(own.get("position_time_s"))
        if pos is not None:
            assert own["relative_alt_m"] == pytest.approx(pos.relative_alt * 1e-3, abs=0.01)
            assert own["lat_deg"] == pytest.approx(pos.lat * 1e-7, abs=1e-7)
            assert own["climb_mps"] == pytest.approx(-pos.vz * 0.01, abs=0.01)
            assert own["ground_speed_mps"] == pytest.approx(np.hypot(pos.vx, pos.vy) * 0.01, abs=0.01)
        assert f["recovery"] is None or f["recovery"]["landing"] is None, "no landing point from our estimate"
    assert compared >= 3, f"frames matched to the file's ATTITUDE: {compared}"
