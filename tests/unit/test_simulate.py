"""The flight simulator against physics it must obey: closed-form flights, kinematic consistency
of the truth, sensor statistics matching their settings, presets' headline numbers."""

from __future__ import annotations

import functools
import json
import math
from pathlib import Path

import numpy as np

from estimator import quaternion as quat
from replay.rocket_config import (
    LaunchConfig,
    RecoveryConfig,
    RocketBody,
    RocketConfig,
    StageConfig,
    WindConfig,
)
from replay.simulate import (
    TRUTH_COLUMNS,
    SimulatedFlight,
    read_truth_csv,
    simulate,
    write_events_json,
    write_truth_csv,
)

G0 = 9.80665


@functools.cache
def flight(
    preset: str, *, rate: float = 50.0, axis: str = "+x", seed: int = 0, pad: float = 5.0
) -> SimulatedFlight:
    return simulate(preset, seed=seed, imu_rate_hz=rate, axis=axis, pad_time_s=pad)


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
    sim = flight("high-power")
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
    sim = flight("high-power", rate=400.0, pad=1.0)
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
    sim = flight("high-power")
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
    a = simulate("model", seed=7, imu_rate_hz=50.0, pad_time_s=2.0)
    b = simulate("model", seed=7, imu_rate_hz=50.0, pad_time_s=2.0)
    c = simulate("model", seed=8, imu_rate_hz=50.0, pad_time_s=2.0)
    np.testing.assert_array_equal(a.log.accel_mps2, b.log.accel_mps2)
    np.testing.assert_array_equal(a.log.gps_lat_deg, b.log.gps_lat_deg)
    np.testing.assert_array_equal(a.truth.pos_ned_m, b.truth.pos_ned_m)
    assert not np.array_equal(a.log.gyro_rps, c.log.gyro_rps)
    assert not np.array_equal(a.truth.pos_ned_m, c.truth.pos_ned_m)  # gusts differ too
