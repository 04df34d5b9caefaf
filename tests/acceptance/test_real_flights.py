"""Apogee's estimate of real flights against the flight computer's own, on the committed MIT cuts.

Each flight goes the way the ground station replays it: import → tlog →
``replay.mavio.decode.read_sensor_log`` → ``estimator.run.run``. The onboard numbers are themselves
estimates (CATS and AltOS fuse a barometer and an accelerometer), so the tolerances are what two
barometric estimators should agree to on the same air: apogee height within 2 %, apogee time
within 1.5 s (the flight computers mark apogee on a falling barometer), one boost.

The real logs start 0.05–0.3 s before liftoff, the AltOS axial accelerometer scatters ±1.5 m/s²
on the pad in 0.49 m/s² steps and the TeleMetrum export is axial only (no gyro): all run with the
estimator's DEFAULT configuration — the alignment on a pad cut short by liftoff, the static
thresholds adapted to the pad noise and the height reset after persistent baro rejection are what
make that work (estimator/eskf/step.py), and these tests hold them to it.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from estimator.run import run
from replay.importers import import_flight, read_onboard_reference, reference_events, write_imported_tlog
from replay.mavio.decode import read_sensor_log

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


CATS_DESCENT = DATA / "cats_hedy_descent_cut"
"""Hedy to ts = 60 s: apogee, the ejection, the parachute's snatch and 20 s of a tumbling descent."""
DESCENT_WINDOW_S = (42.0, 61.0)
"""Vehicle time (ts + 1 s) after the snatch and its rebound, under the one parachute."""
DESCENT_VD_MAX_ERR_MPS = 15.0
DESCENT_VD_RMS_ERR_MPS = 6.0
DESCENT_H_MAX_ERR_M = 25.0
DESCENT_VD_STEP_MPS = 2.0
"""Largest change of the vertical velocity between two 100 Hz rows (a 200 m/s² step; the snatch is over)."""


@pytest.mark.slow
@pytest.mark.parametrize("hindsight", [True, False], ids=["headless", "live"])
def test_cats_tumbling_descent_is_smooth_and_no_main(tmp_path: Path, hindsight: bool) -> None:
    """Under its one parachute the Hedy rocket spins at ~200 °/s and its barometer scatters 4–12 m
    about the onboard estimate. Fused as 1 m readings that scatter failed the gate into a height
    reset every few seconds: steps of tens of metres, vertical velocity jumping by 35–80 m/s, and one
    such jump confirmed a false main 2.4 s after the drogue. Ours must follow the flight computer's
    own smooth descent and mark no main."""
    import numpy as np

    tlog = tmp_path / "flight.tlog"
    write_imported_tlog(import_flight("cats", [CATS_DESCENT]), tlog)
    ref = read_onboard_reference(tlog)
    est = run(read_sensor_log(tlog), hindsight=hindsight)
    t, vd, h = est.time_s, est.vel_ned_mps[:, 2], -est.pos_ned_m[:, 2]
    s = (t > DESCENT_WINDOW_S[0]) & (t < DESCENT_WINDOW_S[1])
    onboard_vd = np.interp(t, ref.time_s, -ref.vertical_speed_mps)
    onboard_h = np.interp(t, ref.time_s, ref.height_m)
    # the premise: one deployment — the onboard descent rate never slows to a main's
    assert float(onboard_vd[s].min()) > 15.0, f"onboard descent rate down to {onboard_vd[s].min():.1f} m/s"
    assert est.events.drogue_s is not None and est.events.main_s is None, est.events.to_dict()
    assert est.counters["n_baro_reset"] == 0, est.counters
    err = vd[s] - onboard_vd[s]
    assert float(np.abs(err).max()) <= DESCENT_VD_MAX_ERR_MPS, (
        f"vertical velocity ours − onboard up to {np.abs(err).max():.1f} m/s "
        f"(allowed {DESCENT_VD_MAX_ERR_MPS})"
    )
    assert float(np.sqrt(np.mean(err**2))) <= DESCENT_VD_RMS_ERR_MPS, (
        f"rms {np.sqrt(np.mean(err**2)):.1f} m/s"
    )
    h_err = float(np.abs(h[s] - onboard_h[s]).max())
    assert h_err <= DESCENT_H_MAX_ERR_M, f"height ours − onboard up to {h_err:.1f} m"
    step = float(np.abs(np.diff(vd[s])).max())
    assert step <= DESCENT_VD_STEP_MPS, f"vertical velocity steps by {step:.1f} m/s between two rows"


# ----------------------------------------------------------------------------- Kairos (TeleMega v6)

SHARED_REAL = Path(__file__).resolve().parents[3] / "shared" / "data" / "real"
KAIROS = SHARED_REAL / "altos_kairos_booster" / "Kairos-Booster-March-TeleMega.csv"
"""ISS UIUC Kairos booster, 2024-03-23, TeleMega v6.0, 24 g, Mach 1.07. No licence stated: read
from the shared folder, never copied into the repository; the tests skip without it."""
KAIROS_GYRO_TILT_TOL_DEG = 1.0
"""Plain gyro integration vs AltosUI's own (both from the pad's gravity): 0.30° RMS measured."""
KAIROS_TILT_TOL_DEG = 3.0
"""Issue 13: our tilt within 3° RMS of the onboard tilt (liftoff → apogee) and of the GPS flight
path (coast above 100 m/s; the onboard tilt itself is 2.83° RMS off that path)."""


def _kairos_estimate(tmp_path: Path, *extra: str):
    """``apogee import altos`` + ``apogee estimate`` in subprocesses, as a user runs them."""
    import subprocess
    import sys

    import numpy as np

    from replay.sim.simulate import read_truth_csv

    if not KAIROS.exists():
        pytest.skip(f"{KAIROS} not present (shared data, not in the repository)")
    apogee = Path(sys.executable).with_name("apogee")
    tlog, est_csv = tmp_path / "kairos.tlog", tmp_path / "est.csv"
    for cmd in (
        [str(apogee), "import", "altos", str(KAIROS), "--out", str(tlog)],
        [str(apogee), "estimate", str(tlog), "--out", str(est_csv), *extra],
    ):
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, f"{' '.join(cmd[1:3])}: {done.stderr[-2000:]}"
    est = read_truth_csv(est_csv)
    ref = read_onboard_reference(tlog)
    log = read_sensor_log(tlog)
    onboard = reference_events(ref)
    window = (ref.time_s >= onboard["liftoff_s"]) & (ref.time_s <= onboard["apogee_s"])
    window &= np.isfinite(ref.tilt_deg)
    d_onboard = np.interp(ref.time_s[window], est["time_s"], est["tilt_deg"]) - ref.tilt_deg[window]
    from replay.gps_truth import compare_to_gps

    gps = compare_to_gps(
        est_time_s=est["time_s"],
        est_tilt_deg=est["tilt_deg"],
        est_height_m=-est["down_m"],
        **_fixes(log, onboard),
    )
    import json

    events = json.loads(est_csv.with_name("est.events.json").read_text())
    onboard_gps = compare_to_gps(
        est_time_s=ref.time_s, est_tilt_deg=ref.tilt_deg, est_height_m=ref.height_m, **_fixes(log, onboard)
    )
    return float(np.sqrt(np.mean(d_onboard**2))), gps, events, onboard, onboard_gps


def _fixes(log, onboard) -> dict:
    fix = log.gps_fix_type >= 3
    return dict(
        gps_time_s=log.gps_time_s[fix],
        gps_lat_deg=log.gps_lat_deg[fix],
        gps_lon_deg=log.gps_lon_deg[fix],
        gps_alt_m=log.gps_alt_m[fix],
        liftoff_s=onboard["liftoff_s"],
        coast_start_s=onboard["burnout_s"][0],
        apogee_s=onboard["apogee_s"],
    )


@pytest.mark.slow
def test_kairos_axes_gyro_tilt_follows_the_onboard_tilt_and_the_gps_path(tmp_path: Path) -> None:
    """The AltOS axes (replay/importers/altos.py): the estimator's gyro-only reference
    (``--filter gyro``) on the imported flight. Read as exported (a left-handed triple taken for a
    right-handed one) it was 14° RMS off the onboard tilt."""
    rms_onboard, gps, _, _, onboard_gps = _kairos_estimate(tmp_path, "--filter", "gyro")
    # the proxy itself: the flight computer's own tilt follows the GPS path (small angle of attack)
    assert onboard_gps.tilt_rms_deg <= KAIROS_TILT_TOL_DEG, onboard_gps
    assert rms_onboard <= KAIROS_GYRO_TILT_TOL_DEG, (
        f"gyro tilt {rms_onboard:.2f}° RMS off the onboard tilt (allowed {KAIROS_GYRO_TILT_TOL_DEG}°)"
    )
    assert gps.tilt_pairs >= 8, gps
    assert gps.tilt_rms_deg <= KAIROS_TILT_TOL_DEG, (
        f"gyro tilt {gps.tilt_rms_deg:.2f}° RMS off the GPS flight path over {gps.tilt_pairs} fix pairs "
        f"(allowed {KAIROS_TILT_TOL_DEG}°)"
    )


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason="issue 13, the filter: 3.1° RMS (18° at first, 5.7° with the AltOS axes right, 3.5° with the "
    "receiver's lag estimated); the magnetometer does not fit its IMU's axes on this flight and is given "
    "up after 30 fused readings (docs/pitfalls.md, magnetometers on rockets)",
)
def test_kairos_default_estimate_tilt_within_3_deg_of_onboard(tmp_path: Path) -> None:
    """Issue 13: the TeleMega's own tilt as the reference, liftoff to apogee."""
    rms_onboard, _, _, _, _ = _kairos_estimate(tmp_path)
    assert rms_onboard <= KAIROS_TILT_TOL_DEG, (
        f"tilt {rms_onboard:.2f}° RMS off the onboard (allowed {KAIROS_TILT_TOL_DEG}°)"
    )


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason="issue 13, the filter: 4.6° RMS off the GPS flight path in the fast coast (7.9° before the "
    "receiver's lag was estimated); the onboard tilt itself is 2.8° off it. From 16 s on the coast fixes "
    "pull ours 3–7° below the onboard tilt (docs/pitfalls.md, AltOS GPS fixes)",
)
def test_kairos_default_estimate_tilt_within_3_deg_of_the_gps_path(tmp_path: Path) -> None:
    _, gps, _, _, _ = _kairos_estimate(tmp_path)
    assert gps.tilt_rms_deg <= KAIROS_TILT_TOL_DEG, (
        f"tilt {gps.tilt_rms_deg:.2f}° RMS off the GPS path (allowed {KAIROS_TILT_TOL_DEG}°)"
    )


KAIROS_APOGEE_REL_TOL = 0.01
KAIROS_DROGUE_TOL_S = 0.5


@pytest.mark.slow
def test_kairos_height_apogee_and_events_against_gps_and_onboard(tmp_path: Path) -> None:
    """Issue 13's done-when on the Kairos booster: our maximum height within 1 % of the GPS apogee,
    no false main, the drogue within 0.5 s of the onboard one (AltOS fires it at apogee)."""
    _, gps, events, onboard, _ = _kairos_estimate(tmp_path)
    problems = []
    if abs(gps.max_height_m - gps.gps_apogee_m) > KAIROS_APOGEE_REL_TOL * gps.gps_apogee_m:
        problems.append(f"max height {gps.max_height_m:.0f} m vs GPS apogee {gps.gps_apogee_m:.0f} m")
    if events["main_s"] is not None and abs(events["main_s"] - onboard["main_s"]) > 5.0:
        problems.append(f"main at {events['main_s']:.2f} s, onboard {onboard['main_s']:.2f} s")
    if events["drogue_s"] is None or abs(events["drogue_s"] - onboard["drogue_s"]) > KAIROS_DROGUE_TOL_S:
        problems.append(f"drogue {events['drogue_s']} s vs onboard {onboard['drogue_s']:.2f} s")
    assert not problems, "; ".join(problems)
