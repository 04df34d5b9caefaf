"""The flight estimator against the simulator's truth: accuracy, events, live = headless, bad input.

Short flights: 2 s on the pad, 100 Hz (one at 400 Hz, +z mounting), and for the boost/coast
checks a recovery cut short (a small drogue, no main) so the descent does not cost test time.
Thresholds are the goals of issue 4; every assert says expected vs actual.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from dataclasses import replace
from functools import cache
from pathlib import Path

import numpy as np
import pytest

from estimator.config import EstimatorConfig
from estimator.estimate import Estimate
from estimator.filter import Estimator
from estimator.math import quaternion as quat
from estimator.run import run
from estimator.samples import SensorLog
from replay.estimate import CSV_COLUMNS, estimator_config_from_rocket
from replay.sim.rocket_config import load_preset
from replay.sim.simulate import SimulatedFlight, simulate

pytestmark = pytest.mark.slow


@cache
def flight(
    preset: str, *, rate: float = 100.0, axis: str = "+x", short: bool = True, seed: int = 1
) -> SimulatedFlight:
    cfg = load_preset(preset)
    if short:
        rec = replace(cfg.recovery, drogue_cd_area_m2=0.02, main_cd_area_m2=0.0, landed_time_s=3.0)
        cfg = replace(cfg, recovery=rec)
    return simulate(cfg, seed=seed, imu_rate_hz=rate, pad_time_s=2.0, axis=axis)


@cache
def estimate(
    preset: str, *, rate: float = 100.0, axis: str = "+x", short: bool = True, axis_known: bool = False
) -> Estimate:
    sim = flight(preset, rate=rate, axis=axis, short=short)
    cfg = estimator_config_from_rocket(sim.config, axis=axis)
    if not axis_known:
        cfg = replace(cfg, axis=None)  # detected on the pad
    return run(sim.log, config=cfg)


def boost_coast(sim: SimulatedFlight) -> np.ndarray:
    ev = sim.truth.events
    return (sim.truth.time_s >= ev["liftoff_s"]) & (sim.truth.time_s <= ev["apogee_s"])


def pointing_deg(sim: SimulatedFlight, est: Estimate) -> np.ndarray:
    n = len(sim.truth.time_s)
    u_true = quat.rotate(sim.truth.q_nb, np.broadcast_to(sim.truth.rocket_axis_b, (n, 3)))
    u_est = quat.rotate(est.q_nb, np.broadcast_to(est.rocket_axis_b, (n, 3)))
    return np.degrees(np.arccos(np.clip(np.sum(u_true * u_est, axis=1), -1.0, 1.0)))


CASES = [
    ("high-power", 100.0, "+x"),
    ("high-power", 400.0, "+z"),
    ("two-stage", 100.0, "+x"),
]


@pytest.mark.parametrize(("preset", "rate", "axis"), CASES)
def test_attitude_accuracy_liftoff_to_apogee(preset: str, rate: float, axis: str) -> None:
    sim = flight(preset, rate=rate, axis=axis)
    est = estimate(preset, rate=rate, axis=axis)
    assert np.array_equal(est.time_s, sim.truth.time_s), "one estimate row per IMU sample"
    assert np.allclose(est.rocket_axis_b, sim.truth.rocket_axis_b), (
        est.rocket_axis_b,
        sim.truth.rocket_axis_b,
    )
    sel = boost_coast(sim)
    err = np.abs(est.tilt_deg - sim.truth.tilt_deg())[sel]
    rms, worst = float(np.sqrt(np.mean(err**2))), float(err.max())
    assert rms <= 0.5, f"{preset} {rate} Hz {axis}: tilt error RMS {rms:.3f}° > 0.5°"
    assert worst <= 1.0, f"{preset} {rate} Hz {axis}: tilt error max {worst:.3f}° > 1°"
    i_apogee = int(np.searchsorted(sim.truth.time_s, sim.truth.events["apogee_s"]))
    point = float(pointing_deg(sim, est)[i_apogee])
    assert point <= 2.0, f"{preset}: pointing error at apogee {point:.3f}° > 2°"


@pytest.mark.parametrize(("preset", "rate", "axis"), CASES)
def test_apogee_and_liftoff_events(preset: str, rate: float, axis: str) -> None:
    truth = flight(preset, rate=rate, axis=axis).truth.events
    ev = estimate(preset, rate=rate, axis=axis).events
    assert ev.apogee_m == pytest.approx(truth["apogee_m"], rel=0.01), (ev.apogee_m, truth["apogee_m"])
    assert ev.apogee_s == pytest.approx(truth["apogee_s"], abs=0.1), (ev.apogee_s, truth["apogee_s"])
    assert ev.liftoff_s == pytest.approx(truth["liftoff_s"], abs=0.05), (ev.liftoff_s, truth["liftoff_s"])
    assert len(ev.burnout_s) == len(truth["burnout_s"]), (ev.burnout_s, truth["burnout_s"])
    for got, want in zip(ev.burnout_s, truth["burnout_s"], strict=True):
        assert got == pytest.approx(want, abs=0.15), (ev.burnout_s, truth["burnout_s"])


def test_full_flight_events_and_phases_model_rocket() -> None:
    sim = flight("model", short=False)
    est = estimate("model", short=False)
    truth, ev = sim.truth.events, est.events
    assert ev.liftoff_s == pytest.approx(truth["liftoff_s"], abs=0.05), (ev.liftoff_s, truth["liftoff_s"])
    assert ev.apogee_s == pytest.approx(truth["apogee_s"], abs=0.2), (ev.apogee_s, truth["apogee_s"])
    assert ev.apogee_m == pytest.approx(truth["apogee_m"], rel=0.01)
    assert ev.drogue_s == pytest.approx(truth["drogue_s"], abs=0.2), (ev.drogue_s, truth["drogue_s"])
    assert ev.landing_s == pytest.approx(truth["landing_s"], abs=0.5), (ev.landing_s, truth["landing_s"])
    landing_err = math.hypot(
        ev.landing_north_m - truth["landing_north_m"], ev.landing_east_m - truth["landing_east_m"]
    )
    assert landing_err < 10.0, f"landing point off by {landing_err:.1f} m"
    agree = float(np.mean(est.phase == sim.truth.phase))
    assert agree > 0.97, f"phase column agrees with the truth on {agree:.1%} of rows"
    # the prediction made in coast, 1 s after burnout, is within 5 % of the apogee that followed
    i = int(np.searchsorted(est.time_s, truth["burnout_s"][0] + 1.0))
    assert est.predicted_apogee_m[i] == pytest.approx(truth["apogee_m"], rel=0.05), est.predicted_apogee_m[i]
    # under the drogue the predicted landing point is within 30 m of the real one
    j = int(np.searchsorted(est.time_s, truth["drogue_s"] + 5.0))
    pn, pe = est.predicted_landing_ne_m[j]
    assert math.hypot(pn - truth["landing_north_m"], pe - truth["landing_east_m"]) < 30.0, (pn, pe)


def test_live_estimator_equals_the_headless_run() -> None:
    sim = flight("model", short=False)
    cfg = estimator_config_from_rocket(sim.config)
    est = run(sim.log, config=cfg, hindsight=False)
    live = Estimator(cfg)
    states = [s for s in map(live.step, sim.log.samples()) if s is not None]
    q = np.array([s.q_nb for s in states])
    first = int(np.searchsorted(est.time_s, states[0].time_s))
    assert np.array_equal(q, est.q_nb[first:]), np.abs(q - est.q_nb[first:]).max()
    assert np.array_equal(np.array([s.pos_ned_m for s in states]), est.pos_ned_m[first:])
    assert live.events == est.events
    assert all(s.phase == p for s, p in zip(states, est.phase[first:], strict=True))


def test_a_pickled_estimator_resumes_exactly() -> None:
    import pickle

    sim = flight("model", short=False)
    cfg = estimator_config_from_rocket(sim.config)
    samples = sim.log.samples()
    live = Estimator(cfg)
    for s in samples[:4000]:
        live.step(s)
    blob = pickle.dumps(live)
    resumed = pickle.loads(blob)
    assert len(blob) < 200_000, f"checkpoint of {len(blob)} bytes"
    for s in samples[4000:8000]:
        a, b = live.step(s), resumed.step(s)
        assert (a is None) == (b is None)
        if a is not None:
            assert np.array_equal(a.q_nb, b.q_nb) and np.array_equal(a.pos_ned_m, b.pos_ned_m)
            assert a.phase == b.phase
            assert np.array_equal(
                np.float64(a.seed_accel_mps2), np.float64(b.seed_accel_mps2), equal_nan=True
            )
    assert live.events == resumed.events


def _corrupt(log: SensorLog, rng: np.random.Generator, liftoff_s: float) -> tuple[SensorLog, dict[str, int]]:
    """NaN samples, a repeated and a backwards stamp, a 0.5 s IMU gap, 100 m GPS jumps, a 10 s GPS dropout."""
    t, f, w = log.imu_time_s.copy(), log.accel_mps2.copy(), log.gyro_rps.copy()
    n = len(t)
    nan_idx = rng.choice(np.arange(300, n - 10), 12, replace=False)
    f[nan_idx[:6], 1] = np.nan
    w[nan_idx[6:], 2] = np.nan
    dup = int(np.searchsorted(t, liftoff_s + 20.0))
    t[dup] = t[dup - 1]  # a duplicate stamp
    back = int(np.searchsorted(t, liftoff_s + 30.0))
    t[back] = t[back - 1] - 0.05  # time going backwards
    gap0 = int(np.searchsorted(t, liftoff_s + 6.0))
    keep = np.ones(n, dtype=bool)
    keep[gap0 : gap0 + int(0.5 / np.median(np.diff(log.imu_time_s)))] = False  # a 0.5 s gap in coast
    gt, gps_lat, gps_lon = log.gps_time_s, log.gps_lat_deg.copy(), log.gps_lon_deg.copy()
    jumps = np.flatnonzero((gt > liftoff_s + 2) & (gt < liftoff_s + 40))[::37][:5]
    gps_lat[jumps] += 100.0 / 111_320.0  # 100 m north
    gps_keep = ~((gt > liftoff_s + 8.0) & (gt < liftoff_s + 18.0))  # a 10 s dropout, in flight
    bad = replace(
        log,
        imu_time_s=t[keep],
        accel_mps2=f[keep],
        gyro_rps=w[keep],
        gps_time_s=gt[gps_keep],
        gps_lat_deg=gps_lat[gps_keep],
        gps_lon_deg=gps_lon[gps_keep],
        gps_alt_m=log.gps_alt_m[gps_keep],
        gps_vel_ned_mps=log.gps_vel_ned_mps[gps_keep],
        gps_fix_type=log.gps_fix_type[gps_keep],
        gps_satellites=log.gps_satellites[gps_keep],
        gps_h_acc_m=None if log.gps_h_acc_m is None else log.gps_h_acc_m[gps_keep],
        gps_v_acc_m=None if log.gps_v_acc_m is None else log.gps_v_acc_m[gps_keep],
        gps_vel_acc_mps=None if log.gps_vel_acc_mps is None else log.gps_vel_acc_mps[gps_keep],
    )
    jumps_left = int(np.sum(gps_keep[jumps]))
    return bad, {"nan": 12, "jumps": jumps_left}


def test_bad_input_is_counted_and_survived() -> None:
    sim = flight("high-power")
    truth = sim.truth.events
    bad, injected = _corrupt(sim.log, np.random.default_rng(5), truth["liftoff_s"])
    est = run(bad, config=estimator_config_from_rocket(sim.config))
    c = est.counters
    assert c["n_imu_nan"] == injected["nan"], c
    assert c["n_imu_duplicate"] == 1 and c["n_imu_backwards"] == 1, c
    assert c["n_imu_gap"] == 1, c
    assert c["n_gps_rejected"] >= injected["jumps"], (c, injected)
    assert np.all(np.diff(est.time_s) > 0), "time_s must be strictly increasing"
    assert np.all(np.isfinite(est.q_nb)) and np.all(np.isfinite(est.pos_ned_m))
    # the flight is still estimated: apogee within 2 %, liftoff exact
    assert est.events.apogee_m == pytest.approx(truth["apogee_m"], rel=0.02), (est.events.apogee_m, truth)
    assert est.events.liftoff_s == pytest.approx(truth["liftoff_s"], abs=0.05)
    # and the live filter takes the same garbage one sample at a time
    live = Estimator(estimator_config_from_rocket(sim.config))
    n_states = sum(live.step(s) is not None for s in bad.samples())
    assert n_states > 0.9 * len(est.time_s)
    assert live.counters["n_imu_nan"] == injected["nan"]


def test_heading_unknown_is_recovered_from_gps_velocity() -> None:
    sim = flight("high-power")
    cfg = replace(estimator_config_from_rocket(sim.config), launch_azimuth_deg=None)
    est = run(sim.log, config=cfg)
    sel = boost_coast(sim)
    err = np.abs(est.tilt_deg - sim.truth.tilt_deg())[sel]
    assert float(np.sqrt(np.mean(err**2))) <= 0.5, f"tilt RMS {np.sqrt(np.mean(err**2)):.3f}° without azimuth"
    i_apogee = int(np.searchsorted(sim.truth.time_s, sim.truth.events["apogee_s"]))
    assert pointing_deg(sim, est)[i_apogee] <= 2.0
    assert est.events.apogee_m == pytest.approx(sim.truth.events["apogee_m"], rel=0.01)


def test_gyro_only_reference_is_worse_than_the_filter() -> None:
    sim = flight("high-power")
    cfg = estimator_config_from_rocket(sim.config)
    eskf = estimate("high-power")
    gyro = run(sim.log, config=replace(cfg, filter="gyro"))
    sel = boost_coast(sim)
    e_eskf = np.abs(eskf.tilt_deg - sim.truth.tilt_deg())[sel].max()
    e_gyro = np.abs(gyro.tilt_deg - sim.truth.tilt_deg())[sel].max()
    assert e_gyro > e_eskf, (e_gyro, e_eskf)


def test_clipped_accelerometer_is_detected_and_survived() -> None:
    sim = flight("high-power")
    cfg = estimator_config_from_rocket(sim.config)
    clip = 10.0 * 9.80665  # a ±10 g part on a 13 g boost
    log = replace(sim.log, accel_mps2=np.clip(sim.log.accel_mps2, -clip, clip))
    est = run(log, config=replace(cfg, params=replace(cfg.params, accel_range_mps2=clip)))
    assert est.counters["n_accel_clipped"] > 50, est.counters
    truth = sim.truth.events
    # the clipped boost is carried by GPS/baro: apogee still within 3 %
    assert est.events.apogee_m == pytest.approx(truth["apogee_m"], rel=0.03), (est.events.apogee_m, truth)


@pytest.mark.parametrize("preset", ["high-power", "two-stage", "gentle", "model"])
def test_cli_estimate_on_every_preset(preset: str, tmp_path) -> None:
    from replay.mavio.encode import write_sensor_log

    sim = flight(preset, short=preset != "model")
    tlog = tmp_path / f"{preset}.tlog"
    write_sensor_log(sim.log, tlog)
    out = tmp_path / "est.csv"
    exe = Path(sys.executable).with_name("apogee")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "server.cli.main"]
    preset_toml = Path(__file__).resolve().parents[2] / "replay" / "sim" / "presets" / f"{preset}.toml"
    result = subprocess.run(
        [*cmd, "estimate", str(tlog), "--out", str(out), "--config", str(preset_toml)],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ},
    )
    assert result.returncode == 0, result.stderr
    assert "apogee" in result.stdout and "max speed" in result.stdout
    header = out.read_text().splitlines()[0].split(",")
    assert (
        header[:16]
        == list(CSV_COLUMNS)
        == [
            "time_s",
            "qw",
            "qx",
            "qy",
            "qz",
            "tilt_deg",
            "roll_deg",
            "pitch_deg",
            "yaw_deg",
            "north_m",
            "east_m",
            "down_m",
            "vn_mps",
            "ve_mps",
            "vd_mps",
            "phase",
        ]
    )
    rows = out.read_text().splitlines()[1:]
    assert len(rows) == len(sim.log.imu_time_s)
    events = json.loads((tmp_path / "est.events.json").read_text())
    assert events["apogee_m"] == pytest.approx(sim.truth.events["apogee_m"], rel=0.01), events


def test_gps_fix_quality_is_respected() -> None:
    sim = flight("high-power")
    cfg = estimator_config_from_rocket(sim.config)
    log = sim.log
    fix = log.gps_fix_type.copy()
    sats = log.gps_satellites.copy()
    half = len(fix) // 2
    fix[:half] = 2  # 2-D fixes: fused horizontally only (no altitude), never on the pad
    sats[half:] = 4  # too few satellites: never fused
    alt = log.gps_alt_m.copy()
    alt[:half] = 0.0  # a 2-D fix's altitude is meaningless (MAVLink writes 0): it must not be used
    est = run(replace(log, gps_fix_type=fix, gps_satellites=sats, gps_alt_m=alt), config=cfg, hindsight=False)
    c = est.counters
    # every fix is either a 2-D one (the first half, less the simulated dropouts), or refused
    assert c["n_gps_2d"] + c["n_gps_bad_fix"] + c["n_gps_nan"] == len(fix), c
    assert 0.9 * half <= c["n_gps_2d"] <= half, (c["n_gps_2d"], half)
    assert c["n_gps_bad_fix"] >= len(fix) - half, c
    assert 0 < c["n_gps_fused"] <= c["n_gps_2d"], c
    # baro and the accelerometer still carry the altitude
    assert est.events.apogee_m == pytest.approx(sim.truth.events["apogee_m"], rel=0.02)


def test_seed_filter_as_written_points_the_wrong_way_in_coast() -> None:
    sim = flight("high-power")
    cfg = replace(estimator_config_from_rocket(sim.config), filter="seed")
    seed = run(sim.log, config=cfg)
    assert seed.filter == "seed" and np.array_equal(seed.time_s, sim.truth.time_s)
    sel = boost_coast(sim)
    err = np.abs(seed.tilt_deg - sim.truth.tilt_deg())[sel]
    # the accelerometer is not a gravity sensor in coast (drag): docs/baseline.md: 20-150° for such filters
    assert float(np.sqrt(np.mean(err**2))) > 10.0, float(np.sqrt(np.mean(err**2)))
    assert seed.events.liftoff_s == pytest.approx(sim.truth.events["liftoff_s"], abs=0.05)


def test_estimator_rejects_a_bad_config() -> None:
    with pytest.raises(ValueError, match="filter"):
        EstimatorConfig(filter="kalman")
    with pytest.raises(ValueError, match="axis"):
        EstimatorConfig(axis="+q")


def test_position_without_gps_velocity_or_altitude_or_heading() -> None:
    """A CATS-like receiver: 2-D fixes (no altitude), no velocity, no launch azimuth. The heading comes
    from the velocity of consecutive fixes and the fixes hold the horizontal position."""
    sim = flight("high-power")
    cfg = replace(estimator_config_from_rocket(sim.config), launch_azimuth_deg=None)
    log = sim.log
    n = len(log.gps_time_s)
    log_2d = replace(
        log,
        gps_fix_type=np.full(n, 2, dtype=log.gps_fix_type.dtype),
        gps_alt_m=np.zeros(n),
        gps_vel_ned_mps=np.full((n, 3), np.nan),
        gps_vel_acc_mps=None,
        gps_v_acc_m=None,
    )
    est = run(log_2d, config=cfg)
    free = run(log_2d, config=replace(cfg, params=replace(cfg.params, gps_derived_vel_max_dt_s=0.0)))
    flying = sim.truth.time_s >= sim.truth.events["liftoff_s"]
    err = np.hypot(*(est.pos_ned_m[:, :2] - sim.truth.pos_ned_m[:, :2]).T)[flying]
    err_free = np.hypot(*(free.pos_ned_m[:, :2] - sim.truth.pos_ned_m[:, :2]).T)[flying]
    assert est.counters["n_gps_2d"] > 0.9 * n and est.counters["n_gps_fused"] > 0.5 * n, est.counters
    assert float(np.max(err)) <= 25.0 and float(err[-1]) <= 10.0, (
        f"horizontal error vs truth: max {np.max(err):.1f} m (allowed 25), at the end {err[-1]:.1f} m "
        f"(allowed 10); with no velocity derived from the fixes: max {np.max(err_free):.0f} m"
    )


@pytest.mark.parametrize("offset_k", [-25.0, 25.0])
def test_a_day_off_the_isa_is_learnt_against_gps_heights(offset_k: float) -> None:
    """Issue 13: the barometer senses a day 25 K off the ISA (±8 % of "altitude"); the estimator
    knows only the ISA and learns the scale error k_baro against the GPS heights
    (estimator/eskf/fuse_baro.py). Without the state (σ_k = 0) the apogee is off by the ISA error."""
    from replay.sim.rocket_config import AtmosphereConfig

    cfg = load_preset("high-power")
    rec = replace(cfg.recovery, drogue_cd_area_m2=0.02, main_cd_area_m2=0.0, landed_time_s=3.0)
    cfg = replace(cfg, recovery=rec, atmosphere=AtmosphereConfig(temperature_offset_k=offset_k))
    sim = simulate(cfg, seed=4, imu_rate_hz=100.0, pad_time_s=2.0)
    truth = sim.truth.events
    est_cfg = estimator_config_from_rocket(sim.config)
    learnt = run(sim.log, config=est_cfg)
    isa_only = run(sim.log, config=replace(est_cfg, params=replace(est_cfg.params, baro_scale_sigma0=0.0)))
    err = abs(learnt.events.apogee_m - truth["apogee_m"]) / truth["apogee_m"]
    err_isa = abs(isa_only.events.apogee_m - truth["apogee_m"]) / truth["apogee_m"]
    assert err_isa > 0.03, f"the day should fool an ISA-only barometer: {100 * err_isa:.2f} %"
    assert err < 0.005, f"apogee {100 * err:.2f} % off with k_baro learnt (ISA only: {100 * err_isa:.2f} %)"
    assert abs(learnt.events.apogee_s - truth["apogee_s"]) < 0.1


def test_a_board_mounted_off_the_rocket_axis_is_measured_by_the_thrust() -> None:
    """Issue 13: a flight computer turned 1.2° and 0.8° off the airframe's axis (a sled in a coupler).
    The tilt is the rocket axis's; the estimator refines the named axis from the boost's specific
    force (estimator/eskf/thrust_axis.py). Truth: the simulator's rocket axis in the IMU frame."""
    cfg = load_preset("high-power")
    rec = replace(cfg.recovery, drogue_cd_area_m2=0.02, main_cd_area_m2=0.0, landed_time_s=3.0)
    cfg = replace(cfg, recovery=rec, sensors=replace(cfg.sensors, mounting_error_deg=(0.0, 1.2, -0.8)))
    sim = simulate(cfg, seed=5, imu_rate_hz=100.0, pad_time_s=2.0)
    est = run(sim.log, config=replace(estimator_config_from_rocket(sim.config), axis=None))
    axis_err = math.degrees(math.acos(min(1.0, float(est.rocket_axis_b @ sim.truth.rocket_axis_b))))
    named_err = math.degrees(
        math.acos(min(1.0, float(np.round(sim.truth.rocket_axis_b) @ sim.truth.rocket_axis_b)))
    )
    assert named_err > 1.2, named_err
    assert axis_err < 0.4, f"rocket axis {axis_err:.2f}° from the truth (named axis: {named_err:.2f}°)"
    sel = boost_coast(sim)
    after = sel & (sim.truth.time_s > sim.truth.events["burnout_s"][0])
    tilt_err = np.abs(est.tilt_deg - sim.truth.tilt_deg())[after]
    assert np.sqrt(np.mean(tilt_err**2)) < 0.5, f"tilt RMS {np.sqrt(np.mean(tilt_err**2)):.2f}° after burnout"


def test_the_magnetometer_holds_the_live_heading_of_a_spinning_rocket() -> None:
    """Issue 13: a high-power rocket rolling at up to 1000 °/s, its telemetry as the world sends it
    (replay/sim/real_world.py: 20–100 Hz jittered rows, a board turned off the axis, a magnetometer
    with hard and soft iron in the pad's WMM field). Nearly vertical, its heading is its roll angle:
    the live filter without the magnetometer lets it run 30–35° off in the coast. Truth: the
    simulator's attitude."""
    from replay.sim.real_world import SIM_IMU_RATE_HZ, real_world

    cfg = load_preset("high-power")
    cfg = replace(
        cfg, recovery=replace(cfg.recovery, drogue_cd_area_m2=0.02, main_cd_area_m2=0.0, landed_time_s=3.0)
    )
    cfg = real_world(cfg, np.random.default_rng(503))
    sim = simulate(cfg, seed=503, imu_rate_hz=SIM_IMU_RATE_HZ, pad_time_s=2.0, axis="+x")
    config = replace(estimator_config_from_rocket(sim.config), axis=None)
    ev = sim.truth.events
    coast = (sim.truth.time_s > ev["burnout_s"][0] + 1.0) & (sim.truth.time_s <= ev["apogee_s"])

    def heading_error_deg(use_magnetometer: float) -> np.ndarray:
        params = replace(config.params, use_magnetometer=use_magnetometer)
        est = run(sim.log, config=replace(config, params=params), hindsight=False)
        m = min(len(est.q_nb), len(sim.truth.q_nb))
        err = quat.log(quat.multiply(sim.truth.q_nb[:m], quat.conjugate(est.q_nb[:m])))  # NED rotation vector
        assert est.counters["n_mag_fused"] > (50 if use_magnetometer else -1)
        return np.abs(np.degrees(err[:, 2]))[coast[:m]]

    without, with_mag = heading_error_deg(0.0), heading_error_deg(1.0)
    assert without.max() > 15.0, f"the gyro alone should lose the heading here: max {without.max():.1f}°"
    assert with_mag.max() < 8.0, f"heading error in the coast up to {with_mag.max():.1f}° with a magnetometer"
    assert np.sqrt(np.mean(with_mag**2)) < 0.5 * np.sqrt(np.mean(without**2))
