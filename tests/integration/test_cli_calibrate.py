"""`apogee calibrate` end to end in a subprocess: a synthetic session tlog in, cal.json out or a clear no."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from estimator.calibration.fit import Calibration
from replay.mavio.encode import write_sensor_log
from replay.sim.calibration_poses import simulate_calibration_session

APOGEE = Path(sys.executable).with_name("apogee")
ERRORS = {
    "g_matrix": np.eye(3) + np.array([[0.015, -0.01, 0.004], [0.008, -0.018, 0.012], [-0.006, 0.003, 0.01]]),
    "accel_bias_mps2": np.array([0.25, -0.15, 0.3]),
    "gyro_bias_rps": np.radians([0.4, -0.5, 0.2]),
}


def run_cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    exe = [str(APOGEE)] if APOGEE.exists() else [sys.executable, "-m", "server.cli.main"]
    return subprocess.run(
        [*exe, *args], capture_output=True, text=True, timeout=timeout, env=dict(os.environ)
    )


def session_tlog(tmp_path: Path, name: str, **kwargs) -> Path:  # type: ignore[no-untyped-def]
    log, _ = simulate_calibration_session(**{**ERRORS, **kwargs})
    path = tmp_path / f"{name}.tlog"
    write_sensor_log(log, path)
    return path


def test_good_session_writes_cal_json(tmp_path: Path) -> None:
    tlog = session_tlog(tmp_path, "good", seed=1)
    out = tmp_path / "cal.json"
    result = run_cli("calibrate", str(tlog), "--out", str(out), "--quiet")
    assert result.returncode == 0, result.stderr
    assert "method: six-position" in result.stdout and "verdict: GOOD" in result.stdout, result.stdout
    table = [
        line.split()
        for line in result.stdout.splitlines()
        if line[:2] in ("+x", "-x", "+y", "-y", "+z", "-z")
    ]
    assert [row[0] for row in table] == ["+x", "-x", "+y", "-y", "+z", "-z"] and all(
        r[-1] == "ok" for r in table
    )
    data = json.loads(out.read_text())
    assert data["model"] == "a_m = G a + b; w_m = w + b_g" and data["source"] == "good.tlog"
    assert len(data["session"]["poses"]) == 6
    cal = Calibration.from_dict(data, source=str(out))
    g_err = np.abs(cal.accel.g_matrix - ERRORS["g_matrix"]).max()
    b_err = np.abs(cal.accel.bias_mps2 - ERRORS["accel_bias_mps2"]).max()
    bg_err = np.degrees(np.abs(cal.gyro_bias_rps - ERRORS["gyro_bias_rps"])).max()
    assert g_err < 2e-3 and b_err < 0.01 and bg_err < 0.01, (g_err, b_err, bg_err)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"poses": ["+x", "-x", "+y", "+z", "-z"]}, "pose -y missing"),
        ({"bump": (4, 5.0)}, "motion during pose +z"),
        ({"poses": ["+x", "-x", "+y", "-y", "+z", "-z", "-x"]}, "duplicate poses: -x"),
    ],
)
def test_bad_sessions_are_rejected_without_writing(tmp_path: Path, kwargs: dict, message: str) -> None:
    tlog = session_tlog(tmp_path, "bad", seed=2, **kwargs)
    out = tmp_path / "cal.json"
    result = run_cli("calibrate", str(tlog), "--out", str(out), "--quiet")
    assert result.returncode == 1, result.stdout
    err = result.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("apogee: error: calibration rejected: "), result.stderr
    assert message in err[0], err
    assert "verdict: REJECTED" in result.stdout and not out.exists()


def test_bad_arguments(tmp_path: Path) -> None:
    result = run_cli("calibrate", str(tmp_path / "none.tlog"), "--out", str(tmp_path / "cal.json"))
    assert result.returncode == 1 and "none.tlog: no such file" in result.stderr
    tlog = session_tlog(tmp_path, "s", seed=3)
    result = run_cli("calibrate", str(tlog), "--out", str(tmp_path / "nodir" / "cal.json"))
    assert result.returncode == 1 and "does not exist" in result.stderr
    result = run_cli("calibrate", str(tlog), "--out", str(tmp_path / "cal.json"), "--gravity", "1")
    assert result.returncode == 1 and "--gravity 1" in result.stderr


def test_wrong_units_in_the_recording(tmp_path: Path) -> None:
    # A flight computer that puts g, not m/s², into HIGHRES_IMU.
    log, _ = simulate_calibration_session(seed=4)
    log.accel_mps2 = log.accel_mps2 / 9.80665
    path = tmp_path / "in_g.tlog"
    write_sensor_log(log, path)
    result = run_cli("calibrate", str(path), "--out", str(tmp_path / "cal.json"), "--quiet")
    assert result.returncode == 1
    assert "calibration rejected: wrong units" in result.stderr and "looks like g" in result.stderr, (
        result.stderr
    )
