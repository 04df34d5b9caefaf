"""What decides that the estimator cannot use a vehicle's input (replay/mavio/input_check.py), on
made-up streams and on real ones: the dronekit copter radio log (RAW_IMU at ~2 Hz, HEARTBEAT
quadrotor), the SITL QuadPlane (~4 Hz, fixed wing; read from the shared folder when present) and
our own simulated rocket (400 Hz, MAV_TYPE_ROCKET), each compared with what pymavlink reads."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil

from estimator.samples import ImuSample
from replay.mavio.decode import Decoder
from replay.mavio.input_check import MIN_IMU_RATE_HZ, NOT_ROCKET_TYPES, RATE_WINDOW, InputCheck, type_name
from replay.mavio.tlog import read_tlog

REPO = Path(__file__).resolve().parents[2]
TEST_DATA = REPO / "tests" / "data"
SHARED_DATA = REPO.parent / "shared" / "data"  # the real-data folder beside the checkout, if present
DRONEKIT = TEST_DATA / "tlog" / "dronekit_flight_cut.tlog"
VTOL = SHARED_DATA / "real" / "tlog" / "uavlogviewer_vtol.tlog"


def fed(rate_hz: float, n: int = 40, t0: float = 100.0) -> InputCheck:
    check = InputCheck()
    for i in range(n):
        check.imu(t0 + i / rate_hz)
    return check


@pytest.mark.parametrize(("rate_hz", "usable"), [(4.0, False), (19.0, False), (21.0, True), (400.0, True)])
def test_the_imu_rate_decides_against_the_threshold(rate_hz, usable) -> None:
    check = fed(rate_hz)
    assert check.imu_rate_hz == pytest.approx(rate_hz, rel=1e-6)
    verdict = check.verdict()
    assert verdict["usable"] is usable
    assert [r["code"] for r in verdict["reasons"]] == ([] if usable else ["imu_too_slow"])
    assert (rate_hz < MIN_IMU_RATE_HZ) is not usable


def test_too_few_samples_say_nothing_yet() -> None:
    check = fed(4.0, n=5)
    assert check.imu_rate_hz is None and check.verdict()["usable"] is True


def test_the_rate_is_the_median_interval_so_lost_packets_do_not_slow_it() -> None:
    """A radio losing one IMU packet in four: intervals of 1, 1 and 2 periods, the median 1."""
    times = [i / 100.0 for i in range(300) if i % 4 != 3]
    check = InputCheck()
    for t in times:
        check.imu(t)
    assert check.imu_rate_hz == pytest.approx(100.0, rel=1e-6)


def test_a_jump_back_restarts_the_intervals_and_a_seek_keeps_the_rate() -> None:
    check = fed(4.0)
    check.restart()
    for i in range(3):
        check.imu(10.0 + i * 0.001)  # too few after the restart to measure: the old rate holds
    assert check.imu_rate_hz == pytest.approx(4.0)
    for i in range(30):
        check.imu(5.0 + i / 100.0)  # back in time (a reboot): no negative interval counted
    assert check.imu_rate_hz == pytest.approx(100.0, rel=1e-6)


@pytest.mark.parametrize("mav_type", sorted(NOT_ROCKET_TYPES))
def test_aircraft_and_other_vehicles_are_not_rockets(mav_type) -> None:
    check = fed(400.0)
    check.heartbeat(mav_type, 3)
    verdict = check.verdict()
    assert verdict["usable"] is False
    assert [r["code"] for r in verdict["reasons"]] == ["not_a_rocket"]
    assert verdict["mav_type_name"] == NOT_ROCKET_TYPES[mav_type]
    assert NOT_ROCKET_TYPES[mav_type] in verdict["reasons"][0]["text"]


@pytest.mark.parametrize(
    ("mav_type", "name"),
    [
        (mavutil.mavlink.MAV_TYPE_ROCKET, "rocket"),
        (mavutil.mavlink.MAV_TYPE_GENERIC, "generic"),
        (mavutil.mavlink.MAV_TYPE_ONBOARD_CONTROLLER, "type 18"),
        (mavutil.mavlink.MAV_TYPE_IMU, "type 40"),
        (None, None),
    ],
)
def test_rockets_generic_autopilots_and_flight_computer_components_are_estimated(mav_type, name) -> None:
    check = fed(100.0)
    if mav_type is not None:
        check.heartbeat(mav_type, mavutil.mavlink.MAV_AUTOPILOT_GENERIC)
    verdict = check.verdict()
    assert verdict["usable"] is True and verdict["reasons"] == []
    assert verdict["mav_type_name"] == name == type_name(mav_type)


def test_the_not_rocket_table_names_every_aircraft_type_of_the_dialect() -> None:
    """Every MAV_TYPE whose description is a flying, driving or swimming vehicle is in the table,
    and none of the ground installations or components (the dialect's own enum, not a copy)."""
    enum = mavutil.mavlink.enums["MAV_TYPE"]
    vehicles = (
        "wing",
        "rotor",
        "copter",
        "helicopter",
        "VTOL",
        "Airship",
        "balloon",
        "rover",
        "boat",
        "Submarine",
        "Kite",
        "airfoil",
        "ground vehicle",
        "gyrodyne",
    )
    for value, entry in enum.items():
        if entry.name.endswith("ENUM_END") or value == mavutil.mavlink.MAV_TYPE_GENERIC:
            continue
        looks_like_vehicle = any(word.lower() in entry.description.lower() for word in vehicles)
        looks_like_vehicle = looks_like_vehicle and "spacecraft" not in entry.name.lower()
        assert (value in NOT_ROCKET_TYPES) == looks_like_vehicle, (value, entry.name, entry.description)
    assert mavutil.mavlink.MAV_TYPE_ROCKET not in NOT_ROCKET_TYPES


def judged(path) -> InputCheck:
    """Our decoder → InputCheck over a whole tlog, as the station's ingest feeds it."""
    decoder, check = Decoder(), InputCheck()
    for record in read_tlog(path):
        msg = record.msg
        sample = decoder.decode(msg)
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        if msg.get_type() == "HEARTBEAT" and sender == decoder.vehicle:
            check.heartbeat(msg.type, msg.autopilot)
        if isinstance(sample, ImuSample):
            check.imu(sample.time_s)
    return check


def pymavlink_truth(path, imu_type: str) -> tuple[float, int]:
    """The vehicle's IMU rate (1 / the median of its last RATE_WINDOW intervals, its own time
    stamps) and its HEARTBEAT type, read by pymavlink."""
    conn = mavutil.mavlink_connection(str(path), robust_parsing=True)
    times, mav_type = [], None
    while (msg := conn.recv_match(type=[imu_type, "HEARTBEAT"])) is not None:
        if msg.get_srcSystem() != 1 or msg.get_srcComponent() != 1:
            continue
        if msg.get_type() == "HEARTBEAT":
            mav_type = msg.type
        else:
            times.append(msg.time_usec * 1e-6)
    gaps = np.diff(np.array(times))[-RATE_WINDOW:]
    return 1.0 / float(np.sort(gaps)[len(gaps) // 2]), mav_type


def test_the_real_copter_radio_log_is_too_slow_and_no_rocket() -> None:
    check = judged(DRONEKIT)
    rate, mav_type = pymavlink_truth(DRONEKIT, "RAW_IMU")
    assert mav_type == mavutil.mavlink.MAV_TYPE_QUADROTOR
    assert check.imu_rate_hz == pytest.approx(rate, rel=0.05) and rate < 5
    verdict = check.verdict()
    assert verdict["usable"] is False
    assert {r["code"] for r in verdict["reasons"]} == {"imu_too_slow", "not_a_rocket"}
    assert verdict["mav_type_name"] == "quadrotor"


@pytest.mark.skipif(not VTOL.is_file(), reason=f"{VTOL} (GPL-3.0, not in the repository) is not here")
def test_the_real_sitl_quadplane_is_too_slow_and_a_fixed_wing() -> None:
    check = judged(VTOL)
    rate, mav_type = pymavlink_truth(VTOL, "RAW_IMU")
    assert mav_type == mavutil.mavlink.MAV_TYPE_FIXED_WING
    assert check.imu_rate_hz == pytest.approx(rate, rel=0.05) and 3 < rate < 5
    assert check.verdict()["usable"] is False


def test_our_simulated_rocket_is_estimated(tmp_path) -> None:
    from replay.mavio.encode import write_sensor_log
    from replay.sim.simulate import simulate

    flight = simulate("model", seed=2, pad_time_s=2.0, imu_rate_hz=400.0)
    path = tmp_path / "model.tlog"
    write_sensor_log(flight.log, path)
    check = judged(path)
    assert check.mav_type == mavutil.mavlink.MAV_TYPE_ROCKET
    assert check.imu_rate_hz == pytest.approx(400.0, rel=1e-3)
    assert check.verdict() == {
        "usable": True,
        "reasons": [],
        "imu_rate_hz": 400.0,
        "mav_type": mavutil.mavlink.MAV_TYPE_ROCKET,
        "mav_type_name": "rocket",
        "autopilot": check.autopilot,
    }
