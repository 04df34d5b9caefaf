"""Still-interval detection and pose naming on signals with known still and moving spans."""

from __future__ import annotations

import numpy as np
import pytest

from estimator.calibration.static_detect import (
    StillnessThresholds,
    classify_pose,
    default_thresholds,
    find_still_intervals,
    moving_std,
)


def signal(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[tuple[float, float]]]:
    """100 Hz: still 0–5 s, shaking 5–7 s, still 7–15 s, slow turn 15–20 s (10 °/s), still 20–26 s."""
    t = np.arange(0, 26.0, 0.01)
    accel = np.tile([0.0, 0.0, 9.81], (len(t), 1)) + rng.normal(scale=0.03, size=(len(t), 3))
    gyro = np.full((len(t), 3), np.radians(0.3)) + rng.normal(scale=np.radians(0.05), size=(len(t), 3))
    shake = (t >= 5) & (t < 7)
    accel[shake] += 3.0 * np.sin(2 * np.pi * 4 * t[shake])[:, None]
    gyro[shake] += 2.0 * np.cos(2 * np.pi * 4 * t[shake])[:, None]
    turn = (t >= 15) & (t < 20)
    angle = np.radians(10.0) * (t[turn] - 15)
    gyro[turn, 0] += np.radians(10.0)
    accel[turn, 1] = 9.81 * np.sin(angle)
    accel[turn, 2] = 9.81 * np.cos(angle)
    accel[t >= 20, 1] = 9.81 * np.sin(np.radians(50.0))
    accel[t >= 20, 2] = 9.81 * np.cos(np.radians(50.0))
    return t, accel, gyro, [(0.0, 5.0), (7.0, 15.0), (20.0, 26.0)]


def test_moving_std_matches_a_direct_window_computation() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(size=(200, 3)) + [0, 0, 9.81]
    half = 5
    got = moving_std(x, half)
    for i in (0, 3, 50, 120, 199):
        window = x[max(0, i - half) : i + half + 1]
        assert got[i] == pytest.approx(np.linalg.norm(window.std(axis=0)), rel=1e-9)


def test_finds_the_still_spans_and_not_the_shake_or_the_slow_turn() -> None:
    t, accel, gyro, truth = signal(np.random.default_rng(1))
    found = find_still_intervals(t, accel, gyro, min_duration_s=2.0)
    assert len(found) == len(truth), [(iv.start_s, iv.stop_s) for iv in found]
    for iv, (t0, t1) in zip(found, truth, strict=True):
        # Inside the true span, and covering most of it (half a window lost at each edge).
        assert t0 - 1e-9 <= iv.start_s < t0 + 0.6 and t1 - 0.6 < iv.stop_s <= t1, (
            iv.start_s,
            iv.stop_s,
            t0,
            t1,
        )
        assert iv.samples == iv.stop - iv.start and iv.duration_s > 0
    np.testing.assert_allclose(found[1].accel_mean_mps2, [0, 0, 9.81], atol=0.01)
    np.testing.assert_allclose(found[1].gyro_mean_rps, np.radians(0.3), atol=np.radians(0.02))
    np.testing.assert_allclose(found[1].accel_std_mps2, 0.03, rtol=0.1)


def test_thresholds_follow_the_noise_floor_and_min_duration_filters() -> None:
    t, accel, gyro, _ = signal(np.random.default_rng(2))
    th = default_thresholds(t, accel, gyro)
    # Noise std-norm of 3 axes with σ 0.03 = 0.052 m/s²; the floor (quietest 5 % of windows) is a
    # little below it, the threshold 3 × the floor.
    assert 1.5 * 0.052 < th.accel_std_mps2 < 3.5 * 0.052, th
    long_only = find_still_intervals(t, accel, gyro, min_duration_s=6.0)
    assert [int(iv.start_s) for iv in long_only] == [7], [(iv.start_s, iv.stop_s) for iv in long_only]
    strict = StillnessThresholds(accel_std_mps2=0.01, gyro_std_rps=1e-4, gyro_rate_rps=1e-4)
    assert find_still_intervals(t, accel, gyro, thresholds=strict) == []


@pytest.mark.parametrize(
    ("accel", "pose", "angle"),
    [
        ([0, 0, 9.8], "+z", 0.0),
        ([0, 0, -9.8], "-z", 0.0),
        ([9.8, 0, 0], "+x", 0.0),
        ([0, -9.8, 0], "-y", 0.0),
        ([9.8 * np.cos(0.1), 9.8 * np.sin(0.1), 0], "+x", np.degrees(0.1)),
    ],
)
def test_classify_pose(accel: list[float], pose: str, angle: float) -> None:
    name, off = classify_pose(np.array(accel))
    assert name == pose
    assert off == pytest.approx(angle, abs=1e-6)


def test_bad_input() -> None:
    t = np.arange(10.0)
    with pytest.raises(ValueError, match="NaN or inf"):
        find_still_intervals(t, np.full((10, 3), np.nan), np.zeros((10, 3)))
    with pytest.raises(ValueError, match="expected"):
        find_still_intervals(t, np.zeros((9, 3)), np.zeros((10, 3)))
    with pytest.raises(ValueError, match="not strictly increasing"):
        find_still_intervals(np.r_[0.0, 0.0, t[2:]], np.zeros((10, 3)), np.zeros((10, 3)))
    with pytest.raises(ValueError, match="non-zero"):
        classify_pose([0.0, 0.0, 0.0])
