"""estimator.eskf.predict: strapdown propagation and the sparse covariance step (GIVEN / WHEN / THEN)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from estimator.eskf.params import ATTITUDE_CONING, ATTITUDE_FIRST_ORDER, ATTITUDE_MIDPOINT, FilterParams
from estimator.eskf.predict import predict
from estimator.eskf.state_layout import BA, BG, DBA, DBG, DP, DSG, DTHETA, DV, NE, NX, POS, Q, V
from estimator.math import quaternion as quat

G = 9.80665


def level_state() -> np.ndarray:
    x = np.zeros(NX)
    x[Q] = quat.IDENTITY
    return x


def test_still_pad_stays_still() -> None:
    # GIVEN a level rocket at rest reading +g up and no rotation
    x, P = level_state(), np.eye(NE) * 1e-4
    imu = (np.array([0.0, 0.0, -G]), np.zeros(3))
    # WHEN predicting one second at 100 Hz
    for _ in range(100):
        x, P = predict(x, P, imu, imu, 0.01, FilterParams(), g0=G)
    # THEN velocity and position stay at zero and the attitude does not move
    assert np.abs(x[V]).max() < 1e-9 and np.abs(x[POS]).max() < 1e-9
    assert quat.angle_between(x[Q], quat.IDENTITY) < 1e-12


def test_vertical_thrust_integrates_to_the_kinematics() -> None:
    # GIVEN a level body whose z axis points down and a specific force of 2 g upward
    x, P = level_state(), np.eye(NE) * 1e-4
    imu = (np.array([0.0, 0.0, -2 * G]), np.zeros(3))
    # WHEN predicting 2 s at 400 Hz
    for _ in range(800):
        x, P = predict(x, P, imu, imu, 1 / 400, FilterParams(), g0=G)
    # THEN the net 1 g upward gives v_d = −g t and p_d = −g t²/2 (gravity's altitude gradient aside)
    assert x[V][2] == pytest.approx(-G * 2.0, rel=1e-5), x[V]
    assert x[POS][2] == pytest.approx(-0.5 * G * 4.0, rel=1e-5), x[POS]


@pytest.mark.parametrize("model", [ATTITUDE_MIDPOINT, ATTITUDE_CONING])
def test_spin_matches_the_analytic_rotation(model: int) -> None:
    # GIVEN a 1000 °/s roll about body x sampled at 100 Hz
    rate = math.radians(1000.0)
    x, P = level_state(), np.eye(NE) * 1e-6
    imu = (np.array([0.0, 0.0, -G]), np.array([rate, 0.0, 0.0]))
    params = FilterParams(attitude_model=float(model))
    # WHEN predicting 2 s
    for _ in range(200):
        x, P = predict(x, P, imu, imu, 0.01, params, g0=G)
    # THEN the attitude is Exp(ω t) to round-off
    truth = quat.exp([rate * 2.0, 0.0, 0.0])
    assert math.degrees(quat.angle_between(x[Q], truth)) < 1e-6


def test_seed_first_order_model_drifts_off_a_coning_spin() -> None:
    # GIVEN 1000 °/s roll with a 10 °/s pitch (a coning motion), 100 Hz, exact truth by fine integration
    roll, pitch = math.radians(1000.0), math.radians(10.0)
    w = np.array([roll, pitch, 0.0])
    truth = quat.exp(w * 5.0)
    results = {}
    for model in (ATTITUDE_FIRST_ORDER, ATTITUDE_MIDPOINT):
        x, P = level_state(), np.eye(NE) * 1e-6
        imu = (np.array([0.0, 0.0, -G]), w)
        for _ in range(500):
            x, P = predict(x, P, imu, imu, 0.01, FilterParams(attitude_model=float(model)), g0=G)
        results[model] = math.degrees(quat.angle_between(x[Q], truth))
    # THEN the seed's A = I + Δt/2 Ω is degrees off after 5 s, the exponential is not
    assert results[ATTITUDE_FIRST_ORDER] > 1.0, results
    assert results[ATTITUDE_MIDPOINT] < 1e-6, results


def test_sparse_covariance_step_equals_the_dense_phi_p_phit() -> None:
    # GIVEN a random SPD covariance, a tilted, spinning, accelerating state
    rng = np.random.default_rng(3)
    a = rng.standard_normal((NE, NE))
    P0 = a @ a.T * 1e-3 + np.eye(NE) * 1e-4
    x = level_state()
    x[Q] = quat.normalize(np.array([0.9, 0.1, -0.3, 0.2]))
    x[BG] = [0.01, -0.02, 0.005]
    x[BA] = [0.1, 0.0, -0.05]
    f = np.array([40.0, 1.0, -2.0])
    w = np.array([15.0, 0.3, -0.2])
    dt = 0.005
    params = replace(
        FilterParams(),
        gyro_noise_rps_rthz=0.0,
        accel_noise_mps2_rthz=0.0,
        gyro_bias_walk_rps_rts=0.0,
        accel_bias_walk_mps2_rts=0.0,
        gyro_scale_walk_rts=0.0,
        baro_bias_walk_m_rts=0.0,
    )
    axis = np.array([1.0, 0.0, 0.0])
    # WHEN the filter predicts
    x1, P1 = predict(x, P0, (f, w), (f, w), dt, params, axis_b=axis)
    # THEN P1 = Φ P0 Φᵀ with Φ built densely from the equations in the docstring
    R = quat.to_matrix(x1[Q])
    fn = 0.5 * (quat.to_matrix(x[Q]) @ (f - x[BA]) + R @ (f - x[BA]))
    skew = np.array([[0, -fn[2], fn[1]], [fn[2], 0, -fn[0]], [-fn[1], fn[0], 0]])
    phi = np.eye(NE)
    phi[DTHETA, DBG] = -R * dt
    phi[DTHETA, DSG] = -(R @ axis) * (axis @ (w - x[BG])) * dt
    phi[DV, DTHETA] = -skew * dt
    phi[DV, DBA] = -R * dt
    phi[DP, DV] = np.eye(3) * dt
    expected = phi @ P0 @ phi.T
    assert np.allclose(P1, expected, atol=1e-12, rtol=1e-9), np.abs(P1 - expected).max()
    assert np.allclose(P1, P1.T)


def test_predict_rejects_bad_shapes_and_steps() -> None:
    x, P = level_state(), np.eye(NE)
    imu = (np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="dt"):
        predict(x, P, imu, imu, 0.0, FilterParams())
    with pytest.raises(ValueError, match="x must be"):
        predict(x[:5], P, imu, imu, 0.01, FilterParams())
