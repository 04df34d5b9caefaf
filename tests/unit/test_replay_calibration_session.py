"""The synthetic calibration session: still poses read G·up·g + b, and the gyro agrees with the turns."""

from __future__ import annotations

import numpy as np

from estimator.math import quaternion as quat
from estimator.math.attitude import integrate_gyro
from replay.sim.calibration_poses import simulate_calibration_session

G0 = 9.80665


def test_still_poses_read_the_model() -> None:
    g = np.eye(3) + np.array([[0.01, 0.005, 0.0], [0.0, -0.02, 0.01], [0.003, 0.0, 0.015]])
    b = np.array([0.2, -0.1, 0.3])
    bg = np.radians([0.4, -0.2, 0.1])
    log, truth = simulate_calibration_session(
        g_matrix=g, accel_bias_mps2=b, gyro_bias_rps=bg, accel_noise_mps2=0.0, gyro_noise_rps=0.0, seed=1
    )
    assert truth.pose_up_b.shape == (6, 3) and truth.pose_times_s.shape == (6, 2)
    np.testing.assert_allclose(np.diff(log.imu_time_s), 0.01, atol=1e-12)
    for up, (t0, t1) in zip(truth.pose_up_b, truth.pose_times_s, strict=True):
        sel = (log.imu_time_s > t0 + 0.1) & (log.imu_time_s < t1 - 0.1)
        np.testing.assert_allclose(log.accel_mps2[sel], np.tile(G0 * g @ up + b, (sel.sum(), 1)), atol=1e-9)
        np.testing.assert_allclose(log.gyro_rps[sel], np.tile(bg, (sel.sum(), 1)), atol=1e-9)
    # Between poses the device moves: rates of tens of °/s and accelerations away from 1 g.
    moving = (log.imu_time_s > truth.pose_times_s[0, 1]) & (log.imu_time_s < truth.pose_times_s[1, 0])
    assert np.degrees(np.linalg.norm(log.gyro_rps[moving], axis=1)).max() > 20.0


def test_gyro_carries_one_pose_into_the_next() -> None:
    log, truth = simulate_calibration_session(accel_noise_mps2=0.0, gyro_noise_rps=0.0, seed=2)
    q = integrate_gyro(quat.IDENTITY, log.imu_time_s, log.gyro_rps, "exact")
    for i in range(5):
        k0 = int(np.searchsorted(log.imu_time_s, truth.pose_times_s[i, 1] - 0.5))
        k1 = int(np.searchsorted(log.imu_time_s, truth.pose_times_s[i + 1, 0] + 0.5))
        # Gravity is fixed in NED: the body-frame up of pose i, carried by the gyro, is pose i+1's.
        dq = quat.multiply(quat.conjugate(q[k1]), q[k0])
        carried = quat.rotate(dq, log.accel_mps2[k0])
        angle = np.degrees(np.arccos(np.clip(carried @ log.accel_mps2[k1] / G0**2, -1, 1)))
        assert angle < 0.05, f"pose {i} -> {i + 1}: {angle:.3f}°"


def test_bump_and_placement() -> None:
    log, truth = simulate_calibration_session(bump=(1, 6.0), placement_deg=4.0, seed=3, accel_noise_mps2=0.0)
    t0, t1 = truth.pose_times_s[1]
    before = log.accel_mps2[np.searchsorted(log.imu_time_s, t0 + 1.0)]
    after = log.accel_mps2[np.searchsorted(log.imu_time_s, t1 - 1.0)]
    angle = np.degrees(np.arccos(before @ after / (np.linalg.norm(before) * np.linalg.norm(after))))
    assert abs(angle - 6.0) < 0.01, angle
    axes = np.eye(3)[[0, 0, 1, 1, 2, 2]] * np.array([1, -1, 1, -1, 1, -1])[:, None]
    off = np.degrees(np.arccos(np.sum(truth.pose_up_b * axes, axis=1)))
    assert np.all(off <= 4.0 + 1e-9) and off.max() > 0.5, off
