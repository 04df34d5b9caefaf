"""Import → tlog → replay.mavio.decode.read_sensor_log gives the imported samples back, within the
quantisation of the MAVLink fields; the onboard reference and the report travel beside them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from replay.importers import (
    import_flight,
    read_import_notes,
    read_onboard_reference,
    reference_events,
    write_imported_tlog,
)
from replay.mavio.decode import read_sensor_log
from replay.mavio.tlog import read_tlog

DATA = Path(__file__).resolve().parents[1] / "data"
TELEMEGA = DATA / "altos_prometheus_cut" / "2022-06-24-serial-6583-flight-0003-TeleMega.csv.gz"


def _round_trip(flight, path: Path):
    write_imported_tlog(flight, path)
    return read_sensor_log(path)


@pytest.mark.parametrize("source", ["cats", "altos"])
def test_samples_survive_the_tlog(tmp_path: Path, source: str) -> None:
    flight = (
        import_flight("cats", [DATA / "cats_hedy_cut"])
        if source == "cats"
        else import_flight("altos", [TELEMEGA])
    )
    log = flight.log
    back = _round_trip(flight, tmp_path / "flight.tlog")
    assert len(back.imu_time_s) == len(log.imu_time_s)
    assert np.max(np.abs(back.imu_time_s - log.imu_time_s)) <= 0.5e-6  # time_usec: 1 µs
    # HIGHRES_IMU floats are float32: relative 6e-8, plus an absolute floor for values near 0
    np.testing.assert_allclose(back.accel_mps2, log.accel_mps2, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(back.gyro_rps, log.gyro_rps, rtol=1e-6, atol=1e-7)
    assert len(back.baro_time_s) == len(log.baro_time_s)
    assert np.max(np.abs(back.baro_time_s - log.baro_time_s)) <= 0.5e-3  # time_boot_ms: 1 ms
    np.testing.assert_allclose(back.baro_pressure_pa, log.baro_pressure_pa, rtol=1e-7, atol=0.01)
    np.testing.assert_allclose(back.baro_temperature_c, log.baro_temperature_c, atol=0.005 + 1e-9)
    assert len(back.gps_time_s) == len(log.gps_time_s)
    np.testing.assert_allclose(back.gps_lat_deg, log.gps_lat_deg, atol=0.5e-7 + 1e-12)
    np.testing.assert_allclose(back.gps_lon_deg, log.gps_lon_deg, atol=0.5e-7 + 1e-12)
    np.testing.assert_array_equal(back.gps_fix_type, log.gps_fix_type)
    np.testing.assert_array_equal(back.gps_satellites, log.gps_satellites)
    three_d = log.gps_fix_type >= 3
    np.testing.assert_allclose(back.gps_alt_m[three_d], log.gps_alt_m[three_d], atol=0.5e-3 + 1e-9)
    # a 2-D fix (CATS: no altitude) is written with alt = 0, which readers must ignore
    assert np.all(back.gps_alt_m[~three_d] == 0.0)


def test_reference_and_report_travel_beside_the_sensors(tmp_path: Path) -> None:
    flight = import_flight("altos", [TELEMEGA])
    path = tmp_path / "prometheus.tlog"
    write_imported_tlog(flight, path)
    ref = read_onboard_reference(path)
    assert 0 < len(ref) < len(flight.reference)  # decimated to 20 Hz + state changes
    assert np.all(np.diff(ref.time_s) > 0)
    original = reference_events(flight.reference)
    carried = reference_events(ref)
    for key in ("liftoff_s", "apogee_s", "drogue_s"):
        assert carried[key] == pytest.approx(original[key], abs=0.5e-3), key
    assert carried["burnout_s"] == [pytest.approx(b, abs=0.5e-3) for b in original["burnout_s"]]
    assert carried["apogee_m"] == pytest.approx(original["apogee_m"], rel=1e-6)
    # at the rows sent, the values are the originals (float32)
    idx = np.searchsorted(flight.reference.time_s, ref.time_s - 1e-4)
    np.testing.assert_allclose(ref.height_m, flight.reference.height_m[idx], rtol=1e-6, atol=1e-4)
    np.testing.assert_array_equal(ref.state, flight.reference.state[idx])
    assert np.all(np.isnan(ref.tilt_deg))  # the export's tilt column is NaN: not sent
    notes = read_import_notes(path)
    assert notes[0] == "format altos (TeleMega serial 6583 flight 3)"
    assert "attitude unavailable (no usable gyro)" in notes
    assert len(notes) == 2 + len(flight.report.warnings)
    # the reference comes from its own component, so the vehicle's sequence numbers stay intact
    records = list(read_tlog(path))
    senders = {(r.msg.get_srcSystem(), r.msg.get_srcComponent()) for r in records}
    assert senders == {(1, 1), (1, 191)}
    for sender in senders:
        seq = np.array(
            [r.msg.get_seq() for r in records if (r.msg.get_srcSystem(), r.msg.get_srcComponent()) == sender]
        )
        steps = np.diff(seq) % 256
        assert np.all(steps == 1), f"{sender}: sequence numbers jump {sorted(set(steps.tolist()))}"


def test_live_reference_messages_decode_one_by_one(tmp_path: Path) -> None:
    from replay.importers import decode_reference_message

    flight = import_flight("altos", [TELEMEGA])
    path = tmp_path / "prometheus.tlog"
    write_imported_tlog(flight, path)
    decoded = [d for r in read_tlog(path) if (d := decode_reference_message(r.msg)) is not None]
    heights = [(t, v) for column, t, v in decoded if column == "height_m"]
    states = [(t, v) for column, t, v in decoded if column == "state"]
    table = read_onboard_reference(path)
    assert len(heights) == int(np.isfinite(table.height_m).sum())
    assert max(v for _, v in heights) == pytest.approx(reference_events(table)["apogee_m"])
    assert states[0][1] == "pad" and {"boost", "coast", "drogue"} <= {v for _, v in states}
    # the vehicle's own messages are not reference messages
    assert all(decode_reference_message(r.msg) is None for r in read_tlog(path, types={"HIGHRES_IMU"}))
