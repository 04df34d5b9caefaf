"""`apogee import` in a subprocess, on the committed CATS and AltOS cuts."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from replay.importers import read_import_notes, read_onboard_reference, reference_events

APOGEE = Path(sys.executable).with_name("apogee")
DATA = Path(__file__).resolve().parents[1] / "data"


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    exe = [str(APOGEE)] if APOGEE.exists() else [sys.executable, "-m", "server.cli.main"]
    return subprocess.run(
        [*exe, *args], capture_output=True, text=True, timeout=120, env={**os.environ, "NO_COLOR": "1"}
    )


def test_import_cats_directory_prints_report_and_writes_tlog(tmp_path: Path) -> None:
    out = tmp_path / "hedy.tlog"
    result = run_cli("import", "cats", str(DATA / "cats_hedy_cut"), "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert "found: imu: accel unit m/s²" in result.stdout
    assert "-y axis points up" in result.stdout
    assert "summary: onboard apogee 5230.4 m" in result.stdout
    assert f"wrote {out}" in result.stdout
    ref = read_onboard_reference(out)
    assert reference_events(ref)["apogee_m"] == pytest.approx(5230.37, abs=0.01)
    assert any(n.startswith("format cats") for n in read_import_notes(out))


def test_import_altos_reports_the_broken_telemega(tmp_path: Path) -> None:
    out = tmp_path / "prometheus.tlog"
    csv = DATA / "altos_prometheus_cut" / "2022-06-24-serial-6583-flight-0003-TeleMega.csv.gz"
    result = run_cli("import", "altos", str(csv), "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert "warning: accel_x/y/z are all zero" in result.stdout
    assert "warning: gyro columns stuck at 64 — attitude unavailable" in result.stdout
    assert "attitude: UNAVAILABLE" in result.stdout
    notes = read_import_notes(out)
    assert "attitude unavailable (no usable gyro)" in notes
    assert any(n.startswith("gyro columns stuck at 64 - attitude unavailable") for n in notes), notes


def test_unknown_format_is_one_line_listing_the_valid_ones(tmp_path: Path) -> None:
    result = run_cli("import", "rrc3", str(DATA), "--out", str(tmp_path / "x.tlog"))
    assert result.returncode == 1
    assert result.stderr.strip().splitlines() == [
        "apogee: error: unknown format 'rrc3'; valid formats: altos, cats, tars"
    ]
    assert not (tmp_path / "x.tlog").exists()


def test_missing_input_is_one_line(tmp_path: Path) -> None:
    result = run_cli("import", "tars", str(tmp_path / "nowhere"), "--out", str(tmp_path / "x.tlog"))
    assert result.returncode == 1
    assert len(result.stderr.strip().splitlines()) == 1
    assert "does not exist" in result.stderr


@pytest.mark.parametrize("fmt", ["altos", "cats", "tars"])
def test_binary_input_is_named_never_echoed(tmp_path: Path, fmt: str) -> None:
    blob = tmp_path / ("flight.csv" if fmt == "altos" else "x_lowg_imu.csv" if fmt == "tars" else "imu.csv")
    blob.write_bytes(b"\x7fELF\x02\x01\x01" + bytes(range(256)) * 4)
    tlog = tmp_path / "flight-tlog.csv"
    tlog.write_bytes(b"\x00\x05\xf0\x00\x00\x00\x00\x01\xfd\x1c\x00\x00\x07\x01\x01" + bytes(range(200)))
    for path, kind in ((blob, "an executable (ELF)"), (tlog, "a MAVLink telemetry log")):
        if fmt != "altos" and path is tlog:
            continue
        result = run_cli("import", fmt, str(path), "--out", str(tmp_path / "o.tlog"))
        lines = result.stderr.strip().splitlines()
        assert result.returncode == 1 and len(lines) == 1, result.stderr
        assert kind in lines[0] and "not a CSV export" in lines[0], lines[0]
        assert "\ufffd" not in lines[0] and "ELF\x02" not in lines[0], "the bytes are not echoed"


def test_a_directory_given_to_altos_is_named_a_directory(tmp_path: Path) -> None:
    result = run_cli("import", "altos", str(tmp_path), "--out", str(tmp_path / "o.tlog"))
    assert result.returncode == 1 and "is a directory" in result.stderr, result.stderr
    assert "no such file" not in result.stderr
