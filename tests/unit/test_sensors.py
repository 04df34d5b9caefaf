"""IMU error models: measurement and correction against element-wise constructions."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from estimator.calibration.sensor_models import (
    accel_measurement,
    check_scale_matrix,
    correct_accel,
    correct_gyro,
    gyro_measurement,
)

vec3 = arrays(np.float64, 3, elements=st.floats(-50.0, 50.0, allow_nan=False))
series = arrays(np.float64, (7, 3), elements=st.floats(-200.0, 200.0, allow_nan=False))
small = arrays(np.float64, (3, 3), elements=st.floats(-0.02, 0.02, allow_nan=False))


@given(series, small, vec3)
@settings(deadline=None)
def test_accel_model_matches_element_wise_sum_and_inverts(
    a: np.ndarray, dg: np.ndarray, b: np.ndarray
) -> None:
    g = np.eye(3) + dg
    measured = accel_measurement(a, g, b)
    for n in range(len(a)):
        for i in range(3):
            expected = sum(g[i, j] * a[n, j] for j in range(3)) + b[i]
            assert measured[n, i] == pytest.approx(expected, abs=1e-9)
    np.testing.assert_allclose(correct_accel(measured, g, b), a, atol=1e-9)
    np.testing.assert_allclose(correct_accel(measured[3], g, b), a[3], atol=1e-9)


@given(series, vec3)
@settings(deadline=None)
def test_gyro_model_and_inverse(w: np.ndarray, b: np.ndarray) -> None:
    np.testing.assert_allclose(gyro_measurement(w, b), w + b[None, :])
    np.testing.assert_allclose(correct_gyro(gyro_measurement(w, b), b), w, atol=1e-12)


def test_still_pad_reading() -> None:
    # A level, still IMU reads +g up = (0, 0, −9.81) in a NED-aligned body frame; with 1 % scale
    # error on z and a 0.2 m/s² bias the reading moves accordingly.
    g = np.diag([1.0, 1.0, 1.01])
    b = np.array([0.0, 0.0, 0.2])
    np.testing.assert_allclose(accel_measurement([0, 0, -9.81], g, b), [0, 0, -9.81 * 1.01 + 0.2])


def test_bad_input() -> None:
    with pytest.raises(ValueError, match="G: singular or ill-conditioned"):
        correct_accel(np.zeros(3), np.diag([1.0, 1.0, 0.0]), np.zeros(3))
    with pytest.raises(ValueError, match="G: expected a 3x3"):
        check_scale_matrix(np.eye(2))
    with pytest.raises(ValueError, match="G: contains NaN"):
        accel_measurement(np.zeros(3), np.full((3, 3), np.nan), np.zeros(3))
    with pytest.raises(ValueError, match=r"accel_measured_mps2: NaN or inf at index \(1, 2\)"):
        correct_accel(np.array([[0, 0, 0], [0, 0, np.inf]]), np.eye(3), np.zeros(3))
    with pytest.raises(ValueError, match="bias_rps: expected one bias"):
        correct_gyro(np.zeros((2, 3)), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="omega_true_rps: expected shape"):
        gyro_measurement(np.zeros(4), np.zeros(3))
