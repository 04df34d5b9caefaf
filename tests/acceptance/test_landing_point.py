"""The track and the landing point follow GPS when the IMU cannot give a heading (estimator/eskf/fuse_gps.py).

A rocketry team recovers the rocket where GPS says it landed. With no launch azimuth configured the
estimator turns its inertial solution onto the GPS velocity once both move fast enough
horizontally; a rocket with no gyro (AltOS TeleMetrum: one axial accelerometer) or one that climbs
straight up never gets there. Then, from liftoff (no gyro) or from apogee, the horizontal channel is
GPS-driven with the yaw decoupled: the GPS fixes move the track, never the attitude.

- real: the AltOS TeleMetrum of "Prometheus" (MIT, tests/data/altos_prometheus_full and the 35 s
  cuts of tests/data/altos_prometheus_cut), against its own GPS fixes: before, every fix was
  dropped (n_gps_fused 0) and the estimate stayed at the pad, 1174 m from the last fix (638 m at
  the end of the 35 s cut);
- simulated, against the truth: a model rocket launched vertically with a gyro (the heading never
  aligns in its 8 s climb, then it drifts under its parachute: 149 m landing error before), and the
  same rocket's log reduced to an axial-only accelerometer with no gyro (130 m before).
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from estimator.estimate import Estimate
from estimator.math import quaternion as quat
from estimator.run import run
from replay.estimate import estimator_config_from_rocket
from replay.importers import import_flight, write_imported_tlog
from replay.mavio.decode import read_sensor_log
from replay.sim.rocket_config import load_preset
from replay.sim.simulate import SimulatedFlight, simulate

DATA = Path(__file__).resolve().parents[1] / "data"
TELEMETRUM_FULL = DATA / "altos_prometheus_full" / "2022-06-24-serial-5115-flight-0001-TeleMetrum.csv.gz"
CUTS = {
    "telemetrum-35s": DATA / "altos_prometheus_cut" / "2022-06-24-serial-5115-flight-0001-TeleMetrum.csv.gz",
    "telemega-35s": DATA / "altos_prometheus_cut" / "2022-06-24-serial-6583-flight-0003-TeleMega.csv.gz",
}
EARTH_RADIUS_M = 6_371_000.0

LAST_FIX_TOL_M = 15.0
"""Our horizontal position at the last fix vs that fix: a few GPS σ (AltOS has no h_acc; 1.5 m assumed)
plus the lag of a 1 Hz fix stream. Measured: 2.8 m (full flight), 5–6 m (the cuts, mid-descent)."""
TRACK_RMS_TOL_M = 10.0
"""RMS over the fixes from 10 s after liftoff (the TeleMetrum drops three boost fixes with 5
satellites, so the first seconds lag by up to 88 m while the axial-only IMU sees no horizontal
acceleration). Measured: 4 m."""
SIM_LANDING_TOL_M = 10.0
"""Landing point vs the truth, simulated: GPS σ 1 m + 1.5 m drift; the same flights with the heading
known land within 1–3 m (bench estimator_accuracy: 1.5 / 4.2 m median / worst)."""


def _real_estimate(path: Path, tmp_path: Path):
    flight = import_flight("altos", [path])
    tlog = tmp_path / "flight.tlog"
    write_imported_tlog(flight, tlog)
    log = read_sensor_log(tlog)  # the way the ground station replays it
    return log, run(log)  # the defaults: no azimuth, no per-flight tuning


def _distance_to_fixes(log, est: Estimate) -> tuple[np.ndarray, np.ndarray]:
    """(fix times, horizontal distance of our position at each 3-D fix to it), NED from the pad fixes."""
    good = log.gps_fix_type >= 3
    lat, lon, t = log.gps_lat_deg[good], log.gps_lon_deg[good], log.gps_time_s[good]
    pad = t < est.events.liftoff_s
    lat0, lon0 = lat[pad].mean(), lon[pad].mean()
    north = np.radians(lat - lat0) * EARTH_RADIUS_M
    east = np.radians(lon - lon0) * EARTH_RADIUS_M * math.cos(math.radians(lat0))
    i = np.clip(np.searchsorted(est.time_s, t), 0, len(est.time_s) - 1)
    return t, np.hypot(est.pos_ned_m[i, 0] - north, est.pos_ned_m[i, 1] - east)


@pytest.mark.slow
def test_telemetrum_without_gyro_tracks_gps_to_the_landing(tmp_path: Path) -> None:
    # GIVEN the TeleMetrum's whole real flight: axial accelerometer only, GPS without velocity
    log, est = _real_estimate(TELEMETRUM_FULL, tmp_path)
    assert not est.attitude_available  # no gyro: no heading can ever be aligned
    # WHEN estimated with the defaults, THEN the fixes are fused ...
    assert est.counters["n_gps_fused"] >= 200, est.counters
    t, d = _distance_to_fixes(log, est)
    # ... the track follows them through the flight and ends where the last fix put the rocket
    late = t > est.events.liftoff_s + 10.0
    rms = float(np.sqrt(np.mean(d[late] ** 2)))
    assert rms <= TRACK_RMS_TOL_M, f"track vs GPS fixes: rms {rms:.1f} m (max {d[late].max():.1f} m)"
    assert d[-1] <= LAST_FIX_TOL_M, f"at the last fix ({t[-1]:.1f} s) we are {d[-1]:.1f} m from it"


@pytest.mark.parametrize("name", sorted(CUTS))
def test_altos_ascent_without_gyro_follows_the_gps_drift(tmp_path: Path, name: str) -> None:
    # GIVEN the first 35 s (boost, coast, apogee) of the real flight: GPS drifts 640 m from the pad
    log, est = _real_estimate(CUTS[name], tmp_path)
    # WHEN estimated with the defaults, THEN at the last fix we are where it is
    t, d = _distance_to_fixes(log, est)
    assert est.counters["n_gps_fused"] >= 25, est.counters
    assert d[-1] <= LAST_FIX_TOL_M, f"{name}: at the last fix ({t[-1]:.1f} s) we are {d[-1]:.1f} m from it"


def _vertical_model_flight() -> SimulatedFlight:
    """A model rocket launched straight up (no rail lean: no azimuth either), drifting 96 m under
    its parachute with the wind; the heading never aligns in the 8 s climb."""
    cfg = load_preset("model")
    cfg = replace(cfg, launch=replace(cfg.launch, inclination_deg=0.0))
    return simulate(cfg, seed=7, imu_rate_hz=100.0, pad_time_s=3.0)


def _landing_error_m(sim: SimulatedFlight, est: Estimate) -> float:
    ev = sim.truth.events
    assert est.events.landing_s is not None, "no landing detected"
    return math.hypot(
        est.events.landing_north_m - ev["landing_north_m"], est.events.landing_east_m - ev["landing_east_m"]
    )


@pytest.mark.slow
def test_vertical_flight_with_no_heading_lands_where_the_truth_lands() -> None:
    # GIVEN a vertical flight with a gyro and no launch azimuth (the rocket drifts ~96 m under its parachute)
    sim = _vertical_model_flight()
    config = estimator_config_from_rocket(sim.config)
    assert config.launch_azimuth_deg is None
    drift = math.hypot(sim.truth.events["landing_north_m"], sim.truth.events["landing_east_m"])
    assert drift > 50.0, drift  # the test means something only if the wind moves it
    # WHEN estimated (headless, defaults)
    est = run(sim.log, config=config)
    # THEN the landing point is the true one within the GPS error
    error = _landing_error_m(sim, est)
    assert error <= SIM_LANDING_TOL_M, f"landing {error:.1f} m from the truth (drift {drift:.0f} m)"
    # AND GPS did not bend the attitude: until the landing it is the attitude of a run without GPS
    no_gps = run(sim.log, config=replace(config, params=replace(config.params, use_gps=0.0)))
    flying = est.time_s < est.events.landing_s
    angle = quat.angle_between(est.q_nb[flying], no_gps.q_nb[flying])
    assert float(np.max(angle)) < 1e-9, f"attitude moved by GPS: {math.degrees(np.max(angle)):.3g}°"


@pytest.mark.slow
def test_axial_only_imu_lands_where_the_truth_lands() -> None:
    # GIVEN the same kind of flight logged by an axial accelerometer alone (no gyro, no lateral
    # axes: what the AltOS importer writes for a TeleMetrum), leaning 3° off the pad
    cfg = load_preset("model")
    cfg = replace(cfg, launch=replace(cfg.launch, inclination_deg=3.0))
    sim = simulate(cfg, seed=7, imu_rate_hz=100.0, pad_time_s=3.0)
    drift = math.hypot(sim.truth.events["landing_north_m"], sim.truth.events["landing_east_m"])
    assert drift > 50.0, drift
    axial = sim.log.accel_mps2 @ sim.truth.rocket_axis_b
    accel = np.zeros_like(sim.log.accel_mps2)
    accel[:, 0] = axial
    log = replace(sim.log, accel_mps2=accel, gyro_rps=np.zeros_like(sim.log.gyro_rps))
    config = replace(estimator_config_from_rocket(sim.config), axis="+x", launch_azimuth_deg=None)
    # WHEN estimated
    est = run(log, config=config)
    # THEN the landing point is the true one within the GPS error
    error = _landing_error_m(sim, est)
    assert error <= SIM_LANDING_TOL_M, f"landing {error:.1f} m from the truth (drift {drift:.0f} m)"
