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


def test_estimate_screens_forged_times_and_absurd_values_and_says_how_many(tmp_path: Path) -> None:
    """A simulated flight with three hostile IMU packets mixed in (stamped 3 s and 10⁶ s ahead, and
    an acceleration of 10³⁸): the same apogee as the clean file, and the summary counts them."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink2

    from replay.mavio.encode import write_sensor_log
    from replay.sim.simulate import simulate

    flight = simulate("model", seed=3, pad_time_s=3.0, imu_rate_hz=200.0)
    clean, hostile = tmp_path / "clean.tlog", tmp_path / "hostile.tlog"
    write_sensor_log(flight.log, clean)
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    liftoff = flight.truth.events["liftoff_s"]

    def imu(t: float, az: float) -> bytes:
        return mav.highres_imu_encode(int(t * 1e6), 0, 0, az, 0, 0, 0, 0, 0, 0, 1013, 0, 0, 20, 0x3F, 0).pack(
            mav
        )

    extra = [
        (liftoff + 1.0012, imu(liftoff + 4.0, -9.8)),
        (liftoff + 2.0012, imu(liftoff + 1e6, -9.8)),
        (liftoff + 3.0012, imu(liftoff + 3.0013, 1e38)),
    ]
    write_sensor_log(flight.log, hostile, extra=extra)
    results = [apogee("estimate", str(p), "--out", str(tmp_path / f"{p.stem}.csv")) for p in (clean, hostile)]
    for r in results:
        assert r.returncode == 0, r.stderr
    lines = [dict(line.split(None, 1) for line in r.stdout.splitlines() if line.strip()) for r in results]
    assert "screened 0 samples dropped" in " ".join(results[0].stdout.split())
    assert (
        "3 samples dropped (time far ahead of the clock: 2; out of range: imu 1); 0 out of order"
        in lines[1]["screened"]
    ), results[1].stdout
    assert lines[1]["apogee"] == lines[0]["apogee"], "the hostile packets changed the estimate"
