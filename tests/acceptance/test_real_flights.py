"""Apogee's estimate of real flights against the flight computer's own, on the committed MIT cuts.

Each flight goes the way the ground station replays it: import → tlog →
``replay.decode.read_sensor_log`` → ``estimator.run.run``. The onboard numbers are themselves
estimates (CATS and AltOS fuse a barometer and an accelerometer), so the tolerances are what two
barometric estimators should agree to on the same air: apogee height within 2 %, apogee time
within 1.5 s (the flight computers mark apogee on a falling barometer), one boost.

The real logs start 0.05–0.3 s before liftoff, shorter than the estimator's default still-pad
requirement (1 s within 1 m/s² of g and below 5 °/s), and the AltOS axial accelerometer scatters
±1.5 m/s² on the pad; the runs here use :data:`SHORT_PAD`, the pad requirement the data allows.
With the default requirement the alignment times out in flight (bench/real_flights.py shows it),
and the TeleMetrum export (axial only) still fails with either — both reported, not tested here.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import pytest

from estimator.config import EstimatorConfig
from estimator.run import run
from replay.decode import read_sensor_log
from replay.importers import import_flight, read_onboard_reference, reference_events, write_imported_tlog

DATA = Path(__file__).resolve().parents[1] / "data"
FLIGHTS = {
    "cats-hedy": ("cats", DATA / "cats_hedy_cut"),
    "altos-telemega": (
        "altos",
        DATA / "altos_prometheus_cut" / "2022-06-24-serial-6583-flight-0003-TeleMega.csv.gz",
    ),
}
SHORT_PAD = {"align_time_s": 0.03, "static_accel_tol_mps2": 2.0, "static_gyro_max_rps": math.radians(15.0)}
APOGEE_REL_TOL = 0.02
APOGEE_TIME_TOL_S = 1.5


@pytest.mark.slow
@pytest.mark.parametrize("flight_name", sorted(FLIGHTS))
def test_apogee_matches_the_onboard_estimate(tmp_path: Path, flight_name: str) -> None:
    fmt, path = FLIGHTS[flight_name]
    flight = import_flight(fmt, [path])
    tlog = tmp_path / "flight.tlog"
    write_imported_tlog(flight, tlog)
    config = EstimatorConfig(params=replace(EstimatorConfig().params, **SHORT_PAD))
    est = run(read_sensor_log(tlog), config=config)
    ours = est.events.to_dict()
    onboard = reference_events(read_onboard_reference(tlog))
    assert ours["apogee_m"] is not None, (
        f"{flight_name}: no apogee in our estimate; onboard {onboard['apogee_m']:.0f} m"
    )
    error = ours["apogee_m"] - onboard["apogee_m"]
    assert abs(error) <= APOGEE_REL_TOL * onboard["apogee_m"], (
        f"{flight_name}: apogee ours {ours['apogee_m']:.0f} m vs onboard {onboard['apogee_m']:.0f} m "
        f"({100 * error / onboard['apogee_m']:+.1f} %, allowed ±{100 * APOGEE_REL_TOL:.0f} %)"
    )
    assert abs(ours["apogee_s"] - onboard["apogee_s"]) <= APOGEE_TIME_TOL_S, (
        f"{flight_name}: apogee time ours {ours['apogee_s']:.2f} s vs onboard {onboard['apogee_s']:.2f} s"
    )
    assert len(ours["burnout_s"]) == 1, f"{flight_name}: boosts {ours['burnout_s']} (a single-stage flight)"
