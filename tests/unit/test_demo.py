"""The demo flight: built once, deterministically, into the cache directory; reused after."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from replay.mavio.decode import read_sensor_log
from replay.sim.demo import DEMO_REVISION, cache_dir, demo_flight_path, demo_truth_path
from replay.sim.simulate import read_truth_csv


@pytest.mark.slow
def test_demo_flight_is_built_once_and_reused(tmp_path: Path) -> None:
    path = demo_flight_path(directory=tmp_path)
    assert path == tmp_path / f"demo-r{DEMO_REVISION}.tlog"
    stamp = path.stat().st_mtime_ns
    assert demo_flight_path(directory=tmp_path) == path
    assert path.stat().st_mtime_ns == stamp, "second call must reuse the cached flight"
    assert not list(tmp_path.glob("*.tmp-*")), "no temporary files left behind"
    log = read_sensor_log(path)
    truth = read_truth_csv(demo_truth_path(tmp_path))
    assert len(log.imu_time_s) == len(truth["time_s"])
    np.testing.assert_allclose(np.diff(log.imu_time_s), 1 / 400.0, atol=1e-6)
    events = json.loads((tmp_path / f"demo-r{DEMO_REVISION}.truth.events.json").read_text())
    assert 2500 < events["apogee_m"] < 3500, events
    assert path.stat().st_size > 2_000_000, "too big to commit: that is why it is generated"


def test_cache_dir_follows_the_environment(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("APOGEE_CACHE_DIR", str(tmp_path / "c"))
    assert cache_dir() == tmp_path / "c"
    monkeypatch.delenv("APOGEE_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_dir() == tmp_path / "xdg" / "apogee"
