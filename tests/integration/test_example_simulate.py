"""Smoke test: examples/01_simulate_flight.py runs and writes what it says."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "01_simulate_flight.py"


@pytest.mark.slow
def test_simulate_example_runs(tmp_path: Path) -> None:
    result = subprocess.run(
        [sys.executable, str(EXAMPLE), str(tmp_path)], capture_output=True, text=True, timeout=300
    )
    assert result.returncode == 0, result.stderr
    assert "apogee" in result.stdout and "wrote" in result.stdout, result.stdout
    for name in ("flight.tlog", "truth.csv", "truth.events.json"):
        assert (tmp_path / name).stat().st_size > 0, name
