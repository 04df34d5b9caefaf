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


CATS_LAST_FIX_TOL_M = 800.0
"""The Hedy cut ends at apogee after ~12 s of fixes with 3–4 satellites (not fused): 571 m at the last
fix, 2.3 km before positions and velocity from 2-D fixes were fused (the full flight: 2 m vs 69 km)."""
CATS_MEDIAN_TOL_M = 300.0


@pytest.mark.slow
def test_cats_2d_fixes_hold_the_horizontal_position(tmp_path: Path) -> None:
    """CATS sends 2-D fixes (no altitude) without velocity and the config has no launch azimuth: the
    heading comes from the velocity of consecutive fixes, then the fixes correct the position."""
    import numpy as np

    fmt, path = FLIGHTS["cats-hedy"]
    tlog = tmp_path / "flight.tlog"
    write_imported_tlog(import_flight(fmt, [path]), tlog)
    log = read_sensor_log(tlog)
    est = run(log)
    good = log.gps_fix_type >= 2
    lat, lon, t = log.gps_lat_deg[good], log.gps_lon_deg[good], log.gps_time_s[good]
    pad = t < est.events.liftoff_s
    lat0, lon0 = lat[pad].mean(), lon[pad].mean()
    r_earth = 6_371_000.0
    ne_fix = np.column_stack(
        [np.radians(lat - lat0) * r_earth, np.radians(lon - lon0) * r_earth * np.cos(np.radians(lat0))]
    )
    idx = np.clip(np.searchsorted(est.time_s, t), 0, len(est.time_s) - 1)
    err = np.hypot(*(est.pos_ned_m[idx, :2] - ne_fix).T)[~pad]
    assert est.counters["n_gps_2d"] > 0 and est.counters["n_gps_fused"] + est.counters["n_gps_reset"] > 0, (
        est.counters
    )
    assert err[-1] <= CATS_LAST_FIX_TOL_M and float(np.median(err)) <= CATS_MEDIAN_TOL_M, (
        f"horizontal distance ours vs the fixes: last {err[-1]:.0f} m (allowed {CATS_LAST_FIX_TOL_M:.0f}), "
        f"median in flight {np.median(err):.0f} m (allowed {CATS_MEDIAN_TOL_M:.0f})"
    )
