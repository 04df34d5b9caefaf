"""The flight simulator against physics it must obey: closed-form flights, kinematic consistency
of the truth, sensor statistics matching their settings, presets' headline numbers."""

from __future__ import annotations

import dataclasses
import functools
import json
import math
from pathlib import Path

import numpy as np
import pytest

from estimator.math import quaternion as quat
from replay.sim.rocket_config import (
    AccelConfig,
    BaroConfig,
    GpsConfig,
    GyroConfig,
    LaunchConfig,
    RecoveryConfig,
    RocketBody,
    RocketConfig,
    StageConfig,
    WindConfig,
    load_preset,
)
from replay.sim.simulate import (
    TRUTH_COLUMNS,
    SimulatedFlight,
    read_truth_csv,
    receiver_lag_s,
    simulate,
    write_events_json,
    write_truth_csv,
)

G0 = 9.80665


def quick(preset: str, **sensor_changes) -> RocketConfig:
    """A preset with a fast descent (tiny drogue, main at 60 m) and 2 s on the pad: same ascent, less time."""
    config = load_preset(preset)
    recovery = dataclasses.replace(
        config.recovery, drogue_cd_area_m2=0.03, main_alt_m=60.0, main_cd_area_m2=1.0, landed_time_s=2.0
    )
    launch = dataclasses.replace(config.launch, pad_time_s=2.0)
    return dataclasses.replace(config, recovery=recovery, launch=launch, **sensor_changes)


@functools.cache
def quick_flight(preset: str, rate: float = 50.0, axis: str = "+x", seed: int = 0) -> SimulatedFlight:
    return simulate(quick(preset), imu_rate_hz=rate, axis=axis, seed=seed)


def transitions(phase: np.ndarray) -> list[str]:
    return [str(p) for i, p in enumerate(phase) if i == 0 or p != phase[i - 1]]


def vacuum_rocket(*, thrust_n: float, burn_s: float, m0_kg: float, prop_kg: float) -> RocketConfig:
    """A vertical rocket in vacuum: constant thrust for burn_s, mass falling linearly (the seed's m(t))."""
    body = RocketBody(
        dry_mass_kg=m0_kg - prop_kg,
        diameter_m=0.1,
        length_m=2.0,
        cg_from_nose_m=1.0,
        cp_from_nose_m=1.3,
        roll_inertia_kgm2=0.02,
        pitch_inertia_kgm2=2.0,
        cd=0.0,
        cn_alpha_per_rad=0.0,
        pitch_damping_coeff=0.0,
        roll_damping_coeff=0.0,
    )
    stage = StageConfig(
        peak_thrust_n=thrust_n,
        ramp_end_s=0.0,
        hold_end_s=burn_s,
        decay_n_per_s=1e13,  # thrust ends 0.15 ns after burn_s, inside the integrator's edge
        propellant_mass_kg=prop_kg,
        motor_dry_mass_kg=0.0,
        mass_model="linear",
    )
    return RocketConfig(
        rocket=body,
        stages=(stage,),
        name="vacuum",
        launch=LaunchConfig(rail_length_m=2.0, inclination_deg=0.0, pad_time_s=1.0),
        wind=WindConfig(speed_mps=0.0, gust_sigma_mps=0.0),
        recovery=RecoveryConfig(drogue_cd_area_m2=0.0, main_cd_area_m2=0.0, landed_time_s=1.0),
    )


def test_vacuum_vertical_flight_matches_the_rocket_equation() -> None:
    thrust, burn, m0, prop = 1500.0, 2.0, 10.0, 2.0
    mdot = prop / burn
    mb = m0 - prop
    # Tsiolkovsky with gravity, closed form for constant thrust and linear mass:
    #   v(t) = (F/ṁ)·ln(m0/m) − g·t ;  h(t) = (F/ṁ)·(t − (m/ṁ)·ln(m0/m)) − g·t²/2
    v_b = thrust / mdot * math.log(m0 / mb) - G0 * burn
    h_b = thrust / mdot * (burn - mb / mdot * math.log(m0 / mb)) - G0 * burn**2 / 2
    apogee = h_b + v_b**2 / (2 * G0)
    apogee_t = burn + v_b / G0
    sim = simulate(vacuum_rocket(thrust_n=thrust, burn_s=burn, m0_kg=m0, prop_kg=prop), imu_rate_hz=100.0)
    ev = sim.truth.events
    assert abs(ev["apogee_m"] - apogee) < 1e-3, f"apogee {ev['apogee_m']:.3f} m vs closed form {apogee:.3f} m"
    assert abs(ev["apogee_s"] - 1.0 - apogee_t) < 1e-6, (
        f"apogee at {ev['apogee_s'] - 1:.4f} s vs {apogee_t:.4f} s"
    )
    i = int(np.argmin(np.abs(sim.truth.time_s - (1.0 + burn))))
    assert abs(-sim.truth.vel_ned_mps[i, 2] - v_b) < 1e-3 * v_b, (
        f"burnout speed {-sim.truth.vel_ned_mps[i, 2]} vs {v_b}"
    )
    # free fall after apogee: lands at the time the parabola says
    land_t = apogee_t + math.sqrt(2 * apogee / G0)
    assert abs(ev["landing_s"] - 1.0 - land_t) < 5e-3, (
        f"landing {ev['landing_s'] - 1:.4f} s vs {land_t:.4f} s"
    )
    assert abs(ev["landing_north_m"]) < 1e-6 and abs(ev["landing_east_m"]) < 1e-6


def test_truth_is_sampled_at_the_imu_times_and_phases_are_ordered() -> None:
    sim = quick_flight("high-power")
    t = sim.truth.time_s
    np.testing.assert_array_equal(t, sim.log.imu_time_s)
    assert np.allclose(np.diff(t), 1 / 50.0)
    order = ["pad", "boost", "coast", "apogee", "drogue", "main", "landed"]
    seen = [p for i, p in enumerate(sim.truth.phase) if i == 0 or p != sim.truth.phase[i - 1]]
    assert seen == order, seen
    ev = sim.truth.events
    assert (
        ev["liftoff_s"]
        < ev["burnout_s"][0]
        < ev["apogee_s"]
        < ev["drogue_s"]
        < ev["main_s"]
        < ev["landing_s"]
    )


def test_truth_kinematics_are_consistent() -> None:
    """dv/dt = R(q_nb)·f_b + g and q̇ = ½ q ⊗ ω_b, checked by finite differences in coast."""
    sim = quick_flight("high-power", rate=400.0)
    tr = sim.truth
    coast = np.flatnonzero(tr.phase == "coast")[100:-100]
    dt = tr.time_s[1] - tr.time_s[0]
    dv = (tr.vel_ned_mps[coast + 1] - tr.vel_ned_mps[coast - 1]) / (2 * dt)
    a = quat.rotate(tr.q_nb[coast], tr.specific_force_b_mps2[coast]) + np.array([0, 0, G0])
    err = np.max(np.abs(dv - a))
    assert err < 0.05, f"dv/dt vs R·f + g: max error {err:.4f} m/s²"
    dq = quat.multiply(quat.conjugate(tr.q_nb[coast]), tr.q_nb[coast + 1])
    rate = quat.log(dq) / dt  # rotation vector per second, body frame
    mid = 0.5 * (tr.omega_b_rps[coast] + tr.omega_b_rps[coast + 1])
    err = np.max(np.abs(rate - mid))
    assert err < 0.01, f"q increments vs ω_b: max error {err:.5f} rad/s"
    dp = (tr.pos_ned_m[coast + 1] - tr.pos_ned_m[coast - 1]) / (2 * dt)
    assert np.max(np.abs(dp - tr.vel_ned_mps[coast])) < 0.01


def test_truth_csv_and_events_json(tmp_path: Path) -> None:
    sim = quick_flight("high-power")
    csv_path, events_path = tmp_path / "t.csv", tmp_path / "t.events.json"
    write_truth_csv(sim.truth, csv_path)
    write_events_json(sim.truth.events, events_path)
    header = csv_path.read_text().splitlines()[0]
    assert header == ",".join(TRUTH_COLUMNS)
    assert header == (
        "time_s,qw,qx,qy,qz,tilt_deg,roll_deg,pitch_deg,yaw_deg,north_m,east_m,down_m,vn_mps,ve_mps,vd_mps,phase"
    )
    cols = read_truth_csv(csv_path)
    assert len(cols["time_s"]) == len(sim.truth.time_s)
    np.testing.assert_allclose(cols["down_m"], sim.truth.pos_ned_m[:, 2], atol=1e-4)
    np.testing.assert_allclose(cols["tilt_deg"], sim.truth.tilt_deg(), atol=1e-4)
    assert set(cols["phase"]) == {"pad", "boost", "coast", "apogee", "drogue", "main", "landed"}
    # on the pad the tilt is the rail's inclination
    pad_tilt = cols["tilt_deg"][cols["phase"] == "pad"]
    assert np.allclose(pad_tilt, sim.config.launch.inclination_deg, atol=1e-6), pad_tilt[:3]
    events = json.loads(events_path.read_text())
    assert list(events) == [
        "liftoff_s",
        "burnout_s",
        "apogee_s",
        "apogee_m",
        "drogue_s",
        "main_s",
        "landing_s",
        "landing_north_m",
        "landing_east_m",
    ]
    assert isinstance(events["burnout_s"], list) and len(events["burnout_s"]) == 1


def test_same_seed_same_flight_other_seed_other_noise() -> None:
    a = simulate(quick("model"), seed=7, imu_rate_hz=50.0)
    b = simulate(quick("model"), seed=7, imu_rate_hz=50.0)
    c = quick_flight("model", seed=8)
    np.testing.assert_array_equal(a.log.accel_mps2, b.log.accel_mps2)
    np.testing.assert_array_equal(a.log.gps_lat_deg, b.log.gps_lat_deg)
    np.testing.assert_array_equal(a.truth.pos_ned_m, b.truth.pos_ned_m)
    assert not np.array_equal(a.log.gyro_rps, c.log.gyro_rps)
    assert not np.array_equal(a.truth.pos_ned_m, c.truth.pos_ned_m)  # gusts differ too


# --- presets, rates, mounting ---------------------------------------------------------------------


def test_high_power_headline_numbers() -> None:
    sim = quick_flight("high-power")
    head, ev = sim.truth.headline(), sim.truth.events
    assert 2500 < ev["apogee_m"] < 3500, f"apogee {ev['apogee_m']:.0f} m, want ≈ 3 km"
    assert 11.0 < head["peak_axial_g"] < 14.5, f"peak {head['peak_axial_g']:.1f} g, want ≈ 12 g"
    assert 850 < head["max_roll_rate_dps"] < 1200, f"roll {head['max_roll_rate_dps']:.0f} °/s, want ≈ 1000"
    assert head["max_speed_mps"] < 340, "stays subsonic"


def test_model_rocket_is_small_slow_and_low() -> None:
    head, ev = quick_flight("model").truth.headline(), quick_flight("model").truth.events
    assert 100 < ev["apogee_m"] < 500, f"apogee {ev['apogee_m']:.0f} m"
    assert head["peak_axial_g"] < 8.0, f"peak {head['peak_axial_g']:.1f} g"
    assert 20 < head["max_roll_rate_dps"] < 200, f"roll {head['max_roll_rate_dps']:.0f} °/s"
    assert head["max_speed_mps"] < 100


def test_two_stage_has_two_burnouts_and_a_coast_between() -> None:
    sim = quick_flight("two-stage")
    ev, stages = sim.truth.events, sim.config.stages
    assert len(ev["burnout_s"]) == 2, ev["burnout_s"]
    sustainer_burn = stages[1].eng.burnout_s
    gap = ev["burnout_s"][1] - ev["burnout_s"][0]
    assert abs(gap - (stages[1].ignition_delay_s + sustainer_burn)) < 1e-9, gap
    assert transitions(sim.truth.phase)[:5] == ["pad", "boost", "coast", "boost", "coast"]
    assert ev["apogee_m"] > quick_flight("high-power").truth.events["apogee_m"]
    # the booster airframe and spent motor drop at sustainer ignition: the sustainer is lighter
    head = sim.truth.headline()
    assert head["max_speed_mps"] > 300, head


def test_gentle_does_not_roll() -> None:
    sim = quick_flight("gentle")
    head = sim.truth.headline()
    assert head["max_roll_rate_dps"] < 1e-6, head
    assert 800 < sim.truth.events["apogee_m"] < 2000
    assert head["peak_axial_g"] < 10.0


@pytest.mark.parametrize("rate", [50.0, 100.0, 400.0])
def test_imu_rates(rate: float) -> None:
    sim = quick_flight("high-power", rate=rate)
    t = sim.log.imu_time_s
    np.testing.assert_array_equal(sim.truth.time_s, t)
    np.testing.assert_allclose(np.diff(t), 1.0 / rate, rtol=1e-9)
    assert t[0] == 0.0
    ref = quick_flight("high-power", rate=50.0).truth.events
    ev = sim.truth.events
    assert abs(ev["apogee_m"] - ref["apogee_m"]) < 0.05, (ev["apogee_m"], ref["apogee_m"])
    assert abs(ev["landing_s"] - ref["landing_s"]) < 0.05


@pytest.mark.parametrize("axis", ["+z", "-y", "-x"])
def test_mounting_axis_moves_the_readings_not_the_rocket(axis: str) -> None:
    ref, sim = quick_flight("model", axis="+x"), quick_flight("model", axis=axis)
    axis_b = {"+z": [0, 0, 1], "-y": [0, -1, 0], "-x": [-1, 0, 0]}[axis]
    np.testing.assert_array_equal(sim.truth.rocket_axis_b, axis_b)
    pad = sim.truth.phase == "pad"
    mean = np.mean(sim.log.accel_mps2[pad], axis=0)
    assert float(mean @ np.array(axis_b)) > 9.7, f"pad accel {mean} should read +1 g along {axis}"
    other = np.linalg.norm(mean - (mean @ np.array(axis_b)) * np.array(axis_b))
    assert other < 1.0, f"off-axis {other:.2f} m/s² (the rail leans 3°)"
    # the same rocket flew: nose direction in NED and roll rate agree with the +x flight
    nose = quat.rotate(sim.truth.q_nb, np.broadcast_to(sim.truth.rocket_axis_b, sim.truth.q_nb[:, 1:].shape))
    nose_ref = quat.rotate(
        ref.truth.q_nb, np.broadcast_to(ref.truth.rocket_axis_b, ref.truth.q_nb[:, 1:].shape)
    )
    assert np.max(np.abs(nose - nose_ref)) < 1e-9
    np.testing.assert_allclose(
        sim.truth.omega_b_rps @ axis_b, ref.truth.omega_b_rps @ ref.truth.rocket_axis_b
    )
    np.testing.assert_allclose(sim.truth.pos_ned_m, ref.truth.pos_ned_m)


def test_landed_rocket_stays_put() -> None:
    sim = quick_flight("model")
    landed = sim.truth.phase == "landed"
    assert landed.sum() >= 2 * 50 - 1
    pos = sim.truth.pos_ned_m[landed]
    assert np.all(pos == pos[0]) and pos[0, 2] == 0.0
    assert np.all(sim.truth.vel_ned_mps[landed] == 0) and np.all(sim.truth.omega_b_rps[landed] == 0)
    f = np.linalg.norm(sim.truth.specific_force_b_mps2[landed], axis=1)
    np.testing.assert_allclose(f, G0)
    ev = sim.truth.events
    np.testing.assert_allclose(pos[0, :2], [ev["landing_north_m"], ev["landing_east_m"]])


# --- sensor models --------------------------------------------------------------------------------

EARTH_RATE = 7.2921159e-5


def sensor_flight(
    *, rate: float = 400.0, pad: float = 20.0, seed: int = 1, **sensors: object
) -> SimulatedFlight:
    config = quick("model")
    config = dataclasses.replace(
        config,
        launch=dataclasses.replace(config.launch, pad_time_s=pad),
        sensors=dataclasses.replace(config.sensors, **sensors),
    )
    return simulate(config, imu_rate_hz=rate, seed=seed)


def pad_rows(sim: SimulatedFlight, margin_s: float = 0.5) -> np.ndarray:
    return np.flatnonzero(sim.truth.time_s < sim.truth.events["liftoff_s"] - margin_s)


@pytest.mark.parametrize("rate", [100.0, 400.0])
def test_pad_noise_and_bias_match_their_settings(rate: float) -> None:
    gyro = GyroConfig(bias_dps=(0.5, -0.3, 0.2), noise_density_dps_per_rthz=0.01)
    accel = AccelConfig(bias_mps2=(0.1, -0.2, 0.15), noise_density_mps2_per_rthz=0.003)
    sim = sensor_flight(rate=rate, gyro=gyro, accel=accel)
    rows = pad_rows(sim)
    n = len(rows)
    lat = math.radians(sim.truth.pad_lat_deg)
    earth_b = quat.rotate(
        quat.conjugate(sim.truth.q_nb[0]), EARTH_RATE * np.array([math.cos(lat), 0, -math.sin(lat)])
    )

    sigma_g = math.radians(0.01) * math.sqrt(rate)  # density · sqrt(rate)
    mean_g = np.mean(sim.log.gyro_rps[rows], axis=0)
    want_g = np.radians(gyro.bias_dps) + earth_b
    assert np.all(np.abs(mean_g - want_g) < 4 * sigma_g / math.sqrt(n)), (
        np.degrees(mean_g),
        np.degrees(want_g),
    )
    std_g = np.std(sim.log.gyro_rps[rows], axis=0)
    assert np.all(np.abs(std_g / sigma_g - 1) < 0.06), f"gyro std {std_g} vs {sigma_g:.5f} rad/s"

    sigma_a = 0.003 * math.sqrt(rate)
    resid = sim.log.accel_mps2[rows] - sim.truth.specific_force_b_mps2[rows]
    assert np.all(np.abs(np.mean(resid, axis=0) - accel.bias_mps2) < 4 * sigma_a / math.sqrt(n)), resid.mean(
        0
    )
    std_a = np.std(resid, axis=0)
    assert np.all(np.abs(std_a / sigma_a - 1) < 0.06), f"accel std {std_a} vs {sigma_a:.5f} m/s²"
    # the pad reading itself is +1 g up, i.e. along the leaning rocket axis
    assert abs(np.linalg.norm(np.mean(sim.log.accel_mps2[rows], axis=0) - accel.bias_mps2) - G0) < 0.01


def test_scale_misalignment_and_g_sensitivity_follow_the_drawn_errors() -> None:
    gyro = GyroConfig(
        scale_error=(0.01, -0.02, 0.005),
        misalignment_deg=0.5,
        g_sensitivity_dps_per_g=0.1,
        noise_density_dps_per_rthz=0,
    )
    accel = AccelConfig(
        scale_error=(0.02, -0.01, 0.03), misalignment_deg=0.5, noise_density_mps2_per_rthz=0.0
    )
    sim = sensor_flight(rate=100.0, pad=2.0, gyro=gyro, accel=accel)
    err = sim.imu_errors
    np.testing.assert_allclose(np.diag(err.accel_g), 1 + np.array(accel.scale_error), atol=0.001)
    off = err.accel_g[~np.eye(3, dtype=bool)]
    assert 0 < np.max(np.abs(off)) < 5 * math.radians(0.5)
    f, w = sim.truth.specific_force_b_mps2, sim.truth.omega_b_rps
    np.testing.assert_allclose(sim.log.accel_mps2, np.clip(f @ err.accel_g.T, -16 * G0, 16 * G0), atol=1e-9)
    # in flight the gyro reads G_g·(w + Earth rate) + k_g·f
    rows = np.flatnonzero(sim.truth.phase == "coast")
    want = w[rows] @ err.gyro_g.T + math.radians(0.1) / G0 * f[rows]
    assert np.max(np.abs(sim.log.gyro_rps[rows] - want)) < 2 * EARTH_RATE
    # on the pad: g-sensitivity shows as a bias along the axis that senses gravity
    pad = pad_rows(sim)
    assert (
        abs(np.mean(sim.log.gyro_rps[pad, 0]) - math.radians(0.1) * np.mean(f[pad, 0]) / G0) < 2 * EARTH_RATE
    )


def test_bias_random_walk_grows_as_sqrt_time() -> None:
    gyro = GyroConfig(bias_random_walk_dps_per_rts=0.05, noise_density_dps_per_rthz=0.0)
    sim = sensor_flight(rate=100.0, pad=30.0, gyro=gyro, seed=3)
    rows = pad_rows(sim)
    steps = np.diff(sim.log.gyro_rps[rows], axis=0)
    sigma = math.radians(0.05) * math.sqrt(1 / 100.0)
    assert np.all(np.abs(np.std(steps, axis=0) / sigma - 1) < 0.05), (np.std(steps, axis=0), sigma)


def test_readings_clip_at_full_scale() -> None:
    config = quick("high-power")
    sensors = dataclasses.replace(
        config.sensors, gyro=GyroConfig(range_dps=500.0), accel=AccelConfig(range_g=8.0)
    )
    sim = simulate(dataclasses.replace(config, sensors=sensors), imu_rate_hz=50.0)
    assert math.isclose(float(np.max(np.abs(sim.log.gyro_rps))), math.radians(500.0))
    assert math.isclose(float(np.max(sim.log.accel_mps2[:, 0])), 8 * G0)
    assert sim.truth.headline()["peak_axial_g"] > 11, "the truth is not clipped"


def _geodetic_to_ned(lat, lon, alt, lat0, lon0, alt0):
    """WGS-84 local tangent plane, inverted independently of the simulator's forward map."""
    a, e2 = 6378137.0, 6.69437999014e-3
    s2 = math.sin(math.radians(lat0)) ** 2
    m = a * (1 - e2) / (1 - e2 * s2) ** 1.5
    n = a / math.sqrt(1 - e2 * s2)
    north = np.radians(lat - lat0) * (m + alt0)
    east = np.radians(lon - lon0) * (n + alt0) * math.cos(math.radians(lat0))
    return np.column_stack([north, east, alt0 - alt])


def test_gps_fixes_arrive_latency_late_and_hold_during_outages() -> None:
    gps = GpsConfig(
        horizontal_sigma_m=0.0, vertical_sigma_m=0.0, drift_sigma_m=0.0, velocity_sigma_mps=0.0,
        dropout_rate_per_min=0.0, latency_s=0.1,
    )  # fmt: skip
    sim = sensor_flight(rate=100.0, pad=2.0, gps=gps)
    log, tr = sim.log, sim.truth
    np.testing.assert_allclose(np.diff(log.gps_time_s), 0.1, atol=1e-9)
    ned = _geodetic_to_ned(
        log.gps_lat_deg, log.gps_lon_deg, log.gps_alt_m, tr.pad_lat_deg, tr.pad_lon_deg, tr.pad_alt_m
    )
    valid = log.gps_time_s - 0.1
    truth_then = np.column_stack([np.interp(valid, tr.time_s, tr.pos_ned_m[:, i]) for i in range(3)])
    truth_now = np.column_stack([np.interp(log.gps_time_s, tr.time_s, tr.pos_ned_m[:, i]) for i in range(3)])
    assert np.max(np.abs(ned - truth_then)) < 0.01, np.max(np.abs(ned - truth_then))
    assert np.max(np.abs(ned - truth_now)) > 3.0, "a fix describes the rocket 0.1 s before its stamp"
    assert set(log.gps_fix_type.tolist()) == {3}

    outages = GpsConfig(dropout_rate_per_min=6.0, dropout_duration_s=1.0)
    sim = sensor_flight(rate=50.0, pad=2.0, gps=outages, seed=5)
    fix = sim.log.gps_fix_type
    lost = fix == 1
    expected = 6.0 * sim.truth.time_s[-1] / 60 * 10  # outages × fixes per outage, before overlaps
    assert 0.3 * expected < lost.sum() < 1.3 * expected, (lost.sum(), expected)
    assert set(fix.tolist()) == {1, 3}
    starts = np.flatnonzero(lost[1:] & ~lost[:-1]) + 1
    for i in starts:  # held at the last fix
        assert sim.log.gps_lat_deg[i] == sim.log.gps_lat_deg[i - 1]
    assert np.all(sim.log.gps_satellites[lost] < 4) and np.all(sim.log.gps_satellites[~lost] >= 4)


def test_baro_reads_isa_pressure_with_its_lag() -> None:
    def isa(h_msl):  # ISO 2533 troposphere, written out here
        return 101325.0 * (1 - 0.0065 * h_msl / 288.15) ** (9.80665 / (287.05287 * 0.0065))

    sim = sensor_flight(rate=50.0, pad=2.0, baro=BaroConfig(noise_pa=0.0, lag_s=0.0))
    log, tr = sim.log, sim.truth
    h = tr.pad_alt_m - np.interp(log.baro_time_s, tr.time_s, tr.pos_ned_m[:, 2])
    np.testing.assert_allclose(log.baro_pressure_pa, isa(h), rtol=1e-9)

    lag = sensor_flight(rate=50.0, pad=2.0, baro=BaroConfig(noise_pa=0.0, lag_s=0.5))
    tb, tr = lag.log.baro_time_s, lag.truth

    def true_p(t):
        return isa(tr.pad_alt_m - np.interp(t, tr.time_s, tr.pos_ned_m[:, 2]))

    coast = (tb > tr.events["burnout_s"][0] + 1.0) & (tb < tr.events["apogee_s"] - 1.0)
    # a first-order lag on a smooth input reads about the input τ earlier: y(t) ≈ p(t − τ)
    excess = lag.log.baro_pressure_pa[coast] - true_p(tb[coast])
    delayed = true_p(tb[coast] - 0.5) - true_p(tb[coast])
    assert np.all(excess > 0), "pressure falls on the way up: the lagged reading stays above it"
    np.testing.assert_allclose(excess, delayed, rtol=0.25)


# --- motors, aerodynamics -------------------------------------------------------------------------


def test_mass_follows_burnt_impulse_and_drops_at_separation() -> None:
    from replay.sim.simulate import stage_schedule, thrust_and_mass

    config = load_preset("two-stage")
    stages = stage_schedule(config, 10.0)
    booster, sustainer = config.stages[0].eng, config.stages[1].eng
    full = config.rocket.dry_mass_kg + booster.total_mass_kg + sustainer.total_mass_kg
    t = np.array([5.0, stages[0].burnout_s + 0.5, stages[1].ignition_s + 1e-9, 1000.0])
    thrust, mass = thrust_and_mass(config, stages, t)
    np.testing.assert_allclose(mass[0], full)
    np.testing.assert_allclose(mass[1], full - booster.propellant_mass_kg)  # coasting between stages
    dropped = config.stages[0].separation_mass_kg + booster.dry_mass_kg
    np.testing.assert_allclose(mass[2], full - booster.propellant_mass_kg - dropped, atol=1e-6)
    np.testing.assert_allclose(mass[3], mass[2] - sustainer.propellant_mass_kg)
    assert thrust[0] == 0 and thrust[1] == 0 and thrust[3] == 0
    # half the impulse delivered = half the propellant burnt (RASP practice)
    tt = np.linspace(10.0, stages[0].burnout_s, 20001)
    f, m = thrust_and_mass(config, stages, tt)
    impulse = np.concatenate([[0.0], np.cumsum(np.diff(tt) * (f[1:] + f[:-1]) / 2)])
    half = np.searchsorted(impulse, impulse[-1] / 2)
    np.testing.assert_allclose(m[half], full - booster.propellant_mass_kg / 2, atol=1e-3)


def test_cd_follows_the_mach_table() -> None:
    from replay.sim.simulate import flight_model

    config = load_preset("high-power")
    model = flight_model(config, np.random.default_rng(0))
    still = dataclasses.replace(config, wind=WindConfig(speed_mps=0.0, gust_sigma_mps=0.0))
    model = flight_model(still, np.random.default_rng(0))
    rho, sound, wn, we, cd = model.environment(0.0, [0, 0, -1000.0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0])
    assert wn == 0 and we == 0 and cd == config.rocket.cd_mach[0][1]
    state = [0, 0, -1000.0, 0, 0, -0.9 * sound, 1, 0, 0, 0, 0, 0, 0]
    _, _, _, _, cd = model.environment(0.0, state)
    (m0, c0), (m1, c1) = config.rocket.cd_mach[1], config.rocket.cd_mach[2]
    np.testing.assert_allclose(cd, c0 + (0.9 - m0) / (m1 - m0) * (c1 - c0))
    h = config.launch.pad_alt_m + 1000.0
    t_k = 288.15 - 0.0065 * h
    rho_isa = 101325.0 * (t_k / 288.15) ** (9.80665 / (287.05287 * 0.0065)) / (287.05287 * t_k)
    np.testing.assert_allclose(rho, rho_isa, rtol=1e-9)
    np.testing.assert_allclose(sound, math.sqrt(1.4 * 287.05287 * t_k), rtol=1e-9)


def test_fin_cant_roll_peaks_at_its_steady_rate() -> None:
    """Roll obeys Ixx·ṗ = q̄·A·d·(Cl0 − Clp·p·d/2V): at its peak (ṗ = 0) p = 2·V·Cl0/(d·Clp)."""
    config = quick("high-power")
    config = dataclasses.replace(config, wind=WindConfig(speed_mps=0.0, gust_sigma_mps=0.0))
    sim = simulate(config, imu_rate_hz=100.0)
    rocket, tr = sim.config.rocket, sim.truth
    roll = tr.omega_b_rps @ tr.rocket_axis_b
    i = int(np.argmax(roll))
    v = float(np.linalg.norm(tr.vel_ned_mps[i]))
    steady = 2 * v * rocket.fin_cant_roll_coeff / (rocket.diameter_m * rocket.roll_damping_coeff)
    assert abs(roll[i] / steady - 1) < 0.005, (
        f"peak roll {math.degrees(roll[i]):.1f} °/s vs {math.degrees(steady):.1f}"
    )
    assert tr.phase[i] == "coast", "the roll lags the speed: it peaks after burnout"


def test_crosswind_weathercocks_upwind_and_drifts_downwind() -> None:
    config = load_preset("gentle")
    config = dataclasses.replace(
        config,
        launch=dataclasses.replace(config.launch, inclination_deg=0.0, pad_time_s=1.0),
        wind=WindConfig(speed_mps=6.0, from_deg=270.0, shear_exponent=0.0, gust_sigma_mps=0.0),
    )
    sim = simulate(config, imu_rate_hz=50.0)
    tr = sim.truth
    n = len(tr.time_s)
    nose = quat.rotate(tr.q_nb, np.broadcast_to(tr.rocket_axis_b, (n, 3)))
    coast = tr.phase == "coast"
    assert np.all(nose[coast, 1] < 0), "nose turns west, into a wind from the west"
    assert np.max(np.abs(nose[coast, 0])) < 0.02, "no north-south component in a west wind"
    assert tr.events["landing_east_m"] > 200, "drifts east under the canopies"


def test_gps_loses_lock_under_high_g_and_reacquires() -> None:
    gps = GpsConfig(dropout_rate_per_min=0.0, lock_loss_g=4.0, reacquire_s=3.0)
    sim = sensor_flight(rate=50.0, pad=2.0, gps=gps)
    log, tr = sim.log, sim.truth
    f = np.linalg.norm(tr.specific_force_b_mps2, axis=1)
    high_t = tr.time_s[f > 4.0 * G0]
    assert len(high_t), "the model rocket's boost exceeds 4 g"
    valid = log.gps_time_s - gps.latency_s
    lost = log.gps_fix_type == 1
    want = np.array([np.any((high_t <= v) & (high_t > v - 3.0)) for v in valid])
    assert np.array_equal(lost, want), (valid[lost], high_t)
    assert lost.sum() >= 30, "at least the boost and 3 s after it"


def test_gps_above_its_dynamic_limit_falls_behind_and_catches_up() -> None:
    # GIVEN a receiver whose navigation filter assumes at most 4 g (u-blox "airborne < 4 g")
    gps = GpsConfig(
        dropout_rate_per_min=0.0,
        dynamic_limit_g=4.0,
        horizontal_sigma_m=0.0,
        vertical_sigma_m=0.0,
        drift_sigma_m=0.0,
        velocity_sigma_mps=0.0,
    )
    sim = sensor_flight(rate=50.0, pad=2.0, gps=gps)
    log, tr = sim.log, sim.truth
    f = np.linalg.norm(tr.specific_force_b_mps2, axis=1)
    above = f > 4.0 * G0
    start = int(np.argmax(above))
    end = start + int(np.argmin(above[start:]))  # the boost: the first run above the limit
    lag = receiver_lag_s(tr.time_s, tr.specific_force_b_mps2, gps)
    # THEN the lag grows while above the limit (1 − e^(−t/3 s) of 1 s), and decays after it
    t_end = tr.time_s[end - 1]
    boost_s = t_end - tr.time_s[start]
    assert boost_s > 0.5 and not above[end : end + int(6.0 / np.median(np.diff(tr.time_s)))].any()
    assert lag[:start].max() == 0.0
    expected = 1.0 - math.exp(-boost_s / 3.0)
    assert np.interp(t_end, tr.time_s, lag) == pytest.approx(expected, rel=0.1)
    assert np.interp(t_end + 6.0, tr.time_s, lag) == pytest.approx(expected * math.exp(-2.0), rel=0.15)
    # AND the fixes report the rocket of that long ago: its height below the truth of then
    valid = log.gps_time_s - gps.latency_s
    i = int(np.argmin(np.abs(valid - t_end)))
    seen = valid[i] - np.interp(valid[i], tr.time_s, lag)
    alt0 = log.gps_alt_m[0]
    assert log.gps_alt_m[i] - alt0 == pytest.approx(-np.interp(seen, tr.time_s, tr.pos_ned_m[:, 2]), abs=0.5)
    assert log.gps_alt_m[i] - alt0 < -np.interp(valid[i], tr.time_s, tr.pos_ned_m[:, 2]) - 1.0


def test_read_truth_csv_takes_est_csv_extras(tmp_path: Path) -> None:
    path = tmp_path / "est.csv"
    path.write_text("time_s,tilt_deg,phase,tilt_sigma_deg,note\n0.0,5.0,pad,,a\n0.01,5.1,boost,0.3,b\n")
    cols = read_truth_csv(path)
    np.testing.assert_array_equal(cols["tilt_deg"], [5.0, 5.1])
    assert np.isnan(cols["tilt_sigma_deg"][0]) and cols["tilt_sigma_deg"][1] == 0.3
    assert cols["phase"].tolist() == ["pad", "boost"] and cols["note"].tolist() == ["a", "b"]


def test_main_set_above_apogee_opens_with_the_drogue() -> None:
    config = quick("model")
    config = dataclasses.replace(
        config, recovery=dataclasses.replace(config.recovery, main_cd_area_m2=0.5, main_alt_m=1000.0)
    )
    sim = simulate(config, imu_rate_hz=50.0)
    ev = sim.truth.events
    assert ev["drogue_s"] <= ev["main_s"] < ev["drogue_s"] + 0.01, ev
    order = ["pad", "boost", "coast", "apogee", "drogue", "main", "landed"]
    ranks = [order.index(p) for p in transitions(sim.truth.phase)]
    assert ranks == sorted(ranks), transitions(sim.truth.phase)
