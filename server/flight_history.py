"""The flight's state history for the page's plots: decimated, bounded, from liftoff to now.

A page opened late, reloaded, or looking at a replay after a seek draws the whole flight from
this, not only what it happened to receive (the ``history`` websocket frame, server/README.md).
Live, it holds what the estimator has made so far; in a replay, once the headless estimate of the
whole file is ready, that estimate (:func:`plot_columns_of_estimate`, in its spawned process)
replaces it and live states no longer change it.

Decimation: a point is kept when it is at least ``dt`` after the last one kept; when more than
``max_points`` are kept, every other one is dropped and ``dt`` doubles — memory is bounded and the
spacing stays even over the whole flight.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Mapping, Sequence

import numpy as np

PLOT_COLUMNS: tuple[str, ...] = (
    "altitude_m",
    "vertical_speed_mps",
    "accel_mps2",
    "seed_accel_mps2",
    "tilt_deg",
    "tilt_sigma_deg",
    "onboard_altitude_m",
    "onboard_vertical_speed_mps",
    "north_m",
    "east_m",
)
"""The plotted quantities, as named in the state frame (``onboard_`` = the flight computer's;
``north_m``, ``east_m``: the track from the pad, for the recovery map)."""

MIN_DT_S = 0.05
"""Closest spacing of the kept points (s): 20 a second of flight."""
MAX_POINTS = 3000
"""At most this many points are kept (a 5-minute flight: one every 0.1 s)."""


class FlightHistory:
    """Decimated, bounded plot points of the flight (thread-safe: the receiver thread adds, the
    event loop reads).

    Args:
        min_dt_s: closest spacing of kept points (s).
        max_points: the bound; past it every other point goes and the spacing doubles.
    """

    def __init__(self, *, min_dt_s: float = MIN_DT_S, max_points: int = MAX_POINTS) -> None:
        if min_dt_s <= 0 or max_points < 2:
            raise ValueError(
                f"FlightHistory: min_dt_s {min_dt_s} must be > 0 and max_points {max_points} ≥ 2"
            )
        self.min_dt_s = min_dt_s
        self.max_points = max_points
        self._lock = threading.Lock()
        self._time_s: list[float] = []
        self._rows: list[tuple[float | None, ...]] = []
        self._dt = min_dt_s
        self.source = "live"
        """"live" (the estimator's states as made) or "headless" (the whole file's estimate)."""

    def __len__(self) -> int:
        return len(self._time_s)

    def wants(self, time_s: float) -> bool:
        """Would a state at ``time_s`` be kept? (Lets the caller skip building the row.)"""
        if self.source != "live" or not math.isfinite(time_s):
            return False
        last = self._time_s[-1] if self._time_s else -math.inf
        return time_s < last or time_s - last >= self._dt

    def add(self, time_s: float, row: Sequence[float | None]) -> None:
        """One state's plot values (in :data:`PLOT_COLUMNS` order) at vehicle time ``time_s``.

        A time before the last kept one (a worker restart or a backwards seek re-makes that
        stretch) first drops the points from there on.
        """
        if len(row) != len(PLOT_COLUMNS):
            raise ValueError(f"FlightHistory.add: {len(row)} values for {len(PLOT_COLUMNS)} columns")
        with self._lock:
            if not self.wants(time_s):
                return
            times = self._time_s
            if times and time_s < times[-1]:
                keep = int(np.searchsorted(times, time_s, side="left"))
                del times[keep:], self._rows[keep:]
            times.append(float(time_s))
            self._rows.append(tuple(_finite(v) for v in row))
            if len(times) > self.max_points:
                self._time_s, self._rows = times[::2], self._rows[::2]
                self._dt *= 2

    def replace(
        self, time_s: Sequence[float], columns: Mapping[str, Sequence[float | None]], *, source: str
    ) -> None:
        """The whole flight at once (the headless estimate): replaces every point; with
        ``source="headless"`` later :meth:`add` calls change nothing."""
        n = len(time_s)
        cols = [list(columns.get(name, [None] * n)) for name in PLOT_COLUMNS]
        with self._lock:
            self._time_s = [float(t) for t in time_s]
            self._rows = [tuple(_finite(c[i]) for c in cols) for i in range(n)]
            self.source = source

    def fill_column(self, name: str, values_at) -> None:
        """Set column ``name`` from ``values_at(time_s)`` at every kept time (the onboard track)."""
        j = PLOT_COLUMNS.index(name)
        with self._lock:
            self._rows = [
                (*row[:j], _finite(values_at(t)), *row[j + 1 :])
                for t, row in zip(self._time_s, self._rows, strict=True)
            ]

    def snapshot(self) -> dict:
        """``{"source", "time_s": [...], <column>: [...]}`` (copies; None where not finite)."""
        with self._lock:
            times, rows, source = list(self._time_s), list(self._rows), self.source
        out: dict = {"source": source, "time_s": times}
        for j, name in enumerate(PLOT_COLUMNS):
            out[name] = [row[j] for row in rows]
        return out


def _finite(value) -> float | None:
    if value is None:
        return None
    value = float(value)
    return round(value, 3) if math.isfinite(value) else None


def plot_columns_of_estimate(estimate, *, max_points: int = MAX_POINTS, min_dt_s: float = MIN_DT_S) -> dict:
    """The plot columns of a headless estimate (:class:`estimator.run.Estimate`), evenly decimated.

    Implements: altitude_m = −p_down; vertical_speed_mps = −v_down; accel_mps2 = the axial
    specific force; rows before alignment (no state) are left out. At most ``max_points`` rows,
    at least ``min_dt_s`` apart, the nearest at or after each step of an even grid.

    Returns:
        ``{"time_s": [...], <column>: [...]}`` with the columns of :data:`PLOT_COLUMNS` the
        estimate has (onboard ones are the station's to fill).
    """
    from estimator.run import ROW_PRE_ALIGN

    t = np.asarray(estimate.time_s, dtype=float)
    ok = np.isfinite(t) & (np.asarray(estimate.row_kind) != ROW_PRE_ALIGN)
    idx = np.flatnonzero(ok)
    if idx.size == 0:
        return {"time_s": []}
    t0, t1 = t[idx[0]], t[idx[-1]]
    step = max(min_dt_s, (t1 - t0) / max(1, max_points - 1))
    grid = np.arange(t0, t1 + step / 2, step)
    picks = np.unique(idx[np.minimum(np.searchsorted(t[idx], grid), idx.size - 1)])
    columns = {
        "altitude_m": -np.asarray(estimate.pos_ned_m, dtype=float)[picks, 2],
        "vertical_speed_mps": -np.asarray(estimate.vel_ned_mps, dtype=float)[picks, 2],
        "accel_mps2": np.asarray(estimate.axial_accel_mps2, dtype=float)[picks],
        "seed_accel_mps2": np.asarray(estimate.seed_accel_mps2, dtype=float)[picks],
        "tilt_deg": np.asarray(estimate.tilt_deg, dtype=float)[picks],
        "tilt_sigma_deg": np.asarray(estimate.tilt_sigma_deg, dtype=float)[picks],
        "north_m": np.asarray(estimate.pos_ned_m, dtype=float)[picks, 0],
        "east_m": np.asarray(estimate.pos_ned_m, dtype=float)[picks, 1],
    }
    out: dict = {"time_s": [float(x) for x in t[picks]]}
    out.update({k: [_finite(v) for v in col] for k, col in columns.items()})
    return out
