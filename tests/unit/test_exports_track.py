"""server.exports.gps_track read as columns: the same track as the message-by-message reading."""

from __future__ import annotations

import struct
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from replay.mavio.tlog import read_tlog
from server.exports import gps_track

REAL_CUT = Path(__file__).resolve().parents[1] / "data" / "tlog" / "dronekit_flight_cut.tlog"
T0_US = 1_780_272_000_000_000


def _reference(path) -> list[tuple[float, float, float]]:
    raw, fused = [], []
    for record in read_tlog(path, types={"GPS_RAW_INT", "GLOBAL_POSITION_INT"}):
        m = record.msg
        if m.lat == 0 and m.lon == 0:
            continue
        point = (m.lon / 1e7, m.lat / 1e7, m.alt / 1e3)
        if m.get_type() == "GPS_RAW_INT":
            if m.fix_type >= 2:
                raw.append(point)
        else:
            fused.append(point)
    return raw or fused


def _write(path, packets) -> None:
    path.write_bytes(b"".join(struct.pack(">Q", T0_US + 1000 * i) + p for i, p in enumerate(packets)))


def test_track_from_two_senders_skips_no_fix_and_zero_positions(tmp_path):
    a = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    b = mavlink2.MAVLink(None, srcSystem=2, srcComponent=1)
    packets = []
    for i in range(40):
        mav = a if i % 3 else b
        fix = 1 if i % 7 == 0 else 3
        lat, lon = (0, 0) if i % 11 == 0 else (470000000 + 100 * i, 80000000 - 50 * i)
        packets.append(mav.gps_raw_int_encode(i, fix, lat, lon, 400000 + i, 0, 0, 0, 0, 9).pack(mav))
        packets.append(mav.global_position_int_encode(i, lat + 1, lon, 500000, 0, 0, 0, 0, 0).pack(mav))
    path = tmp_path / "two.tlog"
    _write(path, packets)
    track = gps_track(path)
    assert track == _reference(path)
    assert len(track) == sum(1 for i in range(40) if i % 7 and i % 11)


def test_fused_positions_when_no_gps_fix(tmp_path):
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    packets = [
        mav.global_position_int_encode(i, 470000000 + i, 80000000, 500000 + i, 0, 0, 0, 0, 0).pack(mav)
        for i in range(25)
    ]
    path = tmp_path / "fused.tlog"
    _write(path, packets)
    assert gps_track(path) == _reference(path) and len(gps_track(path)) == 25


def test_real_radio_log_cut():
    assert gps_track(REAL_CUT) == _reference(REAL_CUT)
