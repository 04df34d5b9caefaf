"""The CLI contract of docs/contracts.md: every command has --help and exits 0 on it; errors are one line."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

APOGEE = Path(sys.executable).with_name("apogee")
COMMANDS = ["demo", "serve", "replay", "view", "estimate", "simulate", "import", "calibrate"]


def run_cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    exe = [str(APOGEE)] if APOGEE.exists() else [sys.executable, "-m", "server.cli.main"]
    return subprocess.run(
        [*exe, *args], capture_output=True, text=True, timeout=timeout, env={**os.environ, "NO_COLOR": "1"}
    )


def test_top_level_help_lists_every_command() -> None:
    result = run_cli("--help")
    assert result.returncode == 0
    for command in COMMANDS:
        assert command in result.stdout


@pytest.mark.parametrize("command", COMMANDS)
def test_each_command_has_help(command: str) -> None:
    result = run_cli(command, "--help")
    assert result.returncode == 0, result.stderr
    assert f"apogee {command}" in result.stdout


def test_unknown_command_is_a_usage_error() -> None:
    result = run_cli("launch")
    assert result.returncode == 2
    assert "invalid choice" in result.stderr


def _modules_loaded_by(*args: str) -> set[str]:
    """The modules a fresh interpreter holds after ``apogee ARGS`` (help exits through SystemExit)."""
    code = (
        "import sys\n"
        "from server.cli.main import main\n"
        "try:\n"
        f"    main({list(args)!r})\n"
        "except SystemExit:\n"
        "    pass\n"
        "print('\\n'.join(sorted(sys.modules)))\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    return set(result.stdout.split())


HEAVY = {"numpy", "numba", "scipy", "fastapi", "uvicorn", "viser", "pymavlink", "server.station"}


def test_help_loads_no_command_and_no_heavy_package() -> None:
    loaded = _modules_loaded_by("--help")
    assert not HEAVY & loaded, f"apogee --help imported {sorted(HEAVY & loaded)}"
    assert not {c.module for c in _commands()} & loaded


def test_estimate_help_loads_only_its_own_command() -> None:
    loaded = _modules_loaded_by("estimate", "--help")
    assert "server.cli.estimate" in loaded
    others = {c.module for c in _commands() if c.name != "estimate"}
    assert not (others | HEAVY) & loaded, (
        f"apogee estimate --help imported {sorted((others | HEAVY) & loaded)}"
    )


def _commands():
    from server.cli.main import COMMANDS as table

    return table


def test_the_help_lines_of_the_table_are_the_commands_own() -> None:
    """main.COMMANDS repeats each command's help line (so --help need not import it): they agree."""
    import argparse

    from server.cli.main import build_parser

    def help_lines(parser: argparse.ArgumentParser) -> dict[str, str]:
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        return {choice.dest: choice.help for choice in sub._choices_actions}

    assert [c.name for c in _commands()] == COMMANDS
    assert help_lines(build_parser()) == help_lines(build_parser(""))


def test_estimate_with_a_calibration_loads_no_station_and_no_web_server(tmp_path) -> None:
    """`apogee estimate --calibration` is a file tool: it must not import the station (FastAPI,
    uvicorn, viser) to read cal.json."""
    import numpy as np

    from estimator.calibration.fit import AccelCalibration, Calibration
    from replay.mavio.encode import write_sensor_log
    from replay.sim.simulate import simulate

    flight = simulate("model", seed=2, pad_time_s=2.0, imu_rate_hz=100.0)
    tlog, cal = tmp_path / "f.tlog", tmp_path / "cal.json"
    write_sensor_log(flight.log, tlog)
    identity = AccelCalibration(
        g_matrix=np.eye(3), bias_mps2=np.zeros(3), method="test", gauge="test", gravity_mps2=9.80665
    )
    cal.write_text(json.dumps(Calibration(accel=identity, gyro_bias_rps=np.zeros(3)).to_dict()))
    loaded = _modules_loaded_by(
        "estimate", str(tlog), "--out", str(tmp_path / "e.csv"), "--calibration", str(cal)
    )
    web = {"fastapi", "uvicorn", "viser", "server.station", "server.worker"}
    assert "estimator.calibration.fit" in loaded and not web & loaded, sorted(web & loaded)


def test_import_loads_no_estimator_kernels_and_no_station(tmp_path) -> None:
    """`apogee import` converts a log to a tlog: numpy and pymavlink, never numba (its import and
    registries cost most of a second), scipy or the station."""
    csv = Path(__file__).parents[1] / "data" / "altos_prometheus_cut"
    csv = csv / "2022-06-24-serial-5115-flight-0001-TeleMetrum.csv.gz"
    out = tmp_path / "f.tlog"
    loaded = _modules_loaded_by("import", "--out", str(out), "altos", str(csv))
    assert out.stat().st_size > 0
    heavy = {"numba", "llvmlite", "scipy", "fastapi", "uvicorn", "viser", "server.station", "estimator.run"}
    assert not heavy & loaded, f"apogee import imported {sorted(heavy & loaded)}"
