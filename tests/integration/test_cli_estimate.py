"""`apogee estimate` on a real radio log (a copter, never a rocket: it must not crash, and say so)."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
APOGEE = Path(sys.executable).with_name("apogee")
CUT = REPO / "tests" / "data" / "tlog" / "dronekit_flight_cut.tlog"
FULL = REPO.parent / "shared" / "data" / "real" / "tlog" / "dronekit_flight.tlog"
CONTRACT_COLUMNS = [
    "time_s",
    "qw",
    "qx",
    "qy",
    "qz",
    "tilt_deg",
    "roll_deg",
    "pitch_deg",
    "yaw_deg",
    "north_m",
    "east_m",
    "down_m",
    "vn_mps",
    "ve_mps",
    "vd_mps",
    "phase",
]
EVENT_KEYS = {
    "liftoff_s",
    "burnout_s",
    "apogee_s",
    "apogee_m",
    "drogue_s",
    "main_s",
    "landing_s",
    "landing_north_m",
    "landing_east_m",
}


def apogee(*args: str) -> subprocess.CompletedProcess[str]:
    exe = [str(APOGEE)] if APOGEE.exists() else [sys.executable, "-m", "server.cli.main"]
    return subprocess.run([*exe, *args], capture_output=True, text=True, timeout=300, env={**os.environ})


@pytest.mark.parametrize("path", [CUT, FULL], ids=["cut", "full"])
def test_estimate_a_real_tlog_without_crashing(path: Path, tmp_path: Path) -> None:
    if not path.exists():
        pytest.skip(f"{path} not present")
    out = tmp_path / "est.csv"
    result = apogee("estimate", str(path), "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert "liftoff       —" in result.stdout, result.stdout  # a copter log: no rocket flight in it
    with open(out) as fh:
        rows = list(csv.reader(fh))
    assert rows[0][: len(CONTRACT_COLUMNS)] == CONTRACT_COLUMNS
    times = [float(r[0]) for r in rows[1:]]
    assert len(times) > 50 and times == sorted(times)
    assert {r[15] for r in rows[1:]} == {"pad"}
    events = json.loads((tmp_path / "est.events.json").read_text())
    assert set(events) == EVENT_KEYS and events["liftoff_s"] is None and events["burnout_s"] == []


def test_estimate_refuses_a_missing_file_and_a_bad_axis(tmp_path: Path) -> None:
    result = apogee("estimate", str(tmp_path / "nope.tlog"), "--out", str(tmp_path / "e.csv"))
    assert result.returncode == 1 and "no such file" in result.stderr
    result = apogee("estimate", str(CUT), "--out", str(tmp_path / "e.csv"), "--axis", "+w")
    assert result.returncode == 1 and "+x -x +y -y +z -z" in result.stderr, result.stderr
