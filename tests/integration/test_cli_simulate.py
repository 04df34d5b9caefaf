"""`apogee simulate` end to end, in a subprocess: every preset writes a tlog that reads back,
a truth CSV at the IMU times and the events JSON beside it; bad input is one clear line."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from replay.mavio.decode import read_sensor_log
from replay.sim.rocket_config import preset_names
from replay.sim.simulate import TRUTH_COLUMNS, read_truth_csv

APOGEE = Path(sys.executable).with_name("apogee")


def run_cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    exe = [str(APOGEE)] if APOGEE.exists() else [sys.executable, "-m", "server.cli.main"]
    return subprocess.run(
        [*exe, *args], capture_output=True, text=True, timeout=timeout, env=dict(os.environ)
    )


@pytest.mark.slow
@pytest.mark.parametrize("preset", preset_names())
def test_simulate_every_preset(preset: str, tmp_path: Path) -> None:
    tlog, truth = tmp_path / f"{preset}.tlog", tmp_path / f"{preset}.csv"
    result = run_cli(
        "simulate", "--preset", preset, "--out", str(tlog), "--truth", str(truth), "--imu-rate", "50",
        "--pad-time", "3", "--seed", "3",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    lines = result.stdout.strip().splitlines()
    assert len(lines) == 1 and preset in lines[0] and "apogee" in lines[0], result.stdout
    events = json.loads((tmp_path / f"{preset}.events.json").read_text())
    assert events["apogee_m"] > 100 and events["landing_s"] > events["apogee_s"] > events["liftoff_s"] >= 3.0
    cols = read_truth_csv(truth)
    assert tuple(cols) == TRUTH_COLUMNS
    log = read_sensor_log(tlog)
    assert len(log.imu_time_s) == len(cols["time_s"]), (len(log.imu_time_s), len(cols["time_s"]))
    np.testing.assert_allclose(log.imu_time_s, cols["time_s"], atol=1e-6)
    assert len(log.gps_time_s) > 10 * (cols["time_s"][-1] - 1) * 0.9
    assert len(log.baro_time_s) > 40 * cols["time_s"][-1]
    # the pad reads +1 g along the rocket axis (+x), to within the rail's lean
    pad = cols["phase"] == "pad"
    assert 9.5 < float(np.mean(log.accel_mps2[pad, 0])) < 9.9


def test_axis_and_config_options(tmp_path: Path) -> None:
    config = tmp_path / "rocket.toml"
    preset = (Path(__file__).resolve().parents[2] / "replay" / "sim" / "presets" / "model.toml").read_text()
    config.write_text(preset.replace("pad_time_s = 60.0", "pad_time_s = 2.0"))
    tlog, truth = tmp_path / "f.tlog", tmp_path / "t.csv"
    result = run_cli(
        "simulate", "--config", str(config), "--out", str(tlog), "--truth", str(truth), "--imu-rate", "50",
        "--axis", "+z", "--quiet",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""
    log = read_sensor_log(tlog)
    pad = read_truth_csv(truth)["phase"] == "pad"
    assert 100 <= pad.sum() <= 103, pad.sum()  # 2 s at 50 Hz, until the thrust lifts it
    mean = np.mean(log.accel_mps2[pad], axis=0)
    assert mean[2] > 9.5 and abs(mean[0]) < 1.0 and abs(mean[1]) < 1.0, mean


def test_bad_preset_is_one_line_listing_the_presets(tmp_path: Path) -> None:
    result = run_cli("simulate", "--preset", "hihg-power", "--out", str(tmp_path / "f.tlog"), "--truth",
                     str(tmp_path / "t.csv"))  # fmt: skip
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith('apogee: error: unknown preset "hihg-power" (presets: ')
    for name in preset_names():
        assert name in lines[0]
    assert not (tmp_path / "f.tlog").exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--axis", "+w"], 'axis = "+w" is not one of +x -x +y -y +z -z'),
        (["--imu-rate", "0"], "--imu-rate 0 must be in [5, 5000] Hz"),
        (["--config", "/nonexistent/rocket.toml"], "No such file"),
    ],
)
def test_bad_options_are_one_line(args: list[str], message: str, tmp_path: Path) -> None:
    result = run_cli("simulate", "--out", str(tmp_path / "f.tlog"), "--truth", str(tmp_path / "t.csv"), *args)
    assert result.returncode == 1, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert message in result.stderr, result.stderr
