"""The magnetometer on the wire: HIGHRES_IMU xmag..zmag (gauss) written, read back, absent = NaN."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from estimator.samples import SensorLog
from replay.mavio.decode import Decoder, read_sensor_log
from replay.mavio.encode import MavlinkEncoder, write_sensor_log


def _log(n: int, rng: np.random.Generator, with_mag: bool) -> SensorLog:
    mag = rng.normal(0.0, 0.3, (n, 3)) + np.array([0.2, 0.0, 0.45])
    if with_mag:
        mag[::7] = np.nan  # a reading the magnetometer did not give
    return SensorLog(
        imu_time_s=np.arange(n) * 0.01,
        accel_mps2=rng.normal(0.0, 1.0, (n, 3)),
        gyro_rps=rng.normal(0.0, 0.1, (n, 3)),
        mag_gauss=mag if with_mag else None,
    )


def test_mag_round_trip_through_a_tlog(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    log = _log(200, rng, with_mag=True)
    write_sensor_log(log, tmp_path / "m.tlog")
    back = read_sensor_log(tmp_path / "m.tlog")
    sent = np.all(np.isfinite(log.mag_gauss), axis=1)
    assert np.all(np.isnan(back.mag_gauss[~sent])), "a missing reading stays missing"
    np.testing.assert_allclose(back.mag_gauss[sent], log.mag_gauss[sent], rtol=1e-6, atol=1e-7)  # float32
    np.testing.assert_allclose(back.accel_mps2, log.accel_mps2, rtol=1e-6, atol=1e-6)


def test_no_magnetometer_sends_no_mag_bits_and_reads_nan(tmp_path: Path) -> None:
    log = _log(50, np.random.default_rng(6), with_mag=False)
    write_sensor_log(log, tmp_path / "n.tlog")
    assert np.all(np.isnan(read_sensor_log(tmp_path / "n.tlog").mag_gauss))
    packet = MavlinkEncoder().highres_imu_values(1000, (0, 0, 9.8), (0, 0, 0))
    msg = mavlink2.MAVLink(None).parse_char(packet)
    assert msg.fields_updated == 0x3F and (msg.xmag, msg.ymag, msg.zmag) == (0.0, 0.0, 0.0)


def test_live_decoder_reads_the_mag() -> None:
    packet = MavlinkEncoder().highres_imu_values(
        2_000_000, (0, 0, 9.8), (0.1, 0, 0), mag_gauss=(0.2, -0.1, 0.4)
    )
    msg = mavlink2.MAVLink(None).parse_char(packet)
    assert msg.fields_updated == 0x1FF
    sample = Decoder().decode(msg)
    np.testing.assert_allclose(sample.mag_gauss, (0.2, -0.1, 0.4), rtol=1e-6)


def test_cutting_the_imu_columns_of_a_log_without_magnetometer_still_works() -> None:
    from dataclasses import replace

    import pytest

    log = _log(40, np.random.default_rng(7), with_mag=False)
    cut = replace(
        log, imu_time_s=log.imu_time_s[10:], accel_mps2=log.accel_mps2[10:], gyro_rps=log.gyro_rps[10:]
    )
    assert cut.mag_gauss.shape == (30, 3) and np.all(np.isnan(cut.mag_gauss))
    with_mag = _log(40, np.random.default_rng(7), with_mag=True)
    with pytest.raises(ValueError, match=r"mag_gauss \(40, 3\) must be \(30, 3\)"):
        replace(
            with_mag,
            imu_time_s=log.imu_time_s[10:],
            accel_mps2=log.accel_mps2[10:],
            gyro_rps=log.gyro_rps[10:],
        )
