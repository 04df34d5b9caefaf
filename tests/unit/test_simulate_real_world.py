"""The simulated world as the real one (issue 13): a non-standard day, the static-port error, GPS
that drops and jumps, a clipping low-g accelerometer with a high-g one beside it, a turned IMU, a
magnetometer with hard and soft iron, the rows' timing. Each against physics computed here."""

from __future__ import annotations

import math
import tomllib
from dataclasses import replace

import numpy as np
import pytest

from estimator.math import quaternion as quat
from replay.sim import atmosphere
from replay.sim.real_world import SIM_IMU_RATE_HZ, real_world
from replay.sim.rocket_config import PRESETS_DIR, load_preset, parse_rocket_config
from replay.sim.simulate import simulate

G0 = 9.80665


def _short(cfg):
    """Recovery cut short: a small drogue, no main (the ascent is what these tests look at)."""
    return replace(
        cfg, recovery=replace(cfg.recovery, drogue_cd_area_m2=0.05, main_cd_area_m2=0.0, landed_time_s=1.0)
    )


def _sensors(cfg, **kw):
    return replace(cfg, sensors=replace(cfg.sensors, **kw))


def _quiet_baro(cfg, **kw):
    return _sensors(cfg, baro=replace(cfg.sensors.baro, noise_pa=0.0, bias_pa=0.0, lag_s=0.0, **kw))


def test_a_warm_day_makes_the_isa_barometer_read_low_by_the_temperature_ratio() -> None:
    """Hydrostatics: in air ΔT warmer the pressure falls slower, so an ISA conversion of the
    barometer gives a height short by about T_ISA/T_true (the mean over the column)."""
    base = _quiet_baro(_short(load_preset("high-power")))
    warm = replace(base, atmosphere=replace(base.atmosphere, temperature_offset_k=25.0))
    sim = simulate(warm, seed=1, imu_rate_hz=100.0, pad_time_s=1.0)
    p = sim.log.baro_pressure_pa
    h_isa = atmosphere.altitude_m(p) - atmosphere.altitude_m(p[0])
    truth_apogee = sim.truth.events["apogee_m"]
    pad_alt = warm.launch.pad_alt_m
    mid = pad_alt + truth_apogee / 2
    t_isa = float(atmosphere.temperature_k(mid))
    expected = truth_apogee * t_isa / (t_isa + 25.0)
    assert h_isa.max() == pytest.approx(expected, rel=0.005), (h_isa.max(), expected, truth_apogee)
    assert h_isa.max() < 0.93 * truth_apogee


def test_the_pad_pressure_offset_and_the_lapse_rate_are_sensed() -> None:
    base = _quiet_baro(_short(load_preset("high-power")))
    day = replace(
        base, atmosphere=replace(base.atmosphere, pad_pressure_offset_pa=-1500.0, lapse_rate_k_per_km=9.0)
    )
    sim = simulate(day, seed=1, imu_rate_hz=100.0, pad_time_s=1.0)
    pad_isa = float(atmosphere.pressure_pa(day.launch.pad_alt_m))
    assert sim.log.baro_pressure_pa[0] == pytest.approx(pad_isa - 1500.0, abs=0.01)
    # hydrostatic balance through the day's profile, evaluated independently at apogee
    t_pad = 288.15 - 0.009 * day.launch.pad_alt_m
    h = sim.truth.events["apogee_m"]
    p_apogee = (pad_isa - 1500.0) * ((t_pad - 0.009 * h) / t_pad) ** (G0 / (287.05287 * 0.009))
    assert sim.log.baro_pressure_pa.min() == pytest.approx(p_apogee, rel=2e-4)


def test_the_transonic_static_port_error_reads_high_around_mach_1() -> None:
    base = _quiet_baro(_short(load_preset("high-power")))
    port = _quiet_baro(base, transonic_q_fraction=0.08, transonic_width_mach=0.15)
    clean = simulate(base, seed=2, imu_rate_hz=100.0, pad_time_s=1.0)
    sim = simulate(port, seed=2, imu_rate_hz=100.0, pad_time_s=1.0)
    dp = sim.log.baro_pressure_pa - clean.log.baro_pressure_pa
    assert dp.max() <= 1e-6, "the port reads low pressure (high altitude), never high"
    k = int(np.argmin(dp))
    i = int(np.searchsorted(sim.truth.time_s, sim.log.baro_time_s[k]))
    speed = float(np.linalg.norm(sim.truth.vel_ned_mps[i]))
    alt = port.launch.pad_alt_m - sim.truth.pos_ned_m[i, 2]
    rho, sound = atmosphere.density_and_sound_speed(alt)
    mach = speed / sound
    expected = 0.08 * 0.5 * rho * speed**2 * math.exp(-0.5 * ((mach - 1.0) / 0.15) ** 2)
    assert mach > 0.7, f"the flight reaches Mach {mach:.2f}"
    assert -dp[k] == pytest.approx(expected, rel=0.1)  # wind shifts the air speed by a few m/s
    # in height: hundreds of metres high at the worst moment, as the Kairos barometer read
    assert -dp[k] / (rho * G0) > 50.0


def test_gps_loses_lock_above_a_speed_and_has_outliers() -> None:
    base = _short(load_preset("high-power"))
    gps = replace(base.sensors.gps, lock_loss_speed_mps=150.0, reacquire_s=2.0, dropout_rate_per_min=0.0)
    gps = replace(gps, outlier_probability=0.05, outlier_sigma_m=80.0)
    sim = simulate(_sensors(base, gps=gps), seed=3, imu_rate_hz=100.0, pad_time_s=1.0)
    log, truth = sim.log, sim.truth
    valid = log.gps_time_s - truth.gps_latency_s
    speed = np.interp(valid, truth.time_s, np.linalg.norm(truth.vel_ned_mps, axis=1))
    assert np.all(log.gps_fix_type[speed > 150.0] <= 1), "no fix above the lock-loss speed"
    assert (log.gps_fix_type <= 1).sum() > (speed > 150.0).sum(), "and none for reacquire_s after"
    alt_err = log.gps_alt_m - (truth.pad_alt_m - np.interp(valid, truth.time_s, truth.pos_ned_m[:, 2]))
    good = log.gps_fix_type >= 3
    assert (np.abs(alt_err[good]) > 30.0).sum() >= 3, "outliers tens of metres off"


def test_the_low_g_accelerometer_clips_and_the_high_g_one_takes_over() -> None:
    base = _short(load_preset("high-power"))  # ~12 g at ignition
    accel = replace(
        base.sensors.accel, range_g=8.0, highg_range_g=200.0, highg_noise_density_mps2_per_rthz=0.05
    )
    clipped_only = simulate(
        _sensors(base, accel=replace(accel, highg_range_g=0.0)), seed=4, imu_rate_hz=100.0
    )
    sim = simulate(_sensors(base, accel=accel), seed=4, imu_rate_hz=100.0)
    assert np.abs(clipped_only.log.accel_mps2).max() == pytest.approx(8.0 * G0)
    high = np.any(np.abs(clipped_only.log.accel_mps2) >= 8.0 * G0, axis=1)
    assert high.sum() > 20
    err = sim.log.accel_mps2[high] - sim.truth.specific_force_b_mps2[high]
    assert np.abs(sim.log.accel_mps2).max() > 10.0 * G0
    assert float(np.sqrt(np.mean(err**2))) < 1.0, (
        "the high-g reading: truth + its own noise (0.5 m/s² at 100 Hz)"
    )


def test_a_turned_imu_board_skews_the_rocket_axis_in_the_imu_frame() -> None:
    base = _short(load_preset("high-power"))
    sim = simulate(_sensors(base, mounting_error_deg=(0.0, 2.0, -1.0)), seed=5, imu_rate_hz=100.0)
    axis = sim.truth.rocket_axis_b
    assert math.degrees(math.acos(axis[0])) == pytest.approx(math.hypot(2.0, 1.0), abs=0.01)
    # the nose in NED from the truth attitude is the rail's direction on the pad
    nose = quat.rotate(sim.truth.q_nb[0], axis)
    incl = math.degrees(math.acos(-nose[2]))
    assert incl == pytest.approx(base.launch.inclination_deg, abs=1e-6)


def test_the_magnetometer_reads_the_earth_field_through_hard_and_soft_iron() -> None:
    base = _short(load_preset("high-power"))
    mag = replace(
        base.sensors.mag, field_gauss=0.5, inclination_deg=60.0, declination_deg=10.0, noise_gauss=0.0
    )
    sim = simulate(_sensors(base, mag=mag), seed=6, imu_rate_hz=100.0)
    inc, dec = math.radians(60.0), math.radians(10.0)
    b_ned = 0.5 * np.array([math.cos(inc) * math.cos(dec), math.cos(inc) * math.sin(dec), math.sin(inc)])
    back = quat.rotate(sim.truth.q_nb, sim.log.mag_gauss)
    np.testing.assert_allclose(back, np.broadcast_to(b_ned, back.shape), atol=1e-9)
    hard = (0.1, -0.2, 0.05)
    iron = replace(mag, hard_iron_gauss=hard, scale_error=(0.05, -0.03, 0.0))
    sim2 = simulate(_sensors(base, mag=iron), seed=6, imu_rate_hz=100.0)
    body = quat.rotate(quat.conjugate(sim2.truth.q_nb), np.broadcast_to(b_ned, back.shape))
    np.testing.assert_allclose(sim2.log.mag_gauss, body * (1.05, 0.97, 1.0) + hard, atol=1e-9)


def test_telemetry_rows_are_jittered_with_gaps_and_the_truth_follows_them() -> None:
    base = _short(load_preset("model"))
    timing = replace(base.sensors.timing, rate_hz=50.0, jitter_fraction=0.2, gap_rate_per_s=1.0)
    sim = simulate(_sensors(base, timing=timing), seed=7, imu_rate_hz=400.0)
    dt = np.diff(sim.log.imu_time_s)
    assert np.median(dt) == pytest.approx(0.02, abs=0.003)
    assert dt.std() > 0.003, "jittered"
    assert ((dt > 0.03) & (dt < 0.17)).sum() >= 0.5 * sim.log.imu_time_s[-1], "gaps of 10–130 ms, ~1/s"
    np.testing.assert_array_equal(sim.truth.time_s, sim.log.imu_time_s)
    full = simulate(base, seed=7, imu_rate_hz=400.0)
    rows = np.searchsorted(full.truth.time_s, sim.truth.time_s)
    np.testing.assert_array_equal(sim.truth.q_nb, full.truth.q_nb[rows])


def test_real_world_draws_are_deterministic_and_unknown_keys_rejected() -> None:
    cfg = _short(load_preset("gentle"))
    a = real_world(cfg, np.random.default_rng(11))
    b = real_world(cfg, np.random.default_rng(11))
    assert a == b and a != real_world(cfg, np.random.default_rng(12))
    s1 = simulate(a, seed=3, imu_rate_hz=SIM_IMU_RATE_HZ, pad_time_s=1.0)
    s2 = simulate(a, seed=3, imu_rate_hz=SIM_IMU_RATE_HZ, pad_time_s=1.0)
    for x, y in ((s1.log.accel_mps2, s2.log.accel_mps2), (s1.log.mag_gauss, s2.log.mag_gauss)):
        np.testing.assert_array_equal(x, y)
    assert 20.0 <= 1.0 / np.median(np.diff(s1.log.imu_time_s)) <= 110.0
    data = tomllib.loads((PRESETS_DIR / "gentle.toml").read_text())
    data["atmosphere"] = {"temperature_offset_c": 5.0}
    with pytest.raises(ValueError, match=r"\[atmosphere\] temperature_offset_c is not a known key"):
        parse_rocket_config(data)
