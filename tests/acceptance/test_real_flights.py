"""Apogee's estimate of real flights against the flight computer's own, on the committed MIT cuts.

Each flight goes the way the ground station replays it: import → tlog →
``replay.decode.read_sensor_log`` → ``estimator.run.run``. The onboard numbers are themselves
estimates (CATS and AltOS fuse a barometer and an accelerometer), so the tolerances are what two
barometric estimators should agree to on the same air: apogee height within 2 %, apogee time
within 1.5 s (the flight computers mark apogee on a falling barometer), one boost.

The real logs start 0.05–0.3 s before liftoff, the AltOS axial accelerometer scatters ±1.5 m/s²
on the pad in 0.49 m/s² steps and the TeleMetrum export is axial only (no gyro): all run with the
estimator's DEFAULT configuration — the alignment on a pad cut short by liftoff, the static
thresholds adapted to the pad noise and the height reset after persistent baro rejection are what
make that work (estimator/step.py), and these tests hold them to it.
"""

from __future__ import annotations

from pathlib import Path

import pytest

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
    "altos-telemetrum": (
        "altos",
        DATA / "altos_prometheus_cut" / "2022-06-24-serial-5115-flight-0001-TeleMetrum.csv.gz",
    ),
}
APOGEE_REL_TOL = 0.02
APOGEE_TIME_TOL_S = 1.5


@pytest.mark.slow
@pytest.mark.parametrize("flight_name", sorted(FLIGHTS))
def test_apogee_matches_the_onboard_estimate(tmp_path: Path, flight_name: str) -> None:
    fmt, path = FLIGHTS[flight_name]
    flight = import_flight(fmt, [path])
    tlog = tmp_path / "flight.tlog"
    write_imported_tlog(flight, tlog)
    est = run(read_sensor_log(tlog))  # the defaults: no per-flight tuning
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
    assert ours["liftoff_s"] is not None, f"{flight_name}: no liftoff in our estimate"
    if onboard["liftoff_s"] is not None:  # CATS's flightInfo has no liftoff state
        assert abs(ours["liftoff_s"] - onboard["liftoff_s"]) <= 0.2, (
            f"{flight_name}: liftoff ours {ours['liftoff_s']:.2f} s vs onboard {onboard['liftoff_s']:.2f} s"
        )
    # the cuts end under the drogue: the late ejection shock (TeleMega 34.6 s, 30 m/s²) is not a main
    if onboard["main_s"] is None:
        assert ours["main_s"] is None, f"{flight_name}: a main at {ours['main_s']} s; onboard none in the cut"
    if onboard["drogue_s"] is not None:
        assert ours["drogue_s"] is not None and abs(ours["drogue_s"] - onboard["drogue_s"]) <= 1.5, (
            f"{flight_name}: drogue ours {ours['drogue_s']} s vs onboard {onboard['drogue_s']:.2f} s"
        )
    # an export without a usable gyro still gives altitude and phases, and says attitude is unavailable
    assert est.attitude_available == flight.report.attitude_available, (
        f"{flight_name}: estimate says attitude available = {est.attitude_available}, "
        f"the import report {flight.report.attitude_available}"
    )
    # the alignment happened on the pad, from the still samples before liftoff (never in flight)
    assert est.counters["n_align_in_boost"] == 0, est.counters
    assert est.events.liftoff_s > est.time_s[0], (est.events.liftoff_s, est.time_s[0])
