"""One calibration, one correction: the live worker (per sample) and the headless estimate (per log)
correct a recording to the same bits, and cal.json has one writer."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from estimator.calibration.fit import Calibration
from estimator.calibration.session import solve_session
from estimator.samples import ImuSample
from replay.sim.calibration_poses import simulate_calibration_session
from server.station import load_calibration
from server.worker import imu_corrector

G = np.array([[1.03, 0.01, 0.0], [-0.008, 0.97, 0.006], [0.004, 0.0, 1.02]])
B_ACCEL = np.array([0.35, -0.25, 0.30])
B_GYRO = np.radians([0.8, -0.6, 0.7])


def _session():
    log, truth = simulate_calibration_session(
        g_matrix=G, accel_bias_mps2=B_ACCEL, gyro_bias_rps=B_GYRO, seed=4
    )
    result = solve_session(log.imu_time_s, log.accel_mps2, log.gyro_rps)
    assert result.ok, result.problems
    return log, result


def test_live_and_headless_corrections_agree_exactly(tmp_path: Path) -> None:
    log, result = _session()
    path = result.save(tmp_path / "cal.json", source="sim")
    data = load_calibration(path)  # what the station hands the worker
    headless = Calibration.from_dict(data).apply_to(log)  # what `apogee estimate --calibration` runs
    correct = imu_corrector(data)
    live = [correct(s) for s in log.samples() if isinstance(s, ImuSample)]
    live_accel = np.array([s.accel_mps2 for s in live])
    live_gyro = np.array([s.gyro_rps for s in live])
    assert len(live) == len(headless.imu_time_s) > 1000
    differ = np.flatnonzero(np.any(live_accel != headless.accel_mps2, axis=1))
    assert differ.size == 0, f"{differ.size} samples differ, first {differ[:3]}"
    assert np.array_equal(live_gyro, headless.gyro_rps)
    # and it is a correction: G⁻¹ (a_m − b) undoes the distortion simulated
    expected = np.linalg.solve(G, (log.accel_mps2 - B_ACCEL).T).T
    assert np.abs(headless.accel_mps2 - expected).max() < 0.05, "within the solve's error of the truth"
    assert np.abs(log.accel_mps2 - expected).max() > 0.3, "the raw readings were distorted"


def test_the_one_cal_json_writer_writes_json_without_nan_atomically(tmp_path: Path) -> None:
    _, result = _session()
    result.poses[0].residual_mg = math.nan  # a pose the solve could not judge
    out = tmp_path / "cal.json"
    out.write_text("old")
    result.save(out, source="bench")
    data = json.loads(out.read_text())  # strict JSON: NaN would have been written as NaN
    assert data["source"] == "bench" and data["session"]["poses"][0]["residual_mg"] is None
    assert set(data["session"]) == {"method", "warnings", "poses"}
    assert data["session"] == json.loads(json.dumps(result.cal_json_session()))
    assert not list(tmp_path.glob("*.tmp")), "the temporary file was renamed over cal.json"
    Calibration.from_dict(data, source=str(out))
