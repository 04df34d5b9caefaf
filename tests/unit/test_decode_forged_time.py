"""A forged time stamp in a tlog, read headless (read_sensor_log) and live (Decoder → SampleScreen).

The time rules (strictly increasing per stream, a step back of more than 5 s is a reboot) used to
run before the screen: one IMU packet stamped a few seconds ahead made every real sample after it
"out of order" until the real clock caught up; one stamped far ahead split the flight into two
"boots" and threw the smaller away. Both paths must now keep every real sample and drop only the
forgeries.
"""

from __future__ import annotations

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from estimator.samples import ImuSample, SensorLog
from replay.mavio.decode import Decoder, DecodeStats, read_sensor_log
from replay.mavio.encode import write_sensor_log
from replay.mavio.sanity import SampleScreen
from replay.mavio.tlog import read_tlog

RATE_HZ = 400.0


def same_times(a, b) -> bool:
    """The same samples (times to the µs of MAVLink's time stamps; the baro's are in ms)."""
    return len(a) == len(b) and bool(np.allclose(a, b, rtol=0, atol=1.5e-3))


def forged_imu(mav, time_s: float) -> bytes:
    msg = mav.highres_imu_encode(
        int(round(time_s * 1e6)), 0, 0, -9.80665, 0, 0, 0, 0, 0, 0, 1013, 0, 0, 20, 0x3F, 0
    )
    return msg.pack(mav)


def forged_baro(mav, time_s: float) -> bytes:
    return mav.scaled_pressure_encode(int(time_s * 1e3), 1013.25, 0.0, 2000).pack(mav)


def flight_with_forgeries(path, jumps_s):
    """10 s of IMU (400 Hz) and baro (50 Hz); after second 2, 4, … a packet of the same sender
    stamped ``jump`` seconds ahead of the real clock (an IMU one, and a baro one)."""
    t = np.arange(0.0, 10.0, 1 / RATE_HZ)
    tb = np.arange(0.0, 10.0, 1 / 50.0)
    log = SensorLog(
        imu_time_s=t,
        accel_mps2=np.tile([0.0, 0.0, -9.80665], (t.size, 1)),
        gyro_rps=np.zeros((t.size, 3)),
        baro_time_s=tb,
        baro_pressure_pa=np.full(tb.size, 101325.0),
        baro_temperature_c=np.full(tb.size, 15.0),
    )
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    extra = []
    for k, jump in enumerate(jumps_s):
        at = 2.0 * (k + 1) + 0.0012  # between two real samples
        extra += [(at, forged_imu(mav, at + jump)), (at, forged_baro(mav, at + jump))]
    write_sensor_log(log, path, extra=extra)
    return t, tb


@pytest.mark.parametrize("jumps_s", [(3.0,), (4.5, 1000.0), (2.5, 3.0, 1e6)])
def test_headless_keeps_every_real_sample_and_drops_the_forged_ones(tmp_path, jumps_s) -> None:
    path = tmp_path / "forged.tlog"
    t, tb = flight_with_forgeries(path, jumps_s)
    stats = DecodeStats()
    log = read_sensor_log(path, stats=stats)
    assert same_times(log.imu_time_s, t), f"{len(log.imu_time_s)} IMU samples of {len(t)}"
    assert same_times(log.baro_time_s, tb), f"{len(log.baro_time_s)} baro samples of {len(tb)}"
    assert stats.ahead_of_clock == 2 * len(jumps_s) and stats.out_of_order == 0 and stats.boots == 1


@pytest.mark.parametrize("jumps_s", [(3.0,), (4.5, 1000.0), (2.5, 3.0, 1e6)])
def test_live_decoder_and_screen_keep_the_same_samples(tmp_path, jumps_s) -> None:
    path = tmp_path / "forged.tlog"
    t, _ = flight_with_forgeries(path, jumps_s)
    decoder, screen, imu = Decoder(), SampleScreen(), []
    for record in read_tlog(path):
        sample = decoder.decode(record.msg)
        for s in () if sample is None else screen.admit(sample):
            if isinstance(s, ImuSample):
                imu.append(s.time_s)
    assert imu == pytest.approx(t.tolist(), abs=1e-6), f"{len(imu)} IMU samples of {len(t)}"
    assert decoder.stats.out_of_order == 0 and decoder.stats.reboots == 0
    assert screen.counts.ahead["imu"] == len(jumps_s) and screen.counts.ahead["baro"] == len(jumps_s)


def test_a_real_gap_in_the_link_still_moves_the_clock(tmp_path) -> None:
    """Six seconds without a packet, then the stream goes on: nothing is dropped on either path."""
    t = np.concatenate([np.arange(0.0, 2.0, 1 / RATE_HZ), np.arange(8.0, 10.0, 1 / RATE_HZ)])
    log = SensorLog(
        imu_time_s=t, accel_mps2=np.tile([0.0, 0.0, -9.80665], (t.size, 1)), gyro_rps=np.zeros((t.size, 3))
    )
    path = tmp_path / "gap.tlog"
    write_sensor_log(log, path)
    stats = DecodeStats()
    assert same_times(read_sensor_log(path, stats=stats).imu_time_s, t) and stats.ahead_of_clock == 0
    decoder, screen, imu = Decoder(), SampleScreen(), []
    for record in read_tlog(path):
        sample = decoder.decode(record.msg)
        imu += [
            s.time_s for s in (() if sample is None else screen.admit(sample)) if isinstance(s, ImuSample)
        ]
    assert imu == pytest.approx(t.tolist(), abs=1e-6) and decoder.stats.out_of_order == 0
