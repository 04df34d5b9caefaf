"""replay.mavio.encode / decode: samples → MAVLink 2 → samples, on real pymavlink packets and files."""

from __future__ import annotations

import collections
import math
import struct
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from estimator.math import quaternion as quat
from estimator.samples import BaroSample, GpsSample, ImuSample, SensorLog
from replay.mavio.decode import (
    MG_TO_MPS2,
    Decoder,
    DecodeStats,
    euler_zyx_to_q_nb,
    read_sensor_log,
    read_vehicle_attitude,
)
from replay.mavio.encode import EPOCH_US, MavlinkEncoder, write_sensor_log
from replay.mavio.tlog import TlogStats, read_tlog

REAL_CUT = Path(__file__).resolve().parents[1] / "data" / "tlog" / "dronekit_flight_cut.tlog"


def _flight(rng: np.random.Generator, duration_s: float = 10.0, t0_s: float = 2.0) -> SensorLog:
    """A synthetic flight: IMU 400 Hz, GPS 10 Hz (one fix faster than int16 cm/s, one with no
    velocity), baro 50 Hz; values chosen to exercise every field's range."""
    n = int(duration_s * 400)
    imu_t = t0_s + np.arange(n) / 400.0 + rng.uniform(0, 1e-4, n)
    m = int(duration_s * 10)
    gps_t = t0_s + 0.05 + np.arange(m) / 10.0
    vel = rng.normal(0, 30, size=(m, 3))
    vel[3] = (120.0, -80.0, -350.0)  # vertical speed beyond ±327.67 m/s
    vel[4] = np.nan
    k = int(duration_s * 50)
    baro_t = t0_s + 0.013 + np.arange(k) / 50.0
    return SensorLog(
        imu_time_s=imu_t,
        accel_mps2=rng.normal(0, 50, size=(n, 3)),
        gyro_rps=rng.normal(0, 10, size=(n, 3)),
        gps_time_s=gps_t,
        gps_lat_deg=32.99 + rng.normal(0, 0.01, m),
        gps_lon_deg=-106.97 + rng.normal(0, 0.01, m),
        gps_alt_m=1400.0 + rng.uniform(0, 3000, m),
        gps_vel_ned_mps=vel,
        gps_fix_type=rng.integers(2, 5, m),
        gps_satellites=rng.integers(4, 20, m),
        gps_h_acc_m=rng.uniform(0.5, 5, m),
        gps_v_acc_m=rng.uniform(1, 8, m),
        gps_vel_acc_mps=rng.uniform(0.05, 0.5, m),
        baro_time_s=baro_t,
        baro_pressure_pa=rng.uniform(60000, 101325, k),
        baro_temperature_c=rng.uniform(-20, 40, k),
    )


def _assert_log_round_trip(out: SensorLog, log: SensorLog) -> None:
    assert np.max(np.abs(out.imu_time_s - log.imu_time_s)) <= 0.5e-6 + 1e-9
    np.testing.assert_array_equal(out.accel_mps2, log.accel_mps2.astype(np.float32))
    np.testing.assert_array_equal(out.gyro_rps, log.gyro_rps.astype(np.float32))
    assert np.max(np.abs(out.gps_time_s - log.gps_time_s)) <= 0.5e-6 + 1e-9
    assert np.max(np.abs(out.gps_lat_deg - log.gps_lat_deg)) <= 0.5e-7 + 1e-12
    assert np.max(np.abs(out.gps_lon_deg - log.gps_lon_deg)) <= 0.5e-7 + 1e-12
    assert np.max(np.abs(out.gps_alt_m - log.gps_alt_m)) <= 0.5e-3 + 1e-9
    np.testing.assert_array_equal(out.gps_fix_type, log.gps_fix_type)
    np.testing.assert_array_equal(out.gps_satellites, log.gps_satellites)
    for name in ("gps_h_acc_m", "gps_v_acc_m", "gps_vel_acc_mps"):
        assert np.max(np.abs(getattr(out, name) - getattr(log, name))) <= 0.5e-3 + 1e-9, name
    fits = np.all(np.abs(log.gps_vel_ned_mps) < 327.67, axis=1)
    got, want = out.gps_vel_ned_mps, log.gps_vel_ned_mps
    assert np.max(np.abs(got[fits] - want[fits])) <= 0.005 + 1e-9, "GLOBAL_POSITION_INT velocity, cm/s"
    fast = ~fits & np.all(np.isfinite(want), axis=1)
    assert fast.sum() == 1 and np.all(np.isnan(got[fast, 2])), "no vertical speed beyond int16 cm/s"
    speed = np.hypot(want[fast, 0], want[fast, 1])
    err = np.max(np.abs(got[fast, :2] - want[fast, :2]))
    assert err <= 0.005 + speed * math.radians(0.005) + 1e-9, f"horizontal from speed/course, {err} m/s"
    assert np.all(np.isnan(got[~np.all(np.isfinite(want), axis=1)]))
    assert np.max(np.abs(out.baro_time_s - log.baro_time_s)) <= 0.5e-3 + 1e-9
    rel = np.abs(out.baro_pressure_pa - log.baro_pressure_pa) / log.baro_pressure_pa
    assert np.max(rel) <= 1.2e-7, f"float32 hPa, relative error {np.max(rel)}"
    assert np.max(np.abs(out.baro_temperature_c - log.baro_temperature_c)) <= 0.005 + 1e-9


def test_encoder_frames_are_byte_identical_to_pymavlinks_pack():
    enc = MavlinkEncoder(system_id=42, component_id=1)
    mav = mavlink2.MAVLink(None, srcSystem=42, srcComponent=1)
    imu = ImuSample(12.345678, np.array([1.5, -2.0, -9.81]), np.array([0.1, -0.2, 17.0]), source_id=2)
    gps = GpsSample(100.5, 47.123456789, 8.5, 512.3, np.array([3.0, 4.0, -5.0]), 3, 12, 2.5, 4.0, 0.3)
    cog = round(math.degrees(math.atan2(4.0, 3.0)) * 100)
    cases = [
        (enc.heartbeat(), mav.heartbeat_encode(mavlink2.MAV_TYPE_ROCKET, 0, 0, 0, mavlink2.MAV_STATE_ACTIVE)),
        (
            enc.highres_imu(imu),
            mav.highres_imu_encode(12345678, 1.5, -2.0, -9.81, 0.1, -0.2, 17.0, 0, 0, 0, 0, 0, 0, 0, 0x3F, 2),
        ),
        (
            enc.gps_raw_int(gps),
            mav.gps_raw_int_encode(
                100500000, 3, 471234568, 85000000, 512300, 65535, 65535, 500, cog, 12, 0, 2500, 4000, 300
            ),
        ),
        (
            enc.global_position_int(gps, home_alt_m=500.0),
            mav.global_position_int_encode(100500, 471234568, 85000000, 512300, 12300, 300, 400, -500, cog),
        ),
        (
            enc.scaled_pressure(BaroSample(3.0, 101325.0, 21.5)),
            mav.scaled_pressure_encode(3000, 1013.25, 0, 2150),
        ),
        (
            enc.attitude_quaternion(3.0, [0.5, 0.5, 0.5, 0.5], [0.1, 0.2, 0.3]),
            mav.attitude_quaternion_encode(3000, 0.5, 0.5, 0.5, 0.5, 0.1, 0.2, 0.3, [0, 0, 0, 0]),
        ),
    ]
    for seq, (ours, msg) in enumerate(cases):
        mav.seq = seq
        assert ours == msg.pack(mav), msg.get_type()
        assert ours[0] == 0xFD and ours[4] == seq and ours[5] == 42
    assert enc.seq == len(cases)


def test_encoder_sequence_wraps_and_parses_with_pymavlink():
    enc = MavlinkEncoder(system_id=5, component_id=7)
    parser = mavlink2.MAVLink(None)
    seqs = []
    for i in range(300):
        buf = enc.highres_imu(ImuSample(i * 0.0025, np.ones(3) * i, np.zeros(3)))
        (msg,) = parser.parse_buffer(buf)
        assert msg.get_type() == "HIGHRES_IMU" and msg.xacc == i
        assert (msg.get_srcSystem(), msg.get_srcComponent()) == (5, 7)
        seqs.append(msg.get_seq())
    assert seqs == [i % 256 for i in range(300)]
    assert parser.total_receive_errors == 0


def test_encoder_rejects_bad_values():
    with pytest.raises(ValueError, match="system_id"):
        MavlinkEncoder(system_id=0)
    enc = MavlinkEncoder()
    with pytest.raises(ValueError, match="time"):
        enc.highres_imu(ImuSample(-1.0, np.zeros(3), np.zeros(3)))
    with pytest.raises(ValueError, match="lat"):
        enc.gps_raw_int(GpsSample(1.0, math.nan, 0.0, 0.0))
    with pytest.raises(ValueError, match="out of range"):
        enc.gps_raw_int(GpsSample(1.0, 10.0, 10.0, 0.0, fix_type=300))
    assert enc.global_position_int(GpsSample(1.0, 10.0, 10.0, 0.0)) is None, "unknown velocity: no message"


def test_sensor_log_round_trip_through_a_tlog(tmp_path, rng):
    log = _flight(rng)
    path = tmp_path / "flight.tlog"
    count = write_sensor_log(log, path, system_id=9, component_id=1)
    stats = TlogStats()
    records = list(read_tlog(path, stats=stats))
    assert count == len(records) == stats.messages and stats.bad_bytes == 0
    heartbeats = [r for r in records if r.msg.get_type() == "HEARTBEAT"]
    assert len(heartbeats) == 10 and heartbeats[0].msg.type == mavlink2.MAV_TYPE_ROCKET
    ts = np.array([r.timestamp_us for r in records])
    assert np.all(np.diff(ts) >= 0), "records in time order"
    assert [r.msg.get_seq() for r in records] == [i % 256 for i in range(len(records))]
    imu = [r for r in records if r.msg.get_type() == "HIGHRES_IMU"]
    assert all(r.timestamp_us == EPOCH_US + r.msg.time_usec for r in imu)
    assert all(r.msg.fields_updated == 0x3F for r in imu)
    n_fast_or_unknown = 2
    assert stats.by_type["GLOBAL_POSITION_INT"] == len(log.gps_time_s) - n_fast_or_unknown

    dstats = DecodeStats()
    out = read_sensor_log(path, stats=dstats)
    _assert_log_round_trip(out, log)
    assert dstats.vehicle == (9, 1) and dstats.imu_source == "HIGHRES_IMU id 0"
    assert (dstats.imu, dstats.gps, dstats.baro) == (
        len(log.imu_time_s),
        len(log.gps_time_s),
        len(log.baro_time_s),
    )
    assert dstats.gps_velocity_merged == len(log.gps_time_s) - n_fast_or_unknown
    assert dstats.out_of_order == dstats.non_finite == dstats.other_senders == 0
    assert write_sensor_log(log, path) == count, "the file is replaced, not appended to"
    assert path.read_bytes()[:8] == struct.pack(">Q", EPOCH_US + round(log.imu_time_s[0] * 1e6))


def _stream(path, decoder: Decoder) -> SensorLog:
    imu, gps, baro = [], [], []
    for record in read_tlog(path):
        s = decoder.decode(record.msg)
        if isinstance(s, ImuSample):
            imu.append(s)
        elif isinstance(s, GpsSample):
            gps.append(s)
        elif isinstance(s, BaroSample):
            baro.append(s)
    return SensorLog(
        imu_time_s=np.array([s.time_s for s in imu]),
        accel_mps2=np.array([s.accel_mps2 for s in imu]).reshape(-1, 3),
        gyro_rps=np.array([s.gyro_rps for s in imu]).reshape(-1, 3),
        gps_time_s=np.array([s.time_s for s in gps]),
        gps_lat_deg=np.array([s.lat_deg for s in gps]),
        gps_lon_deg=np.array([s.lon_deg for s in gps]),
        gps_alt_m=np.array([s.alt_m for s in gps]),
        gps_vel_ned_mps=np.array([s.vel_ned_mps for s in gps]).reshape(-1, 3),
        gps_fix_type=np.array([s.fix_type for s in gps], dtype=np.int64),
        gps_satellites=np.array([s.satellites for s in gps], dtype=np.int64),
        gps_h_acc_m=np.array([s.h_acc_m for s in gps]),
        gps_v_acc_m=np.array([s.v_acc_m for s in gps]),
        gps_vel_acc_mps=np.array([s.vel_acc_mps for s in gps]),
        baro_time_s=np.array([s.time_s for s in baro]),
        baro_pressure_pa=np.array([s.pressure_pa for s in baro]),
        baro_temperature_c=np.array([s.temperature_c for s in baro]),
    )


def _assert_same_log(a: SensorLog, b: SensorLog) -> None:
    for name in SensorLog.__slots__:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def test_streaming_decoder_agrees_with_the_bulk_reader(tmp_path, rng):
    log = _flight(rng, duration_s=4.0)
    path = tmp_path / "f.tlog"
    write_sensor_log(log, path)
    decoder = Decoder()
    streamed = _stream(path, decoder)
    _assert_same_log(streamed, read_sensor_log(path))
    _assert_log_round_trip(streamed, log)
    assert decoder.vehicle == (1, 1) and decoder.others == []


def _merge(*tlogs: bytes) -> bytes:
    """Records of several tlogs interleaved by timestamp (what one radio hearing several senders logs)."""
    records = []
    for k, data in enumerate(tlogs):
        for r in read_tlog_bytes(data):
            records.append((r[0], k, r[1]))
    records.sort(key=lambda x: (x[0], x[1]))
    return b"".join(struct.pack(">Q", ts) + raw for ts, _, raw in records)


def read_tlog_bytes(data: bytes):
    from replay.mavio.tlog import iter_frames

    return [(ts, data[s:e]) for ts, s, e, *_ in iter_frames(data)]


def test_vehicle_is_the_first_sender_of_imu_others_are_listed(tmp_path, rng):
    gcs = MavlinkEncoder(system_id=255, component_id=190)
    early = _flight(rng, duration_s=3.0, t0_s=1.0)  # sysid 7: IMU from t = 1 s
    late = _flight(rng, duration_s=3.0, t0_s=1.5)  # sysid 3: IMU from t = 1.5 s, baro from 1.513 s
    gps_only = SensorLog(
        np.zeros(0),
        np.zeros((0, 3)),
        np.zeros((0, 3)),
        baro_time_s=np.array([0.2, 0.4]),
        baro_pressure_pa=np.array([9e4, 9e4]),
        baro_temperature_c=np.array([10.0, 10.0]),
    )  # sysid 20 sends baro before anyone sends IMU
    paths = []
    for sysid, flight in ((7, early), (3, late), (20, gps_only)):
        p = tmp_path / f"s{sysid}.tlog"
        write_sensor_log(flight, p, system_id=sysid, heartbeat_hz=1.0)
        paths.append(p.read_bytes())
    gcs_hb = struct.pack(">Q", EPOCH_US) + gcs.heartbeat(mav_type=mavlink2.MAV_TYPE_GCS)
    path = tmp_path / "merged.tlog"
    path.write_bytes(gcs_hb + _merge(*paths))

    decoder = Decoder()
    streamed = _stream(path, decoder)
    assert decoder.vehicle == (7, 1)
    assert decoder.others == [(3, 1), (20, 1), (255, 190)]
    _assert_log_round_trip(streamed, early)
    stats = DecodeStats()
    bulk = read_sensor_log(path, stats=stats)
    _assert_same_log(bulk, streamed)
    assert stats.vehicle == (7, 1) and set(stats.others) == {(3, 1), (20, 1), (255, 190)}
    _assert_log_round_trip(read_sensor_log(path, system_id=3), late)
    chosen = Decoder(system_id=3)
    _assert_log_round_trip(_stream(path, chosen), late)
    assert chosen.vehicle == (3, 1)


def _records(messages: list[tuple[float, bytes]]) -> bytes:
    return b"".join(struct.pack(">Q", EPOCH_US + round(t * 1e6)) + p for t, p in messages)


def test_scaled_and_raw_imu_units_and_preference(tmp_path):
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)

    def pack(msg):
        buf = msg.pack(mav)
        mav.seq = (mav.seq + 1) % 256
        return buf

    msgs = []
    for i in range(20):
        t_ms = 1000 + 20 * i
        msgs.append((t_ms / 1e3, pack(mav.scaled_imu2_encode(t_ms, 10, -20, -1000, 100, -200, 300, 0, 0, 0))))
        msgs.append((t_ms / 1e3, pack(mav.raw_imu_encode(t_ms * 1000 + 5, 1, 2, -1001, 1, 2, 3, 0, 0, 0))))
    path = tmp_path / "ardupilot.tlog"
    path.write_bytes(_records(msgs))
    stats = DecodeStats()
    log = read_sensor_log(path, stats=stats)
    assert stats.imu_source == "RAW_IMU id 0", "the vehicle's first IMU (RAW_IMU) before its second"
    assert stats.imu == 20 and stats.imu_not_selected == 20
    np.testing.assert_allclose(log.accel_mps2[0], np.array([1, 2, -1001]) * MG_TO_MPS2, rtol=1e-12)
    np.testing.assert_allclose(log.gyro_rps[0], [1e-3, 2e-3, 3e-3], rtol=1e-12)
    np.testing.assert_allclose(log.imu_time_s[:2], [1.000005, 1.020005], rtol=1e-12)
    only2 = read_sensor_log(path, imu="SCALED_IMU2")
    np.testing.assert_allclose(only2.accel_mps2[0], np.array([10, -20, -1000]) * 9.80665e-3, rtol=1e-12)
    np.testing.assert_allclose(only2.gyro_rps[0], [0.1, -0.2, 0.3], rtol=1e-12)
    np.testing.assert_allclose(only2.imu_time_s[:2], [1.0, 1.02], rtol=1e-12)

    decoder = Decoder()
    first = decoder.decode(mav.decode(bytearray(msgs[0][1])))
    assert isinstance(first, ImuSample) and first.source_id == 1, "SCALED_IMU2 until something better"
    second = decoder.decode(mav.decode(bytearray(msgs[1][1])))
    assert isinstance(second, ImuSample) and decoder.stats.imu_switches == 1
    assert decoder.decode(mav.decode(bytearray(msgs[2][1]))) is None, "SCALED_IMU2 now ignored"
    with pytest.raises(ValueError, match="HIGHRES_IMU"):
        Decoder(imu="IMU9")


def test_highres_partial_updates_nan_and_duplicates_are_skipped_and_counted():
    enc = MavlinkEncoder()
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    decoder = Decoder()

    def feed(buf):
        return decoder.decode(mav.decode(bytearray(buf)))

    good = feed(enc.highres_imu(ImuSample(1.0, np.array([0, 0, -9.8]), np.zeros(3))))
    assert isinstance(good, ImuSample) and good.time_s == 1.0
    msg = mav.highres_imu_encode(1_010_000, 0, 0, -9.8, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0x07, 0)
    assert decoder.decode(mav.decode(bytearray(msg.pack(mav)))) is None
    assert decoder.stats.imu_partial_update == 1
    assert feed(enc.highres_imu(ImuSample(1.02, np.array([math.nan, 0, 0]), np.zeros(3)))) is None
    assert decoder.stats.non_finite == 1
    assert feed(enc.highres_imu(ImuSample(1.0, np.zeros(3), np.zeros(3)))) is None, "a duplicate time"
    assert decoder.stats.out_of_order == 1
    rebooted = feed(enc.highres_imu(ImuSample(0.5 - 0.4, np.zeros(3), np.zeros(3))))
    assert decoder.stats.out_of_order == 2 and rebooted is None, "0.9 s back is reordering, not a reboot"
    after_reboot = ImuSample(0.0, np.zeros(3), np.zeros(3))
    for t in (10.0, 10.01):  # a jump 9 s ahead moves the clock once a second sample confirms it
        feed(enc.highres_imu(ImuSample(t, np.zeros(3), np.zeros(3))))
    assert isinstance(feed(enc.highres_imu(after_reboot)), ImuSample) and decoder.stats.reboots == 1


def test_reboot_splits_the_log_into_boot_segments(tmp_path, rng):
    first = _flight(rng, duration_s=2.0, t0_s=100.0)
    second = _flight(rng, duration_s=3.0, t0_s=1.0)
    a, b = tmp_path / "a.tlog", tmp_path / "b.tlog"
    write_sensor_log(first, a)
    write_sensor_log(second, b)
    path = tmp_path / "reboot.tlog"
    path.write_bytes(a.read_bytes() + b.read_bytes())
    stats = DecodeStats()
    _assert_log_round_trip(read_sensor_log(path, stats=stats), second)
    assert stats.boots == 2 and stats.boot == 1 and stats.other_boot > 0
    _assert_log_round_trip(read_sensor_log(path, boot=0), first)
    with pytest.raises(ValueError, match="boot=2"):
        read_sensor_log(path, boot=2)


def test_gps_in_unix_time_is_stamped_with_vehicle_time(tmp_path):
    enc = MavlinkEncoder()
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    imu = enc.highres_imu(ImuSample(5.0, np.zeros(3), np.zeros(3)))
    fix = mav.gps_raw_int_encode(
        1_780_272_123_000_000, 3, 330000000, -1060000000, 1400000, 100, 100, 250, 9000, 11
    )
    fix_buf = fix.pack(mav)
    path = tmp_path / "epoch.tlog"
    path.write_bytes(_records([(5.0, imu), (5.001, fix_buf)]))
    log = read_sensor_log(path)
    assert log.gps_time_s.tolist() == [5.0]
    np.testing.assert_allclose(log.gps_vel_ned_mps[0, :2], [0.0, 2.5], atol=1e-12)
    decoder = Decoder()
    decoder.decode(mav.decode(bytearray(imu)))
    sample = decoder.decode(mav.decode(bytearray(fix_buf)))
    assert isinstance(sample, GpsSample) and sample.time_s == 5.0 and decoder.stats.gps_epoch_time == 1


def test_vehicle_attitude_reference_stream(tmp_path, rng):
    log = _flight(rng, duration_s=2.0)
    enc = MavlinkEncoder(system_id=1, component_id=1)
    q_ref = quat.normalize(rng.normal(size=(20, 4)))
    t_ref = 2.0 + np.arange(20) * 0.1
    extra = [(t, enc.attitude_quaternion(t, q)) for t, q in zip(t_ref, q_ref, strict=True)]
    path = tmp_path / "att.tlog"
    # the extra packets carry their own sequence numbers; fine for a reference stream
    write_sensor_log(log, path, extra=extra)
    t, q = read_vehicle_attitude(path)
    np.testing.assert_allclose(t, np.round(t_ref * 1e3) / 1e3)
    np.testing.assert_allclose(q, q_ref, atol=1e-6)
    decoder = Decoder()
    for record in read_tlog(path):
        decoder.decode(record.msg)
    np.testing.assert_allclose(decoder.vehicle_q_nb, q_ref[-1], atol=1e-6)


def test_euler_zyx_quaternion_matches_the_rotation_matrix(rng):
    rpy = rng.uniform(-3, 3, size=(50, 3))
    rpy[:, 1] /= 2.2  # pitch within ±90°
    q = euler_zyx_to_q_nb(rpy)
    for (r, p, y), qi in zip(rpy, q, strict=True):
        rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
        ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
        rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
        np.testing.assert_allclose(quat.to_matrix(qi), rz @ ry @ rx, atol=1e-12)


def _pymavlink_messages(path):
    conn = mavutil.mavlink_connection(str(path))  # an existing file in tests/data: safe here
    out = []
    try:
        while (m := conn.recv_msg()) is not None:
            if m.get_type() != "BAD_DATA":
                out.append(m)
    finally:
        conn.close()
    return out


def test_real_radio_log_cut_decodes_the_ardupilot_vehicle():
    theirs = _pymavlink_messages(REAL_CUT)
    raw_imu = [m for m in theirs if m.get_type() == "RAW_IMU" and m.get_srcSystem() == 1]
    senders = collections.Counter((m.get_srcSystem(), m.get_srcComponent()) for m in theirs)
    stats = DecodeStats()
    log = read_sensor_log(REAL_CUT, stats=stats)
    assert stats.vehicle == (1, 1) and stats.imu_source == "RAW_IMU id 0"
    expected_t = np.array([m.time_usec * 1e-6 for m in raw_imu])
    expected_t = expected_t[np.concatenate(([True], np.diff(expected_t) > 0))]
    np.testing.assert_array_equal(log.imu_time_s, expected_t)
    assert stats.others == {s: c for s, c in senders.items() if s != (1, 1)}
    g = np.linalg.norm(log.accel_mps2, axis=1)
    assert abs(np.median(g) - 9.81) < 0.6, f"|a| on the ground {np.median(g):.2f} m/s², RAW_IMU scaled as mG"
    assert np.median(np.linalg.norm(log.gyro_rps, axis=1)) < 0.2, "mrad/s, a vehicle at rest"
    assert len(log.gps_time_s) > 0 and np.all(np.abs(log.gps_lat_deg + 35.36) < 0.01)
    assert 90000 < np.median(log.baro_pressure_pa) < 100000
    decoder = Decoder()
    streamed = _stream(REAL_CUT, decoder)
    assert decoder.vehicle == (1, 1) and decoder.others == [(51, 68), (255, 0)]
    common = np.isin(streamed.imu_time_s, log.imu_time_s)
    assert common.sum() >= len(log.imu_time_s) - 1, "streaming (switches IMU once at most) vs bulk"
    t_att, q_att = read_vehicle_attitude(REAL_CUT)
    att = [m for m in theirs if m.get_type() == "ATTITUDE" and m.get_srcSystem() == 1]
    assert len(t_att) == len({m.time_boot_ms for m in att})
    m0 = att[0]
    np.testing.assert_allclose(q_att[0], euler_zyx_to_q_nb(np.array([m0.roll, m0.pitch, m0.yaw])), atol=1e-6)


def test_read_sensor_log_reports_progress_on_stderr(tmp_path, rng, capsys):
    path = tmp_path / "p.tlog"
    write_sensor_log(_flight(rng, duration_s=1.0), path)
    read_sensor_log(path, progress=True)
    err = capsys.readouterr().err
    assert "100.0%" in err and str(path) in err


def test_decoder_skips_pymavlinks_bad_data():
    decoder = Decoder()
    bad = mavlink2.MAVLink_bad_data(bytearray(b"\xfd\x01garbage"), "invalid MAVLink CRC")
    assert decoder.decode(bad) is None
    assert decoder.stats.bad_data == 1 and decoder.others == [] and decoder.vehicle is None
