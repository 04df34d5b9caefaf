"""Quaternion algebra against independent constructions (rotation matrices, axis-angle)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from estimator.math import quaternion as quat

finite = st.floats(-1.0, 1.0, allow_nan=False)
quats = arrays(np.float64, 4, elements=finite).filter(lambda q: np.linalg.norm(q) > 0.1).map(quat.normalize)
rotvecs = arrays(np.float64, 3, elements=st.floats(-3.0, 3.0, allow_nan=False)).filter(
    lambda v: np.linalg.norm(v) < np.pi - 1e-3
)
vecs = arrays(np.float64, 3, elements=st.floats(-100.0, 100.0, allow_nan=False))


def axis_angle_matrix(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues' formula, built independently of the quaternion code."""
    axis = axis / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def test_rotation_about_z_by_90_degrees_maps_north_to_east() -> None:
    q = quat.exp(np.array([0.0, 0.0, np.pi / 2]))
    np.testing.assert_allclose(quat.rotate(q, [1.0, 0.0, 0.0]), [0.0, 1.0, 0.0], atol=1e-12)


@given(rotvecs)
def test_exp_matches_rodrigues(rotvec: np.ndarray) -> None:
    angle = float(np.linalg.norm(rotvec))
    if angle < 1e-9:
        return
    np.testing.assert_allclose(quat.to_matrix(quat.exp(rotvec)), axis_angle_matrix(rotvec, angle), atol=1e-12)


@given(quats, vecs)
def test_rotate_equals_matrix_and_sandwich_product(q: np.ndarray, v: np.ndarray) -> None:
    sandwich = quat.multiply(quat.multiply(q, np.r_[0.0, v]), quat.conjugate(q))[1:]
    np.testing.assert_allclose(quat.rotate(q, v), quat.to_matrix(q) @ v, atol=1e-9)
    np.testing.assert_allclose(quat.rotate(q, v), sandwich, atol=1e-9)


@given(quats, quats)
def test_product_composes_rotations(p: np.ndarray, q: np.ndarray) -> None:
    np.testing.assert_allclose(
        quat.to_matrix(quat.multiply(p, q)), quat.to_matrix(p) @ quat.to_matrix(q), atol=1e-12
    )


@given(quats)
@settings(max_examples=300)
def test_matrix_round_trip(q: np.ndarray) -> None:
    back = quat.from_matrix(quat.to_matrix(q))
    assert quat.angle_between(q, back) < 1e-7


@given(rotvecs)
def test_exp_log_round_trip(rotvec: np.ndarray) -> None:
    np.testing.assert_allclose(quat.log(quat.exp(rotvec)), rotvec, atol=1e-9)


@given(quats)
def test_log_exp_round_trip_up_to_sign(q: np.ndarray) -> None:
    back = quat.exp(quat.log(q))
    assert min(np.abs(back - q).max(), np.abs(back + q).max()) < 1e-9


def test_small_angle_exp_is_first_order_accurate() -> None:
    v = np.array([1e-8, -2e-8, 3e-8])
    q = quat.exp(v)
    np.testing.assert_allclose(q, [1.0, *(v / 2)], atol=1e-16)
    np.testing.assert_allclose(quat.log(q), v, rtol=1e-9)


def test_vectorised_over_stacks() -> None:
    rng = np.random.default_rng(1)
    q = quat.normalize(rng.normal(size=(5, 7, 4)))
    v = rng.normal(size=(5, 7, 3))
    out = quat.rotate(q, v)
    assert out.shape == (5, 7, 3)
    np.testing.assert_allclose(out[2, 3], quat.rotate(q[2, 3], v[2, 3]))
    assert quat.to_matrix(q).shape == (5, 7, 3, 3)
    assert quat.from_matrix(quat.to_matrix(q)).shape == (5, 7, 4)


@pytest.mark.parametrize("bad", [[np.nan, 0, 0, 1], [np.inf, 0, 0, 0], [0.0, 0.0, 0.0, 0.0]])
def test_bad_quaternions_raise(bad: list[float]) -> None:
    with pytest.raises(ValueError):
        quat.normalize(bad)


def test_non_unit_quaternion_rejected_by_matrix_conversion() -> None:
    with pytest.raises(ValueError, match="not a unit quaternion"):
        quat.to_matrix([2.0, 0.0, 0.0, 0.0])


def test_reflection_rejected_by_from_matrix() -> None:
    with pytest.raises(ValueError, match="not a rotation"):
        quat.from_matrix(np.diag([1.0, 1.0, -1.0]))


@given(arrays(np.float64, (4, 5, 3), elements=st.floats(-3.0, 3.0, allow_nan=False)))
@settings(max_examples=50, deadline=None)
def test_exp_log_vectorised_equal_elementwise(rotvecs_stack: np.ndarray) -> None:
    q = quat.exp(rotvecs_stack)
    assert q.shape == (4, 5, 4)
    back = quat.log(q)
    for i in range(4):
        for j in range(5):
            np.testing.assert_allclose(q[i, j], quat.exp(rotvecs_stack[i, j]), atol=1e-15)
            np.testing.assert_allclose(back[i, j], quat.log(q[i, j]), atol=1e-15)
    # Angles below π come back unchanged, as a stack.
    short = np.linalg.norm(rotvecs_stack, axis=-1) < np.pi - 1e-3
    np.testing.assert_allclose(back[short], rotvecs_stack[short], atol=1e-9)
