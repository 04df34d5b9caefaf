"""estimator.eskf.fuse_gps with no heading: the decoupled, GPS-driven horizontal channel and the resets.

GIVEN / WHEN / THEN, one behaviour each: the decoupled update moves the horizontal track and nothing
else (the coupled update of the same fix turns the attitude: the coupling the decoupling removes is
real), the white-acceleration inflation is the integral of its continuous model and is taken back
when the fix is rejected, when the decoupling starts, and the reset after a run of horizontally
rejected fixes that the vertical alone kept away (TARS Intrepid III).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from estimator.eskf.filter_state import filter_state_around
from estimator.eskf.fuse_gps import (
    GPS_DECOUPLE_AFTER_LIFTOFF_S,
    GPS_DECOUPLED_ACCEL_NOISE_MPS2_RTHZ,
    GPS_FUSED,
    GPS_NO_HEADING,
    GPS_REJECTED,
    GPS_RESET,
    GPS_ROWS,
    YAW_DECOUPLED,
    GpsFix,
    add_white_acceleration,
    decouple_horizontal,
    fuse_gps,
    fuse_gps_kernel,
    heading_unavailable,
)
from estimator.eskf.memory import APOGEE, BOOST, COAST, DROGUE, PAD, new_memory
from estimator.eskf.params import FilterParams
from estimator.eskf.state_layout import BA, BG, DP, DTHETA, DV, NE, NX, POS, Q, V
from estimator.math import quaternion as quat

HORIZONTAL = [DP.start, DP.start + 1, DV.start, DV.start + 1]


def correlated_state(seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """A flying state whose covariance couples the horizontal velocity with the attitude and the biases
    (what the prediction builds: δv̇ = −[R f]× δθ − R δb_a)."""
    x = np.zeros(NX)
    x[Q] = quat.exp(np.array([0.0, math.radians(10.0), 0.0]))
    x[POS] = (300.0, -500.0, -2000.0)
    x[V] = (10.0, -15.0, 30.0)
    x[BG] = (1e-3, -2e-3, 5e-4)
    x[BA] = (0.05, -0.02, 0.01)
    rng = np.random.default_rng(seed)
    a = rng.standard_normal((NE, NE))
    P = a @ a.T * 0.02 + np.eye(NE) * 1e-3
    P[DP, DP] += np.eye(3) * 9.0
    P[DV, DV] += np.eye(3) * 4.0
    return x, P


def test_decoupled_fix_moves_the_track_and_nothing_else() -> None:
    # GIVEN a correlated state and a fix 12 m north and 2 m/s east of it
    x, P = correlated_state()
    z_p = x[POS] + [12.0, 0.0, 40.0]  # and a height 40 m off that must not be used
    z_v = x[V] + [0.0, 2.0, 5.0]
    params = FilterParams(gps_delay_s=0.0)
    # WHEN fused with the yaw decoupled
    x1, P1, res = fuse_gps(x, P, z_p, z_v, params, heading_known=False, decoupled=True)
    # THEN the N/E position and velocity are fused and move toward the fix
    assert all(res[k].accepted for k in (0, 1, 3, 4)), res
    assert 6.0 < x1[POS][0] - x[POS][0] <= 12.0 and 1.0 < x1[V][1] - x[V][1] <= 2.0, (x1[POS], x1[V])
    # AND nothing else moved: the attitude, the biases, the height and the vertical velocity
    assert not res[2].accepted and not res[5].accepted
    assert np.array_equal(x1[Q], x[Q]) and np.array_equal(x1[BG], x[BG]) and np.array_equal(x1[BA], x[BA])
    assert x1[POS][2] == x[POS][2] and x1[V][2] == x[V][2]
    others = [i for i in range(NE) if i not in HORIZONTAL]
    assert np.array_equal(P1[np.ix_(others, others)], P[np.ix_(others, others)])
    assert np.all(P1[np.ix_(HORIZONTAL, others)] == 0.0)
    # AND the same fix with the heading taken as known turns the attitude through those covariances
    x2, _, _ = fuse_gps(x, P, z_p, z_v, params)
    turned = math.degrees(quat.angle_between(x2[Q][None], x[Q][None])[0])
    assert turned > 0.5, turned


def test_decoupling_leaves_a_positive_semidefinite_covariance() -> None:
    # GIVEN a strongly correlated covariance, WHEN the horizontal block is decoupled
    _, P = correlated_state(seed=11)
    P2 = P.copy()
    decouple_horizontal(P2)
    # THEN it is symmetric, positive semi-definite and keeps every diagonal term
    assert np.array_equal(P2, P2.T)
    assert np.linalg.eigvalsh(P2).min() > -1e-12
    assert np.array_equal(np.diag(P2), np.diag(P))


def test_white_acceleration_inflation_is_the_integral_of_the_continuous_model() -> None:
    # GIVEN q and Δt, WHEN the horizontal block is inflated
    q, dt = 3.7, 1.3
    P = np.zeros((NE, NE))
    add_white_acceleration(P, dt, q)
    # THEN per axis it equals ∫₀^Δt Φ(s) G q Gᵀ Φ(s)ᵀ ds, Φ = [[1, s], [0, 1]], G = (0, 1)ᵀ (midpoint sum)
    n = 20000
    s = (np.arange(n) + 0.5) * dt / n
    g = np.stack([s, np.ones(n)], axis=1)  # Φ(s) G
    expected = q * np.einsum("ni,nj->ij", g, g) * dt / n
    for a in range(2):
        ip, iv = DP.start + a, DV.start + a
        block = P[np.ix_([ip, iv], [ip, iv])]
        assert block == pytest.approx(expected, rel=1e-6)
    assert np.count_nonzero(P) == 8  # N and E only
    # AND a negative q takes it back exactly
    add_white_acceleration(P, dt, -q)
    assert np.allclose(P, 0.0, atol=1e-15)


def _kernel(x, P, mem, t, pos, vel, params: FilterParams | None = None) -> tuple[int, np.ndarray]:
    res = np.zeros((GPS_ROWS, 4))
    # the kernel works on the test's own x, P and memory, in place
    state = filter_state_around(x, P, params or FilterParams(gps_delay_s=0.0))._replace(x=x, P=P, mem=mem)
    fix = GpsFix(
        np.asarray(pos, float),
        np.asarray(vel, float),
        1.5,
        3.0,
        0.3,
        False,
        np.full(2, np.nan),
        math.nan,
        0.0,
    )
    code = fuse_gps_kernel(state, t, fix, res)
    return code, res


def test_decoupled_inflation_is_taken_back_when_the_fix_is_rejected() -> None:
    # GIVEN a decoupled filter whose last accepted fix was 2 s ago
    x, P = correlated_state()
    mem = new_memory()
    mem[0]["phase"] = DROGUE
    mem[0]["yaw_aligned"] = YAW_DECOUPLED
    mem[0]["gps_last_accept_t"] = 10.0
    # WHEN a fix 1 km away arrives at t = 12 s
    P_before = P.copy()
    code, _ = _kernel(x, P, mem, 12.0, x[POS] + [1000.0, 0.0, 0.0], np.full(3, np.nan))
    # THEN it is rejected and P is the decoupled P of before, without the 2 s of inflation
    assert code == GPS_REJECTED
    decouple_horizontal(P_before)
    assert np.allclose(P, P_before, rtol=0, atol=1e-12)
    # AND a fix that agrees at t = 13 s is fused against P + Q(3 s): its variance before the update
    code, res = _kernel(x, P, mem, 13.0, x[POS], np.full(3, np.nan))
    assert code == GPS_FUSED
    q = GPS_DECOUPLED_ACCEL_NOISE_MPS2_RTHZ**2
    s_expected = P_before[DP.start, DP.start] + q * 3.0**3 / 3.0 + 1.5**2
    assert res[0, 1] == pytest.approx(s_expected, rel=1e-9)


@pytest.mark.parametrize(
    ("phase", "gyro_moved", "since_liftoff_s", "expected"),
    [
        (PAD, 0, math.nan, False),  # on the pad nothing is decided
        (BOOST, 0, 1.0, True),  # no gyro: no attitude, no heading ever
        (COAST, 1, 5.0, False),  # a gyro, climbing: the heading reset may still come
        (COAST, 1, GPS_DECOUPLE_AFTER_LIFTOFF_S + 1.0, True),  # ... but not forever
        (APOGEE, 1, 8.0, True),  # past apogee: no inertial solution from rest any more
    ],
)
def test_when_the_heading_is_given_up(
    phase: int, gyro_moved: int, since_liftoff_s: float, expected: bool
) -> None:
    mem = new_memory()
    mem[0]["phase"] = phase
    mem[0]["gyro_moved"] = gyro_moved
    mem[0]["liftoff_s"] = 100.0
    assert heading_unavailable(mem, 100.0 + since_liftoff_s) is expected


def test_first_decoupled_fix_resets_the_horizontal_and_keeps_waiting_before() -> None:
    # GIVEN a climbing rocket with a gyro, no azimuth and no heading reset yet, 600 m off horizontally
    x, P = correlated_state()
    mem = new_memory()
    mem[0]["phase"] = COAST
    mem[0]["gyro_moved"] = 1
    mem[0]["liftoff_s"] = 0.0
    fix = x[POS] + [400.0, -450.0, 0.0]
    # WHEN a fix comes in the climb, THEN it waits for the heading (nothing changes)
    x0, P0 = x.copy(), P.copy()
    code, _ = _kernel(x, P, mem, 10.0, fix, np.full(3, np.nan))
    assert code == GPS_NO_HEADING and np.array_equal(x, x0) and np.array_equal(P, P0)
    # WHEN the next comes past apogee, THEN the horizontal position is reset to it, the yaw decoupled
    mem[0]["phase"] = APOGEE
    code, _ = _kernel(x, P, mem, 11.0, fix, np.full(3, np.nan))
    assert code == GPS_RESET and mem[0]["yaw_aligned"] == YAW_DECOUPLED
    assert x[POS][:2] == pytest.approx(fix[:2]) and x[POS][2] == x0[POS][2]
    assert np.array_equal(x[Q], x0[Q])
    assert P[DV.start, DV.start] >= 10.0**2  # no velocity in the fix: the velocity is left loose
    assert np.all(P[np.ix_(HORIZONTAL, [i for i in range(NE) if i not in HORIZONTAL])] == 0.0)


def test_horizontal_rejected_for_the_timeout_is_reset_even_when_the_height_passes() -> None:
    # GIVEN a filter with the heading known whose horizontal position has run 300 m away from GPS
    # while its height agrees (TARS Intrepid III: the D fusions kept the reset away for 60 s)
    x, P = correlated_state()
    P[DTHETA, DTHETA] = np.eye(3) * 1e-4
    mem = new_memory()
    mem[0]["phase"] = DROGUE
    mem[0]["yaw_known"] = 1
    mem[0]["gps_last_accept_t"] = 0.0
    fix = x[POS] + [300.0, 0.0, 0.0]
    codes = []
    for t in np.arange(1.0, 7.0, 1.0):
        fix_now = fix.copy()
        fix_now[2] = x[POS][2]  # the height agrees every time
        code, res = _kernel(x, P, mem, float(t), fix_now, np.full(3, np.nan))
        codes.append(code)
        if code == GPS_RESET:
            break
    # THEN nothing is fused while N/E fail the gate (the height of a fix whose N/E fail is not fused:
    # fuse_gps._fuse_groups), and after the timeout (4 s) N/E are reset to GPS
    assert codes[:4] == [GPS_REJECTED] * 4, codes
    assert codes[-1] == GPS_RESET, codes
    assert x[POS][:2] == pytest.approx(fix[:2], abs=1e-6)
