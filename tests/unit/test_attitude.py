"""Attitude propagation against closed-form rotations built with scipy (independent of our code)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from estimator.math import quaternion as quat
from estimator.math.attitude import (
    coning_rotation_vector,
    cubic_rotation_vectors,
    integrate_gyro,
    omega_matrix,
    propagate_cubic,
    propagate_exact,
    propagate_first_order,
)
from estimator.math.euler import tilt_deg

ROLL_RPS = np.radians(1000.0)
PITCH_RPS = np.radians(10.0)
PITCH0_RAD = np.radians(80.0)
ROCKET_AXIS_B = np.array([1.0, 0.0, 0.0])

rates = arrays(np.float64, 3, elements=st.floats(-20.0, 20.0, allow_nan=False))
quats = (
    arrays(np.float64, 4, elements=st.floats(-1.0, 1.0, allow_nan=False))
    .filter(lambda q: np.linalg.norm(q) > 0.1)
    .map(quat.normalize)
)


def spin_truth(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A body rolling about its own x at 1000 °/s while that axis pitches at 10 °/s about NED east.

    R_nb(t) = R_y(θ0 + ω_y t) · R_x(p t), built by scipy. Its body rate, from Rᵀ Ṙ:
    ω_b = p e_x + ω_y R_x(p t)ᵀ e_y = (p, ω_y cos pt, −ω_y sin pt).
    """
    zeros = np.zeros_like(t)
    pitch = Rotation.from_rotvec(np.column_stack([zeros, PITCH0_RAD + PITCH_RPS * t, zeros]))
    roll = Rotation.from_rotvec(np.column_stack([ROLL_RPS * t, zeros, zeros]))
    q_true = (pitch * roll).as_quat(scalar_first=True)
    gyro = np.column_stack(
        [np.full_like(t, ROLL_RPS), PITCH_RPS * np.cos(ROLL_RPS * t), -PITCH_RPS * np.sin(ROLL_RPS * t)]
    )
    return q_true, gyro


def errors_deg(q_est: np.ndarray, q_true: np.ndarray) -> tuple[float, float]:
    """Max attitude error and max tilt (pointing) error, degrees."""
    att = np.degrees(quat.angle_between(q_est, q_true)).max()
    tilt = np.abs(tilt_deg(q_est, ROCKET_AXIS_B) - tilt_deg(q_true, ROCKET_AXIS_B)).max()
    return float(att), float(tilt)


def test_spin_truth_rates_match_finite_differences() -> None:
    t = np.array([0.3, 7.77])
    h = 1e-6
    q_minus, _ = spin_truth(t - h)
    q_plus, gyro = spin_truth(t + h)
    # Body rate of q(t): 2 q* ⊗ q̇, central difference.
    rate = quat.log(quat.multiply(quat.conjugate(q_minus), q_plus)) / (2 * h)
    np.testing.assert_allclose(rate, gyro, atol=1e-5)


def test_spin_first_order_error_is_large_and_accurate_update_is_small() -> None:
    """1000 °/s roll + 10 °/s pitch, perfect gyro at 100 Hz for 20 s."""
    t = np.arange(0.0, 20.0 + 1e-9, 0.01)
    q_true, gyro = spin_truth(t)
    results = {
        m: errors_deg(integrate_gyro(q_true[0], t, gyro, m), q_true) for m in ("seed", "midpoint", "exact")
    }
    results["coning"] = errors_deg(integrate_gyro(q_true[0], t, gyro, "coning"), q_true)
    print("\nspin 1000 °/s + 10 °/s pitch, 100 Hz, 20 s: (max attitude error °, max tilt error °)")
    for name, (att, tilt) in results.items():
        print(f"  {name:9s} {att:9.4f} {tilt:9.4f}")
    seed_att, seed_tilt = results["seed"]
    assert seed_att > 10.0, f"seed A = I + Δt/2 Ω: expected a visible first-order error, got {seed_att:.3f}°"
    assert seed_tilt > 1.0, f"seed tilt error {seed_tilt:.3f}°"
    exact_att, exact_tilt = results["exact"]
    assert exact_att < 0.2, f"accurate update: attitude error {exact_att:.4f}° (allowed < 0.2°)"
    assert exact_tilt < 0.2, f"accurate update: tilt error {exact_tilt:.4f}° (allowed < 0.2°)"
    # The mid-point exponential is exact for constant rates but second order under coning.
    assert results["coning"][0] < results["midpoint"][0] < seed_att


def test_accurate_update_with_jittered_sample_times() -> None:
    rng = np.random.default_rng(7)
    t = np.cumsum(np.r_[0.0, 0.01 + rng.uniform(-0.002, 0.002, 1999)])
    q_true, gyro = spin_truth(t)
    att, tilt = errors_deg(integrate_gyro(q_true[0], t, gyro, "exact"), q_true)
    assert att < 0.2 and tilt < 0.2, f"jittered 100 Hz: attitude {att:.4f}°, tilt {tilt:.4f}°"


def test_live_cubic_update_equals_the_batch_one() -> None:
    t = np.arange(0.0, 1.0, 0.01)
    q_true, gyro = spin_truth(t)
    batch = integrate_gyro(q_true[0], t, gyro, "exact")
    q = q_true[0]
    for k in range(1, len(t)):
        lo = max(0, k - 3)
        q = propagate_cubic(q, t[lo : k + 1], gyro[lo : k + 1])
        assert float(quat.angle_between(q, batch[k])) < 1e-9, k


@given(quats, rates, st.floats(1e-4, 0.05))
@settings(deadline=None)
def test_omega_matrix_is_right_multiplication_by_the_rate(q: np.ndarray, w: np.ndarray, dt: float) -> None:
    np.testing.assert_allclose(omega_matrix(w) @ q, quat.multiply(q, np.r_[0.0, w]), atol=1e-12)
    # q̇ = ½ Ω q is the derivative of q ⊗ Exp(ω t) at t = 0 (scipy builds the rotation).
    h = 1e-6
    plus = quat.multiply(q, Rotation.from_rotvec(w * h).as_quat(scalar_first=True))
    minus = quat.multiply(q, Rotation.from_rotvec(-w * h).as_quat(scalar_first=True))
    np.testing.assert_allclose((plus - minus) / (2 * h), 0.5 * omega_matrix(w) @ q, atol=1e-6)


@given(quats, rates, st.floats(1e-4, 0.05))
@settings(deadline=None)
def test_seed_step_turns_by_twice_atan_of_half_the_angle(q: np.ndarray, w: np.ndarray, dt: float) -> None:
    # Closed form of normalise(I + Δt/2 Ω): about ω̂ by 2·atan(|ω|Δt/2), not |ω|Δt.
    angle = np.linalg.norm(w) * dt
    got = propagate_first_order(q, w, dt)
    if angle < 1e-12:
        np.testing.assert_allclose(got, q, atol=1e-12)
        return
    expected_rotvec = w / np.linalg.norm(w) * 2 * np.arctan(angle / 2)
    expected = quat.multiply(q, Rotation.from_rotvec(expected_rotvec).as_quat(scalar_first=True))
    assert float(quat.angle_between(got, expected)) < 1e-9


@given(quats, rates, st.floats(1e-4, 0.1))
@settings(max_examples=50, deadline=None)
def test_constant_rate_is_exact_for_every_accurate_method(q: np.ndarray, w: np.ndarray, dt: float) -> None:
    # (a rate turning more than 180° in one interval is aliased, and refused: another test)
    assume(float(np.linalg.norm(w)) * dt < 0.99 * np.pi)
    expected = quat.multiply(q, Rotation.from_rotvec(w * dt).as_quat(scalar_first=True))
    assert float(quat.angle_between(propagate_exact(q, w, w, dt), expected)) < 1e-9
    assert float(quat.angle_between(propagate_exact(q, w, w, dt, coning=True), expected)) < 1e-9
    t = np.arange(6) * dt
    series = integrate_gyro(q, t, np.tile(w, (6, 1)), "exact")
    truth = quat.multiply(q, Rotation.from_rotvec(np.outer(t, w)).as_quat(scalar_first=True))
    assert float(quat.angle_between(series, truth).max()) < 1e-9


def test_batch_methods_equal_their_single_step_functions() -> None:
    rng = np.random.default_rng(2)
    t = np.cumsum(np.r_[0.0, rng.uniform(0.002, 0.004, 300)])
    gyro = rng.normal(scale=3.0, size=(len(t), 3))
    q0 = quat.normalize(rng.normal(size=4))
    seed = integrate_gyro(q0, t, gyro, "seed")
    mid = integrate_gyro(q0, t, gyro, "midpoint")
    con = integrate_gyro(q0, t, gyro, "coning")
    q_seed = q_mid = q_con = q0
    for k in range(1, len(t)):
        dt = t[k] - t[k - 1]
        q_seed = propagate_first_order(q_seed, gyro[k], dt)
        q_mid = propagate_exact(q_mid, gyro[k - 1], gyro[k], dt)
        q_con = propagate_exact(q_con, gyro[k - 1], gyro[k], dt, coning=True)
        assert float(quat.angle_between(q_seed, seed[k])) < 1e-9
        assert float(quat.angle_between(q_mid, mid[k])) < 1e-9
        assert float(quat.angle_between(q_con, con[k])) < 1e-9
    np.testing.assert_allclose(np.linalg.norm(seed, axis=-1), 1.0, atol=1e-12)


def _ode_rotation_vector(w0: np.ndarray, w1: np.ndarray, dt: float) -> np.ndarray:
    """Truth: q̇ = ½ q ⊗ (0, ω(t)) with ω linear from w0 to w1, solved by scipy at tight tolerance."""

    def rhs(t: float, q: np.ndarray) -> np.ndarray:
        w = w0 + (w1 - w0) * t / dt
        return 0.5 * quat.multiply(q, np.r_[0.0, w])

    sol = solve_ivp(rhs, (0.0, dt), quat.IDENTITY, method="DOP853", rtol=1e-13, atol=1e-14)
    return Rotation.from_quat(sol.y[:, -1], scalar_first=True).as_rotvec()


def test_linear_rate_increments_against_an_ode_solution() -> None:
    w0, w1 = np.array([20.0, -10.0, 5.0]), np.array([15.0, 3.0, -4.0])
    errs = []
    for dt in (0.01, 0.005):
        truth = _ode_rotation_vector(w0, w1, dt)
        cubic = cubic_rotation_vectors(np.array([0.0, dt]), np.stack([w0, w1]))[0]
        # The polynomial through two samples is the line itself: only the RK4 error remains
        # (4 sub-steps; ~4e-8 rad for this 10-degree step with a 1300 rad/s² rate change).
        np.testing.assert_allclose(cubic, truth, rtol=0, atol=1e-7)
        errs.append(np.linalg.norm(coning_rotation_vector(w0, w1, dt) - truth))
        mid = (w0 + w1) / 2 * dt
        assert errs[-1] < np.linalg.norm(mid - truth) / 10, (errs[-1], np.linalg.norm(mid - truth))
    # The coning formula is the second-order truncation: its error falls as Δt³ (ratio ≈ 8).
    assert 6.0 < errs[0] / errs[1] < 10.0, errs


def test_bad_input_is_rejected() -> None:
    q = quat.IDENTITY
    with pytest.raises(ValueError, match="not a unit quaternion"):
        propagate_first_order([1.0, 0.2, 0.0, 0.0], [0.0, 0.0, 1.0], 0.01)
    with pytest.raises(ValueError, match=r"gyro_rps: NaN or inf at index \(1,\)"):
        propagate_first_order(q, [0.0, np.nan, 1.0], 0.01)
    with pytest.raises(ValueError, match="dt_s"):
        propagate_exact(q, np.zeros(3), np.zeros(3), -0.01)
    with pytest.raises(ValueError, match="aliased"):
        propagate_exact(q, [400.0, 0, 0], [400.0, 0, 0], 0.01)
    t = np.array([0.0, 0.01, 0.01, 0.03])
    with pytest.raises(ValueError, match="not strictly increasing at index 2"):
        integrate_gyro(q, t, np.zeros((4, 3)))
    with pytest.raises(ValueError, match="method = 'rk4'"):
        integrate_gyro(q, np.arange(4.0), np.zeros((4, 3)), "rk4")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"gyro_rps: NaN or inf at index \(2, 0\)"):
        integrate_gyro(q, np.arange(4.0), np.array([[0, 0, 0], [0, 0, 0], [np.inf, 0, 0], [0, 0, 0]]))
    with pytest.raises(ValueError, match="time_s: expected shape"):
        integrate_gyro(q, np.arange(3.0), np.zeros((4, 3)))
