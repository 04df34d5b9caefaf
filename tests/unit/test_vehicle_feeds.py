"""Several vehicles in one stream: the dispatcher gives each sender of IMU its own feed (the first
is the primary, as with one vehicle), caps them, and routes every message to its vehicle; a tlog
of several flights is merged in time order and a replay decodes each vehicle's samples."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from pymavlink import mavutil

from estimator.samples import GpsSample, ImuSample
from replay.mavio.encode import MavlinkEncoder, write_sensor_log
from replay.mavio.tlog import merge_tlogs, read_tlog
from server.frames import vehicle_own
from server.framing import PacketParser
from server.ingest import MAX_VEHICLES, Ingest
from server.worker import SampleHistory


def stream(senders: list[int], n_imu: int) -> tuple[list[bytes], dict[int, list[tuple[float, float]]]]:
    """Interleaved packets of ``senders`` (system ids, component 1): HEARTBEAT, then ``n_imu``
    HIGHRES_IMU each (accel x = the system id, so a sample tells whose it is) and a GPS fix.
    Returns the packets and, per sender, the (time, accel x) of its IMU samples."""
    encoders = {s: MavlinkEncoder(system_id=s, component_id=1) for s in senders}
    packets, sent = [], {s: [] for s in senders}
    for s in senders:
        packets.append(encoders[s].heartbeat(mav_type=mavutil.mavlink.MAV_TYPE_ROCKET))
    for i in range(n_imu):
        for s in senders:
            t = 1.0 + i * 0.01 + s * 1e-4
            packets.append(
                encoders[s].highres_imu(ImuSample(t, np.array([float(s), 0.0, -9.8]), np.zeros(3)))
            )
            sent[s].append((t, float(s)))
            if i == n_imu // 2:
                fix = GpsSample(t, 47.0 + s * 1e-3, 8.0, 400.0, np.zeros(3), 3, 12, 1.0, 1.5, 0.2)
                packets.append(encoders[s].gps_raw_int(fix))
    return packets, sent


def dispatched(packets: list[bytes]) -> Ingest:
    ingest = Ingest(live=True, history=SampleHistory())
    parser = PacketParser(source_id=1, datagrams=True)
    for raw in packets:
        assert ingest.sink(parser.feed(raw, time.time()))
    ingest.start()
    deadline = time.monotonic() + 10
    while ingest.dispatched < len(packets) and time.monotonic() < deadline:
        time.sleep(0.01)
    ingest.stop()
    assert ingest.dispatched == len(packets)
    return ingest


def same_imu(history: SampleHistory, sent: list[tuple[float, float]], what: str) -> None:
    """The history's IMU samples are the (time, accel x) sent, all and in order (µs rounding)."""
    samples = history.slice(history.base, len(history))
    got = [(s.time_s, float(s.accel_mps2[0])) for s in samples if isinstance(s, ImuSample)]
    assert len(got) == len(sent), what
    np.testing.assert_allclose(np.array(got), np.array(sent), atol=1e-6, err_msg=what)


def test_each_sender_of_imu_gets_its_own_feed_up_to_the_cap() -> None:
    senders = [7, 3, 9, 4, 5, 6]  # 6 vehicles: the first 4 estimated, in the order first heard
    packets, sent = stream(senders, n_imu=40)
    ingest = dispatched(packets)
    assert ingest.decoder.vehicle == (7, 1), "the first to send IMU is the primary"
    assert list(ingest.others) == [(3, 1), (9, 1), (4, 1)]
    assert 1 + len(ingest.others) == MAX_VEHICLES
    assert set(ingest.refused) == {(5, 1), (6, 1)}
    assert ingest.refused[(5, 1)] == 40 + 1, "every IMU and GPS message of a refused vehicle counted"
    same_imu(ingest.history, sent[7], "the primary's history holds its samples only")
    for key, feed in ingest.others.items():
        same_imu(feed.history, sent[key[0]], f"vehicle {key}: its own samples")
        assert feed.gps["lat_deg"] == pytest.approx(47.0 + key[0] * 1e-3), "its own GPS fix"
        assert feed.check.mav_type == mavutil.mavlink.MAV_TYPE_ROCKET
        assert feed.check.imu_rate_hz == pytest.approx(100.0, rel=1e-3)
    assert ingest.gps["lat_deg"] == pytest.approx(47.007)


def test_one_vehicle_is_as_before() -> None:
    packets, sent = stream([1], n_imu=30)
    ingest = dispatched(packets)
    assert ingest.decoder.vehicle == (1, 1) and ingest.others == {} and ingest.refused == {}
    same_imu(ingest.history, sent[1], "the one vehicle's samples")


def test_a_ground_station_heartbeat_is_no_vehicle() -> None:
    gcs = MavlinkEncoder(system_id=255, component_id=190)
    packets, _ = stream([1, 2], n_imu=20)
    packets.insert(0, gcs.heartbeat(mav_type=mavutil.mavlink.MAV_TYPE_GCS))
    packets.append(gcs.heartbeat(mav_type=mavutil.mavlink.MAV_TYPE_GCS))
    ingest = dispatched(packets)
    assert list(ingest.others) == [(2, 1)]
    assert ingest.check.mav_type == mavutil.mavlink.MAV_TYPE_ROCKET, "the vehicle's type, not the GCS's"


def test_merged_tlog_keeps_every_record_in_time_order(tmp_path) -> None:
    from replay.sim.simulate import simulate

    parts = []
    for sysid, pad in ((1, 1.0), (2, 2.5)):
        flight = simulate("model", seed=sysid, pad_time_s=pad, imu_rate_hz=50.0)
        parts.append(tmp_path / f"v{sysid}.tlog")
        write_sensor_log(flight.log, parts[-1], system_id=sysid)
    out = tmp_path / "both.tlog"
    n = merge_tlogs(parts, out)
    merged = [(r.timestamp_us, r.raw) for r in read_tlog(out)]
    each = [[(r.timestamp_us, r.raw) for r in read_tlog(p)] for p in parts]
    assert n == len(merged) == sum(len(e) for e in each)
    stamps = [ts for ts, _ in merged]
    assert stamps == sorted(stamps)
    for sysid, records in zip((1, 2), each, strict=True):
        mine = [(ts, raw) for ts, raw in merged if raw[5 if raw[0] == 0xFD else 3] == sysid]
        assert mine == records, f"system {sysid}'s records, all and in their order"


def test_replay_data_decodes_each_vehicle_on_the_primarys_clock(tmp_path) -> None:
    from replay.sim.fleet import booster_and_sustainer
    from server.replay_control import ReplayData

    fleet = booster_and_sustainer(tmp_path / "fleet.tlog", imu_rate_hz=50.0)
    data = ReplayData.load(fleet.tlog)
    assert list(data.others) == [(2, 1)]
    samples, clock = data.others[(2, 1)]
    imu = [s for s in samples if isinstance(s, ImuSample)]
    booster = fleet.flights[(2, 1)]
    assert len(imu) == len(booster.log.imu_time_s)
    assert [s.time_s for s in imu] == pytest.approx(booster.log.imu_time_s.tolist(), abs=1e-6)
    assert clock == sorted(clock), "released in file order, on the primary's time axis"
    primary_imu = [s for s in data.samples if isinstance(s, ImuSample)]
    assert len(primary_imu) == len(fleet.flights[(1, 1)].log.imu_time_s)
    # both vehicles' clocks start at 0 s: the replay clock at a booster sample is its own time ± a period
    for s, t in zip(samples, clock, strict=True):
        if isinstance(s, ImuSample) and s.time_s < fleet.flights[(1, 1)].log.imu_time_s[-1]:
            assert abs(t - s.time_s) <= 0.021


def test_vehicle_own_is_the_attitude_in_degrees_and_the_position_as_sent() -> None:
    roll, pitch, yaw = math.radians(10.0), math.radians(-20.0), math.radians(250.0)
    from replay.mavio.decode import euler_zyx_to_q_nb

    q = euler_zyx_to_q_nb(np.array([[roll, pitch, yaw]]))[0]
    position = {
        "time_s": 12.0,
        "lat_deg": -35.36,
        "lon_deg": 149.165,
        "alt_m": 600.0,
        "relative_alt_m": 46.0,
        "vel_ned_mps": [3.0, 4.0, -1.5],
        "heading_deg": 53.1,
    }
    own = vehicle_own(q, 11.9, position, (30.0, -40.0))
    assert own["roll_deg"] == pytest.approx(10.0, abs=0.01)
    assert own["pitch_deg"] == pytest.approx(-20.0, abs=0.01)
    assert own["yaw_deg"] == pytest.approx(250.0, abs=0.01)
    assert own["ground_speed_mps"] == pytest.approx(5.0) and own["climb_mps"] == pytest.approx(1.5)
    assert own["relative_alt_m"] == 46.0 and own["north_m"] == 30.0 and own["east_m"] == -40.0
    assert vehicle_own(None, None, None, None) is None
    assert set(vehicle_own(q, 1.0, None, None)) == {"roll_deg", "pitch_deg", "yaw_deg", "attitude_time_s"}


def test_where_the_input_is_unusable_the_scene_draws_the_vehicles_own_attitude_and_position() -> None:
    from estimator.state import FlightState, Phase
    from server.publish import own_state

    ours = FlightState(
        time_s=5.0,
        q_nb=np.array([1.0, 0.0, 0.0, 0.0]),
        pos_ned_m=np.array([0.0, 0.0, 1224.0]),  # "pad at −1224 m"
        vel_ned_mps=np.zeros(3),
        phase=Phase.BOOST,
        tilt_deg=0.0,
        tilt_sigma_deg=3.0,
        predicted_apogee_m=900.0,
    )
    q = np.array([0.9, 0.1, 0.2, 0.37])
    q /= np.linalg.norm(q)
    drawn = own_state(ours, q, {"north_m": 33.6, "east_m": 16.9, "relative_alt_m": 46.0})
    assert np.allclose(drawn.q_nb, q) and np.allclose(drawn.pos_ned_m, (33.6, 16.9, -46.0))
    assert (
        drawn.phase == Phase.PAD and math.isnan(drawn.tilt_sigma_deg) and math.isnan(drawn.predicted_apogee_m)
    )
    assert drawn.time_s == 5.0 and ours.phase == Phase.BOOST, "ours is left as it was"
    kept = own_state(ours, None, None)
    assert np.allclose(kept.q_nb, ours.q_nb) and np.allclose(kept.pos_ned_m, ours.pos_ned_m)


def test_the_status_lists_the_vehicles_and_says_which_are_beyond_the_limit(tmp_path) -> None:
    """/api/status of a station whose dispatcher heard six senders of IMU (not started: no workers)."""
    from server.station import Station, StationConfig

    station = Station(StationConfig(sources=("udpin:127.0.0.1:0",), flights_dir=tmp_path))
    packets, _ = stream([7, 3, 9, 4, 5, 6], n_imu=20)
    parser = PacketParser(source_id=1, datagrams=True)
    for raw in packets:
        station.ingest.sink(parser.feed(raw, time.time()))
    station.ingest.start()
    deadline = time.monotonic() + 10
    while station.ingest.dispatched < len(packets) and time.monotonic() < deadline:
        time.sleep(0.01)
    station.ingest.stop()
    for key, feed in station.ingest.others.items():
        station.others._add(key, feed, feed.history)
    status = station.status()
    rows = status["vehicles"]
    assert [(r["system_id"], r["primary"]) for r in rows] == [(7, True), (3, False), (9, False), (4, False)]
    assert [r["samples"] for r in rows] == [21, 21, 21, 21], "20 IMU samples and a GPS fix each"
    limit = status["vehicle_limit"]
    assert limit["max"] == MAX_VEHICLES and [r["system_id"] for r in limit["refused"]] == [5, 6]
    assert "5/1, 6/1 not estimated" in limit["message"] and "beyond the 4" in limit["message"]
    assert status["vehicle"]["system_id"] == 7 and status["input_check"]["usable"] is True
