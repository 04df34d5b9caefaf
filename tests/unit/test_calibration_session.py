"""Calibration sessions end to end on synthetic recordings with known errors: solved, or rejected with why."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from estimator.calibration.session import solve_session
from replay.sim.calibration_poses import simulate_calibration_session

G_TOL = 2e-3
B_TOL_MPS2 = 0.01
BG_TOL_DPS = 0.01


def random_errors(rng: np.random.Generator, *, symmetric: bool) -> dict[str, np.ndarray]:
    e = rng.uniform(-0.02, 0.02, (3, 3))
    if symmetric:
        e = (e + e.T) / 2
    return {
        "g_matrix": np.eye(3) + e,
        "accel_bias_mps2": rng.uniform(-0.3, 0.3, 3),
        "gyro_bias_rps": np.radians(rng.uniform(-0.5, 0.5, 3)),
    }


def check(result, errors: dict[str, np.ndarray]) -> None:  # type: ignore[no-untyped-def]
    assert result.ok, result.problems
    cal = result.calibration
    g_err = np.abs(cal.accel.g_matrix - errors["g_matrix"]).max()
    b_err = np.abs(cal.accel.bias_mps2 - errors["accel_bias_mps2"]).max()
    bg_err = np.degrees(np.abs(cal.gyro_bias_rps - errors["gyro_bias_rps"])).max()
    assert g_err < G_TOL, f"G error {g_err:.2e} (allowed {G_TOL})"
    assert b_err < B_TOL_MPS2, f"b error {b_err:.4f} m/s² (allowed {B_TOL_MPS2})"
    assert bg_err < BG_TOL_DPS, f"gyro bias error {bg_err:.4f} °/s (allowed {BG_TOL_DPS})"
    assert all(p.verdict == "ok" for p in result.poses)


@pytest.mark.parametrize("seed", range(3))
def test_six_exact_poses_use_the_seed_formulas(seed: int) -> None:
    rng = np.random.default_rng(seed)
    errors = random_errors(rng, symmetric=False)
    log, _ = simulate_calibration_session(seed=seed, **errors)
    result = solve_session(log.imu_time_s, log.accel_mps2, log.gyro_rps)
    assert result.method == "six-position"
    assert [p.pose for p in result.poses] == ["+x", "-x", "+y", "-y", "+z", "-z"]
    check(result, errors)
    assert all(700 <= p.samples <= 800 and p.accel_std_mg < 12 for p in result.poses)


@pytest.mark.parametrize("seed", range(3))
def test_many_hand_held_poses_use_least_squares(seed: int) -> None:
    rng = np.random.default_rng(10 + seed)
    errors = random_errors(rng, symmetric=True)  # the symmetric gauge: the observable part of G
    poses: list = ["+x", "-x", "+y", "-y", "+z", "-z"]
    ups = [np.eye(3)[i // 2] * (1 - 2 * (i % 2)) for i in range(6)]
    while len(ups) < 20:  # 14 more orientations, each at least 20° from the others
        up = Rotation.random(random_state=rng).apply([0.0, 0.0, 1.0])
        if min(np.degrees(np.arccos(np.clip(np.dot(ups, up), -1, 1)))) > 20.0:
            ups.append(up)
            poses.append(up)
    log, _ = simulate_calibration_session(poses, placement_deg=8.0, hold_s=6.0, seed=seed, **errors)
    result = solve_session(log.imu_time_s, log.accel_mps2, log.gyro_rps)
    assert result.method == "least-squares" and result.calibration.accel.gauge == "symmetric"
    assert len(result.poses) == 20
    check(result, errors)


def test_an_extra_pause_between_poses_is_checked_but_not_used() -> None:
    rng = np.random.default_rng(8)
    errors = random_errors(rng, symmetric=False)
    pause = np.array([1.0, 1.0, 0.3]) / np.linalg.norm([1.0, 1.0, 0.3])  # held still half-way, 45° off
    log, _ = simulate_calibration_session(["+x", "-x", pause, "+y", "-y", "+z", "-z"], seed=8, **errors)
    result = solve_session(log.imu_time_s, log.accel_mps2, log.gyro_rps)
    assert result.method == "six-position" and result.ok, result.problems
    assert [p.verdict for p in result.poses] == ["ok", "ok", "unused", "ok", "ok", "ok", "ok"]
    assert abs(result.poses[2].residual_mg) < 2.0, result.poses[2].residual_mg  # consistent with the six
    assert any("not used by the six-position formulas" in w for w in result.warnings)
    np.testing.assert_allclose(result.calibration.accel.g_matrix, errors["g_matrix"], atol=G_TOL)


def test_missing_pose_is_rejected() -> None:
    log, _ = simulate_calibration_session(["+x", "-x", "+y", "+z", "-z"], seed=4)
    result = solve_session(log.imu_time_s, log.accel_mps2, log.gyro_rps)
    assert not result.ok and result.calibration is None
    assert any("pose -y missing" in p for p in result.problems), result.problems


def test_motion_during_a_pose_is_rejected() -> None:
    log, _ = simulate_calibration_session(bump=(3, 4.0), seed=5)
    result = solve_session(log.imu_time_s, log.accel_mps2, log.gyro_rps)
    assert not result.ok
    assert any(p.startswith("motion during pose -y") and "moved 4.0°" in p for p in result.problems), (
        result.problems
    )
    assert [p.verdict for p in result.poses].count("moved") == 1


def test_duplicate_pose_is_rejected() -> None:
    log, _ = simulate_calibration_session(["+x", "-x", "+y", "-y", "+z", "-z", "+y"], seed=6)
    result = solve_session(log.imu_time_s, log.accel_mps2, log.gyro_rps)
    assert not result.ok
    assert any("duplicate poses: +y" in p for p in result.problems), result.problems


def test_wrong_units_are_rejected() -> None:
    log, _ = simulate_calibration_session(seed=7)
    result = solve_session(log.imu_time_s, log.accel_mps2 / 9.80665, log.gyro_rps)
    assert result.problems and "wrong units" in result.problems[0] and "looks like g" in result.problems[0]
    result = solve_session(log.imu_time_s, log.accel_mps2, np.degrees(log.gyro_rps) * 10)
    assert any("looks like °/s" in p for p in result.problems), result.problems


def test_a_recording_without_still_poses() -> None:
    t = np.arange(0, 30, 0.01)
    rng = np.random.default_rng(0)
    accel = np.column_stack([np.sin(t), np.cos(t), np.zeros_like(t)]) * 9.8 + rng.normal(
        scale=0.05, size=(len(t), 3)
    )
    gyro = np.tile([0.0, 0.0, 1.0], (len(t), 1))
    result = solve_session(t, accel, gyro)
    assert result.problems == ["no still interval of >= 2 s found: hold each pose still longer"]
