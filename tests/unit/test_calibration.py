"""Calibration: synthetic static poses with a known G, b and noise; recovered within 1e-3 and 5 mm/s²."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.linalg import sqrtm
from scipy.spatial.transform import Rotation

from estimator.calibration.fit import (
    MODEL,
    POSES,
    AccelCalibration,
    Calibration,
    fit_accel_calibration,
    gyro_bias_from_static,
    six_position_calibration,
)

G0 = 9.80665
UP_OF_POSE = {
    "+x": [1, 0, 0],
    "-x": [-1, 0, 0],
    "+y": [0, 1, 0],
    "-y": [0, -1, 0],
    "+z": [0, 0, 1],
    "-z": [0, 0, -1],
}
G_TOL = 1e-3
B_TOL_MPS2 = 0.005


def random_truth(rng: np.random.Generator, kind: str) -> tuple[np.ndarray, np.ndarray]:
    """G with up to 2 % scale error and up to 0.02 cross terms, b up to 0.3 m/s²."""
    e = rng.uniform(-0.02, 0.02, (3, 3))
    if kind == "symmetric":
        e = (e + e.T) / 2
    elif kind == "triangular":
        e = np.tril(e)
    elif kind == "diagonal":
        e = np.diag(np.diag(e))
    return np.eye(3) + e, rng.uniform(-0.3, 0.3, 3)


def static_means(
    rng: np.random.Generator, g: np.ndarray, b: np.ndarray, up_b: np.ndarray, samples: int = 500
) -> np.ndarray:
    """Mean of `samples` noisy readings (σ 0.05 m/s² per sample, as a MEMS accelerometer) per pose."""
    noise = rng.normal(scale=0.05, size=(len(up_b), samples, 3)).mean(axis=1)
    return (G0 * up_b) @ g.T + b + noise


def spread_poses(rng: np.random.Generator, n: int, tilt_deg: float = 8.0) -> np.ndarray:
    """The six nominal poses placed imperfectly (up to `tilt_deg` off), plus random orientations."""
    six = np.array([UP_OF_POSE[p] for p in POSES], dtype=float)
    tilts = Rotation.from_rotvec(rng.uniform(-1, 1, (6, 3)) * np.radians(tilt_deg) / np.sqrt(3))
    ups = [tilts.apply(six)]
    if n > 6:
        ups.append(Rotation.random(n - 6, random_state=rng).apply([0.0, 0.0, 1.0]))
    return np.vstack(ups)[:n]


def assert_recovered(cal: AccelCalibration, g: np.ndarray, b: np.ndarray) -> None:
    g_err = float(np.abs(cal.g_matrix - g).max())
    b_err = float(np.abs(cal.bias_mps2 - b).max())
    assert g_err < G_TOL, f"G error {g_err:.2e} (allowed {G_TOL}); got\n{cal.g_matrix}\nexpected\n{g}"
    assert b_err < B_TOL_MPS2, (
        f"b error {b_err:.4f} m/s² (allowed {B_TOL_MPS2}); got {cal.bias_mps2}, expected {b}"
    )


def test_six_position_formula_by_hand() -> None:
    g = np.array([[1.01, 0.002, 0.0], [0.0, 0.99, -0.01], [0.003, 0.0, 1.0]])
    b = np.array([0.1, -0.2, 0.3])
    means = {p: G0 * g @ np.array(u, dtype=float) + b for p, u in UP_OF_POSE.items()}
    cal = six_position_calibration(means)
    np.testing.assert_allclose(cal.g_matrix, g, atol=1e-15)
    np.testing.assert_allclose(cal.bias_mps2, b, atol=1e-15)
    np.testing.assert_allclose(cal.residuals_mg, 0.0, atol=1e-9)
    assert cal.method == "six-position"
    # Column x from the two x poses only, in g; b from that pair alone.
    np.testing.assert_allclose((means["+x"] - means["-x"]) / (2 * G0), g[:, 0], atol=1e-15)


@pytest.mark.parametrize("seed", range(5))
def test_six_position_recovers_a_general_g_with_noise(seed: int) -> None:
    rng = np.random.default_rng(seed)
    g, b = random_truth(rng, "general")
    ups = np.array([UP_OF_POSE[p] for p in POSES], dtype=float)
    means = dict(zip(POSES, static_means(rng, g, b, ups), strict=True))
    cal = six_position_calibration(means)
    assert_recovered(cal, g, b)
    assert np.abs(cal.residuals_mg).max() < 1.0


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("gauge", ["symmetric", "triangular"])
def test_least_squares_recovers_g_in_its_gauge(seed: int, gauge: str) -> None:
    rng = np.random.default_rng(100 + seed)
    g, b = random_truth(rng, gauge)
    ups = spread_poses(rng, 24)
    cal = fit_accel_calibration(static_means(rng, g, b, ups), gauge=gauge)  # type: ignore[arg-type]
    assert cal.gauge == gauge and cal.method == "least-squares"
    assert_recovered(cal, g, b)
    assert cal.rms_residual_mg < 0.5, cal.residuals_mg


@pytest.mark.parametrize("seed", range(3))
def test_least_squares_with_the_minimal_nine_poses(seed: int) -> None:
    # Nine unknowns need nine poses, and they must be spread: the six axis poses plus three
    # "edge" poses (two axes at 45° up), all placed a few degrees off.
    rng = np.random.default_rng(40 + seed)
    g, b = random_truth(rng, "symmetric")
    edges = np.array([[1.0, 1.0, 0.0], [0.0, 1.0, 1.0], [1.0, 0.0, 1.0]]) / np.sqrt(2)
    edges = Rotation.from_rotvec(rng.uniform(-1, 1, (3, 3)) * np.radians(3)).apply(edges)
    ups = np.vstack([spread_poses(rng, 6, tilt_deg=5.0), edges])
    cal = fit_accel_calibration(static_means(rng, g, b, ups, samples=2000))
    assert cal.gauge == "symmetric"
    assert_recovered(cal, g, b)


def test_only_g_gt_is_observable_for_a_general_g() -> None:
    # A G with a rotational part: the fit returns the symmetric factor S = (G Gᵀ)^½ of G = S·U.
    rng = np.random.default_rng(11)
    g, b = random_truth(rng, "general")
    g = g @ Rotation.from_rotvec([0.01, -0.015, 0.02]).as_matrix()
    ups = spread_poses(rng, 30)
    cal = fit_accel_calibration(static_means(rng, g, b, ups))
    s = np.real(sqrtm(g @ g.T))
    assert np.abs(cal.g_matrix - s).max() < G_TOL, (cal.g_matrix, s)
    assert np.abs(cal.g_matrix - g).max() > 0.005  # ... and not G itself, which is not observable
    np.testing.assert_allclose(cal.bias_mps2, b, atol=B_TOL_MPS2)


@pytest.mark.parametrize("n", [6, 7, 8])
def test_fewer_than_nine_poses_fit_scale_and_bias_only(n: int) -> None:
    rng = np.random.default_rng(20 + n)
    g, b = random_truth(rng, "diagonal")
    ups = spread_poses(rng, n, tilt_deg=5.0)
    cal = fit_accel_calibration(static_means(rng, g, b, ups))
    assert cal.gauge == "diagonal"
    assert_recovered(cal, g, b)


def test_residuals_show_a_bad_pose() -> None:
    rng = np.random.default_rng(5)
    g, b = random_truth(rng, "symmetric")
    ups = spread_poses(rng, 18)
    means = static_means(rng, g, b, ups)
    means[4] *= 1.05  # a pose read while the table was being moved: 5 % extra
    cal = fit_accel_calibration(means)
    worst = int(np.argmax(np.abs(cal.residuals_mg)))
    assert worst == 4, cal.residuals_mg
    assert abs(cal.residuals_mg[4]) > 10.0, cal.residuals_mg


def test_bad_sessions_are_rejected() -> None:
    rng = np.random.default_rng(9)
    g, b = random_truth(rng, "symmetric")
    means = static_means(rng, g, b, spread_poses(rng, 12))
    with pytest.raises(ValueError, match="needs >= 6 static poses, got 5"):
        fit_accel_calibration(means[:5])
    with pytest.raises(ValueError, match="readings must be static and in m/s²"):
        fit_accel_calibration(means / G0)  # in g
    with pytest.raises(ValueError, match="too alike"):
        fit_accel_calibration(np.tile(means[0], (12, 1)) + rng.normal(scale=1e-3, size=(12, 3)))
    with pytest.raises(ValueError, match="NaN"):
        fit_accel_calibration(np.vstack([means, [np.nan, 0, 9.8]]))
    six = dict(zip(POSES, means[:6], strict=True))
    del six["-y"]
    with pytest.raises(ValueError, match="missing -y"):
        six_position_calibration(six)
    with pytest.raises(ValueError, match="unknown up"):
        six_position_calibration({**dict(zip(POSES, means[:6], strict=True)), "up": means[0]})
    with pytest.raises(ValueError, match="gravity_mps2"):
        fit_accel_calibration(means, gravity_mps2=1.0)


def test_gyro_bias_from_a_static_mean() -> None:
    rng = np.random.default_rng(3)
    bias = np.radians([0.5, -0.3, 0.1])
    gyro = bias + rng.normal(scale=np.radians(0.1), size=(4000, 3))
    np.testing.assert_allclose(gyro_bias_from_static(gyro), bias, atol=np.radians(0.01))
    with pytest.raises(ValueError, match="gyro_rps"):
        gyro_bias_from_static(np.zeros((0, 3)))


def test_cal_json_round_trip_and_correction() -> None:
    rng = np.random.default_rng(4)
    g, b = random_truth(rng, "symmetric")
    accel = fit_accel_calibration(static_means(rng, g, b, spread_poses(rng, 12)))
    cal = Calibration(accel=accel, gyro_bias_rps=np.array([0.01, -0.02, 0.003]), extra={"poses": 12})
    text = json.dumps(cal.to_dict())
    data = json.loads(text)
    assert data["model"] == MODEL == "a_m = G a + b; w_m = w + b_g"
    assert np.array(data["accel"]["G"]).shape == (3, 3) and len(data["accel"]["bias_mps2"]) == 3
    assert data["gyro"]["bias_rps"] == [0.01, -0.02, 0.003] and data["poses"] == 12
    back = Calibration.from_dict(data)
    np.testing.assert_array_equal(back.accel.g_matrix, accel.g_matrix)
    np.testing.assert_array_equal(back.accel.residuals_mg, accel.residuals_mg)
    assert back.accel.gauge == "symmetric" and back.extra == {"poses": 12}
    # G and b are the model's, not their inverses: correcting G·a + b gives a back.
    a_true = np.array([[0.0, 0.0, -G0], [3.0, 1.0, 20.0]])
    measured = a_true @ accel.g_matrix.T + accel.bias_mps2
    np.testing.assert_allclose(back.correct_accel(measured), a_true, atol=1e-12)
    np.testing.assert_allclose(back.correct_gyro([0.01, -0.02, 0.003]), 0.0, atol=1e-15)
    identity = Calibration.identity()
    np.testing.assert_array_equal(identity.correct_accel(a_true), a_true)


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda d: d.update(model="a = G a_m"), "model must be"),
        (lambda d: d.pop("gyro"), "needs objects 'accel'"),
        (lambda d: d["accel"].pop("G"), r"accel\.G is missing"),
        (
            lambda d: d["accel"].update(G=[[1, 0], [0, 1]]),
            r"accel\.G must be finite numbers of shape \(3, 3\)",
        ),
        (lambda d: d["accel"].update(G=[[1, 0, 0], [0, 1, 0], [0, 0, 0]]), r"accel\.G: singular"),
        (lambda d: d["gyro"].update(bias_rps=[0, "x", 0]), r"gyro\.bias_rps must be"),
        (lambda d: d["accel"].update(bias_mps2=[0, float("nan"), 0]), r"accel\.bias_mps2 must be finite"),
        (
            lambda d: d["accel"].update(residuals_mg="abc"),
            r"accel\.residuals_mg and accel\.gravity_mps2 must be",
        ),
        (lambda d: d["accel"].update(gravity_mps2=1.0), r"accel\.gravity_mps2 = 1\.0"),
    ],
)
def test_cal_json_errors_name_the_key(mutate, message: str) -> None:  # type: ignore[no-untyped-def]
    data = Calibration.identity().to_dict()
    mutate(data)
    with pytest.raises(ValueError, match="my.json: " + message):
        Calibration.from_dict(data, source="my.json")
