"""The seed's body acceleration against finite differences of a body-frame velocity built independently."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from estimator.baseline.dynamics import baseline_body_acceleration, baseline_specific_force
from estimator.baseline.motor import LinearMass
from estimator.math.constants import STANDARD_GRAVITY_MPS2

G_NED = np.array([0.0, 0.0, STANDARD_GRAVITY_MPS2])
A_RATE = np.array([0.3, -0.2, 0.5])  # rad/s, NED-side factor of the attitude
B_RATE = np.array([6.0, 0.4, -0.1])  # rad/s, body-side factor (a fast roll)
MASS = LinearMass(initial_kg=20.0, final_kg=15.0, burnout_s=3.0)


def attitude(t: float) -> np.ndarray:
    """R_nb(t) = exp([a] t) exp([b] t); its body rate is ω_b = exp([b] t)ᵀ a + b."""
    return (Rotation.from_rotvec(A_RATE * t) * Rotation.from_rotvec(B_RATE * t)).as_matrix()


def body_rate(t: float) -> np.ndarray:
    return Rotation.from_rotvec(B_RATE * t).as_matrix().T @ A_RATE + B_RATE


def v_ned(t: float) -> np.ndarray:
    return np.array([1.0 + 2.0 * t - 0.3 * t * t, -0.5 + 0.7 * t * t, -3.0 - 40.0 * t + 0.5 * t**3])


def a_ned(t: float) -> np.ndarray:
    return np.array([2.0 - 0.6 * t, 1.4 * t, -40.0 + 1.5 * t * t])


def test_body_rate_construction_matches_finite_difference() -> None:
    # Check the test's own analytic body rate: R(t)ᵀ Ṙ(t) = [ω_b]×.
    t, h = 1.3, 1e-6
    rdot = (attitude(t + h) - attitude(t - h)) / (2 * h)
    skew = attitude(t).T @ rdot
    omega = np.array([skew[2, 1], skew[0, 2], skew[1, 0]])
    np.testing.assert_allclose(omega, body_rate(t), atol=1e-7)


@pytest.mark.parametrize("t", [0.0, 0.7, 1.3, 2.9, 4.0])
def test_seed_acceleration_is_the_derivative_of_body_velocity(t: float) -> None:
    r = attitude(t)
    m = MASS.mass_kg(t)
    thrust_b = m * r.T @ (a_ned(t) - G_NED)  # the force that makes v_ned follow its polynomial
    v_b = r.T @ v_ned(t)
    got = baseline_body_acceleration(thrust_b, m, body_rate(t), v_b, r.T @ G_NED)
    h = 1e-5
    numeric = (attitude(t + h).T @ v_ned(t + h) - attitude(t - h).T @ v_ned(t - h)) / (2 * h)
    np.testing.assert_allclose(got, numeric, atol=1e-5, err_msg=f"t = {t}")
    # The accelerometer sees thrust/m only = R(t)ᵀ (a_ned − g).
    np.testing.assert_allclose(baseline_specific_force(thrust_b, m), r.T @ (a_ned(t) - G_NED), atol=1e-9)


def test_transport_term_sign_for_pure_spin() -> None:
    # No force at all, spinning about body z: a constant NED velocity appears to rotate
    # backwards in body axes: v̇_b = −ω × v_b.
    got = baseline_body_acceleration(np.zeros(3), 2.0, [0.0, 0.0, 1.0], [1.0, 0.0, 0.0], np.zeros(3))
    np.testing.assert_allclose(got, [0.0, -1.0, 0.0])


def test_vectorised_and_bad_input() -> None:
    n = 5
    rng = np.random.default_rng(1)
    args = [rng.normal(size=(n, 3)) for _ in range(4)]
    masses = np.linspace(1.0, 2.0, n)
    batch = baseline_body_acceleration(args[0], masses, args[1], args[2], args[3])
    assert batch.shape == (n, 3)
    for i in range(n):
        one = baseline_body_acceleration(args[0][i], masses[i], args[1][i], args[2][i], args[3][i])
        np.testing.assert_allclose(batch[i], one)
    with pytest.raises(ValueError, match="mass_kg"):
        baseline_body_acceleration(np.zeros(3), 0.0, np.zeros(3), np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="omega_b_rps: contains NaN"):
        baseline_body_acceleration(np.zeros(3), 1.0, [np.nan, 0, 0], np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="v_b_mps: expected shape"):
        baseline_body_acceleration(np.zeros(3), 1.0, np.zeros(3), np.zeros(2), np.zeros(3))
