"""Hostile packets from the vehicle's own sender into a live station (issue 14, items 1 and 2).

A simulated flight over UDP at 10×, with the real estimator, and forged packets mixed in that a
parser cannot refuse (valid CRC, the vehicle's ids): one HIGHRES_IMU stamped 1000 s ahead, and
100 HIGHRES_IMU with xacc = 1e38. The screen before the estimator (replay/mavio/sanity.py) drops
them and counts them in /api/status; the estimate reaches the end of the flight and lands.
"""

from __future__ import annotations

import time

import httpx
import pytest
from mavtools import read_tlog_raw, write_tlog
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from stationkit import FrameReader, running_station, send_tlog, wait_until, ws_url

from server.station import StationConfig


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    from replay.mavio.encode import write_sensor_log
    from replay.sim.simulate import simulate

    flight = simulate("model", seed=3, pad_time_s=5.0, imu_rate_hz=400.0)
    path = tmp_path_factory.mktemp("flight") / "model.tlog"
    write_sensor_log(flight.log, path)
    return flight, path


def forged_imu(time_usec: int, xacc: float = 0.0) -> bytes:
    """The issue's packet: a HIGHRES_IMU of the vehicle (1, 1), all fields marked updated."""
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    msg = mav.highres_imu_encode(time_usec, xacc, 0, -9.8, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0x1FFF, 0)
    return bytes(msg.pack(mav))


def with_forgeries(src, dst, *, at_s: float, ahead_s: float = 0.0, huge: int = 0) -> None:
    """``src``'s records, with forged packets after the vehicle's IMU time passed ``at_s``: one
    stamped ``ahead_s`` past it (if > 0), and ``huge`` with xacc = 1e38 (1 µs after a real IMU
    sample, after every 10th one)."""
    records = read_tlog_raw(src)
    t0 = records[0][0]
    mav = mavlink.MAVLink(None)
    out, forged, imu_seen = [], 0, 0
    for ts, raw in records:
        out.append(((ts - t0) * 1e-6, raw))
        msg = mav.parse_char(raw)
        if msg is None or msg.get_type() != "HIGHRES_IMU" or msg.time_usec < at_s * 1e6:
            continue
        imu_seen += 1
        if ahead_s > 0 and forged == 0:
            out.append(((ts - t0) * 1e-6, forged_imu(msg.time_usec + int(ahead_s * 1e6))))
            forged = 1
        if huge and imu_seen % 10 == 0:
            out.append(((ts - t0) * 1e-6, forged_imu(msg.time_usec + 1, xacc=1e38)))
            huge -= 1
    write_tlog(dst, out)


def settled(gs, quiet_s: float = 1.0) -> bool:
    """No new packet for ``quiet_s`` and the worker has answered the last sample."""
    before = gs.station.dispatched
    time.sleep(quiet_s)
    return (
        gs.station.dispatched == before and gs.station.worker.last_state_index >= len(gs.station.history) - 1
    )


@pytest.mark.slow
@pytest.mark.parametrize("attack", ["future", "huge"])
def test_forged_vehicle_packets_do_not_steer_the_live_estimate(tmp_path, simulated, attack) -> None:
    flight, clean = simulated
    truth = flight.truth.events
    tlog = tmp_path / "forged.tlog"
    if attack == "future":  # mid-boost: the state froze at 'apogee' on main
        with_forgeries(clean, tlog, at_s=truth["liftoff_s"] + 1.0, ahead_s=1000.0)
    else:
        with_forgeries(clean, tlog, at_s=truth["liftoff_s"] + 1.0, huge=100)
    last_t = float(flight.log.imu_time_s[-1])
    config = StationConfig(sources=("udpin:127.0.0.1:0",), flights_dir=tmp_path / "flights")
    with running_station(config) as gs:
        reader = FrameReader(ws_url(gs))
        sender = send_tlog(tlog, gs.station.sources[1].address[1], speed=4.0)
        assert sender.wait(60) == 0
        # every packet received is dispatched and every sample answered by the worker (on a loaded
        # machine UDP may lose a few, and the dispatcher may still be working through its queue)
        wait_until(lambda: settled(gs), timeout_s=60, what="the station settled")
        status = httpx.get(gs.url + "api/status").json()
        final = reader.wait_for(lambda f: f["type"] == "state" and f["time_s"] >= status["time_s"] - 1e-3)
        reader.close()
    sanity = status["sanity"]
    if attack == "future":
        assert sanity["ahead"] == {"imu": 1, "gps": 0, "baro": 0} and sanity["dropped"] == 1, sanity
    else:
        assert sanity["out_of_range"] == {"imu": 100, "gps": 0, "baro": 0} and sanity["dropped"] == 100
    assert final["time_s"] > last_t - 5.0, "the state follows the vehicle's clock to the end"
    assert final["phase"] == "landed" and status["phase"] == "landed"
    assert final["max_altitude_m"] == pytest.approx(truth["apogee_m"], rel=0.05)
