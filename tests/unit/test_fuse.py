"""estimator.eskf.fuse_gps / fuse_baro / fuse_static: one fuse step each (GIVEN / WHEN / THEN), and the
sequential scalar form against the textbook batch Kalman update (filterpy's procedure-form test)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from estimator.eskf.filter_state import filter_state_around
from estimator.eskf.fuse_baro import (
    altitude_above_pad_m,
    fuse_baro,
    isa_pad_temperature_k,
    mach_number,
    track_baro_scatter,
)
from estimator.eskf.fuse_gps import GPS_RESET, GPS_ROWS, GpsFix, derived_velocity, fuse_gps, fuse_gps_kernel
from estimator.eskf.fuse_static import fuse_static
from estimator.eskf.memory import DROGUE, new_memory
from estimator.eskf.params import FilterParams
from estimator.eskf.state_layout import BA, BB, DBA, DBB, DKB, DP, DTHETA, DV, NE, NX, POS, Q, V
from estimator.eskf.step import watch_canopy_descent
from estimator.math import quaternion as quat

G = 9.80665


def state(pos=(0.0, 0.0, -100.0), vel=(0.0, 0.0, -50.0)) -> tuple[np.ndarray, np.ndarray]:
    x = np.zeros(NX)
    x[Q] = quat.IDENTITY
    x[POS] = pos
    x[V] = vel
    P = np.diag(np.full(NE, 1e-4))
    P[DP, DP] = np.eye(3) * 4.0
    P[DV, DV] = np.eye(3) * 1.0
    P[DTHETA, DTHETA] = np.eye(3) * math.radians(1.0) ** 2
    P[DKB, DKB] = 0.0  # the barometer's scale error, not estimated before GPS heights come
    return x, P


def test_gps_fix_at_the_state_is_accepted_and_shrinks_the_covariance() -> None:
    # GIVEN a state with 2 m / 1 m/s uncertainty
    x, P = state()
    # WHEN a fix agrees exactly
    x1, P1, res = fuse_gps(x, P, x[POS], x[V], FilterParams(gps_delay_s=0.0))
    # THEN every component is accepted with zero innovation and the variances drop
    assert all(r.accepted for r in res), res
    assert all(abs(r.innovation) < 1e-12 for r in res)
    assert np.all(np.diag(P1)[DP] < np.diag(P)[DP]) and np.all(np.diag(P1)[DV] < np.diag(P)[DV])
    assert np.allclose(x1[POS], x[POS])


def test_gps_100_m_jump_is_rejected_by_the_gate() -> None:
    # GIVEN the same state, WHEN a fix 100 m north arrives
    x, P = state()
    x1, P1, res = fuse_gps(x, P, x[POS] + [100.0, 0.0, 0.0], x[V], FilterParams(gps_delay_s=0.0))
    # THEN horizontal position is rejected (test ratio > 1, N and E together), the state is untouched there
    assert not res[0].accepted and not res[1].accepted
    assert res[0].test_ratio > 1.0
    assert x1[POS][0] == pytest.approx(x[POS][0], abs=1e-9)
    # ... the velocity that agrees is still used; the height of a position outlier is not (next test)
    assert res[3].accepted and res[4].accepted and res[5].accepted
    assert not res[2].accepted


def test_gps_position_outlier_moves_neither_height_nor_vertical_speed_after_an_unaided_boost() -> None:
    """The real-world set's gentle seed 522: GPS lost lock in the boost; its first fix back was a
    position outlier (106 m N, 44 m E, 60 m up). The height's variance had grown with no aiding, so
    the 60 m passed the D gate alone; fused, it moved the height 60 m and, through the position–
    velocity covariance, the vertical speed by 21 m/s — for the rest of the coast (pointing at
    apogee 30°). An outlier in N/E is one in all three axes: its height is not fused."""
    # GIVEN a state after 4 s unaided: height 1σ 15 m, vertical speed 1σ 5 m/s, correlated 0.9
    x, P = state()
    P[DP, DP] = np.eye(3) * 15.0**2
    P[DV, DV] = np.eye(3) * 5.0**2
    P[DP.start + 2, DV.start + 2] = P[DV.start + 2, DP.start + 2] = 0.9 * 15.0 * 5.0
    # WHEN a fix 106 m N, 44 m E and 60 m up arrives with a velocity that agrees
    fix = x[POS] + [106.0, 44.0, -60.0]
    x1, _, res = fuse_gps(x, P, fix, x[V], FilterParams(gps_delay_s=0.0))
    # THEN the height's own test would pass (the premise) but it is not fused: height and vertical speed kept
    assert res[2].test_ratio <= 1.0 and not res[2].accepted, res[2]
    assert not res[0].accepted
    assert abs(x1[POS][2] - x[POS][2]) < 1.0, x1[POS][2] - x[POS][2]
    assert abs(x1[V][2] - x[V][2]) < 0.5, x1[V][2] - x[V][2]


def test_gps_sequential_scalar_update_equals_the_batch_kalman_update() -> None:
    # GIVEN a correlated covariance and a fix that disagrees by a few σ
    rng = np.random.default_rng(7)
    a = rng.standard_normal((NE, NE)) * 0.3
    x, P = state()
    P = P + a @ a.T * 0.05
    z_p = x[POS] + [1.5, -2.0, 3.0]
    z_v = x[V] + [0.3, 0.2, -0.4]
    params = FilterParams(gps_delay_s=0.0, gps_gate_sigma=100.0)
    # WHEN fused by the filter (sequential scalars)
    x1, P1, _ = fuse_gps(x, P, z_p, z_v, params, sigma_h_m=1.0, sigma_v_m=2.0, sigma_vel_mps=0.5)
    # THEN it equals K = P Hᵀ (H P Hᵀ + R)⁻¹ on the stacked 6-vector
    H = np.zeros((6, NE))
    H[0:3, DP] = np.eye(3)
    H[3:6, DV] = np.eye(3)
    R = np.diag([1.0, 1.0, 4.0, 0.25, 0.25, 0.25])
    y = np.concatenate([z_p - x[POS], z_v - x[V]])
    S = H @ P @ H.T + R
    K = P @ H.T @ np.linalg.inv(S)
    dx = K @ y
    P_batch = (np.eye(NE) - K @ H) @ P
    assert np.allclose(x1[POS], x[POS] + dx[DP], atol=1e-9)
    assert np.allclose(x1[V], x[V] + dx[DV], atol=1e-9)
    assert np.allclose(P1, P_batch, atol=1e-9)


def test_isa_altitude_inverts_the_standard_atmosphere() -> None:
    # GIVEN the ISA pressure at h above a pad at 1400 m (independent: p = p0 (1 − L h / T0)^(g M / R L))
    t0, lapse, p_sl = 288.15, 0.0065, 101325.0
    exponent = G * 0.0289644 / (8.31446 * lapse)

    def p_at(h: float) -> float:
        return p_sl * (1 - lapse * h / t0) ** exponent

    p_pad = p_at(1400.0)
    t_pad = isa_pad_temperature_k(p_pad)
    # WHEN converting back
    for h_rel in (0.0, 100.0, 1000.0, 3000.0):
        got = altitude_above_pad_m(p_at(1400.0 + h_rel), p_pad, t_pad)
        # THEN within 0.5 m over 3 km (the two exponents' rounding)
        assert got == pytest.approx(h_rel, abs=0.5), (h_rel, got)
    assert t_pad == pytest.approx(288.15 - 0.0065 * 1400.0, abs=0.05)


def test_baro_fuses_toward_the_reading_and_is_gated_at_speed() -> None:
    # GIVEN a rocket at 100 m, slow
    x, P = state(vel=(0.0, 0.0, -10.0))
    # WHEN the barometer reads 103 m
    x1, P1, res = fuse_baro(x, P, 103.0, FilterParams())
    # THEN the altitude moves up and the bias takes some of it
    assert res.accepted and res.innovation == pytest.approx(3.0)
    assert -x1[POS][2] > 100.0 and x1[BB] > 0.0
    # WHEN fast (transonic), THEN it is not fused at all
    x_fast, P_fast = state(vel=(0.0, 0.0, -300.0))
    x2, _, res2 = fuse_baro(x_fast, P_fast, 103.0, FilterParams())
    assert not res2.accepted and math.isnan(res2.test_ratio)
    assert np.array_equal(x2, x_fast)


def test_baro_under_a_parachute_takes_its_descent_sigma() -> None:
    # GIVEN a descent at 100 m whose barometer reads 8 m high (a tumbling rocket's static port)
    x, P = state(vel=(0.0, 0.0, 25.0))
    P[DP, DP] = np.eye(3) * 0.5**2
    # (12 m high: the ascent's 1σ at 25 m/s, 1 m and 1.6 m of dynamic pressure, gives 2 m)
    # WHEN fused with the ascent's 1σ, THEN 12 m is outside the 5σ gate: rejected
    _, _, res_up = fuse_baro(x, P, 112.0, FilterParams())
    assert not res_up.accepted and res_up.test_ratio > 1.0
    # WHEN fused as a descent reading (baro_sigma_descent_m = 5 m), THEN accepted, with a small gain
    x_d, _, res_d = fuse_baro(x, P, 112.0, FilterParams(), descending=True)
    assert res_d.accepted
    # S = σ_pd² + σ² + σ_b² + h² σ_k² (the scale error's share grows with the height)
    s_expected = 0.5**2 + 5.0**2 + P[DBB, DBB] + 100.0**2 * P[DKB, DKB]
    assert res_d.innovation_var == pytest.approx(s_expected, rel=1e-6)
    assert 100.0 < -x_d[POS][2] < 100.5


def test_baro_gate_is_the_estimated_mach_number_at_the_estimated_height() -> None:
    # GIVEN 115 m/s going up (Mach 0.338 at a standard pad, 0.368 at 3 km on a day 25 K cold)
    vel = (0.0, 0.0, -115.0)
    x_low, P_low = state(pos=(0.0, 0.0, -10.0), vel=vel)
    x_high, P_high = state(pos=(0.0, 0.0, -3000.0), vel=vel)
    # WHEN read at a standard pad's 10 m, THEN below Mach 0.35: fused
    _, _, low = fuse_baro(x_low, P_low, 10.0, FilterParams())
    assert low.accepted
    # WHEN read at 3 km above a pad at 263.15 K (the sound speed 313 m/s there), THEN gated
    _, _, high = fuse_baro(x_high, P_high, 3000.0, FilterParams(), t_pad_k=263.15)
    assert not high.accepted and math.isnan(high.test_ratio)
    # … and the Mach number itself against a = √(γ R T) of the air there
    a = math.sqrt(1.4 * 287.05287 * (263.15 - 0.0065 * 3000.0))
    assert mach_number(115.0, 263.15, 3000.0) == pytest.approx(115.0 / a, rel=1e-12)
    assert mach_number(340.294, 288.15, 0.0) == pytest.approx(1.0, abs=1e-4)


def test_baro_sigma_grows_with_the_dynamic_pressure_going_up() -> None:
    # GIVEN a rocket going up at 100 m/s, its barometer reading 12 m high (transonic-port direction)
    x, P = state(vel=(0.0, 0.0, -100.0))
    _, _, res = fuse_baro(x, P, 112.0, FilterParams())
    # THEN the reading's variance holds c·q/(ρg) = c·v²/2g of static-port error beside the 1 m noise
    q_over_rho = 0.5 * 100.0**2
    port_m = 0.05 * q_over_rho / 9.80665
    assert res.innovation_var == pytest.approx(P[DP, DP][2, 2] + P[DBB, DBB] + 1.0 + port_m**2, rel=1e-9)
    # … so 12 m high at 100 m/s is accepted, with a small gain
    assert res.accepted
    # WHEN slow (5 m/s), THEN the 1σ is the barometer's own: 12 m high is rejected at 5σ
    x_slow, P_slow = state(vel=(0.0, 0.0, -5.0))
    _, _, slow = fuse_baro(x_slow, P_slow, 112.0, FilterParams())
    assert not slow.accepted


def test_baro_scatter_is_the_readings_own_noise_about_their_trend() -> None:
    # GIVEN a descent at 25 m/s read at 100 Hz with white noise of 3 m (independent of any filter)
    rng = np.random.default_rng(7)
    t = np.arange(0.0, 30.0, 0.01)
    h = 3000.0 - 25.0 * t + rng.normal(0.0, 3.0, len(t))
    track = np.full(4, np.nan)
    got = [track_baro_scatter(track, ti, hi, 0.5) for ti, hi in zip(t, h, strict=True)]
    # THEN after a few seconds the scatter is the noise (the α-β residual adds ~10 %), not the descent
    assert np.median(got[1000:]) == pytest.approx(3.0, rel=0.2), np.median(got[1000:])
    # GIVEN the same descent without noise but swinging ±10 m at 1 Hz (a static port under a canopy)
    track = np.full(4, np.nan)
    swing = [
        track_baro_scatter(track, ti, 3000.0 - 25.0 * ti + 10.0 * math.sin(2 * math.pi * ti), 0.5) for ti in t
    ]
    # THEN the swing shows as scatter of metres
    assert np.median(swing[1000:]) > 3.0, np.median(swing[1000:])


def _gps_reset(baro_fused_ago_s: float) -> np.ndarray:
    """One fix after 5 s of rejected ones, 300 m north and 3 km below the state (a converging receiver)."""
    x, P = state(pos=(0.0, 0.0, -4000.0), vel=(0.0, 0.0, 40.0))
    mem = new_memory()
    mem[0]["yaw_known"] = 1
    mem[0]["gps_last_accept_t"] = 5.0
    mem[0]["baro_fused_t"] = 10.0 - baro_fused_ago_s
    res = np.zeros((GPS_ROWS, 4))
    filt = filter_state_around(x, P, FilterParams(gps_delay_s=0.0))._replace(x=x, P=P, mem=mem)
    fix = GpsFix(
        np.array([300.0, 0.0, -1000.0]),
        np.full(3, np.nan),
        1.5,
        3.0,
        0.3,
        False,
        np.full(2, np.nan),
        math.nan,
        0.0,
    )
    code = fuse_gps_kernel(filt, 10.0, fix, res)
    assert code == GPS_RESET
    return x


def test_gps_reset_leaves_the_height_to_a_working_barometer() -> None:
    # WHEN the barometer was fused 0.1 s ago, THEN the reset moves north/east only
    x = _gps_reset(0.1)
    assert x[POS][0] == pytest.approx(300.0) and x[POS][2] == pytest.approx(-4000.0)
    # WHEN no baro reading was fused for longer than the GPS timeout, THEN the height is reset too
    x = _gps_reset(math.inf)
    assert x[POS][2] == pytest.approx(-1000.0)


def test_canopy_watch_turns_the_accelerometer_off_only_on_a_persistent_baro_bias() -> None:
    rng = np.random.default_rng(3)
    prm = FilterParams().to_record()
    s = 5.0**2 + 1.0  # the nominal descent σ² plus the state's height variance
    # GIVEN 30 s of baro innovations at 40 Hz under the drogue: pure noise of 2.5 σ (a swinging port)
    mem = new_memory()
    mem[0]["phase"] = DROGUE
    for k in range(1200):
        watch_canopy_descent(mem, prm, 30.0 + k / 40.0, rng.normal(0.0, 2.5 * math.sqrt(s)), s)
    # THEN the accelerometer stays in use
    assert mem[0]["canopy_cv"] == 0, mem[0]["canopy_baro_z"]
    # GIVEN the same noise on a 25 m (4.9 σ) bias: the inertial descent runs away from the barometer
    mem = new_memory()
    mem[0]["phase"] = DROGUE
    for k in range(1200):
        watch_canopy_descent(mem, prm, 30.0 + k / 40.0, 25.0 + rng.normal(0.0, 2.5 * math.sqrt(s)), s)
    # THEN it is latched: the descent goes on at constant velocity, carried by the barometer
    assert mem[0]["canopy_cv"] == 1


def test_gravity_update_levels_a_tilted_pad_estimate() -> None:
    # GIVEN the estimate tilted 2° about north while the rocket truly stands level
    x, P = state(pos=(0.0, 0.0, 0.0), vel=(0.0, 0.0, 0.0))
    P[DTHETA, DTHETA] = np.eye(3) * math.radians(3.0) ** 2
    P[DBA, DBA] = np.eye(3) * 0.01**2
    x[Q] = quat.exp([math.radians(2.0), 0.0, 0.0])
    f_true_b = np.array([0.0, 0.0, -G])  # level, body z down: reads −g along z
    # WHEN a few static windows are fused
    for _ in range(20):
        x, P, res = fuse_static(x, P, f_true_b, np.zeros(3), FilterParams(), g0=G)
    # THEN the tilt is gone (to the accelerometer-bias level) and velocity stays zero
    tilt = math.degrees(quat.angle_between(x[Q], quat.IDENTITY))
    assert tilt < 0.1, tilt
    assert np.abs(x[V]).max() < 1e-6
    assert all(r.accepted for r in res[:9])
    assert np.abs(x[BA]).max() < 0.05


def test_derived_velocity_is_the_mean_over_the_interval_with_its_honest_sigma() -> None:
    # two fixes 2 s apart, 1.5 m σ each: v = Δp/Δt, σ_v = √2·1.5/2, valid 1 s before the second
    vn, ve, sigma, age = derived_velocity(10.0, 0.0, 0.0, 12.0, 30.0, -40.0, 1.5)
    assert (vn, ve) == pytest.approx((15.0, -20.0)), (vn, ve)
    assert sigma == pytest.approx(math.sqrt(2.0) * 1.5 / 2.0) and age == pytest.approx(1.0)
    assert all(math.isnan(v) for v in derived_velocity(12.0, 0.0, 0.0, 12.0, 1.0, 1.0, 1.5))


def test_2d_fix_without_velocity_turns_an_unknown_heading_then_fuses_position() -> None:
    # GIVEN an inertial solution flying north-east at 50 m/s whose heading is 90° wrong (truth: south-east)
    x, P = state(pos=(100.0, 100.0, -500.0), vel=(50.0, 50.0, -50.0))
    truth_pos = np.array([-100.0, 100.0, -500.0])  # the position turned by −90° about down
    truth_v_ne = np.array([-50.0, 50.0])
    # WHEN a 2-D fix arrives with only a velocity derived from the previous fix (no receiver velocity)
    no_vel = np.full(3, np.nan)
    x1, P1, res = fuse_gps(
        x,
        P,
        truth_pos,
        no_vel,
        FilterParams(gps_delay_s=0.0),
        heading_known=False,
        horizontal_only=True,
        vel_derived_ne_mps=truth_v_ne,
        sigma_vel_derived_mps=2.0,
    )
    # THEN the heading reset turns the solution onto the fix and position and velocity are fused
    assert res[0].accepted and res[1].accepted and res[3].accepted and res[4].accepted, res
    assert np.hypot(*(x1[POS][:2] - truth_pos[:2])) < 1.0, (x1[POS], truth_pos)
    assert np.allclose(x1[V][:2], truth_v_ne, atol=0.5), x1[V]
    assert not res[2].accepted and not res[5].accepted  # no altitude, no vertical velocity
    # AND without any velocity the fix waits for the heading (nothing fused)
    x2, _, res2 = fuse_gps(
        x, P, truth_pos, no_vel, FilterParams(gps_delay_s=0.0), heading_known=False, horizontal_only=True
    )
    assert not any(r.accepted for r in res2) and np.array_equal(x2, x)
