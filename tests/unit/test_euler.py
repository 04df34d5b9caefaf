"""ZYX Euler angles, the Euler-rate matrix and tilt against scipy and finite differences."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from estimator.math import quaternion as quat
from estimator.math.euler import (
    euler_from_quat,
    euler_rate_matrix,
    is_gimbal_locked,
    quat_from_euler,
    tilt_deg,
)

roll_yaw = st.floats(-np.pi + 1e-6, np.pi, allow_nan=False)
pitch_ok = st.floats(np.radians(-89.0), np.radians(89.0), allow_nan=False)
quats = (
    arrays(np.float64, 4, elements=st.floats(-1.0, 1.0, allow_nan=False))
    .filter(lambda q: np.linalg.norm(q) > 0.1)
    .map(quat.normalize)
)


def wrap(angle: np.ndarray) -> np.ndarray:
    return (np.asarray(angle) + np.pi) % (2 * np.pi) - np.pi


def scipy_quat(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Intrinsic Z-Y'-X'' rotation, scalar first — built by scipy, not by our formula."""
    return Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_quat(scalar_first=True)


@given(roll_yaw, st.floats(-np.pi / 2, np.pi / 2), roll_yaw)
@settings(deadline=None)
def test_half_angle_product_matches_scipy_and_axis_products(roll: float, pitch: float, yaw: float) -> None:
    q = quat_from_euler(roll, pitch, yaw)
    ref = scipy_quat(roll, pitch, yaw)
    assert min(np.abs(q - ref).max(), np.abs(q + ref).max()) < 1e-12
    by_axes = quat.multiply(
        quat.multiply(quat.exp([0.0, 0.0, yaw]), quat.exp([0.0, pitch, 0.0])), quat.exp([roll, 0.0, 0.0])
    )
    np.testing.assert_allclose(q, by_axes, atol=1e-12)


@given(roll_yaw, pitch_ok, roll_yaw)
@settings(max_examples=300, deadline=None)
def test_round_trip_away_from_the_singularity(roll: float, pitch: float, yaw: float) -> None:
    back = euler_from_quat(quat_from_euler(roll, pitch, yaw))
    np.testing.assert_allclose(wrap(back - [roll, pitch, yaw]), 0.0, atol=1e-9)


@given(quats)
@settings(max_examples=300, deadline=None)
def test_seed_formulas_match_scipy_euler(q: np.ndarray) -> None:
    if is_gimbal_locked(q, min_cos_pitch=1e-4):
        return
    yaw, pitch, roll = Rotation.from_quat(q, scalar_first=True).as_euler("ZYX")
    np.testing.assert_allclose(wrap(euler_from_quat(q) - [roll, pitch, yaw]), 0.0, atol=1e-7)


def test_atan2_keeps_the_quadrant() -> None:
    # The seed's plain atan would fold these into (−90°, 90°).
    for angles_deg in ([170.0, 10.0, -170.0], [-120.0, -60.0, 135.0], [95.0, 85.0, -95.0]):
        angles = np.radians(angles_deg)
        got = np.degrees(euler_from_quat(quat_from_euler(*angles)))
        np.testing.assert_allclose(got, angles_deg, atol=1e-9)


@pytest.mark.parametrize("pitch_deg", [90.0, -90.0])
@pytest.mark.parametrize(("roll_deg", "yaw_deg"), [(0.0, 0.0), (10.0, 30.0), (-20.0, 50.0), (170.0, -170.0)])
def test_gimbal_lock_returns_zero_roll_and_the_combined_yaw(
    pitch_deg: float, roll_deg: float, yaw_deg: float
) -> None:
    q = quat_from_euler(*np.radians([roll_deg, pitch_deg, yaw_deg]))
    assert is_gimbal_locked(q)
    roll, pitch, yaw = np.degrees(euler_from_quat(q))
    assert roll == 0.0
    assert pitch == pytest.approx(pitch_deg, abs=1e-6)
    expected_yaw = yaw_deg - roll_deg if pitch_deg > 0 else yaw_deg + roll_deg
    assert wrap(np.radians(yaw - expected_yaw)) == pytest.approx(0.0, abs=1e-9), (yaw, expected_yaw)
    # The returned set is the same rotation.
    back = quat_from_euler(*np.radians([roll, pitch, yaw]))
    assert float(quat.angle_between(q, back)) < 1e-6


def test_near_but_not_at_gimbal_lock_is_still_accurate() -> None:
    angles = np.array([0.3, np.pi / 2 - 1e-5, -0.4])
    q = quat_from_euler(*angles)
    assert not is_gimbal_locked(q)
    np.testing.assert_allclose(euler_from_quat(q), angles, atol=1e-6)


def test_vectorised_conversions() -> None:
    rng = np.random.default_rng(3)
    angles = np.column_stack(
        [rng.uniform(-3, 3, 50), rng.uniform(-1.5, 1.5, 50), rng.uniform(-3, 3, 50)]
    ).reshape(5, 10, 3)
    q = quat_from_euler(angles[..., 0], angles[..., 1], angles[..., 2])
    assert q.shape == (5, 10, 4)
    np.testing.assert_allclose(euler_from_quat(q), angles, atol=1e-9)


def test_bad_quaternions_are_rejected() -> None:
    with pytest.raises(ValueError, match="NaN"):
        euler_from_quat([np.nan, 0, 0, 0])
    with pytest.raises(ValueError, match="not a unit quaternion"):
        euler_from_quat([1.0, 0.1, 0.0, 0.0])
    with pytest.raises(ValueError, match="roll_rad"):
        quat_from_euler(np.inf, 0.0, 0.0)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_euler_rate_matrix_matches_finite_differences_of_a_rotating_body(seed: int) -> None:
    rng = np.random.default_rng(seed)
    q0 = quat_from_euler(rng.uniform(-3, 3), rng.uniform(-1.2, 1.2), rng.uniform(-3, 3))
    a, b = rng.normal(size=3), rng.normal(size=3)

    def q_of(t: float) -> np.ndarray:
        # Body rate ω_b(t) = exp(bt)ᵀ a + b for q(t) = q0 ⊗ exp(a t) ⊗ exp(b t) — time-varying.
        return quat.multiply(quat.multiply(q0, quat.exp(a * t)), quat.exp(b * t))

    def omega_b(t: float) -> np.ndarray:
        return quat.rotate(quat.conjugate(quat.exp(b * t)), a) + b

    for t in np.linspace(0.0, 0.5, 6):
        roll, pitch, _ = euler_from_quat(q_of(t))
        if abs(np.cos(pitch)) < 0.05:
            continue
        h = 1e-6
        numeric = wrap(euler_from_quat(q_of(t + h)) - euler_from_quat(q_of(t - h))) / (2 * h)
        predicted = euler_rate_matrix(roll, pitch) @ omega_b(t)
        np.testing.assert_allclose(predicted, numeric, rtol=1e-6, atol=1e-6, err_msg=f"seed {seed}, t {t}")


def test_euler_rate_matrix_singularity_and_vectorisation() -> None:
    with pytest.raises(ValueError, match=r"pitch = 90\.0000° is at the ZYX singularity"):
        euler_rate_matrix(0.2, np.pi / 2)
    with pytest.raises(ValueError, match="singularity"):
        euler_rate_matrix(np.zeros(3), np.radians([0.0, 10.0, -89.99]))
    mats = euler_rate_matrix(np.array([0.1, 0.2]), np.array([0.3, -0.4]))
    assert mats.shape == (2, 3, 3)
    np.testing.assert_allclose(euler_rate_matrix(0.0, 0.0), np.eye(3), atol=1e-15)


@given(quats, arrays(np.float64, 3, elements=st.floats(-1.0, 1.0)).filter(lambda v: np.linalg.norm(v) > 0.1))
@settings(deadline=None)
def test_tilt_matches_the_angle_from_the_rotation_matrix(q: np.ndarray, axis_b: np.ndarray) -> None:
    r = Rotation.from_quat(q, scalar_first=True).as_matrix()
    axis_n = r @ (axis_b / np.linalg.norm(axis_b))
    expected = np.degrees(np.arccos(np.clip(-axis_n[2], -1.0, 1.0)))
    assert tilt_deg(q, axis_b) == pytest.approx(expected, abs=1e-5)


def test_tilt_known_attitudes() -> None:
    nose_up = quat_from_euler(0.0, np.pi / 2, 0.0)  # body x pitched up to NED up
    assert tilt_deg(nose_up, [1.0, 0.0, 0.0]) == pytest.approx(0.0, abs=1e-12)
    assert tilt_deg(quat.IDENTITY, [1.0, 0.0, 0.0]) == pytest.approx(90.0)
    assert tilt_deg(quat.IDENTITY, [0.0, 0.0, -2.0]) == pytest.approx(0.0)  # -z up, any length
    assert tilt_deg(quat.IDENTITY, [0.0, 0.0, 1.0]) == pytest.approx(180.0)
    # 10° off vertical, at any roll about the rocket axis.
    stack = np.stack([quat_from_euler(r, np.radians(80.0), 0.7) for r in np.linspace(-3, 3, 7)])
    got = tilt_deg(stack, [1.0, 0.0, 0.0])
    assert got.shape == (7,)
    np.testing.assert_allclose(got, 10.0, atol=1e-9)
    with pytest.raises(ValueError, match="zero vector"):
        tilt_deg(nose_up, [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="rocket_axis_b"):
        tilt_deg(nose_up, [np.nan, 0.0, 0.0])
