"""`apogee estimate --calibration cal.json`: a flight logged by a distorted IMU, corrected by its
calibration, estimates as the same flight logged by a perfect IMU."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from estimator.calibration.fit import AccelCalibration, Calibration
from replay.mavio.encode import write_sensor_log
from replay.sim.simulate import simulate

APOGEE = Path(sys.executable).with_name("apogee")
G = np.array([[1.03, 0.01, 0.0], [-0.008, 0.97, 0.006], [0.004, 0.0, 1.02]])
"""Scale errors of 2-3 % and cross-axis terms, in the calibration model a_m = G a + b."""
B_ACCEL = np.array([0.35, -0.25, 0.30])
B_GYRO = np.radians([0.8, -0.6, 0.7])


def run_estimate(tlog: Path, out: Path, *extra: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(APOGEE), "estimate", str(tlog), "--out", str(out), *extra],
        capture_output=True,
        text=True,
        timeout=300,
    )


def estimate(tlog: Path, out: Path, *extra: str) -> tuple[dict, np.ndarray]:
    result = run_estimate(tlog, out, *extra)
    assert result.returncode == 0, result.stderr
    with out.open() as f:
        tilt = np.array([float(row["tilt_deg"]) for row in csv.DictReader(f)])
    return json.loads(out.with_suffix(".events.json").read_text()), tilt


@pytest.mark.slow
def test_a_calibrated_distorted_imu_estimates_as_a_perfect_one(tmp_path: Path) -> None:
    flight = simulate("model", seed=3, imu_rate_hz=100.0, pad_time_s=5.0)
    perfect = flight.log
    distorted = replace(
        perfect,
        accel_mps2=perfect.accel_mps2 @ G.T + B_ACCEL,
        gyro_rps=perfect.gyro_rps + B_GYRO,
    )
    write_sensor_log(perfect, tmp_path / "perfect.tlog")
    write_sensor_log(distorted, tmp_path / "distorted.tlog")
    cal = Calibration(AccelCalibration(G, B_ACCEL, "least-squares", "test", 9.80665), B_GYRO)
    (tmp_path / "cal.json").write_text(json.dumps(cal.to_dict()))

    ev_perfect, tilt_perfect = estimate(tmp_path / "perfect.tlog", tmp_path / "p.csv")
    ev_cal, tilt_cal = estimate(
        tmp_path / "distorted.tlog", tmp_path / "c.csv", "--calibration", str(tmp_path / "cal.json")
    )
    ev_raw, tilt_raw = estimate(tmp_path / "distorted.tlog", tmp_path / "r.csv")

    assert ev_cal["apogee_m"] == pytest.approx(ev_perfect["apogee_m"], rel=1e-3)
    assert ev_cal["apogee_s"] == pytest.approx(ev_perfect["apogee_s"], abs=0.02)
    assert ev_cal["liftoff_s"] == pytest.approx(ev_perfect["liftoff_s"], abs=0.02)
    n = min(len(tilt_cal), len(tilt_perfect))
    cal_diff = float(np.nanmax(np.abs(tilt_cal[:n] - tilt_perfect[:n])))
    raw_diff = float(np.nanmax(np.abs(tilt_raw[:n] - tilt_perfect[:n])))
    assert cal_diff < 0.05, f"calibrated tilt differs from the perfect IMU's by up to {cal_diff:.3f}°"
    assert raw_diff > 10 * cal_diff, f"uncorrected {raw_diff:.3f}° vs corrected {cal_diff:.3f}°: no effect?"


def test_a_bad_calibration_file_is_one_clear_line(tmp_path: Path) -> None:
    tlog = tmp_path / "f.tlog"
    write_sensor_log(simulate("model", seed=1, imu_rate_hz=100.0, pad_time_s=2.0).log, tlog)
    bad = tmp_path / "cal.json"
    bad.write_text('{"model": "something else"}')
    for path in (bad, tmp_path / "missing.json"):
        result = run_estimate(tlog, tmp_path / "e.csv", "--calibration", str(path))
        assert result.returncode == 1
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("apogee: error:") and str(path.name) in lines[0], lines
