"""FlightHistory: the plots' bounded, evenly decimated record of the flight."""

from __future__ import annotations

import numpy as np
import pytest

from server.flight_history import PLOT_COLUMNS, FlightHistory
from server.frames import history_frame


def row(altitude: float) -> tuple:
    return (altitude,) + (None,) * (len(PLOT_COLUMNS) - 1)


def test_a_long_flight_stays_bounded_and_keeps_its_apogee() -> None:
    h = FlightHistory(min_dt_s=0.05, max_points=500)
    t = np.arange(0.0, 300.0, 1 / 400)  # 5 minutes at 400 Hz
    alt = 2836.0 * np.sin(np.pi * t / 300.0)
    for ti, ai in zip(t, alt, strict=True):
        if h.wants(ti):
            h.add(ti, row(ai))
    snap = h.snapshot()
    assert 250 <= len(snap["time_s"]) <= 500, len(snap["time_s"])
    assert snap["time_s"][0] == 0.0 and snap["time_s"][-1] > 299.0
    assert max(snap["altitude_m"]) == pytest.approx(2836.0, abs=2.0)
    gaps = np.diff(snap["time_s"])
    assert gaps.max() < 1.5 * np.median(gaps), "spacing stays even over the whole flight"


def test_an_earlier_time_drops_what_followed_it() -> None:
    h = FlightHistory(min_dt_s=1.0)
    for t in range(10):
        h.add(float(t), row(float(t)))
    h.add(4.5, row(-1.0))  # a worker restart re-makes the flight from 4.5 s
    assert h.snapshot()["time_s"] == [0.0, 1.0, 2.0, 3.0, 4.0, 4.5]


def test_the_headless_estimate_replaces_it_and_live_states_leave_it_be() -> None:
    h = FlightHistory()
    h.add(0.0, row(1.0))
    h.replace([0.0, 1.0, 2.0], {"altitude_m": [0.0, float("nan"), 5.0]}, source="headless")
    h.add(3.0, row(9.0))
    frame = history_frame(h.snapshot())
    assert frame["type"] == "history" and frame["source"] == "headless"
    assert frame["time_s"] == [0.0, 1.0, 2.0] and frame["altitude_m"] == [0.0, None, 5.0]
    assert frame["tilt_deg"] == [None, None, None]


def test_a_row_of_the_wrong_length_is_refused() -> None:
    with pytest.raises(ValueError, match=f"3 values for {len(PLOT_COLUMNS)} columns"):
        FlightHistory().add(0.0, (1.0, 2.0, 3.0))
