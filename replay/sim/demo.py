"""The bundled demo flight of ``apogee demo``: generated deterministically on first use, then cached.

A 400 Hz high-power flight's tlog is ~10 MB — too big to commit — but the simulator makes the
same flight bit for bit from the same seed in a few seconds, so the demo is built once into a
cache directory and reused:

- ``$APOGEE_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/apogee``, else ``~/.cache/apogee``;
- ``demo-r{DEMO_REVISION}.tlog`` with ``demo-r{DEMO_REVISION}.truth.csv`` and
  ``demo-r{DEMO_REVISION}.truth.events.json`` beside it (the truth, for comparison).

Bump :data:`DEMO_REVISION` when the simulator or the preset changes the flight. Files are
written under a temporary name and renamed, so two processes starting at once are safe.
"""

from __future__ import annotations

import os
from pathlib import Path

from replay.mavio.encode import write_sensor_log
from replay.sim.simulate import simulate, write_events_json, write_truth_csv

DEMO_PRESET = "high-power"
DEMO_SEED = 0
DEMO_IMU_RATE_HZ = 400.0
DEMO_REVISION = 1
"""Changes whenever the demo flight would come out different."""


def cache_dir() -> Path:
    """Where the demo flight is kept (see the module docstring)."""
    if os.environ.get("APOGEE_CACHE_DIR"):
        return Path(os.environ["APOGEE_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "apogee"


def _paths(directory: Path) -> tuple[Path, Path, Path]:
    stem = f"demo-r{DEMO_REVISION}"
    return (
        directory / f"{stem}.tlog",
        directory / f"{stem}.truth.csv",
        directory / f"{stem}.truth.events.json",
    )


def demo_truth_path(directory: Path | None = None) -> Path:
    """The demo's truth CSV (exists once :func:`demo_flight_path` has run)."""
    return _paths(directory or cache_dir())[1]


def demo_flight_path(*, directory: Path | None = None, progress: bool = False) -> Path:
    """The demo flight's tlog, simulating it first if it is not in the cache.

    The flight: the ``high-power`` preset, seed 0, 400 Hz IMU, 60 s on the pad (~267 s in all,
    ~2.8 km apogee, ~1000 °/s roll).

    Raises:
        OSError: when the cache directory cannot be created or written.
    """
    directory = directory or cache_dir()
    tlog, truth_csv, events_json = _paths(directory)
    if tlog.is_file() and truth_csv.is_file() and events_json.is_file():
        return tlog
    directory.mkdir(parents=True, exist_ok=True)
    sim = simulate(DEMO_PRESET, seed=DEMO_SEED, imu_rate_hz=DEMO_IMU_RATE_HZ, progress=progress)
    tag = f".tmp-{os.getpid()}"
    tmp = [p.with_name(p.name + tag) for p in (truth_csv, events_json, tlog)]
    write_truth_csv(sim.truth, tmp[0])
    write_events_json(sim.truth.events, tmp[1])
    write_sensor_log(sim.log, tmp[2])
    for src, dst in zip(tmp, (truth_csv, events_json, tlog), strict=True):
        os.replace(src, dst)  # the tlog last: its presence means the set is complete
    return tlog
