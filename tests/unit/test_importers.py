"""Importers on the committed real-flight cuts (CATS Hedy, AltOS Prometheus; MIT) and on files
written here: units, columns, the broken TeleMega columns, CATS −y up, malformed rows, clocks."""

from __future__ import annotations

import csv
import gzip
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from replay.importers import FORMATS, import_flight
from replay.importers.common import (
    STANDARD_GRAVITY_MPS2,
    ImportReport,
    column_health,
    describe_timing,
    infer_accel_unit,
    infer_pressure_scale,
    pad_up_axis,
    rate_segments,
    reference_events,
)

DATA = Path(__file__).resolve().parents[1] / "data"
CATS = DATA / "cats_hedy_cut"
ALTOS = DATA / "altos_prometheus_cut"
TELEMEGA = ALTOS / "2022-06-24-serial-6583-flight-0003-TeleMega.csv.gz"
TELEMETRUM = ALTOS / "2022-06-24-serial-5115-flight-0001-TeleMetrum.csv.gz"


def _raw_rows(path: Path) -> tuple[list[str], list[list[str]]]:
    with gzip.open(path, "rt") as f:
        rows = list(csv.reader(f))
    return [c.strip().lstrip("#") for c in rows[0]], rows[1:]


# ----------------------------------------------------------------------------- AltOS


@pytest.fixture(scope="module")
def telemega():
    return import_flight("altos", [TELEMEGA])


@pytest.fixture(scope="module")
def telemetrum():
    return import_flight("altos", [TELEMETRUM])


def test_telemega_dead_imu_columns_are_reported(telemega) -> None:
    warnings = "\n".join(telemega.report.warnings)
    assert "accel_x/y/z are all zero" in warnings, warnings
    assert "gyro columns stuck at 64 — attitude unavailable" in warnings, warnings
    assert "gyro_yaw all zero" in warnings, warnings
    assert telemega.report.attitude_available is False
    assert "tilt column is all NaN" in warnings


def test_telemega_without_gyro_keeps_altitude_and_phases(telemega) -> None:
    log, ref = telemega.log, telemega.reference
    header, rows = _raw_rows(TELEMEGA)
    i_acc, i_time = header.index("acceleration"), header.index("time")
    # axial only: x = AltOS acceleration + g0, lateral and gyro zero (not measured)
    first_accel = float(rows[0][i_acc])
    assert log.accel_mps2[0, 0] == pytest.approx(first_accel + STANDARD_GRAVITY_MPS2, abs=1e-9)
    assert np.all(log.accel_mps2[:, 1:] == 0) and np.all(log.gyro_rps == 0)
    # vehicle time = AltOS time + 1 s, strictly increasing after the repeated rows were dropped
    assert log.imu_time_s[0] == pytest.approx(float(rows[0][i_time]) + 1.0)
    assert np.all(np.diff(log.imu_time_s) > 0)
    assert "rows repeat the previous row's time stamp" in "\n".join(telemega.report.warnings)
    # barometer in Pa, GPS fixes about 1 Hz
    assert 80_000 < log.baro_pressure_pa[0] < 90_000
    assert 30 <= len(log.gps_time_s) <= 40, len(log.gps_time_s)
    assert np.all(log.gps_fix_type == 3)
    events = reference_events(ref)
    assert events["liftoff_s"] == pytest.approx(1.0, abs=1e-9)  # AltOS time 0 = its boost detection
    assert events["apogee_m"] == pytest.approx(3898.37, abs=0.01)
    assert events["burnout_s"] == [pytest.approx(5.85, abs=0.011)]
    assert events["drogue_s"] == pytest.approx(29.5, abs=0.011)


def test_telemetrum_is_axial_only_and_says_so(telemetrum) -> None:
    report = telemetrum.report
    assert not report.attitude_available
    assert "axial accelerometer only" in report.axis_note
    assert any("no gyro in this export" in w for w in report.warnings)
    assert reference_events(telemetrum.reference)["apogee_m"] == pytest.approx(3903.77, abs=0.01)
    # the pad reads ≈ 1 g along +x once AltOS's pad offset is put back
    axis, lean = pad_up_axis(telemetrum.log.accel_mps2)
    assert axis == "+x" and lean == 0.0


def test_altos_rejects_two_files_and_missing_columns(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="expected one AltosUI CSV"):
        import_flight("altos", [TELEMEGA, TELEMETRUM])
    bad = tmp_path / "bad.csv"
    bad.write_text("time,state_name,pressure\n0.0,boost,86000\n")
    with pytest.raises(ValueError, match="missing column"):
        import_flight("altos", [bad])


# ----------------------------------------------------------------------------- CATS


@pytest.fixture(scope="module")
def cats():
    return import_flight("cats", [CATS])


def test_cats_units_and_minus_y_up_on_the_pad(cats) -> None:
    log, report = cats.log, cats.report
    header, rows = _raw_rows(CATS / "imu.csv.gz")
    raw = np.array([[float(r[header.index(c)]) for c in ("Ax", "Ay", "Az", "Gx", "Gy", "Gz")] for r in rows])
    np.testing.assert_allclose(log.accel_mps2, raw[:, :3], atol=1e-12)
    np.testing.assert_allclose(log.gyro_rps, np.radians(raw[:, 3:]), atol=1e-12)
    assert any("accel unit m/s²" in f for f in report.found), report.found
    assert any("gyro unit °/s" in f for f in report.found), report.found
    axis, lean = pad_up_axis(log.accel_mps2)
    assert axis == "-y", axis
    assert lean < 10.0
    assert "-y axis points up" in report.axis_note
    assert report.attitude_available
    assert not any("stuck" in w or "all zero" in w for w in report.warnings), report.warnings


def test_cats_clocks_gps_and_reference(cats) -> None:
    log, ref, report = cats.log, cats.reference, cats.report
    assert report.time_offset_s == 1.0
    assert log.imu_time_s[0] == pytest.approx(-0.756 + 1.0)
    assert any("flightInfo samples +5.0 ms from the IMU" in f for f in report.found), report.found
    # 2-D fixes: no altitude in gnssInfo.csv
    assert np.all(np.isnan(log.gps_alt_m))
    assert set(np.unique(log.gps_fix_type)) <= {0, 2}
    assert any("satellites = 193" in w for w in report.warnings)
    assert 255 in log.gps_satellites  # the invalid count became "unknown"
    events = reference_events(ref)
    assert events["apogee_m"] == pytest.approx(5230.37, abs=0.01)
    assert events["apogee_s"] == pytest.approx(33.289 + 1.0, abs=1e-6)
    assert any("log ends in flight" in w for w in report.warnings)


def test_cats_accepts_the_files_and_skips_malformed_rows(tmp_path: Path) -> None:
    for name in ("imu", "baro", "gnssInfo", "flightInfo"):
        shutil.copy(CATS / f"{name}.csv.gz", tmp_path / f"{name}.csv.gz")
    with gzip.open(CATS / "imu.csv.gz", "rt") as f:
        lines = f.readlines()
    lines.insert(50, "12.3,IMU0,not-a-number,1,2,3,4,5\n")
    lines.insert(80, "12.4,IMU0,1,2\n")
    (tmp_path / "imu.csv").write_text("".join(lines))
    (tmp_path / "imu.csv.gz").unlink()
    flight = import_flight("cats", [tmp_path / "imu.csv", tmp_path / "baro.csv.gz"])
    assert flight.report.skipped_rows["imu.csv"] == 2
    assert len(flight.log.imu_time_s) == len(lines) - 1 - 2
    assert any("missing gnssInfo.csv, flightInfo.csv" in w for w in flight.report.warnings)
    with pytest.raises(ValueError, match="no imu.csv"):
        import_flight("cats", [tmp_path / "baro.csv.gz"])


def test_unknown_format_lists_the_valid_ones() -> None:
    with pytest.raises(ValueError, match="valid formats: altos, cats, tars"):
        import_flight("rrc3", [CATS])
    assert set(FORMATS) == {"altos", "cats", "tars"}


# ----------------------------------------------------------------------------- checks


def test_accel_unit_inferred_from_the_pad_magnitude(rng) -> None:
    still_g = np.tile([0.02, -0.99, 0.05], (20, 1)) + 0.003 * rng.standard_normal((20, 3))
    report = ImportReport(format="test")
    assert infer_accel_unit("imu", still_g, "g", report) == STANDARD_GRAVITY_MPS2
    assert not report.warnings
    report = ImportReport(format="test")
    assert infer_accel_unit("imu", still_g * STANDARD_GRAVITY_MPS2, "g", report) == 1.0
    assert any("documented in g but |a| = 9.69" in w for w in report.warnings), report.warnings
    report = ImportReport(format="test")
    assert infer_accel_unit("imu", still_g * 3.0, "m/s²", report) == 1.0
    assert any("neither ≈1 (g) nor ≈9.81" in w for w in report.warnings)


def test_pressure_unit_inferred() -> None:
    report = ImportReport(format="test")
    assert infer_pressure_scale("baro", np.array([1025.97, 1025.9]), report) == 100.0
    assert infer_pressure_scale("baro", np.array([86444.0]), report) == 1.0
    assert infer_pressure_scale("baro", np.array([101.3]), report) == 1000.0


def test_column_health_finds_zero_stuck_and_passes_a_real_spin(rng, cats) -> None:
    stuck = 64.1 + 0.1 * rng.standard_normal(500)
    stuck[:3] = 0.0
    assert column_health("g", stuck, zero_tol=0.05, stuck_min_abs=10, stuck_band=1).problem == "stuck"
    zero = np.zeros(100)
    zero[5] = 0.03
    assert column_health("g", zero, zero_tol=0.05, stuck_min_abs=10, stuck_band=1).problem == "all zero"
    assert (
        column_health("g", np.full(9, np.nan), zero_tol=0.05, stuck_min_abs=10, stuck_band=1).problem
        == "all NaN"
    )
    for k in range(3):  # CATS Hedy's real gyro, spinning up to 1750 °/s: alive
        gyro_dps = np.degrees(cats.log.gyro_rps[:, k])
        verdict = column_health("g", gyro_dps, zero_tol=0.05, stuck_min_abs=10, stuck_band=1)
        assert verdict.problem is None, (k, verdict)


def test_timing_reports_rate_changes_gaps_and_jitter(rng) -> None:
    t = np.concatenate([np.arange(0, 10, 0.01), 10 + np.arange(0, 30, 0.1)])
    t = np.delete(t, np.arange(1100, 1110))  # a 1.1 s gap in the 10 Hz part
    t[:1000] += 0.002 * rng.standard_normal(1000)
    t.sort()
    segments = rate_segments(t)
    assert [r for _, _, r in segments] == [pytest.approx(100, rel=0.03), pytest.approx(10, rel=0.03)], (
        segments
    )
    assert segments[1][0] == pytest.approx(10.0, abs=0.2)
    report = ImportReport(format="test")
    describe_timing("imu", t, report)
    text = "\n".join(report.warnings)
    assert re.search(r"the sample rate changes once \((99|100|101) Hz → 10 Hz\)", text), text
    assert "1 gaps longer than 3× the local sample interval; the largest is 1.100 s" in text, text
    assert "uneven sample times" in text, text


def test_pad_up_axis_snaps_to_the_nearest_body_axis() -> None:
    lean = math.radians(8.0)
    a = np.tile([9.81 * math.sin(lean), 0.0, -9.81 * math.cos(lean)], (5, 1))
    axis, angle = pad_up_axis(a)
    assert axis == "-z" and angle == pytest.approx(8.0, abs=1e-9)


def _rewrite_altos(src: Path, dst: Path, edit) -> None:
    """Copy an AltosUI export with ``edit(header, row) -> row`` applied to every data row."""
    header, rows = _raw_rows(src)
    with open(dst, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["#" + header[0], *header[1:]])
        for row in rows:
            writer.writerow(edit(header, row))


def test_altos_without_gps_columns_says_so(tmp_path: Path) -> None:
    header, rows = _raw_rows(TELEMEGA)
    gps = {"nsat", "latitude", "longitude", "hour", "minute", "second", "locked"}
    keep = [i for i, name in enumerate(header) if name not in gps]
    path = tmp_path / "easymega.csv"
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow([("#" if i == 0 else "") + header[i] for i in keep])
        for row in rows:
            writer.writerow([row[i] for i in keep])
    flight = import_flight("altos", [path])
    assert len(flight.log.gps_time_s) == 0
    assert any("no GPS columns" in w for w in flight.report.warnings), flight.report.warnings
    assert len(flight.log.baro_time_s) > 1000


def test_altos_with_a_working_imu_uses_all_three_axes(tmp_path: Path, rng) -> None:
    """A TeleMega export whose IMU works (values written here): the 3-axis path, units checked."""

    def edit(header: list[str], row: list[str]) -> list[str]:
        row = list(row)
        axial = float(row[header.index("acceleration")]) + STANDARD_GRAVITY_MPS2
        for name, value in (
            ("accel_x", 0.3 * rng.standard_normal()),
            ("accel_y", 0.3 * rng.standard_normal()),
            ("accel_z", axial),
            ("gyro_roll", 3.0 * rng.standard_normal()),
            ("gyro_pitch", 3.0 * rng.standard_normal()),
            ("gyro_yaw", 200.0 + 3.0 * rng.standard_normal()),
        ):
            row[header.index(name)] = f"{value:.3f}"
        return row

    path = tmp_path / "telemega_ok.csv"
    _rewrite_altos(TELEMEGA, path, edit)
    flight = import_flight("altos", [path])
    report = flight.report
    assert report.attitude_available, report.warnings
    assert not any("stuck" in w or "all zero" in w for w in report.warnings), report.warnings
    assert any("accel unit m/s²" in f for f in report.found), report.found
    # through (accel_z, gyro_yaw) is −z of the right-handed body frame (AltOS's axes are left-handed)
    assert "pad up axis -z" in report.axis_note
    assert np.median(np.degrees(flight.log.gyro_rps[:, 2])) == pytest.approx(-200.0, abs=1.0)


def test_reference_states_that_contradict_the_height_are_reported() -> None:
    from replay.importers.common import OnboardReference, check_reference, phase_array

    t = np.arange(0.0, 100.0, 1.0)
    h = np.where(t < 30, 100.0 * t, np.maximum(3000.0 - 40.0 * (t - 30), 0.0))
    state = phase_array(["boost"] * 5 + ["coast"] * 20 + ["drogue"] * 30 + ["landed"] * 45)
    nan = np.full(len(t), np.nan)
    report = ImportReport(format="test")
    check_reference(OnboardReference(t, h, nan, nan, nan, state), report)
    text = "\n".join(report.warnings)
    assert "says landed at t = 55.00 s while its own height reads 2000 m" in text, text
    assert "drogue state at t = 25.00 s, 500 m below the maximum height" in text, text


def test_cats_second_imu_and_reordered_rows_are_reported(tmp_path: Path) -> None:
    with gzip.open(CATS / "imu.csv.gz", "rt") as f:
        header, *rows = f.readlines()
    rows = rows[:400]
    second = [r.replace("IMU0", "IMU1", 1) for r in rows[:100]]
    shuffled = rows[:200] + rows[250:260] + rows[200:250] + rows[260:]  # ten rows late
    (tmp_path / "imu.csv").write_text(header + "".join(shuffled + second))
    flight = import_flight("cats", [tmp_path / "imu.csv"])
    text = "\n".join(flight.report.warnings)
    assert "several sensors in the file; using IMU0, ignoring IMU1 (100 rows)" in text, text
    assert "time goes backwards 1 times; rows sorted by time" in text, text
    assert len(flight.log.imu_time_s) == 400
    assert np.all(np.diff(flight.log.imu_time_s) > 0)


def test_write_cats_then_import_gives_the_log_back(tmp_path: Path, cats) -> None:
    from replay.importers.cats import write_cats

    write_cats(cats.log, tmp_path, reference=cats.reference, time_shift_s=-cats.report.time_offset_s)
    back = import_flight("cats", [tmp_path])
    assert back.report.time_offset_s == cats.report.time_offset_s
    np.testing.assert_allclose(back.log.imu_time_s, cats.log.imu_time_s, atol=1e-9)
    np.testing.assert_allclose(back.log.accel_mps2, cats.log.accel_mps2, rtol=1e-9)
    np.testing.assert_allclose(back.log.gyro_rps, cats.log.gyro_rps, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(back.log.baro_pressure_pa, cats.log.baro_pressure_pa)
    np.testing.assert_allclose(back.reference.height_m, cats.reference.height_m, rtol=1e-9)
