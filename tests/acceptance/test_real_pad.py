"""What real flight logs do to the estimator, reproduced on simulated flights with a known truth.

Real logs start 0.05–0.7 s before liftoff, AltOS accelerometers are quantised in 0.49 m/s² steps,
a TeleMetrum has an axial accelerometer and no gyro, and a mis-scaled accelerometer drives the
inertial height away from the barometer. Each case runs with the DEFAULT configuration
(``EstimatorConfig()``: no axis, no azimuth, no tuning) and is held to the simulator's truth.
"""

from __future__ import annotations

from dataclasses import replace
from functools import cache

import numpy as np
import pytest

from estimator.estimate import Estimate
from estimator.filter import Estimator
from estimator.run import run
from estimator.samples import SensorLog
from replay.sim.rocket_config import load_preset
from replay.sim.simulate import SimulatedFlight, simulate

pytestmark = pytest.mark.slow

QUANTUM_MPS2 = 0.49
"""AltOS axial accelerometer step (m/s²)."""


@cache
def short_pad_flight(preset: str) -> SimulatedFlight:
    cfg = load_preset(preset)
    rec = replace(cfg.recovery, drogue_cd_area_m2=0.02, main_cd_area_m2=0.0, landed_time_s=3.0)
    return simulate(replace(cfg, recovery=rec), seed=1, imu_rate_hz=100.0, pad_time_s=0.3, axis="+x")


def check_flight(sim: SimulatedFlight, est: Estimate, *, rel: float = 0.01) -> None:
    truth = sim.truth.events
    ev = est.events
    assert ev.liftoff_s == pytest.approx(truth["liftoff_s"], abs=0.05), (ev.liftoff_s, truth["liftoff_s"])
    assert ev.apogee_m == pytest.approx(truth["apogee_m"], rel=rel), (ev.apogee_m, truth["apogee_m"])
    assert ev.apogee_s == pytest.approx(truth["apogee_s"], abs=0.3), (ev.apogee_s, truth["apogee_s"])
    assert len(ev.burnout_s) == len(truth["burnout_s"]), (ev.burnout_s, truth["burnout_s"])
    for ours, true in zip(ev.burnout_s, truth["burnout_s"], strict=True):
        assert ours == pytest.approx(true, abs=0.2), (ev.burnout_s, truth["burnout_s"])


@pytest.mark.parametrize("preset", ["high-power", "two-stage"])
def test_a_pad_cut_short_by_liftoff_aligns_on_the_pad(preset: str) -> None:
    sim = short_pad_flight(preset)
    pad_s = sim.truth.events["liftoff_s"] - sim.log.imu_time_s[0]
    assert pad_s < 0.5, f"the case needs a short pad, got {pad_s:.2f} s"
    est = run(sim.log)
    assert est.counters["n_align_short_pad"] == 1, est.counters
    assert est.counters["n_align_in_boost"] == 0, est.counters
    check_flight(sim, est)
    # the first state is the pad's: aligned before liftoff, at rest
    first = np.flatnonzero(est.time_s <= sim.truth.events["liftoff_s"])
    assert len(first) > 0 and np.all(np.abs(est.vel_ned_mps[first]) < 0.5), est.vel_ned_mps[first]


def test_a_log_starting_in_boost_aligns_from_the_thrust() -> None:
    sim = short_pad_flight("high-power")
    log = sim.log
    k = int(np.searchsorted(log.imu_time_s, sim.truth.events["liftoff_s"] + 0.02))
    cut = replace(
        log, imu_time_s=log.imu_time_s[k:], accel_mps2=log.accel_mps2[k:], gyro_rps=log.gyro_rps[k:]
    )
    est = run(cut)
    assert est.counters["n_align_in_boost"] == 1, est.counters
    assert est.events.liftoff_s == pytest.approx(cut.imu_time_s[0], abs=0.05), est.events.liftoff_s
    assert est.events.apogee_m == pytest.approx(sim.truth.events["apogee_m"], rel=0.01), (
        est.events.apogee_m,
        sim.truth.events["apogee_m"],
    )
    assert len(est.events.burnout_s) == 1, est.events.burnout_s


def axial_only(log: SensorLog) -> SensorLog:
    """What a TeleMetrum export gives: x = the axial specific force in 0.49 m/s² steps, y = z = 0, no gyro."""
    accel = np.zeros_like(log.accel_mps2)
    accel[:, 0] = np.round(log.accel_mps2[:, 0] / QUANTUM_MPS2) * QUANTUM_MPS2
    return replace(log, accel_mps2=accel, gyro_rps=np.zeros_like(log.gyro_rps))


@pytest.mark.parametrize("preset", ["high-power", "two-stage"])
def test_a_quantised_axial_only_imu_gives_altitude_and_phases(preset: str) -> None:
    sim = short_pad_flight(preset)
    log = axial_only(sim.log)
    # the quantised sensor repeats values in boost: no "flat top" there (the old test fired hundreds of times)
    repeats = int(np.sum((np.diff(log.accel_mps2[:, 0]) == 0) & (np.abs(log.accel_mps2[1:, 0]) > 19.6)))
    assert repeats >= 5, f"the case needs repeated large readings, got {repeats}"
    est = run(log)
    assert est.counters["n_accel_clipped"] <= 1, est.counters
    assert not est.attitude_available, "no gyro: the estimate must say that attitude is unavailable"
    check_flight(sim, est)
    # the live estimator says the same, and gives the same events
    live = Estimator()
    for sample in log.samples():
        live.step(sample)
    assert not live.attitude_available
    assert live.events.apogee_m == pytest.approx(run(log, hindsight=False).events.apogee_m, abs=1e-6)


def test_a_mis_scaled_accelerometer_is_reset_to_the_barometer() -> None:
    sim = short_pad_flight("high-power")
    log = replace(sim.log, accel_mps2=sim.log.accel_mps2 * 1.1)  # a 10 % scale error
    est = run(log, hindsight=False)
    assert est.counters["n_baro_reset"] >= 1, est.counters
    check_flight(sim, est, rel=0.01)


def test_quantised_pad_noise_adapts_the_static_thresholds() -> None:
    """±1.5 m/s² of pad scatter (three AltOS steps) on a long pad: the static updates still run."""
    sim = simulate("model", seed=2, imu_rate_hz=100.0, pad_time_s=5.0, axis="+x")
    log = sim.log
    rng = np.random.default_rng(0)
    on_pad = log.imu_time_s < sim.truth.events["liftoff_s"] - 0.1
    accel = log.accel_mps2.copy()
    accel[on_pad, 0] += QUANTUM_MPS2 * rng.integers(-3, 4, size=int(on_pad.sum()))
    est = run(replace(log, accel_mps2=accel), hindsight=False)
    pad_windows = 5.0 / 0.1
    assert est.counters["n_static_fuse"] >= 0.5 * pad_windows, est.counters
    assert est.events.liftoff_s == pytest.approx(sim.truth.events["liftoff_s"], abs=0.05)
    assert est.events.apogee_m == pytest.approx(sim.truth.events["apogee_m"], rel=0.01)
